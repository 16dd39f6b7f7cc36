"""Behaviour cloning: the loss falls and beats chance; route features; the y-mirror."""


import numpy as np
import pytest

from ltima.training.common.dataset import load_dataset
from ltima.training.common.suites import SuiteCase
from ltima.training.imitation.bc import BCArgs, fit
from ltima.training.policies.learned import load_policy, save_policy
from ltima_gym import LTIMAEnv


def test_bc_loss_falls_and_beats_chance_at_choosing_maneuvers(maneuver_data):
    data = maneuver_data
    contested = data.masks.sum(1) > 1
    assert (data.choices > 0).sum() >= 3 and contested.sum() >= 3
    args = BCArgs(epochs=150, batch_size=64, val_fraction=0.0, hidden=(64, 64))
    policy, info = fit(data, args, data.manifest["env_spec"])
    h = info["history"]
    assert h[-1]["train_loss"] < h[0]["train_loss"] - 1.0
    choice, command = policy.predict(data.obs, data.masks)
    # on contested steps (a maneuver could start) chance, uniform over the allowed choices,
    # is at most 1/2; the learned head gets them all
    accuracy = (choice[contested] == data.choices[contested]).mean()
    assert accuracy == 1.0, accuracy
    err = np.linalg.norm(command - data.velocities, axis=1)
    assert np.median(err[data.choices == 0]) < 1.5  # m/s, against a 0-20 m/s range


def test_route_feature_policy_learns_and_shield_prefers_its_own_alternatives(demos, tmp_path):
    data = load_dataset(demos)
    policy, info = fit(data, BCArgs(epochs=20, val_fraction=0.0, hidden=(32,), features=("route",)),
                       data.manifest["env_spec"])
    assert info["history"][-1]["train_loss"] < info["history"][0]["train_loss"]
    back = load_policy(save_policy(policy, tmp_path / "r.pt"))
    assert back.features == ("route",)
    env = LTIMAEnv(SuiteCase("street:1").scenario())
    obs, _ = env.reset()
    proposals = back.proposals(obs, env, limit=4)
    assert len(proposals) >= 1 and proposals[0]["maneuver"] == back.act(obs, env)["maneuver"]
    with pytest.raises(ValueError, match="features"):
        back.predict(obs)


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
