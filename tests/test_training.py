"""The learning layer: seed split, datasets, BC, DAgger's aggregation, the shield, evaluation."""

import dataclasses
import json

import numpy as np
import pytest
import torch

from ltima.experts.paper import PAPER_CONFIG
from ltima.experts.policy import MILPExpert
from ltima_gym import XCELL, LTIMAEnv, Scenario, World
from ltima_gym import kernel
from ltima.training.imitation.bc import BCArgs, fit
from ltima.training.common.dataset import FIELDS, load_dataset, read_episode, write_episode
from ltima.training.imitation.demos import generate, rollout, train_cases
from ltima.training.policies.net import HybridPolicyNet
from ltima.training.policies.learned import LearnedPolicy, load_policy, save_policy
from ltima.training.policies.baselines import RandomPolicy
from ltima.training.common.envs import env_spec
from ltima.training.policies.shield import ShieldedPolicy, proposal_is_safe
from ltima.training.common.suites import SEED_RANGES, SuiteCase, check_seeds, suite


@pytest.fixture(autouse=True)
def _own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("LTIMA_CACHE", str(tmp_path / "cache"))


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    root = tmp_path_factory.mktemp("demos")
    counts = generate(root, train_cases(3), workers=1, progress=False)
    assert counts["written"] == 3
    return root


@pytest.fixture(scope="module")
def maneuver_data(tmp_path_factory):
    """The paper's formulation flies split-S in scenarios 1, 3 and 5: labels with maneuvers."""
    root = tmp_path_factory.mktemp("paper-demos")
    from ltima.training.imitation.demos import _manifest, init_dataset

    init_dataset(root, _manifest(PAPER_CONFIG))
    for name in ("paper1", "paper3", "paper5", "paper2"):
        write_episode(root, rollout(f"paper:{name}", config=dataclasses.asdict(PAPER_CONFIG)))
    return load_dataset(root)


def _spec():
    return env_spec(LTIMAEnv("paper1"))


# -- the seed split ------------------------------------------------------------------------------
def test_heldout_suite_uses_only_heldout_seeds_and_training_refuses_them(tmp_path):
    cases = suite("heldout")
    seeds = [int(c.key.split(":")[1]) for c in cases if c.key.split(":")[0] in ("street", "hard")]
    assert len(seeds) >= 250 and all(s in SEED_RANGES["heldout"] for s in seeds)
    assert not set(SEED_RANGES["train"]) & set(SEED_RANGES["heldout"])
    assert not set(SEED_RANGES["validation"]) & set(SEED_RANGES["heldout"])
    assert {c.key.split(":")[0] for c in cases} == {"file", "street", "hard"}
    with pytest.raises(ValueError, match="heldout"):
        check_seeds([seeds[0]], "train")
    with pytest.raises(ValueError, match="evaluation case"):
        generate(tmp_path / "d", [SuiteCase("paper:paper1")], progress=False)
    with pytest.raises(ValueError, match="not a train seed"):
        generate(tmp_path / "d", [SuiteCase(f"street:{seeds[0]}")], progress=False)
    assert not (tmp_path / "d").exists()  # refused before anything was written
    from ltima.training.imitation.dagger import DAggerArgs

    a = DAggerArgs()
    last = a.first_seed + a.rounds * a.episodes_per_round
    assert last in SEED_RANGES["train"]
    assert a.validation_episodes < len(SEED_RANGES["validation"])
    with pytest.raises(ValueError, match="heldout"):
        train_cases(1, start=SEED_RANGES["heldout"].start, kind="hard")


# -- datasets -----------------------------------------------------------------------------------
def test_dataset_round_trips_exactly_and_resumes(demos, tmp_path):
    episode = rollout("street:7")
    root = tmp_path / "d"
    from ltima.training.imitation.demos import _manifest, init_dataset

    init_dataset(root, _manifest(MILPExpert(XCELL).config))
    path = write_episode(root, episode)
    back = read_episode(path)
    for f in FIELDS:
        np.testing.assert_array_equal(back[f], np.asarray(episode[f]), err_msg=f)
    t = len(episode["choices"])
    assert back["obs"].shape[0] == t + 1 and episode["label_ok"].all()
    # resume: the three episodes there are kept, one new is written, none twice
    counts = generate(demos, train_cases(4), progress=False)
    assert counts == {"written": 1, "skipped": 3, "steps": counts["steps"], "failed_labels": 0}
    data = load_dataset(demos)
    assert sorted(e["case"] for e in data.episodes) == [f"street:{i}" for i in range(4)]
    # an interrupted write leaves a temp file, which loading ignores
    (demos / "episodes" / "expert-street-9.tmp.npz").write_bytes(b"partial")
    assert len(load_dataset(demos).episodes) == 4


