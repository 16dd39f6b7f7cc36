"""Steps per second of the LTI-MA env: one env (raw and through gymnasium.make), Gymnasium's
SyncVectorEnv of 8, and the compiled LTIMAVectorEnv (64 and 1024 envs).

World: a random street with 10 obstacles; collision checks, rays and trajectory recording on.
Also the procedural RandomStreet-v0 under uniformly random actions (what an untrained RL policy
sends): a new street is drawn at every reset, episodes last ~10 steps, and street generation
(Python, ~0.13 ms) is then a large part of the time.
Actions: pre-drawn velocity commands with occasional maneuver requests. Prints medians over
repeats. Run: python benchmarks/env_step.py [--steps N] [--repeats R] [--out JSON]

``--out`` writes the rates as a result file (:mod:`ltima.training.common.provenance`); the
benchmarks page's table is generated from ``docs/benchmarks/env_step.json``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import ltima_gym
from ltima.training.common.provenance import write_result
from ltima_gym import LTIMAEnv, LTIMAVectorEnv, random_street


def make_scenario(seed: int = 0) -> ltima_gym.Scenario:
    rng = np.random.default_rng(seed)
    return random_street(rng, n_obstacles=10, width=(50.0, 50.0), goal_distance=(150.0, 160.0),
                         start_speed=(8.0, 12.0))


def actions(n: int, dim: int, seed: int = 1) -> list[dict]:
    """Down-street commands (+-x at 3-18 m/s, a little lateral), 5% maneuver requests."""
    rng = np.random.default_rng(seed)
    sign = np.repeat(rng.choice([-1.0, 1.0], size=n // 20 + 1), 20)[:n]
    vel = np.zeros((n, dim), dtype=np.float32)
    vel[:, 0] = sign * rng.uniform(3, 18, size=n)
    vel[:, 1] = rng.normal(0.0, 1.0, size=n)
    man = rng.choice(3, size=n, p=[0.9, 0.05, 0.05])
    return [{"maneuver": int(m), "velocity": v} for m, v in zip(man, vel)]


def run_single(env: gym.Env, acts: list[dict]) -> tuple[float, int]:
    env.reset(seed=0)
    resets = 0
    t0 = time.perf_counter()
    for a in acts:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
            resets += 1
    return len(acts) / (time.perf_counter() - t0), resets


def batched_actions(n_envs: int, steps: int, seed: int) -> list[dict]:
    acts = actions(steps * n_envs, 2, seed=seed)
    return [{"maneuver": np.array([a["maneuver"] for a in acts[i:i + n_envs]]),
             "velocity": np.stack([a["velocity"] for a in acts[i:i + n_envs]])}
            for i in range(0, steps * n_envs, n_envs)]


def random_actions(space: gym.Space, n: int, seed: int = 4) -> list:
    space.seed(seed)
    return [space.sample() for _ in range(n)]


def run_vector(venv: gym.vector.VectorEnv, steps: int, seed: int, uniform: bool = False) -> float:
    """env-steps/s of ``venv`` over ``steps`` batched steps (autoreset included)."""
    venv.reset(seed=0)
    batch = (random_actions(venv.action_space, steps, seed) if uniform
             else batched_actions(venv.num_envs, steps, seed))
    t0 = time.perf_counter()
    for a in batch:
        venv.step(a)
    rate = steps * venv.num_envs / (time.perf_counter() - t0)
    venv.close()
    return rate


def sync_vector(n_envs: int, scenario: ltima_gym.Scenario) -> gym.vector.VectorEnv:
    return gym.vector.SyncVectorEnv(
        [lambda: LTIMAEnv(scenario=scenario, max_time=1e9) for _ in range(n_envs)],
        autoreset_mode=gym.vector.AutoresetMode.NEXT_STEP)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=Path, default=None, help="write the rates here (JSON)")
    args = parser.parse_args()
    scenario = make_scenario()
    print(f"world: {len(scenario.world.obstacles)} obstacles, street "
          f"{scenario.world.street.width:.0f} m; {args.steps} steps x {args.repeats} repeats")
    acts = actions(args.steps, 2)
    raw = LTIMAEnv(scenario=scenario, max_time=1e9)
    made = gym.make("ltima/Helicopter-v0", scenario=scenario, max_time=1e9,
                    max_episode_steps=10**9)
    rnd = LTIMAEnv(scenario="random")
    rnd_acts = random_actions(rnd.action_space, args.steps)
    rates = {"raw env": [], "gymnasium.make": [], "SyncVectorEnv x8": [],
             "LTIMAVectorEnv x64": [], "LTIMAVectorEnv x1024": [],
             "random streets, raw env": [], "random streets, vector x256": []}
    resets = 0
    # warm-up, untimed: numba compiles (or loads from its cache) the kernels on first use
    run_single(raw, acts[:200])
    run_vector(LTIMAVectorEnv(64, scenario=scenario, max_time=1e9), 5, 3)
    for _ in range(args.repeats):
        rate, resets = run_single(raw, acts)
        rates["raw env"].append(rate)
        rates["gymnasium.make"].append(run_single(made, acts)[0])
        rates["SyncVectorEnv x8"].append(run_vector(sync_vector(8, scenario), args.steps // 8, 2))
        rates["LTIMAVectorEnv x64"].append(run_vector(
            LTIMAVectorEnv(64, scenario=scenario, max_time=1e9), max(args.steps // 64, 20), 3))
        rates["LTIMAVectorEnv x1024"].append(run_vector(
            LTIMAVectorEnv(1024, scenario=scenario, max_time=1e9), 30, 3))
        rate, random_resets = run_single(rnd, rnd_acts)
        rates["random streets, raw env"].append(rate)
        rates["random streets, vector x256"].append(run_vector(
            LTIMAVectorEnv(256, scenario="random"), 40, 3, uniform=True))
    print(f"episodes ended (collision or arrival) {resets} times in {args.steps} steps; "
          f"on random streets {random_resets} times")
    base = statistics.median(rates["raw env"])
    for name, values in rates.items():
        med = statistics.median(values)
        print(f"{name:28s} median {med:10.0f} env-steps/s   (x{med / base:.2f} of raw env)")
    if args.out:
        write_result(args.out, "env_step", {
            "steps": args.steps, "repeats": args.repeats,
            "world": {"obstacles": len(scenario.world.obstacles),
                      "street_width": scenario.world.street.width},
            "resets": resets, "random_resets": random_resets,
            "rates": {name: {"median": statistics.median(v), "runs": v}
                      for name, v in rates.items()}})


if __name__ == "__main__":
    main()
