"""The expert on the hard set (ltima_gym.hard_set): arrival, collisions, stalls, fallbacks and
solve times, per terminal cost, side by side in one run; and the gap to eq. (16)'s exact time.

Each case is flown in closed loop with every configuration named in ``--terminals``
(``cost_to_go`` = the default expert, ``cost_to_go-cold`` = the same without its warm start,
``eq39`` = the paper's formulation without the safe terminal). With ``--exact``, eq. (16) is
solved from each start with ``T`` = the first configuration's arrival time in steps, plus one
(every step lasts >= 1 s, so that horizon holds every plan as fast and an optimum is the global
shortest time; the extra step lets eq. 16, which counts arrival at the plan's points only,
arrive after a flight whose path crossed the goal disc between two points; cases needing more
than ``--max-horizon`` steps are left out), started from that flight's maneuver sequence as an
incumbent (``--no-incumbent``: without, for comparison), ``--st-time-limit`` seconds each; the
receding-horizon arrival is compared with it where it proves optimality.

With ``--generated N``, also flies N streets of the hard generator
(``ltima_gym.hard_set.hard_street``, seeds from ``--first-seed``, difficulty drawn from each
seed) with every configuration and counts arrivals, collisions, stalls and fallbacks.

    python benchmarks/hard_set.py [--terminals cost_to_go cost_to_go-cold eq39] [--exact] [--cases NAME ...]
        [--files FILE ...] [--generated 200 [--first-seed 3000000]] [--out JSON]

``--files`` adds scenario files after the hard set (default the two lee streets of ``tests/data``).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from ltima.experts.paper import PAPER_CONFIG
from ltima.experts.policy import MILPExpert, fly, maneuver_sequence, summarize
from ltima.experts.strategies import PlannerConfig, shortest_time_plan
from ltima.training.common.provenance import write_result
from ltima_gym import XCELL, LTIMAEnv, load_scenario
from ltima_gym.hard_set import hard_scenarios

LEE_FILES = [Path(__file__).parents[1] / "tests" / "data" / f"lee-{side}.json"
             for side in ("middle", "north")]
"""A goal in a building's lee (the [yardstick] issue's streets)."""

CONFIGS = {
    "cost_to_go": PlannerConfig(),
    "cost_to_go-cold": PlannerConfig(warm_start=False),
    "route": PlannerConfig(terminal="route"),
    "eq39": PAPER_CONFIG,
    "eq39+safe": PlannerConfig(terminal="eq39"),
    "cost_to_go-unsafe": PlannerConfig(safe_terminal=False),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--terminals", nargs="+", default=["cost_to_go", "eq39"],
                        choices=list(CONFIGS))
    parser.add_argument("--cases", nargs="+", default=None)
    parser.add_argument("--files", nargs="*", type=Path, default=LEE_FILES,
                        help="scenario files flown after the hard set (default: the two lee "
                             "streets of tests/data)")
    parser.add_argument("--exact", action="store_true", help="also solve eq. (16)")
    parser.add_argument("--no-incumbent", action="store_true",
                        help="eq. (16) without the receding-horizon flight as incumbent")
    parser.add_argument("--max-horizon", type=int, default=25)
    parser.add_argument("--st-time-limit", type=float, default=60.0)
    parser.add_argument("--max-time", type=float, default=120.0, help="flight limit [s]")
    parser.add_argument("--generated", type=int, default=0, help="also fly N generated streets")
    parser.add_argument("--first-seed", type=int, default=3_000_000)
    parser.add_argument("--out", type=Path, default=None, help="write the results here (JSON)")
    args = parser.parse_args()
    out: dict[str, Any] = {"terminals": args.terminals, "max_time": args.max_time,
                           "cases": {}, "summary": {}}
    if args.generated:
        out["generated"] = generated(args)
    cases = hard_scenarios()
    for path in args.files:
        sc = load_scenario(path)
        cases[sc.name] = sc
    names = args.cases or list(cases)
    solves = {t: [] for t in args.terminals}
    arrivals: dict[str, dict[str, float | None]] = {t: {} for t in args.terminals}
    sequences: dict[str, list[int | None]] = {}
    print(f"{'case':20s} " + " | ".join(f"{t:>38s}" for t in args.terminals))
    for name in names:
        cells = []
        for t in args.terminals:
            traj = fly(LTIMAEnv(cases[name], max_time=args.max_time),
                       MILPExpert(XCELL, CONFIGS[t]))
            s = summarize(traj)
            solves[t] += [st.extra["solve_time"] for st in traj.steps]
            arrivals[t][name] = s["arrival_time"] if s["arrived"] else None
            if t == args.terminals[0]:
                sequences[name] = maneuver_sequence(traj, XCELL)
            state = ("COLLIDED" if s["collided"] else
                     f"{s['arrival_time']:5.1f} s" if s["arrived"] else "STALLED ")
            out["cases"].setdefault(name, {})[t] = {
                "arrived": bool(s["arrived"]), "collided": bool(s["collided"]),
                "arrival_time": s["arrival_time"] if s["arrived"] else None,
                "fallbacks": int(s["fallbacks"]), "solve_median_ms": 1000 * s["solve_median"],
                "solve_max_ms": 1000 * s["solve_max"]}
            cells.append(f"{state} fb {s['fallbacks']:2d} solve {1000 * s['solve_median']:4.0f}/"
                         f"{1000 * s['solve_max']:4.0f} ms")
        print(f"{name:20s} " + " | ".join(f"{c:>38s}" for c in cells), flush=True)
    for t in args.terminals:
        a = 1000 * np.asarray(solves[t])
        ok = sum(v is not None for v in arrivals[t].values())
        print(f"{t}: arrived {ok}/{len(names)}; solve median {np.median(a):.0f} ms, p95 "
              f"{np.percentile(a, 95):.0f} ms, max {a.max():.0f} ms over {len(a)} solves")
        out["summary"][t] = {"arrived": ok, "cases": len(names), "solves": len(a),
                             "solve_median_ms": float(np.median(a)),
                             "solve_p95_ms": float(np.percentile(a, 95)),
                             "solve_max_ms": float(a.max())}
    if args.exact:
        out["exact"] = exact(args, names, cases, arrivals, sequences)
    if args.out:
        write_result(args.out, "hard_set", out)


def exact(args, names: list[str], cases: dict, arrivals: dict, sequences: dict) -> dict:
    """Eq. (16) from each start, against the first configuration's arrival."""
    ref = args.terminals[0]
    source = "no incumbent" if args.no_incumbent else f"{ref}'s flight as incumbent"
    print(f"\neq. (16) from each start (T = {ref} arrival time in steps + 1, at most "
          f"{args.max_horizon}; {source}; {args.st_time_limit:g} s limit), gap of {ref}'s "
          f"arrival:")
    gaps, proven, tried = [], 0, 0
    rows: dict[str, dict] = {}
    for name in names:
        rh = arrivals[ref][name]
        sc = cases[name]
        if rh is None or math.ceil(rh - 1e-9) + 1 > args.max_horizon:
            print(f"{name:20s} left out: {ref} {'did not arrive' if rh is None else f'{rh:.0f} s'}"
                  f" (more than {args.max_horizon} steps)")
            rows[name] = {"left_out": True, "receding_horizon": rh}
            continue
        tried += 1
        horizon = int(math.ceil(rh - 1e-9)) + 1
        x = np.array(sc.start_state)
        t0 = time.perf_counter()
        plan = shortest_time_plan(XCELL, sc.world, x, x[3:], horizon, CONFIGS[ref],
                                  time_limit=args.st_time_limit,
                                  incumbent=None if args.no_incumbent else sequences[name])
        wall = time.perf_counter() - t0
        best = plan.arrival_time if plan.ok else None
        gap = None if best is None else rh - best
        if plan.status == "optimal":
            proven += 1
            gaps.append(gap)
        mip_gap = "" if plan.gap is None or plan.status == "optimal" else f" mip gap {plan.gap:.0%}"
        print(f"{name:20s} T={horizon:2d} {plan.status:11s} exact "
              f"{'-' if best is None else f'{best:5.1f}'} s  rh {rh:5.1f} s  gap "
              f"{'-' if gap is None else f'{gap:+.1f}'} s{mip_gap}  ({wall:.1f} s)", flush=True)
        rows[name] = {"left_out": False, "horizon": horizon, "status": plan.status,
                      "exact": best, "receding_horizon": rh, "gap_s": gap,
                      "mip_gap": plan.gap, "solve_s": wall}
    print(f"proven optimal: {proven}/{tried} within {args.st_time_limit:g} s")
    if gaps:
        g = np.asarray(gaps)
        print(f"gap over {len(g)} proven cases: median {np.median(g):.1f} s, max {g.max():.1f} s,"
              f" within 1 s: {(g <= 1.0 + 1e-9).sum()}/{len(g)}")
    return {"reference": ref, "incumbent": not args.no_incumbent,
            "time_limit": args.st_time_limit, "max_horizon": args.max_horizon,
            "proven": proven, "tried": tried, "cases": rows}


