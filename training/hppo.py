"""Hybrid-action PPO: a masked categorical over "fly the mode" and the maneuvers, times a
Gaussian (mixture) over the velocity command with one head per discrete choice, trained on the
``Dict`` action directly (the structure of H-PPO, Fan et al. 2019, and P-DQN's per-choice
parameters). Neither stable-baselines3 nor sb3-contrib has it; this is one file in the manner
of CleanRL's ``ppo_continuous_action.py`` (clipped surrogate, GAE, advantage normalisation,
clipped value loss, linear learning-rate decay, gradient clipping).

The actor is a :class:`~training.policies.HybridPolicyNet` (one mixture component from scratch;
a behaviour-cloned network, four components, for the warm start), so a trained agent loads with
:func:`~training.policies.load_policy` and acts like the imitation policies: the most likely
allowed choice and its most likely component's mean. The critic is a separate MLP. A warm start
keeps the BC network's extra inputs (the route features, :mod:`training.features`): the actor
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
cost-to-go, :mod:`experts.cost_to_go`), and ``Phi = 0`` at a terminal state, so the discounted shaped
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
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from experts.cost_to_go import cost_to_go
from training.policies import (HybridPolicyNet, LearnedPolicy, env_spec, load_policy,
                               observation_masks, require_same_env, save_policy)
from training.curves import ValidationLog
from training.features import check_features, feature_inputs, feature_size
from training.hyperparams import require_positive
from training.suites import check_seeds

__all__ = ["HPPOArgs", "HybridDistribution", "policy_distribution", "train_hppo",
           "make_vector_env", "registered_spec", "ReverseStarts", "route_potential", "shaping_reward", "bc_loss"]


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
    """Extra inputs of the actor and the critic (``route``: :mod:`training.features`),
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
    """A behaviour-cloned checkpoint to start the actor from (RL fine-tuning after BC)."""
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


class HybridDistribution:
    """The policy's distribution over (choice, command) for a batch (module docstring)."""

    def __init__(self, logits: torch.Tensor, mask: torch.Tensor, mix: torch.Tensor,
                 mean: torch.Tensor, log_std: torch.Tensor) -> None:
        self.mask = mask
        # a large finite logit, not -inf, for what is masked: probability exactly 0 and no NaN
        # gradients through the entropy's p log p (sb3-contrib's MaskableCategorical does so)
        self.log_pc = torch.log_softmax(logits.masked_fill(~mask, -1e8), -1)  # (B, C)
        self.log_w = torch.log_softmax(mix, -1)  # (B, C, K)
        self.mean, self.log_std = mean, log_std  # (B, C, K, D)

    def sample(self) -> tuple[torch.Tensor, torch.Tensor]:
        idx = torch.arange(self.log_pc.shape[0])
        c = torch.distributions.Categorical(logits=self.log_pc).sample()
        k = torch.distributions.Categorical(logits=self.log_w[idx, c]).sample()
        mu, ls = self.mean[idx, c, k], self.log_std[idx, c, k]
        return c, mu + ls.exp() * torch.randn_like(mu)

    def log_prob(self, c: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        idx = torch.arange(c.shape[0])
        mu, ls = self.mean[idx, c], self.log_std[idx, c]  # (B, K, D)
        z = (u[:, None, :] - mu) / ls.exp()
        comp = (-0.5 * z * z - ls - 0.5 * math.log(2 * math.pi)).sum(-1)  # (B, K)
        return self.log_pc[idx, c] + torch.logsumexp(self.log_w[idx, c] + comp, -1)

    def entropy(self) -> torch.Tensor:
        pc = self.log_pc.exp()
        h_choice = -torch.where(self.mask, pc * self.log_pc, torch.zeros_like(pc)).sum(-1)
        h_gauss = (self.log_std + 0.5 * math.log(2 * math.pi * math.e)).sum(-1)  # (B, C, K)
        w = self.log_w.exp()
        h_cmd = (w * h_gauss).sum(-1) - (w * self.log_w).sum(-1)  # (B, C)
        return h_choice + torch.where(self.mask, pc * h_cmd, torch.zeros_like(pc)).sum(-1)


def _mlp(sizes: tuple[int, ...], out: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), nn.Tanh()]
    layers.append(nn.Linear(sizes[-1], out))
    return nn.Sequential(*layers)


