"""The learners' extra inputs (route, local geometry) and the y-mirror augmentation."""

import dataclasses

import numpy as np
import pytest

from ltima_gym import LTIMAEnv, Scenario, World
from ltima_gym.world import Box, Street
from ltima.training.imitation.bc import BCArgs, fit
from ltima.training.common.dataset import load_dataset
from ltima.training.imitation.demos import generate, train_cases
from ltima.training.common.features import (LOCAL_SIZE, check_features, feature_inputs, feature_size, local_features, mirror_inputs)
from ltima.training.common.envs import env_spec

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


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    root = tmp_path_factory.mktemp("demos")
    generate(root, train_cases(2), workers=1, progress=False)
    return root


def test_fit_with_mirror_adds_a_twin_of_every_uncontested_row(demos):
    data = load_dataset(demos)
    spec = data.manifest["env_spec"]
    plain, _ = fit(data, BCArgs(epochs=1, val_fraction=0.0, hidden=(16,)), spec)
    both, _ = fit(data, BCArgs(epochs=1, val_fraction=0.0, hidden=(16,), mirror=True), spec)
    uncontested = int((data.masks[data.label_ok].sum(axis=1) == 1).sum())
    assert both.meta["train_rows"] == plain.meta["train_rows"] + uncontested
    # the twins' goal y is the rows' negated: the normalisation's mean says so
    y = spec["observation_slices"]["goal"][0] + 1
    rows = data.obs[data.label_ok]
    twins = rows[data.masks[data.label_ok].sum(axis=1) == 1]
    n = plain.meta["train_rows"]
    expected = (plain.obs_mean[y] * n - twins[:, y].sum()) / (n + uncontested)
    assert both.obs_mean[y] == pytest.approx(expected, abs=1e-4)
    with pytest.raises(ValueError, match="maneuver_weight"):
        fit(data, BCArgs(epochs=1, maneuver_weight=0.0), spec)


def test_train_bc_cli_takes_the_trunk_mirror_and_features(demos, tmp_path, capsys):
    from ltima.cli import main
    from ltima.training.policies.learned import load_policy

    assert main(["train", "bc", "--data", str(demos), "--out", str(tmp_path), "--epochs", "2",
                 "--hidden", "16", "8", "--mirror", "--features", "route", "--features",
                 "local"]) == 0
    path = capsys.readouterr().out.split("wrote ")[-1].strip()
    policy = load_policy(path)
    args = policy.meta["args"]
    assert args["hidden"] == [16, 8] and args["mirror"] and policy.features == FEATS
    assert policy.net.trunk[0].in_features == policy.spec["obs_size"] + feature_size(FEATS)
