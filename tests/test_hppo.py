"""The hybrid-action PPO (training/hppo.py): its distribution against hand computations,
masking, a short run that trains, checkpoints, resumes and reloads, and bad input."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from ltima.training.common.features import ROUTE_SIZE, route_features
from ltima.training.rl.hppo import (HPPOArgs, HybridDistribution, _inputs, route_potential, shaping_reward, train_hppo)
from ltima.training.common.envs import make_vector_env
from ltima.training.common.hyperparams import apply_hyperparams, load_hyperparams
from ltima.training.policies.net import HybridPolicyNet
from ltima.training.policies.learned import LearnedPolicy, load_policy, save_policy
from ltima.training.common.envs import env_spec


def _normal_logpdf(u, mu, sigma):
    return float(np.sum(-0.5 * ((u - mu) / sigma) ** 2 - np.log(sigma) - 0.5 * np.log(2 * np.pi)))


def test_log_prob_and_entropy_equal_a_hand_computation():
    logits = torch.tensor([[0.5, 1.0, -0.3]])
    mask = torch.tensor([[True, False, True]])  # the first maneuver is not allowed
    mean = torch.tensor([[[[0.1, -0.2]], [[0.0, 0.0]], [[0.4, 0.3]]]])  # (1, C=3, K=1, D=2)
    log_std = torch.tensor([[[[-1.0, -0.5]], [[0.0, 0.0]], [[-0.2, -2.0]]]])
    dist = HybridDistribution(logits, mask, torch.zeros(1, 3, 1), mean, log_std)
    p0, p2 = math.exp(0.5), math.exp(-0.3)
    p0, p2 = p0 / (p0 + p2), p2 / (p0 + p2)
    u = np.array([0.35, 0.1])
    expected = math.log(p2) + _normal_logpdf(u, np.array([0.4, 0.3]), np.exp([-0.2, -2.0]))
    got = dist.log_prob(torch.tensor([2]), torch.tensor(np.array([u]), dtype=torch.float32))
    assert float(got) == pytest.approx(expected, rel=1e-5)
    h_gauss = lambda ls: float(np.sum(np.array(ls) + 0.5 * np.log(2 * np.pi * np.e)))
    expected_h = (-(p0 * math.log(p0) + p2 * math.log(p2))
                  + p0 * h_gauss([-1.0, -0.5]) + p2 * h_gauss([-0.2, -2.0]))
    assert float(dist.entropy()) == pytest.approx(expected_h, rel=1e-5)


def test_mixture_log_prob_is_the_mixture_density():
    logits = torch.tensor([[0.0, 0.0]])
    mix = torch.tensor([[[0.3, -0.4], [0.0, 0.0]]])  # K = 2 components
    mean = torch.tensor([[[[0.5, 0.0], [-0.5, 0.0]], [[0.0, 0.0], [0.0, 0.0]]]])
    log_std = torch.full((1, 2, 2, 2), -1.0)
    dist = HybridDistribution(logits, torch.tensor([[True, True]]), mix, mean, log_std)
    w = np.exp([0.3, -0.4]) / np.exp([0.3, -0.4]).sum()
    u = np.array([0.2, 0.1])
    dens = sum(wk * math.exp(_normal_logpdf(u, np.array(m), np.exp([-1.0, -1.0])))
               for wk, m in zip(w, ([0.5, 0.0], [-0.5, 0.0])))
    got = dist.log_prob(torch.tensor([0]), torch.tensor(np.array([u]), dtype=torch.float32))
    assert float(got) == pytest.approx(math.log(0.5) + math.log(dens), rel=1e-5)


def test_masked_choices_have_zero_probability():
    torch.manual_seed(0)
    n = 4000
    mask = torch.ones(n, 3, dtype=torch.bool)
    mask[:, 1] = False
    mask[: n // 2, 2] = False
    logits = torch.tensor([[-2.0, 5.0, 5.0]]).expand(n, 3)  # it wants what is masked
    dist = HybridDistribution(logits, mask, torch.zeros(n, 3, 1), torch.zeros(n, 3, 1, 2),
                              torch.zeros(n, 3, 1, 2))
    c, _ = dist.sample()
    assert mask[torch.arange(n), c].all()
    assert (c[n // 2:] == 2).float().mean() > 0.9
    assert float(dist.log_prob(torch.ones(n, dtype=torch.long), torch.zeros(n, 2)).max()) < -1e6


def _short(tmp_path, **kw):
    args = dict(steps=512, num_envs=8, num_steps=32, minibatches=2, update_epochs=2,
                eval_every=1, eval_episodes=2, out=str(tmp_path))
    args.update(kw)
    return HPPOArgs(**args)


def test_a_short_run_trains_checkpoints_resumes_and_reloads_identically(tmp_path):
    path = train_hppo(_short(tmp_path))
    run = path.parent
    assert path.is_file() and (run / "last.pt").is_file()
    lines = (run / "curve.csv").read_text().splitlines()
    assert len(lines) == 1 + 2  # header, one validation per update
    state = torch.load(run / "state.pt", weights_only=False)
    assert state["update"] == 2 and state["global_step"] == 512
    # resume: the same run folder continues after update 2
    train_hppo(_short(tmp_path, steps=1024, run=str(run)))
    state = torch.load(run / "state.pt", weights_only=False)
    assert state["update"] == 4 and state["global_step"] == 1024
    assert len((run / "curve.csv").read_text().splitlines()) == 1 + 4
    snaps = sorted((run / "snapshots").glob("step-*.pt"))  # every validated checkpoint kept
    assert [p.name for p in snaps] == [f"step-{n:010d}.pt" for n in (256, 512, 768, 1024)]
    assert snaps[-1].read_bytes() == (run / "last.pt").read_bytes()
    # the saved agent acts as the trained actor does
    policy = load_policy(run / "last.pt")
    assert policy.kind == "hppo"
    net = HybridPolicyNet(policy.spec["obs_size"], 3, 2, (256, 256), components=1)
    net.load_state_dict(state["actor"])
    vec = make_vector_env("ltima/RandomStreet-v0", 16)
    obs, _ = vec.reset(seed=3)
    x = torch.as_tensor((obs - policy.obs_mean) / policy.obs_std)
    masks = policy.masks_from(obs)
    choice, command = net.decide(x, torch.as_tensor(masks))
    got_c, got_u = policy.predict(obs, masks)
    np.testing.assert_array_equal(got_c, choice.numpy())
    np.testing.assert_allclose(got_u, command.numpy() * policy.v_max, rtol=1e-5, atol=1e-5)


def test_warm_start_from_a_bc_checkpoint_and_its_refusals(tmp_path):
    from ltima_gym import LTIMAEnv

    spec = env_spec(LTIMAEnv("random"))
    net = HybridPolicyNet(spec["obs_size"], 3, 2, (64, 64), components=4)
    ones = np.ones(spec["obs_size"])
    bc = save_policy(LearnedPolicy(net, ones * 0, ones, spec, "bc"), tmp_path / "bc.pt")
    path = train_hppo(_short(tmp_path, steps=256, init=str(bc)))
    assert load_policy(path).net.components == 4
    # a policy with route features: the rollout computes them for every env at every step
    size = spec["obs_size"] + ROUTE_SIZE
    routed_net = HybridPolicyNet(size, 3, 2, (64, 64), components=4)
    routed = save_policy(LearnedPolicy(routed_net, np.zeros(size), np.ones(size), spec, "bc",
                                       features=("route",)), tmp_path / "route.pt")
    back = load_policy(train_hppo(_short(tmp_path / "routed", steps=256, init=str(routed))))
    assert back.features == ("route",) and back.net.trunk[0].in_features == size
    vec = make_vector_env("ltima/RandomStreet-v0", 3)
    obs, _ = vec.reset(seed=5)
    x = _inputs(obs, vec, ("route",))
    for i in range(3):  # what the saved policy computes from a single env in that world
        env = LTIMAEnv(vec.scenarios[i])
        env_obs, _ = env.reset()
        np.testing.assert_array_equal(x[i, :spec["obs_size"]], env_obs)
        np.testing.assert_array_equal(x[i, spec["obs_size"]:],
                                      route_features(env.world, env.state[None, :2])[0])
    other = dict(spec, ray_range=30.0)
    moved = save_policy(LearnedPolicy(net, ones * 0, ones, other, "bc"), tmp_path / "other.pt")
    with pytest.raises(ValueError, match="ray_range"):
        train_hppo(_short(tmp_path, init=str(moved)))


def test_bad_input_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="unknown env id"):
        train_hppo(_short(tmp_path, env="ltima/NoSuchEnv-v0"))
    with pytest.raises(ValueError, match="heldout"):
        train_hppo(_short(tmp_path, seed=2_000_001))
    with pytest.raises(ValueError, match="minibatches"):
        train_hppo(_short(tmp_path, minibatches=3))
    bad = tmp_path / "hp.yml"
    bad.write_text("ltima/RandomStreet-v0:\n  learning_rate: 0.1\n")
    with pytest.raises(ValueError, match="learning_rate is not a setting of HPPOArgs"):
        apply_hyperparams(HPPOArgs(), load_hyperparams("hppo", "ltima/RandomStreet-v0", bad))
    shipped = apply_hyperparams(HPPOArgs(), load_hyperparams("hppo", "ltima/RandomStreet-v0"))
    assert shipped.hidden == (256, 256)
    with pytest.raises(ValueError, match="unknown features"):
        train_hppo(_short(tmp_path, features=("rays",)))


def test_from_scratch_with_route_features_and_a_warm_start_keeps_its_inputs(tmp_path):
    back = load_policy(train_hppo(_short(tmp_path / "a", steps=256, features=("route",))))
    assert back.features == ("route",)
    size = back.spec["obs_size"] + ROUTE_SIZE
    assert back.net.trunk[0].in_features == size and back.obs_mean.shape == (size,)
    plain = load_policy(train_hppo(_short(tmp_path / "b", steps=256)))
    with pytest.raises(ValueError, match="keeps its network's inputs"):
        train_hppo(_short(tmp_path / "c", init=plain.path, features=("route",)))
    with pytest.raises(ValueError, match="trained with features .'route',.*same features"):
        train_hppo(_short(tmp_path / "a", steps=512, run=str(Path(back.path).parent)))


@pytest.mark.slow
def test_hppo_from_scratch_learns_to_arrive(tmp_path):
    # a uniformly random policy arrives on none of the validation streets (it collides);
    # 100,000 steps of the hybrid PPO (~20 s) arrive on a quarter or more of them
    from ltima.training.evaluation.evaluate import validate

    assert validate("random", 30)["success"] == 0.0
    path = train_hppo(HPPOArgs(steps=100_000, eval_every=25, eval_episodes=30,
                               out=str(tmp_path)))
    from ltima.training.common.runs import read_curve

    success = read_curve(path.parent)["val_success"]
    assert success.max() >= 0.25, success


def test_heldout_curves_fly_every_snapshot_once(tmp_path, monkeypatch):
    import ltima.training.evaluation.curves as curves
    import ltima.training.evaluation.evaluate as evaluate
    import ltima.training.common.suites as suites

    run = train_hppo(_short(tmp_path, steps=512)).parent  # snapshots at 256 and 512 steps
    cases = suites.suite("heldout")[7:9]  # two generated streets
    monkeypatch.setattr(suites, "suite", lambda name: cases)
    monkeypatch.setenv("LTIMA_CACHE", str(tmp_path / "cache"))
    flown = []
    real = evaluate.fly_suite
    monkeypatch.setattr(evaluate, "fly_suite",
                        lambda spec, *a, **k: flown.append(spec) or real(spec, *a, **k))
    last = curves.heldout_curve(run, points=1)  # at most about one: the last
    assert last["global_step"].tolist() == [512.0]
    ours = real(str(run / "last.pt"), cases, 1, progress=False)
    assert last["success"][0] == np.mean([r.success for r in ours])
    both = curves.heldout_curve(run)  # every snapshot: only the first is flown now
    assert both["global_step"].tolist() == [256.0, 512.0]
    assert sum(s != "milp" for s in flown) == 2
    again = curves.heldout_curve(run)  # read back, nothing flown
    assert sum(s != "milp" for s in flown) == 2 and again["success"][1] == last["success"][0]
    out = curves.plot_heldout_curves([run], tmp_path / "h.png")
    assert out.stat().st_size > 10_000
    with pytest.raises(ValueError, match="no snapshots"):
        curves.heldout_curve(tmp_path)
    with pytest.raises(ValueError, match="points must be"):
        curves.heldout_curve(run, points=0)


def test_learning_curves_draw_every_agent_and_refuse_other_folders(tmp_path):
    from ltima.training.evaluation.curves import agent_name, plot_curves
    from ltima.training.common.runs import read_curve

    runs = []
    for i, (init, algo, env, extra) in enumerate((
            (None, "hppo", "ltima/RandomStreet-v0", {}),
            ("ckpt/bc.pt", "hppo", "ltima/RandomStreet-v0", {}),
            ("ckpt/dagger.pt", "hppo", "ltima/MixedStreet-v0", {"bc_coef": 0.25}),
            (None, "hppo", "ltima/MixedStreet-v0", {"shaping": 1.0, "reverse_curriculum": 0.5}),
            (None, "ppo", "ltima/RandomStreet-v0", {}))):
        run = tmp_path / f"run{i}"
        run.mkdir()
        (run / "args.json").write_text(json.dumps({"algo": algo, "init": init, "env": env,
                                                   "shaping": 0.0, **extra}))
        (run / "curve.csv").write_text("global_step,wall_s,val_success,val_collision\n"
                                       "1000,1.0,0.2,0.1\n2000,2.0,0.4,0.0\n")
        runs.append(run)
    assert [agent_name(r) for r in runs] == [
        "hybrid PPO, from scratch", "hybrid PPO, after bc.pt",
        "hybrid PPO, after dagger.pt, demonstrations in the loss (MixedStreet-v0)",
        "hybrid PPO, from scratch, shaped + reverse curriculum (MixedStreet-v0)",
        "SB3 PPO (flat Box)"]
    out = plot_curves(runs, tmp_path / "curves.png")
    assert out.stat().st_size > 10_000
    with pytest.raises(ValueError, match="no curve.csv"):
        read_curve(tmp_path)


def test_the_validation_log_keeps_the_best_across_a_resume(tmp_path):
    from ltima.training.common.runs import ValidationLog, read_curve

    log = ValidationLog(tmp_path)
    assert log.record(100, 1.0, {"success": 0.5, "collision": 0.2, "mean_return": 1.0})
    assert not log.record(200, 2.0, {"success": 0.6, "collision": 0.4, "mean_return": 2.0})
    again = ValidationLog(tmp_path)  # a resumed run reads the best back
    assert not again.record(300, 3.0, {"success": 0.3, "collision": 0.0, "mean_return": 0.0})
    assert again.record(400, 4.0, {"success": 0.4, "collision": 0.0, "mean_return": 0.0})
    assert list(read_curve(tmp_path)["global_step"]) == [100, 200, 300, 400]


def test_ppo_lagrangian_raises_its_multiplier_while_over_the_cost_limit(tmp_path):
    # a random-ish early policy enters margins (collides) in many episodes: with a limit of 0
    # the multiplier can only grow, and it is kept with the run for a resume
    run_args = _short(tmp_path, steps=1024, cost_limit=0.0, lagrangian_lr=0.5)
    path = train_hppo(run_args)
    state = torch.load(path.parent / "state.pt", weights_only=False)
    assert state["penalty"] > 0.0 and "cost_critic" in state
    # a limit no policy exceeds lets the multiplier fall back to (and stay at) zero
    loose = train_hppo(_short(tmp_path, steps=512, cost_limit=1e6, lagrangian_init=2.0))
    assert torch.load(loose.parent / "state.pt", weights_only=False)["penalty"] == 0.0
    with pytest.raises(ValueError, match="cost_limit must be >= 0"):
        train_hppo(_short(tmp_path, cost_limit=-1.0))


def test_the_vector_env_reports_the_margin_cost_the_ppo_lagrangian_reads():
    vec = make_vector_env("ltima/PaperScenario6-v0", 2)  # a 10 m street: margins everywhere
    vec.reset(seed=0)
    _, _, terminated, _, info = vec.step({"maneuver": np.zeros(2, np.int64),
                                          "velocity": np.array([[0.0, 20.0], [20.0, 0.0]])})
    assert info["cost"].tolist() == [1.0, 0.0] and terminated.tolist() == [True, False]


def test_two_runs_started_in_the_same_second_get_their_own_folders(tmp_path):
    from ltima.training.common.runs import run_dir

    first, second = run_dir("hppo", 0, tmp_path), run_dir("hppo", 0, tmp_path)
    assert first != second and first.is_dir() and second.is_dir()


def test_the_shaping_potential_is_the_route_length_around_a_building():
    from ltima_gym import Box, Scenario, World
    from ltima_gym.vector import LTIMAVectorEnv

    # one box enlarged to [10, 30] x [-10, 10], goal behind it at (40, 0), open space: from
    # (0, 0) the route passes (10, 10) and (30, 10): 10 sqrt 2 + 20 + 10 sqrt 2 m
    world = World(goal=(40.0, 0.0, 0.0), obstacles=(Box((15, -5, -100), (25, 5, 100)),))
    start = Scenario("one-box", world, np.zeros(6))
    vec = LTIMAVectorEnv(2, scenario=start)
    vec.reset(seed=0)
    v_max = env_spec(vec.single_env)["v_max"]
    route = 20.0 + 20.0 * math.sqrt(2.0)
    np.testing.assert_allclose(route_potential(vec, 2.0, v_max), [-2.0 * route / v_max] * 2)
    vec.step({"maneuver": np.zeros(2, np.int64), "velocity": np.array([[0.0, 10.0], [0.0, 0.0]])})
    moved = vec.state[0, :2]  # in sight of corner (10, 10) now
    by_hand = math.hypot(10.0 - moved[0], 10.0 - moved[1]) + 20.0 + 10.0 * math.sqrt(2.0)
    np.testing.assert_allclose(route_potential(vec, 1.0, v_max, np.array([True, False])),
                               [-by_hand / v_max])


def test_shaping_telescopes_to_minus_the_first_potential():
    # gamma Phi(s') - Phi(s), Phi = 0 at the terminal state: an episode's discounted shaping
    # is -Phi(s_0), whatever the path; a truncated step keeps its Phi(s')
    phis, gamma = np.array([-7.0, -5.0, -6.0, -2.0]), 0.9
    terminal = np.array([False, False, True])
    f = shaping_reward(phis[:-1], phis[1:], terminal, gamma)
    np.testing.assert_allclose(f, [gamma * -5 + 7, gamma * -6 + 5, 0 + 6])
    assert sum(gamma ** t * f[t] for t in range(3)) == pytest.approx(-phis[0])
    cut = shaping_reward(phis[:-1], phis[1:], np.zeros(3, bool), gamma)
    assert cut[-1] == pytest.approx(gamma * -2 + 6)


def test_a_shaped_run_trains_and_a_bad_weight_is_refused(tmp_path):
    path = train_hppo(_short(tmp_path, steps=256, shaping=1.0, features=("route",)))
    assert load_policy(path).features == ("route",)
    with pytest.raises(ValueError, match="shaping must be a finite weight >= 0"):
        train_hppo(_short(tmp_path, shaping=-1.0))



def test_the_behaviour_cloning_term_by_hand():
    from ltima.training.rl.hppo import BC_SIGMA, bc_loss

    torch.manual_seed(0)
    net = HybridPolicyNet(4, 3, 2, (8,), components=2)
    x = torch.randn(5, 4)
    mask = torch.tensor([[True, False, False]] * 3 + [[True, True, True]] * 2)
    choice = torch.tensor([0, 0, 0, 2, 1])
    command = torch.rand(5, 2) * 2 - 1
    with torch.no_grad():
        logits, mix, mean, _ = net(x)
        got = float(bc_loss(net, x, mask, choice, command))
    by_hand = []
    for i in range(5):
        lg = logits[i].masked_fill(~mask[i], -1e9)
        ce = -torch.log_softmax(lg, -1)[choice[i]]
        err = ((mean[i, choice[i]] - command[i]) ** 2).sum(-1)
        k = int(err.argmin())
        wta = -torch.log_softmax(mix[i, choice[i]], -1)[k]
        by_hand.append(ce + wta + err[k] / (2 * BC_SIGMA ** 2))
    assert got == pytest.approx(float(torch.stack(by_hand).mean()), rel=1e-5)


def test_a_run_with_demonstrations_takes_the_bc_term_and_refuses_half_of_it(tmp_path):
    from ltima.training.imitation.demos import generate, train_cases

    demos = tmp_path / "demos"
    generate(demos, train_cases(1), workers=1, progress=False)
    path = train_hppo(_short(tmp_path, steps=256, bc_data=(str(demos),), bc_coef=0.5))
    assert path.is_file()
    with pytest.raises(ValueError, match="needs both bc_data"):
        train_hppo(_short(tmp_path, bc_coef=0.5))
    with pytest.raises(ValueError, match="needs both bc_data"):
        train_hppo(_short(tmp_path, bc_data=(str(demos),)))
    with pytest.raises(ValueError, match="no dataset at"):
        train_hppo(_short(tmp_path, bc_data=(str(tmp_path / "nope"),), bc_coef=0.5))


def test_reverse_starts_move_back_along_the_route_and_need_generated_streets(tmp_path):
    from ltima.experts.cost_to_go import cost_to_go
    from ltima.training.rl.hppo import ReverseStarts

    starts = ReverseStarts("mixed")
    rng = np.random.default_rng(0)
    drawn = [starts(rng) for _ in range(40)]
    moved = [sc for sc in drawn if "@" in sc.name]
    assert 20 <= len(moved) < 40  # three in four, where the point clears the margins
    for sc in moved:  # at level 0: at hover, 10 m of route from the goal, outside the margins
        route = cost_to_go(sc.world).waypoints(sc.start_state[None, :2])[0, 4]
        assert route == pytest.approx(10.0, abs=1e-6)
        np.testing.assert_array_equal(sc.start_state[3:], 0.0)
        assert not sc.world.point_collides(sc.start_state[:3])
    starts.level = 0.5
    far = [cost_to_go(sc.world).waypoints(sc.start_state[None, :2])[0, 4]
           for sc in (starts(rng) for _ in range(40)) if "@" in sc.name]
    assert max(far) > 20.0
    starts.level = 1.0
    assert not any("@" in starts(rng).name for _ in range(10))  # the streets' own starts
    path = train_hppo(_short(tmp_path, env="ltima/MixedStreet-v0", steps=256,
                             reverse_curriculum=0.5))
    assert path.is_file()
    with pytest.raises(ValueError, match="needs an env of generated streets"):
        train_hppo(_short(tmp_path, env="ltima/PaperScenario1-v0", reverse_curriculum=0.5))
    with pytest.raises(ValueError, match="reverse_curriculum must be a fraction"):
        train_hppo(_short(tmp_path, reverse_curriculum=2.0))
