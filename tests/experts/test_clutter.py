"""The expert in clutter (issue 11): obstacle rows per obstacle-step, lazy constraint generation
against the full formulation, the Gray-coded sectors and the smoothness tie-break."""

import copy
import dataclasses

import numpy as np
import pulp

import ltima.experts.milp as milp
from ltima.experts.policy import MILPExpert
from ltima.experts.solvers import BACKENDS, require_backend, solve
from ltima.experts.strategies import (
    PlannerConfig,
    receding_horizon_plan,
    shifted_rows,
    shortest_time_plan,
)
from ltima_gym import XCELL, Box, LTIMAEnv, World, paper_scenario, random_street


def _formulation(world, state, horizon, rows="reachable", **kw):
    x = np.asarray(state, dtype=float)
    return milp.Formulation(XCELL, world, x, x[3:], horizon, obstacle_rows=rows, **kw)


def _feasible(f, fixes):
    for var, value in fixes.items():
        var.lowBound = var.upBound = value
    # PuLP passes only the variables in some row, and HiGHS answers "Empty" without rows
    f.add(f.p[1][0] + f.p[1][1] <= 1e6, "not_empty")
    f.prob += pulp.lpSum([])
    return solve(f.prob, "highs", time_limit=10).status == "optimal"


def test_reachable_rows_only_at_the_steps_that_can_meet_the_box():
    f = _formulation(World(goal=(-100, 0, 0)), [0, 0, 0, 10, 0, 0], 4)
    R = f.step_reach
    # a box between 1.5 and 1.6 step reaches ahead: steps 0 (reach R) cannot meet it
    box = Box((1.5 * R, -2.0, -100), (1.6 * R, 2.0, 100))
    world = World(goal=(-100, 0, 0), obstacles=(box,), safety_margin=0.0)
    for rows, steps in (("reachable", {1, 2, 3}), ("all", {0, 1, 2, 3}), ("lazy", set())):
        f = _formulation(world, [0, 0, 0, 10, 0, 0], 4, rows)
        milp.eq36_obstacles(f)
        assert {i for fam, k, i in f.constrained if fam == "eq36"} == steps, rows


def test_violations_name_the_obstacle_steps_a_solution_breaks():
    box = Box((1.5, 1.5, -100), (3.5, 3.5, 100))
    world = World(goal=(-100, 0, 0), obstacles=(box,), safety_margin=0.0)
    # through the box, cutting its corner (both ends clear), and beyond one face
    for p1, broken in (((5.0, 0.0), True), ((5.0, 5.1), False), ((0.0, 0.0), False)):
        f = _formulation(world, [0, 5, 0, 0, 0, 0], 1, "lazy")
        milp.eq36_obstacles(f)
        assert not f.constrained
        assert _feasible(f, {f.p[1][0]: p1[0], f.p[1][1]: p1[1]})
        assert f.violations() == ([("eq36", 0, 0)] if broken else [])
    f = _formulation(world, [0, 5, 0, 0, 0, 0], 1, "lazy")
    milp.eq36_obstacles(f)
    f.constrain("eq36", 0, 0)  # with the rows in, the corner-cutting end is infeasible
    assert not _feasible(f, {f.p[1][0]: 5.0, f.p[1][1]: 0.0})


def _street_states(n_streets: int, steps: tuple[int, ...]):
    for seed in range(n_streets):
        env = LTIMAEnv(random_street(np.random.default_rng(100 + seed), n_obstacles=8,
                                     min_gap=6))
        env.reset(seed=seed)
        expert = MILPExpert(XCELL)
        for k in range(max(steps) + 1):
            if k in steps:
                yield seed, copy.deepcopy(env)
            _, _, terminated, truncated, _ = env.step(
                expert.decide(env.state, env.previous_velocity, env.world).action)
            if terminated or truncated:
                break


