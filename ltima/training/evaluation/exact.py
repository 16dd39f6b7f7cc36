"""The exact reference of a suite: eq. (16) solved for every case, from the expert's flight.

    python -m ltima.training.evaluation.exact [--suite all] [--time-limit 60] [--workers 2]
        [--second-pass 600 [--redo feasible no_solution]] [--out FILE]
    python -m ltima.training.evaluation.exact --reach [--workers 1] [--out FILE]
    python -m ltima.training.evaluation.exact --flights [--workers 2] [--out FILE]
    python -m ltima.training.evaluation.exact --resolve CASE... [--time-limit 600] [--out FILE]

For every case the expert (the default receding-horizon MILP) flies, eq. (16) is solved with
the horizon the flight's arrival allows (its step count plus one: the flight bounds the
optimum, so a longer horizon cannot help) and the flight's maneuver sequence as the incumbent
(:func:`ltima.experts.strategies.shortest_time_plan`), under a time limit per case. Each case
records its status (``optimal``: proven within the MIP gap; ``feasible``: a plan, not proven;
``no_solution``; ``expert_failed``: no flight to start from), the arrival time, the proven
lower bound on it (the solver's bound, never weaker than the shortest route around the
enlarged obstacles at top speed), the MIP gap, the horizon, the solver and its version, the
limit, the solve time and the commit, and the expert's and the random policy's arrival and
return, so anyone can score against the file without flying the MILP.

The run resumes: every solved case is appended to ``FILE.partial.jsonl`` at once, and a run
started again solves only the cases not there yet; the reference file is written when every
case is in. ``--second-pass S`` then solves the cases left ``feasible`` again with an ``S``
second limit (the hard streets' long flights: 60 s leaves gaps of 58 % or more that 300 s
closes on some), recorded per case in its ``limit``; ``--redo feasible no_solution`` takes the
cases without a plan too, and a larger ``S`` solves again what a smaller one did not prove.
``--resolve CASE...`` solves the named cases again from the current expert's flights (a faster
flight is a better incumbent) under ``--time-limit``, keeping a record where it proves more.
Only proven optima serve as the regret's reference
(:func:`ltima.training.evaluation.reference.load_exact`).

``--reach`` then tightens the file's lower bounds where branch and bound left a case unproven
(the long slaloms, whose MILP bound stays near the route's time at top speed): the first second
at which a reachability over-approximation of the model can arrive
(:mod:`ltima.experts.bound`), kept per case in ``reach_bound`` and as the ``lower_bound`` where
higher (``"bound_by": "reachability"``, the solver's in ``solver_bound``); a bound that meets
the case's arrival time proves it (``"proof": "reachability"``). Up to a gigabyte per worker
on the longest streets.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ltima.training.common.parallel import run_tasks
from ltima.training.common.provenance import commit
from ltima.training.common.suites import SUITE_VERSION, SUITES, SuiteCase, suite
from ltima.training.evaluation.evaluate import EpisodeResult, fly_suite
from ltima.training.evaluation.reference import EXACT_FILE

__all__ = ["solve_case", "build_reference", "resolve_cases", "reach_case", "tighten", "main"]


def route_bound(key: str) -> tuple[float, float]:
    """``(route length [m], its time at top speed [s])`` of case ``key``: the shortest path
    from the start to the goal disc around the enlarged obstacles, a lower bound on any flight
    (the disc's radius taken off only where no obstacle or wall reaches into the disc, so that
    every point of it sees the goal)."""
    from ltima.experts.cost_to_go import cost_to_go
    from ltima_gym.vehicle import XCELL

    sc = SuiteCase(key).scenario()
    world = sc.world
    length = float(cost_to_go(world).waypoints(np.asarray(sc.start_state)[None, :2])[0, 4])
    g = np.asarray(world.goal)
    geo = world.geometry
    near = geo.n and bool((np.maximum(geo.lo[:, :2] - g[:2], 0) ** 2
                           + np.maximum(g[:2] - geo.hi[:, :2], 0) ** 2).sum(1).min()
                          < world.goal_radius ** 2)
    walls = abs(g[1] - geo.band[0]) < world.goal_radius or abs(g[1] - geo.band[1]) < world.goal_radius
    free = length - (0.0 if (near or walls) else world.goal_radius)
    return length, max(0.0, free) / XCELL.v_max


def solve_case(key: str, horizon: int, incumbent: list[int | None], time_limit: float
               ) -> dict[str, Any]:
    """eq. (16) for case ``key`` within ``horizon`` steps from ``incumbent``: one record of the
    reference file (without the policies' flights)."""
    from importlib.metadata import version

    from ltima.experts.strategies import PlannerConfig, shortest_time_plan
    from ltima_gym.vehicle import XCELL

    sc = SuiteCase(key).scenario()
    x = np.asarray(sc.start_state, dtype=float)
    t0 = time.perf_counter()
    plan = shortest_time_plan(XCELL, sc.world, x, x[3:], horizon, PlannerConfig(),
                              time_limit=time_limit, incumbent=incumbent)
    solve_time = time.perf_counter() - t0
    length, route_time = route_bound(key)
    bound = route_time
    if plan.bound is not None:  # the solver's proven bound, also where it found no plan
        bound = max(bound, plan.bound)
    if plan.arrival_time is not None:
        bound = min(bound, plan.arrival_time)
    return {"case": key, "status": plan.status, "arrival_time": plan.arrival_time,
            "lower_bound": bound, "gap": plan.gap, "route_length": length, "horizon": horizon,
            "solver": f"highs {version('highspy')}", "limit": {"kind": "time", "value": time_limit},
            "solve_time": solve_time, "incumbent_time": plan.incumbent_time, "nodes": plan.nodes,
            "message": plan.message, "commit": commit()}


def _flight(r: EpisodeResult) -> dict[str, Any]:
    return {"arrival_time": r.arrival_time if r.success else None,
            "return": r.episode_return, "success": r.success}


def _run_appending(fn: Callable[..., dict[str, Any]], tasks: list[tuple], partial: Path,
                   workers: int, done: dict[str, dict], say: Callable[[dict], str]) -> None:
    """Run ``fn`` on ``tasks`` in ``workers`` processes, appending each record to ``partial`` at
    once (the resume file) and to ``done``, and printing ``say(record)``."""
    with partial.open("a") as fh:
        for i, rec in enumerate(run_tasks(fn, tasks, workers), 1):
            fh.write(json.dumps(rec) + "\n")
            fh.flush()
            done[rec["case"]] = rec
            print(f"[{i}/{len(tasks)}] {rec['case']}: {say(rec)}", flush=True)


def _solve_all(tasks: list[tuple], partial: Path, workers: int, done: dict[str, dict]) -> None:
    """Solve ``tasks`` (:func:`solve_case`'s arguments), resumably (:func:`_run_appending`)."""
    _run_appending(solve_case, tasks, partial, workers, done,
                   lambda r: f"{r['status']} {r['arrival_time']} s (bound "
                             f"{r['lower_bound']:.2f} s, {r['solve_time']:.1f} s)")


def _read(partial: Path) -> dict[str, dict]:
    done: dict[str, dict] = {}
    if partial.is_file():
        for line in partial.read_text().splitlines():
            rec = json.loads(line)
            done[rec["case"]] = rec
    return done


def proves_more(new: dict[str, Any], old: dict[str, Any]) -> bool:
    """Whether record ``new`` of a case says more than ``old``: a proof, or a plan no slower
    with a higher bound, or a faster plan with a bound no lower."""
    if old["status"] == "optimal":
        return False
    if new["status"] == "optimal":
        return True
    t_new, t_old = new["arrival_time"] or math.inf, old["arrival_time"] or math.inf
    b_new, b_old = new["lower_bound"], old["lower_bound"]
    return (t_new <= t_old and b_new > b_old) or (t_new < t_old and b_new >= b_old)


def _policy_flights(cases: Sequence[SuiteCase], workers: int
                    ) -> tuple[dict[str, EpisodeResult], dict[str, EpisodeResult]]:
    """The expert's and the random policy's flights over ``cases``, by case key."""
    expert = {r.case: r for r in fly_suite("milp", list(cases), workers, progress=False)}
    rand = {r.case: r for r in fly_suite("random", list(cases), workers, progress=False)}
    return expert, rand


def _task(key: str, flight: EpisodeResult, limit: float) -> tuple:
    """:func:`solve_case`'s arguments from the expert's flight: the horizon its arrival allows
    (its steps plus one) and its maneuver sequence as the incumbent."""
    from ltima_gym.vehicle import XCELL

    assert flight.arrival_time is not None
    horizon = int(math.ceil(flight.arrival_time / XCELL.dt - 1e-9)) + 1
    return (key, horizon, [None if ch == 0 else ch - 1 for ch in flight.choices], limit)


def resolve_cases(data: dict, keys: Sequence[str], time_limit: float, workers: int
                  ) -> list[str]:
    """Solve eq. (16) again for the cases ``keys`` of reference ``data`` from the current
    expert's flights (a faster flight is a better incumbent) under ``time_limit`` [s], in
    place: a new record replaces the case's where it proves more (:func:`proves_more`), its
    lower bound never below the reachability bound the case holds. Returns the replaced keys."""
    unknown = sorted(set(keys) - set(data["cases"]))
    if unknown:
        raise ValueError(f"not cases of the reference: {', '.join(unknown)}")
    expert = {r.case: r for r in fly_suite("milp", [SuiteCase(k) for k in keys], workers,
                                           progress=False)}
    tasks = [_task(k, expert[k], time_limit) for k in keys
             if expert[k].success and expert[k].arrival_time is not None]
    replaced = []
    for new in run_tasks(solve_case, tasks, workers):
        key = new.pop("case")
        old = data["cases"][key]
        if old.get("reach_bound") is not None:
            _raise_by_reach(new, old["reach_bound"])
        print(f"{key}: {new['status']} {new['arrival_time']} s, bound {new['lower_bound']:g} s "
              f"(was {old['status']} {old.get('arrival_time')} s, {old['lower_bound']:g} s)",
              flush=True)
        if proves_more(new, old):
            data["cases"][key] = {**new, "expert": old["expert"], "random": old["random"]}
            replaced.append(key)
    return replaced


def build_reference(suite_name: str, time_limit: float, workers: int, out: Path,
                    second_pass: float | None = None,
                    redo: Sequence[str] = ("feasible",)) -> dict:
    """Solve (or resume) the reference of ``suite_name``; returns the file's content. With
    ``second_pass`` [s], the cases left with a status in ``redo`` (default ``feasible``: a
    plan, no proof) are solved again under that limit (resumable too, in
    ``FILE.pass2.jsonl``, where a case solved under a smaller limit is solved again), and the
    best record of a case is kept (:func:`proves_more`)."""

    cases = suite(suite_name)
    expert, rand = _policy_flights(cases, workers)
    partial = out.with_name(out.name + ".partial.jsonl")
    done = _read(partial)

    def task(key: str, limit: float) -> tuple:
        return _task(key, expert[key], limit)

    _solve_all([task(c.key, time_limit) for c in cases if c.key not in done
                and expert[c.key].success and expert[c.key].arrival_time is not None],
               partial, workers, done)
    if second_pass is not None:
        partial2 = out.with_name(out.name + ".pass2.jsonl")
        lines = [json.loads(line) for line in partial2.read_text().splitlines()] \
            if partial2.is_file() else []
        solved = {(r["case"], r["limit"]["value"]) for r in lines}
        for rec in lines:  # the best of every pass
            first = done.get(rec["case"])  # None only if the first pass's file was removed
            if first is None or proves_more(rec, first):
                done[rec["case"]] = rec
        again: dict[str, dict] = {}
        _solve_all([task(c.key, second_pass) for c in cases if c.key in done
                    and done[c.key]["status"] in redo and (c.key, second_pass) not in solved
                    and done[c.key].get("limit", {}).get("value", 0) < second_pass],
                   partial2, workers, again)
        for key, rec in again.items():
            if proves_more(rec, done[key]):
                done[key] = rec
    records = {}
    for c in cases:
        rec = dict(done.get(c.key) or {"status": "expert_failed", "arrival_time": None,
                                       "lower_bound": route_bound(c.key)[1]})
        rec.pop("case", None)
        rec["expert"], rec["random"] = _flight(expert[c.key]), _flight(rand[c.key])
        records[c.key] = rec
    data = {"suite_version": SUITE_VERSION, "suite": suite_name, "time_limit": time_limit,
            "commit": commit(), "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "cases": records}
    if second_pass is not None:
        data["second_pass"] = {"time_limit": second_pass,
                               "of": "cases the first pass left unproven, solved again under a "
                                     "larger limit (each record's limit and commit say which)",
                               "cases": sorted(k for k, v in records.items()
                                               if v.get("limit", {}).get("value", time_limit)
                                               != time_limit)}
    return data


def reach_case(key: str, t_cap: float) -> dict[str, Any]:
    """The reachability bound of case ``key`` (:func:`ltima.experts.bound.reach_bound`) up to
    ``t_cap`` [s]: one line of the tightening pass."""
    from ltima.experts.bound import METHOD, reach_bound
    from ltima_gym.vehicle import XCELL

    sc = SuiteCase(key).scenario()
    b = reach_bound(XCELL, sc.world, np.asarray(sc.start_state, dtype=float), t_cap)
    return {"case": key, "bound": b.bound, "arrived": b.arrived, "t_cap": t_cap,
            "cells": list(b.cells), "seconds": b.seconds, "method": METHOD, "commit": commit()}


def _reachable(key: str) -> bool:
    band = SuiteCase(key).scenario().world.geometry.band
    return bool(math.isfinite(band[0]) and math.isfinite(band[1]))


def tighten(data: dict, workers: int, partial: Path, compute: bool = True) -> int:
    """Raise the lower bound of every case of reference ``data`` left unproven by reachability
    (:func:`reach_case`, up to its arrival time, else the expert's), in place; resumable (every
    bound appended to ``partial`` at once). A bound that meets the arrival time proves it
    optimal (``"proof": "reachability"``); ``compute=False`` applies only the bounds already in
    ``partial``. Lines of another relaxation (:data:`ltima.experts.bound.METHOD`) are computed
    again; a case keeps the highest of its bounds (every relaxation's is valid). Returns how
    many bounds rose."""
    from ltima.experts.bound import METHOD

    done = {k: v for k, v in _read(partial).items() if v.get("method", "samples") == METHOD}
    todo = []
    for key, rec in data["cases"].items():
        cap = rec.get("arrival_time") or rec.get("expert", {}).get("arrival_time")
        if compute and rec["status"] != "optimal" and key not in done and cap and _reachable(key):
            todo.append((key, float(cap)))
    _run_appending(reach_case, todo, partial, workers, done,
                   lambda r: f"no arrival before {r['bound']:g} s ({r['seconds']:.0f} s)")
    raised = 0
    for key, line in done.items():
        rec = data["cases"].get(key)
        if rec is None or rec["status"] == "optimal":
            continue
        held = rec.get("reach_bound")
        if held is not None and held["bound"] > line["bound"]:
            continue  # (a stronger relaxation's bound, or a higher cap's, is kept)
        raised += _raise_by_reach(rec, {k: line[k] for k in (
            "bound", "arrived", "t_cap", "cells", "seconds", "method", "commit")})
    return raised


def _raise_by_reach(rec: dict[str, Any], reach: dict[str, Any]) -> bool:
    """Keep reachability bound ``reach`` in record ``rec``; raise its lower bound to it where
    higher (the solver's kept in ``solver_bound``), and prove it where the bound meets the
    arrival. Returns whether the bound rose."""
    rec["reach_bound"] = reach
    rose = reach["bound"] > rec["lower_bound"]
    if rose:
        rec.setdefault("solver_bound", rec["lower_bound"])  # what branch and bound proved
        rec["lower_bound"], rec["bound_by"] = reach["bound"], "reachability"
    t = rec.get("arrival_time")
    if t is not None and rec["lower_bound"] >= t - 1e-9:
        rec["status"], rec["proof"] = "optimal", "reachability"
    return rose


def refresh_flights(data: dict, workers: int) -> list[str]:
    """Fly the current expert and the random policy over the reference's cases again and put
    their flights in its records (a change of the expert changes them, not eq. 16's solves,
    which the flight only starts); the file's ``flights`` says which commit flew them. A case
    whose solve had no plan takes its arrival from the expert (the results page's unproven
    table), so its certified gap moves with it. Returns the cases whose expert arrival moved."""
    expert, rand = _policy_flights([SuiteCase(k) for k in data["cases"]], workers)
    moved = []
    for key, rec in data["cases"].items():
        new = _flight(expert[key])
        if new["arrival_time"] != rec.get("expert", {}).get("arrival_time"):
            moved.append(key)
        rec["expert"], rec["random"] = new, _flight(rand[key])
    data["flights"] = {"commit": commit(),
                       "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    return moved


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m ltima.training.evaluation.exact",
                                description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--suite", choices=SUITES, default="all")
    p.add_argument("--time-limit", type=float, default=60.0, help="per case [s]")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, default=EXACT_FILE)
    p.add_argument("--second-pass", type=float, default=None, metavar="SECONDS",
                   help="solve the cases left feasible (or --redo) again with this limit [s]")
    p.add_argument("--redo", nargs="+", default=["feasible"],
                   choices=["feasible", "no_solution"],
                   help="the statuses the second pass solves again (default: feasible)")
    p.add_argument("--reach", action="store_true",
                   help="tighten the lower bounds of the reference FILE (--out) left unproven "
                        "by reachability (ltima.experts.bound), resumable in FILE.reach.jsonl")
    p.add_argument("--resolve", nargs="+", metavar="CASE", default=None,
                   help="solve these cases of the reference FILE (--out) again from the "
                        "current expert's flights under --time-limit; kept where they prove "
                        "more")
    p.add_argument("--flights", action="store_true",
                   help="fly the current expert and random policy over the reference FILE "
                        "(--out) again and store their flights (no solve)")
    args = p.parse_args(argv)
    if args.flights or args.reach or args.resolve:
        if not args.out.is_file():
            p.error(f"--flights, --reach and --resolve update an existing reference; "
                    f"{args.out} is not a file")
    if args.resolve:
        if not (math.isfinite(args.time_limit) and args.time_limit > 0):
            p.error(f"--time-limit must be a number of seconds > 0, got {args.time_limit}")
        data = json.loads(args.out.read_text())
        try:
            replaced = resolve_cases(data, args.resolve, args.time_limit, args.workers)
        except ValueError as err:
            p.error(str(err))
        args.out.write_text(json.dumps(data, indent=1) + "\n")
        print(f"wrote {args.out}: {len(replaced)} of {len(args.resolve)} cases replaced")
        return 0
    if args.flights:
        data = json.loads(args.out.read_text())
        moved = refresh_flights(data, args.workers)
        args.out.write_text(json.dumps(data, indent=1) + "\n")
        print(f"wrote {args.out}: the flights of {len(data['cases'])} cases, the expert's "
              f"arrival moved on {len(moved)}")
        return 0
    if args.reach:
        data = json.loads(args.out.read_text())
        raised = tighten(data, args.workers, args.out.with_name(args.out.name + ".reach.jsonl"))
        args.out.write_text(json.dumps(data, indent=1) + "\n")
        proven = sum(v["status"] == "optimal" for v in data["cases"].values())
        print(f"wrote {args.out}: {raised} bounds raised, {proven}/{len(data['cases'])} proven")
        return 0
    if args.second_pass is not None and not (math.isfinite(args.second_pass)
                                             and args.second_pass > 0):
        p.error(f"--second-pass must be a number of seconds > 0, got {args.second_pass}")
    data = build_reference(args.suite, args.time_limit, args.workers, args.out,
                           args.second_pass, args.redo)
    args.out.write_text(json.dumps(data, indent=1) + "\n")
    statuses = [v["status"] for v in data["cases"].values()]
    proven = statuses.count("optimal")
    print(f"wrote {args.out}: {proven}/{len(statuses)} proven optimal, "
          f"{statuses.count('feasible')} feasible only")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