def registered_spec(env_id: str):
    """The gymnasium spec of a registered ``ltima/`` id; an unknown id is a clear error."""
    import gymnasium as gym

    import ltima_gym  # noqa: F401 (registers the ids)

    ids = sorted(k for k in gym.registry if k.startswith("ltima/"))
    if env_id not in ids:
        raise ValueError(f"unknown env id {env_id!r}; choose one of {ids}")
    return gym.spec(env_id)


def make_vector_env(env_id: str, num_envs: int, scenario=None):
    """The compiled vector env of a registered ``ltima/`` id (its kwargs and step limit;
    ``scenario``, if given, replaces the id's)."""
    from ltima_gym.vector import LTIMAVectorEnv

    spec = registered_spec(env_id)
    kwargs = dict(spec.kwargs)
    if scenario is not None:
        kwargs["scenario"] = scenario
    return LTIMAVectorEnv(num_envs, max_episode_steps=spec.max_episode_steps, **kwargs)


class ReverseStarts:
    """A reverse curriculum (Florensa et al. 2017) over generated streets: the street is drawn
    by the env's own generator (:func:`ltima_gym.env.street_generator`); while ``level``
    < 1, three in four episodes start at hover at a point of the street's shortest path to the
    goal (:mod:`experts.cost_to_go`) whose remaining length is uniform in ``[10 m, max(10 m,
    level L)]``, ``L`` the whole path's, if the point clears every margin by 1 m (else the
    street's own start). ``level`` is raised by the trainer."""

    def __init__(self, kind: str, random_options: dict | None = None) -> None:
        from ltima_gym.env import GENERATORS, street_generator

        if kind not in GENERATORS:
            raise ValueError(f"a reverse curriculum needs an env of generated streets (scenario "
                             f"'random', 'hard' or 'mixed'), got scenario {kind!r}")
        self.street = street_generator(kind, random_options)
        self.level = 0.0

    def __call__(self, rng: np.random.Generator):
        sc = self.street(rng)
        if self.level >= 1.0 or rng.random() < 0.25:
            return sc
        path = cost_to_go(sc.world).path(sc.start_state[:2])
        seg = np.hypot(*np.diff(path, axis=0).T)
        left = np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])  # remaining length per vertex
        r = rng.uniform(10.0, max(10.0, self.level * left[0]))
        if r >= left[0]:
            return sc
        k = int(np.searchsorted(-left, -r))  # first vertex with remaining < r
        a, b = path[k - 1], path[k]
        p = b + (a - b) * (r - left[k]) / max(seg[k - 1], 1e-12)
        for dx, dy in ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)):
            if sc.world.point_collides(np.array([p[0] + dx, p[1] + dy, 0.0])):
                return sc
        start = np.array([p[0], p[1], 0.0, 0.0, 0.0, 0.0])
        return dataclasses.replace(sc, start_state=start, name=f"{sc.name}@{r:.0f}m")


class _ReturnScale:
    """Running deviation of the discounted return (CleanRL's ``NormalizeReward``)."""

    def __init__(self, n: int, gamma: float) -> None:
        self.ret, self.gamma = np.zeros(n), gamma
        self.count, self.mean, self.var = 1e-4, 0.0, 1.0

    def __call__(self, reward: np.ndarray, done: np.ndarray) -> np.ndarray:
        self.ret = self.ret * self.gamma + reward
        b_mean, b_var, b = float(self.ret.mean()), float(self.ret.var()), len(self.ret)
        delta, total = b_mean - self.mean, self.count + b
        self.mean += delta * b / total
        self.var = (self.var * self.count + b_var * b + delta ** 2 * self.count * b / total) / total
        self.count = total
        self.ret[done] = 0.0
        return np.clip(reward / math.sqrt(self.var + 1e-8), -10.0, 10.0)


