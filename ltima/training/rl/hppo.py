"""Hybrid-action PPO: a masked categorical over "fly the mode" and the maneuvers, times a
Gaussian (mixture) over the velocity command with one head per discrete choice, trained on the
``Dict`` action directly (the structure of H-PPO, Fan et al. 2019, and P-DQN's per-choice
parameters). Neither stable-baselines3 nor sb3-contrib has it; this is one file in the manner
of CleanRL's ``ppo_continuous_action.py`` (clipped surrogate, GAE, advantage normalisation,
clipped value loss, linear learning-rate decay, gradient clipping).

The actor is a :class:`~ltima.training.policies.net.HybridPolicyNet` (one mixture component from
scratch;
a behaviour-cloned network, four components, for the warm start), so a trained agent loads with
:func:`~ltima.training.policies.learned.load_policy` and acts like the imitation policies: the most
likely
allowed choice and its most likely component's mean. The critic is a separate MLP. A warm start
keeps the BC network's extra inputs (the route features, :mod:`ltima.training.common.features`): the
actor
and the critic read them, computed from every env's world and state at every step.

The policy's distribution (:class:`HybridDistribution`): choice ``c`` from the masked softmax,
component ``k`` from the choice's mixture weights, command ``u ~ N(mu_ck, sigma_ck)`` in units
of ``v_max`` (clipped to the command box when stepping, the log-probability taken before
clipping as CleanRL does). ``log p(c, u) = log pi(c) + log sum_k w_ck N(u; mu_ck, sigma_ck)``;
entropy ``H(c) + sum_c pi(c) H(u | c)``, exact for one component and, for several, with
``H(u | c)`` replaced by its upper bound ``H(w_c) + sum_k w_ck H(N_ck)``.

Environment: :class:`~ltima_gym.vector.LTIMAVectorEnv` of the env id's kwargs, same-step
autoreset (``reset_done``), a truncated episode bootstrapped with ``gamma V(s_T)``. Rewards are
scaled by the running standard deviation of the discounted return (CleanRL's
``NormalizeReward``); observations by a fixed mean and deviation (from a uniformly random
rollout from scratch, the BC network's own when warm-started), stored in the checkpoint.

Reward shaping (``shaping``, off by default): potential-based (Ng, Harada and Russell 1999),
``r + gamma Phi(s') - Phi(s)`` with ``Phi(s) = -shaping * L(s) / v_max``, ``L`` the length of
the shortest path from the position to the goal around the enlarged obstacles (the expert's
cost-to-go, :mod:`ltima.experts.cost_to_go`), and ``Phi = 0`` at a terminal state, so the discounted
shaped
return of every episode differs from the env's by ``-Phi(s_0)`` alone and the optimal policy is
the env's. It pays for progress along the route, around buildings rather than into them. The
logged returns and the validation are the env's own.

Demonstration-augmented (``bc_data``, ``bc_coef``, as DAPG, Rajeswaran et al. 2018, with a
constant weight): every minibatch also takes as many rows of expert demonstrations and adds
``bc_coef`` times a behaviour-cloning loss on them: the choice's cross-entropy, plus, for the
expert's choice, the mixture component nearest the expert's command made the likely one
(cross-entropy) and pulled onto it (squared error over ``2 BC_SIGMA^2``; winner-takes-all, so
the exploration spread is not trained by it). It keeps the RL policy's commands near the
expert's where RL has no reason to move them.

Safety-constrained variant (``cost_limit``): PPO-Lagrangian (Ray, Achiam and Amodei 2019, as
OmniSafe's ``PPOLag``) on ``info["cost"]`` (entering a safety margin). A second critic learns
the cost's value, GAE gives cost advantages, and the surrogate is PPO's on
``(A_r - lambda A_c) / (1 + lambda)`` (each advantage standardised per minibatch). Before each
update the multiplier steps ``lambda <- max(0, lambda + lagrangian_lr (J_c - cost_limit))``,
``J_c`` the mean episodic cost of the episodes the rollout finished: it grows while the policy
costs more than the limit and shrinks back to 0 when it costs less.

A run folder ``runs/hppo__<seed>__<time>/`` holds TensorBoard logs, ``curve.csv`` (validation
success and collision rate against environment steps and wall time), ``policy.pt`` (the best
validation checkpoint: highest success minus collision rate), ``last.pt`` and ``state.pt``
(everything needed to resume: re-running with ``run=`` continues after the last saved update).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from ltima.training.common.envs import (
    env_spec,
    make_vector_env,
    observation_masks,
    registered_spec,
    require_same_env,
)
from ltima.training.common.features import check_features, feature_size
from ltima.training.common.hyperparams import require_positive
from ltima.training.common.runs import ValidationLog, jsonable, run_dir
from ltima.training.common.suites import check_seeds
from ltima.training.evaluation.evaluate import validate
from ltima.training.policies.learned import LearnedPolicy, load_policy, save_policy
from ltima.training.policies.net import HybridPolicyNet
from ltima.training.policies.registry import checkpoint_path
from ltima.training.rl.agent import bc_loss, demonstrations, mlp, policy_distribution, value_loss
from ltima.training.rl.rollout import ReturnScale, gae, policy_inputs, random_rollout_stats
from ltima.training.rl.shaping import ReverseStarts, route_potential, shaping_reward
from ltima_gym.vector import LTIMAVectorEnv

__all__ = ["HPPOArgs", "train_hppo"]


@dataclass
class HPPOArgs:
    env: str = "ltima/RandomStreet-v0"
    steps: int = 1_000_000
    """Environment steps in all."""
    seed: int = 0
    """Seeds torch and the env's street generator (a training seed)."""
    num_envs: int = 32
    num_steps: int = 64
    """Steps per env per rollout."""
    gamma: float = 0.99
    gae_lambda: float = 0.95
    update_epochs: int = 4
    minibatches: int = 4
    lr: float = 3e-4
    anneal_lr: bool = True
    clip: float = 0.2
    ent_coef: float = 0.003
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    hidden: tuple[int, ...] = (256, 256)
    features: tuple[str, ...] = ()
    """Extra inputs of the actor and the critic (``route``: :mod:`ltima.training.common.features`),
    computed for every env at every step. A warm start takes its BC network's (naming others
    is an error)."""
    reverse_curriculum: float = 0.0
    """Starts that move back from the goal (:class:`ReverseStarts`, envs of generated streets):
    over the first ``reverse_curriculum`` fraction of the steps, three in four episodes start
    at hover on the street's shortest path, at most ``level`` of its length from the goal,
    ``level`` rising linearly from 0 to 1; 0: the street's own start throughout."""
    shaping: float = 0.0
    """Weight of the potential-based shaping by the cost-to-go (module docstring); 0: none."""
    bc_data: tuple[str, ...] = ()
    """Demonstration folders for the behaviour-cloning term (module docstring); () : none."""
    bc_coef: float = 0.0
    """Weight of the behaviour-cloning term on ``bc_data``."""
    init: str | None = None
    """A behaviour-cloned checkpoint to start the actor from (RL fine-tuning after BC): a
    shipped checkpoint's short name (``dagger``) or a path."""
    freeze_actor_updates: int = 5
    """Warm start: the first updates train only the critic, so that the BC policy is not
    pushed around by the advantages of a critic that knows nothing yet."""
    init_log_std: float | None = None
    """The command's log std [units of v_max] the actor starts exploring with; None: -0.5 from
    scratch, -1.0 for a warm start (the BC network's own fitted spread is far narrower)."""
    cost_limit: float | None = None
    """PPO-Lagrangian: the episodic cost ``info["cost"]`` the policy may spend (None: plain
    PPO). Cost counts steps that enter a safety margin, so with the default collision rule
    (entering a margin ends the episode) it bounds the collision rate."""
    lagrangian_lr: float = 0.05
    """Step size of the multiplier's update."""
    lagrangian_init: float = 0.0
    eval_every: int = 10
    """Updates between validations (and checkpoints)."""
    eval_episodes: int = 60
    """Validation streets (half random, half hard; never held-out seeds)."""
    out: str = "runs"
    run: str | None = None
    """An existing run folder to resume."""
    torch_threads: int = 1


