"""Hybrid soft actor-critic: SAC on the ``Dict`` action directly, a masked categorical over "fly
the mode" and the maneuvers and a squashed Gaussian command per choice (Delalleau, Peter, Alonso
and Logut 2019; the per-choice parameters of P-DQN, Xiong et al. 2018, and MP-DQN's multi-pass
critic, Bester, James and Konidaris 2019). Neither stable-baselines3 nor sb3-contrib has one;
this is one file in the manner of CleanRL's ``sac_continuous_action.py`` (twin critics with
Polyak-averaged targets, automatic temperatures, a replay buffer, several envs stepped at once).

Why SAC and not MP-DQN: SAC on the flat ``Box`` is already this project's most sample-efficient
baseline from reward alone, and a stochastic per-choice Gaussian actor *is* a
:class:`~ltima.training.policies.net.HybridPolicyNet` (one component), so a trained agent loads
with :func:`~ltima.training.policies.learned.load_policy` and flies bare, behind the shield and
behind the filter like every other learned policy; MP-DQN's deterministic parameter network
would need its own exploration noise and its own policy type.

The policy: ``pi(c | s)`` the masked softmax over choices; for every choice ``c`` a command
``u_c = tanh(mu_c + sigma_c eps)`` in units of ``v_max`` with
``log pi(u_c | s, c) = log N(z; mu_c, sigma_c) - sum log(1 - u_c^2)``. Acting deterministically
(validation, deployment) takes the most likely allowed choice and ``tanh(mu_c)``, which is what
``HybridPolicyNet.decide`` returns.

The critics: ``Q_j(s, u) -> R^C``, the value of each choice given a command; ``Q_j(s, c, u_c)`` is
entry ``c`` of ``Q_j(s, u_c)`` (one pass per choice, MP-DQN's trick, so a choice's value never
reads another choice's command). With ``V(s) = sum_c pi(c|s) [min_j Qbar_j(s, c, u_c) - alpha_u
log pi(u_c | s, c)] + alpha_c H(pi(. | s))`` over the allowed choices, the critics regress
``r + gamma (1 - terminated) V(s')``; the actor minimises ``sum_c pi(c|s) [alpha_u log pi(u_c|s,c)
- min_j Q_j(s, c, u_c)] - alpha_c H(pi(.|s))`` (the expectation over choices exact, the commands
reparameterised). Two temperatures are tuned: ``alpha_u`` towards a command entropy of ``-D``,
``alpha_c`` towards ``choice_entropy`` times ``log`` of the number of allowed choices, over the
states where a maneuver is allowed (elsewhere there is no choice to be uncertain about).

Environment, shaping and curriculum as the hybrid PPO's (:mod:`ltima.training.rl.hppo`): the
compiled vector env, same-step autoreset, a truncated step bootstrapped (``terminated`` alone
ends the return), the route features, potential-based shaping by the cost-to-go and the reverse
curriculum of starts; rewards times ``reward_scale``; inputs normalised by a fixed mean and
deviation from a random rollout, stored in the checkpoint.

A run folder ``runs/hsac__<seed>__<time>/`` holds TensorBoard logs, ``curve.csv``, ``policy.pt``
(the best validation checkpoint), ``last.pt``, and ``state.pt`` with ``replay.npz`` (networks,
optimisers, temperatures and the replay buffer: re-running with ``run=`` continues from the last
validation).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from ltima.training.common.envs import env_spec, make_vector_env, observation_masks, registered_spec
from ltima.training.common.features import check_features, feature_size
from ltima.training.common.hyperparams import require_positive
from ltima.training.common.runs import ValidationLog, jsonable, run_dir
from ltima.training.common.suites import check_seeds
from ltima.training.evaluation.evaluate import validate
from ltima.training.policies.learned import LearnedPolicy, save_policy
from ltima.training.policies.net import HybridPolicyNet
from ltima.training.rl.rollout import policy_inputs, random_rollout_stats
from ltima.training.rl.shaping import ReverseStarts, route_potential, shaping_reward
from ltima_gym.env import RewardWeights

__all__ = ["HSACArgs", "train_hsac", "Replay", "Agent", "sample_commands", "critic_target",
           "critic_loss", "actor_losses", "update"]

LOG_STD = (-5.0, 1.0)
"""Bounds of the command's log std [units of v_max], as :class:`HybridPolicyNet`'s."""


@dataclass
class HSACArgs:
    env: str = "ltima/RandomStreet-v0"
    steps: int = 1_000_000
    """Environment steps in all."""
    seed: int = 0
    num_envs: int = 8
    buffer_size: int = 1_000_000
    batch_size: int = 256
    learning_starts: int = 5_000
    """Environment steps of uniformly random allowed actions before the first update."""
    gradient_steps: int = 2
    """Updates per vector step (``num_envs`` transitions)."""
    gamma: float = 0.99
    tau: float = 0.005
    actor_lr: float = 3e-4
    critic_lr: float = 1e-3
    alpha_lr: float = 3e-4
    hidden: tuple[int, ...] = (256, 256)
    features: tuple[str, ...] = ()
    reward_scale: float = 0.1
    choice_entropy: float = 0.3
    """Target entropy of the choice, as a fraction of ``log`` of the allowed choices' count."""
    shaping: float = 0.0
    reverse_curriculum: float = 0.0
    collision_penalty: float = 100.0
    """The env's penalty on a collision (``RewardWeights.collision``), in reward units."""
    eval_every: int = 50_000
    """Environment steps between validations (and checkpoints)."""
    eval_episodes: int = 60
    out: str = "runs"
    run: str | None = None
    torch_threads: int = 1


