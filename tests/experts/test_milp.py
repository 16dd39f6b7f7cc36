"""The MILP: each constraint family on tiny hand-checkable cases, an exact oracle for eq. (16),
backend agreement, and plans replayed in the environment."""

import math

import numpy as np
import pulp
import pytest

import ltima.experts.milp as milp
from ltima.experts.solvers import solve
from ltima.experts.strategies import (
    PlannerConfig,
    fixed_horizon_plan,
    receding_horizon_plan,
    shortest_time_plan,
)
from ltima_gym import Box, LTIMAEnv, Street, Vehicle, World, paper_scenario, random_street

OPEN = World(goal=(-100.0, 0.0, 0.0))


def formulation(state, world=OPEN, horizon=1, prev=None, vehicle=None, model="disc"):
    x = np.asarray(state, dtype=float)
    return milp.Formulation(vehicle or Vehicle(), world, x, x[3:] if prev is None else prev,
                            horizon, acceleration_model=model)


def feasible(f, fixes):
    """Fix variables (by bounds) and ask HiGHS whether the rows added so far can hold."""
    for var, value in fixes.items():
        var.lowBound = var.upBound = value
    f.prob += pulp.lpSum([])  # objective 0
    return solve(f.prob, "highs", time_limit=10).status == "optimal"


def test_eq36_keeps_segments_out_of_boxes_no_corner_cutting():
    box = Box((1.5, 1.5, -100), (3.5, 3.5, 100))
    world = World(goal=(-100, 0, 0), obstacles=(box,), safety_margin=0.0)
    for p1, ok in (((5.0, 0.0), False), ((0.0, 0.0), True), ((5.0, 5.1), True)):
        f = formulation([0, 5, 0, 0, 0, 0], world)
        milp.eq36_obstacles(f)
        assert not world.point_collides(np.array([*p1, 0.0]))  # both ends clear...
        assert feasible(f, {f.p[1][0]: p1[0], f.p[1][1]: p1[1]}) == ok  # ...segment decides


def test_eq27_speed_polygon_is_inscribed():
    for speed, ok in ((19.5, True), (19.7, False)):  # 20 cos(pi/16) = 19.62
        f = formulation([0, 0, 0, 19.0, 0, 0], horizon=2)
        milp.eq12_mode_selection(f)
        milp.eq27_speed_max(f)
        assert feasible(f, {f.v[1][0]: speed, f.v[1][1]: 0.0}) == ok


@pytest.mark.parametrize("mode, speed, ok", [(1, 2.9, False), (1, 3.05, True), (0, 2.9, True)])
def test_eq29_minimum_speed_of_cruise(mode, speed, ok):
    # the paper's v0 model keeps a mode per step (the disc model merges them beyond step 0)
    f = formulation([0, 0, 0, 4.0, 0, 0], horizon=2, model="v0")
    milp.eq12_mode_selection(f)
    milp.eq29_speed_min(f)
    milp.eq27_speed_max(f)
    a = 2 * math.pi * 0.3  # a direction between polygon normals
    fixes = {f.v[1][0]: speed * math.cos(a), f.v[1][1]: speed * math.sin(a), f.b[1][mode]: 1}
    assert feasible(f, fixes) == ok


@pytest.mark.parametrize("v1, ok", [((12.9, 0.0), True), ((13.1, 0.0), False),
                                    ((10.0, 3.3), True), ((10.0, 3.6), False)])
def test_eq31_first_step_is_the_exact_cruise_lens(v1, ok):
    f = formulation([0, 0, 0, 10.0, 0, 0])
    milp.eq14_lti_dynamics(f)
    milp.eq31_32_acceleration(f)
    assert feasible(f, {f.v[1][0]: v1[0], f.v[1][1]: v1[1]}) == ok


@pytest.mark.parametrize("v0, v1, ok", [(15.0, 15.0, True), (14.5, 14.5, False),
                                        (14.9, 15.0, False), (15.2, 15.2, False)])
def test_eq34_35_entry_band_and_steady_flight(v0, v1, ok):
    # along +x (a polygon normal) the band is [v_in (1 - tol/2), v_in] = [14.775, 15]
    f = formulation([0, 0, 0, v0, 0, 0], horizon=3)
    assert not isinstance(f.d[1][0], float)  # split-S possible at step 1
    milp.eq34_entry_speed(f)
    milp.eq35_entry_steady(f)
    assert feasible(f, {f.v[1][0]: v1, f.v[1][1]: 0.0, f.d[1][0]: 1}) == ok


