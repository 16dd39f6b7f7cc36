"""The expert in closed loop through the env: predictions, the paper's outcomes, fallbacks."""

import dataclasses

import numpy as np
import pytest

import ltima.experts.solvers as solvers
from ltima.experts.paper import (
    PAPER_CONFIG,
    PAPER_OUTCOMES,
    TIME_TOLERANCE,
    U_TURN,
    paper_outcome,
    run_scenario,
)
from ltima.experts.policy import MILPExpert, fly, maneuver_sequence
from ltima.experts.strategies import PlannerConfig, shortest_time_plan
from ltima_gym import XCELL, Box, LTIMAEnv, Scenario, Street, World, paper_scenario

REPRODUCED = {"paper1": False, "paper2": False, "paper3": True, "paper4": False,
              "paper5": True, "paper6": True}
"""What the checker finds under the paper's formulation, and the README's table says: paper 1
arrives at 14 s, not ~12 (eq. 16 proves 14 s this model's optimum); papers 2 and 4 stop and
reverse on the centre line, no U-turn."""


@pytest.mark.parametrize("name", list(PAPER_OUTCOMES))
def test_paper_scenarios_under_the_papers_formulation(name):
    # the node budget decides, not the clock (a 30 s backstop, as in the placement sweep's
    # test): paper 3's slowest decision took 0.83-0.87 s on a slow evening and a clean clone's
    # run once met the 1 s backstop there (one fallback); the default clock is timed in
    # benchmarks/, not here
    result = run_scenario(name, dataclasses.replace(PAPER_CONFIG, time_limit=30.0))
    traj = result.trajectory
    assert traj.arrived and not traj.collided
    assert traj.min_clearance() >= traj.world.safety_margin - 1e-3
    assert result.summary["fallbacks"] == 0
    assert result.reproduced is REPRODUCED[name], result.detail


def _swerved(traj, offset):
    """``traj`` with every point after the first step and before the last moved ``offset`` m
    sideways (a made-up excursion, to test the checker on a flight it did not see)."""
    steps = []
    for i, s in enumerate(traj.steps):
        shift = np.zeros_like(s.state)
        shift[1] = offset
        state = s.state + (shift if i > 0 else 0)
        nxt = s.next_state + (shift if i < len(traj.steps) - 1 else 0)
        steps.append(dataclasses.replace(s, state=state, next_state=nxt))
    return dataclasses.replace(traj, steps=steps)


def test_the_checker_judges_a_u_turn_by_its_excursion_and_the_time_by_the_papers():
    traj = run_scenario("paper2", PAPER_CONFIG).trajectory
    assert traj.arrival_time == 11.0  # ~10 s: within one step
    assert not paper_outcome("paper2", traj)[0]  # straight stop-and-reverse
    assert paper_outcome("paper2", _swerved(traj, U_TURN + 0.5))[0]
    assert not paper_outcome("paper2", _swerved(traj, U_TURN - 0.5))[0]
    # "wider" than a U-turn of 2 m needs 2 + WIDER
    assert not paper_outcome("paper4", _swerved(traj, 2.5), wider_than=2.0)[0]
    assert paper_outcome("paper4", _swerved(traj, 3.5), wider_than=2.0)[0]
    late = dataclasses.replace(_swerved(traj, 2.0), arrival_time=10.0 + TIME_TOLERANCE + 0.5)
    ok, detail = paper_outcome("paper2", late)
    assert not ok and "beyond" in detail
    on_the_spot = paper_outcome("paper6", run_scenario("paper6", PAPER_CONFIG).trajectory)
    assert on_the_spot[0] and not paper_outcome("paper6", _swerved(traj, 2.0))[0]


def test_predicted_next_state_matches_the_env():
    env = LTIMAEnv("paper3")
    expert = MILPExpert(XCELL, PlannerConfig(time_limit=30.0))  # the node budget decides
    env.reset(seed=0)
    for _ in range(8):
        decision = expert.decide(env.state, env.previous_velocity, env.world)
        env.step(decision.action)
        assert decision.fallback is None
        np.testing.assert_allclose(env.state, decision.plan.states[1], atol=1e-3)


def test_expert_labels_any_state_through_the_policy_interface():
    env = LTIMAEnv("random")
    obs, _ = env.reset(seed=5)
    action = MILPExpert(XCELL).act(obs, env)
    assert env.action_space.contains(
        {"maneuver": action["maneuver"], "velocity": action["velocity"]})


def test_infeasible_start_brakes_and_says_so():
    # 12 m/s toward a building 7 m ahead (its margin): no plan can avoid it
    world = World(goal=(-100, 0, 0), obstacles=(Box((12.0, -5, -100), (20.0, 5, 100)),),
                  street=Street(40))
    env = LTIMAEnv(Scenario("doomed", world, np.array([0, 0, 0, 12.0, 0, 0])))
    env.reset(seed=0)
    expert = MILPExpert(XCELL)
    decision = expert.decide(env.state, env.previous_velocity, env.world)
    assert decision.plan.status == "infeasible"
    assert decision.fallback.endswith("braking")
    assert decision.action["maneuver"] == 0 and not np.any(decision.action["velocity"])
    env.step(decision.action)  # the env accepts the fallback action


