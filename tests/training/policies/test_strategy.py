"""The learned strategy planner: candidates in order of probability, keys through the heads and
back, a small run that learns, and a planner that flies only what an LP certified, moves on
from a candidate that cannot hold and counts every fallback to the MILP."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from ltima.experts.binaries import PARTIAL_FREE, solve_key, solve_partial, strategy_key
from ltima.experts.policy import MILPExpert
from ltima.experts.strategies import PlannerConfig
from ltima.experts.terminal import REACH_STEPS
from ltima.training.common.suites import SuiteCase
from ltima.training.imitation.demos import generate, train_cases
from ltima.training.imitation.strategy import StrategyArgs, fit_strategy, strategy_rows
from ltima.training.policies.registry import make_policy
from ltima.training.policies.strategy import (
    Heads,
    StrategyPlanner,
    bump,
    heads_for,
    k_best,
    load_strategy,
    save_strategy,
    strategy_features,
)
from ltima_gym import XCELL, LTIMAEnv


def test_k_best_gives_the_most_probable_combinations_in_order():
    rng = np.random.default_rng(0)
    heads = [np.log(rng.dirichlet(np.ones(n))) for n in (3, 2, 4, 3)]
    got = k_best(heads, 10, per_head=4, floor=np.inf)
    every = sorted(itertools.product(*(range(len(h)) for h in heads)),
                   key=lambda c: -sum(h[i] for h, i in zip(heads, c)))
    assert got == [tuple(c) for c in every[:10]]
    assert len(set(got)) == len(got)


BUDGET_ONLY = PlannerConfig(time_limit=30.0)
"""The default planner with its node budget deciding every solve (the 1 s wall-clock backstop
cuts solves on a slow machine: the expert's labels and the planner's MILPs compared here would
then differ by the machine, not by the code)."""


def _expert_states(case: str, steps: int = 40):
    env = LTIMAEnv(SuiteCase(case).scenario())
    env.reset(seed=0)
    expert = MILPExpert(XCELL, BUDGET_ONLY, keep_models=True)
    out = []
    for _ in range(steps):
        state, prev = env.state.copy(), env.previous_velocity.copy()
        d = expert.decide(state, prev, env.world)
        out.append((env.world, state, prev, strategy_key(d.model), d))
        _, _, term, trunc, _ = env.step(d.action)
        if term or trunc:
            break
    return out


@pytest.fixture(scope="module")
def states():
    return _expert_states("hard:7")


def test_a_key_goes_through_the_heads_and_back(states):
    heads = heads_for(XCELL, PlannerConfig())
    whole = 0
    for _, _, _, key, _ in states:
        classes, ok = heads.encode(key)
        whole += ok
        if ok:
            assert heads.decode(classes) == tuple(k for k in key if not k.startswith("g_"))
    assert whole >= 0.8 * len(states)
    arrive = heads.decode(heads.encode(("r_2", "safe_band_j1", "ctg_cell_r0", "f_0_s0_1",
                                        "f_3_s1_2"))[0])
    assert arrive == ("f_0_s0_1", "r_2")  # arriving at step 2: no terminal, no later faces


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("strategies") / "d"
    generate(root, train_cases(6, kind="hard"), progress=False, strategies=True)
    x, keys, episodes, config = strategy_rows([root])
    heads = heads_for(XCELL, config)
    args = StrategyArgs(epochs=60, batch_size=32, val_fraction=0.0, seed=0)
    net, mean, std, info = fit_strategy(x, keys, episodes, heads, args)
    untrained, *_ = fit_strategy(x, keys, episodes, heads, dataclasses.replace(args, epochs=1,
                                                                                  lr=1e-9))
    return net, untrained, mean, std, heads, config, info


def test_a_small_run_learns_the_experts_strategies(trained, tmp_path):
    net, untrained, mean, std, heads, config, info = trained
    first, last = info["history"][0], info["history"][-1]  # on its training rows
    assert last["val_all_heads_right"] > first["val_all_heads_right"] + 0.1
    assert info["history"][0]["train_loss"] > 2 * info["history"][-1]["train_loss"]
    learned = StrategyPlanner(net, heads, mean, std, config, top_k=4, vehicle=XCELL)
    blank = StrategyPlanner(untrained, heads, mean, std, config, top_k=4, vehicle=XCELL)
    states = _expert_states("hard:2", 12)  # a training street it was trained on

    def feasible_top1(planner):
        return np.mean([solve_key(XCELL, w, s, p, config,
                                  planner.candidates(XCELL, w, s, p, 1)[0]).ok
                        for w, s, p, _, _ in states])

    assert feasible_top1(learned) >= 0.5 > feasible_top1(blank) + 0.2
    path = save_strategy(tmp_path / "s.pt", net, heads, mean, std, config, {"top_k": 3})
    planner = make_policy(f"strategy:{path}@2")
    assert planner.top_k == 2 and planner.repairs == 2 and load_strategy(path).top_k == 3
    assert make_policy(f"strategy:{path}@3+0").repairs == 0
    assert make_policy(str(path)).top_k == 3  # a strategy checkpoint by its path
    w, s, p, _, _ = states[0]
    np.testing.assert_allclose(planner.log_probs(strategy_features(XCELL, w, s, p, config))[0],
                               learned.log_probs(strategy_features(XCELL, w, s, p, config))[0],
                               atol=1e-5)


class _Fixed(StrategyPlanner):
    """A planner whose candidates are given."""

    def __init__(self, keys, config, repairs=0, bump=False):
        heads = Heads()
        from ltima.training.policies.strategy import StrategyNet

        net = StrategyNet(1, [s for _, s in heads.sizes()], (2,))
        super().__init__(net, heads, np.zeros(1), np.ones(1), config, top_k=len(keys),
                         vehicle=XCELL, repairs=repairs)
        self.keys = keys
        self.bump = bump  # (the given candidates in their order unless a test says otherwise)

    def candidates(self, vehicle, world, state, previous_velocity, k=None):
        return list(self.keys)


def test_the_planner_moves_on_from_a_key_that_cannot_hold_and_counts_its_fallbacks(states):
    world, state, prev, key, decision = states[3]
    env = LTIMAEnv(SuiteCase("hard:7").scenario())
    env.reset(seed=0)
    env.state, env.previous_velocity = state.copy(), prev.copy()
    config = BUDGET_ONLY
    bad = ("r_1",)  # no arrival within one step from here
    assert not solve_key(XCELL, world, state, prev, config, bad).ok
    planner = _Fixed([bad, key], config)
    action = planner.act(None, env)
    assert planner.last_rank == 1 and not planner.fell_back
    np.testing.assert_allclose(action["velocity"], decision.action["velocity"], atol=1e-3)
    stuck = _Fixed([bad, bad], config)
    action = stuck.act(None, env)
    assert stuck.fell_back and stuck.by_expert and stuck.stats["fallbacks"] == 1
    assert stuck.stats["lp_solves"] == 2 and stuck.last_rank is None
    np.testing.assert_allclose(action["velocity"], decision.action["velocity"], atol=1e-3)


def test_bump_adds_one_step_to_the_reach_count():
    assert bump(("ctg_cell_r0", "ctg_reach_t3", "f_0_s0_1")) == (
        "ctg_cell_r0", "ctg_reach_t4", "f_0_s0_1")
    assert bump((f"ctg_reach_t{REACH_STEPS}",)) == (f"ctg_reach_t{REACH_STEPS + 1}",)
    assert bump((f"ctg_reach_t{REACH_STEPS + 1}",)) is None  # (the last count: "farther")
    assert bump(("f_0_s0_1", "r_2")) is None and bump(("ctg_cell_r0", "safe_band_j1")) is None


def test_a_reach_count_one_step_short_is_tried_again_with_one_more(states):
    """The expert's key with its reach count one short cannot hold at some state of hard:7;
    the planner's next try is that key with one step more (the expert's own), in the place of
    the last candidate, and it is flown; without the bump the next candidate (which cannot
    hold either: the MILP decides)."""
    config = BUDGET_ONLY
    found = None
    for world, state, prev, key, decision in states:
        reach = [i for i in key if i.startswith("ctg_reach_t") and int(i[11:]) >= 1]
        if not reach:
            continue
        short = tuple(sorted(i if i != reach[0] else f"ctg_reach_t{int(i[11:]) - 1}"
                             for i in key))
        if not solve_key(XCELL, world, state, prev, config, short).ok:
            found = (state, prev, key, short, decision)
            break
    assert found is not None
    state, prev, key, short, decision = found
    last = ("r_1",)  # no arrival within one step from there
    planner = _Fixed([short, last], config, bump=True)
    planner._last_objective = decision.plan.objective + XCELL.dt  # (on course: not costly)
    action = planner.act(None, _at("hard:7", state, prev))
    assert planner.last_rank == 1 and not planner.fell_back and planner.stats["bumps"] == 1
    assert planner.stats["lp_solves"] == 2  # (the last candidate gave its place up)
    np.testing.assert_allclose(action["velocity"], decision.action["velocity"], atol=1e-3)
    plain = _Fixed([short, last], config)
    plain._last_objective = decision.plan.objective + XCELL.dt
    plain.act(None, _at("hard:7", state, prev))
    assert plain.fell_back and plain.stats["bumps"] == 0
    # a bumped plan that is a costly one (a first decision's, not the top candidate's) is
    # not flown: the decision goes on to the next candidates, the repairs and the MILP
    first = _Fixed([short, last], config, bump=True)
    first.act(None, _at("hard:7", state, prev))
    assert first.fell_back and first.stats["bumps"] == 1


def _at(case, state, prev):
    env = LTIMAEnv(SuiteCase(case).scenario())
    env.reset(seed=0)
    env.state, env.previous_velocity = state.copy(), prev.copy()
    return env


def test_a_key_whose_lp_cannot_hold_is_repaired_by_its_smaller_milp(states):
    """The expert's own faces and maneuvers with a wrong terminal (an arrival in one step):
    its LP is infeasible; the smaller MILP (the terminal's choices and the unnamed faces left
    to branch and bound) finds the expert's optimum with fewer binaries, and the planner flies
    it as a repair, not a fallback."""
    world, state, prev, key, decision = states[3]
    config = BUDGET_ONLY
    wrong = tuple(i for i in key if not i.startswith(PARTIAL_FREE)) + ("r_1",)
    assert not solve_key(XCELL, world, state, prev, config, wrong).ok
    plan = solve_partial(XCELL, world, state, prev, config, wrong)
    assert plan.ok and plan.objective == pytest.approx(decision.plan.objective, rel=1e-3)
    assert 0 < plan.n_binaries < decision.plan.n_binaries
    planner = _Fixed([wrong], config, repairs=1)
    planner.act(None, _at("hard:7", state, prev))
    assert planner.repaired and not planner.fell_back and planner.last_rank == 1
    assert planner.stats["repairs"] == planner.stats["repair_solves"] == 1
    assert planner.stats["fallbacks"] == 0
    none = _Fixed([wrong], config, repairs=0)
    none.act(None, _at("hard:7", state, prev))
    assert none.fell_back and not none.repaired and none.stats["repair_solves"] == 0


def test_a_costly_plan_is_checked_against_the_smaller_milps(states):
    """A first decision whose top candidate cannot hold flies the second only if no smaller
    MILP is cheaper: here the second is the expert's faces and maneuvers with another terminal
    (a feasible LP that costs more), and the first's smaller MILP finds the expert's optimum."""
    world, state, prev, key, decision = states[1]
    config = BUDGET_ONLY
    motion = tuple(i for i in key if not i.startswith(PARTIAL_FREE))
    safe = tuple(i for i in key if i.startswith("safe_face_"))
    costly = None
    for cell, node, band in itertools.product(range(4), range(-1, 5), range(4)):
        other = motion + safe + (f"ctg_cell_r{cell}", f"ctg_node_r{node}", f"safe_band_j{band}")
        plan = solve_key(XCELL, world, state, prev, config, other)
        if plan.ok and plan.objective > decision.plan.objective + 0.2:
            costly = other
            break
    assert costly is not None
    bad = motion + ("r_1",)
    assert not solve_key(XCELL, world, state, prev, config, bad).ok
    planner = _Fixed([bad, costly], config, repairs=1)
    planner.act(None, _at("hard:7", state, prev))
    assert planner.repaired and planner.stats["quality_checks"] == 1
    assert planner._last_objective == pytest.approx(decision.plan.objective, rel=1e-3)
    alone = _Fixed([bad, costly], config, repairs=0)  # (no smaller MILP to check against)
    alone.act(None, _at("hard:7", state, prev))
    assert alone.last_rank == 1 and not alone.repaired
    assert alone._last_objective > decision.plan.objective + 0.2


def test_the_planner_never_flies_a_plan_the_lp_did_not_certify(states, monkeypatch):
    import ltima.training.policies.strategy as module

    world, state, prev, key, _ = states[2]
    env = LTIMAEnv(SuiteCase("hard:7").scenario())
    env.reset(seed=0)
    env.state, env.previous_velocity = state.copy(), prev.copy()
    config = BUDGET_ONLY

    def uncertified(solver):  # optimal, but the lazy rounds ran out
        return lambda *args, **kwargs: dataclasses.replace(solver(*args, **kwargs),
                                                           status="no_solution")

    monkeypatch.setattr(module, "solve_key", uncertified(solve_key))
    monkeypatch.setattr(module, "solve_partial", uncertified(solve_partial))
    planner = _Fixed([key], config, repairs=1)
    planner.act(None, env)
    assert planner.fell_back and planner.stats["fallbacks"] == 1
    assert planner.stats["repair_solves"] == 1 and not planner.repaired


def test_bad_strategy_specs_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="name a strategy checkpoint"):
        make_policy("strategy:")
    with pytest.raises(ValueError, match="no strategy checkpoint"):
        make_policy("strategy:nothing-here.pt")
    with pytest.raises(ValueError, match="integer >= 1"):
        make_policy("strategy:dagger@0")
    with pytest.raises(ValueError, match="repairs after \\+ must be an integer from 0 to"):
        make_policy("strategy:strategy@2+3")
    with pytest.raises(ValueError, match="not a strategy checkpoint"):
        make_policy("strategy:dagger")


def test_a_damaged_strategy_checkpoint_is_a_clear_error(trained, tmp_path):
    import torch

    net, _, mean, std, heads, config, _ = trained
    path = save_strategy(tmp_path / "s.pt", net, heads, mean, std, config, {})
    good = torch.load(path, weights_only=True)
    for mutate, match in ((lambda d: d.pop("heads"), "lacks \\['heads'\\]"),
                          (lambda d: d["net"].update(hidden=[7]), "weights do not fit"),
                          (lambda d: d["heads"].update(horizon=4), "do not fit its heads")):
        data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in good.items()}
        mutate(data)
        torch.save(data, tmp_path / "bad.pt")
        with pytest.raises(ValueError, match=match):
            load_strategy(tmp_path / "bad.pt")
    (tmp_path / "cut.pt").write_bytes(path.read_bytes()[:300])
    with pytest.raises(ValueError, match="not a readable checkpoint"):
        load_strategy(tmp_path / "cut.pt")


def test_dagger_data_the_planner_flies_and_the_expert_labels(trained, tmp_path):
    from ltima.training.imitation.demos import rollout

    net, _, mean, std, heads, config, _ = trained
    path = save_strategy(tmp_path / "s.pt", net, heads, mean, std, config, {"top_k": 4})
    ep = rollout("hard:3", source="learner-b0", learner=f"strategy:{path}", beta=0.0,
                 strategies=True, config={"time_limit": 30.0})  # (the node budget decides)
    assert ep["label_ok"].all() and all(ep["strategies"])  # the expert's key at each state
    assert ep["source"] == "learner-b0" and len(ep["choices"]) > 5
    assert float(ep["beta"]) == 0.0
    planner = load_strategy(path, vehicle=XCELL)  # what was flown is the planner's own action
    env = LTIMAEnv(SuiteCase("hard:3").scenario())
    obs, _ = env.reset(seed=0)
    for i in range(3):
        action = planner.act(obs, env)
        np.testing.assert_allclose(action["velocity"], ep["flown_velocities"][i], atol=1e-6)
        obs, *_ = env.step(action)


def test_a_stall_hands_the_decision_to_the_milp(monkeypatch):
    """Every plan counts as no progress here: the MILP decides every STALL_LIMIT-th decision
    after the first (which has no plan to compare with), and those are counted."""
    from ltima.training.policies import strategy as module
    from ltima_gym import paper_scenario

    monkeypatch.setattr(module, "PROGRESS", 1e9)
    planner = make_policy("strategy:strategy")
    env = LTIMAEnv(paper_scenario("paper6"))
    obs, _ = env.reset(seed=0)
    by_expert = []
    for _ in range(2 * module.STALL_LIMIT + 1):
        obs, *_ = env.step(planner.act(obs, env))
        by_expert.append(planner.by_expert)
    stall = module.STALL_LIMIT
    milp = [i for i, e in enumerate(by_expert) if e]  # (paper 6's first state: no candidate)
    assert milp[-1] == 2 * stall and all(b - a == stall for a, b in zip(milp, milp[1:]))
    assert planner.stats["stall_fallbacks"] == 2
    assert planner.stats["fallbacks"] == 2 + (milp[0] == 0)


def test_any_milp_decision_starts_the_stall_count_again(monkeypatch):
    """A fallback for want of a candidate (forced at the third decision) resets the count:
    the next stall hand-over comes STALL_LIMIT decisions after it, not after the first."""
    from ltima.training.policies import strategy as module
    from ltima_gym import paper_scenario

    monkeypatch.setattr(module, "PROGRESS", 1e9)
    planner = make_policy("strategy:strategy")
    ranked = planner.candidates
    calls = []

    def candidates(*args, **kwargs):
        calls.append(1)
        keys = ranked(*args, **kwargs)  # (the state's context is kept, as when none is feasible)
        return [] if len(calls) == 3 else keys

    monkeypatch.setattr(planner, "candidates", candidates)
    env = LTIMAEnv(paper_scenario("paper6"))
    obs, _ = env.reset(seed=0)
    by_expert = []
    for _ in range(3 + module.STALL_LIMIT):
        obs, *_ = env.step(planner.act(obs, env))
        by_expert.append(planner.by_expert)
    assert by_expert[2] and planner.stats["stall_fallbacks"] == 1
    assert by_expert[2 + module.STALL_LIMIT] and not any(by_expert[3:2 + module.STALL_LIMIT])


FALLS_BACK = pytest.mark.xfail(
    strict=True, reason="strategy.pt (2026-12-18) leaves 3 of the reversal's 12 decisions to "
    "the MILP: neither its candidates' LPs nor their smaller MILPs have its split-S (a bumped "
    "reach count's plan brakes there, 3 s slower, and is not flown: it is a costly plan)")


@pytest.mark.parametrize("name", ["pop-out", "slalom-3",
                                  pytest.param("reversal-18ms-30m", marks=FALLS_BACK)])
def test_the_shipped_planner_flies_the_hard_set_without_stalling(name):
    """pop-out stalled (hover to the time limit) before a plan that does not bring the
    arrival nearer was checked against the last plan's continuation."""
    from ltima_gym.hard_set import hard_scenarios

    planner = make_policy("strategy:strategy")
    env = LTIMAEnv(hard_scenarios()[name], max_time=60)
    obs, _ = env.reset(seed=0)
    done = False
    while not done:
        obs, _, term, trunc, _ = env.step(planner.act(obs, env))
        done = term or trunc
    assert env.trajectory.arrived and not env.trajectory.collided
    assert planner.stats["fallbacks"] <= 0.2 * planner.stats["decisions"]