def test_eq13_maneuver_jump_and_eq14_dynamics():
    f = formulation([0, 0, 0, 15.0, 0, 0])
    assert not isinstance(f.d[0][0], float)  # entry holds at the known state
    milp.eq13_maneuver_transitions(f)
    milp.eq14_lti_dynamics(f)
    assert feasible(f, {f.d[0][0]: 1, f.p[1][0]: 10.0, f.p[1][1]: -6.5})
    f = formulation([0, 0, 0, 15.0, 0, 0])
    milp.eq13_maneuver_transitions(f)
    milp.eq14_lti_dynamics(f)
    assert not feasible(f, {f.d[0][0]: 1, f.p[1][0]: 11.0, f.p[1][1]: -6.5})
    f = formulation([0, 0, 0, 15.0, 0, 0])
    milp.eq13_maneuver_transitions(f)
    milp.eq14_lti_dynamics(f)
    # no maneuver: p1 = p0 + 2/3 v0 + 1/3 u0 with u0 = 15 -> 15
    assert feasible(f, {f.d[0][0]: 0, f.u[0][0]: 15.0, f.p[1][0]: 15.0})
    f = formulation([0, 0, 0, 15.0, 0, 0])
    milp.eq13_maneuver_transitions(f)
    milp.eq14_lti_dynamics(f)
    assert not feasible(f, {f.d[0][0]: 0, f.u[0][0]: 15.0, f.p[1][0]: 16.0})


def test_formulation_rejects_bad_input():
    with pytest.raises(ValueError, match="horizon"):
        formulation([0, 0, 0, 5.0, 0, 0], horizon=0)
    with pytest.raises(ValueError, match="sides"):
        milp.Formulation(Vehicle(), OPEN, np.zeros(6), np.zeros(3), 3, n_sides=6)
    with pytest.raises(ValueError, match="backend"):
        PlannerConfig(backend="gurobi")
    with pytest.raises(ValueError, match="6 finite"):
        formulation([0, 0, 0, math.nan, 0, 0])


SHRINK = math.cos(math.pi / 16)  # the 16-gons inscribed in every disc; one normal along +x


def _disc(mode):
    """The direction-free acceleration disc of ``mode`` (its shrunk two-circle lens's smaller
    half-axis), by hand from the circles' offset alpha and radius beta."""
    from ltima_gym.modes import acceleration_circles

    alpha, beta, _ = acceleration_circles(mode)
    return min(mode.a_min * SHRINK, beta * SHRINK - alpha,
               math.sqrt(max((beta * SHRINK) ** 2 - alpha ** 2, 0.0)))


def _oracle_max_distance(steps):
    """1-D reach from rest along +x under the MILP's documented bounds, computed by hand:
    positions integrate velocity by the trapezoid rule (the bilinear model); the velocity
    change of step 0, from rest, is hover's disc, of every later step the smaller disc of the
    two modes (the disc model merges them); the command polygon caps v+ at (2 u_max + v) / 3,
    the speed polygon at 20 cos(pi/16). A 16-gon with a normal along x bounds each by its
    inradius exactly."""
    from ltima_gym.modes import CRUISE, HOVER

    v_cap = u_cap = 20 * SHRINK
    v, p, out = 0.0, 0.0, [0.0]
    for i in range(steps):
        dv = _disc(HOVER) if i == 0 else min(_disc(HOVER), _disc(CRUISE))
        nxt = min(v + dv, v_cap, (2 * u_cap + v) / 3)
        p += 0.5 * (v + nxt)
        v = nxt
        out.append(p)
    return out


@pytest.mark.parametrize("k", [2, 4, 7])
@pytest.mark.parametrize("side", [-1, 1])
def test_eq16_arrives_exactly_at_the_oracles_reach(k, side):
    """At the arrival boundary: the goal 1 cm inside step k's reach is reached at step k, 1 cm
    beyond it at step k + 1. The MILP's arrival region is the 16-gon inscribed in the goal disc
    (less ARRIVAL_INSET, 1e-4 m), so along x it reaches (5 - 1e-4) cos(pi/16) from the goal."""
    reach = _oracle_max_distance(k + 2)
    arrive = (5.0 - 1e-4) * SHRINK
    goal = reach[k] + arrive + side * 0.01
    world = World(goal=(goal, 0.0, 0.0), goal_radius=5.0)
    plan = shortest_time_plan(Vehicle(), world, np.zeros(6), np.zeros(3), k + 2, time_limit=60)
    assert plan.status == "optimal"
    assert plan.arrival_step == (k if side < 0 else k + 1)