def test_dataset_bad_input_is_a_clear_error(tmp_path, demos):
    with pytest.raises(ValueError, match="no dataset"):
        load_dataset(tmp_path / "missing")
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(demos, broken)
    f = sorted((broken / "episodes").glob("*.npz"))[0]
    f.write_bytes(f.read_bytes()[:200])
    with pytest.raises(ValueError, match="truncated"):
        load_dataset(broken)
    other = dataclasses.replace(MILPExpert(XCELL).config, horizon=7)
    with pytest.raises(ValueError, match="expert_config"):
        generate(demos, train_cases(1), config=other, progress=False)


# -- the policy network ---------------------------------------------------------------------------
def test_masked_head_never_picks_an_unavailable_maneuver():
    torch.manual_seed(0)
    spec = _spec()
    net = HybridPolicyNet(spec["obs_size"], 3, 2)
    with torch.no_grad():
        net.choice.bias[:] = torch.tensor([-5.0, 5.0, 5.0])  # it wants maneuvers
    policy = LearnedPolicy(net, np.zeros(spec["obs_size"]), np.ones(spec["obs_size"]), spec)
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(500, spec["obs_size"])).astype(np.float32)
    masks = np.ones((500, 3), bool)
    masks[:, 1:] = rng.random((500, 2)) < 0.5
    choice, command = policy.predict(obs, masks)
    assert masks[np.arange(500), choice].all()
    assert (choice > 0).mean() > 0.5  # where a maneuver is allowed, it takes it
    assert np.all(np.abs(command) <= XCELL.v_max)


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


# -- DAgger -----------------------------------------------------------------------------------------
def test_dagger_labels_the_learners_own_states(tmp_path, demos):
    data = load_dataset(demos)
    policy, _ = fit(data, BCArgs(epochs=3, val_fraction=0.0, hidden=(16,)),
                    data.manifest["env_spec"], "bc")
    ckpt = save_policy(policy, tmp_path / "p.pt")
    counts = generate(tmp_path / "r1", train_cases(1, start=500), source="dagger-r1",
                      learner=str(ckpt), beta=0.0, progress=False)
    ep = read_episode(next((tmp_path / "r1" / "episodes").glob("*.npz")))
    # the learner flew (beta = 0): the flown commands are its own ...
    choice, command = policy.predict(ep["obs"][:-1], ep["masks"][:-1])
    np.testing.assert_allclose(ep["flown_velocities"], command, atol=1e-5)
    # ... and every state it visited carries the expert's label for that state
    i = len(ep["choices"]) // 2
    decision = MILPExpert(XCELL).decide(ep["states"][i], ep["prev_velocities"][i],
                                        SuiteCase("street:500").scenario().world)
    np.testing.assert_allclose(ep["velocities"][i], decision.action["velocity"], atol=1e-3)
    assert not np.allclose(ep["velocities"], ep["flown_velocities"], atol=1e-2)
    both = load_dataset([demos, tmp_path / "r1"])
    assert len(both) == len(data) + counts["steps"]
    # a re-run labels nothing again: every state is known or the episode is there
    assert generate(tmp_path / "r1", train_cases(1, start=500), source="dagger-r1",
                    learner=str(ckpt), beta=0.0, progress=False)["written"] == 0


