"""Checkpoints a user hands us, corrupted at random: each loads, or fails with a ValueError that
names the file; never a KeyError, RuntimeError or a broadcast error at the first decision."""

from __future__ import annotations

import copy
import json
import shutil

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ltima.training.common.paths import CHECKPOINTS_DIR
from ltima.training.policies.learned import load_policy
from ltima.training.policies.registry import make_policy
from ltima.training.policies.sb3 import load_sb3_policy
from ltima_gym import LTIMAEnv

DAGGER = torch.load(CHECKPOINTS_DIR / "dagger.pt", map_location="cpu", weights_only=True)
PPO_SIDE = json.loads((CHECKPOINTS_DIR / "ppo.json").read_text())


@pytest.mark.parametrize("mutate, match", [
    (lambda d: d.pop("net"), "lacks \\['net'\\]"),
    (lambda d: d["net"].update(hidden=[7, 7, 7]), "weights do not fit"),
    (lambda d: d["net"].update(hidden=[]), "sizes must be integers"),
    (lambda d: d.update(env_spec={}), "env spec must be a non-empty object"),
    (lambda d: d["env_spec"].pop("v_max"), "no 'v_max'"),
    (lambda d: d.update(obs_mean=d["obs_mean"][:-1]), "obs_mean and obs_std must be"),
    (lambda d: d.update(obs_std=[0.0] * len(d["obs_std"])), "std > 0"),
    (lambda d: d.update(features=["nope"]), "nope"),
    (lambda d: d.update(features=[]), "network takes 33 inputs"),
])
def test_a_broken_checkpoint_names_its_problem(tmp_path, mutate, match):
    data = copy.deepcopy(DAGGER)
    mutate(data)
    path = tmp_path / "broken.pt"
    torch.save(data, path)
    with pytest.raises(ValueError, match=match) as err:
        load_policy(path)
    assert str(path) in str(err.value)


def _flip(data, path, value):
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


_PATHS = [("net",), ("net", "hidden"), ("net", "obs_size"), ("net", "components"),
          ("obs_mean",), ("obs_std",), ("env_spec",), ("env_spec", "obs_size"),
          ("env_spec", "choices"), ("features",), ("kind",), ("state_dict",)]
_VALUES = st.one_of(st.none(), st.integers(-3, 40), st.floats(allow_nan=True), st.text(max_size=3),
                    st.lists(st.integers(-2, 600), max_size=4), st.dictionaries(st.text(max_size=2),
                                                                                st.integers(), max_size=2))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(where=st.sampled_from(_PATHS), value=_VALUES)
def test_a_randomly_corrupted_checkpoint_loads_and_acts_or_is_a_value_error(tmp_path, where, value):
    data = copy.deepcopy(DAGGER)
    _flip(data, where, value)
    path = tmp_path / "random.pt"
    torch.save(data, path)
    try:
        policy = load_policy(path)
    except ValueError as err:
        assert str(path) in str(err)
        return
    env = LTIMAEnv("paper1")
    obs, _ = env.reset()
    assert env.action_space.contains(policy.act(obs, env))  # it loaded: it must act


def test_truncated_files_are_value_errors(tmp_path):
    for name in ("dagger.pt", "ppo.zip"):
        raw = (CHECKPOINTS_DIR / name).read_bytes()
        path = tmp_path / name
        path.write_bytes(raw[: len(raw) // 2])
        if name.endswith(".zip"):
            shutil.copy(CHECKPOINTS_DIR / "ppo.json", tmp_path / "ppo.json")
        with pytest.raises(ValueError, match="not a readable"):
            make_policy(str(path))


@pytest.mark.parametrize("sidecar, match", [
    ("not json", "not valid JSON"),
    ("[1, 2]", "is not a ltima-sb3/1 sidecar"),
    ({k: v for k, v in PPO_SIDE.items() if k != "algo"}, "'algo' must be one of"),
    (PPO_SIDE | {"algo": "ddpg"}, "'algo' must be one of"),
    (PPO_SIDE | {"obs_mean": [0.0]}, "'obs_mean' must be 28 numbers"),
    (PPO_SIDE | {"env_spec": []}, "env spec must be a non-empty object"),
])
def test_a_broken_sb3_sidecar_names_its_problem(tmp_path, sidecar, match):
    shutil.copy(CHECKPOINTS_DIR / "ppo.zip", tmp_path / "ppo.zip")
    text = sidecar if isinstance(sidecar, str) else json.dumps(sidecar)
    (tmp_path / "ppo.json").write_text(text)
    with pytest.raises(ValueError, match=match):
        load_sb3_policy(tmp_path / "ppo.zip")


def test_an_sb3_checkpoint_of_another_algorithm_is_refused(tmp_path):
    with pytest.raises(ValueError, match="is a ppo checkpoint, not sac"):
        load_sb3_policy(CHECKPOINTS_DIR / "ppo.zip", "sac")
    assert np.asarray(PPO_SIDE["obs_mean"]).shape == (28,)
