"""The SB3 VecEnv over the compiled vector env: the same MDP as FlatBoxAction(LTIMAEnv)."""

import numpy as np

from ltima.training.rl.sb3_vec import LTIMAVecEnv
from ltima_gym import FlatBoxAction, LTIMAEnv


def test_sb3_vec_env_steps_the_same_mdp_with_same_step_autoreset():
    single = FlatBoxAction(LTIMAEnv("paper2"))
    vec = LTIMAVecEnv(2, {"scenario": "paper2"})
    obs_s, _ = single.reset()
    obs_v = vec.reset()
    np.testing.assert_allclose(obs_v[0], obs_s, atol=1e-5)
    action = np.array([1.0, -1.0, -1.0, -0.75, 0.05])  # fly the mode west, a little north
    for _ in range(100):
        obs_s, r_s, term, trunc, _ = single.step(action)
        obs_v, r_v, done, infos = vec.step(np.stack([action, action]))
        assert r_v[0] == np.float32(r_s) and done[0] == (term or trunc)
        if done[0]:
            np.testing.assert_allclose(infos[0]["terminal_observation"], obs_s, atol=1e-5)
            assert infos[0]["is_success"] == single.unwrapped.trajectory.arrived
            assert infos[0]["episode"]["l"] == len(single.unwrapped.trajectory.steps)
            start, _ = single.reset()
            np.testing.assert_allclose(obs_v[0], start, atol=1e-5)  # restarted the same step
            break
        np.testing.assert_allclose(obs_v[0], obs_s, atol=1e-5)
    else:
        raise AssertionError("the episode never ended")


def test_sb3_ppo_trains_on_the_compiled_vec_env():
    import torch
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", LTIMAVecEnv(4, {"scenario": "random"}), n_steps=32, batch_size=64,
                n_epochs=1, seed=0, device="cpu")
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    model.learn(256)
    assert model.num_timesteps >= 256
    after = model.policy.state_dict()
    assert any(not torch.equal(after[k], v) for k, v in before.items())  # it updated
    assert np.isfinite(model.logger.name_to_value["train/value_loss"])