@dataclass
class _Agent:
    """The actor, the critics and their optimiser, the input normalisation and the
    Lagrange multiplier: what the updates change and ``state.pt`` keeps."""

    actor: HybridPolicyNet
    critic: nn.Sequential
    cost_critic: nn.Sequential
    optim: torch.optim.Optimizer
    params: list[nn.Parameter]
    obs_mean: np.ndarray
    obs_std: np.ndarray
    features: tuple[str, ...]
    lagrangian: bool
    penalty: float = 0.0
    _mean_t: torch.Tensor = field(init=False, repr=False)
    _std_t: torch.Tensor = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.set_normalisation(self.obs_mean, self.obs_std)

    def set_normalisation(self, mean: np.ndarray, std: np.ndarray) -> None:
        """The inputs' mean and deviation, and their tensors (built once, not at every step)."""
        self.obs_mean, self.obs_std = mean, std
        self._mean_t = torch.as_tensor(mean, dtype=torch.float32)
        self._std_t = torch.as_tensor(std, dtype=torch.float32)

    def normalise(self, x: np.ndarray) -> torch.Tensor:
        return (torch.as_tensor(x) - self._mean_t) / self._std_t


@dataclass
class _Progress:
    """Where a run stands: the next update, the environment steps and the wall time so far."""

    update: int = 0
    global_step: int = 0
    wall0: float = 0.0


