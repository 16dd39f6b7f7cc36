"""The expert's work budget: solves end on branch-and-bound nodes, not on the clock, so that a
decision is the same under any load; the clock is a backstop that is counted."""

from __future__ import annotations

import contextlib
import multiprocessing as mp
from pathlib import Path

import numpy as np
import pytest

from ltima.experts.policy import MILPExpert, fly
from ltima.experts.solvers import solve
from ltima.experts.strategies import PlannerConfig, shortest_time_plan
from ltima_gym import XCELL, LTIMAEnv, load_scenario
from ltima_gym.hard_set import hard_scenarios


def _hog(stop) -> None:
    while not stop.is_set():
        sum(i * i for i in range(10_000))


@contextlib.contextmanager
def busy(processes: int = 2):
    """Keep ``processes`` other processes spinning (the machine has 2 cores)."""
    stop = mp.Event()
    hogs = [mp.Process(target=_hog, args=(stop,), daemon=True) for _ in range(processes)]
    for h in hogs:
        h.start()
    try:
        yield
    finally:
        stop.set()
        for h in hogs:
            h.join()


def _decisions(traj) -> list:
    return [(s.maneuver, None if s.command is None else np.asarray(s.command).tolist())
            for s in traj.steps]


def test_a_budget_limited_flight_takes_the_same_decisions_under_load():
    sc = hard_scenarios()["slalom-3"]
    # tight, so that the budget ends some of the solves; the clock far enough off that load alone
    # never does (a 1 s backstop fired under the test's load on a 400 ms decision)
    config = PlannerConfig(node_limit=3, time_limit=10.0)
    quiet = fly(LTIMAEnv(sc), MILPExpert(XCELL, config))
    with busy():
        loaded = fly(LTIMAEnv(sc), MILPExpert(XCELL, config))
    assert any(s.extra["nodes"] >= 3 for s in quiet.steps)  # the budget did bind
    assert not any(s.extra["backstop"] for s in quiet.steps + loaded.steps)
    assert _decisions(quiet) == _decisions(loaded)
    assert quiet.arrived and quiet.arrival_time == loaded.arrival_time


def _eq16(node_limit):
    sc = load_scenario(Path(__file__).parents[1] / "data" / "lee-middle.json")
    x = np.asarray(sc.start_state, float)
    return shortest_time_plan(XCELL, sc.world, x, x[3:], 11, time_limit=60,
                              node_limit=node_limit)


def test_a_node_limit_ends_eq16_at_the_same_point_under_load_and_its_bound_holds():
    quiet = _eq16(3)
    with busy():
        loaded = _eq16(3)
    assert quiet.nodes <= 3 + 2 and not quiet.backstop  # (each lazy round takes one at least)
    assert quiet.status == loaded.status and quiet.objective == loaded.objective
    assert quiet.nodes == loaded.nodes and quiet.bound == loaded.bound
    proven = _eq16(None)
    assert proven.status == "optimal" and proven.nodes > 3  # the limit did cut it short
    assert quiet.bound is not None and quiet.bound <= proven.objective + 1e-6
    assert proven.bound is not None and proven.bound <= proven.objective + 1e-6
    assert proven.bound >= proven.objective * (1 - proven.gap) - 1e-6


def test_the_clock_backstop_is_counted_per_decision():
    config = PlannerConfig(time_limit=1e-4)
    traj = fly(LTIMAEnv("paper3"), MILPExpert(XCELL, config), max_steps=3)
    assert all(s.extra["backstop"] for s in traj.steps)
    ok = fly(LTIMAEnv("paper3"), MILPExpert(XCELL), max_steps=3)
    assert not any(s.extra["backstop"] for s in ok.steps)


@pytest.mark.parametrize("kwargs, message", [
    ({"node_limit": 1}, "node_limit must be an integer >= 2"),
    ({"node_limit": 2.5}, "node_limit must be an integer >= 2"),
    ({"lazy_rounds": 0}, "lazy_rounds must be an integer >= 1"),
])
def test_bad_budgets_are_clear_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        PlannerConfig(**kwargs)


def test_solve_rejects_a_bad_node_limit():
    import pulp

    prob = pulp.LpProblem("p", pulp.LpMinimize)
    x = prob.add_variable("x", 0, 1, cat=pulp.LpInteger)
    prob += x
    with pytest.raises(ValueError, match="node_limit must be an integer >= 1"):
        solve(prob, node_limit=0)
    assert solve(prob, node_limit=1).status == "optimal"
