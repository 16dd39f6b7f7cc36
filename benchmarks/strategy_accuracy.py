"""How well the strategy predictor ranks the expert's own strategies, against k.

    python benchmarks/strategy_accuracy.py --policy PATH [--cases 40] [--k 8] [--mip-start]
                                           [--out JSON]

The states are those the expert visits flying the first ``--cases`` cases of the held-out
suite (hand-made files, then streets; the predictor never trained on them). At each state the
predictor's ``k`` candidates (:meth:`~ltima.training.policies.strategy.StrategyPlanner.candidates`,
the predictor alone: no shifted previous key) are solved as LPs
(:func:`~ltima.experts.binaries.solve_key`); printed per k: the share of states where one of
the first k is feasible (a certified plan) and where one is the expert's own key, then the
first feasible candidate's objective against the expert's MILP (the LP's plan is a point of
the same MILP, so it is never lower), and the times; where none of the ``k`` is feasible, the
planner's repair (its :meth:`~ltima.training.policies.strategy.StrategyPlanner.repair`: the
smaller MILPs of its first candidates): how often it certifies a plan,
its objective against the MILP's and its time. ``--mip-start`` also times the MILP
from a fresh model with and without the top candidate as HiGHS's MIP start (decoded onto the
model, :func:`~ltima.experts.binaries.decode`; the decoding counted). ``--out`` writes it as
JSON.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ltima.experts.binaries import decode, solve_key, strategy_key
from ltima.experts.policy import MILPExpert
from ltima.experts.strategies import receding_horizon_model, solve_receding_horizon
from ltima.training.common.provenance import write_result
from ltima.training.common.suites import suite
from ltima.training.policies.strategy import load_strategy
from ltima_gym.env import LTIMAEnv
from ltima_gym.vehicle import XCELL


def _mip_start(planner, world, state, prev, key) -> tuple[float, float, float]:
    """Milliseconds of the MILP cold and from ``key`` as its MIP start, and the difference
    of their objectives."""
    config = planner.config
    t0 = time.perf_counter()
    cold, _ = solve_receding_horizon(XCELL, world, state, prev, config)
    t_cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    reachable = dataclasses.replace(config, obstacle_rows="reachable")
    model = receding_horizon_model(XCELL, world, state, prev, reachable)[0]
    warm = {name: float(v) for name, v in decode(key, model).items()}
    started, _ = solve_receding_horizon(XCELL, world, state, prev, config, warm)
    t_warm = time.perf_counter() - t0
    same = (started.objective or 0.0) - (cold.objective or 0.0)
    return 1e3 * t_cold, 1e3 * t_warm, same


def measure(path: str, n_cases: int, k: int, mip_start: bool = False) -> dict:
    planner = load_strategy(path, k)
    first, exact, gaps, lp_ms, rank_ms, starts = [], [], [], [], [], []
    repaired, repair_gaps, repair_ms = [], [], []
    for case in suite("heldout", n_cases):
        env = LTIMAEnv(case.scenario())
        env.reset(seed=0)
        expert = MILPExpert(XCELL, planner.config, keep_models=True)
        done = False
        while not done:
            state, prev = env.state.copy(), env.previous_velocity.copy()
            d = expert.decide(state, prev, env.world)
            if d.fallback is None and d.model is not None:
                key = strategy_key(d.model)
                t0 = time.perf_counter()
                keys = planner.candidates(XCELL, env.world, state, prev)
                rank_ms.append(1e3 * (time.perf_counter() - t0))
                exact.append(keys.index(key) if key in keys else None)
                hit = None
                for j, candidate in enumerate(keys):
                    t0 = time.perf_counter()
                    plan = solve_key(XCELL, env.world, state, prev, planner.config, candidate)
                    lp_ms.append(1e3 * (time.perf_counter() - t0))
                    if plan.ok:
                        hit = j
                        gaps.append(float(plan.objective - d.plan.objective))
                        break
                first.append(hit)
                if hit is None:
                    t0 = time.perf_counter()
                    found = planner.repair(XCELL, env.world, state, prev, keys)
                    repair_ms.append(1e3 * (time.perf_counter() - t0))
                    repaired.append(found is not None)
                    if found is not None:
                        repair_gaps.append(float(found[1].objective - d.plan.objective))
                if mip_start and keys:
                    starts.append(_mip_start(planner, env.world, state, prev, keys[0]))
            _, _, term, trunc, _ = env.step(d.action)
            done = term or trunc
    n = len(first)
    out = {}
    if starts:
        cold, warm, diff = (np.array(x) for x in zip(*starts))
        out["mip_start"] = {"cold_ms_median": float(np.median(cold)),
                            "cold_ms_p95": float(np.percentile(cold, 95)),
                            "started_ms_median": float(np.median(warm)),
                            "started_ms_p95": float(np.percentile(warm, 95)),
                            "objective_diff_max": float(np.abs(diff).max())}
    return out | {
        "checkpoint": str(path), "cases": n_cases, "states": n, "k": k,
        "feasible_within": [sum(1 for r in first if r is not None and r < j) / n
                            for j in range(1, k + 1)],
        "exact_within": [sum(1 for r in exact if r is not None and r < j) / n
                         for j in range(1, k + 1)],
        "objective_gap": {"median": float(np.median(gaps)), "p95": float(np.percentile(gaps, 95)),
                          "max": float(np.max(gaps)), "zero": float(np.mean(np.abs(gaps) < 1e-3))},
        "repair": {"states": len(repaired), "certified": int(sum(repaired)),
                   "feasible_within_k_or_repaired": (sum(1 for r in first if r is not None)
                                                     + sum(repaired)) / n,
                   "objective_gap_median": float(np.median(repair_gaps)) if repair_gaps else None,
                   "objective_gap_p95": (float(np.percentile(repair_gaps, 95)) if repair_gaps
                                         else None),
                   "ms_median": float(np.median(repair_ms)) if repair_ms else None},
        "lp_ms": {"median": float(np.median(lp_ms)), "p99": float(np.percentile(lp_ms, 99))},
        "rank_ms": {"median": float(np.median(rank_ms)),
                    "p99": float(np.percentile(rank_ms, 99))},
    }


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--policy", required=True, help="a strategy checkpoint")
    p.add_argument("--cases", type=int, default=40)
    p.add_argument("--k", type=int, default=8)
    p.add_argument("--mip-start", action="store_true",
                   help="also time the MILP with the top candidate as its MIP start")
    p.add_argument("--out", help="write the result here (a result file, JSON)")
    args = p.parse_args()
    r = measure(args.policy, args.cases, args.k, args.mip_start)
    print(f"{r['states']} expert states of the first {args.cases} held-out cases")
    print(" k  feasible within k  the expert's key within k")
    for j, (f, e) in enumerate(zip(r["feasible_within"], r["exact_within"]), start=1):
        print(f"{j:2d}  {100 * f:16.1f} %  {100 * e:24.1f} %")
    g = r["objective_gap"]
    print(f"first feasible's objective - the MILP's: median {g['median']:.4f}, p95 "
          f"{g['p95']:.3f}, max {g['max']:.3f}; equal on {100 * g['zero']:.1f} %")
    rp = r["repair"]
    if rp["states"]:
        print(f"none of the {args.k} feasible on {rp['states']} states: the smaller MILPs "
              f"certify a plan on {rp['certified']} (median {rp['ms_median']:.1f} ms); a plan "
              f"within k or repaired on {100 * rp['feasible_within_k_or_repaired']:.1f} %")
    print(f"LP per candidate: median {r['lp_ms']['median']:.1f} ms, p99 {r['lp_ms']['p99']:.1f} "
          f"ms; ranking: median {r['rank_ms']['median']:.2f} ms")
    if "mip_start" in r:
        m = r["mip_start"]
        print(f"MILP from a fresh model: cold median {m['cold_ms_median']:.1f} ms (p95 "
              f"{m['cold_ms_p95']:.1f}); with the top candidate as MIP start (decoding "
              f"included) {m['started_ms_median']:.1f} ms (p95 {m['started_ms_p95']:.1f}); "
              f"objectives differ by at most {m['objective_diff_max']:.2g}")
    if args.out:
        write_result(args.out, "strategy_accuracy", r)


if __name__ == "__main__":
    main()
