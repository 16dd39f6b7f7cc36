"""A goal in a building's lee (the [yardstick] issue's streets): eq. (16) proves 9 s and 8 s.
Before 0.3 the default expert overflew both goals and came back (23 s and 20 s)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ltima.experts.policy import MILPExpert, fly
from ltima.experts.strategies import PlannerConfig, shortest_time_plan
from ltima_gym import XCELL, LTIMAEnv, load_scenario

DATA = Path(__file__).parents[1] / "data"
EQ16 = {"lee-middle": 9.0, "lee-north": 8.0}


@pytest.mark.parametrize("name", list(EQ16))
def test_eq16_proves_the_lee_optima(name):
    sc = load_scenario(DATA / f"{name}.json")
    x = np.asarray(sc.start_state)
    plan = shortest_time_plan(XCELL, sc.world, x, x[3:], int(EQ16[name]) + 2, time_limit=60)
    assert plan.status == "optimal" and plan.arrival_time == EQ16[name]



@pytest.mark.parametrize("name", list(EQ16))
def test_the_default_expert_arrives_within_a_second_of_eq16(name):
    expert = MILPExpert(XCELL, PlannerConfig(time_limit=30.0))  # the node budget decides
    traj = fly(LTIMAEnv(load_scenario(DATA / f"{name}.json"), max_time=60), expert)
    assert traj.arrived and not traj.collided
    assert traj.arrival_time <= EQ16[name] + 1.0


def test_the_route_terminal_alone_is_a_second_late_in_the_middle_lee():
    # what the reach term adds: the route's length at top speed does not price the braking
    cfg = PlannerConfig(terminal="route", time_limit=30.0)  # the node budget decides
    traj = fly(LTIMAEnv(load_scenario(DATA / "lee-middle.json"), max_time=60),
               MILPExpert(XCELL, cfg))
    assert traj.arrived and traj.arrival_time == EQ16["lee-middle"] + 1.0


def test_the_expert_does_not_wait_at_the_goals_last_corner():
    """Held-out street 2000096: the goal lies behind a building, past its north-east corner;
    the cells beyond that corner see the goal and cost more (the reach term), so the plans end
    at the corner. With the speed term on there, the plan that reaches the corner fastest
    waited first, and so every decision after it: the vehicle hovered for the rest of the
    episode. The term is off where the route's first node is the goal's last corner."""
    from ltima.training.common.suites import SuiteCase

    trajectory = fly(LTIMAEnv(SuiteCase("street:2000096").scenario()),
                     MILPExpert(XCELL, PlannerConfig(time_limit=30.0)))  # the budget decides
    assert trajectory.arrived and not trajectory.collided
    assert trajectory.arrival_time <= 12.0
