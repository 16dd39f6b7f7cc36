"""The expert's warm start: every decision of its flights with and without it, side by side.

Flies the first ``--cases`` cases of the held-out suite twice, with the default expert (each
solve started from its previous plan shifted one step, ``PlannerConfig.warm_start``) and with
the same expert cold, alternating which goes first from case to case so that a slow spell of
the machine falls on both alike (:func:`ltima.experts.policy.fly`). Reports every decision's
time (model building, the lazy rows' checks and every solve: the plan's build plus solve time),
its solve time and nodes, per variant: median, p95, p99 and max, and whether the two fly every
case to the same arrival.

    python benchmarks/warm_start.py [--cases 257] [--out JSON]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ltima.experts.policy import MILPExpert, fly
from ltima.experts.strategies import PlannerConfig
from ltima.training.common.provenance import write_result
from ltima.training.common.suites import suite
from ltima_gym import XCELL, LTIMAEnv

VARIANTS = {"warm": PlannerConfig(), "cold": dataclasses.replace(PlannerConfig(),
                                                                  warm_start=False)}


def _fly(case, config: PlannerConfig) -> tuple[list[float], list[float], list[int], float | None]:
    """Decision times and solve times [s], nodes, and the arrival time (None: none)."""
    traj = fly(LTIMAEnv(case.scenario()), MILPExpert(XCELL, config))
    extras = [step.extra for step in traj.steps]
    return ([x["build_time"] + x["solve_time"] for x in extras],
            [x["solve_time"] for x in extras], [x["nodes"] for x in extras],
            traj.arrival_time if traj.arrived else None)


def _summary(xs: list[float]) -> dict[str, float]:
    a = 1000 * np.asarray(xs)
    return {"median_ms": float(np.median(a)), "p95_ms": float(np.percentile(a, 95)),
            "p99_ms": float(np.percentile(a, 99)), "max_ms": float(a.max())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cases", type=int, default=257)
    parser.add_argument("--out", type=Path, default=None, help="write the results here (JSON)")
    args = parser.parse_args()
    got = {v: {"times": [], "solves": [], "nodes": [], "arrivals": {}} for v in VARIANTS}
    for i, case in enumerate(suite("heldout", args.cases)):
        for name in (list(VARIANTS) if i % 2 == 0 else list(VARIANTS)[::-1]):
            times, solves, nodes, arrival = _fly(case, VARIANTS[name])
            got[name]["times"] += times
            got[name]["solves"] += solves
            got[name]["nodes"] += nodes
            got[name]["arrivals"][case.key] = arrival
    out = {"cases": args.cases, "variants": {}}
    for name, g in got.items():
        out["variants"][name] = {"decisions": len(g["times"]), "decide": _summary(g["times"]),
                                 "solve": _summary(g["solves"]),
                                 "nodes_mean": float(np.mean(g["nodes"])),
                                 "total_s": float(np.sum(g["times"])),
                                 "arrived": sum(a is not None for a in g["arrivals"].values())}
        d = out["variants"][name]["decide"]
        print(f"{name}: {len(g['times'])} decisions; decision median {d['median_ms']:.1f}, p95 "
              f"{d['p95_ms']:.1f}, p99 {d['p99_ms']:.1f}, max {d['max_ms']:.1f} ms; nodes mean "
              f"{out['variants'][name]['nodes_mean']:.2f}")
    differ = [k for k, a in got["warm"]["arrivals"].items() if a != got["cold"]["arrivals"][k]]
    out["arrivals_differ"] = differ
    print(f"arrivals differ on {len(differ)} of {args.cases} cases"
          + (f": {', '.join(differ)}" if differ else ""))
    if args.out:
        write_result(args.out, "warm_start", out)


if __name__ == "__main__":
    main()
