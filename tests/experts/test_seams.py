"""The expert treats touching boxes as one solid: no plan runs along a seam."""

from __future__ import annotations

import numpy as np

from ltima.experts.cost_to_go import cost_to_go
from ltima.experts.policy import MILPExpert, fly
from ltima_gym import XCELL, Box, LTIMAEnv, Scenario, Street, World

Z = (-100.0, 100.0)


def _box(x0, x1, y0, y1):
    return Box((x0, y0, Z[0]), (x1, y1, Z[1]))


def test_the_expert_goes_round_a_wall_of_touching_boxes_not_through_its_seam():
    """A 60 m street (margin 0) with a wall of two boxes meeting at y = 0 across 50 of it: the
    way is the 10 m gap at the north wall. The env reports a seam crossing as a collision, so an
    arrival without one is a plan that went round."""
    world = World(goal=(90.0, 0.0, 0.0), street=Street(60.0), safety_margin=0.0,
                  obstacles=(_box(40, 50, -30, 0), _box(40, 50, 0, 20)))
    ctg = cost_to_go(world)
    route = ctg.path(np.array([0.0, 0.0]))
    assert route[:, 1].max() >= 20.0  # the route to the goal rounds the wall's end
    env = LTIMAEnv(Scenario("seam-wall", world, np.array([0.0, 0, 0, 10.0, 0, 0])))
    traj = fly(env, MILPExpert(XCELL), seed=0, max_steps=40)
    assert traj.arrived and not traj.collided
    assert traj.path()[:, 1].max() > 20.0


def test_a_goal_behind_a_closed_seam_is_out_of_reach():
    world = World(goal=(-80.0, 0.0, 0.0), street=Street(40.0), safety_margin=0.0,
                  obstacles=(_box(-50, -40, -20, 0), _box(-50, -40, 0, 20)))
    ctg = cost_to_go(world)
    assert not ctg.segments_clear(np.zeros((1, 2)), np.array([[-80.0, 0.0]]))[0]
    near = ctg.nodes[:, 0] >= -40.0  # every node on the start's side of the wall
    assert near.any() and np.isinf(ctg.cost[near]).all()
    env = LTIMAEnv(Scenario("closed", world, np.array([0.0, 0, 0, -5.0, 0, 0])))
    traj = fly(env, MILPExpert(XCELL), seed=0, max_steps=12)
    assert not traj.arrived and not traj.collided