def test_dagger_refuses_to_resume_a_run_with_another_recipe(tmp_path, demos):
    from ltima.training.imitation.dagger import DAggerArgs, train_dagger

    run = tmp_path / "run"
    run.mkdir()
    made = DAggerArgs(demos=(str(demos),), run=str(run), episodes_per_round=5)
    (run / "args.json").write_text(json.dumps(dataclasses.asdict(made), default=list))
    with pytest.raises(ValueError, match="episodes_per_round = 5, not 6"):
        train_dagger(dataclasses.replace(made, episodes_per_round=6))
    with pytest.raises(ValueError, match="bc.mirror = False, not True"):
        train_dagger(dataclasses.replace(made, bc=BCArgs(mirror=True)))
    assert not (run / "round-1").exists()


def test_dagger_beta_falls_linearly_to_zero():
    from ltima.training.imitation.dagger import beta_schedule

    assert [beta_schedule(i, 4, 0.5) for i in range(1, 5)] == [0.375, 0.25, 0.125, 0.0]


# -- the shield -------------------------------------------------------------------------------------
def test_step_then_brake_agrees_with_the_braking_distance():
    """Flying at a wall across open space: safe exactly when the braking distance (the sum of
    the zero-command steps' displacements) ends short of the wall's margin."""
    v0 = np.array([0.0, 0.0, 0.0, 12.0, 0.0, 0.0])
    s, travelled = v0.copy(), 0.0
    while np.hypot(s[3], s[4]) >= kernel.STOPPED_SPEED:
        nxt = XCELL.lti_step(s, (0.0, 0.0)).state
        travelled += nxt[0] - s[0]
        s = nxt
    for gap, safe in ((travelled + 0.05, True), (travelled - 0.05, False)):
        from ltima_gym import Box

        wall = Box((gap + 5.0, -50.0, -100.0), (gap + 15.0, 50.0, 100.0))  # margin at x = gap
        env = LTIMAEnv(Scenario("wall", World(goal=(-200.0, 0.0, 0.0), obstacles=(wall,)), v0))
        env.reset()
        assert proposal_is_safe(env, {"maneuver": 0, "velocity": np.zeros(2)}) is safe


def test_shielded_random_policy_never_collides():
    env = LTIMAEnv("paper4", max_time=30.0)
    shield = ShieldedPolicy(RandomPolicy(3), XCELL)
    obs, _ = env.reset()
    done = False
    while not done:
        obs, _, term, trunc, _ = env.step(shield.act(obs, env))
        done = term or trunc
    assert not env.trajectory.collided and shield.fallbacks > 0


class _Reckless:
    """Always full speed at +x, into whatever lies ahead."""

    def reset(self) -> None:
        pass

    def act(self, observation, env):
        return {"maneuver": 0, "velocity": np.array([20.0, 0.0], np.float32)}


class _NoExpert:
    def reset(self) -> None:
        pass

    def decide(self, *args):
        raise AssertionError("the filter called the expert")


def test_filter_never_collides_and_never_calls_the_expert():
    from ltima.training.policies.shield import command_candidates

    c = command_candidates(np.array([12.0, 5.0]), XCELL.v_max)
    np.testing.assert_allclose(c[0], [9.0, 3.75])  # the learner's command, 3/4 of it first
    assert np.all(np.linalg.norm(c, axis=1) <= XCELL.v_max + 1e-9)
    assert (np.linalg.norm(c, axis=1) == 0).any()  # hover (braking) is always among them
    from ltima_gym import Box

    wall = Box((100.0, -50.0, -100.0), (110.0, 50.0, 100.0))
    scenario = Scenario("wall", World(goal=(200.0, 0.0, 0.0), obstacles=(wall,)),
                        (0.0, 0.0, 0.0, 10.0, 0.0, 0.0))
    env = LTIMAEnv(scenario, max_time=40.0)
    shield = ShieldedPolicy(_Reckless(), XCELL, expert=_NoExpert(), candidates=True)
    obs, _ = env.reset()
    done, steps = False, 0
    while not done:
        obs, _, term, trunc, info = env.step(shield.act(obs, env))
        done, steps = term or trunc, steps + 1
        assert info["cost"] == 0
    assert not env.trajectory.collided
    assert 0 < shield.fallbacks < steps and shield.expert_steps == 0
    from ltima.training.policies.registry import make_policy

    for bad in ("filter:shield:training/checkpoints/dagger.pt", "shield:milp", "filter:random"):
        with pytest.raises(ValueError, match="wraps a learned policy's checkpoint"):
            make_policy(bad)
    # the same learner unfiltered hits a building
    env.reset()
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(_Reckless().act(None, env))
        done = term or trunc
    assert env.trajectory.collided