def test_time_limit_falls_back_to_the_previous_plan():
    env = LTIMAEnv("paper3")
    env.reset(seed=0)
    expert = MILPExpert(XCELL)
    first = expert.decide(env.state, env.previous_velocity, env.world)
    env.step(first.action)
    expert.config = dataclasses.replace(expert.config, time_limit=1e-4, warm_start=False)
    second = expert.decide(env.state, env.previous_velocity, env.world)
    if second.plan.ok:  # the solver was faster than 0.1 ms: nothing to fall back from
        pytest.skip("solve finished within the 0.1 ms limit")
    assert second.plan.status in ("no_solution", "feasible", "error")
    assert second.plan.backstop and expert.hit_backstop  # the clock, not the work budget
    assert "previous plan" in second.fallback
    np.testing.assert_allclose(second.action["velocity"], first.plan.commands[1][:2], rtol=1e-6)


def test_solver_crash_never_reaches_the_control_loop(monkeypatch):
    def boom(*args, **kwargs):
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(solvers, "_solve_highs", boom)
    env = LTIMAEnv("paper1")
    env.reset(seed=0)
    decision = MILPExpert(XCELL).decide(env.state, env.previous_velocity, env.world)
    assert decision.plan.status == "error" and "solver exploded" in decision.plan.message
    assert decision.fallback.endswith("braking")


def test_shortest_time_is_never_worse_than_receding_horizon_small():
    world = World(goal=(-60.0, 0.0, 0.0), street=Street(40))
    sc = Scenario("small", world, np.array([0, 0, 0, 6.0, 0, 0]))
    rh = fly(LTIMAEnv(sc), MILPExpert(XCELL))
    assert rh.arrived
    x = np.array(sc.start_state)
    st = shortest_time_plan(XCELL, world, x, x[3:], 12, time_limit=120)
    assert st.status == "optimal"
    assert st.arrival_time <= rh.arrival_time + 1e-9


@pytest.mark.parametrize("name", ["paper1", "paper2"])
def test_shortest_time_is_never_worse_than_receding_horizon_paper(name):
    rh = run_scenario(name).trajectory
    sc = paper_scenario(name)
    x = np.array(sc.start_state)
    st = shortest_time_plan(XCELL, sc.world, x, x[3:], 14, time_limit=600)
    assert st.status == "optimal"
    assert st.arrival_time <= rh.arrival_time + 1e-9


def test_shifted_binaries_move_one_step_earlier():
    from ltima.experts.strategies import shifted_binaries

    out = shifted_binaries({"d_1_0": 1.0, "b_4_1": 1.0, "g_2_0_3_1": 1.0, "r_3": 1.0,
                            "delta_goal": 2.0}, horizon=5)
    assert out == {"d_0_0": 1.0, "b_3_1": 1.0, "b_4_1": 1.0, "g_1_0_3_1": 1.0, "r_2": 1.0}


def test_each_solve_starts_from_the_previous_plan_shifted_and_flies_as_cold(monkeypatch):
    import highspy

    from ltima.experts.strategies import shifted_binaries

    starts: list[dict[int, float]] = []
    original = highspy.Highs.setSolution

    def record(self, n, index, value):
        starts.append(dict(zip(np.asarray(index).tolist(), np.asarray(value).tolist())))
        return original(self, n, index, value)

    monkeypatch.setattr(highspy.Highs, "setSolution", record)
    env = LTIMAEnv("paper5")
    env.reset(seed=0)
    expert = MILPExpert(XCELL, dataclasses.replace(PAPER_CONFIG, time_limit=30.0))
    first = expert.decide(env.state, env.previous_velocity, env.world)
    assert first.fallback is None and not starts  # a first decision has nothing to start from
    env.step(first.action)
    captured = {}
    real_solve = solvers.solve

    def solve(prob, *args, **kwargs):
        captured.setdefault("names", [v.name for v in prob.variables()])
        return real_solve(prob, *args, **kwargs)

    monkeypatch.setattr("ltima.experts.strategies.solve", solve)
    second = expert.decide(env.state, env.previous_velocity, env.world)
    assert second.fallback is None and starts
    given = {captured["names"][j]: v for j, v in starts[0].items()}
    expected = shifted_binaries(first.plan.binaries, PAPER_CONFIG.horizon)
    assert given and given == {k: v for k, v in expected.items() if k in given}
    # the start changes the work, not the flight: warm and cold fly paper5 alike
    warm = fly(LTIMAEnv("paper5"), MILPExpert(XCELL, dataclasses.replace(PAPER_CONFIG, time_limit=30.0)))
    n_warm = len(starts)
    cold = fly(LTIMAEnv("paper5"), MILPExpert(XCELL, dataclasses.replace(
        PAPER_CONFIG, time_limit=30.0, warm_start=False)))
    assert len(starts) == n_warm and n_warm > 1  # the cold flight gave HiGHS no start
    assert warm.arrived and not warm.collided and cold.arrived
    assert warm.arrival_time == cold.arrival_time
    assert [s.maneuver for s in warm.steps if s.maneuver] == ["split-S"]