def _inputs(obs: np.ndarray, vec, features: tuple[str, ...],
            envs: np.ndarray | None = None) -> np.ndarray:
    """The actor's and critic's inputs ``(N, O + F)`` of the envs ``envs`` (a boolean mask;
    all by default): the observations and the extra inputs ``features`` computed from each
    env's world and state (float32). ``obs`` must be the envs' current observations (before any
    reset of the finished ones)."""
    idx = np.arange(len(obs)) if envs is None else np.flatnonzero(envs)
    obs = np.asarray(obs, dtype=np.float32)[idx]
    if not features:
        return obs
    extra = [feature_inputs(vec.scenarios[i].world, vec.state[i:i + 1, :2], features)
             for i in idx]
    return np.concatenate([obs, np.concatenate(extra)], axis=1)


def route_potential(vec, weight: float, v_max: float,
                    envs: np.ndarray | None = None) -> np.ndarray:
    """``Phi = -weight * L / v_max`` of the envs ``envs`` (all by default) in their current
    state, ``L`` [m] the shortest-path length from the position to the goal around the enlarged
    obstacles."""
    idx = np.arange(vec.num_envs) if envs is None else np.flatnonzero(envs)
    phi = np.zeros(len(idx))
    for j, i in enumerate(idx):
        phi[j] = cost_to_go(vec.scenarios[i].world).waypoints(vec.state[i:i + 1, :2])[0, 4]
    return -weight * phi / v_max


def shaping_reward(phi: np.ndarray, phi_next: np.ndarray, terminated: np.ndarray,
                   gamma: float) -> np.ndarray:
    """``gamma Phi(s') - Phi(s)`` with ``Phi(s') = 0`` where the step ``terminated`` (a
    truncated step keeps its ``Phi(s')``: the episode would have gone on)."""
    return gamma * np.where(terminated, 0.0, phi_next) - phi


def _validate(path: Path, episodes: int) -> dict[str, float]:
    from training.evaluate import validate

    return validate(path, episodes, workers=1)