class _Hoverer:
    """Always hovers: safe, and never arrives."""

    def reset(self) -> None:
        pass

    def act(self, observation, env):
        return {"maneuver": 0, "velocity": np.zeros(2, np.float32)}


def test_the_watchdog_hands_a_stalled_flight_to_the_expert_until_it_progresses():
    from ltima.training.policies.shield import STALL_PATIENCE

    for patience, arrives in ((None, False), (STALL_PATIENCE, True)):
        env = LTIMAEnv("paper2", max_time=60.0)
        shield = ShieldedPolicy(_Hoverer(), XCELL, candidates=True, patience=patience)
        obs, _ = env.reset()
        shield.reset()
        done, steps = False, 0
        while not done:
            obs, _, term, trunc, _ = env.step(shield.act(obs, env))
            done, steps = term or trunc, steps + 1
        assert env.trajectory.arrived is arrives and not env.trajectory.collided
        if arrives:  # the hoverer's first patience steps are its own, then the expert's
            assert 0 < shield.expert_steps <= steps - STALL_PATIENCE
        else:
            assert shield.expert_steps == 0
    from ltima.training.policies.registry import make_policy

    path = "training/checkpoints/dagger.pt"
    assert make_policy(f"shield:{path}").patience == STALL_PATIENCE
    assert make_policy(f"filter:{path}").patience is None  # the tier without the MILP
    with pytest.raises(ValueError, match="patience"):
        ShieldedPolicy(_Hoverer(), XCELL, patience=0)
    with pytest.raises(ValueError, match="progress"):
        ShieldedPolicy(_Hoverer(), XCELL, progress=-1.0)


# -- evaluation -----------------------------------------------------------------------------------
def test_evaluate_scores_the_expert_100_and_random_0(tmp_path):
    from ltima.training.evaluation.evaluate import evaluate
    from ltima.training.evaluation.report import write_report

    out = evaluate([], "paper", episodes=2, progress=False)
    m = out["policies"]
    assert m["milp"]["score"]["value"] == pytest.approx(100.0)
    assert m["random"]["score"]["value"] == pytest.approx(0.0)
    assert m["milp"]["success"]["value"] == 1.0 and m["random"]["collision"]["value"] == 1.0
    assert m["milp"]["regret_vs_expert"]["median"] == 0.0
    lo, hi = m["milp"]["success"]["ci95"]  # 2 of 2: an interval, not the point 100 %
    assert hi == 1.0 and 0.2 < lo < 0.5
    assert m["milp"]["regret_vs_exact"]["n"] == 2  # paper1 and paper2 ship their eq. (16) times
    paths = write_report(out, tmp_path)
    data = json.loads((tmp_path / "evaluation.json").read_text())
    assert set(data["policies"]) == {"milp", "random"} and all(p.is_file() for p in paths)
    # the second evaluation reads the expert from the cache
    again = evaluate([], "paper", episodes=2, progress=False)
    assert again["results"]["milp"][0].latencies == out["results"]["milp"][0].latencies


def test_rates_carry_wilson_intervals_that_do_not_collapse_at_0_and_1():
    from ltima.training.evaluation.stats import wilson_interval

    z2 = 1.959963984540054 ** 2
    lo, hi = wilson_interval(0, 257)  # none in 257: the upper end is z^2 / (n + z^2) by hand
    assert lo == 0.0 and hi == pytest.approx(z2 / (257 + z2), rel=1e-12)
    lo, hi = wilson_interval(257, 257)
    assert hi == 1.0 and lo == pytest.approx(257 / (257 + z2), rel=1e-12)
    # Wilson's interval is the set of rates q with |p - q| <= z sqrt(q (1 - q) / n): both ends
    # solve it with equality, and they lie either side of p
    for k, n in ((1, 7), (3, 10), (229, 257)):
        p = k / n
        for q in wilson_interval(k, n):
            assert (p - q) ** 2 == pytest.approx(z2 * q * (1 - q) / n, rel=1e-9)
        assert wilson_interval(k, n)[0] < p < wilson_interval(k, n)[1]
    with pytest.raises(ValueError, match="0 <= k <= n"):
        wilson_interval(3, 2)


