"""The ltima command line: fly the paper's scenarios and eq. (16), evaluate policies on a suite,
generate demonstrations and train learners.

    ltima scenario NAME|FILE [--seed S] [--max-time T] [--plot out.png] [--json out.json]
                   [planner options]
    ltima scenarios [--out DIR] [--no-shortest-time] [planner options]
    ltima shortest-time NAME|FILE [--horizon T] [--no-incumbent] [planner options]
    ltima evaluate [--policy SPEC ...] [--suite paper|heldout|all] [--episodes N]
                   [--workers K] [--out DIR]
    ltima demos --episodes N [--suite train] [--workers K] [--out DIR]
    ltima train bc|dagger|hppo|hsac|ppo|sac|maskppo [--data DIR] [--out DIR] [--seed S] ...
    ltima aggregate --entries FILE.yml [--suite heldout] [--workers K] [--out FILE]
    ltima leaderboard [--runs FILE] [--out FILE] [--check]

A policy SPEC is milp, random, goal-seeker, route-follower, a shipped checkpoint's short name
(dagger), a checkpoint path, an RL Zoo run folder, package.module:attr, or shield:SPEC /
filter:SPEC (ltima evaluate --help says more).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

__all__ = ["main", "build_parser"]




def build_parser() -> argparse.ArgumentParser:
    from ltima import __version__
    from ltima.argtypes import node_limit, positive, seed
    from ltima.cli import flights, learning
    from ltima.experts.milp import MAX_HORIZON
    from ltima.experts.solvers import BACKENDS
    from ltima.experts.strategies import NODE_LIMIT, TERMINALS

    parser = argparse.ArgumentParser(prog="ltima", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    def planner_args(p: argparse.ArgumentParser, horizon: int | None = 5,
                     limit: float = 1.0) -> None:
        p.add_argument("--solver", choices=BACKENDS, default="highs",
                       help="highs: HiGHS through highspy (default: the fastest here, see "
                            "benchmarks/solvers.py); cbc: the CBC 2.10.3 binary PuLP bundles; "
                            "cbc-current: a current CBC from the cbcbox wheel (pip install "
                            "'ltima-gym[cbc]'); scip: SCIP through pyscipopt (pip install "
                            "'ltima-gym[scip]')")
        p.add_argument("--node-limit", type=node_limit, default=NODE_LIMIT,
                       help=f"work budget of one decision [branch-and-bound nodes over all "
                            f"its solves] (default {NODE_LIMIT}; 'none': the clock alone)")
        p.add_argument("--horizon", type=positive(int, "--horizon", MAX_HORIZON), default=horizon,
                       help="decision steps T" + ("" if horizon else " (default: the receding-"
                                                  "horizon flight's arrival time in steps, "
                                                  "which holds every faster plan)"))
        p.add_argument("--time-limit", type=positive(float, "--time-limit"), default=limit,
                       help="wall-clock backstop per decision [s]: the node budget ends a "
                            "solve the same way under any load, the clock only where it cannot")
        p.add_argument("--terminal", choices=TERMINALS, default="cost_to_go",
                       help="terminal cost of the receding-horizon plan (default cost_to_go)")
        p.add_argument("--no-safe-terminal", action="store_true",
                       help="drop the safe-stop condition on every plan's last state")
        p.add_argument("--no-warm-start", action="store_true",
                       help="solve every decision from scratch (default: from the previous "
                            "plan shifted one step: the same arrivals measured, fewer slow "
                            "decisions)")

    p = sub.add_parser("scenario", help="fly one scenario: a preset or a scenario file")
    p.add_argument("name", help="paper1..paper6, random, hard or mixed (a street drawn with "
                   "--seed), or a scenario file (./NAME for a file named like a preset)")
    p.add_argument("--seed", type=seed, default=0,
                   help="seed of the street drawn for random, hard and mixed (default 0)")
    p.add_argument("--max-time", type=positive(float, "--max-time"), default=60.0,
                   help="flight time after which the flight is cut off [s] (default 60)")
    p.add_argument("--plot", help="write the paper-style figure here (PNG, PDF, SVG)")
    p.add_argument("--json", help="write the trajectory file here")
    planner_args(p)
    p.set_defaults(func=flights.cmd_scenario)

    p = sub.add_parser("scenarios", help="fly all six paper scenarios and write the table")
    p.add_argument("--out", default="out", help="folder for the table, figures, trajectories")
    p.add_argument("--no-shortest-time", action="store_true",
                   help="skip the exact shortest time (eq. 16) of scenarios 1 and 2")
    p.add_argument("--max-time", type=positive(float, "--max-time"), default=60.0,
                   help="flight time after which a flight is cut off [s] (default 60)")
    p.add_argument("--st-horizon", type=positive(int, "--st-horizon", MAX_HORIZON), default=14,
                   help="eq. (16)'s horizon of scenarios 1 and 2 [steps]")
    p.add_argument("--st-time-limit", type=positive(float, "--st-time-limit"), default=600.0,
                   help="eq. (16) time limit [s] (> 0)")
    planner_args(p)
    p.set_defaults(func=flights.cmd_scenarios)

    p = sub.add_parser("shortest-time", help="exact shortest arrival time, eq. (16)")
    p.add_argument("name", help="a preset (paper1..paper6, random, hard, mixed with --seed) or "
                   "a scenario file")
    p.add_argument("--seed", type=seed, default=0, help="seed of a generated street (default 0)")
    p.add_argument("--no-incumbent", action="store_true",
                   help="do not start from the receding-horizon flight")
    planner_args(p, horizon=None, limit=600.0)
    p.set_defaults(func=flights.cmd_shortest_time)

    learning.add_commands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.argv = argv  # for the "reproduce" line of reports
    try:
        return args.func(args)
    except ValueError as err:  # bad input: say what was wrong, no traceback
        print(f"ltima: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
