"""SB3 PPO's training throughput on RandomStreet: DummyVecEnv against the compiled vector env.

    python benchmarks/sb3_throughput.py [--steps 40000] [--envs 8]

Both sides train the same PPO (MlpPolicy, n_steps 256, batch 256, one torch thread) on the
same MDP: ``FlatBoxAction(LTIMAEnv("random"))`` under a 100-step time limit in SB3's
``DummyVecEnv``, and ``training.sb3_vec.LTIMAVecEnv`` (one compiled loop over all envs). Also
times collection alone (uniform random flat actions). Prints env steps per second of wall time
and the ratio, measured side by side in one run (median of 3 for collection).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import gymnasium as gym  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

import ltima_gym  # noqa: E402,F401
from ltima_gym.wrappers import FlatBoxAction  # noqa: E402
from training.sb3_vec import LTIMAVecEnv  # noqa: E402


def dummy(n: int) -> DummyVecEnv:
    return DummyVecEnv([lambda: FlatBoxAction(gym.make("ltima/RandomStreet-v0"))
                        for _ in range(n)])


def collect(env, steps: int) -> float:
    env.seed(0)
    env.reset()
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(steps // env.num_envs):
        env.step(rng.uniform(-1, 1, (env.num_envs, env.action_space.shape[0])))
    return steps / (time.perf_counter() - t0)


def train(env, steps: int) -> float:
    model = PPO("MlpPolicy", env, n_steps=256, batch_size=256, seed=0, verbose=0, device="cpu")
    t0 = time.perf_counter()
    model.learn(steps)
    return steps / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=40_000)
    p.add_argument("--envs", type=int, default=8)
    args = p.parse_args()
    torch.set_num_threads(1)
    sides = {"DummyVecEnv(FlatBoxAction(LTIMAEnv))": dummy(args.envs),
             "LTIMAVecEnv (compiled)": LTIMAVecEnv(args.envs, {"scenario": "random"})}
    rates = {}
    for name, env in sides.items():
        c = float(np.median([collect(env, 20_000) for _ in range(3)]))
        t = train(env, args.steps)
        rates[name] = (c, t)
        print(f"{name:40s} collection {c:10,.0f} steps/s   PPO training {t:8,.0f} steps/s")
    (c0, t0), (c1, t1) = rates.values()
    print(f"compiled / dummy: collection x{c1 / c0:.1f}, PPO training x{t1 / t0:.2f} "
          f"({args.envs} envs, {args.steps} PPO steps each)")


if __name__ == "__main__":
    main()
