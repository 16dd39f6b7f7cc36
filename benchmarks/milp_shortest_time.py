"""Exact shortest arrival time (eq. 16) with T = 14 for the paper's scenarios 1 and 2.

The paper reports 310 s and 471 s with CPLEX 9.0 (Pentium 4); the target here is <= 5 s.
Prints wall time (build + solve), status and arrival per backend, median over repeats.

    python benchmarks/milp_shortest_time.py [--repeats 3] [--backends highs] [--time-limit 600]
        [--out JSON]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
from pathlib import Path

import numpy as np

from ltima.experts.strategies import PlannerConfig, shortest_time_plan
from ltima.training.common.provenance import write_result
from ltima_gym import XCELL, paper_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--backends", nargs="+", default=["highs"])
    parser.add_argument("--time-limit", type=float, default=600.0)
    parser.add_argument("--horizon", type=int, default=14)
    parser.add_argument("--out", type=Path, default=None, help="write the results here (JSON)")
    args = parser.parse_args()
    rows = []
    for backend in args.backends:
        cfg = dataclasses.replace(PlannerConfig(), backend=backend)
        for name in ("paper1", "paper2"):
            sc = paper_scenario(name)
            x = np.array(sc.start_state)
            times, plan = [], None
            for _ in range(args.repeats):
                plan = shortest_time_plan(XCELL, sc.world, x, x[3:], args.horizon, cfg,
                                          time_limit=args.time_limit)
                times.append(plan.build_time + plan.solve_time)
            print(f"{backend:5s} {name}: median {statistics.median(times):7.2f} s "
                  f"(min {min(times):.2f}, max {max(times):.2f}) status {plan.status}, "
                  f"arrival {plan.arrival_time} s, maneuvers "
                  f"{[m for m in plan.maneuvers if m is not None]}")
            rows.append({"backend": backend, "scenario": name, "horizon": args.horizon,
                         "median_s": statistics.median(times), "runs_s": times,
                         "status": plan.status, "arrival": plan.arrival_time,
                         "maneuvers": [m for m in plan.maneuvers if m is not None]})
    if args.out:
        write_result(args.out, "milp_shortest_time", {"time_limit": args.time_limit,
                                                      "rows": rows})


if __name__ == "__main__":
    main()
