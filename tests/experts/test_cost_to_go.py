"""The expert that never gets trapped: cost-to-go, safe terminal states, one arrival rule."""

import math

import numpy as np
import pytest

from ltima.experts.cost_to_go import CostToGo, cost_to_go
from ltima.experts.policy import MILPExpert, fly
from ltima.experts.strategies import PlannerConfig, receding_horizon_plan, shortest_time_plan
from ltima.experts.terminal import braking_bands
from ltima.training.common.suites import SuiteCase
from ltima_gym import XCELL, Box, LTIMAEnv, Scenario, Street, World
from ltima_gym.hard_set import HARD_SET, hard_scenarios

R2 = math.sqrt(2.0)
# the default expert with its node budget deciding every solve: the 1 s wall-clock backstop
# ends solves on a slow or loaded machine (a CI run had one such fallback in slalom-4), which
# is a property of the machine, not of the terminal these tests are about
BUDGET_ONLY = PlannerConfig(time_limit=30.0)


def _box(x0, x1, y0, y1):
    return Box((x0, y0, -100.0), (x1, y1, 100.0))


def test_cost_to_go_equals_dijkstra_on_a_hand_drawn_graph():
    # one box enlarged to [10, 30] x [-10, 10], goal behind it at (40, 0), open space:
    # corners (30, +-10) see the goal (14.14 m); (10, +-10) reach it via them (20 + 14.14 m)
    world = World(goal=(40.0, 0.0, 0.0), obstacles=(_box(15, 25, -5, 5),))
    ctg = CostToGo(world)
    cost = {tuple(np.round(q, 6)): c for q, c in zip(ctg.nodes, ctg.cost)}
    assert cost[(40.0, 0.0)] == 0.0
    assert cost[(30.0, 10.0)] == pytest.approx(10 * R2)
    assert cost[(30.0, -10.0)] == pytest.approx(10 * R2)
    assert cost[(10.0, 10.0)] == pytest.approx(20 + 10 * R2)
    assert ctg.value(np.array([0.0, 0.0])) == pytest.approx(10 * R2 + 20 + 10 * R2)
    assert ctg.value(np.array([35.0, 30.0])) == pytest.approx(math.hypot(5, 30))  # in sight
    np.testing.assert_allclose(ctg.path(np.array([0.0, 1.0]))[1:],
                               [[10, 10], [30, 10], [40, 0]])


def test_cost_to_go_in_a_street_with_two_buildings():
    # 40 m street (band +-15): building A leaves a lane y in [5, 15] at x in [20, 40] (enlarged),
    # building B a lane y in [-15, -5] at x in [60, 80]; goal at (100, 0)
    world = World(goal=(100.0, 0.0, 0.0), street=Street(40.0),
                  obstacles=(_box(25, 35, -21, 0), _box(65, 75, 0, 21)))
    ctg = CostToGo(world)
    # by hand: (0,0) -> (20,5) -> (40,5) -> (60,-5) -> (80,-5) -> (100,0)
    expected = (math.hypot(20, 5) + 20 + math.hypot(20, 10) + 20 + math.hypot(20, 5))
    assert ctg.value(np.array([0.0, 0.0])) == pytest.approx(expected)
    np.testing.assert_allclose(ctg.path(np.array([0.0, 0.0]))[1:],
                               [[20, 5], [40, 5], [60, -5], [80, -5], [100, 0]])


def test_cells_cover_the_free_space_and_bound_the_cost_to_go_from_above():
    world = hard_scenarios()["long-300m"].world
    ctg = CostToGo(world)
    cells = ctg.cells((-100.0, -100.0, 400.0, 100.0))
    assert all(c.exact for c in cells)
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(-100, 400, 3000), rng.uniform(-15, 15, 3000)])
    checked, excess = 0, []
    for p in pts:
        if world.point_collides(np.array([p[0], p[1], 0.0])):
            continue
        inside = [c for c in cells if c.lo[0] <= p[0] <= c.hi[0] and c.lo[1] <= p[1] <= c.hi[1]]
        assert inside, f"free point {p} lies in no cell"
        best = min(np.linalg.norm(ctg.nodes[j] - p) + ctg.cost[j]
                   for c in inside for j in c.candidates)
        truth = ctg.value(p)
        assert best >= truth - 1e-9  # a cell's candidates are visible: never below the truth
        excess.append(best / truth - 1.0)
        checked += 1
    # visibility from a whole cell is conservative: exact for most points, 5 % above at worst
    assert checked > 2000 and np.median(excess) < 1e-9
    assert np.percentile(excess, 95) < 0.01 and max(excess) < 0.1


def test_braking_bands_bound_the_stopping_distance_and_drop_a_band_per_step():
    bands = braking_bands(XCELL, 16)
    assert bands[0][1] == pytest.approx(1.0)  # zero command: p + (v + v/3)/2 + ... = p + v
    assert bands[-1][0] / math.cos(math.pi / 16) >= XCELL.v_max
    kappas = [k for _, k in bands]
    assert kappas == sorted(kappas)
    # the env's zero command from each band's fastest speed stops within kappa * |v|
    for top, kappa in bands:
        speed = min(top / math.cos(math.pi / 16), XCELL.v_max)
        state = np.array([0.0, 0.0, 0.0, speed, 0.0, 0.0])
        for _ in range(60):
            state = XCELL.lti_step(state, (0.0, 0.0, 0.0)).state
        assert state[3] < 1e-6 and 0 < state[0] <= kappa * speed + 1e-9


def _replay_then_brake(env, plan, steps=40):
    for k in range(len(plan.maneuvers)):
        _, _, term, _, info = env.step(plan.action(k))
        assert not info["collided"]
        if term:
            return
    for _ in range(steps):  # the plan's last state: braking must stay in free space
        _, _, term, trunc, info = env.step({"maneuver": 0, "velocity": np.zeros(2, np.float32)})
        assert not info["collided"]
        if term or trunc:
            break
    assert math.hypot(*env.state[3:5]) < 0.05


