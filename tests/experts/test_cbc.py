"""CBC as a first-class backend (both builds) and SCIP beside it: a hard time limit, the
solution checked against the model, the bound and gap read back, and a clear error where a
backend is not installed."""

from __future__ import annotations

import sys
import time

import numpy as np
import pulp
import pytest

from ltima.experts import cbc, solvers
from ltima.experts.solvers import require_backend, solve
from ltima.experts.strategies import PlannerConfig, receding_horizon_plan
from ltima_gym import XCELL, paper_scenario


def _knapsack(n: int = 40, seed: int = 0) -> pulp.LpProblem:
    rng = np.random.default_rng(seed)
    w, v = rng.integers(10, 60, n), rng.integers(10, 60, n)
    prob = pulp.LpProblem("knap", pulp.LpMinimize)
    x = [prob.add_variable(f"x{i}", 0, 1, cat=pulp.LpBinary) for i in range(n)]
    prob += 7.5 - pulp.lpSum(int(v[i]) * x[i] for i in range(n))  # a constant in the objective
    prob += pulp.lpSum(int(w[i]) * x[i] for i in range(n)) <= int(w.sum() // 2)
    return prob


EXTRAS = {"cbc-current": "cbcbox", "scip": "pyscipopt"}


@pytest.mark.parametrize("backend", ["cbc", "cbc-current", "scip"])
def test_every_backend_proves_the_optimum_highs_proves_with_its_bound_and_gap(backend):
    if backend in EXTRAS:
        pytest.importorskip(EXTRAS[backend], reason=f"the extra for {backend} is not installed")
    ref = solve(_knapsack(), "highs", time_limit=60)
    got = solve(_knapsack(), backend, time_limit=60)
    assert ref.status == got.status == "optimal"
    assert got.objective == pytest.approx(ref.objective, abs=1e-6)
    assert got.bound == pytest.approx(got.objective, abs=1e-3)  # the constant counted
    assert got.gap is not None and got.gap < 1e-3


def test_a_cbc_that_does_not_stop_is_killed_within_1_2x_its_limit(tmp_path, monkeypatch):
    stuck = tmp_path / "cbc"
    stuck.write_text("#!/bin/sh\nexec sleep 30\n")
    stuck.chmod(0o755)
    monkeypatch.setattr(cbc, "cbc_binary", lambda backend: str(stuck))
    t0 = time.perf_counter()
    out = cbc.run_cbc(_knapsack(), "cbc", 0.5, 1e-4, None, 1, None)
    elapsed = time.perf_counter() - t0
    assert out.status == "no_solution" and out.stopped_by == "time"
    assert "killed" in out.message
    assert elapsed <= cbc.KILL_FACTOR * 0.5 + 0.25  # (+ writing the model)


def test_cbc_stays_within_1_2x_its_limit_on_a_hard_model():
    from ltima_gym.hard_set import hard_scenarios

    sc = hard_scenarios()["slalom-4"]
    x = np.array(sc.start_state)
    cfg = PlannerConfig(horizon=10, backend="cbc", time_limit=0.3, node_limit=None)
    t0 = time.perf_counter()
    plan = receding_horizon_plan(XCELL, sc.world, x, x[3:], cfg)
    assert time.perf_counter() - t0 <= cbc.KILL_FACTOR * 0.3 + 1.0  # (+ building the model)
    assert plan.status != "infeasible", plan.message  # the state is feasible (test_hardening)


def test_a_cbc_point_that_violates_the_model_is_an_error_never_a_plan(monkeypatch):
    prob = _knapsack()

    def wrong(prob, *args, **kwargs):  # a solver that says "optimal" of an infeasible point
        for v in prob.variables():
            v.varValue = 1.0
        prob.assignStatus(pulp.LpStatusOptimal, pulp.LpSolutionOptimal)
        return cbc._outcome(prob, "Result - Optimal solution found\n", 1.0, None, False)

    monkeypatch.setattr(solvers, "run_cbc", wrong)
    out = solve(prob, "cbc")
    assert out.status == "error" and "violates the model" in out.message


def test_a_backend_that_is_not_installed_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "cbcbox", None)  # import cbcbox fails
    monkeypatch.setitem(sys.modules, "pyscipopt", None)
    solvers._installed.cache_clear()
    try:
        with pytest.raises(ValueError, match=r"pip install 'ltima-gym\[cbc\]'"):
            PlannerConfig(backend="cbc-current")
        with pytest.raises(ValueError, match=r"pip install 'ltima-gym\[scip\]'"):
            PlannerConfig(backend="scip")
        with pytest.raises(ValueError, match="unknown solver backend 'gurobi'"):
            require_backend("gurobi")
    finally:
        solvers._installed.cache_clear()


@pytest.mark.parametrize("backend", ["cbc", "cbc-current", "scip"])
def test_the_paper_scenarios_first_decision_is_the_same_with_every_backend(backend):
    if backend in EXTRAS:
        pytest.importorskip(EXTRAS[backend], reason=f"the extra for {backend} is not installed")
    sc = paper_scenario("paper5")
    x = np.asarray(sc.start_state, float)
    ref = receding_horizon_plan(XCELL, sc.world, x, x[3:], PlannerConfig(time_limit=30))
    got = receding_horizon_plan(XCELL, sc.world, x, x[3:],
                                PlannerConfig(backend=backend, time_limit=30))
    assert ref.status == got.status == "optimal"
    assert got.maneuvers == ref.maneuvers
    np.testing.assert_allclose(got.commands, ref.commands, atol=0.05)
