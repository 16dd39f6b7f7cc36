"""The hybrid SAC: its critic target and losses on hand-made batches, masked maneuvers never
chosen, a checkpoint that load_policy flies, a resumed run, and a fit that learns."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from ltima.training.policies.learned import load_policy
from ltima.training.rl.hsac import (
    Agent,
    HSACArgs,
    Replay,
    _act,
    actor_losses,
    critic_loss,
    critic_target,
    sample_commands,
    train_hsac,
    update,
)

IN, C, D = 5, 3, 2


def _agent(q_values=(1.0, 2.0, 4.0), log_alpha=(0.0, -100.0)) -> Agent:
    """Zero actor (uniform over allowed choices, commands at tanh(0) with a tiny spread) and
    critics whose every output is ``q_values``."""
    agent = Agent.build(IN, C, D, HSACArgs(hidden=(8,)), np.zeros(IN, np.float32),
                        np.ones(IN, np.float32), ())
    with torch.no_grad():
        for p in agent.actor.parameters():
            p.zero_()
        agent.actor.log_std.bias.fill_(-5.0)
        for q in (*agent.q, *agent.q_target):
            q[-1].weight.zero_()
            q[-1].bias.copy_(torch.tensor(q_values))
        agent.log_alpha.copy_(torch.tensor(log_alpha))
    return agent


def _batch(n=4, mask=(True, False, True), done=0.0, reward=1.0, choice=0):
    m = torch.tensor([mask] * n)
    return {"x": torch.zeros(n, IN), "x1": torch.zeros(n, IN), "m": m, "m1": m,
            "c": torch.full((n,), choice), "u": torch.zeros(n, D),
            "r": torch.full((n,), reward), "d": torch.full((n,), done)}


def test_the_critic_target_is_the_soft_value_by_hand():
    agent = _agent(log_alpha=(math.log(0.2), -100.0))  # alpha_c = 0.2, alpha_u = 0
    # pi = 1/2 on the allowed choices 0 and 2: V = (1 + 4) / 2 + 0.2 log 2
    y = critic_target(agent, _batch(), gamma=0.9)
    assert torch.allclose(y, torch.full((4,), 1.0 + 0.9 * (2.5 + 0.2 * math.log(2))))
    assert torch.allclose(critic_target(agent, _batch(done=1.0), 0.9), torch.ones(4))
    # the critic's error on the taken choice: Q(s, 0) = 1 against y, for both critics
    loss = critic_loss(agent, _batch(), HSACArgs(gamma=0.9))
    assert float(loss.detach()) == pytest.approx(2 * (1.0 - float(y[0])) ** 2, rel=1e-5)


def test_the_actor_loss_by_hand_and_masked_choices_carry_no_weight():
    agent = _agent(log_alpha=(math.log(0.5), -100.0))
    out = actor_losses(agent, _batch(), HSACArgs())
    # sum_c pi_c (-Q_c + alpha_c log pi_c) over the allowed: -(1 + 4)/2 - 0.5 log 2
    assert float(out["actor"].detach()) == pytest.approx(-2.5 - 0.5 * math.log(2), rel=1e-5)
    assert float(out["entropy_c"]) == pytest.approx(math.log(2), rel=1e-5)
    log_pc, u, log_pu = sample_commands(agent.actor, torch.zeros(4, IN),
                                        torch.tensor([[True, False, True]] * 4))
    assert torch.all(log_pc[:, 1] < -1e6) and torch.all(u.abs() < 0.05)
    assert torch.isfinite(log_pu).all()


def test_masked_maneuvers_are_never_chosen():
    agent = _agent()
    with torch.no_grad():  # a policy that prefers the maneuvers
        agent.actor.choice.bias.copy_(torch.tensor([-5.0, 5.0, 5.0]))
    rng = np.random.default_rng(0)
    mask = np.array([[True, False, False], [True, True, False]] * 200)
    for explore in (True, False):
        c, u = _act(agent, np.zeros((400, IN), np.float32), mask, rng, explore)
        assert mask[np.arange(400), c].all() and (np.abs(u) <= 1).all()
        assert (c[1::2] == 1).mean() > (0.4 if explore else 0.9)


def test_updates_fit_the_critic_and_move_the_policy_toward_the_better_choice():
    torch.manual_seed(0)
    agent = Agent.build(IN, C, D, HSACArgs(hidden=(32, 32)), np.zeros(IN, np.float32),
                        np.ones(IN, np.float32), ())
    rng = np.random.default_rng(0)
    replay = Replay(512, IN, C, D)
    c = rng.integers(0, C, 512)
    replay.add(x=rng.normal(size=(512, IN)).astype(np.float32),
               x1=np.zeros((512, IN), np.float32), m=np.ones((512, C), bool),
               m1=np.ones((512, C), bool), c=c, u=np.zeros((512, D), np.float32),
               r=(c == 2).astype(np.float32), d=np.ones(512, np.float32))  # choice 2 pays 1
    args = HSACArgs(hidden=(32, 32))
    first = update(agent, replay.sample(rng, 256), args)
    for _ in range(300):
        last = update(agent, replay.sample(rng, 256), args)
    assert last["q"] < 0.2 * first["q"]
    log_pc, _, _ = sample_commands(agent.actor, torch.zeros(1, IN), torch.ones(1, C, dtype=bool))
    assert log_pc[0].argmax() == 2


def test_a_short_run_checkpoints_resumes_and_flies_through_load_policy(tmp_path):
    args = HSACArgs(steps=1600, learning_starts=400, eval_every=800, eval_episodes=2,
                    buffer_size=4000, hidden=(16,), out=str(tmp_path))
    path = train_hsac(args)
    run = path.parent
    assert (run / "state.pt").is_file() and (run / "replay.npz").is_file()
    policy = load_policy(path)
    assert policy.kind == "hsac" and policy.net.components == 1
    again = train_hsac(HSACArgs(**{**args.__dict__, "steps": 2400, "run": str(run)}))
    assert again == path
    rows = (run / "curve.csv").read_text().strip().splitlines()
    assert [int(r.split(",")[0]) for r in rows[1:]] == [800, 1600, 2400]  # continued
    with pytest.raises(ValueError, match="resume it with the same hidden"):
        train_hsac(HSACArgs(**{**args.__dict__, "hidden": (8,), "run": str(run)}))


def test_bad_settings_are_refused(tmp_path):
    with pytest.raises(ValueError, match="heldout"):
        train_hsac(HSACArgs(seed=2_000_000, out=str(tmp_path)))
    with pytest.raises(ValueError, match="tau must be in"):
        train_hsac(HSACArgs(tau=2.0, out=str(tmp_path)))


def test_the_collision_penalty_reaches_the_training_env():
    # paper 6's 10 m street leaves only its centre line free: a lateral command collides at once
    from ltima.training.common.envs import make_vector_env
    from ltima_gym.env import RewardWeights

    vec = make_vector_env("ltima/PaperScenario6-v0", 2, reward=RewardWeights(collision=300.0))
    vec.reset(seed=0)
    _, reward, terminated, _, _ = vec.step(
        {"maneuver": np.zeros(2, int), "velocity": np.array([[10, 8], [10, 0]], np.float32)})
    assert terminated.tolist() == [True, False]
    assert reward.tolist() == [-301.0, -1.0]  # -300 on the collision, -1 s of time each
    with pytest.raises(ValueError, match="collision_penalty"):
        train_hsac(HSACArgs(collision_penalty=-1.0, out="unused"))