class Replay:
    """A ring buffer of transitions: raw inputs (observation and features), masks, choice,
    command [units of v_max], reward (scaled, shaped), ``terminated``."""

    def __init__(self, size: int, in_size: int, n_choices: int, dim: int) -> None:
        self.size, self.n, self.i = size, 0, 0
        self.data = {"x": np.zeros((size, in_size), np.float32),
                     "x1": np.zeros((size, in_size), np.float32),
                     "m": np.zeros((size, n_choices), bool), "m1": np.zeros((size, n_choices), bool),
                     "c": np.zeros(size, np.int64), "u": np.zeros((size, dim), np.float32),
                     "r": np.zeros(size, np.float32), "d": np.zeros(size, np.float32)}

    def add(self, **batch: np.ndarray) -> None:
        k = len(batch["c"])
        idx = (self.i + np.arange(k)) % self.size
        for name, value in batch.items():
            self.data[name][idx] = value
        self.i, self.n = int((self.i + k) % self.size), min(self.n + k, self.size)

    def sample(self, rng: np.random.Generator, k: int) -> dict[str, torch.Tensor]:
        idx = rng.integers(0, self.n, k)
        return {name: torch.as_tensor(v[idx]) for name, v in self.data.items()}

    def save(self, path: Path) -> None:
        arrays: dict[str, Any] = {k: v[:self.n] for k, v in self.data.items()}
        np.savez(path.with_suffix(".tmp.npz"), n=np.array(self.n), i=np.array(self.i), **arrays)
        path.with_suffix(".tmp.npz").replace(path)

    def load(self, path: Path) -> None:
        with np.load(path) as f:
            self.n, self.i = int(f["n"]), int(f["i"])
            for k in self.data:
                self.data[k][:self.n] = f[k]


def _critic(in_size: int, dim: int, n_choices: int, hidden: tuple[int, ...]) -> nn.Sequential:
    layers: list[nn.Module] = []
    size = in_size + dim
    for h in hidden:
        layers += [nn.Linear(size, h), nn.ReLU()]
        size = h
    return nn.Sequential(*layers, nn.Linear(size, n_choices))