@dataclass
class _Rollout:
    """One rollout's storage ``(T, N)``, and the envs' running state between rollouts."""

    obs: np.ndarray
    done: np.ndarray
    phi: np.ndarray | None
    buffers: dict[str, torch.Tensor]
    ep_ret: np.ndarray
    ep_len: np.ndarray
    ep_cost: np.ndarray


def _check_args(args: HPPOArgs) -> int:
    """Refuse arguments that cannot train (before any env or network is built); returns the
    rollout's batch size."""
    check_seeds([args.seed], "train")
    require_positive(args, ("steps", "num_envs", "num_steps", "update_epochs", "minibatches",
                            "eval_every", "eval_episodes"))
    if not (math.isfinite(args.shaping) and args.shaping >= 0):
        raise ValueError(f"shaping must be a finite weight >= 0, got {args.shaping}")
    if not (0.0 <= args.reverse_curriculum <= 1.0):
        raise ValueError(f"reverse_curriculum must be a fraction of the steps in [0, 1], got "
                         f"{args.reverse_curriculum}")
    if not (math.isfinite(args.bc_coef) and args.bc_coef >= 0):
        raise ValueError(f"bc_coef must be a finite weight >= 0, got {args.bc_coef}")
    if bool(args.bc_data) != (args.bc_coef > 0):
        raise ValueError("the behaviour-cloning term needs both bc_data (demonstration folders) "
                         "and bc_coef > 0")
    if args.cost_limit is not None and not (
            math.isfinite(args.cost_limit) and args.cost_limit >= 0 and args.lagrangian_lr > 0
            and args.lagrangian_init >= 0):
        raise ValueError(f"cost_limit must be >= 0, lagrangian_lr > 0 and lagrangian_init >= 0, "
                         f"got {args.cost_limit}, {args.lagrangian_lr}, {args.lagrangian_init}")
    batch = args.num_envs * args.num_steps
    if batch % args.minibatches:
        raise ValueError(f"num_envs * num_steps = {batch} must divide into {args.minibatches} "
                         f"minibatches")
    return batch


def _build_agent(args: HPPOArgs, vec: LTIMAVectorEnv, spec: dict[str, Any]) -> _Agent:
    """The actor (from scratch or from a BC checkpoint), the critics, the normalisation."""
    n_choices, dim, obs_size = len(spec["choices"]), spec["velocity_dim"], spec["obs_size"]
    features = check_features(args.features)
    if args.init:
        bc = load_policy(checkpoint_path(args.init) or args.init)  # a short name or a path
        if features and features != bc.features:
            raise ValueError(f"{args.init} takes the extra inputs {bc.features or 'none'}, not "
                             f"{features}: a warm start keeps its network's inputs")
        features = bc.features
        require_same_env(bc.spec, spec, args.init, f"in {args.env}")
        actor = bc.net.train()
        with torch.no_grad():  # explore around the BC commands, not at their fitted spread
            actor.log_std.weight.zero_()
            actor.log_std.bias.fill_(-1.0 if args.init_log_std is None else args.init_log_std)
        obs_mean, obs_std = bc.obs_mean, bc.obs_std
    else:
        actor = HybridPolicyNet(obs_size + feature_size(features), n_choices, dim,
                                tuple(args.hidden), components=1)
        with torch.no_grad():
            actor.log_std.bias.fill_(-0.5 if args.init_log_std is None else args.init_log_std)
        obs_mean, obs_std = random_rollout_stats(vec, spec, args.seed, features)
    in_size = obs_size + feature_size(features)
    critic = mlp((in_size, *args.hidden), 1)
    lagrangian = args.cost_limit is not None
    cost_critic = mlp((in_size, *args.hidden), 1)
    params = list(actor.parameters()) + list(critic.parameters())
    if lagrangian:
        params += list(cost_critic.parameters())
    optim = torch.optim.Adam(params, lr=args.lr, eps=1e-5)
    return _Agent(actor, critic, cost_critic, optim, params, obs_mean, obs_std, features,
                  lagrangian, float(args.lagrangian_init))