def train_hppo(args: HPPOArgs) -> Path:
    """Train (or resume) the hybrid PPO; returns the best validation checkpoint's path."""
    from torch.utils.tensorboard import SummaryWriter

    from training.bc import _jsonable, run_dir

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
    batch = args.num_envs * args.num_steps
    if batch % args.minibatches:
        raise ValueError(f"num_envs * num_steps = {batch} must divide into {args.minibatches} "
                         f"minibatches")
    torch.set_num_threads(args.torch_threads)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    starts = None
    if args.reverse_curriculum > 0:
        kwargs = registered_spec(args.env).kwargs
        starts = ReverseStarts(kwargs.get("scenario"), kwargs.get("random_options"))
    vec = make_vector_env(args.env, args.num_envs, starts)
    spec = env_spec(vec._proto)
    n_choices, dim, v_max = len(spec["choices"]), spec["velocity_dim"], spec["v_max"]
    obs_size = spec["obs_size"]

    # -- the actor (from scratch or from a BC checkpoint), the critic, normalisation --------
    features = check_features(args.features)
    if args.init:
        bc = load_policy(args.init)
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
        obs_mean, obs_std = _random_rollout_stats(vec, spec, args.seed, features)
    in_size = obs_size + feature_size(features)
    demos = _demonstrations(args.bc_data, features, obs_mean, obs_std, spec) if args.bc_data \
        else None
    critic = _mlp((in_size, *args.hidden), 1)
    lagrangian = args.cost_limit is not None
    if lagrangian and not (math.isfinite(args.cost_limit) and args.cost_limit >= 0
                           and args.lagrangian_lr > 0 and args.lagrangian_init >= 0):
        raise ValueError(f"cost_limit must be >= 0, lagrangian_lr > 0 and lagrangian_init >= 0, "
                         f"got {args.cost_limit}, {args.lagrangian_lr}, {args.lagrangian_init}")
    cost_critic = _mlp((in_size, *args.hidden), 1)
    penalty = float(args.lagrangian_init)
    params = list(actor.parameters()) + list(critic.parameters())
    if lagrangian:
        params += list(cost_critic.parameters())
    optim = torch.optim.Adam(params, lr=args.lr, eps=1e-5)
    scale = _ReturnScale(args.num_envs, args.gamma)

    run = Path(args.run) if args.run else run_dir("hppo", args.seed, args.out)
    run.mkdir(parents=True, exist_ok=True)
    state_path = run / "state.pt"
    start_update, global_step, wall0 = 0, 0, 0.0
    if state_path.exists():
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
        actor.load_state_dict(state["actor"])
        critic.load_state_dict(state["critic"])
        if lagrangian and "cost_critic" in state:
            cost_critic.load_state_dict(state["cost_critic"])
            penalty = float(state["penalty"])
        optim.load_state_dict(state["optim"])
        obs_mean, obs_std = np.asarray(state["obs_mean"]), np.asarray(state["obs_std"])
        scale.__dict__.update(state["scale"])
        start_update, global_step = state["update"], state["global_step"]
        wall0 = state["wall"]
        rng = np.random.default_rng([args.seed, start_update])
        torch.manual_seed(args.seed * 1_000_003 + start_update)
    (run / "args.json").write_text(json.dumps(_jsonable(dataclasses.asdict(args)), indent=2))
    mean_t = torch.as_tensor(obs_mean, dtype=torch.float32)
    std_t = torch.as_tensor(obs_std, dtype=torch.float32)
    writer = SummaryWriter(str(run))
    log = ValidationLog(run)

    def snapshot(path: Path) -> Path:
        meta = {"args": _jsonable(dataclasses.asdict(args)), "global_step": global_step,
                "algo": "hppo"}
        return save_policy(LearnedPolicy(actor, obs_mean, obs_std, spec, "hppo", meta,
                                         features=features), path)

    # -- rollouts and updates ---------------------------------------------------------------
    T, N = args.num_steps, args.num_envs
    updates = max(1, math.ceil(args.steps / batch))
    obs_buf = torch.zeros((T, N, in_size))
    mask_buf = torch.zeros((T, N, n_choices), dtype=torch.bool)
    choice_buf = torch.zeros((T, N), dtype=torch.long)
    cmd_buf = torch.zeros((T, N, dim))
    logp_buf, rew_buf, done_buf, val_buf = (torch.zeros((T, N)) for _ in range(4))
    cost_buf, cval_buf = torch.zeros((T, N)), torch.zeros((T, N))
    obs, _ = vec.reset(seed=int(rng.integers(2 ** 31)))
    done = np.zeros(N, dtype=bool)
    ep_ret, ep_len, ep_cost = np.zeros(N), np.zeros(N, dtype=int), np.zeros(N)
    shaped = args.shaping > 0
    phi = route_potential(vec, args.shaping, v_max) if shaped else None
    t_start = time.perf_counter() - wall0
    for update in range(start_update, updates):
        if args.anneal_lr:
            optim.param_groups[0]["lr"] = args.lr * (1.0 - update / updates)
        if starts is not None:
            starts.level = min(1.0, update / (args.reverse_curriculum * updates))
        finished: list[tuple[float, bool, bool, float]] = []
        for t in range(T):
            x = (torch.as_tensor(_inputs(obs, vec, features)) - mean_t) / std_t
            mask = torch.as_tensor(observation_masks(obs, spec))
            with torch.no_grad():
                dist = policy_distribution(actor, x, mask)
                c, u = dist.sample()
                value = critic(x)[:, 0]
                if lagrangian:
                    cval_buf[t] = cost_critic(x)[:, 0]
            obs_buf[t], mask_buf[t], choice_buf[t], cmd_buf[t] = x, mask, c, u
            logp_buf[t], val_buf[t], done_buf[t] = dist.log_prob(c, u), value, torch.as_tensor(done)
            action = {"maneuver": c.numpy().astype(np.int64),
                      "velocity": np.clip(u.numpy(), -1.0, 1.0) * v_max}
            obs, reward, terminated, truncated, info = vec.step(action)
            global_step += N
            ep_ret += reward  # the env's return (before any shaping)
            ep_len += 1
            ep_cost += info["cost"]
            done = terminated | truncated
            if shaped:  # Phi(s') of the state reached (before any reset), 0 where terminal
                phi_next = route_potential(vec, args.shaping, v_max)
                reward = reward + shaping_reward(phi, phi_next, terminated, args.gamma)
                phi = phi_next
            r = scale(reward, done)
            cost = np.asarray(info["cost"], dtype=float).copy()
            cut = truncated & ~terminated
            if cut.any():  # bootstrap the value of the state the time limit cut off
                xt = (torch.as_tensor(_inputs(obs, vec, features, cut)) - mean_t) / std_t
                with torch.no_grad():
                    r[cut] += args.gamma * critic(xt)[:, 0].numpy()
                    if lagrangian:
                        cost[cut] += args.gamma * cost_critic(xt)[:, 0].numpy()
            rew_buf[t] = torch.as_tensor(r, dtype=torch.float32)
            cost_buf[t] = torch.as_tensor(cost, dtype=torch.float32)
            for i in np.flatnonzero(done):
                finished.append((ep_ret[i], bool(info["rewards"]["goal"][i] > 0),
                                 bool(info["rewards"]["collision"][i] > 0), ep_cost[i]))
                ep_ret[i], ep_len[i], ep_cost[i] = 0.0, 0, 0.0
            if done.any():
                obs = vec.reset_done(done)
                if shaped:
                    phi[done] = route_potential(vec, args.shaping, v_max, done)
        # GAE (of the reward, and under cost_limit of the cost)
        with torch.no_grad():
            x = (torch.as_tensor(_inputs(obs, vec, features)) - mean_t) / std_t
            next_done = torch.as_tensor(done, dtype=torch.float32)
            adv = _gae(rew_buf, val_buf, done_buf, critic(x)[:, 0], next_done, args)
            returns = adv + val_buf
            if lagrangian:
                c_adv = _gae(cost_buf, cval_buf, done_buf, cost_critic(x)[:, 0], next_done, args)
                c_returns = c_adv + cval_buf
        if lagrangian and finished:  # the multiplier's step on this rollout's episodic cost
            j_cost = float(np.mean([f[3] for f in finished]))
            penalty = max(0.0, penalty + args.lagrangian_lr * (j_cost - args.cost_limit))
            writer.add_scalar("lagrangian/episodic_cost", j_cost, global_step)
            writer.add_scalar("lagrangian/penalty", penalty, global_step)
        b_obs, b_mask = obs_buf.reshape(-1, in_size), mask_buf.reshape(-1, n_choices)
        b_c, b_u = choice_buf.reshape(-1), cmd_buf.reshape(-1, dim)
        b_logp, b_adv = logp_buf.reshape(-1), adv.reshape(-1)
        b_ret, b_val = returns.reshape(-1), val_buf.reshape(-1)
        if lagrangian:
            b_cadv, b_cret, b_cval = c_adv.reshape(-1), c_returns.reshape(-1), cval_buf.reshape(-1)
        train_actor = not (args.init and update < args.freeze_actor_updates)
        size = batch // args.minibatches
        stats: dict[str, list[float]] = {"pg": [], "v": [], "ent": [], "kl": [], "clipfrac": []}
        for _ in range(args.update_epochs):
            perm = torch.as_tensor(rng.permutation(batch))
            for start in range(0, batch, size):
                mb = perm[start:start + size]
                dist = policy_distribution(actor, b_obs[mb], b_mask[mb])
                logp = dist.log_prob(b_c[mb], b_u[mb])
                ratio = (logp - b_logp[mb]).exp()
                a = b_adv[mb]
                a = (a - a.mean()) / (a.std() + 1e-8)
                if lagrangian:
                    ac = b_cadv[mb]
                    a = (a - penalty * (ac - ac.mean()) / (ac.std() + 1e-8)) / (1.0 + penalty)
                pg = torch.max(-a * ratio, -a * ratio.clamp(1 - args.clip, 1 + args.clip)).mean()
                ent = dist.entropy().mean()
                v_loss = _value_loss(critic(b_obs[mb])[:, 0], b_val[mb], b_ret[mb], args.clip)
                loss = args.vf_coef * v_loss
                if lagrangian:
                    c_loss = _value_loss(cost_critic(b_obs[mb])[:, 0], b_cval[mb], b_cret[mb],
                                         args.clip)
                    loss = loss + args.vf_coef * c_loss
                if train_actor:
                    loss = loss + pg - args.ent_coef * ent
                    if demos is not None:
                        j = torch.as_tensor(rng.integers(len(demos[0]), size=len(mb)))
                        bc = bc_loss(actor, *(d[j] for d in demos))
                        loss = loss + args.bc_coef * bc
                        stats.setdefault("bc", []).append(float(bc.detach()))
                optim.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(params, args.max_grad_norm)
                optim.step()
                with torch.no_grad():
                    stats["pg"].append(float(pg))
                    stats["v"].append(float(v_loss))
                    stats["ent"].append(float(ent))
                    stats["kl"].append(float(((ratio - 1) - (logp - b_logp[mb])).mean()))
                    stats["clipfrac"].append(float(((ratio - 1).abs() > args.clip).float().mean()))
        wall = time.perf_counter() - t_start
        for k, vals in stats.items():
            writer.add_scalar(f"losses/{k}", float(np.mean(vals)), global_step)
        writer.add_scalar("charts/sps", global_step / max(wall, 1e-9), global_step)
        if finished:
            rets, arr, col, _ = zip(*finished)
            writer.add_scalar("charts/episodic_return", float(np.mean(rets)), global_step)
            writer.add_scalar("charts/arrived", float(np.mean(arr)), global_step)
            writer.add_scalar("charts/collided", float(np.mean(col)), global_step)
        if (update + 1) % args.eval_every == 0 or update + 1 == updates:
            last_path = snapshot(run / "last.pt")
            val = _validate(last_path, args.eval_episodes)
            for k, value in val.items():
                writer.add_scalar(f"validation/{k}", value, global_step)
            if log.record(global_step, wall, val, last_path):
                snapshot(run / "policy.pt")
            torch.save({"actor": actor.state_dict(), "critic": critic.state_dict(),
                        "cost_critic": cost_critic.state_dict(), "penalty": penalty,
                        "optim": optim.state_dict(), "obs_mean": np.asarray(obs_mean).tolist(),
                        "obs_std": np.asarray(obs_std).tolist(), "scale": dict(scale.__dict__),
                        "update": update + 1, "global_step": global_step, "wall": wall,
                        "args": dataclasses.asdict(args)}, state_path.with_suffix(".tmp"))
            state_path.with_suffix(".tmp").replace(state_path)
    writer.close()
    return run / "policy.pt"