def test_wilson_intervals_equal_scipys():
    """Against an independent implementation, where scipy is installed (it is no dependency)."""
    from ltima.training.evaluation.stats import wilson_interval

    scipy_stats = pytest.importorskip("scipy.stats")
    for k, n in ((0, 10), (3, 10), (229, 257), (257, 257)):
        ref = scipy_stats.binomtest(k, n).proportion_ci(method="wilson")
        assert wilson_interval(k, n) == pytest.approx((ref.low, ref.high), abs=1e-12)


def test_cli_refuses_unknown_policy_and_suite(capsys):
    from ltima.cli import main

    assert main(["evaluate", "--policy", "no/such.pt"]) == 2
    assert "no policy checkpoint" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["evaluate", "--suite", "mine"])
    assert main(["demos", "--episodes", "1", "--first-seed", "2000000"]) == 2
    assert "heldout" in capsys.readouterr().err


@pytest.mark.slow
def test_ray_round_trip_matches_local_processes(tmp_path):
    """The same tasks on a local Ray instance give the same flights and the same episodes."""
    pytest.importorskip("ray")
    from ltima.training.evaluation.evaluate import fly_suite

    cases = suite("paper", 2)
    local = fly_suite("random", cases, workers=1, progress=False, use_cache=False)
    remote = fly_suite("random", cases, progress=False, use_cache=False, ray_address="local")
    assert [r.path for r in remote] == [r.path for r in local]
    generate(tmp_path / "ray", train_cases(2), ray_address="local", progress=False)
    generate(tmp_path / "inline", train_cases(2), progress=False)
    for a, b in zip(sorted((tmp_path / "ray" / "episodes").glob("*.npz")),
                    sorted((tmp_path / "inline" / "episodes").glob("*.npz"))):
        ea, eb = read_episode(a), read_episode(b)
        np.testing.assert_allclose(ea["obs"], eb["obs"], atol=1e-4)


def test_shipped_checkpoints_fit_the_env():
    from ltima.cli.learning import CHECKPOINTS, shipped_policies

    found = [p for p in shipped_policies() if not p.startswith(("shield:", "filter:"))]
    assert {p.rsplit("/", 1)[-1] for p in found} >= {"bc.pt", "dagger.pt"}
    env = LTIMAEnv("paper1")
    obs, _ = env.reset()
    from pathlib import Path

    from ltima.training.policies.registry import make_policy

    for path in found:
        policy = make_policy(path)  # .pt checkpoints and the SB3 baselines' .zip
        assert env.action_space.contains(policy.act(obs, env))
        assert (CHECKPOINTS / (Path(path).stem + ".md")).is_file()


def test_minari_export_reloads_the_expert_episodes(demos, tmp_path, monkeypatch):
    minari = pytest.importorskip("minari")
    pytest.importorskip("h5py")
    from ltima.training.imitation.minari_export import export_minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    export_minari(demos, "ltima/test-expert-v0")
    data = minari.load_dataset("ltima/test-expert-v0")
    ours = load_dataset(demos)
    assert data.total_episodes == len(ours.episodes) and data.total_steps == len(ours)
    ep = next(data.iterate_episodes())
    first = read_episode(next(iter(sorted((demos / "episodes").glob("*.npz")))))
    np.testing.assert_array_equal(ep.observations, first["obs"])
    np.testing.assert_array_equal(ep.actions["velocity"], first["flown_velocities"])