def _fly(planner, scenario):
    env = LTIMAEnv(scenario, max_time=60)
    obs, _ = env.reset(seed=0)
    planner.reset()
    done, actions = False, []
    while not done:
        action = planner.act(obs, env)
        actions.append(np.asarray(action["velocity"], float))
        obs, _, term, trunc, _ = env.step(action)
        done = term or trunc
    return env.trajectory, actions


def test_the_planner_on_the_worlds_lp_flies_as_with_a_model_per_key():
    """The chicane (a slalom's corners, several cost-to-go regions): one model for the world
    (WorldLP), the same flight as with one PuLP model per LP; at every state where an LP
    decided, the flown key's LP on a model of its own costs the same (its first command may
    differ where the LP's optimum is not unique: a degenerate LP at the chicane's 6th state)."""
    from ltima_gym.hard_set import hard_scenarios

    flights = {}
    for parametric in (True, False):
        planner = make_policy("strategy:strategy")
        planner.parametric = parametric
        flights[parametric] = (*_fly(planner, hard_scenarios()["chicane"]), planner.stats)
    (ours, _, stats), (own, _, own_stats) = flights[True], flights[False]
    assert ours.arrived and own.arrived and ours.arrival_time == own.arrival_time
    assert stats["fallbacks"] == own_stats["fallbacks"]
    assert stats["world_models"] == 1 and own_stats["world_models"] == 0
    planner = make_policy("strategy:strategy")
    env = LTIMAEnv(hard_scenarios()["chicane"], max_time=60)
    obs, _ = env.reset(seed=0)
    done, compared = False, 0
    while not done:
        state, prev = env.state.copy(), env.previous_velocity.copy()
        repairs = planner.stats["progress_repairs"]
        action = planner.act(obs, env)
        if not (planner.fell_back or planner.repaired or planner.stats["progress_repairs"] > repairs):
            plan = solve_key(XCELL, env.world, state, prev, planner.config, planner._last[0])
            assert plan.objective == pytest.approx(planner._last_objective, rel=1e-6, abs=1e-6)
            compared += 1
        obs, _, term, trunc, _ = env.step(action)
        done = term or trunc
    assert compared >= 10


def test_the_planner_never_flies_a_plan_the_worlds_lp_did_not_certify(monkeypatch):
    import ltima.experts.parametric as parametric

    def uncertified(self, *args, **kwargs):
        plan = real(self, *args, **kwargs)
        return dataclasses.replace(plan, status="no_solution")

    real = parametric.WorldLP.solve
    monkeypatch.setattr(parametric.WorldLP, "solve", uncertified)
    planner = make_policy("strategy:strategy@8+0")  # (no smaller MILP: the MILP decides)
    env = LTIMAEnv(SuiteCase("hard:7").scenario())
    obs, _ = env.reset(seed=0)
    planner.act(obs, env)
    assert planner.fell_back and planner.stats["fallbacks"] == 1
    assert planner.stats["world_models"] == 1 and planner.stats["lp_solves"] >= 1
