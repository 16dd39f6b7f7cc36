"""Receding-horizon MILP (eq. 40): model build and solve time per iteration, per backend.

Flies the six paper scenarios in closed loop with the default expert (HiGHS), then
re-solves every visited state cold with each backend, side by side on the same states, and
compares their objectives. Prints median, p95 and max in ms, and the CBC/HiGHS ratio.

    python benchmarks/milp_rh.py [--backends highs cbc] [--scenarios paper1 ...] [--out JSON]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from ltima.experts.policy import MILPExpert
from ltima.experts.strategies import PlannerConfig, receding_horizon_plan
from ltima.training.common.provenance import write_result
from ltima_gym import PAPER_SCENARIOS, XCELL, LTIMAEnv


def stats(xs: list[float]) -> str:
    a = 1000 * np.asarray(xs)
    return f"median {np.median(a):7.1f}  p95 {np.percentile(a, 95):7.1f}  max {a.max():7.1f} ms"


def summary(xs: list[float]) -> dict[str, float]:
    """Median, p95 and max of ``xs`` [s] in ms."""
    a = 1000 * np.asarray(xs)
    return {"median_ms": float(np.median(a)), "p95_ms": float(np.percentile(a, 95)),
            "max_ms": float(a.max())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--backends", nargs="+", default=["highs", "cbc"])
    parser.add_argument("--scenarios", nargs="+", default=list(PAPER_SCENARIOS))
    parser.add_argument("--out", type=Path, default=None, help="write the results here (JSON)")
    args = parser.parse_args()
    config = PlannerConfig()
    states, closed = [], {"build": [], "solve": []}
    warm_up = LTIMAEnv(args.scenarios[0])  # untimed: numba compiles its kernels on first use
    warm_up.reset(seed=0)
    MILPExpert(XCELL, config).decide(warm_up.state, warm_up.previous_velocity, warm_up.world)
    t0 = time.perf_counter()
    for name in args.scenarios:
        env = LTIMAEnv(name)
        expert = MILPExpert(XCELL, config)
        env.reset(seed=0)
        for _ in range(60):
            d = expert.decide(env.state, env.previous_velocity, env.world)
            states.append((name, env.state.copy(), env.previous_velocity.copy(), env.world))
            closed["build"].append(d.plan.build_time)
            closed["solve"].append(d.plan.solve_time)
            _, _, term, trunc, _ = env.step(d.action)
            if term or trunc:
                break
    print(f"closed loop, default expert, {len(states)} iterations over "
          f"{len(args.scenarios)} scenarios ({time.perf_counter() - t0:.0f} s):")
    print(f"  build  {stats(closed['build'])}")
    print(f"  solve  {stats(closed['solve'])}")
    print(f"  total  {stats([b + s for b, s in zip(closed['build'], closed['solve'])])}")
    # warm start on the same states: each from the previous state's cold plan, shifted
    from ltima.experts.strategies import shifted_binaries

    cold = [receding_horizon_plan(XCELL, w, x, pv, config) for _, x, pv, w in states]
    warm = [receding_horizon_plan(XCELL, w, x, pv, config,
                                  shifted_binaries(cold[k - 1].binaries, config.horizon))
            for k, (name, x, pv, w) in enumerate(states)
            if k > 0 and states[k - 1][0] == name and cold[k - 1].ok]
    cold_same = [cold[k] for k, (name, *_rest) in enumerate(states)
                 if k > 0 and states[k - 1][0] == name and cold[k - 1].ok]
    print(f"HiGHS on {len(warm)} states that have a previous plan: cold solve "
          f"{stats([p.solve_time for p in cold_same])}")
    print(f"{'':37s}warm solve {stats([p.solve_time for p in warm])}")
    out = {"scenarios": args.scenarios, "iterations": len(states),
           "closed_loop": {k: summary(v) for k, v in closed.items()} | {
               "total": summary([b + s for b, s in zip(closed["build"], closed["solve"])])},
           "warm_start": {"states": len(warm),
                          "cold_solve": summary([p.solve_time for p in cold_same]),
                          "warm_solve": summary([p.solve_time for p in warm])},
           "backends": {}}
    results = {}
    for backend in args.backends:
        cfg = dataclasses.replace(config, backend=backend)
        plans = [receding_horizon_plan(XCELL, w, x, pv, cfg) for _, x, pv, w in states]
        results[backend] = plans
        print(f"cold re-solve of the same states, {backend}:")
        print(f"  build  {stats([p.build_time for p in plans])}")
        print(f"  solve  {stats([p.solve_time for p in plans])}")
        status = {}
        for p in plans:
            status[p.status] = status.get(p.status, 0) + 1
        print(f"  status {status}")
        out["backends"][backend] = {"build": summary([p.build_time for p in plans]),
                                    "solve": summary([p.solve_time for p in plans]),
                                    "status": status}
    if "highs" in results and "cbc" in results:
        h, c = results["highs"], results["cbc"]
        ratio = np.median([b.solve_time for b in c]) / np.median([a.solve_time for a in h])
        both = [(a, b) for a, b in zip(h, c) if a.status == b.status == "optimal"]
        agree = sum(abs(a.objective - b.objective) <= 1e-4 * max(1.0, abs(a.objective))
                    for a, b in both)
        print(f"CBC / HiGHS median solve time: x{ratio:.1f}; objectives agree on {agree} of "
              f"{len(both)} states both solved to optimality")
        out["cbc_vs_highs"] = {"median_solve_ratio": float(ratio), "agree": int(agree),
                               "both_optimal": len(both)}
        for (a, b), (name, x, _, _) in zip(zip(h, c), states):
            if a.status == b.status == "optimal" and abs(a.objective - b.objective) > 1e-4 * max(
                    1.0, abs(a.objective)):
                print(f"  disagree at {name} x={np.round(x, 2).tolist()}: HiGHS {a.objective:.4f}"
                      f" CBC {b.objective:.4f}")
    if args.out:
        write_result(args.out, "milp_rh", out)


if __name__ == "__main__":
    main()
