"""The receding horizon's terminal cost against hand computations, and eq. (16) with the steps
after its arrival free (the episode ends there)."""

import math

import numpy as np
import pytest

from ltima.experts.milp import Formulation, build_core, disc_radius
from ltima.experts.rows import polygon_normals
from ltima.experts.solvers import solve
from ltima.experts.strategies import elapsed_time, shortest_time_plan
from ltima.experts.terminal import (
    REACH_SIDES,
    REACH_STEPS,
    SPEED_TANGENTS,
    cost_to_go_objective,
    reach_radius,
    speed_direction,
    speed_tangents,
)
from ltima_gym import XCELL, Box, Street, World

R2 = math.sqrt(2.0)
V_MAX = XCELL.v_max


def _terminal(world: World, state, horizon: int = 1, dynamic: bool = True,
              speed_weight: float = 0.0, psi: bool = False):
    """Solve the receding-horizon model with the cost-to-go terminal; (p_T, v_T, theta) and,
    with ``psi``, the speed term's value (None where it is off)."""
    x = np.asarray(state, dtype=float)
    f = build_core(Formulation(XCELL, world, x, x[3:], horizon))
    cost_to_go_objective(f, elapsed_time(f), dynamic=dynamic, speed_weight=speed_weight)
    result = solve(f.prob, "highs", 30.0)
    assert result.status == "optimal"
    values = f.values()["states"][-1]
    variables = f.prob.variablesDict()
    theta = variables["ctg_time"].varValue
    if psi:
        term = variables.get("ctg_speed")
        return values[:2], values[3:5], theta, None if term is None else term.varValue
    return values[:2], values[3:5], theta


def _polygonal(d, sides: int = 16) -> float:
    return float(np.max(polygon_normals(sides) @ np.asarray(d)))


def test_the_route_term_is_the_two_corner_path_at_top_speed():
    # one box enlarged to [10, 30] x [-10, 10], goal at (40, 0) behind it: from the west the
    # shortest path bends at two corners, (10, +-10) then (30, +-10), then 10 sqrt 2 to the goal
    world = World(goal=(40.0, 0.0, 0.0), obstacles=(Box((15, -5, -100), (25, 5, 100)),))
    p, v, theta = _terminal(world, [-20.0, 1.0, 0.0, 8.0, 0.0, 0.0])
    rest = 20.0 + 10.0 * R2  # corner to corner, then to the goal
    by_hand = min(_polygonal(p - np.array([10.0, s])) + rest for s in (10.0, -10.0)) / V_MAX
    assert p[0] < 10.0  # still west of the box: the goal is out of sight
    assert theta == pytest.approx(by_hand, abs=1e-6)


def test_the_speed_term_is_the_time_to_top_speed_charged_at_its_weight():
    # the two-corner world, from the west at 4 m/s: the first node is a corner whose next hop is
    # the other corner (not the goal), so the term is on, along the direction to that corner
    world = World(goal=(40.0, 0.0, 0.0), obstacles=(Box((15, -5, -100), (25, 5, 100)),))
    x0 = [-20.0, 1.0, 0.0, 4.0, 0.0, 0.0]
    e = speed_direction(world, np.array(x0))
    assert e is not None and e[0] > 0.9
    weight = 0.25
    p, v, theta, psi = _terminal(world, x0, speed_weight=weight, psi=True)
    a = min(disc_radius(m, math.cos(math.pi / 16)) for m in XCELL.modes)  # the plan's disc
    assert 2.9 < a < 3.0

    def g(w):
        return weight * (V_MAX - w) ** 2 / (2 * a * V_MAX)

    # the rows are g's tangents at SPEED_TANGENTS (by hand: value and slope there)
    for (c, slope), t in zip(speed_tangents(XCELL, 16, weight), SPEED_TANGENTS):
        w = t * V_MAX
        assert c + slope * w == pytest.approx(g(w))
        assert slope == pytest.approx(-weight * (V_MAX - w) / (a * V_MAX))
    w = float(e @ v)
    assert psi == pytest.approx(max(c + s * w for c, s in speed_tangents(XCELL, 16, weight)))
    assert psi <= g(w) + 1e-9 and psi >= g(w) - 0.15  # below g, within the tangents' sag
    rest = 20.0 + 10.0 * R2
    route = min(_polygonal(p - np.array([10.0, s])) + rest for s in (10.0, -10.0)) / V_MAX
    assert theta == pytest.approx(route + psi, abs=1e-6)  # the route's time plus the term


