"""The one grammar of policy specs (ltima.training.policies.registry), rule by rule."""

from __future__ import annotations

import sys
import types

import numpy as np
import pytest

from ltima.experts.policy import MILPExpert
from ltima.training.policies.baselines import RandomPolicy
from ltima.training.policies.learned import LearnedPolicy
from ltima.training.policies.registry import (
    checkpoint_path,
    is_import_path,
    make_policy,
    shipped_names,
    shipped_policies,
)
from ltima.training.policies.sb3 import SB3Policy
from ltima.training.policies.shield import ShieldedPolicy
from ltima_gym import LTIMAEnv


class Hover:
    """A user's own policy: hover in place."""

    def reset(self) -> None:
        pass

    def act(self, observation, env):
        return {"maneuver": 0, "velocity": np.zeros(2, dtype=np.float32)}


@pytest.fixture
def user_module(monkeypatch):
    module = types.ModuleType("my_agents.hover")
    module.Hover = Hover
    module.instance = Hover()
    module.not_a_policy = 42
    monkeypatch.setitem(sys.modules, "my_agents", types.ModuleType("my_agents"))
    monkeypatch.setitem(sys.modules, "my_agents.hover", module)
    return module


def test_builtins_come_first():
    from ltima.training.policies.baselines import GoalSeeker, RouteFollower

    assert isinstance(make_policy("milp"), MILPExpert)
    assert isinstance(make_policy("random"), RandomPolicy)
    assert isinstance(make_policy("goal-seeker"), GoalSeeker)
    assert isinstance(make_policy("route-follower"), RouteFollower)


def test_short_names_load_the_shipped_checkpoints_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "dagger").write_text("a file named like a short name does not shadow it")
    names = shipped_names()
    assert {"bc", "dagger", "hppo-dagger", "ppo", "sac", "maskppo"} <= set(names)
    assert isinstance(make_policy("dagger"), LearnedPolicy)
    assert isinstance(make_policy("ppo"), SB3Policy)
    assert shipped_policies() == ["goal-seeker", "route-follower", *names, "shield:dagger",
                                  "filter:dagger"]
    assert checkpoint_path("filter:dagger").name == "dagger.pt"


def test_a_path_with_a_suffix_is_a_checkpoint_path(tmp_path):
    path = checkpoint_path("dagger")
    assert path is not None
    copy = tmp_path / "mine.pt"
    copy.write_bytes(path.read_bytes())
    policy = make_policy(str(copy))
    assert isinstance(policy, LearnedPolicy) and policy.path == str(copy)
    with pytest.raises(ValueError, match="no policy checkpoint"):
        make_policy(str(tmp_path / "missing.pt"))


def test_wrappers_take_any_learned_spec_and_refuse_the_rest():
    for spec in ("shield:dagger", "filter:hppo-dagger"):
        assert isinstance(make_policy(spec), ShieldedPolicy)
    for bad in ("shield:milp", "filter:random", "filter:shield:dagger"):
        with pytest.raises(ValueError, match="wraps a learned policy"):
            make_policy(bad)


def test_an_import_path_gives_the_object_or_calls_the_factory(user_module):
    assert is_import_path("my_agents.hover:Hover") and not is_import_path("runs/x.pt")
    assert not is_import_path("pkg.module:policy.pt")
    assert make_policy("my_agents.hover:instance") is user_module.instance
    made = make_policy("my_agents.hover:Hover")
    assert isinstance(made, Hover) and made is not user_module.instance
    env = LTIMAEnv("paper1")
    obs, _ = env.reset()
    assert env.action_space.contains(made.act(obs, env))


@pytest.mark.parametrize("spec, match", [
    ("my_agents.hover:missing", "has no attribute 'missing'"),
    ("my_agents.hover:not_a_policy", "is not a policy"),
    ("no_such_package.mod:thing", "cannot import 'no_such_package.mod'"),
    ("nothing-known", "unknown policy 'nothing-known'.*shipped checkpoint"),
    ("", "non-empty string"),
])
def test_a_spec_that_names_nothing_says_what_is_allowed(user_module, spec, match):
    with pytest.raises(ValueError, match=match):
        make_policy(spec)