def test_an_incumbent_speeds_eq16_up_but_never_changes_its_optimum():
    sc = paper_scenario("paper2")
    x = np.array(sc.start_state)
    flight = run_scenario("paper2").trajectory
    sequence = maneuver_sequence(flight, XCELL)
    plain = shortest_time_plan(XCELL, sc.world, x, x[3:], 12, time_limit=120)
    started = shortest_time_plan(XCELL, sc.world, x, x[3:], 12, time_limit=120,
                                 incumbent=sequence)
    assert plain.status == started.status == "optimal"
    assert started.objective == pytest.approx(plain.objective, abs=1e-6)
    assert started.incumbent_time >= started.arrival_time
    # a sequence longer than the horizon, or asking for a maneuver the start rules out, is
    # not used (the plan is the plain one)
    for bad in ([None] * 13, [0] + [None] * 8):
        ignored = shortest_time_plan(XCELL, sc.world, x, x[3:], 12, time_limit=120,
                                     incumbent=bad)
        assert ignored.incumbent_time is None
        assert ignored.objective == pytest.approx(plain.objective, abs=1e-6)


def test_the_scenario_3_and_4_placement_sweep_is_reproducible():
    import dataclasses

    from ltima.experts.paper import PAPER_CONFIG, placement_sweep

    # the node budget decides, not the clock: under the full suite's load a 1 s backstop once
    # cut a decision of the first sweep short (its lane placement flew no split-S)
    config = dataclasses.replace(PAPER_CONFIG, time_limit=30.0)
    corners = [(0.0, -12.0), (-40.0, -3.0), (0.0, -3.0)]
    first = placement_sweep(corners, config=config)
    assert placement_sweep(corners, config=config) == first
    lateral2, (lane, middle, on_start) = first
    # the project's building, in the split-S's exit lane: scenario 3's heading change
    assert lane.valid and lane.scenario3 and not lane.scenario4
    # a building in the middle of the way back: scenario 4's wider U-turn, no heading change
    assert middle.valid and middle.scenario4 and not middle.scenario3
    assert middle.lateral4 >= lateral2 + 1.0
    assert not on_start.valid  # its margin covers the start


def test_a_seeded_solve_without_a_plan_is_retried_on_the_reachable_model_in_the_same_budget(
        monkeypatch):
    import ltima.experts.policy as policy_module
    from ltima.experts.policy import SEEDED_SHARE
    from ltima.experts.strategies import solve_receding_horizon
    from ltima_gym.hard_set import hard_scenarios

    calls = []

    def spy(vehicle, world, state, previous_velocity, config, warm=None, rows=()):
        calls.append((config.node_limit, config.time_limit, bool(rows), config.obstacle_rows))
        plan, model = solve_receding_horizon(vehicle, world, state, previous_velocity, config,
                                             warm, rows)
        if rows and sum(c[2] for c in calls) == 1:  # the first seeded one fails
            plan.status, plan.states, plan.solve_time, plan.nodes = "no_solution", None, 0.3, 7
        return plan, model

    monkeypatch.setattr(policy_module, "solve_receding_horizon", spy)
    env = LTIMAEnv(hard_scenarios()["slalom-3"])
    env.reset(seed=0)
    expert = MILPExpert(XCELL)
    nodes, limit = expert.config.node_limit, expert.config.time_limit
    for _ in range(10):
        decision = expert.decide(env.state, env.previous_velocity, env.world)
        if any(c[2] for c in calls):
            break
        env.step(decision.action)
    assert calls[0] == (nodes, limit, False, "lazy")  # no previous plan: one lazy solve, all
    k = next(i for i, c in enumerate(calls) if c[2])
    assert calls[k] == (int(nodes * SEEDED_SHARE), limit, True, "lazy")
    retry_nodes, retry_limit, retry_seeded, retry_rows = calls[k + 1]
    assert (retry_seeded, retry_rows) == (False, "reachable")
    assert retry_nodes == nodes - 7  # what the seeded solve left of the budget
    assert retry_limit <= limit - 0.3 + 1e-9  # ... and of the backstop
    assert decision.fallback is None and decision.plan.ok
    assert decision.plan.message.startswith("seeded solve: no_solution")


def test_an_incumbent_solve_that_finds_no_plan_is_reported_and_its_time_counted():
    sc = paper_scenario("paper1")
    x = np.array(sc.start_state)
    # 12 m/s east, goal 100 m west: no plan of 9 steps arrives, the fixed LTI sequence neither
    plan = shortest_time_plan(XCELL, sc.world, x, x[3:], 9, time_limit=60,
                              incumbent=[None] * 9)
    assert plan.status == "infeasible" and plan.incumbent_time is None
    assert "the incumbent's fixed-sequence solve: infeasible" in plan.message
