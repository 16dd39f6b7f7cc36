"""Exact shortest arrival times (eq. 16) for the suites, solved once and shipped.

``python -m ltima.training.evaluation.exact [--time-limit 60] [--max-obstacles 1]`` solves eq. (16)
for paper 1-2
and for the held-out cases small enough to prove (at most ``--max-obstacles`` buildings), with
the horizon set to the expert's arrival step count plus two (the expert's flight bounds the
optimum, so a longer horizon cannot help), and writes ``ltima/training/suites/exact.json``. Only
proven-optimal times are used as the regret's reference; the rest are kept with their status.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Sequence

import numpy as np

from ltima.experts.strategies import PlannerConfig, shortest_time_plan
from ltima.training.common.suites import SUITE_VERSION, suite
from ltima.training.evaluation.evaluate import fly_suite
from ltima.training.evaluation.reference import EXACT_FILE
from ltima_gym.vehicle import XCELL

__all__ = ["solve_exact", "main"]


def solve_exact(keys: Sequence[str], horizons: dict[str, int], time_limit: float) -> dict:
    """eq. (16) for each case key at its horizon: ``{key: {status, arrival_time, ...}}``."""
    from ltima.training.common.suites import SuiteCase

    out = {}
    for key in keys:
        sc = SuiteCase(key).scenario()
        x = np.array(sc.start_state)
        t0 = time.perf_counter()
        plan = shortest_time_plan(XCELL, sc.world, x, x[3:], horizons[key], PlannerConfig(),
                                  time_limit=time_limit)
        out[key] = {"status": plan.status, "arrival_time": plan.arrival_time,
                    "horizon": horizons[key], "solve_time": time.perf_counter() - t0,
                    "gap": plan.gap}
        print(f"{key}: {plan.status} {plan.arrival_time} s (T={horizons[key]}, "
              f"{out[key]['solve_time']:.1f} s)", flush=True)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m ltima.training.evaluation.exact", description=__doc__)
    p.add_argument("--time-limit", type=float, default=60.0)
    p.add_argument("--max-obstacles", type=int, default=1)
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args(argv)
    cases = suite("all")
    expert = {r.case: r for r in fly_suite("milp", cases, args.workers)}
    keys, horizons = [], {}
    for c in cases:
        r = expert[c.key]
        small = c.key in ("paper:paper1", "paper:paper2") or (
            c.key.startswith("street:")
            and len(c.scenario().world.obstacles) <= args.max_obstacles)
        if small and r.success and r.arrival_time is not None:
            keys.append(c.key)
            horizons[c.key] = int(math.ceil(r.arrival_time / XCELL.dt)) + 2
    data = {"suite_version": SUITE_VERSION, "time_limit": args.time_limit,
            "cases": solve_exact(keys, horizons, args.time_limit)}
    EXACT_FILE.write_text(json.dumps(data, indent=1) + "\n")
    proven = sum(v["status"] == "optimal" for v in data["cases"].values())
    print(f"wrote {EXACT_FILE}: {proven}/{len(keys)} proven optimal")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
