"""The hybrid PPO: a short run trains, checkpoints, resumes and reloads; warm starts; bad input."""

from pathlib import Path

import numpy as np
import pytest
import torch

from ltima.training.common.envs import env_spec, make_vector_env
from ltima.training.common.features import ROUTE_SIZE, route_features
from ltima.training.common.hyperparams import apply_hyperparams, load_hyperparams
from ltima.training.policies.learned import LearnedPolicy, load_policy, save_policy
from ltima.training.policies.net import HybridPolicyNet
from ltima.training.rl.hppo import HPPOArgs, train_hppo
from ltima.training.rl.rollout import policy_inputs


def test_a_short_run_trains_checkpoints_resumes_and_reloads_identically(short_hppo, tmp_path):
    path = train_hppo(short_hppo(tmp_path))
    run = path.parent
    assert path.is_file() and (run / "last.pt").is_file()
    lines = (run / "curve.csv").read_text().splitlines()
    assert len(lines) == 1 + 2  # header, one validation per update
    state = torch.load(run / "state.pt", weights_only=False)
    assert state["update"] == 2 and state["global_step"] == 512
    # resume: the same run folder continues after update 2
    train_hppo(short_hppo(tmp_path, steps=1024, run=str(run)))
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


def test_warm_start_from_a_bc_checkpoint_and_its_refusals(short_hppo, tmp_path):
    from ltima_gym import LTIMAEnv

    spec = env_spec(LTIMAEnv("random"))
    net = HybridPolicyNet(spec["obs_size"], 3, 2, (64, 64), components=4)
    ones = np.ones(spec["obs_size"])
    bc = save_policy(LearnedPolicy(net, ones * 0, ones, spec, "bc"), tmp_path / "bc.pt")
    path = train_hppo(short_hppo(tmp_path, steps=256, init=str(bc)))
    assert load_policy(path).net.components == 4
    # a policy with route features: the rollout computes them for every env at every step
    size = spec["obs_size"] + ROUTE_SIZE
    routed_net = HybridPolicyNet(size, 3, 2, (64, 64), components=4)
    routed = save_policy(LearnedPolicy(routed_net, np.zeros(size), np.ones(size), spec, "bc",
                                       features=("route",)), tmp_path / "route.pt")
    back = load_policy(train_hppo(short_hppo(tmp_path / "routed", steps=256, init=str(routed))))
    assert back.features == ("route",) and back.net.trunk[0].in_features == size
    vec = make_vector_env("ltima/RandomStreet-v0", 3)
    obs, _ = vec.reset(seed=5)
    x = policy_inputs(obs, vec, ("route",))
    for i in range(3):  # what the saved policy computes from a single env in that world
        env = LTIMAEnv(vec.scenarios[i])
        env_obs, _ = env.reset()
        np.testing.assert_array_equal(x[i, :spec["obs_size"]], env_obs)
        np.testing.assert_array_equal(x[i, spec["obs_size"]:],
                                      route_features(env.world, env.state[None, :2])[0])
    other = dict(spec, ray_range=30.0)
    moved = save_policy(LearnedPolicy(net, ones * 0, ones, other, "bc"), tmp_path / "other.pt")
    with pytest.raises(ValueError, match="ray_range"):
        train_hppo(short_hppo(tmp_path, init=str(moved)))


def test_bad_input_is_a_clear_error(short_hppo, tmp_path):
    with pytest.raises(ValueError, match="unknown env id"):
        train_hppo(short_hppo(tmp_path, env="ltima/NoSuchEnv-v0"))
    with pytest.raises(ValueError, match="heldout"):
        train_hppo(short_hppo(tmp_path, seed=2_000_001))
    with pytest.raises(ValueError, match="minibatches"):
        train_hppo(short_hppo(tmp_path, minibatches=3))
    bad = tmp_path / "hp.yml"
    bad.write_text("ltima/RandomStreet-v0:\n  learning_rate: 0.1\n")
    with pytest.raises(ValueError, match="learning_rate is not a setting of HPPOArgs"):
        apply_hyperparams(HPPOArgs(), load_hyperparams("hppo", "ltima/RandomStreet-v0", bad))
    shipped = apply_hyperparams(HPPOArgs(), load_hyperparams("hppo", "ltima/RandomStreet-v0"))
    assert shipped.hidden == (256, 256)
    with pytest.raises(ValueError, match="unknown features"):
        train_hppo(short_hppo(tmp_path, features=("rays",)))


