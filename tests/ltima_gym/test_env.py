"""The Gymnasium environment: API checks, determinism, step semantics, rewards, errors, export."""

import json
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import ltima_gym
from ltima_gym import ENV_IDS, Box, FlatBoxAction, LTIMAEnv, RewardWeights, Scenario, Street, World


def act(man=0, vx=0.0, vy=0.0):
    return {"maneuver": man, "velocity": np.array([vx, vy], dtype=np.float32)}


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_checkers_pass_for_every_registered_id(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(FlatBoxAction(gym.make(env_id).unwrapped), warn=False)
    assert env.spec.max_episode_steps == 100 and env.spec.reward_threshold is not None


def test_register_envs_is_idempotent():
    """Registering again registers nothing: Gymnasium only warns when an id is overridden, so
    a warning here is the failure."""
    import warnings

    before = {i: gym.spec(i) for i in ENV_IDS}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym.register_envs(ltima_gym)
        ltima_gym.register_envs()
    assert all(gym.spec(i) is before[i] for i in ENV_IDS)


def rollout(env_id: str, seed: int, steps: int = 30) -> np.ndarray:
    """Observations and rewards of ``steps`` uniformly random actions, resetting on episode end."""
    env = gym.make(env_id)
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(env.action_space.sample())
        out.append(np.append(obs, r))
        if term or trunc:
            obs, _ = env.reset()
    return np.concatenate(out)


def test_uncompiled_kernel_gives_the_same_rollout():
    """NUMBA_DISABLE_JIT=1 (the README's debugging mode) runs the kernel as plain Python: the
    checker passes and a rollout equals the compiled one (this process's) to the last bit."""
    script = (
        "import gymnasium as gym, numpy as np, test_env\n"
        "from gymnasium.utils.env_checker import check_env\n"
        "check_env(gym.make('ltima/RandomStreet-v0').unwrapped, skip_render_check=True)\n"
        "print(test_env.rollout('ltima/RandomStreet-v0', 3, 40).tobytes().hex())\n")
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         cwd=os.path.dirname(__file__), timeout=300,
                         env={**os.environ, "NUMBA_DISABLE_JIT": "1"})
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.strip() == rollout("ltima/RandomStreet-v0", 3, 40).tobytes().hex()


@pytest.mark.parametrize("env_id", ["ltima/RandomStreet-v0", "ltima/PaperScenario3-v0"])
def test_same_seed_same_rollout(env_id):
    np.testing.assert_array_equal(rollout(env_id, 7), rollout(env_id, 7))
    if env_id.startswith("ltima/Random"):
        assert not np.array_equal(rollout(env_id, 7), rollout(env_id, 8))


def test_step_is_the_automaton_step_and_info_reports_it():
    env = LTIMAEnv("paper1")
    env.reset(seed=0)
    x0 = env.state.copy()
    expected = env.vehicle.lti_step(x0, np.array([20.0, 0.0, 0.0]))
    obs, reward, term, trunc, info = env.step(act(0, 20.0, 0.0))
    np.testing.assert_allclose(env.state, expected.state)
    assert info["mode"] == "cruise" and info["maneuver"] == "" and info["duration"] == 1.0
    assert info["t"] == 1.0 and info["saturation"] > 0  # 12 -> 20 is more than 3 m/s^2
    np.testing.assert_allclose(info["command"], expected.command)
    assert reward == pytest.approx(-1.0 + 0.0)  # time only (progress weight 0 by default)
    assert info["clearance"] == pytest.approx(20.0 - abs(env.state[1]))
    sl = env.observation_slices
    np.testing.assert_allclose(obs[sl["velocity"]], env.state[3:5], rtol=1e-6)
    np.testing.assert_allclose(obs[sl["previous_velocity"]], x0[3:5], rtol=1e-6)
    np.testing.assert_allclose(obs[sl["goal"]], [-100 - env.state[0], -env.state[1]], rtol=1e-5)
    assert obs[sl["mode"]].tolist() == [0.0, 1.0]


def test_maneuver_rejected_then_executed():
    env = LTIMAEnv("paper1")
    env.reset(seed=0)
    _, _, _, _, info = env.step(act(1, 12.0, 0.0))  # split-S at 12 m/s: not allowed
    assert info["maneuver"] == "" and "entry speed" in info["maneuver_rejected"]
    assert info["duration"] == 1.0
    env.step(act(0, 16.5, 0.0))  # 12 -> 15
    assert not env.action_masks()[1]  # accelerated over the last step
    env.step(act(0, 15.0, 0.0))  # hold
    assert env.action_masks().tolist() == [True, True, False]
    t = env.t
    _, _, _, _, info = env.step(act(1))
    assert info["maneuver"] == "split-S" and info["duration"] == 5.0 and env.t == t + 5.0
    assert env.state[3] == pytest.approx(-18.0, abs=0.1)
    assert env.trajectory.steps[-1].command is None
    assert len(env.trajectory.steps[-1].path) == 5  # entry, 3 samples, exit