def test_route_features_point_at_the_corner_round_a_building():
    from ltima_gym import Box
    from ltima.training.common.features import route_features

    # a wall of a building between start and goal: the shortest path turns at its enlarged corner
    world = World(goal=(100.0, 0.0, 0.0), obstacles=(Box((40.0, -30.0, -100.0), (50.0, 10.0, 100.0)),))
    f = route_features(world, np.array([[0.0, 0.0]]))[0]
    np.testing.assert_allclose(f[0:2], [35.0, 15.0], atol=1e-6)  # corner (40-5, 10+5)
    np.testing.assert_allclose(f[2:4], [55.0, 15.0], atol=1e-6)  # then (50+5, 10+5)
    expected = np.hypot(35, 15) + 20.0 + np.hypot(45, 15)
    assert f[4] == pytest.approx(expected, rel=1e-6)
    open_space = route_features(World(goal=(30.0, 40.0, 0.0)), np.array([[0.0, 0.0]]))[0]
    np.testing.assert_allclose(open_space, [30, 40, 30, 40, 50], atol=1e-5)


def test_reobserve_replays_the_states_with_another_observation(demos, tmp_path):
    from ltima.training.imitation.demos import reobserve

    n = reobserve(demos, tmp_path / "r64", {"n_rays": 64}, workers=1)
    a, b = load_dataset(demos), load_dataset(tmp_path / "r64")
    assert n == len(a.episodes) and b.obs.shape == (len(a), a.obs.shape[1] + 48)
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.obs[:, :12], b.obs[:, :12])  # everything but the rays
    assert b.manifest["env_kwargs"] == {"n_rays": 64}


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


def test_robust_demonstrator_keeps_the_widened_margin():
    """With label_margin the expert plans round margins widened by it: its flight keeps that
    much more clearance than the nominal expert's, which rides the true margin."""
    world = SuiteCase("hard:3").scenario().world
    clearance = {}
    for margin in (0.0, 0.75):
        ep = rollout("hard:3", label_margin=margin)
        assert ep["arrived"] and not ep["collided"]
        pts = np.c_[ep["states"][:, :2], np.zeros(len(ep["states"]))]
        clearance[margin] = world.path_clearance(pts)
    assert 5.0 - 1e-3 <= clearance[0.0] < 5.5
    assert clearance[0.75] >= 5.75 - 1e-3


def test_numpy_act_matches_the_torch_network(maneuver_data):
    data = maneuver_data
    policy, _ = fit(data, BCArgs(epochs=5, val_fraction=0.0, hidden=(32, 32)),
                    data.manifest["env_spec"])
    env = LTIMAEnv("paper3")
    obs, _ = env.reset()
    for _ in range(6):
        action = policy.act(obs, env)
        choice, command = policy.predict(obs, env.action_masks()[None])
        assert action["maneuver"] == choice[0]
        np.testing.assert_allclose(action["velocity"], command[0], atol=1e-4)
        obs, _, term, trunc, _ = env.step(action)
        if term or trunc:
            break


def test_label_widening_is_graded_by_the_room_a_state_leaves():
    from ltima_gym import Box
    from ltima.training.imitation.demos import _widening

    world = World(goal=(100.0, 0.0, 0.0), obstacles=(Box((40.0, -30.0, -100.0), (50.0, -10.0, 100.0)),))
    at = lambda y: np.array([45.0, y, 0.0, 0.0, 0.0, 0.0])  # above the box's top face at y = -10
    assert _widening(world, at(0.0), 1.5) == 1.5           # 10 m from the box: room for all of it
    assert _widening(world, at(-4.4), 1.5) == 0.5          # 0.6 m beyond the 5 m margin
    assert _widening(world, at(-4.9), 1.5) == 0.0          # 0.1 m: no widening, the true margin
    assert _widening(world, at(0.0), 0.0) == 0.0


def test_evaluation_reloads_a_checkpoint_that_was_rewritten(tmp_path):
    import os

    from ltima.training.evaluation.evaluate import _policy_for
    from ltima.training.policies.net import HybridPolicyNet
    from ltima.training.policies.learned import LearnedPolicy, save_policy

    spec = _spec()
    ones = np.ones(spec["obs_size"])
    path = tmp_path / "last.pt"
    for hidden in ((8,), (16,)):  # a training run rewriting its last checkpoint
        net = HybridPolicyNet(spec["obs_size"], 3, 2, hidden, components=1)
        save_policy(LearnedPolicy(net, ones * 0, ones, spec, "hppo"), path)
        os.utime(path, ns=(hidden[0], hidden[0]))  # a new version, even within one clock tick
        assert _policy_for(str(path)).net.trunk[0].out_features == hidden[0]