@dataclass
class Agent:
    """The actor, the twin critics and their targets, the temperatures, the optimisers."""

    actor: HybridPolicyNet
    q: nn.ModuleList
    q_target: nn.ModuleList
    log_alpha: torch.Tensor
    """``(log alpha_c, log alpha_u)``."""
    obs_mean: np.ndarray
    obs_std: np.ndarray
    features: tuple[str, ...]
    optims: dict[str, torch.optim.Optimizer]

    @classmethod
    def build(cls, in_size: int, n_choices: int, dim: int, args: HSACArgs, obs_mean: np.ndarray,
              obs_std: np.ndarray, features: tuple[str, ...]) -> Agent:
        actor = HybridPolicyNet(in_size, n_choices, dim, tuple(args.hidden), components=1)
        q = nn.ModuleList(_critic(in_size, dim, n_choices, tuple(args.hidden)) for _ in range(2))
        q_target = nn.ModuleList(_critic(in_size, dim, n_choices, tuple(args.hidden))
                                 for _ in range(2))
        q_target.load_state_dict(q.state_dict())
        log_alpha = torch.zeros(2, requires_grad=True)
        optims: dict[str, torch.optim.Optimizer] = {
            "actor": torch.optim.Adam(actor.parameters(), lr=args.actor_lr, foreach=True),
            "q": torch.optim.Adam(q.parameters(), lr=args.critic_lr, foreach=True),
            "alpha": torch.optim.Adam([log_alpha], lr=args.alpha_lr)}
        return cls(actor, q, q_target, log_alpha, obs_mean, obs_std, features, optims)

    def normalise(self, x: torch.Tensor | np.ndarray) -> torch.Tensor:
        return (torch.as_tensor(x) - torch.as_tensor(self.obs_mean)) / torch.as_tensor(self.obs_std)


