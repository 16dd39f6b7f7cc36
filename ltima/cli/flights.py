"""``ltima scenario``, ``ltima scenarios`` and ``ltima shortest-time``: flights of the MILP
expert."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
from pathlib import Path
from typing import Any

__all__ = ["cmd_scenario", "cmd_scenarios", "cmd_shortest_time", "config_from_args",
           "output_file", "output_folder"]

_FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


def output_file(path: str, option: str, suffixes: tuple[str, ...] | None = None) -> Path:
    """Check, before any flight, that ``path`` can be written (its folder is made): a
    ``ValueError`` naming ``option`` otherwise."""
    out = Path(path)
    if suffixes is not None and out.suffix.lower() not in suffixes:
        raise ValueError(f"{option} {path}: the file must end in one of {list(suffixes)}")
    if out.is_dir():
        raise ValueError(f"{option} {path} is a folder; name a file")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        existed = out.exists()
        with open(out, "a"):
            pass
        if not existed:
            out.unlink()
    except OSError as err:
        raise ValueError(f"{option} {path}: cannot write there ({err.strerror})") from None
    return out


def output_folder(path: str, option: str) -> Path:
    """Make the folder ``path`` (a ``ValueError`` naming ``option`` if it is a file or cannot be
    written)."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{option} {path} is a file; name a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(f"{option} {path}: cannot make the folder ({err.strerror})") from None
    if not os.access(out, os.W_OK):
        raise ValueError(f"{option} {path}: the folder is not writable")
    return out


def config_from_args(args: argparse.Namespace):
    from ltima.experts.strategies import PlannerConfig

    return PlannerConfig(horizon=args.horizon, backend=args.solver, time_limit=args.time_limit,
                         node_limit=args.node_limit,
                         terminal=args.terminal, safe_terminal=not args.no_safe_terminal,
                         warm_start=not args.no_warm_start)


def warm_up(config) -> None:
    """One untimed decision on paper 6, so that numba compiles its kernels (the cost-to-go's
    visibility queries among them) before a flight's first decision, whose 1 s clock the
    compilation would otherwise spend: in a fresh checkout it cut paper 1's first decision
    short and the default expert flew a different, equally fast plan than on a warm one."""
    from ltima.experts.policy import MILPExpert
    from ltima_gym import XCELL, LTIMAEnv, paper_scenario

    env = LTIMAEnv(paper_scenario("paper6"))
    env.reset(seed=0)
    MILPExpert(XCELL, config).decide(env.state, env.previous_velocity, env.world)


def _fmt(x: Any, spec: str = ".1f") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return format(x, spec)


def _summary_line(result) -> str:
    s = result.summary
    repro = {True: "reproduced", False: "NOT reproduced", None: "n/a"}[result.reproduced]
    return (f"{s['scenario']}: {s['decisions']} | arrived {s['arrived']} at "
            f"{_fmt(s['arrival_time'])} s | min clearance {_fmt(s['min_clearance'], '.2f')} m | "
            f"solve median {1000 * s['solve_median']:.0f} ms, max {1000 * s['solve_max']:.0f} ms"
            f" | fallbacks {s['fallbacks']}"
            + (f" | clock backstops {s['backstops']}" if s.get("backstops") else "")
            + f" | paper: {repro} ({result.detail})")


def cmd_scenario(args: argparse.Namespace) -> int:
    from ltima.experts.paper import run_scenario
    from ltima_gym.rendering import save_figure

    # outputs are checked before the flight, not after it
    json_out = output_file(args.json, "--json", (".json",)) if args.json else None
    plot_out = output_file(args.plot, "--plot", _FIGURE_SUFFIXES) if args.plot else None
    # a preset name ("paper1", "random", ...) always means the preset, as in the environment;
    # a file of that name is flown as ./NAME
    config = config_from_args(args)
    warm_up(config)
    result = run_scenario(args.name, config, max_time=args.max_time, seed=args.seed)
    print(_summary_line(result))
    if json_out:
        result.trajectory.save(json_out)
    if plot_out:
        save_figure(result.trajectory, plot_out, f"{result.name}: {result.summary['decisions']}")
    traj = result.trajectory
    if traj.collided or not traj.arrived:
        why = ("collided" if traj.collided else
               f"did not arrive within {traj.duration:g} s (--max-time {args.max_time:g})")
        print(f"ltima: the flight {why}", file=sys.stderr)
        return 1
    return 0


