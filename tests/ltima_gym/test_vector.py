"""The vectorised env against the single env: same scenarios and actions, same outcomes."""

import numpy as np
import pytest

from ltima_gym import LTIMAEnv, Vehicle, random_street
from ltima_gym.vector import LTIMAVectorEnv


def _actions(rng, scenarios, steps, dim=2):
    """Random commands and maneuver requests, after a scripted split-S (accelerate to 15 m/s
    along the start heading, hold, enter) so that maneuvers are compared too."""
    n = len(scenarios)
    man = rng.choice(3, size=(steps, n), p=[0.85, 0.1, 0.05])
    vel = np.stack([rng.uniform(-20, 20, (steps, n)), rng.uniform(-6, 6, (steps, n)),
                    rng.uniform(-3, 3, (steps, n))][:dim], axis=-1)
    heading = np.array([1.0 if sc.start_state[3] >= 0 else -1.0 for sc in scenarios])
    man[:7] = 0
    vel[:7, :, 0] = 15.0 * heading
    vel[:7, :, 1:] = 0.0
    man[7] = 1
    return man, vel


@pytest.mark.parametrize("seed, planar, collision_on",
                         [(0, True, "margin"), (1, True, "margin"), (2, False, "contact")])
def test_vector_env_matches_single_envs(seed, planar, collision_on):
    vehicle = Vehicle(planar=planar)
    rng = np.random.default_rng(seed)
    scenarios = [random_street(np.random.default_rng(100 * seed + i), n_obstacles=(0, 8))
                 for i in range(10)]
    n, steps = len(scenarios), 40
    vec = LTIMAVectorEnv(n, scenario=scenarios[0], vehicle=vehicle, collision_on=collision_on)
    obs_v, _ = vec.reset(seed=seed)
    for i, sc in enumerate(scenarios):  # a different scenario in every slot
        vec._load(i, {"scenario": sc})
    obs_v = vec._obs.copy()
    singles = [LTIMAEnv(sc, vehicle=vehicle, collision_on=collision_on) for sc in scenarios]
    obs_s = np.stack([e.reset(seed=seed)[0] for e in singles])
    np.testing.assert_allclose(obs_v, obs_s, rtol=1e-5, atol=1e-4)
    man, vel = _actions(rng, scenarios, steps, dim=2 if planar else 3)
    done = np.zeros(n, dtype=bool)
    executed = 0
    for k in range(steps):
        obs_v, rew_v, term_v, trunc_v, info = vec.step({"maneuver": man[k], "velocity": vel[k]})
        for i, env in enumerate(singles):
            if done[i]:
                continue  # the vector env autoresets next step; compare live episodes only
            o, r, te, tr, inf = env.step({"maneuver": int(man[k, i]), "velocity": vel[k, i]})
            executed += inf["maneuver"] is not None
            np.testing.assert_allclose(obs_v[i], o, rtol=1e-5, atol=1e-4)
            assert rew_v[i] == pytest.approx(r, abs=1e-9)
            assert (term_v[i], trunc_v[i]) == (te, tr)
            assert info["maneuver_executed"][i] == (inf["maneuver"] != "")
            assert info["cost"][i] == inf["cost"]
            done[i] = te or tr
        if done.all():
            break
    assert executed > 0  # the comparison covered maneuvers too


def test_vector_env_autoresets_and_validates():
    vec = LTIMAVectorEnv(4, scenario="random", random_options={"n_obstacles": (0, 4)})
    obs, _ = vec.reset(seed=3)
    assert obs.shape == (4,) + vec.single_observation_space.shape
    assert vec.observation_space.contains(obs)
    ends = 0
    for _ in range(80):
        obs, rew, term, trunc, _ = vec.step(vec.action_space.sample())
        ends += int((term | trunc).sum())
    assert ends > 0 and np.isfinite(obs).all()
    with pytest.raises(ValueError, match="maneuver must be"):
        vec.step({"maneuver": np.full(4, 5), "velocity": np.zeros((4, 2))})
    with pytest.raises(ValueError, match="shape"):
        vec.step({"maneuver": np.zeros(3, int), "velocity": np.zeros((3, 2))})


def test_make_vec_uses_the_vector_entry_point_with_its_time_limit():
    import gymnasium as gym

    import ltima_gym  # noqa: F401

    vec = gym.make_vec("ltima/PaperScenario6-v0", num_envs=3,
                       vectorization_mode="vector_entry_point", max_episode_steps=4)
    assert isinstance(vec, LTIMAVectorEnv)
    vec.reset(seed=0)
    stop = {"maneuver": np.zeros(3, int), "velocity": np.zeros((3, 2))}
    flags = [vec.step(stop)[3].tolist() for _ in range(4)]
    assert flags == [[False] * 3, [False] * 3, [False] * 3, [True] * 3]


def test_vector_env_refuses_float_maneuvers_and_transposed_commands():
    import numpy as np
    import pytest

    from ltima_gym import LTIMAVectorEnv

    vec = LTIMAVectorEnv(3, scenario="paper1")
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="integers"):
        vec.step({"maneuver": np.array([0, 1.9, 0]), "velocity": np.zeros((3, 2))})
    with pytest.raises(ValueError, match=r"velocity \(3, 2\)"):
        vec.step({"maneuver": np.zeros(3, int), "velocity": np.zeros((2, 3))})
    with pytest.raises(ValueError, match="numbers"):
        vec.step({"maneuver": np.zeros(3, int), "velocity": np.array([["1", "2"]] * 3)})
    vec.step({"maneuver": np.zeros(3, int), "velocity": np.zeros((3, 2))})