def _resume(run: Path, args: HPPOArgs, agent: _Agent, scale: ReturnScale
            ) -> _Progress | None:
    """Load ``run``'s ``state.pt`` into ``agent`` and ``scale`` (None: nothing to resume), after
    checking that it is a run of the same env, seed, start and inputs."""
    state_path = run / "state.pt"
    if not state_path.exists():
        return None
    state = torch.load(state_path, map_location="cpu", weights_only=False)
    if state["args"]["env"] != args.env or state["args"]["seed"] != args.seed:
        raise ValueError(f"{run} holds a run of {state['args']['env']} seed "
                         f"{state['args']['seed']}, not {args.env} seed {args.seed}")
    was = {"init": state["args"].get("init"),
           "features": tuple(state["args"].get("features") or ())}
    for key, now in (("init", args.init), ("features", tuple(args.features))):
        if was[key] != now:  # the actor's inputs and shape come from these
            raise ValueError(f"{run} was trained with {key} {was[key]!r}, not {now!r}: "
                             f"resume it with the same {key}")
    agent.actor.load_state_dict(state["actor"])
    agent.critic.load_state_dict(state["critic"])
    if agent.lagrangian and "cost_critic" in state:
        agent.cost_critic.load_state_dict(state["cost_critic"])
        agent.penalty = float(state["penalty"])
    agent.optim.load_state_dict(state["optim"])
    agent.set_normalisation(np.asarray(state["obs_mean"]), np.asarray(state["obs_std"]))
    scale.__dict__.update(state["scale"])
    return _Progress(state["update"], state["global_step"], state["wall"])


def _save_state(path: Path, args: HPPOArgs, agent: _Agent, scale: ReturnScale, update: int,
                global_step: int, wall: float) -> None:
    """Everything a resume needs, written atomically."""
    torch.save({"actor": agent.actor.state_dict(), "critic": agent.critic.state_dict(),
                "cost_critic": agent.cost_critic.state_dict(), "penalty": agent.penalty,
                "optim": agent.optim.state_dict(), "obs_mean": np.asarray(agent.obs_mean).tolist(),
                "obs_std": np.asarray(agent.obs_std).tolist(), "scale": dict(scale.__dict__),
                "update": update, "global_step": global_step, "wall": wall,
                "args": dataclasses.asdict(args)}, path.with_suffix(".tmp"))
    path.with_suffix(".tmp").replace(path)


def _new_rollout(vec: LTIMAVectorEnv, args: HPPOArgs, agent: _Agent, spec: dict[str, Any],
                 rng: np.random.Generator) -> _Rollout:
    """The empty storage of a rollout and the envs reset from ``rng``."""
    T, N = args.num_steps, args.num_envs
    in_size = spec["obs_size"] + feature_size(agent.features)
    n_choices, dim = len(spec["choices"]), spec["velocity_dim"]
    buffers = {"obs": torch.zeros((T, N, in_size)),
               "mask": torch.zeros((T, N, n_choices), dtype=torch.bool),
               "choice": torch.zeros((T, N), dtype=torch.long), "cmd": torch.zeros((T, N, dim)),
               **{k: torch.zeros((T, N)) for k in ("logp", "reward", "done", "value", "cost",
                                                   "cost_value")}}
    obs, _ = vec.reset(seed=int(rng.integers(2 ** 31)))
    phi = route_potential(vec, args.shaping, spec["v_max"]) if args.shaping > 0 else None
    return _Rollout(obs, np.zeros(N, dtype=bool), phi, buffers, np.zeros(N),
                    np.zeros(N, dtype=int), np.zeros(N))


