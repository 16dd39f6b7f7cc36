"""The MILP expert in crowded worlds: cost of the first decision (the cost-to-go's visibility
graph, once per world) and of the decisions after it, up to the expert's obstacle limit.

Two layouts: a long street (thin buildings spread over 5 km of a 40 m street, the vehicle at its
start) and an open-space grid (10 m buildings every 30 m, every corner free: the visibility
graph's worst case). Per count: the first decision, the median of the next ones, and the peak
memory of the process (its maximum resident set so far).

    python benchmarks/crowded.py [--counts 100 300 1000] [--decisions 6] [--out JSON]
"""

from __future__ import annotations

import argparse
import resource
import statistics
import time
from pathlib import Path

import numpy as np

from ltima.experts.cost_to_go import MAX_OBSTACLES
from ltima.experts.policy import MILPExpert
from ltima.training.common.provenance import write_result
from ltima_gym import XCELL, Box, LTIMAEnv, Scenario, Street, World


def street(n: int) -> World:
    rng = np.random.default_rng(0)
    boxes = []
    for x in rng.uniform(200.0, 5000.0, n):
        y = rng.uniform(-15.0, 15.0)
        boxes.append(Box((x, y - 1.0, -100.0), (x + 2.0, y + 1.0, 100.0)))
    return World(goal=(-100.0, 0.0, 0.0), obstacles=tuple(boxes), street=Street(width=40.0))


def grid(n: int) -> World:
    side = int(np.ceil(np.sqrt(n)))
    boxes = [Box((100.0 + 30 * i, -15.0 * side + 30 * j, -100.0),
                 (110.0 + 30 * i, -15.0 * side + 30 * j + 10, 100.0))
             for i in range(side) for j in range(side)][:n]
    return World(goal=(-100.0, 0.0, 0.0), obstacles=tuple(boxes))


def run(world: World, decisions: int) -> tuple[float, float, str]:
    """First decision [s], median of the later ones [s], the solve statuses seen."""
    env = LTIMAEnv(scenario=Scenario("crowded", world, np.array([0.0, 0, 0, 12, 0, 0])))
    env.reset(seed=0)
    expert = MILPExpert(XCELL)
    times, statuses = [], set()
    for _ in range(decisions):
        t0 = time.perf_counter()
        decision = expert.decide(env.state, env.previous_velocity, env.world)
        times.append(time.perf_counter() - t0)
        statuses.add(decision.plan.status)
        _, _, terminated, truncated, _ = env.step(decision.action)
        if terminated or truncated:
            break
    later = statistics.median(times[1:]) if len(times) > 1 else float("nan")
    return times[0], later, ",".join(sorted(statuses))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--counts", type=int, nargs="+", default=[100, 300, 1000])
    parser.add_argument("--decisions", type=int, default=6)
    parser.add_argument("--out", type=Path, default=None, help="write the rows here (JSON)")
    args = parser.parse_args()
    rows = []
    print(f"expert obstacle limit: {MAX_OBSTACLES}")
    print("| layout | buildings | first decision [s] | later decisions median [ms] | status | "
          "peak RSS [MB] |")
    print("|---|---|---|---|---|---|")
    for layout, make in (("street", street), ("grid", grid)):
        for n in args.counts:
            first, later, status = run(make(n), args.decisions)
            rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            print(f"| {layout} | {n} | {first:.2f} | {1000 * later:.0f} | {status} | {rss:.0f} |",
                  flush=True)
            rows.append({"layout": layout, "buildings": n, "first_s": first,
                         "later_median_ms": 1000 * later, "status": status, "peak_rss_mb": rss})
    if args.out:
        write_result(args.out, "crowded", {"obstacle_limit": MAX_OBSTACLES,
                                           "decisions": args.decisions, "rows": rows})


if __name__ == "__main__":
    main()