@pytest.mark.parametrize("name", ["slalom-4", "chicane", "blocked-70"])
def test_every_plan_ends_where_braking_stays_safe(name):
    # fly a few steps, then replay the current plan open loop and brake after its last step
    env = LTIMAEnv(hard_scenarios()[name], max_time=200)
    env.reset(seed=0)
    expert = MILPExpert(XCELL)
    for _ in range(4):
        decision = expert.decide(env.state, env.previous_velocity, env.world)
        env.step(decision.action)
    plan = receding_horizon_plan(XCELL, env.world, env.state, env.previous_velocity,
                                 PlannerConfig(arrival_switch=False))
    assert plan.ok
    speed_T = math.hypot(*plan.states[-1][3:5])
    assert speed_T > 1.0  # the condition is not met by simply stopping at the horizon
    _replay_then_brake(env, plan)


@pytest.mark.parametrize("name", ["slalom-4", "pop-out"])
def test_stall_cases_of_the_hard_set_arrive(name):
    traj = fly(LTIMAEnv(hard_scenarios()[name], max_time=90), MILPExpert(XCELL, BUDGET_ONLY))
    assert traj.arrived and not traj.collided
    assert not any(s.extra["fallback"] for s in traj.steps)


def test_eq39_without_the_cost_to_go_stalls_where_the_default_arrives():
    # the defect this design removes: the paper's terminal cost waits in the slalom's lane
    cfg = PlannerConfig(terminal="eq39", safe_terminal=False)
    traj = fly(LTIMAEnv(hard_scenarios()["chicane"], max_time=40), MILPExpert(XCELL, cfg))
    assert not traj.arrived and not traj.collided


@pytest.mark.parametrize("start_speed, goal_x", [(6.0, -60.0), (12.0, 70.0)])
def test_replayed_shortest_time_plans_arrive_at_the_step_they_claim(start_speed, goal_x):
    world = World(goal=(goal_x, 0.0, 0.0), street=Street(40))
    sc = Scenario("small", world, np.array([0, 0, 0, start_speed, 0, 0]))
    x = np.array(sc.start_state)
    plan = shortest_time_plan(XCELL, world, x, x[3:], 12, time_limit=120)
    assert plan.status == "optimal"
    env = LTIMAEnv(sc)
    env.reset(seed=0)
    for k in range(plan.arrival_step):
        _, _, term, _, info = env.step(plan.action(k))
        assert term == (k == plan.arrival_step - 1), f"step {k}: arrived {info['arrived']}"
    assert env.trajectory.arrived
    assert env.trajectory.arrival_time == pytest.approx(plan.arrival_time)


def test_arrival_counts_with_the_contact_tolerance():
    # a goal exactly 5 m (plus less than the 1e-6 m tolerance) beyond a hover step's end
    world = World(goal=(5.0 + 5e-7, 0.0, 0.0), street=Street(40))
    env = LTIMAEnv(Scenario("edge", world, np.zeros(6)))
    env.reset(seed=0)
    _, _, term, _, info = env.step({"maneuver": 0, "velocity": np.zeros(2, np.float32)})
    assert term and info["arrived"]


@pytest.mark.slow
@pytest.mark.parametrize("name", HARD_SET)
def test_hard_set_every_flight_arrives_without_fallback(name):
    traj = fly(LTIMAEnv(hard_scenarios()[name], max_time=120), MILPExpert(XCELL, BUDGET_ONLY))
    assert traj.arrived and not traj.collided
    assert not any(s.extra["fallback"] for s in traj.steps)






def _first_node_numpy(ctg, p):
    """The definition: the visible node of least |p - q_j| + c_j, lowest index on a tie."""
    p = np.asarray(p, dtype=float)[:2]
    visible = ctg.segments_clear(np.broadcast_to(p, ctg.nodes.shape), ctg.nodes)
    total = np.where(visible, np.linalg.norm(ctg.nodes - p, axis=1) + ctg.cost, np.inf)
    j = int(np.argmin(total))
    return j if math.isfinite(total[j]) else -1


def test_compiled_first_node_and_waypoints_follow_their_definition():
    rng = np.random.default_rng(2)
    checked = cut_off = 0
    for key in ("street:1000001", "hard:1000002", "hard:1000007", "paper:paper3", "file:chicane"):
        world = SuiteCase(key).scenario().world
        ctg = cost_to_go(world)
        x = sorted([0.0, float(world.goal[0])])
        pts = np.column_stack([rng.uniform(x[0] - 20, x[1] + 20, 150),
                               rng.uniform(-30, 30, 150)])
        pts = np.vstack([pts, ctg.nodes, ctg.nodes + rng.normal(0, 1e-9, ctg.nodes.shape)])
        way = ctg.waypoints(pts)
        for p, row in zip(pts, way):
            j = _first_node_numpy(ctg, p)
            assert ctg.first_node(p) == j
            if j < 0:  # goal cut off: the goal twice and the straight distance
                cut_off += 1
                np.testing.assert_array_equal(row[:4], np.tile(ctg.nodes[0], 2))
                assert row[4] == pytest.approx(np.linalg.norm(ctg.nodes[0] - p))
                continue
            k = ctg.next_hop[j] if ctg.next_hop[j] >= 0 else j
            np.testing.assert_array_equal(row[:2], ctg.nodes[j])
            np.testing.assert_array_equal(row[2:4], ctg.nodes[k])
            assert row[4] == pytest.approx(ctg.value(p))
            checked += 1
    assert checked > 300 and cut_off > 0, (checked, cut_off)