def test_lazy_rows_reach_the_full_formulations_optimum_and_plans_replay_collision_free():
    full_cfg = PlannerConfig(obstacle_rows="all", time_limit=20)
    lazy_cfg = PlannerConfig(obstacle_rows="lazy", time_limit=20)
    iterated, compared, streets = 0, 0, set()
    for seed, env in _street_states(20, (0, 3)):
        full = receding_horizon_plan(XCELL, env.world, env.state, env.previous_velocity,
                                     full_cfg)
        lazy = receding_horizon_plan(XCELL, env.world, env.state, env.previous_velocity,
                                     lazy_cfg)
        assert full.status == lazy.status == "optimal", (seed, full.status, lazy.status)
        gap = 2 * full_cfg.mip_gap * max(1.0, abs(full.objective))
        assert abs(lazy.objective - full.objective) <= gap, seed
        assert lazy.n_binaries <= full.n_binaries
        iterated += lazy.iterations > 1
        compared += 1
        streets.add(seed)
        for k in range(len(lazy.maneuvers)):  # open loop in the env: the plan is executable
            _, _, terminated, _, info = env.step(lazy.action(k))
            assert not info["collided"] and info["maneuver_rejected"] == "", seed
            np.testing.assert_allclose(env.state, lazy.states[k + 1], atol=2e-3)
            if terminated:
                break
    assert len(streets) == 20 and compared >= 30
    assert iterated >= 3  # constraint generation did add rows and re-solve


def test_shifted_rows_move_each_obstacle_step_one_step_earlier():
    rows = {("eq36", 2, 0), ("eq36", 2, 1), ("eq38", 5, 4), ("safe", 3, 5)}
    assert shifted_rows(rows, 5) == {("eq36", 2, 0), ("eq38", 5, 3), ("eq38", 5, 4),
                                     ("safe", 3, 5)}


def test_sector_codes_that_name_no_sector_are_infeasible():
    # N = 20 sides: 5 bits spell 32 codes, of which 12 name no sector
    x = [0, 0, 0, 10.0, 0, 0]
    gray = {n ^ (n >> 1) for n in range(20)}
    for g in range(32):
        f = _formulation(World(goal=(100, 0, 0)), x, 2, n_sides=20, acceleration_model="v0")
        bits = f.sector_bits[1]
        assert len(bits) == 5
        assert _feasible(f, {z: (g >> k) & 1 for k, z in enumerate(bits)}) == (g in gray), g


def installed_backends() -> list[str]:
    """HiGHS, the bundled CBC, and the current CBC where the cbc extra is installed."""
    out = []
    for b in BACKENDS:
        try:
            require_backend(b)
        except ValueError:
            continue
        out.append(b)
    assert out[:2] == ["highs", "cbc"]  # the two that come with the project
    return out


def test_equally_fast_plans_give_the_same_commands():
    # eq. (16) mid-flight in paper 2: many plans arrive equally fast; without the smoothness
    # tie-break HiGHS and CBC return different zig-zags of the lateral velocity
    world = paper_scenario("paper2").world
    x = np.array([-45.506, -6.742, 0.0, -16.108, 0.056, 0.0])
    plans = [shortest_time_plan(XCELL, world, x, x[3:], 5, PlannerConfig(backend=b))
             for b in installed_backends()]
    assert all(p.status == "optimal" for p in plans)
    for other in plans[1:]:  # every backend installed here, the same commands
        assert other.arrival_time == plans[0].arrival_time
        np.testing.assert_allclose(other.commands, plans[0].commands, atol=0.05)
    lateral = np.abs(np.diff(plans[0].states[:, 4]))
    assert lateral[1:].max() < 0.1  # one lateral correction, then no wiggle
    cfg = dataclasses.replace(PlannerConfig(), obstacle_rows="all")
    again = shortest_time_plan(XCELL, world, x, x[3:], 5, cfg)
    np.testing.assert_allclose(again.commands, plans[0].commands, atol=0.05)
