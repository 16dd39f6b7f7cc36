"""SB3 PPO's training throughput on RandomStreet: DummyVecEnv against the compiled vector env.

    python benchmarks/sb3_throughput.py [--steps 40000] [--envs 8 [32 ...]] [--out JSON]

Both sides train the same PPO (MlpPolicy, n_steps 256, batch 256, one torch thread) on the
same MDP: ``FlatBoxAction(LTIMAEnv("random"))`` under a 100-step time limit in SB3's
``DummyVecEnv``, and ``ltima.training.rl.sb3_vec.LTIMAVecEnv`` (one compiled loop over all envs).
Also
times collection alone (uniform random flat actions). Prints env steps per second of wall time
and the ratio, measured side by side in one run (median of 3 for collection), for each
``--envs`` count. During training it also times the env's own calls (reset, step_async,
step_wait): their share of DummyVecEnv's training time bounds what any vector env can gain,
``1 / (1 - share)`` (Amdahl), printed as the ceiling.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import gymnasium as gym
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnvWrapper

import ltima_gym  # noqa: F401
from ltima.training.common.provenance import write_result
from ltima.training.rl.sb3_vec import LTIMAVecEnv
from ltima_gym.wrappers import FlatBoxAction


def dummy(n: int) -> DummyVecEnv:
    return DummyVecEnv([lambda: FlatBoxAction(gym.make("ltima/RandomStreet-v0"))
                        for _ in range(n)])


class Timed(VecEnvWrapper):
    """Adds up the wall time spent inside the wrapped VecEnv's calls."""

    def __init__(self, venv) -> None:
        super().__init__(venv)
        self.seconds = 0.0

    def reset(self):
        t0 = time.perf_counter()
        obs = self.venv.reset()
        self.seconds += time.perf_counter() - t0
        return obs

    def step_async(self, actions) -> None:
        t0 = time.perf_counter()
        self.venv.step_async(actions)
        self.seconds += time.perf_counter() - t0

    def step_wait(self):
        t0 = time.perf_counter()
        out = self.venv.step_wait()
        self.seconds += time.perf_counter() - t0
        return out


def collect(env, steps: int) -> float:
    env.seed(0)
    env.reset()
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(steps // env.num_envs):
        env.step(rng.uniform(-1, 1, (env.num_envs, env.action_space.shape[0])))
    return steps / (time.perf_counter() - t0)


def train(env, steps: int) -> tuple[float, float]:
    """Env steps per second of PPO training, and the env's share of that wall time."""
    timed = Timed(env)
    model = PPO("MlpPolicy", timed, n_steps=256, batch_size=256, seed=0, verbose=0, device="cpu")
    t0 = time.perf_counter()
    model.learn(steps)
    wall = time.perf_counter() - t0
    return steps / wall, timed.seconds / wall


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=40_000)
    p.add_argument("--envs", type=int, nargs="+", default=[8])
    p.add_argument("--out", type=Path, default=None, help="write the rates here (JSON)")
    args = p.parse_args()
    torch.set_num_threads(1)
    rows = []
    for n in args.envs:
        sides = {"DummyVecEnv(FlatBoxAction(LTIMAEnv))": dummy(n),
                 "LTIMAVecEnv (compiled)": LTIMAVecEnv(n, {"scenario": "random"})}
        rates = {}
        for name, env in sides.items():
            c = float(np.median([collect(env, 20_000) for _ in range(3)]))
            t, share = train(env, args.steps)
            rates[name] = (c, t, share)
            rows.append({"envs": n, "side": name, "collection_steps_s": c,
                         "training_steps_s": t, "env_share": share})
            print(f"{n:4d} envs  {name:38s} collection {c:10,.0f} steps/s   PPO training "
                  f"{t:8,.0f} steps/s, {100 * share:4.1f} % of it in the env")
        (c0, t0, s0), (c1, t1, _) = rates.values()
        print(f"{n:4d} envs  compiled / dummy: collection x{c1 / c0:.1f}, PPO training "
              f"x{t1 / t0:.2f} (ceiling for any vector env x{1 / (1 - s0):.2f}; "
              f"{args.steps} PPO steps each)")
    if args.out:
        write_result(args.out, "sb3_throughput", {"ppo_steps": args.steps, "rows": rows})


if __name__ == "__main__":
    main()
