"""The reference generator's second pass: the cases left feasible solved again under a larger
limit, resumable, and its record kept only where it proves more."""

import json
from types import SimpleNamespace

import pytest

from ltima.experts.bound import METHOD
from ltima.training.common.suites import suite
from ltima.training.evaluation import exact


def _fake(monkeypatch, calls):
    def fly_suite(spec, cases, workers, progress=False):
        return [SimpleNamespace(case=c.key, success=True, arrival_time=10.0, choices=[0] * 10,
                                episode_return=90.0 if spec == "milp" else -100.0)
                for c in cases]

    def solve_case(key, horizon, incumbent, limit):
        calls.append((key, limit))
        proven = limit > 100 and key.endswith("1")  # the second pass proves paper1 only
        slow = limit > 100 and key.endswith("2")    # and finds a worse plan for paper2
        status = "optimal" if proven or (limit < 100 and key.endswith("3")) else "feasible"
        return {"case": key, "status": status, "arrival_time": 12.0 if slow else 10.0,
                "lower_bound": 10.0 if status == "optimal" else 8.0 + limit / 300,
                "gap": 0.0, "horizon": horizon, "limit": {"kind": "time", "value": limit},
                "solve_time": 1.0, "message": ""}

    monkeypatch.setattr(exact, "fly_suite", fly_suite)
    monkeypatch.setattr(exact, "solve_case", solve_case)


def test_the_second_pass_re_solves_only_the_feasible_cases_and_keeps_what_proves_more(
        tmp_path, monkeypatch):
    calls: list = []
    _fake(monkeypatch, calls)
    out = tmp_path / "exact.json"
    data = exact.build_reference("paper", 60.0, 1, out, second_pass=300.0)
    keys = [c.key for c in suite("paper")]
    assert sorted(k for k, lim in calls if lim == 60.0) == sorted(keys)
    assert sorted(k for k, lim in calls if lim == 300.0) == sorted(k for k in keys
                                                                  if not k.endswith("3"))
    cases = data["cases"]
    assert cases["paper:paper1"]["status"] == "optimal"  # proven by the second pass
    assert cases["paper:paper1"]["limit"]["value"] == 300.0
    assert cases["paper:paper2"]["limit"]["value"] == 60.0  # a better bound, a slower plan
    assert cases["paper:paper4"]["limit"]["value"] == 300.0  # a better bound, the same plan
    assert cases["paper:paper3"]["status"] == "optimal" and cases["paper:paper3"]["limit"][
        "value"] == 60.0
    assert "paper:paper1" in data["second_pass"]["cases"]
    calls.clear()
    exact.build_reference("paper", 60.0, 1, out, second_pass=300.0)  # resumes: nothing to do
    assert calls == []


def test_a_larger_second_limit_solves_again_what_a_smaller_did_not_prove_and_redo_takes_more(
        tmp_path, monkeypatch):
    calls: list = []
    _fake(monkeypatch, calls)
    out = tmp_path / "exact.json"
    exact.build_reference("paper", 60.0, 1, out, second_pass=300.0)
    calls.clear()
    data = exact.build_reference("paper", 60.0, 1, out, second_pass=600.0)
    keys = [c.key for c in suite("paper")]
    # paper1 proven at 300 s and paper3 at 60 s are not solved again; the rest are
    assert sorted(k for k, _ in calls) == sorted(k for k in keys if not k.endswith(("1", "3")))
    assert data["cases"]["paper:paper4"]["limit"]["value"] == 600.0  # the best of all passes
    assert data["cases"]["paper:paper1"]["limit"]["value"] == 300.0


def test_proves_more_counts_a_proof_a_higher_bound_and_a_faster_plan():
    def rec(status, t, b):
        return {"status": status, "arrival_time": t, "lower_bound": b}

    assert exact.proves_more(rec("optimal", 12.0, 12.0), rec("feasible", 12.0, 9.0))
    assert not exact.proves_more(rec("feasible", 11.0, 11.0), rec("optimal", 12.0, 12.0))
    assert exact.proves_more(rec("no_solution", None, 15.0), rec("no_solution", None, 11.0))
    assert exact.proves_more(rec("feasible", 30.0, 11.0), rec("no_solution", None, 11.0))
    assert not exact.proves_more(rec("feasible", 30.0, 10.0), rec("no_solution", None, 11.0))
    assert not exact.proves_more(rec("feasible", 13.0, 10.0), rec("feasible", 12.0, 9.0))