def test_from_scratch_with_route_features_and_a_warm_start_keeps_its_inputs(short_hppo, tmp_path):
    back = load_policy(train_hppo(short_hppo(tmp_path / "a", steps=256, features=("route",))))
    assert back.features == ("route",)
    size = back.spec["obs_size"] + ROUTE_SIZE
    assert back.net.trunk[0].in_features == size and back.obs_mean.shape == (size,)
    plain = load_policy(train_hppo(short_hppo(tmp_path / "b", steps=256)))
    with pytest.raises(ValueError, match="keeps its network's inputs"):
        train_hppo(short_hppo(tmp_path / "c", init=plain.path, features=("route",)))
    with pytest.raises(ValueError, match="trained with features .'route',.*same features"):
        train_hppo(short_hppo(tmp_path / "a", steps=512, run=str(Path(back.path).parent)))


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


def test_ppo_lagrangian_raises_its_multiplier_while_over_the_cost_limit(short_hppo, tmp_path):
    # a random-ish early policy enters margins (collides) in many episodes: with a limit of 0
    # the multiplier can only grow, and it is kept with the run for a resume
    run_args = short_hppo(tmp_path, steps=1024, cost_limit=0.0, lagrangian_lr=0.5)
    path = train_hppo(run_args)
    state = torch.load(path.parent / "state.pt", weights_only=False)
    assert state["penalty"] > 0.0 and "cost_critic" in state
    # a limit no policy exceeds lets the multiplier fall back to (and stay at) zero
    loose = train_hppo(short_hppo(tmp_path, steps=512, cost_limit=1e6, lagrangian_init=2.0))
    assert torch.load(loose.parent / "state.pt", weights_only=False)["penalty"] == 0.0
    with pytest.raises(ValueError, match="cost_limit must be >= 0"):
        train_hppo(short_hppo(tmp_path, cost_limit=-1.0))


def test_the_vector_env_reports_the_margin_cost_the_ppo_lagrangian_reads():
    vec = make_vector_env("ltima/PaperScenario6-v0", 2)  # a 10 m street: margins everywhere
    vec.reset(seed=0)
    _, _, terminated, _, info = vec.step({"maneuver": np.zeros(2, np.int64),
                                          "velocity": np.array([[0.0, 20.0], [20.0, 0.0]])})
    assert info["cost"].tolist() == [1.0, 0.0] and terminated.tolist() == [True, False]


def test_a_shaped_run_trains_and_a_bad_weight_is_refused(short_hppo, tmp_path):
    path = train_hppo(short_hppo(tmp_path, steps=256, shaping=1.0, features=("route",)))
    assert load_policy(path).features == ("route",)
    with pytest.raises(ValueError, match="shaping must be a finite weight >= 0"):
        train_hppo(short_hppo(tmp_path, shaping=-1.0))


def test_a_run_with_demonstrations_takes_the_bc_term_and_refuses_half_of_it(short_hppo, tmp_path):
    from ltima.training.imitation.demos import generate, train_cases

    demos = tmp_path / "demos"
    generate(demos, train_cases(1), workers=1, progress=False)
    path = train_hppo(short_hppo(tmp_path, steps=256, bc_data=(str(demos),), bc_coef=0.5))
    assert path.is_file()
    with pytest.raises(ValueError, match="needs both bc_data"):
        train_hppo(short_hppo(tmp_path, bc_coef=0.5))
    with pytest.raises(ValueError, match="needs both bc_data"):
        train_hppo(short_hppo(tmp_path, bc_data=(str(demos),)))
    with pytest.raises(ValueError, match="no dataset at"):
        train_hppo(short_hppo(tmp_path, bc_data=(str(tmp_path / "nope"),), bc_coef=0.5))


