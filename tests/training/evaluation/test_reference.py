"""The exact reference: loaded or refused, never silently empty; never above the expert."""

from __future__ import annotations

import json

import pytest

from ltima.training.common.paths import EXACT_FILE
from ltima.training.common.suites import SUITE_VERSION, SuiteCase
from ltima.training.evaluation.reference import load_exact


def test_a_missing_stale_or_broken_reference_is_an_error(tmp_path):
    with pytest.raises(ValueError, match="is missing"):
        load_exact(tmp_path / "exact.json")
    stale = tmp_path / "stale.json"
    stale.write_text(json.dumps({"suite_version": "0", "cases": {}}))
    with pytest.raises(ValueError, match="suite version '0'"):
        load_exact(stale)
    broken = tmp_path / "broken.json"
    broken.write_text('{"suite_version": ')
    with pytest.raises(ValueError, match="not valid JSON"):
        load_exact(broken)
    other = tmp_path / "other.json"
    other.write_text(json.dumps([1, 2]))
    with pytest.raises(ValueError, match="no 'cases'"):
        load_exact(other)


def test_the_shipped_reference_is_this_suites_and_only_proven_optima_count():
    data = json.loads(EXACT_FILE.read_text())
    assert data["suite_version"] == SUITE_VERSION
    exact = load_exact()
    proven = {k for k, v in data["cases"].items() if v["status"] == "optimal"}
    assert set(exact) == proven and len(exact) >= 239
    for key in exact:
        SuiteCase(key)  # every key names a case of the suites


def test_the_files_optima_and_bounds_are_consistent_with_its_flights():
    """Per case: the lower bound never above the optimum or the best plan, and the expert's
    recorded arrival never a step before the optimum (eq. 16 arrives inside the 16-gon
    inscribed in the goal disc at decision points, the env anywhere in the disc: on a few
    cases the flight arrives one step earlier, none more)."""
    data = json.loads(EXACT_FILE.read_text())
    early = []
    for key, v in data["cases"].items():
        if v["arrival_time"] is not None:
            assert v["lower_bound"] <= v["arrival_time"] + 1e-9, key
        if v["status"] == "optimal" and v["expert"]["arrival_time"] is not None:
            assert v["expert"]["arrival_time"] >= v["arrival_time"] - 1.0 - 1e-9, key
            early += [key] * (v["expert"]["arrival_time"] < v["arrival_time"])
    assert len(early) <= 10, early  # 9 with the expert of 2026-12-18 (5 before its speed term)
    assert sum(v["status"] == "optimal" for v in data["cases"].values()) >= 250


def test_the_proven_optimum_is_never_above_the_experts_arrival():
    """eq. (16) is the shortest time over every plan, the expert's flight among them: on a
    sample of the reference's cases the current expert never arrives earlier (cases where
    it ends a step inside the disc but outside eq. 16's 16-gon are left out)."""
    from ltima.training.evaluation.evaluate import fly_suite

    exact = load_exact()
    keys = ["paper:paper1", "paper:paper2"] + sorted(k for k in exact if k.startswith("street:"))[:4]
    flights = fly_suite("milp", [SuiteCase(k) for k in keys], progress=False, use_cache=False)
    for key, flight in zip(keys, flights):
        assert flight.success, key
        assert exact[key] <= flight.arrival_time + 1e-9, key


def test_lower_bounds_come_from_optima_and_the_files_bounds(tmp_path):
    from ltima.training.evaluation.reference import load_bounds

    path = tmp_path / "exact.json"
    path.write_text(json.dumps({"suite_version": SUITE_VERSION, "cases": {
        "a": {"status": "optimal", "arrival_time": 9.0, "lower_bound": 9.0},
        "b": {"status": "feasible", "arrival_time": 14.0, "lower_bound": 11.5},
        "c": {"status": "no_solution", "arrival_time": None, "lower_bound": 0.0}}}))
    assert load_exact(path) == {"a": 9.0}
    assert load_bounds(path) == {"a": 9.0, "b": 11.5}