def test_eq16_matches_an_exact_oracle():
    reach = _oracle_max_distance(8)
    goal = reach[6] - 1.0
    assert reach[5] < goal - 5.0  # the oracle says: step 6 and not earlier
    world = World(goal=(goal, 0.0, 0.0), goal_radius=5.0)
    plan = shortest_time_plan(Vehicle(), world, np.zeros(6), np.zeros(3), 8, time_limit=60)
    assert plan.status == "optimal"
    assert plan.arrival_step == 6 and plan.arrival_time == pytest.approx(6.0)


def test_backends_agree_on_small_instances():
    sc = paper_scenario("paper3")
    x = np.array(sc.start_state)
    cfg = dict(horizon=3, time_limit=60, mip_gap=1e-9)
    a = receding_horizon_plan(Vehicle(), sc.world, x, x[3:], PlannerConfig(backend="highs", **cfg))
    b = receding_horizon_plan(Vehicle(), sc.world, x, x[3:], PlannerConfig(backend="cbc", **cfg))
    assert a.status == b.status == "optimal"
    assert a.objective == pytest.approx(b.objective, rel=1e-5, abs=1e-5)
    world = World(goal=(40.0, 0.0, 0.0), street=Street(30))
    # (the 1 s default backstop once cut CBC short on a busy machine: agreement, not real
    # time, is what this test checks)
    f_a = fixed_horizon_plan(Vehicle(), world, np.array([0, 0, 0, 6.0, 0, 0]), np.array(
        [6.0, 0, 0]), 5, PlannerConfig(backend="highs", time_limit=60))
    f_b = fixed_horizon_plan(Vehicle(), world, np.array([0, 0, 0, 6.0, 0, 0]), np.array(
        [6.0, 0, 0]), 5, PlannerConfig(backend="cbc", time_limit=60))
    assert f_a.status == f_b.status == "optimal"
    assert f_a.objective == pytest.approx(f_b.objective, abs=1e-6)


def _scenarios():
    yield from (paper_scenario(n) for n in ("paper1", "paper3", "paper5", "paper6"))
    for seed in (1, 2, 3):
        yield random_street(np.random.default_rng(seed), n_obstacles=4)


@pytest.mark.parametrize("scenario", list(_scenarios()), ids=lambda s: s.name + s.description[:0])
def test_plans_replay_exactly_and_collision_free_in_the_env(scenario):
    env = LTIMAEnv(scenario)
    env.reset(seed=0)
    plan = receding_horizon_plan(env.vehicle, env.world, env.state, env.previous_velocity)
    assert plan.ok
    for k in range(len(plan.maneuvers)):
        _, _, term, _, info = env.step(plan.action(k))
        assert info["maneuver_rejected"] == ""
        assert info["saturation"] < 1e-4
        np.testing.assert_allclose(env.state, plan.states[k + 1], atol=2e-3)
        assert not info["collided"]
        if term:
            break


def test_fixed_horizon_arrives_within_tolerance():
    world = World(goal=(60.0, 10.0, 0.0), street=Street(40))
    x = np.array([0, 0, 0, 10.0, 0, 0])
    plan = fixed_horizon_plan(Vehicle(), world, x, x[3:], 6)
    assert plan.ok
    assert np.linalg.norm(plan.states[-1][:2] - [60.0, 10.0]) <= world.goal_radius - 1e-5


def test_eq28_command_polygon():
    for cmd, ok in ((19.5, True), (19.7, False)):
        f = formulation([0, 0, 0, 10.0, 0, 0])
        milp.eq28_command_bound(f)
        assert feasible(f, {f.u[0][0]: cmd, f.u[0][1]: 0.0}) == ok


def test_eq38_maneuver_path_must_clear_boxes():
    # split-S from (0, 0) heading east at 15 m/s overshoots to about x = 26 before coming back
    for box, ok in ((Box((20.0, -4.0, -100), (24.0, 0.0, 100)), False),
                    (Box((40.0, -4.0, -100), (44.0, 0.0, 100)), True)):
        world = World(goal=(-100, 0, 0), obstacles=(box,), safety_margin=0.0)
        f = formulation([0, 0, 0, 15.0, 0, 0], world)
        milp.eq13_maneuver_transitions(f)
        milp.eq14_lti_dynamics(f)
        milp.eq37_38_maneuver_paths(f)
        assert feasible(f, {f.d[0][0]: 1}) == ok