def _collect(ro: _Rollout, vec: LTIMAVectorEnv, agent: _Agent, spec: dict[str, Any],
             scale: ReturnScale, args: HPPOArgs) -> list[tuple[float, bool, bool, float]]:
    """Fill ``ro``'s storage with ``num_steps`` steps of every env (same-step autoreset, a
    truncated step bootstrapped with ``gamma V(s_T)``); returns ``(return, arrived, collided,
    cost)`` of every episode that finished."""
    buf, v_max = ro.buffers, spec["v_max"]
    finished: list[tuple[float, bool, bool, float]] = []
    for t in range(args.num_steps):
        x = agent.normalise(policy_inputs(ro.obs, vec, agent.features))
        mask = torch.as_tensor(observation_masks(ro.obs, spec))
        with torch.no_grad():
            dist = policy_distribution(agent.actor, x, mask)
            c, u = dist.sample()
            value = agent.critic(x)[:, 0]
            if agent.lagrangian:
                buf["cost_value"][t] = agent.cost_critic(x)[:, 0]
        buf["obs"][t], buf["mask"][t], buf["choice"][t], buf["cmd"][t] = x, mask, c, u
        buf["logp"][t], buf["value"][t] = dist.log_prob(c, u), value
        buf["done"][t] = torch.as_tensor(ro.done)
        action = {"maneuver": c.numpy().astype(np.int64),
                  "velocity": np.clip(u.numpy(), -1.0, 1.0) * v_max}
        ro.obs, reward, terminated, truncated, info = vec.step(action)
        ro.ep_ret += reward  # the env's return (before any shaping)
        ro.ep_len += 1
        ro.ep_cost += info["cost"]
        ro.done = terminated | truncated
        if ro.phi is not None:  # Phi(s') of the state reached (before any reset), 0 if terminal
            phi_next = route_potential(vec, args.shaping, v_max)
            reward = reward + shaping_reward(ro.phi, phi_next, terminated, args.gamma)
            ro.phi = phi_next
        r = scale(reward, ro.done)
        cost = np.asarray(info["cost"], dtype=float).copy()
        cut = truncated & ~terminated
        if cut.any():  # bootstrap the value of the state the time limit cut off
            xt = agent.normalise(policy_inputs(ro.obs, vec, agent.features, cut))
            with torch.no_grad():
                r[cut] += args.gamma * agent.critic(xt)[:, 0].numpy()
                if agent.lagrangian:
                    cost[cut] += args.gamma * agent.cost_critic(xt)[:, 0].numpy()
        buf["reward"][t] = torch.as_tensor(r, dtype=torch.float32)
        buf["cost"][t] = torch.as_tensor(cost, dtype=torch.float32)
        for i in np.flatnonzero(ro.done):
            finished.append((ro.ep_ret[i], bool(info["rewards"]["goal"][i] > 0),
                             bool(info["rewards"]["collision"][i] > 0), ro.ep_cost[i]))
            ro.ep_ret[i], ro.ep_len[i], ro.ep_cost[i] = 0.0, 0, 0.0
        if ro.done.any():
            ro.obs = vec.reset_done(ro.done)
            if ro.phi is not None:
                ro.phi[ro.done] = route_potential(vec, args.shaping, v_max, ro.done)
    return finished


def _advantages(ro: _Rollout, vec: LTIMAVectorEnv, agent: _Agent, args: HPPOArgs
                ) -> dict[str, torch.Tensor]:
    """GAE of the reward (and under ``cost_limit`` of the cost), and the value targets, over
    the rollout just collected."""
    buf = ro.buffers
    with torch.no_grad():
        x = agent.normalise(policy_inputs(ro.obs, vec, agent.features))
        next_done = torch.as_tensor(ro.done, dtype=torch.float32)
        adv = gae(buf["reward"], buf["value"], buf["done"], agent.critic(x)[:, 0], next_done,
                  args.gamma, args.gae_lambda)
        out = {"adv": adv, "returns": adv + buf["value"]}
        if agent.lagrangian:
            c_adv = gae(buf["cost"], buf["cost_value"], buf["done"], agent.cost_critic(x)[:, 0],
                        next_done, args.gamma, args.gae_lambda)
            out.update(c_adv=c_adv, c_returns=c_adv + buf["cost_value"])
    return out