@pytest.mark.parametrize("planar", [True, False])
def test_env_maneuvers_are_the_models_affine_map_and_path(planar):
    # a library whose maneuvers have different sample counts (the kernel pads the path maps)
    loop = ltima_gym.Maneuver("loop", dx_h=0.0, dy_h=30.0, dz=5.0, dpsi_deg=0.0, duration=3.0,
                              v_in=12.0, v_ex=12.0,
                              path_body=((0, 5, 10), (0, 10, 20), (0, 20, 20), (0, 25, 10),
                                         (0, 28, 5)))
    vehicle = ltima_gym.Vehicle(maneuvers=(ltima_gym.SPLIT_S, loop), planar=planar)
    world = World(goal=(-300, 0, 0), street=Street(200))
    for k, v_in in ((1, 15.0), (2, 12.0)):
        start = np.array([3.0, -4.0, 0.0, v_in * 0.6, v_in * 0.8, 0.0])
        env = LTIMAEnv(Scenario("m", world, start), vehicle=vehicle)
        env.reset(seed=0)
        _, _, _, _, info = env.step({"maneuver": k, "velocity": np.zeros(2 if planar else 3)})
        assert info["maneuver"] == vehicle.maneuvers[k - 1].name
        np.testing.assert_allclose(env.state, vehicle.maneuver_step(start, k - 1), atol=1e-12)
        np.testing.assert_allclose(env.trajectory.steps[-1].path,
                                   vehicle.maneuver_path(start, k - 1), atol=1e-12)
    # the loop's path samples climb 20 m; a box above the street's start, clear of both end
    # points and of the straight segment between them, is hit by the sampled path only
    box = Box((10.0, -5.0, 12.0), (20.0, 5.0, 30.0))
    if not planar:
        start = np.array([0.0, 0.0, 0.0, 12.0, 0.0, 0.0])
        world = World(goal=(-300, 0, 0), obstacles=(box,), street=Street(200), safety_margin=0.0)
        assert not world.path_collides(np.array([start[:3], [30.0, 0.0, 5.0]]))
        env = LTIMAEnv(Scenario("m", world, start), vehicle=vehicle)
        env.reset(seed=0)
        _, _, term, _, info = env.step({"maneuver": 2, "velocity": np.zeros(3)})
        assert info["maneuver"] == "loop" and term and info["collided"]


def test_collision_terminates_with_penalty():
    world = World(goal=(-100, 0, 0), obstacles=(Box((20, -5, -100), (30, 5, 100)),),
                  street=Street(40))
    env = LTIMAEnv(Scenario("wall-ahead", world, np.array([0, 0, 0, 12.0, 0, 0])))
    env.reset(seed=0)
    term = False
    for _ in range(3):
        _, reward, term, _, info = env.step(act(0, 20.0, 0.0))
        if term:
            break
    assert term and info["collided"] and info["cost"] == 1.0
    assert reward == pytest.approx(-1.0 - 100.0)
    assert env.trajectory.collided


def test_contact_mode_counts_margin_as_cost_only():
    world = World(goal=(-100, 0, 0), street=Street(40))
    env = LTIMAEnv(Scenario("s", world, np.array([0, 12.0, 0, 0.0, 3.0, 0])), collision_on="contact")
    env.reset(seed=0)
    _, _, term, _, info = env.step(act(0, 0.0, 6.0))  # into the 5 m margin of the north wall
    assert info["cost"] == 1.0 and not term


def test_arrival_mid_segment_counts_and_pays_the_bonus():
    world = World(goal=(10.0, 0.0, 0.0), street=Street(40))
    env = LTIMAEnv(Scenario("near", world, np.array([0, 0, 0, 12.0, 0, 0])))
    env.reset(seed=0)
    _, reward, term, _, info = env.step(act(0, 20.0, 0.0))  # passes through x = 10
    assert term and info["arrived"] and reward == pytest.approx(-1.0 + 100.0)
    assert env.trajectory.arrival_time == 1.0


@pytest.mark.parametrize("offset, arrives", [(0.0, True), (0.5e-6, True), (2e-6, False),
                                             (1e-3, False)])