def test_eq30_climb_acceleration_in_3d():
    veh = Vehicle(planar=False)
    for vz1, ok in ((1.9, True), (2.1, False)):
        f = formulation([0, 0, 0, 10.0, 0, 0], vehicle=veh)
        milp.eq23_30_climb(f)
        assert feasible(f, {f.v[1][2]: vz1}) == ok


def test_3d_plans_replay_exactly():
    veh = Vehicle(planar=False)
    env = LTIMAEnv(paper_scenario("paper3"), vehicle=veh)
    env.reset(seed=0)
    plan = receding_horizon_plan(veh, env.world, env.state, env.previous_velocity)
    assert plan.ok
    for k in range(len(plan.maneuvers)):
        _, _, term, _, info = env.step(plan.action(k, planar=False))
        assert info["saturation"] < 1e-4 and not info["collided"]
        np.testing.assert_allclose(env.state, plan.states[k + 1], atol=2e-3)


def test_highs_agrees_with_cbc_where_its_presolve_says_infeasible(tmp_path):
    # a lazy receding-horizon model (32-building street) that HiGHS 1.16 with all presolve
    # rules declares infeasible; solve() switches the faulty rules off (ltima/experts/solvers.py)
    import gzip
    import shutil
    from pathlib import Path

    path = tmp_path / "model.mps"
    data = Path(__file__).parents[1] / "data" / "highs_presolve_infeasible.mps.gz"
    with gzip.open(data) as src, open(path, "wb") as dst:
        shutil.copyfileobj(src, dst)
    _, prob = pulp.LpProblem.fromMPS(str(path))
    highs = solve(prob, "highs", time_limit=30)
    cbc = solve(prob, "cbc", time_limit=30)
    assert highs.status == cbc.status == "optimal"
    assert highs.objective == pytest.approx(cbc.objective, rel=1e-4)


def test_a_state_on_a_margin_corner_within_the_solvers_tolerance_still_plans():
    # in this hard street the 5th plan ends on the corner of an enlarged box, leaving the
    # vehicle 1.1e-7 m inside it (the solver's tolerance); the env allows 1e-6 m of contact, and
    # the next plan's rows on that known state must not make it "infeasible" (it did: fallback)
    from ltima.experts.policy import MILPExpert
    from ltima_gym.hard_set import hard_street

    env = LTIMAEnv(hard_street(np.random.default_rng(3000105)), max_time=120)
    env.reset(seed=0)
    expert = MILPExpert(env.vehicle, PlannerConfig(time_limit=30.0))  # the node budget decides
    for _ in range(7):
        decision = expert.decide(env.state, env.previous_velocity, env.world)
        assert decision.fallback is None, decision.fallback
        env.step(decision.action)


def _oracle_reversal_steps(v0, goal_x, dv):
    """1-D steps to arrive at ``goal_x`` < 0 from x = 0 flying +x at ``v0``: brake and fly back
    by ``dv`` per step (trapezoid positions, the speed and command polygons' caps), arriving
    inside the goal's inscribed 16-gon (its face along x at (5 - 1e-4) cos(pi/16))."""
    x, v, goal = 0.0, float(v0), goal_x + (5.0 - 1e-4) * SHRINK
    for k in range(1, 60):
        nv = max(v - dv, -20 * SHRINK, (-2 * 20 * SHRINK + v) / 3)
        x += 0.5 * (v + nv)
        v = nv
        if x <= goal:
            return k
    raise AssertionError("no arrival")


def test_paper2s_reversal_time_is_the_oracles():
    """Paper 2 (6 m/s east, the goal 100 m west): eq. (16)'s 11 s by hand. Every step, step 0's
    lens included, brakes by at most the merged disc along the velocity (the lens's half-axis
    along v is beta cos(pi/16) - alpha, the cruise disc's radius), so braking and flying back
    at that rate is optimal in 1-D: 11 steps; the modes' a_max, a looser bound, gives 10."""
    from ltima_gym.modes import CRUISE, HOVER

    sc = paper_scenario("paper2")
    v0, goal = float(sc.start_state[3]), float(sc.world.goal[0])
    exact = _oracle_reversal_steps(v0, goal, min(_disc(HOVER), _disc(CRUISE)))
    loose = _oracle_reversal_steps(v0, goal, max(HOVER.a_max, CRUISE.a_max))
    assert (loose, exact) == (10, 11)
    x = np.asarray(sc.start_state)
    plan = shortest_time_plan(Vehicle(), sc.world, x, x[3:], exact + 2, time_limit=60)
    assert plan.status == "optimal" and plan.arrival_step == exact