def cmd_scenarios(args: argparse.Namespace) -> int:
    from ltima.experts.paper import PAPER_CONFIG, PAPER_OUTCOMES, run_scenario
    from ltima_gym.rendering import save_figure, save_grid
    from ltima_gym.scenarios import PAPER_SCENARIOS

    out = output_folder(args.out, "--out")
    config = config_from_args(args)
    warm_up(config)
    # the paper's decisions are judged under the paper's formulation (eq. 39-40, no terminal
    # safety); the expert as configured (default: cost-to-go, safe terminal) flies beside it
    paper_config = dataclasses.replace(config, terminal=PAPER_CONFIG.terminal,
                                       safe_terminal=PAPER_CONFIG.safe_terminal,
                                       entry_margin=PAPER_CONFIG.entry_margin)
    rows, default_rows = [], []
    results, defaults = {}, {}
    for name in PAPER_SCENARIOS:
        result = run_scenario(name, paper_config, max_time=args.max_time)
        results[name] = result
        print(_summary_line(result), flush=True)
        if config != paper_config:
            alt = run_scenario(name, config, max_time=args.max_time).summary
            print(f"  {config.terminal} terminal: {alt['decisions']} | arrived {alt['arrived']} "
                  f"at {_fmt(alt['arrival_time'])} s | solve median "
                  f"{1000 * alt['solve_median']:.0f} ms", flush=True)
            default_rows.append(f"| {name} | {_fmt(result.summary['arrival_time'])} | "
                                f"{alt['decisions']} | {_fmt(alt['arrival_time'])} | "
                                f"{1000 * alt['solve_median']:.0f} / {1000 * alt['solve_max']:.0f} |")
            defaults[name] = alt
        result.trajectory.save(out / f"{name}.json")
        save_figure(result.trajectory, out / f"{name}.png",
                    f"{name}: {result.summary['decisions']}")
        s = result.summary
        rows.append(f"| {name} | {PAPER_OUTCOMES[name]} | {s['decisions']} | "
                    f"{_fmt(s['arrival_time'])} | {_fmt(s['min_clearance'], '.2f')} | "
                    f"{1000 * s['solve_median']:.0f} / {1000 * s['solve_max']:.0f} | "
                    f"{'yes' if result.reproduced else 'no'}: {result.detail} |")
    save_grid([r.trajectory for r in results.values()],
              [f"{n}: {r.summary['decisions']}" for n, r in results.items()], out / "all.png")
    table = ["| scenario | paper | decisions flown | arrival [s] | min clearance [m] | "
             "solve median / max [ms] | reproduced |", "|---|---|---|---|---|---|---|", *rows]
    if default_rows:
        table += ["", f"| scenario | eq. (39) arrival [s] | {config.terminal} terminal decisions | "
                  f"{config.terminal} arrival [s] | solve median / max [ms] |",
                  "|---|---|---|---|---|", *default_rows]
    if not args.no_shortest_time:
        table += ["", "| scenario | receding horizon arrival [s] | eq. (16) shortest time [s] | "
                  "eq. (16) decisions | eq. (16) solve [s] | status |", "|---|---|---|---|---|---|"]
        for name in ("paper1", "paper2"):
            plan = _shortest_time(name, args.st_horizon, config, args.st_time_limit)
            decisions = _plan_decisions(plan)
            rh = results[name].summary["arrival_time"]
            line = (f"| {name} | {_fmt(rh)} | {_fmt(plan.arrival_time)} | {decisions} | "
                    f"{plan.solve_time:.1f} | {plan.status} |")
            print(f"{name} eq. (16) T={args.st_horizon}: {plan.status}, arrival "
                  f"{_fmt(plan.arrival_time)} s ({decisions}) in {plan.solve_time:.1f} s; "
                  f"receding horizon {_fmt(rh)} s", flush=True)
            table.append(line)
    (out / "scenarios.md").write_text("\n".join(table) + "\n")
    print(f"wrote {out / 'scenarios.md'}, {out / 'all.png'} and a figure and trajectory per "
          f"scenario in {out}/")
    arrived = [r.trajectory.arrived for r in results.values()]
    arrived += [s["arrived"] for s in defaults.values()]
    return 0 if all(arrived) else 1