def _first_update_weights(monkeypatch):
    """Record the actor's weights as each update starts (what a resume or warm start put in)."""
    import ltima.training.rl.hppo as hppo

    seen: list[dict[str, torch.Tensor]] = []
    real = hppo._update

    def spy(ro, targets, agent, *args, **kwargs):
        seen.append({k: v.detach().clone() for k, v in agent.actor.state_dict().items()})
        return real(ro, targets, agent, *args, **kwargs)

    monkeypatch.setattr(hppo, "_update", spy)
    return seen


def test_a_resume_continues_from_the_saved_weights(short_hppo, tmp_path, monkeypatch):
    run = train_hppo(short_hppo(tmp_path, steps=256)).parent
    saved = torch.load(run / "state.pt", weights_only=False)["actor"]
    seen = _first_update_weights(monkeypatch)
    train_hppo(short_hppo(tmp_path, steps=512, run=str(run)))
    assert len(seen) == 1  # one update left
    for k, v in saved.items():
        assert torch.equal(seen[0][k], v), k  # not re-initialised
    after = torch.load(run / "state.pt", weights_only=False)["actor"]
    assert any(not torch.equal(after[k], v) for k, v in saved.items())  # and it trained on


def test_a_warm_start_flies_the_bc_weights_and_freezes_the_actor_first(short_hppo, tmp_path,
                                                                       monkeypatch):
    from ltima_gym import LTIMAEnv

    spec = env_spec(LTIMAEnv("random"))
    torch.manual_seed(5)
    net = HybridPolicyNet(spec["obs_size"], 3, 2, (32, 32), components=2)
    ones = np.ones(spec["obs_size"])
    bc = save_policy(LearnedPolicy(net, ones * 0, ones, spec, "bc"), tmp_path / "bc.pt")
    seen = _first_update_weights(monkeypatch)
    run = train_hppo(short_hppo(tmp_path, steps=768, init=str(bc), freeze_actor_updates=2)).parent
    start = net.state_dict()
    for k, v in seen[0].items():
        if not k.startswith("log_std"):  # the exploration spread is reset; nothing else
            assert torch.equal(v, start[k]), k
    # updates 0 and 1 train the critic only; update 2 the actor too
    assert all(torch.equal(seen[2][k], v) for k, v in seen[0].items())
    final = torch.load(run / "state.pt", weights_only=False)["actor"]
    assert any(not torch.equal(final[k], v) for k, v in seen[2].items())


def _critic(run: Path) -> dict[str, torch.Tensor]:
    return torch.load(run / "state.pt", weights_only=False)["critic"]


def test_shaping_and_the_demonstration_term_change_what_is_learned(short_hppo, tmp_path):
    """The same seed with and without each term: shaping changes the rewards the critic learns
    (the critic's weights differ), the demonstration term the actor's loss (its weights differ,
    and the loss is logged); with neither, two runs are bit-identical."""
    from ltima.training.imitation.demos import generate, train_cases

    def run(name, **kw):
        return train_hppo(short_hppo(tmp_path / name, steps=256, **kw)).parent

    plain, again = run("plain"), run("again")
    assert all(torch.equal(v, _critic(again)[k]) for k, v in _critic(plain).items())
    shaped = run("shaped", shaping=1.0)
    assert any(not torch.equal(v, _critic(shaped)[k]) for k, v in _critic(plain).items())
    demos = tmp_path / "demos"
    generate(demos, train_cases(1), workers=1, progress=False)
    cloned = run("cloned", bc_data=(str(demos),), bc_coef=0.5)
    a = torch.load(plain / "state.pt", weights_only=False)["actor"]
    b = torch.load(cloned / "state.pt", weights_only=False)["actor"]
    assert any(not torch.equal(v, b[k]) for k, v in a.items())