def _gae(rewards: torch.Tensor, values: torch.Tensor, dones: torch.Tensor,
         next_value: torch.Tensor, next_done: torch.Tensor, args: HPPOArgs) -> torch.Tensor:
    """Generalised advantage estimates ``(T, N)`` of a rollout (``dones[t]``: the episode
    ended before step t)."""
    T = rewards.shape[0]
    adv = torch.zeros_like(rewards)
    last = torch.zeros_like(next_value)
    for t in reversed(range(T)):
        nonterminal = 1.0 - (next_done if t == T - 1 else dones[t + 1])
        nv = next_value if t == T - 1 else values[t + 1]
        delta = rewards[t] + args.gamma * nv * nonterminal - values[t]
        last = delta + args.gamma * args.gae_lambda * nonterminal * last
        adv[t] = last
    return adv


def _value_loss(v: torch.Tensor, old: torch.Tensor, target: torch.Tensor, clip: float
                ) -> torch.Tensor:
    """PPO's clipped value loss."""
    v_clip = old + (v - old).clamp(-clip, clip)
    return 0.5 * torch.max((v - target) ** 2, (v_clip - target) ** 2).mean()


BC_SIGMA = 0.05
"""[units of v_max] the spread the behaviour-cloning term's squared error is scaled by (1 m/s)."""


