"""The learners' extra inputs (route, local geometry) and the y-mirror augmentation."""

import dataclasses

import numpy as np
import pytest

from ltima.training.common.envs import env_spec
from ltima.training.common.features import (
    LOCAL_SIZE,
    check_features,
    feature_inputs,
    feature_size,
    local_features,
    mirror_inputs,
)
from ltima_gym import LTIMAEnv, Scenario, World
from ltima_gym.world import Box, Street

FEATS = ("route", "local")


def _world() -> World:
    return World(goal=(100.0, 0.0, 0.0), street=Street(width=40.0),
                 obstacles=(Box((20.0, -5.0, -10.0), (30.0, 5.0, 10.0)),
                            Box((60.0, 10.0, -10.0), (70.0, 20.0, 10.0)),
                            Box((0.0, 0.0, 5.0), (5.0, 5.0, 10.0))))  # above the plane


def test_local_features_are_the_enlarged_walls_and_nearest_boxes_by_hand():
    f = local_features(_world(), np.array([[0.0, 0.0], [65.0, 0.0]]))
    assert f.shape == (2, LOCAL_SIZE)
    # walls at y = +-20, enlarged by the 5 m margin; boxes enlarged by 5 m, nearest first; the
    # box above z = 0 (enlarged to z = 0 exactly) is not in the plane and never listed
    np.testing.assert_allclose(f[0, :12], [-15, 15, 15, 35, -10, 10, 1, 55, 75, 5, 25, 1])
    np.testing.assert_allclose(f[1, :12], [-15, 15, -10, 10, 5, 25, 1, -50, -30, -10, 10, 1])
    np.testing.assert_array_equal(f[:, 12:], 0.0)  # padding: no third box in the plane
    far = local_features(_world(), np.array([[-500.0, 0.0]]))[0]
    assert far[2] == 100.0 and far[3] == 100.0  # clipped to LOCAL_RANGE


def test_feature_names_are_checked():
    assert feature_size(FEATS) == 5 + LOCAL_SIZE
    assert feature_inputs(_world(), np.zeros((3, 2)), ()).shape == (3, 0)
    with pytest.raises(ValueError, match="unknown features"):
        check_features(("route", "lidar"))
    with pytest.raises(ValueError, match="twice"):
        check_features(("route", "route"))


def _mirrored(scenario: Scenario) -> Scenario:
    w = scenario.world
    flip = lambda b: Box((b.min[0], -b.max[1], b.min[2]), (b.max[0], -b.min[1], b.max[2]))
    world = dataclasses.replace(
        w, goal=(w.goal[0], -w.goal[1], w.goal[2]), obstacles=tuple(flip(b) for b in w.obstacles),
        street=dataclasses.replace(w.street, center_y=-w.street.center_y))
    s = np.array(scenario.start_state, float) * [1, -1, 1, 1, -1, 1]
    return dataclasses.replace(scenario, world=world, start_state=tuple(s))


def test_mirror_inputs_equal_the_inputs_in_the_mirrored_world():
    base = Scenario("asym", _world(), start_state=(0.0, -3.0, 0.0, 6.0, 2.0, 0.0))
    twin = _mirrored(base)
    e1, e2 = LTIMAEnv(base), LTIMAEnv(twin)
    o1, _ = e1.reset(seed=0)
    o2, _ = e2.reset(seed=0)
    spec = env_spec(e1)
    rng = np.random.default_rng(1)
    for _ in range(6):
        x1 = np.concatenate([o1, feature_inputs(e1.world, e1.state[None, :2], FEATS)[0]])[None]
        x2 = np.concatenate([o2, feature_inputs(e2.world, e2.state[None, :2], FEATS)[0]])[None]
        assert np.abs(x1 - x2).max() > 1.0  # the two worlds do look different
        np.testing.assert_allclose(mirror_inputs(x1, spec, FEATS), x2, atol=1e-4)
        np.testing.assert_array_equal(mirror_inputs(mirror_inputs(x1, spec, FEATS), spec, FEATS),
                                      x1)
        v = np.array([8.0, rng.uniform(-3, 3)], np.float32)
        o1, _, term, trunc, _ = e1.step({"maneuver": 0, "velocity": v})
        o2, *_ = e2.step({"maneuver": 0, "velocity": v * np.float32([1, -1])})
        if term or trunc:
            break




def test_route_features_point_at_the_corner_round_a_building():
    from ltima.training.common.features import route_features
    from ltima_gym import Box

    # a wall of a building between start and goal: the shortest path turns at its enlarged corner
    world = World(goal=(100.0, 0.0, 0.0), obstacles=(Box((40.0, -30.0, -100.0), (50.0, 10.0, 100.0)),))
    f = route_features(world, np.array([[0.0, 0.0]]))[0]
    np.testing.assert_allclose(f[0:2], [35.0, 15.0], atol=1e-6)  # corner (40-5, 10+5)
    np.testing.assert_allclose(f[2:4], [55.0, 15.0], atol=1e-6)  # then (50+5, 10+5)
    expected = np.hypot(35, 15) + 20.0 + np.hypot(45, 15)
    assert f[4] == pytest.approx(expected, rel=1e-6)
    open_space = route_features(World(goal=(30.0, 40.0, 0.0)), np.array([[0.0, 0.0]]))[0]
    np.testing.assert_allclose(open_space, [30, 40, 30, 40, 50], atol=1e-5)


def test_route_features_round_a_wall_of_touching_boxes():
    """Margin 0, a wall of two boxes meeting at y = 0 with a gap at the north wall: the first
    waypoint is the wall's north end, not the goal straight through the seam."""
    from ltima.training.common.features import route_features

    world = World(goal=(90.0, 0.0, 0.0), street=Street(60.0), safety_margin=0.0,
                  obstacles=(Box((40.0, -30.0, -100.0), (50.0, 0.0, 100.0)),
                             Box((40.0, 0.0, -100.0), (50.0, 20.0, 100.0))))
    f = route_features(world, np.zeros((1, 2)))[0]
    assert f[1] == pytest.approx(20.0, abs=1e-6) and f[0] == pytest.approx(40.0, abs=1e-6)
    assert f[4] > 90.0