def test_arrival_is_the_goal_disc_to_within_the_contact_tolerance(offset, arrives):
    """Flying straight along y = 0 past a goal 5 m + offset to the side: the path's closest
    point is 5 + offset from the goal; arrival allows the contact tolerance (1e-6 m), no more."""
    from ltima_gym.world import CONTACT_TOLERANCE

    assert CONTACT_TOLERANCE == 1e-6
    world = World(goal=(10.0, 5.0 + offset, 0.0), street=Street(40))
    env = LTIMAEnv(Scenario("pass", world, np.array([0, 0, 0, 12.0, 0, 0])))
    env.reset(seed=0)
    _, _, term, _, info = env.step(act(0, 12.0, 0.0))  # x from 0 to 12 at y = 0
    assert env.trajectory.steps[-1].next_state[1] == 0.0
    assert bool(info["arrived"]) is arrives and term is arrives


def test_truncation_at_max_time():
    env = LTIMAEnv("paper6", max_time=3.0)
    env.reset(seed=0)
    flags = [env.step(act(0, 12.0, 0.0))[3] for _ in range(3)]
    assert flags == [False, False, True]


def test_progress_shaping_telescopes():
    env = LTIMAEnv("paper2", reward=RewardWeights(progress=1.0))
    env.reset(seed=0)
    total = 0.0
    for _ in range(5):
        total += env.step(act(0, -3.0, 0.0))[4]["rewards"]["progress"]
    d0, d1 = 100.0, np.hypot(env.state[0] + 100, env.state[1])
    assert total == pytest.approx((d0 - d1) / 20.0)


@pytest.mark.parametrize("action, match", [
    ({"maneuver": 0, "velocity": np.array([np.nan, 0.0])}, "finite"),
    ({"maneuver": 0, "velocity": np.array([25.0, 0.0])}, "within"),
    ({"maneuver": 3, "velocity": np.zeros(2)}, r"\[0, 2\]"),
    ({"maneuver": 0, "velocity": np.zeros(3)}, "2 numbers"),
    ({"maneuver": 0, "velocity": "15"}, "2 numbers"),
    ({"maneuver": 0, "velocity": ["15", "0"]}, "2 numbers"),
    ({"maneuver": 0, "velocity": [True, False]}, "2 numbers"),
    ({"maneuver": 0, "velocity": {1.0, 2.0}}, "2 numbers"),
    ({"velocity": np.zeros(2)}, "must be a dict"),
    ([0, 1.0, 2.0], "must be a dict"),
])
def test_bad_actions_raise_clear_errors(action, match):
    env = LTIMAEnv("paper1")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)


@pytest.mark.parametrize("kwargs, match", [
    (dict(scenario="paper9"), "scenario"),
    (dict(max_time=0.0), "max_time"),
    (dict(collision_on="sometimes"), "collision_on"),
    (dict(render_mode="video"), "render_mode"),
])
def test_bad_configs_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        LTIMAEnv(**kwargs)


def test_trajectory_export_keys(tmp_path):
    env = LTIMAEnv("paper3")
    env.reset(seed=0)
    env.step(act(0, 12.0, 0.0))
    env.trajectory.save(tmp_path / "t.json")
    data = json.loads((tmp_path / "t.json").read_text())
    assert set(data) == {"format", "scenario", "world", "steps", "final_state", "arrived",
                         "collided", "arrival_time", "min_clearance"}
    assert set(data["world"]) == {"walls", "obstacles", "goal", "goal_radius", "safety_margin",
                                  "street"}
    assert len(data["world"]["walls"]) == 2 and set(data["world"]["walls"][0]) == {"min", "max"}
    step = data["steps"][0]
    assert set(step) == {"t", "state", "mode", "maneuver", "command", "duration", "next_state",
                         "path"}
    assert step["t"] == 0.0 and len(step["state"]) == 6 and len(step["command"]) == 3
    assert data["min_clearance"] == pytest.approx(env.trajectory.min_clearance())