def bc_loss(actor: HybridPolicyNet, x: torch.Tensor, mask: torch.Tensor, choice: torch.Tensor,
            command: torch.Tensor) -> torch.Tensor:
    """Mean behaviour-cloning loss of ``actor`` on demonstration rows (normalised inputs,
    masks, the expert's choices and commands in units of ``v_max``): the masked choice's
    cross-entropy, then, under the expert's choice, cross-entropy making the component nearest
    the expert's command the likely one plus that component's squared error / (2 BC_SIGMA^2)."""
    logits, mix, mean, _ = actor(x)
    mask = mask | nn.functional.one_hot(choice, actor.n_choices).bool()
    ce = nn.functional.cross_entropy(logits.masked_fill(~mask, -1e9), choice, reduction="none")
    idx = torch.arange(x.shape[0])
    err = ((mean[idx, choice] - command[:, None, :]) ** 2).sum(-1)  # (B, K)
    near = err.argmin(-1)
    wta = nn.functional.cross_entropy(mix[idx, choice], near, reduction="none")
    return (ce + wta + err[idx, near] / (2 * BC_SIGMA ** 2)).mean()


def _demonstrations(folders: tuple[str, ...], features: tuple[str, ...], obs_mean: np.ndarray,
                    obs_std: np.ndarray, spec: dict) -> tuple[torch.Tensor, ...]:
    """The good labels of the demonstration ``folders``: normalised inputs (the actor's
    features and normalisation), masks, choices and commands in units of ``v_max``."""
    from training.bc import inputs
    from training.dataset import load_dataset

    data = load_dataset(list(folders))
    require_same_env(data.manifest["env_spec"], spec, f"the demonstrations {list(folders)}",
                     "in the env trained on")
    ok = np.flatnonzero(data.label_ok)
    if not len(ok):
        raise ValueError(f"the demonstrations {list(folders)} hold no good labels")
    x = (inputs(data, features)[ok] - obs_mean) / obs_std
    u = np.clip(data.velocities[ok] / spec["v_max"], -1.0, 1.0)
    return (torch.as_tensor(x, dtype=torch.float32), torch.as_tensor(data.masks[ok]),
            torch.as_tensor(data.choices[ok]), torch.as_tensor(u, dtype=torch.float32))