def _update(ro: _Rollout, targets: dict[str, torch.Tensor], agent: _Agent, args: HPPOArgs,
            rng: np.random.Generator, train_actor: bool,
            demos: tuple[torch.Tensor, ...] | None) -> dict[str, list[float]]:
    """PPO's epochs of minibatch updates on the rollout (the surrogate on the Lagrangian's
    combined advantage under ``cost_limit``, the demonstration term where given); returns the
    losses per minibatch."""
    buf = ro.buffers
    in_size, n_choices, dim = buf["obs"].shape[-1], buf["mask"].shape[-1], buf["cmd"].shape[-1]
    b_obs, b_mask = buf["obs"].reshape(-1, in_size), buf["mask"].reshape(-1, n_choices)
    b_c, b_u = buf["choice"].reshape(-1), buf["cmd"].reshape(-1, dim)
    b_logp, b_adv = buf["logp"].reshape(-1), targets["adv"].reshape(-1)
    b_ret, b_val = targets["returns"].reshape(-1), buf["value"].reshape(-1)
    if agent.lagrangian:
        b_cadv, b_cret = targets["c_adv"].reshape(-1), targets["c_returns"].reshape(-1)
        b_cval = buf["cost_value"].reshape(-1)
    batch = len(b_c)
    size = batch // args.minibatches
    stats: dict[str, list[float]] = {"pg": [], "v": [], "ent": [], "kl": [], "clipfrac": []}
    for _ in range(args.update_epochs):
        perm = torch.as_tensor(rng.permutation(batch))
        for start in range(0, batch, size):
            mb = perm[start:start + size]
            dist = policy_distribution(agent.actor, b_obs[mb], b_mask[mb])
            logp = dist.log_prob(b_c[mb], b_u[mb])
            ratio = (logp - b_logp[mb]).exp()
            a = b_adv[mb]
            a = (a - a.mean()) / (a.std() + 1e-8)
            if agent.lagrangian:
                ac = b_cadv[mb]
                a = (a - agent.penalty * (ac - ac.mean()) / (ac.std() + 1e-8)) \
                    / (1.0 + agent.penalty)
            pg = torch.max(-a * ratio, -a * ratio.clamp(1 - args.clip, 1 + args.clip)).mean()
            ent = dist.entropy().mean()
            v_loss = value_loss(agent.critic(b_obs[mb])[:, 0], b_val[mb], b_ret[mb], args.clip)
            loss = args.vf_coef * v_loss
            if agent.lagrangian:
                c_loss = value_loss(agent.cost_critic(b_obs[mb])[:, 0], b_cval[mb], b_cret[mb],
                                    args.clip)
                loss = loss + args.vf_coef * c_loss
            if train_actor:
                loss = loss + pg - args.ent_coef * ent
                if demos is not None:
                    j = torch.as_tensor(rng.integers(len(demos[0]), size=len(mb)))
                    bc = bc_loss(agent.actor, *(d[j] for d in demos))
                    loss = loss + args.bc_coef * bc
                    stats.setdefault("bc", []).append(float(bc.detach()))
            agent.optim.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(agent.params, args.max_grad_norm)
            agent.optim.step()
            with torch.no_grad():
                stats["pg"].append(float(pg))
                stats["v"].append(float(v_loss))
                stats["ent"].append(float(ent))
                stats["kl"].append(float(((ratio - 1) - (logp - b_logp[mb])).mean()))
                stats["clipfrac"].append(float(((ratio - 1).abs() > args.clip).float().mean()))
    return stats