def generated(args) -> dict:
    """Fly ``args.generated`` hard generated streets with every configuration."""
    from ltima_gym.hard_set import hard_street

    seeds = range(args.first_seed, args.first_seed + args.generated)
    t0 = time.perf_counter()
    out = {"first_seed": seeds.start, "streets": args.generated, "terminals": {}}
    for t in args.terminals:
        counts = {"arrived": 0, "collided": 0, "stalled": 0, "fallbacks": 0}
        solves, failed = [], []
        for seed in seeds:
            sc = hard_street(np.random.default_rng(seed))
            traj = fly(LTIMAEnv(sc, max_time=args.max_time), MILPExpert(XCELL, CONFIGS[t]))
            s = summarize(traj)
            solves += [st.extra["solve_time"] for st in traj.steps]
            key = "collided" if s["collided"] else "arrived" if s["arrived"] else "stalled"
            counts[key] += 1
            counts["fallbacks"] += s["fallbacks"] > 0
            if key != "arrived" or s["fallbacks"]:
                failed.append(f"{seed} ({key}, {s['fallbacks']} fallbacks)")
        a = 1000 * np.asarray(solves)
        print(f"{t}: {args.generated} generated hard streets (seeds {seeds.start}.."
              f"{seeds.stop - 1}): arrived {counts['arrived']}, collided {counts['collided']}, "
              f"stalled {counts['stalled']}, flights with a fallback {counts['fallbacks']}; "
              f"solve median {np.median(a):.0f} ms, p95 {np.percentile(a, 95):.0f} ms, max "
              f"{a.max():.0f} ms over {len(a)} solves ({time.perf_counter() - t0:.0f} s)")
        if failed:
            print("  not clean: " + ", ".join(failed))
        out["terminals"][t] = counts | {"solves": len(a), "solve_median_ms": float(np.median(a)),
                                        "solve_p95_ms": float(np.percentile(a, 95)),
                                        "solve_max_ms": float(a.max()), "not_clean": failed}
    return out


if __name__ == "__main__":
    main()