def policy_distribution(actor: HybridPolicyNet, x: torch.Tensor, mask: torch.Tensor
                        ) -> HybridDistribution:
    """The actor's distribution at normalised observations ``x`` under action masks ``mask``."""
    logits, mix, mean, log_std = actor(x)
    return HybridDistribution(logits, mask, mix, mean, log_std)


def _random_rollout_stats(vec, spec: dict, seed: int, features: tuple[str, ...] = (),
                          steps: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """Mean and deviation of the inputs (observation and ``features``) under uniformly random
    allowed actions."""
    rng = np.random.default_rng(seed + 1)
    dim, v_max = spec["velocity_dim"], spec["v_max"]
    obs, _ = vec.reset(seed=int(rng.integers(2 ** 31)))
    seen = [_inputs(obs, vec, features)]
    for _ in range(steps):
        masks = observation_masks(obs, spec)
        choice = np.array([rng.choice(np.flatnonzero(m)) for m in masks], dtype=np.int64)
        cmd = rng.uniform(-v_max, v_max, (vec.num_envs, dim))
        obs, _, terminated, truncated, _ = vec.step({"maneuver": choice, "velocity": cmd})
        done = terminated | truncated
        if done.any():
            obs = vec.reset_done(done)
        seen.append(_inputs(obs, vec, features))
    data = np.concatenate(seen)
    return data.mean(0).astype(np.float32), (data.std(0) + 1e-3).astype(np.float32)
