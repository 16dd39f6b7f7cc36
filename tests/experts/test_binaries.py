"""A strategy round-trips: the MILP's solution -> its binaries (completed to every reachable
obstacle-step) -> the LP with those binaries fixed gives the same plan and objective; any other
strategy is infeasible or costs at least as much."""

from __future__ import annotations

import dataclasses

import numpy as np
import pulp
import pytest

from ltima.experts.binaries import (
    canonical,
    complete,
    decode,
    fix,
    solve_fixed,
    solve_key,
    strategy_of,
)
from ltima.experts.policy import MILPExpert
from ltima.experts.strategies import receding_horizon_model, solve_receding_horizon
from ltima.training.common.suites import SuiteCase
from ltima_gym import LTIMAEnv


def _state(key: str, steps: int):
    env = LTIMAEnv(SuiteCase(key).scenario())
    env.reset(seed=0)
    expert = MILPExpert(env.vehicle)
    for _ in range(steps):
        env.step(expert.act(None, env))
    return env, expert.config


@pytest.fixture(scope="module", params=[("paper:paper3", 0), ("file:slalom-3", 5),
                                        ("hard:2500003", 3)])
def solved(request):
    env, config = _state(*request.param)
    state, prev = env.state.copy(), env.previous_velocity.copy()
    plan, f = solve_receding_horizon(env.vehicle, env.world, state, prev, config)
    assert plan.status == "optimal" and f is not None
    added = complete(f)
    reachable = dataclasses.replace(config, obstacle_rows="reachable")

    def fresh(fixed=None):
        return receding_horizon_model(env.vehicle, env.world, state, prev, reachable,
                                      fixed=fixed)[0]

    return plan, f, added, fresh, reachable


def test_the_lp_of_the_milps_own_strategy_gives_its_plan(solved):
    plan, f, added, fresh, config = solved
    assert added > 0  # lazy rows left obstacle-steps out; the strategy speaks for them too
    assert not f.violations()
    lp = solve_fixed(fresh(), strategy_of(f), config)
    assert lp.status == "optimal" and lp.n_binaries == 0
    assert lp.objective == pytest.approx(plan.objective, rel=1e-6)
    np.testing.assert_allclose(lp.commands[0], plan.commands[0], atol=1e-4)
    assert lp.maneuvers == plan.maneuvers


def test_another_face_is_infeasible_or_costs_no_less(solved):
    plan, f, _, fresh, config = solved
    strategy = strategy_of(f)
    faces = sorted(n for n, v in strategy.items() if n.startswith("f_0_") and v == 1)
    assert faces, "step 0 keeps beyond some face of some box"
    group = faces[0].rsplit("_", 1)[0]
    other = next(f"{group}_{j}" for j in range(4) if strategy[f"{group}_{j}"] == 0)
    wrong = {**strategy, faces[0]: 0, other: 1}
    lp = solve_fixed(fresh(), wrong, config)
    assert not lp.ok or lp.objective >= plan.objective * (1 - 1e-4) - 1e-9


def test_a_strategy_must_name_every_binary_and_the_model_every_row(solved):
    plan, f, _, fresh, config = solved
    strategy = strategy_of(f)
    del strategy[next(iter(strategy))]
    with pytest.raises(ValueError, match="leaves 1 binaries free"):
        fix(fresh(), strategy)
    lazy = dataclasses.replace(config, obstacle_rows="lazy")
    env, _ = _state("paper:paper1", 0)
    model = receding_horizon_model(env.vehicle, env.world, env.state, env.previous_velocity,
                                   lazy)[0]
    with pytest.raises(ValueError, match="every reachable obstacle-step"):
        solve_fixed(model, strategy_of(f), lazy)



def test_a_strategy_built_in_as_constants_is_the_same_lp_with_fewer_columns(solved):
    plan, f, _, fresh, config = solved
    strategy = strategy_of(f)
    lp = solve_fixed(fresh(), strategy, config)
    built = fresh(strategy)  # every binary a constant: the LP itself
    assert not [v for v in built.prob.variables() if v.cat == pulp.LpInteger]
    small = solve_fixed(built, strategy, config)
    assert small.objective == pytest.approx(lp.objective, rel=1e-9, abs=1e-9)
    np.testing.assert_allclose(small.commands[0], lp.commands[0], atol=1e-6)
    assert small.maneuvers == lp.maneuvers
    full = fresh()
    assert len(built.prob.variables()) < len(full.prob.variables())
    assert len(built.prob.constraints()) < 0.6 * len(full.prob.constraints())


def test_a_canonical_key_is_free_of_the_worlds_indices_and_decodes_back(solved):
    plan, f, _, fresh, config = solved
    strategy = strategy_of(f)
    key = canonical(f, strategy, tight_only=False)
    assert not any(n.startswith(("f_", "g_")) and "_s" not in n for n in key)
    decoded = decode(key, fresh())
    assert decoded == strategy  # every binary, named back to this world's boxes and cells
    merged = canonical(f, strategy)  # only the faces something presses on
    assert set(merged) <= set(key) and len(merged) <= len(key)
    completed = decode(merged, fresh())
    assert set(completed) == set(strategy)  # the faces it left out are set by the rule
    fix(fresh(), completed)  # (names every binary)


def test_the_key_does_not_depend_on_the_order_the_world_lists_its_boxes():
    import dataclasses as dc

    from ltima.experts.strategies import solve_receding_horizon as solve

    env, config = _state("hard:2500003", 2)
    state, prev = env.state.copy(), env.previous_velocity.copy()
    keys = []
    for world in (env.world, dc.replace(env.world, obstacles=env.world.obstacles[::-1])):
        plan, f = solve(env.vehicle, world, state, prev, config)
        complete(f)
        keys.append((canonical(f, strategy_of(f), tight_only=False), plan.objective))
    assert keys[0][1] == pytest.approx(keys[1][1], rel=1e-6)
    assert keys[0][0] == keys[1][0]