def test_the_speed_term_is_off_where_the_route_turns_into_the_goal():
    # west of the box the first node is a corner two hops from the goal: on; past the box's
    # west face, its east corner is the goal's last corner: off; in sight of the goal: off
    world = World(goal=(40.0, 0.0, 0.0), obstacles=(Box((15, -5, -100), (25, 5, 100)),))
    assert speed_direction(world, np.array([-20.0, 1.0, 0.0])) is not None
    assert speed_direction(world, np.array([20.0, 15.0, 0.0])) is None
    assert speed_direction(world, np.array([35.0, 15.0, 0.0])) is None
    _, _, theta, psi = _terminal(World(goal=(60.0, 0.0, 0.0), street=Street(60.0)),
                                 [0.0, 0.0, 0.0, 4.0, 0.0, 0.0], speed_weight=0.25, psi=True)
    assert psi is None  # an open street: the goal is the first node


def test_the_reach_term_prices_braking_and_turning_into_the_goal():
    # open street, flying east at 12 m/s past a goal 12 m to the north: the route's length at
    # top speed says under a second to go, the plan's own accelerations several seconds
    world = World(goal=(32.0, 12.0, 0.0), street=Street(60.0))
    p, v, theta = _terminal(world, [20.0, 0.0, 0.0, 12.0, 0.0, 0.0])
    route = _polygonal(np.array(world.goal[:2]) - p) / V_MAX
    steps = next(t for t in range(100)
                 if _polygonal(np.array(world.goal[:2]) - p - t * XCELL.dt * v, REACH_SIDES)
                 <= world.goal_radius + reach_radius(XCELL, t) + 1e-9)
    assert steps <= REACH_STEPS and steps * XCELL.dt > route + 1.0  # what the route misprices
    assert theta == pytest.approx(max(route, steps * XCELL.dt), abs=1e-6)
    # the reach radius by hand: R (dt t (t - 1) / 2 + beta t), R = 3 m/s per 1 s step (both
    # modes' disc: a_min = 3 m/s^2, the lens's smaller half-axis), beta = 1/2 for the X-Cell
    assert reach_radius(XCELL, 4) == pytest.approx(3.0 * (6 + 2), rel=1e-9)


def test_the_reach_term_stops_counting_after_reach_steps():
    # 20 m/s past a goal 10 m to the north needs 11 steps: more than it counts
    world = World(goal=(40.0, 10.0, 0.0), street=Street(60.0))
    p, v, theta = _terminal(world, [20.0, 0.0, 0.0, 20.0, 0.0, 0.0])
    goal = np.array(world.goal[:2])
    assert all(_polygonal(goal - p - t * XCELL.dt * v, REACH_SIDES)
               > world.goal_radius + reach_radius(XCELL, t) for t in range(REACH_STEPS + 1))
    assert theta == pytest.approx((REACH_STEPS + 1) * XCELL.dt, abs=1e-6)


def test_without_the_reach_term_theta_is_the_route_alone():
    world = World(goal=(40.0, 10.0, 0.0), street=Street(60.0))
    p, v, theta = _terminal(world, [20.0, 0.0, 0.0, 16.0, 0.0, 0.0], dynamic=False)
    assert theta == pytest.approx(_polygonal(np.array(world.goal[:2]) - p) / V_MAX, abs=1e-6)


def test_eq16_keeps_no_obstacle_row_after_its_arrival():
    # a wall 8 m behind the goal: arriving at speed means flying into it a step later, which
    # the episode never sees (it ends on arrival); the wall must not slow the arrival down
    start = np.array([0.0, 0.0, 0.0, 15.0, 0.0, 0.0])
    open_world = World(goal=(30.0, 0.0, 0.0), street=Street(60.0))
    walled = World(goal=(30.0, 0.0, 0.0), street=Street(60.0),
                   obstacles=(Box((43.0, -30.0, -100.0), (60.0, 30.0, 100.0)),))
    free = shortest_time_plan(XCELL, open_world, start, start[3:], 6, time_limit=60)
    plan = shortest_time_plan(XCELL, walled, start, start[3:], 6, time_limit=60)
    assert free.status == plan.status == "optimal"
    assert plan.arrival_time == free.arrival_time == 2.0
    # and the steps after it may cross the enlarged wall (x >= 38)
    assert plan.states[plan.arrival_step + 1][0] > 38.0 or plan.arrival_step == 6