def test_the_reach_pass_raises_bounds_proves_where_it_meets_the_arrival_and_resumes(
        monkeypatch, tmp_path):
    computed = []

    def reach_case(key, t_cap):
        computed.append(key)
        return {"case": key, "bound": {"paper:paper1": 10.0, "paper:paper2": 9.0,
                                       "paper:paper3": 5.0}[key], "arrived": True,
                "t_cap": t_cap, "cells": [1, 1, 1, 1], "seconds": 1.0, "method": METHOD,
                "commit": "x"}

    monkeypatch.setattr(exact, "reach_case", reach_case)
    rec = {"status": "feasible", "arrival_time": 10.0, "lower_bound": 7.0,
           "expert": {"arrival_time": 11.0}}
    data = {"cases": {"paper:paper1": dict(rec), "paper:paper2": dict(rec),
                      "paper:paper3": dict(rec), "paper:paper4": {**rec, "status": "optimal"}}}
    partial = tmp_path / "ref.json.reach.jsonl"
    assert exact.tighten(data, 1, partial) == 2  # paper3's 5 s is below its MILP bound
    cases = data["cases"]
    assert cases["paper:paper1"]["status"] == "optimal"  # the bound meets the arrival
    assert cases["paper:paper1"]["proof"] == "reachability"
    assert cases["paper:paper2"]["status"] == "feasible"
    assert cases["paper:paper2"]["lower_bound"] == 9.0
    assert cases["paper:paper2"]["bound_by"] == "reachability"
    assert cases["paper:paper2"]["solver_bound"] == 7.0
    assert cases["paper:paper3"]["lower_bound"] == 7.0 and "bound_by" not in cases["paper:paper3"]
    assert cases["paper:paper3"]["reach_bound"]["bound"] == 5.0
    assert sorted(computed) == ["paper:paper1", "paper:paper2", "paper:paper3"]  # not the proven
    fresh = {"cases": {"paper:paper5": dict(rec)}}
    exact.tighten(fresh, 1, partial, compute=False)  # only what the file holds: nothing
    assert "reach_bound" not in fresh["cases"]["paper:paper5"]
    again = {"cases": {k: dict(rec) for k in ("paper:paper1", "paper:paper2")}}
    computed.clear()
    exact.tighten(again, 1, partial)  # resumed from the file: nothing computed twice
    assert computed == [] and again["cases"]["paper:paper1"]["status"] == "optimal"
    stale = {**json.loads(partial.read_text().splitlines()[0]), "method": "samples"}
    other = tmp_path / "other.json.reach.jsonl"
    other.write_text(json.dumps(stale) + "\n")
    exact.tighten({"cases": {stale["case"]: dict(rec)}}, 1, other)
    assert computed == [stale["case"]]  # another relaxation's bound is computed again


def test_refreshing_the_flights_replaces_the_policies_flights_and_keeps_the_solves(
        tmp_path, monkeypatch):
    keys = [c.key for c in suite("paper")]
    data = {"cases": {k: {"status": "optimal", "arrival_time": 9.0, "lower_bound": 9.0,
                          "expert": {"arrival_time": 10.0 if k.endswith("1") else 12.0,
                                     "return": 80.0, "success": True},
                          "random": {"arrival_time": None, "return": -1.0, "success": False}}
                      for k in keys}}

    def fly_suite(spec, cases, workers, progress=False):
        return [SimpleNamespace(case=c.key, success=spec == "milp",
                                arrival_time=10.0 if spec == "milp" else None,
                                episode_return=90.0 if spec == "milp" else -100.0)
                for c in cases]

    monkeypatch.setattr(exact, "fly_suite", fly_suite)
    moved = exact.refresh_flights(data, 1)
    assert sorted(moved) == sorted(k for k in keys if not k.endswith("1"))  # 12 -> 10 s
    for rec in data["cases"].values():
        assert rec["expert"] == {"arrival_time": 10.0, "return": 90.0, "success": True}
        assert rec["random"] == {"arrival_time": None, "return": -100.0, "success": False}
        assert rec["arrival_time"] == 9.0 and rec["status"] == "optimal"  # the solve stays
    assert "commit" in data["flights"]


def test_a_weaker_relaxations_bound_does_not_replace_a_stronger_one(monkeypatch, tmp_path):
    # the case's record holds another relaxation's 9 s; the default's line says 8 s: the
    # record keeps 9 s, its line and its lower bound (every relaxation's bound is valid)
    monkeypatch.setattr(exact, "reach_case", lambda key, t_cap: {
        "case": key, "bound": 8.0, "arrived": True, "t_cap": t_cap, "cells": [1, 1, 1, 1],
        "seconds": 1.0, "method": METHOD, "commit": "x"})
    held = {"bound": 9.0, "arrived": True, "t_cap": 10.0, "cells": [1, 1, 1, 1],
            "seconds": 1.0, "method": "segments", "commit": "y"}
    rec = {"status": "feasible", "arrival_time": 10.0, "lower_bound": 9.0,
           "solver_bound": 7.0, "bound_by": "reachability", "reach_bound": dict(held)}
    data = {"cases": {"paper:paper1": rec}}
    assert exact.tighten(data, 1, tmp_path / "ref.json.reach.jsonl") == 0
    assert rec["reach_bound"] == held and rec["lower_bound"] == 9.0


def test_resolving_a_case_from_a_faster_flight_keeps_its_reach_bound_and_what_proves_more(
        monkeypatch):
    calls: list = []
    _fake(monkeypatch, calls)  # the expert flies 10 s; the solve finds 10 s, bound 8.2 s
    reach = {"bound": 9.0, "arrived": True, "t_cap": 11.0, "cells": [1, 1, 1, 1],
             "seconds": 1.0, "method": METHOD, "commit": "x"}
    old = {"status": "feasible", "arrival_time": 11.0, "lower_bound": 9.0, "solver_bound": 7.0,
           "bound_by": "reachability", "reach_bound": reach, "expert": {"arrival_time": 10.0},
           "random": {"arrival_time": None}}
    data = {"cases": {"paper:paper1": dict(old), "paper:paper2": {**old, "arrival_time": 9.5}}}
    assert exact.resolve_cases(data, ["paper:paper1", "paper:paper2"], 60.0, 1) == [
        "paper:paper1"]  # paper2's 9.5 s plan is faster than the new 10 s: kept
    new = data["cases"]["paper:paper1"]
    assert new["arrival_time"] == 10.0 and new["horizon"] == 11  # the flight's steps plus one
    assert new["lower_bound"] == 9.0 and new["solver_bound"] == 8.2 and new["reach_bound"] == reach
    assert new["expert"] == old["expert"] and data["cases"]["paper:paper2"]["arrival_time"] == 9.5
    assert sorted(calls) == [("paper:paper1", 60.0), ("paper:paper2", 60.0)]
    with pytest.raises(ValueError, match="not cases of the reference: paper:nope"):
        exact.resolve_cases(data, ["paper:nope"], 60.0, 1)
