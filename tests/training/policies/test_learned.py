"""Learned-policy checkpoints: round trips, refusals, the shipped ones fit the env."""

import numpy as np
import pytest

from ltima.training.imitation.bc import BCArgs, fit
from ltima.training.policies.learned import load_policy, save_policy
from ltima_gym import LTIMAEnv


def test_checkpoint_round_trips_and_refuses_another_env(tmp_path, maneuver_data):
    data = maneuver_data
    policy, _ = fit(data, BCArgs(epochs=2, val_fraction=0.0, hidden=(16,)),
                    data.manifest["env_spec"])
    path = save_policy(policy, tmp_path / "p.pt")
    back = load_policy(path)
    np.testing.assert_array_equal(back.predict(data.obs)[1], policy.predict(data.obs)[1])
    env = LTIMAEnv("paper1", n_rays=8)
    obs, _ = env.reset()
    with pytest.raises(ValueError, match="obs_size"):
        back.act(obs, env)
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a readable"):
        load_policy(tmp_path / "junk.pt")
    with pytest.raises(ValueError, match="no policy checkpoint"):
        load_policy(tmp_path / "nothing.pt")


def test_shipped_checkpoints_fit_the_env():
    from ltima.training.common.paths import CHECKPOINTS_DIR
    from ltima.training.policies.registry import shipped_names

    found = shipped_names()
    assert set(found) >= {"bc", "dagger", "hppo-dagger", "ppo", "sac", "maskppo"}
    env = LTIMAEnv("paper1")
    obs, _ = env.reset()

    from ltima.training.policies.registry import make_policy

    for name in found:
        policy = make_policy(name)  # .pt checkpoints and the SB3 baselines' .zip
        assert env.action_space.contains(policy.act(obs, env))
        assert (CHECKPOINTS_DIR / f"{name}.md").is_file()