def _shortest_time(name: str, horizon: int, config, time_limit: float):
    import numpy as np

    from ltima.experts.strategies import shortest_time_plan
    from ltima_gym.scenarios import paper_scenario
    from ltima_gym.vehicle import XCELL

    sc = paper_scenario(name)
    x = np.array(sc.start_state)
    return shortest_time_plan(XCELL, sc.world, x, x[3:], horizon, config, time_limit=time_limit)


def _plan_decisions(plan) -> str:
    if not plan.ok:
        return "-"
    from ltima.experts.policy import decision_sequence
    from ltima_gym.vehicle import XCELL

    return decision_sequence(
        XCELL.maneuvers[m].name if m is not None else XCELL.modes[plan.modes[i]].name
        for i, m in enumerate(plan.maneuvers[: plan.arrival_step]))


def cmd_shortest_time(args: argparse.Namespace) -> int:
    import numpy as np

    from ltima.experts.paper import run_scenario
    from ltima.experts.policy import maneuver_sequence
    from ltima.experts.strategies import shortest_time_plan
    from ltima_gym.env import LTIMAEnv
    from ltima_gym.vehicle import XCELL

    env = LTIMAEnv(scenario=args.name)  # presets, generated streets (--seed) or a file
    env.reset(seed=args.seed)
    sc = env.scenario
    assert sc is not None  # (reset drew it)
    # the receding-horizon flight flies the default expert's horizon; --horizon is eq. (16)'s
    config = config_from_args(argparse.Namespace(**{**vars(args), "horizon": 5}))
    rh_time, sequence = None, None
    if not args.no_incumbent:  # the receding-horizon flight: an incumbent and a horizon
        flight = run_scenario(sc, dataclasses.replace(config, time_limit=1.0)).trajectory
        if flight.arrived and not flight.collided:
            rh_time = flight.arrival_time
            sequence = maneuver_sequence(flight, XCELL)
    horizon = args.horizon
    if horizon is None:
        if rh_time is None:
            raise ValueError("--horizon is needed when there is no receding-horizon flight "
                             "that arrives (--no-incumbent, or it did not arrive)")
        # every step lasts >= dt, so a plan arriving by rh_time has at most ceil(rh_time / dt)
        # steps; one more lets eq. (16), which counts arrival at the plan's points only, arrive
        # a step after a flight whose path crossed the goal disc between two points
        horizon = int(math.ceil(rh_time / XCELL.dt - 1e-9)) + 1
    x = np.array(sc.start_state)
    plan = shortest_time_plan(XCELL, sc.world, x, x[3:], horizon, config,
                              time_limit=args.time_limit, incumbent=sequence)
    print(json.dumps({"scenario": sc.name, "horizon": horizon, "status": plan.status,
                      "arrival_time": plan.arrival_time, "decisions": _plan_decisions(plan),
                      "gap": plan.gap, "solve_time": plan.solve_time,
                      "receding_horizon_arrival": rh_time,
                      "incumbent_arrival": plan.incumbent_time,
                      # a faster plan has fewer than arrival / dt steps: within the horizon
                      "global": plan.status == "optimal"
                      and plan.arrival_time <= (horizon + 1) * XCELL.dt + 1e-9,
                      "message": plan.message}))
    return 0 if plan.ok else 1
