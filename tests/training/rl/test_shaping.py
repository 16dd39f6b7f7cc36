"""Potential-based shaping by the route length, and the reverse curriculum's starts."""

import math

import numpy as np
import pytest

from ltima.training.common.envs import env_spec
from ltima.training.rl.hppo import train_hppo
from ltima.training.rl.shaping import route_potential, shaping_reward


def test_the_shaping_potential_is_the_route_length_around_a_building():
    from ltima_gym import Box, Scenario, World
    from ltima_gym.vector import LTIMAVectorEnv

    # one box enlarged to [10, 30] x [-10, 10], goal behind it at (40, 0), open space: from
    # (0, 0) the route passes (10, 10) and (30, 10): 10 sqrt 2 + 20 + 10 sqrt 2 m
    world = World(goal=(40.0, 0.0, 0.0), obstacles=(Box((15, -5, -100), (25, 5, 100)),))
    start = Scenario("one-box", world, np.zeros(6))
    vec = LTIMAVectorEnv(2, scenario=start)
    vec.reset(seed=0)
    v_max = env_spec(vec.single_env)["v_max"]
    route = 20.0 + 20.0 * math.sqrt(2.0)
    np.testing.assert_allclose(route_potential(vec, 2.0, v_max), [-2.0 * route / v_max] * 2)
    vec.step({"maneuver": np.zeros(2, np.int64), "velocity": np.array([[0.0, 10.0], [0.0, 0.0]])})
    moved = vec.state[0, :2]  # in sight of corner (10, 10) now
    by_hand = math.hypot(10.0 - moved[0], 10.0 - moved[1]) + 20.0 + 10.0 * math.sqrt(2.0)
    np.testing.assert_allclose(route_potential(vec, 1.0, v_max, np.array([True, False])),
                               [-by_hand / v_max])


def test_shaping_telescopes_to_minus_the_first_potential():
    # gamma Phi(s') - Phi(s), Phi = 0 at the terminal state: an episode's discounted shaping
    # is -Phi(s_0), whatever the path; a truncated step keeps its Phi(s')
    phis, gamma = np.array([-7.0, -5.0, -6.0, -2.0]), 0.9
    terminal = np.array([False, False, True])
    f = shaping_reward(phis[:-1], phis[1:], terminal, gamma)
    np.testing.assert_allclose(f, [gamma * -5 + 7, gamma * -6 + 5, 0 + 6])
    assert sum(gamma ** t * f[t] for t in range(3)) == pytest.approx(-phis[0])
    cut = shaping_reward(phis[:-1], phis[1:], np.zeros(3, bool), gamma)
    assert cut[-1] == pytest.approx(gamma * -2 + 6)


def test_reverse_starts_move_back_along_the_route_and_need_generated_streets(short_hppo, tmp_path):
    from ltima.experts.cost_to_go import cost_to_go
    from ltima.training.rl.shaping import ReverseStarts

    starts = ReverseStarts("mixed")
    rng = np.random.default_rng(0)
    drawn = [starts(rng) for _ in range(40)]
    moved = [sc for sc in drawn if "@" in sc.name]
    assert 20 <= len(moved) < 40  # three in four, where the point clears the margins
    for sc in moved:  # at level 0: at hover, 10 m of route from the goal, outside the margins
        route = cost_to_go(sc.world).waypoints(sc.start_state[None, :2])[0, 4]
        assert route == pytest.approx(10.0, abs=1e-6)
        np.testing.assert_array_equal(sc.start_state[3:], 0.0)
        assert not sc.world.point_collides(sc.start_state[:3])
    starts.level = 0.5
    far = [cost_to_go(sc.world).waypoints(sc.start_state[None, :2])[0, 4]
           for sc in (starts(rng) for _ in range(40)) if "@" in sc.name]
    assert max(far) > 20.0
    starts.level = 1.0
    assert not any("@" in starts(rng).name for _ in range(10))  # the streets' own starts
    path = train_hppo(short_hppo(tmp_path, env="ltima/MixedStreet-v0", steps=256,
                             reverse_curriculum=0.5))
    assert path.is_file()
    with pytest.raises(ValueError, match="needs an env of generated streets"):
        train_hppo(short_hppo(tmp_path, env="ltima/PaperScenario1-v0", reverse_curriculum=0.5))
    with pytest.raises(ValueError, match="reverse_curriculum must be a fraction"):
        train_hppo(short_hppo(tmp_path, reverse_curriculum=2.0))
