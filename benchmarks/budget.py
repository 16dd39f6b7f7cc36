"""The expert's work budget: how many branch-and-bound nodes its decisions take, how long they
last, and whether a flight is the same on a quiet and on a loaded machine.

Flies the hard set, the two lee streets and (``--heldout N``) the first N held-out hard streets
(``--suite heldout``: the whole held-out suite) with the default expert, whose decisions end on
a node budget (``PlannerConfig.node_limit``) with the wall clock only as a backstop. Per
decision it records the nodes spent, the wall time and whether the backstop fired; it prints
their distribution and how many decisions a smaller budget would have cut. ``--load K`` flies
everything again with K busy processes on the machine's cores and compares every decision
(maneuver and command to 1e-6) with the quiet run's. ``--node-limit none`` sizes the budget:
the clock alone ends the solves.

    python benchmarks/budget.py [--heldout 50 | --suite heldout] [--load 2] [--node-limit 200]
        [--out runs/budget.json] [--compare runs/budget-quiet.json]

``--out`` writes a result file (:mod:`ltima.training.common.provenance`) with every decision
(what ``--compare`` reads) and the summary the benchmarks page's table is generated from.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time
from pathlib import Path

import numpy as np

from ltima.argtypes import node_limit
from ltima.experts.policy import MILPExpert, fly
from ltima.experts.strategies import NODE_LIMIT, PlannerConfig
from ltima.training.common.provenance import write_result
from ltima_gym import XCELL, LTIMAEnv, load_scenario
from ltima_gym.hard_set import hard_scenarios

LEE_FILES = [Path(__file__).parents[1] / "tests" / "data" / f"lee-{side}.json"
             for side in ("middle", "north")]


def _hog(stop) -> None:  # a busy process: the load
    while not stop.is_set():
        sum(i * i for i in range(10_000))


def scenarios(heldout: int, suite_name: str | None = None) -> dict:
    """The hard set, the lee streets, and the first ``heldout`` held-out hard streets or every
    case of suite ``suite_name``."""
    from ltima.training.common.suites import HARD_SEEDS_START, SuiteCase, suite

    cases = dict(hard_scenarios())
    for p in LEE_FILES:
        sc = load_scenario(p)
        cases[sc.name] = sc
    keys = ([c.key for c in suite(suite_name)] if suite_name else
            [f"hard:{s}" for s in range(HARD_SEEDS_START, HARD_SEEDS_START + heldout)])
    for key in keys:
        cases[key] = SuiteCase(key).scenario()
    return cases


def fly_all(cases: dict, config: PlannerConfig) -> dict:
    """Per case: the decisions (maneuver and command), the nodes, wall times and backstops."""
    out = {}
    for name, sc in cases.items():
        traj = fly(LTIMAEnv(sc, max_time=60.0), MILPExpert(XCELL, config))
        steps = traj.steps
        out[name] = {
            "arrival_time": traj.arrival_time if traj.arrived and not traj.collided else None,
            "decisions": [[s.maneuver or "", *([] if s.command is None else np.round(
                np.asarray(s.command, float), 6).tolist())] for s in steps],
            "nodes": [int(s.extra["nodes"]) for s in steps],
            "wall": [float(s.extra["solve_time"] + s.extra["build_time"]) for s in steps],
            "backstop": [bool(s.extra["backstop"]) for s in steps],
        }
    return out


def summary(run: dict, label: str) -> dict:
    """Prints and returns the nodes and wall times per decision of ``run``."""
    nodes = np.concatenate([r["nodes"] for r in run.values()])
    wall = np.concatenate([r["wall"] for r in run.values()]) * 1e3
    backstops = sum(sum(r["backstop"]) for r in run.values())
    print(f"{label}: {len(nodes)} decisions over {len(run)} cases; arrived "
          f"{sum(r['arrival_time'] is not None for r in run.values())}; backstops {backstops}")
    print(f"  nodes per decision: median {np.median(nodes):.0f}, p99 "
          f"{np.percentile(nodes, 99):.0f}, max {nodes.max()}")
    print(f"  wall per decision [ms]: median {np.median(wall):.0f}, p95 "
          f"{np.percentile(wall, 95):.0f}, p99 {np.percentile(wall, 99):.0f}, max {wall.max():.0f}")
    over = {cut: int((nodes > cut).sum()) for cut in (25, 50, 100, 200, 400)}
    for cut, n in over.items():
        print(f"  decisions over {cut} nodes: {n}")
    return {"cases": len(run), "decisions": len(nodes), "backstops": int(backstops),
            "arrived": sum(r["arrival_time"] is not None for r in run.values()),
            "nodes_median": float(np.median(nodes)), "nodes_p99": float(np.percentile(nodes, 99)),
            "nodes_max": int(nodes.max()), "decisions_over_nodes": over,
            **{f"wall_{q}_ms": float(np.percentile(wall, v))
               for q, v in (("median", 50), ("p95", 95), ("p99", 99), ("max", 100))}}


def compare(quiet: dict, loaded: dict) -> int:
    """Cases whose flights differ (``loaded`` against ``quiet``); prints where each parts."""
    differ = 0
    for name, q in quiet.items():
        lo = loaded[name]
        first = next((i for i, (a, b) in enumerate(zip(q["decisions"], lo["decisions"]))
                      if a != b), None)
        if first is None and len(q["decisions"]) == len(lo["decisions"]):
            continue
        differ += 1
        print(f"  {name}: parts at step {first} (quiet {q['arrival_time']} s, loaded "
              f"{lo['arrival_time']} s; backstops {sum(q['backstop'])} / {sum(lo['backstop'])})")
    return differ


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--heldout", type=int, default=0, help="first N held-out hard streets")
    p.add_argument("--suite", default=None, help="every case of this suite instead (heldout)")
    p.add_argument("--load", type=int, default=0, help="busy processes for a second, loaded run")
    p.add_argument("--node-limit", type=node_limit, default=NODE_LIMIT,
                   help=f"nodes per decision (default {NODE_LIMIT}) or 'none' (the clock only)")
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--compare", type=Path, default=None,
                   help="compare every decision with the quiet run of an earlier --out file "
                        "(e.g. this run flown while other jobs keep the cores busy)")
    args = p.parse_args()
    config = PlannerConfig(node_limit=args.node_limit)
    cases = scenarios(args.heldout, args.suite)
    t0 = time.perf_counter()
    quiet = fly_all(cases, config)
    print(f"node limit {config.node_limit}, backstop {config.time_limit} s "
          f"({time.perf_counter() - t0:.0f} s)")
    result = {"node_limit": config.node_limit, "time_limit": config.time_limit,
              "summary": {"quiet": summary(quiet, "quiet")}, "quiet": quiet}
    if args.compare:
        earlier = json.loads(args.compare.read_text())
        earlier = earlier.get("results", earlier)["quiet"]
        differ = compare(earlier, quiet)
        print(f"flights that differ from {args.compare}: {differ} of {len(cases)}")
        result["differ_from_earlier"] = differ
    if args.load:
        stop = mp.Event()
        hogs = [mp.Process(target=_hog, args=(stop,), daemon=True) for _ in range(args.load)]
        for h in hogs:
            h.start()
        try:
            loaded = fly_all(cases, config)
        finally:
            stop.set()
            for h in hogs:
                h.join()
        result["summary"]["loaded"] = summary(loaded, f"loaded ({args.load} busy processes)")
        differ = compare(quiet, loaded)
        print(f"flights that differ under load: {differ} of {len(cases)}")
        result["loaded"], result["differ"] = loaded, differ
    if args.out:
        write_result(args.out, "budget", result, indent=None)


if __name__ == "__main__":
    main()