def sample_commands(actor: HybridPolicyNet, x: torch.Tensor, mask: torch.Tensor
                    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(log pi(c|s) (B, C), u (B, C, D) reparameterised, log pi(u_c|s,c) (B, C))`` at
    normalised inputs ``x``: every choice's squashed Gaussian command (module docstring)."""
    h = actor.trunk(x)
    b, c, d = x.shape[0], actor.n_choices, actor.dim
    log_pc = torch.log_softmax(actor.choice(h).masked_fill(~mask, -1e8), -1)
    mu = actor.mean(h).view(b, c, actor.components, d)[:, :, 0]
    log_std = actor.log_std(h).view(b, c, actor.components, d)[:, :, 0].clamp(*LOG_STD)
    z = mu + log_std.exp() * torch.randn_like(mu)
    u = torch.tanh(z)
    normal = -0.5 * ((z - mu) / log_std.exp()) ** 2 - log_std - 0.5 * math.log(2 * math.pi)
    log_pu = (normal - torch.log(1 - u * u + 1e-6)).sum(-1)
    return log_pc, u, log_pu


def _q_per_choice(q: nn.Module, x: torch.Tensor, u: torch.Tensor, mask: torch.Tensor
                  ) -> torch.Tensor:
    """``(B, C)``: entry ``c`` is ``Q(s, u_c)[c]``, one pass per allowed choice (MP-DQN), 0
    where the choice is masked (the expectations weigh it 0). Maneuvers are allowed in few
    states, so this costs about one pass per state, not ``C``."""
    rows, cols = mask.nonzero(as_tuple=True)
    values = q(torch.cat([x[rows], u[rows, cols]], 1)).gather(1, cols[:, None])[:, 0]
    return torch.zeros(mask.shape, dtype=values.dtype).index_put((rows, cols), values)


def _expected(log_pc: torch.Tensor, mask: torch.Tensor, values: torch.Tensor) -> torch.Tensor:
    """``sum_c pi(c) values_c`` over the allowed choices (masked entries count 0, never NaN)."""
    return torch.where(mask, log_pc.exp() * values, torch.zeros_like(values)).sum(-1)


def critic_target(agent: Agent, batch: dict[str, torch.Tensor], gamma: float) -> torch.Tensor:
    """``r + gamma (1 - terminated) V(s')`` of a batch (module docstring)."""
    alpha_c, alpha_u = agent.log_alpha.detach().exp()
    with torch.no_grad():
        x1, m1 = agent.normalise(batch["x1"]), batch["m1"]
        log_pc, u, log_pu = sample_commands(agent.actor, x1, m1)
        q = torch.min(*(_q_per_choice(qt, x1, u, m1) for qt in agent.q_target))
        v = _expected(log_pc, m1, q - alpha_u * log_pu - alpha_c * log_pc)
        return batch["r"] + gamma * (1.0 - batch["d"]) * v


def critic_loss(agent: Agent, batch: dict[str, torch.Tensor], args: HSACArgs) -> torch.Tensor:
    """Both critics' squared error on the taken choice and command against
    :func:`critic_target`."""
    x = agent.normalise(batch["x"])
    y = critic_target(agent, batch, args.gamma)
    taken = torch.cat([x, batch["u"]], 1)
    return sum((((q(taken).gather(1, batch["c"][:, None])[:, 0] - y) ** 2).mean()
                for q in agent.q), torch.zeros(()))


def actor_losses(agent: Agent, batch: dict[str, torch.Tensor], args: HSACArgs
                 ) -> dict[str, torch.Tensor]:
    """The actor's loss and the temperatures' (module docstring), and the choice's entropy."""
    x, m = agent.normalise(batch["x"]), batch["m"]
    alpha_c, alpha_u = agent.log_alpha.detach().exp()
    log_pc, u, log_pu = sample_commands(agent.actor, x, m)
    q_pi = torch.min(*(_q_per_choice(q, x, u, m) for q in agent.q))
    actor_loss = _expected(log_pc, m, alpha_u * log_pu - q_pi + alpha_c * log_pc).mean()
    entropy_c = -_expected(log_pc, m, log_pc).detach()
    allowed = m.sum(-1)
    several = allowed > 1
    target_c = args.choice_entropy * torch.log(allowed.float())
    alpha_c_loss = (agent.log_alpha[0] * (entropy_c - target_c))[several].sum() / max(
        int(several.sum()), 1)
    cmd_logp = _expected(log_pc.detach(), m, log_pu.detach())
    alpha_u_loss = -(agent.log_alpha[1] * (cmd_logp - u.shape[-1])).mean()
    return {"actor": actor_loss, "alpha": alpha_c_loss + alpha_u_loss,
            "entropy_c": entropy_c.mean()}


def update(agent: Agent, batch: dict[str, torch.Tensor], args: HSACArgs) -> dict[str, float]:
    """One gradient step: the critics, then the actor and the temperatures on the updated
    critics (CleanRL's order), then the targets' Polyak step."""
    q_loss = critic_loss(agent, batch, args)
    agent.optims["q"].zero_grad()
    q_loss.backward()
    agent.optims["q"].step()
    out = actor_losses(agent, batch, args)
    agent.optims["actor"].zero_grad()
    agent.optims["alpha"].zero_grad()
    out["actor"].backward(inputs=list(agent.actor.parameters()))
    agent.optims["actor"].step()
    out["alpha"].backward(inputs=[agent.log_alpha])
    agent.optims["alpha"].step()
    with torch.no_grad():  # Polyak: qbar <- qbar + tau (q - qbar)
        torch._foreach_lerp_(list(agent.q_target.parameters()), list(agent.q.parameters()),
                             args.tau)
    return {"q": float(q_loss.detach()), **{k: float(v.detach()) for k, v in out.items()},
            "alpha_c": float(agent.log_alpha[0].detach().exp()),
            "alpha_u": float(agent.log_alpha[1].detach().exp())}


def _check_args(args: HSACArgs) -> None:
    check_seeds([args.seed], "train")
    require_positive(args, ("steps", "num_envs", "buffer_size", "batch_size", "gradient_steps",
                            "eval_every", "eval_episodes"))
    for name in ("gamma", "tau", "reverse_curriculum"):
        if not 0.0 <= getattr(args, name) <= 1.0:
            raise ValueError(f"{name} must be in [0, 1], got {getattr(args, name)}")
    for name in ("reward_scale", "shaping", "choice_entropy", "actor_lr", "critic_lr",
                 "alpha_lr", "collision_penalty"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {value}")
    if args.learning_starts < 0:
        raise ValueError(f"learning_starts must be >= 0, got {args.learning_starts}")


def _save_state(run: Path, args: HSACArgs, agent: Agent, replay: Replay, global_step: int,
                wall: float) -> None:
    """Everything a resume needs (the replay buffer beside it), written atomically."""
    replay.save(run / "replay.npz")
    state = {"actor": agent.actor.state_dict(), "q": agent.q.state_dict(),
             "q_target": agent.q_target.state_dict(), "log_alpha": agent.log_alpha.detach(),
             "optims": {k: o.state_dict() for k, o in agent.optims.items()},
             "obs_mean": agent.obs_mean.tolist(), "obs_std": agent.obs_std.tolist(),
             "global_step": global_step, "wall": wall, "args": jsonable(dataclasses.asdict(args))}
    torch.save(state, run / "state.tmp")
    (run / "state.tmp").replace(run / "state.pt")


def _resume(run: Path, args: HSACArgs, agent: Agent, replay: Replay) -> tuple[int, float]:
    """Load ``run``'s state and replay buffer into ``agent`` and ``replay``: ``(global step,
    wall time)``, or ``(0, 0.0)`` where there is nothing to resume."""
    path = run / "state.pt"
    if not path.exists():
        return 0, 0.0
    state = torch.load(path, map_location="cpu", weights_only=False)
    for key in ("env", "seed", "features", "hidden"):
        was, now = state["args"][key], jsonable(dataclasses.asdict(args))[key]
        if was != now:
            raise ValueError(f"{run} holds a run with {key} {was!r}, not {now!r}: resume it "
                             f"with the same {key}")
    agent.actor.load_state_dict(state["actor"])
    agent.q.load_state_dict(state["q"])
    agent.q_target.load_state_dict(state["q_target"])
    with torch.no_grad():
        agent.log_alpha.copy_(state["log_alpha"])
    for k, o in agent.optims.items():
        o.load_state_dict(state["optims"][k])
    agent.obs_mean = np.asarray(state["obs_mean"], np.float32)
    agent.obs_std = np.asarray(state["obs_std"], np.float32)
    replay.load(run / "replay.npz")
    return int(state["global_step"]), float(state["wall"])


def _act(agent: Agent, x: np.ndarray, mask: np.ndarray, rng: np.random.Generator,
         explore: bool) -> tuple[np.ndarray, np.ndarray]:
    """Choices ``(N,)`` and commands ``(N, D)`` [units of v_max]: the policy's samples, or
    uniformly random allowed ones before learning starts."""
    if explore:
        c = np.array([rng.choice(np.flatnonzero(m)) for m in mask], dtype=np.int64)
        return c, rng.uniform(-1.0, 1.0, (len(c), agent.actor.dim)).astype(np.float32)
    with torch.no_grad():
        log_pc, u, _ = sample_commands(agent.actor, agent.normalise(x), torch.as_tensor(mask))
        c = torch.distributions.Categorical(logits=log_pc).sample()
        return c.numpy(), u[torch.arange(len(c)), c].numpy()


def train_hsac(args: HSACArgs) -> Path:
    """Train (or resume) the hybrid SAC; returns the best validation checkpoint's path."""
    from torch.utils.tensorboard import SummaryWriter

    _check_args(args)
    torch.set_num_threads(args.torch_threads)
    torch.manual_seed(args.seed)
    starts = None
    if args.reverse_curriculum > 0:
        kwargs = registered_spec(args.env).kwargs
        starts = ReverseStarts(str(kwargs.get("scenario")), kwargs.get("random_options"))
    vec = make_vector_env(args.env, args.num_envs, starts,
                          RewardWeights(collision=args.collision_penalty))
    spec = env_spec(vec.single_env)
    features = check_features(args.features)
    n_choices, dim, v_max = len(spec["choices"]), spec["velocity_dim"], spec["v_max"]
    in_size = spec["obs_size"] + feature_size(features)
    mean, std = random_rollout_stats(vec, spec, args.seed, features)
    agent = Agent.build(in_size, n_choices, dim, args, mean, std, features)
    replay = Replay(args.buffer_size, in_size, n_choices, dim)
    run = Path(args.run) if args.run else run_dir("hsac", args.seed, args.out)
    run.mkdir(parents=True, exist_ok=True)
    global_step, wall0 = _resume(run, args, agent, replay)
    rng = np.random.default_rng([args.seed, global_step])
    torch.manual_seed(args.seed * 1_000_003 + global_step)
    (run / "args.json").write_text(json.dumps({"algo": "hsac",
                                               **jsonable(dataclasses.asdict(args))}, indent=2))
    writer, log = SummaryWriter(str(run)), ValidationLog(run)

    def snapshot(path: Path) -> Path:
        meta = {"args": jsonable(dataclasses.asdict(args)), "global_step": global_step,
                "algo": "hsac"}
        return save_policy(LearnedPolicy(agent.actor, agent.obs_mean, agent.obs_std, spec,
                                         "hsac", meta, features=features), path)

    obs, _ = vec.reset(seed=int(rng.integers(2 ** 31)))
    x = policy_inputs(obs, vec, features)
    phi = route_potential(vec, args.shaping, v_max) if args.shaping > 0 else None
    ep_ret, finished = np.zeros(args.num_envs), []
    next_eval = (global_step // args.eval_every + 1) * args.eval_every
    t_start = time.perf_counter() - wall0
    while global_step < args.steps:
        if starts is not None:
            starts.level = min(1.0, global_step / (args.reverse_curriculum * args.steps))
        mask = observation_masks(obs, spec)
        c, u = _act(agent, x, mask, rng, global_step < args.learning_starts)
        obs, reward, terminated, truncated, info = vec.step(
            {"maneuver": c, "velocity": u.astype(np.float64) * v_max})
        x1 = policy_inputs(obs, vec, features)  # the state reached, before any reset
        ep_ret += reward
        if phi is not None:
            phi_next = route_potential(vec, args.shaping, v_max)
            reward = reward + shaping_reward(phi, phi_next, terminated, args.gamma)
            phi = phi_next
        replay.add(x=x, x1=x1, m=mask, m1=observation_masks(obs, spec), c=c, u=u,
                   r=reward * args.reward_scale, d=terminated.astype(np.float32))
        done = terminated | truncated
        for i in np.flatnonzero(done):
            finished.append((ep_ret[i], bool(info["rewards"]["goal"][i] > 0),
                             bool(info["rewards"]["collision"][i] > 0)))
            ep_ret[i] = 0.0
        if done.any():
            obs = vec.reset_done(done)
            x1 = policy_inputs(obs, vec, features)
            if phi is not None:
                phi[done] = route_potential(vec, args.shaping, v_max, done)
        x = x1
        global_step += args.num_envs
        if global_step >= args.learning_starts and replay.n >= args.batch_size:
            for _ in range(args.gradient_steps):
                stats = update(agent, replay.sample(rng, args.batch_size), args)
        if global_step >= next_eval or global_step >= args.steps:
            next_eval += args.eval_every
            wall = time.perf_counter() - t_start
            if global_step >= args.learning_starts and replay.n >= args.batch_size:
                for k, v in stats.items():
                    writer.add_scalar(f"losses/{k}", v, global_step)
            if finished:
                rets, arrived, collided = zip(*finished)
                writer.add_scalar("charts/episodic_return", float(np.mean(rets)), global_step)
                writer.add_scalar("charts/arrived", float(np.mean(arrived)), global_step)
                writer.add_scalar("charts/collided", float(np.mean(collided)), global_step)
                finished = []
            writer.add_scalar("charts/sps", global_step / max(wall, 1e-9), global_step)
            last = snapshot(run / "last.pt")
            val = validate(last, args.eval_episodes, workers=1)
            for k, v in val.items():
                writer.add_scalar(f"validation/{k}", v, global_step)
            if log.record(global_step, wall, val, last):
                snapshot(run / "policy.pt")
            _save_state(run, args, agent, replay, global_step, wall)
    writer.close()
    return run / "policy.pt"
