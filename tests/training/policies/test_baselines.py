"""The heuristic baselines: the straight goal-seeker and the route follower."""

import math

import numpy as np
import pytest

from ltima.training.policies.baselines import GoalSeeker, RouteFollower
from ltima_gym import Box, LTIMAEnv, Scenario, Street, World


def _fly(policy, scenario, max_time=60.0):
    env = LTIMAEnv(scenario, max_time=max_time)
    obs, _ = env.reset()
    policy.reset()
    speeds = []
    while True:
        action = policy.act(obs, env)
        speeds.append(float(np.linalg.norm(action["velocity"])))
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return env.unwrapped.trajectory, speeds


# a building across the straight line to the goal, open on both sides
BEHIND = Scenario("behind", World(goal=(90.0, 0.0, 0.0), street=Street(80.0),
                                  obstacles=(Box((40.0, -10.0, -100.0), (50.0, 10.0, 100.0)),)),
                  np.array([0.0, 0.0, 0.0, 10.0, 0.0, 0.0]))


def test_the_route_follower_flies_around_the_building_the_goal_seeker_flies_into():
    seeker, _ = _fly(GoalSeeker(), BEHIND)
    assert seeker.collided
    route, speeds = _fly(RouteFollower(), BEHIND)
    assert route.arrived and not route.collided
    # it heads for a corner first: slower than its 15 m/s there, full speed at the goal
    assert min(speeds[:3]) < 15.0 - 1e-6 and speeds[-1] == pytest.approx(15.0, abs=1e-4)


def test_the_route_follower_brakes_for_its_next_corner():
    # sqrt(2 a d): all of the 3 m/s^2 disc, so 8 m from the corner it asks for sqrt(48) m/s
    world = World(goal=(90.0, 0.0, 0.0), street=Street(80.0),
                  obstacles=(Box((40.0, -10.0, -100.0), (50.0, 10.0, 100.0)),))
    env = LTIMAEnv(Scenario("s", world, np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])))
    env.reset()
    follower = RouteFollower(clearance=0.0, brake=1.0)
    corner = np.array([35.0, 15.0])  # the box enlarged by its 5 m margin
    env.unwrapped.state[:2] = corner - 8.0 * np.array([0.6, 0.8])
    v = follower.act(None, env)["velocity"]
    assert float(np.linalg.norm(v)) == pytest.approx(math.sqrt(2 * 3.0 * 8.0), rel=1e-4)
    np.testing.assert_allclose(v / np.linalg.norm(v), [0.6, 0.8], atol=1e-5)


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="speed"):
        RouteFollower(speed=0.0)
    with pytest.raises(ValueError, match="floor"):
        RouteFollower(floor=float("nan"))
    with pytest.raises(ValueError, match="clearance must be a finite number >= 0"):
        RouteFollower(clearance=-0.5)
