"""The world's LP (:class:`ltima.experts.parametric.WorldLP`): built once, it gives from bounds
the plan a key's own LP gives at every state of a flight (the same status, objective and first
command); a key that cannot hold stays infeasible; a state it does not hold is said so."""

from __future__ import annotations

import numpy as np
import pytest

from ltima.experts.binaries import solve_key, strategy_key
from ltima.experts.milp import Formulation
from ltima.experts.parametric import WorldLP
from ltima.experts.policy import MILPExpert
from ltima.training.common.suites import SuiteCase
from ltima_gym import LTIMAEnv
from ltima_gym.hard_set import hard_scenarios


def _context(env, config) -> Formulation:
    return Formulation(env.vehicle, env.world, env.state.copy(), env.previous_velocity.copy(),
                       config.horizon, config.n_sides, config.prune)


def _flight(scenario, steps: int | None = None):
    """``(env, state, previous velocity, the expert's merged key)`` along the expert's flight."""
    env = LTIMAEnv(scenario)
    env.reset(seed=0)
    expert = MILPExpert(env.vehicle, keep_models=True)
    out, done = [], False
    while not done and (steps is None or len(out) < steps):
        state, prev = env.state.copy(), env.previous_velocity.copy()
        d = expert.decide(state, prev, env.world)
        if d.fallback is None:
            out.append((state, prev, strategy_key(d.model)))
        _, _, term, trunc, _ = env.step(d.action)
        done = term or trunc
    return env, expert.config, out


@pytest.mark.parametrize("case", ["file:slalom-3", "paper:paper1"])
def test_the_worlds_lp_gives_the_plan_of_each_states_own_lp(case):
    """slalom-3 (boxes, faces, several cost-to-go regions) and paper 1 (the split-S, the
    arrival within the horizon); each key as the expert left it and as the predictor writes
    it (no mode: the env's)."""
    env, config, states = _flight(SuiteCase(case).scenario())
    lp = WorldLP(env.vehicle, env.world, config, states[0][0])
    checked = 0
    for state, prev, key in states:
        env.state, env.previous_velocity = state, prev
        assert lp.holds(state)
        for k in (key, tuple(i for i in key if not i.startswith("b_"))):
            own = solve_key(env.vehicle, env.world, state, prev, config, k)
            ours = lp.solve(state, prev, k, _context(env, config))
            assert ours.ok == own.ok, (k, own.status, ours.status)
            if own.ok:
                assert ours.objective == pytest.approx(own.objective, rel=1e-6, abs=1e-6)
                np.testing.assert_allclose(ours.commands[0], own.commands[0], atol=1e-4)
                checked += 1
    assert checked >= len(states)  # the expert's own keys all hold
    assert len(lp.blocks) >= 2 or case == "paper:paper1"  # (the slalom crosses regions)
    if case == "paper:paper1":
        assert any(any(i.startswith("r_") for i in k) for _, _, k in states)


def test_a_key_that_cannot_hold_is_infeasible_on_the_worlds_lp_too():
    env = LTIMAEnv(SuiteCase("paper:paper3").scenario())
    env.reset(seed=0)
    config = MILPExpert(env.vehicle).config
    lp = WorldLP(env.vehicle, env.world, config, env.state)
    ctx = _context(env, config)
    for key in (("r_1",), ("f_0_s0_0", "f_0_s0_1", "safe_band_j0")):
        own = solve_key(env.vehicle, env.world, env.state, env.previous_velocity, config, key)
        ours = lp.solve(env.state, env.previous_velocity, key, ctx)
        assert not own.ok and not ours.ok
    far = env.state.copy()
    far[0] += 5000.0
    assert lp.holds(env.state) and not lp.holds(far)
    from ltima_gym.vehicle import Vehicle

    with pytest.raises(ValueError, match="planar vehicles"):
        WorldLP(Vehicle(planar=False), env.world, config, env.state)


def test_a_key_without_a_mode_is_flown_in_the_mode_the_env_schedules():
    """At 3 m/s both X-Cell modes hold the speed; the predictor's keys name none. The plan's
    first step is then the env's own (hover's envelope): flown, the state is the planned one."""
    env = LTIMAEnv(hard_scenarios()["reversal-3ms-30m"])
    env.reset(seed=0)
    config = MILPExpert(env.vehicle).config
    state, prev = env.state.copy(), env.previous_velocity.copy()
    assert len(env.vehicle.applicable_modes(float(np.hypot(*state[3:5])))) == 2
    env_b, _, states = _flight(hard_scenarios()["reversal-3ms-30m"], steps=1)
    key = tuple(i for i in states[0][2] if not i.startswith("b_"))
    lp = WorldLP(env.vehicle, env.world, config, state)
    for plan in (solve_key(env.vehicle, env.world, state, prev, config, key),
                 lp.solve(state, prev, key, _context(env, config))):
        assert plan.ok
        flown = LTIMAEnv(hard_scenarios()["reversal-3ms-30m"])
        flown.reset(seed=0)
        flown.step(plan.action(0))
        np.testing.assert_allclose(flown.state[3:5], plan.states[1][3:5], atol=1e-4)


def test_step0_bounds_are_the_lens_of_each_modes_frame_and_the_disc_below_v_floor():
    # eq. (31a-b): n . a <= beta shrink +- (alpha / |v|) n . e, e = v along the mode's axis or
    # v turned by 90 degrees; eq. (32): n . a <= a_max shrink; below v_floor the disc's radius
    import math

    from ltima.experts.milp import Step0Bounds, disc_radius, step0_bound
    from ltima.experts.strategies import PlannerConfig
    from ltima_gym import XCELL
    from ltima_gym.modes import acceleration_circles

    config = PlannerConfig()
    f = Formulation(XCELL, hard_scenarios()["chicane"].world, np.zeros(6), np.zeros(3),
                    config.horizon, config.n_sides, config.prune)
    rows = [(l, kind, n) for l in range(XCELL.n_modes) for n in range(len(f.normals))
            for kind in ("a", "b", "m")]
    at_once = Step0Bounds(XCELL, f.shrink, [(l, kind, f.normals[n]) for l, kind, n in rows])
    rng = np.random.default_rng(0)
    for speed in (0.0, 0.5 * XCELL.v_floor, XCELL.v_floor, 3.0, XCELL.v_max):
        heading = rng.uniform(-np.pi, np.pi)
        v = speed * np.array([np.cos(heading), np.sin(heading)])
        by_hand = []
        for l, kind, n in rows:
            mode = XCELL.modes[l]
            alpha, beta, along = acceleration_circles(mode)
            e = v if along else np.array([-v[1], v[0]])
            lens = alpha / speed * float(np.dot(f.normals[n], e)) if speed else 0.0
            by_hand.append(disc_radius(mode, f.shrink) if speed < XCELL.v_floor else
                           {"a": beta * f.shrink + lens, "b": beta * f.shrink - lens,
                            "m": mode.a_max * f.shrink}[kind])
        np.testing.assert_allclose(at_once(v), by_hand, rtol=1e-12, atol=1e-12)
        assert [step0_bound(f, v, *row) for row in rows] == at_once(v).tolist()  # one row each
    assert len(set(at_once(np.array([3.0, 1.0])).tolist())) > XCELL.n_modes  # the lens varies
    assert math.isclose(at_once(np.zeros(2))[0], disc_radius(XCELL.modes[0], f.shrink))