def test_near_the_goal_the_model_holds_the_arrival_and_the_round_trip_still_holds():
    env = LTIMAEnv(SuiteCase("paper:paper1").scenario())
    env.reset(seed=0)
    expert = MILPExpert(env.vehicle)
    config = expert.config
    while True:
        state, prev = env.state.copy(), env.previous_velocity.copy()
        plan, f = solve_receding_horizon(env.vehicle, env.world, state, prev, config)
        if plan.arrival_step is not None:
            break
        env.step(plan.action())
    complete(f)
    reachable = dataclasses.replace(config, obstacle_rows="reachable")
    model, arrival = receding_horizon_model(env.vehicle, env.world, state, prev, reachable)
    assert arrival  # decided as the expert decides it: eq. (16)'s arrival binaries are in
    lp = solve_fixed(model, strategy_of(f), reachable)
    assert lp.objective == pytest.approx(plan.objective, rel=1e-6)
    for tight_only in (False, True):  # the binaries built in as constants, the arrival's too
        key = canonical(f, strategy_of(f), tight_only)
        assert any(item.startswith("r_") for item in key)
        by_key = solve_key(env.vehicle, env.world, state, prev, config, key)
        assert by_key.ok and by_key.n_binaries == 0
        assert by_key.objective == pytest.approx(plan.objective, rel=1e-6)


def test_a_merged_key_solves_to_the_milps_plan_with_the_faces_it_left_out_found_lazily(solved):
    plan, f, _, fresh, config = solved
    strategy = strategy_of(f)
    merged = canonical(f, strategy)
    full = canonical(f, strategy, tight_only=False)
    assert len(merged) < len(full)  # faces nothing presses on were left out of the key
    env_state = f.x_init
    lp = solve_key(f.vehicle, f.world, env_state, f.previous_velocity, config, merged)
    assert lp.ok and lp.n_binaries == 0
    assert lp.objective == pytest.approx(plan.objective, rel=1e-6)
    np.testing.assert_allclose(lp.commands[0], plan.commands[0], atol=1e-4)
    # the plan keeps every reachable obstacle-step's rows, those it was not built with too
    model = fresh()
    assert lp.constrained < {key for key in _reachable(model)}


def _reachable(model):
    out = set()
    for family, (_, _, steps, extra) in model._families.items():
        out |= {(family, k, i) for k, i in model.reachable_steps(steps, extra)}
    return out


def test_a_key_that_cannot_hold_at_a_state_gives_no_plan():
    env, config = _state("paper:paper3", 0)  # far from the goal: no arrival within the horizon
    plan = solve_key(env.vehicle, env.world, env.state, env.previous_velocity, config,
                     ("r_1",))
    assert not plan.ok
    bad_face = ("f_0_s0_0", "f_0_s0_1")  # two faces of one obstacle-step
    plan = solve_key(env.vehicle, env.world, env.state, env.previous_velocity, config,
                     bad_face + ("safe_band_j0",))
    assert not plan.ok


def test_the_terminal_left_to_the_lp_and_rounded_gives_a_certified_plan_no_better_than_milp(
        solved):
    plan, f, _, _, config = solved
    key = canonical(f, strategy_of(f))
    wrong = tuple(i for i in key if not i.startswith(("ctg_", "safe_band"))) + (
        "ctg_cell_r7", "safe_band_j0")  # a terminal the plan does not end in
    rounded = solve_key(f.vehicle, f.world, f.x_init, f.previous_velocity, config, wrong,
                        round_terminal=True)
    assert rounded.ok and rounded.n_binaries == 0
    assert rounded.objective >= plan.objective * (1 - 1e-6) - 1e-9  # a point of the MILP
    assert rounded.objective == pytest.approx(plan.objective, rel=0.05)


def test_a_key_shifted_a_step_names_the_same_boxes_at_the_next_state():
    from ltima.experts.binaries import shift_key
    from ltima.experts.milp import Formulation

    env, config = _state("hard:2500003", 3)
    state, prev = env.state.copy(), env.previous_velocity.copy()
    plan, f = solve_receding_horizon(env.vehicle, env.world, state, prev, config)
    complete(f)
    key = canonical(f, strategy_of(f), tight_only=False)
    env.step(plan.action())
    after = Formulation(env.vehicle, env.world, env.state, env.previous_velocity,
                        config.horizon)
    shifted = shift_key(key, f, after)
    before_box = {r: k for k, r in f.box_ranks().items()}
    after_box = {r: k for k, r in after.box_ranks().items()}
    moved = {(int(i.split("_")[1]), before_box[int(i.split("_s")[1].split("_")[0])],
              i.rsplit("_", 1)[1]) for i in key if i.startswith("f_")}
    for item in shifted:
        assert item.startswith(("f_", "g_", "d_", "r_")), item  # no terminal choice is kept
        if item.startswith("f_"):
            i, rank, face = item.split("_")[1], item.split("_s")[1].split("_")[0], item[-1]
            assert (int(i) + 1, after_box[int(rank)], face) in moved
    assert any(i.startswith("f_") for i in shifted)
    lp = solve_key(env.vehicle, env.world, env.state, env.previous_velocity, config, shifted,
                   round_terminal=True)
    assert lp.ok  # the rest of the last plan still flies from where it led