def _log(writer: Any, stats: dict[str, list[float]], finished: list[tuple[float, bool, bool,
         float]], global_step: int, wall: float) -> None:
    """An update's losses, throughput and finished episodes to TensorBoard."""
    for k, vals in stats.items():
        writer.add_scalar(f"losses/{k}", float(np.mean(vals)), global_step)
    writer.add_scalar("charts/sps", global_step / max(wall, 1e-9), global_step)
    if finished:
        rets, arr, col, _ = zip(*finished)
        writer.add_scalar("charts/episodic_return", float(np.mean(rets)), global_step)
        writer.add_scalar("charts/arrived", float(np.mean(arr)), global_step)
        writer.add_scalar("charts/collided", float(np.mean(col)), global_step)


def train_hppo(args: HPPOArgs) -> Path:
    """Train (or resume) the hybrid PPO; returns the best validation checkpoint's path."""
    from torch.utils.tensorboard import SummaryWriter

    # -- arguments, seeds, the env --------------------------------------------------------
    batch = _check_args(args)
    torch.set_num_threads(args.torch_threads)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    starts = None
    if args.reverse_curriculum > 0:
        kwargs = registered_spec(args.env).kwargs
        starts = ReverseStarts(str(kwargs.get("scenario")), kwargs.get("random_options"))
    vec = make_vector_env(args.env, args.num_envs, starts)
    spec = env_spec(vec.single_env)

    # -- the agent, the demonstrations, the run folder (resumed where it has a state) ------
    agent = _build_agent(args, vec, spec)
    demos = (demonstrations(args.bc_data, agent.features, agent.obs_mean, agent.obs_std, spec)
             if args.bc_data else None)
    scale = ReturnScale(args.num_envs, args.gamma)
    run = Path(args.run) if args.run else run_dir("hppo", args.seed, args.out)
    run.mkdir(parents=True, exist_ok=True)
    progress = _resume(run, args, agent, scale) or _Progress()
    if progress.update:
        rng = np.random.default_rng([args.seed, progress.update])
        torch.manual_seed(args.seed * 1_000_003 + progress.update)
    (run / "args.json").write_text(json.dumps(jsonable(dataclasses.asdict(args)), indent=2))
    writer = SummaryWriter(str(run))
    log = ValidationLog(run)

    def snapshot(path: Path) -> Path:
        meta = {"args": jsonable(dataclasses.asdict(args)), "global_step": global_step,
                "algo": "hppo"}
        return save_policy(LearnedPolicy(agent.actor, agent.obs_mean, agent.obs_std, spec,
                                         "hppo", meta, features=agent.features), path)

    # -- rollouts and updates -------------------------------------------------------------
    updates = max(1, math.ceil(args.steps / batch))
    ro = _new_rollout(vec, args, agent, spec, rng)
    global_step = progress.global_step
    t_start = time.perf_counter() - progress.wall0
    for update in range(progress.update, updates):
        if args.anneal_lr:
            agent.optim.param_groups[0]["lr"] = args.lr * (1.0 - update / updates)
        if starts is not None:
            starts.level = min(1.0, update / (args.reverse_curriculum * updates))
        finished = _collect(ro, vec, agent, spec, scale, args)
        global_step += batch
        targets = _advantages(ro, vec, agent, args)
        if agent.lagrangian and finished:  # the multiplier's step on this rollout's cost
            assert args.cost_limit is not None
            j_cost = float(np.mean([f[3] for f in finished]))
            agent.penalty = max(0.0, agent.penalty + args.lagrangian_lr * (j_cost - args.cost_limit))
            writer.add_scalar("lagrangian/episodic_cost", j_cost, global_step)
            writer.add_scalar("lagrangian/penalty", agent.penalty, global_step)
        train_actor = not (args.init and update < args.freeze_actor_updates)
        stats = _update(ro, targets, agent, args, rng, train_actor, demos)
        wall = time.perf_counter() - t_start
        _log(writer, stats, finished, global_step, wall)

        # -- validation, the best and last checkpoints, the state to resume from ---------
        if (update + 1) % args.eval_every == 0 or update + 1 == updates:
            last_path = snapshot(run / "last.pt")
            val = validate(last_path, args.eval_episodes, workers=1)
            for k, value in val.items():
                writer.add_scalar(f"validation/{k}", value, global_step)
            if log.record(global_step, wall, val, last_path):
                snapshot(run / "policy.pt")
            _save_state(run / "state.pt", args, agent, scale, update + 1, global_step, wall)
    writer.close()
    return run / "policy.pt"