def test_rgb_render_draws_a_frame():
    env = LTIMAEnv("paper3", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(act(0, 12.0, 0.0))
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert frame.std() > 0  # not blank
    env.close()


def test_flat_box_wrapper_maps_both_ways():
    env = FlatBoxAction(LTIMAEnv("paper1"))
    flat = env.to_flat({"maneuver": 2, "velocity": np.array([10.0, -5.0])})
    back = env.action(flat)
    assert back["maneuver"] == 2
    np.testing.assert_allclose(back["velocity"], [10.0, -5.0], rtol=1e-6)
    with pytest.raises(ValueError, match="shape"):
        env.action(np.zeros(2))


def test_stepping_after_the_episode_ended_is_refused():
    import numpy as np

    from ltima_gym import LTIMAEnv

    env = LTIMAEnv("paper6")
    env.reset()
    done = False
    while not done:  # fly west into the wall of the 10 m street's single free line
        _, _, term, trunc, _ = env.step({"maneuver": 0, "velocity": np.array([0.0, 20.0])})
        done = term or trunc
    assert env.trajectory.collided
    with pytest.raises(RuntimeError, match="collided .* call reset"):
        env.step({"maneuver": 0, "velocity": np.zeros(2)})
    env.reset()  # and a reset starts afresh
    env.step({"maneuver": 0, "velocity": np.zeros(2)})


def test_planar_goal_off_the_plane_is_refused():
    import numpy as np

    from ltima_gym import LTIMAEnv, Scenario, World

    sc = Scenario("high-goal", World(goal=(50.0, 0.0, 10.0)), np.zeros(6))
    with pytest.raises(ValueError, match="z = 10"):
        LTIMAEnv(sc).reset()


def test_bad_construction_and_reset_options_are_clear_errors():
    import gymnasium as gym

    from ltima_gym.vector import LTIMAVectorEnv

    with pytest.raises(ValueError, match="n_rays must be an integer"):
        LTIMAEnv("paper1", n_rays=True)
    with pytest.raises(ValueError, match="random_options must be a dict"):
        LTIMAEnv("random", random_options=[1])
    with pytest.raises(ValueError, match="random_street has no argument 'lanes'"):
        LTIMAEnv("random", random_options={"lanes": 2})
    with pytest.raises(ValueError, match="reward has no component 'speed'"):
        LTIMAEnv("paper1", reward={"speed": 1.0})
    with pytest.raises(ValueError, match="reward must be a RewardWeights"):
        LTIMAEnv("paper1", reward=[1.0])
    env = gym.make("ltima/PaperScenario1-v0", reward={"time": 2.0})  # a dict is the weights
    env.reset(seed=0)
    _, r, *_ = env.step({"maneuver": 0, "velocity": np.zeros(2, np.float32)})
    assert r == pytest.approx(-2.0)
    for bad, match in ((5, "must be a dict"), ({"foo": 1}, "no option 'foo'")):
        with pytest.raises(ValueError, match=match):
            LTIMAEnv("paper1").reset(options=bad)
        with pytest.raises(ValueError, match=match):
            LTIMAVectorEnv(2, "paper1").reset(options=bad)


def test_a_scenario_function_draws_each_episode_from_the_envs_rng():
    from ltima_gym.scenarios import random_street
    from ltima_gym.vector import LTIMAVectorEnv

    def narrow(rng):
        return random_street(rng, width=(30.0, 30.0))

    env = LTIMAEnv(narrow)
    env.reset(seed=4)
    assert env.scenario.world.street.width == 30.0
    assert env.scenario.world == narrow(np.random.default_rng(4)).world
    vec = LTIMAVectorEnv(3, scenario=narrow)
    vec.reset(seed=4)
    assert [s.world.street.width for s in vec.scenarios] == [30.0] * 3
    with pytest.raises(ValueError, match="returned int, not a Scenario"):
        LTIMAEnv(lambda rng: 3).reset(seed=0)


def test_the_street_generators_are_the_envs_own():
    from ltima_gym.env import street_generator

    for kind in ("random", "hard", "mixed"):
        env = LTIMAEnv(kind)
        for seed in range(5):
            env.reset(seed=seed)
            drawn = street_generator(kind)(np.random.default_rng(seed))
            assert env.scenario.world == drawn.world
    with pytest.raises(ValueError, match="a street generator is one of"):
        street_generator("paper1")


def test_reset_and_every_step_return_the_same_info_keys_and_types():
    """What Minari's DataCollector(record_infos=True) needs: no key appears or vanishes, no
    value switches between None and a number, a string or an array."""
    env = LTIMAEnv("paper1")
    _, first = env.reset(seed=0)

    def shape(info):
        return {k: (type(v).__name__, getattr(v, "shape", None),
                    shape(v) if isinstance(v, dict) else None) for k, v in info.items()}

    want = shape(first)
    for action in (act(0, 15.0, 0.0), act(0, 15.0, 0.0), act(1, 0.0, 0.0), act(0, -5.0, 0.0)):
        _, _, term, trunc, info = env.step(action)
        assert shape(info) == want
        if term or trunc:
            break
    assert first["maneuver"] == "" and np.isnan(first["command"]).all()


def test_minaris_data_collector_records_the_infos(tmp_path, monkeypatch):
    minari = pytest.importorskip("minari", reason="the minari extra: pip install -e '.[minari]'")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    env = minari.DataCollector(gym.make("ltima/PaperScenario1-v0"), record_infos=True)
    env.reset(seed=0)
    for _ in range(6):
        *_, term, trunc, _ = env.step({"maneuver": 0, "velocity": np.array([15.0, 0.0],
                                                                           np.float32)})
        if term or trunc:
            break
    data = env.create_dataset("ltima/infos-test-v0", algorithm_name="constant")
    ep = next(data.iterate_episodes())
    assert list(ep.infos["maneuver"][:2]) in ([b"", b""], ["", ""])
