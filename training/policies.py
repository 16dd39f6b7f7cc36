"""Policies the evaluation suite can fly, and the learned policy's network and checkpoint.

Every policy has ``reset()`` and ``act(observation, env) -> {"maneuver", "velocity"}``
(:class:`experts.policy.Policy`); observation-only policies also have
``predict(observations, masks) -> (maneuvers, velocities)`` on batches, which the suite uses to
measure agreement with the expert on the expert's own states.

A learned policy is a :class:`HybridPolicyNet`: an MLP trunk, logits over the ``P + 1`` discrete
choices ("fly the mode" and the maneuvers) masked by the action mask, and for every choice a
mixture of ``K`` Gaussians over the velocity command. The expert is multimodal (left or right of
a building): a mixture keeps both modes where a mean would average them into the building.
Acting picks the most likely allowed choice and the mean of its most likely component.

Checkpoint (``torch.save`` of a dict, format ``ltima-policy/1``): ``state_dict``, ``net``
(constructor arguments), ``obs_mean``/``obs_std`` (normalisation), ``env_spec`` (what the
observation and action mean; a mismatch with the env is refused), ``kind`` (bc, dagger, ...),
``args`` (the training arguments) and ``versions``.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from ltima_gym.env import LTIMAEnv
from ltima_gym.vehicle import XCELL, Vehicle
from training.features import feature_inputs
from training.inference import CompiledNet

__all__ = ["HybridPolicyNet", "LearnedPolicy", "RandomPolicy", "load_policy", "save_policy",
           "observation_masks", "require_same_env",
           "make_policy", "env_spec", "CHECKPOINT_FORMAT", "POLICY_NAMES", "WRAPPERS",
           "split_wrapper"]

CHECKPOINT_FORMAT = "ltima-policy/1"
POLICY_NAMES = ("milp", "random")
"""Built-in policy names of ``make_policy``; anything else is a checkpoint path."""
WRAPPERS = ("shield:", "filter:")
"""Prefixes of ``make_policy`` that wrap a checkpoint in the safety shield."""


def split_wrapper(spec: str) -> tuple[str, str]:
    """``("shield:", "PATH")`` for ``"shield:PATH"``; ``("", spec)`` for an unwrapped one."""
    prefix = next((w for w in WRAPPERS if spec.startswith(w)), "")
    return prefix, spec[len(prefix):]


def env_spec(env: LTIMAEnv) -> dict[str, Any]:
    """What an observation and an action of ``env`` mean: a checkpoint is valid only for this."""
    env = env.unwrapped if hasattr(env, "unwrapped") else env
    return {
        "obs_size": int(env.observation_space.shape[0]),
        "observation_slices": {k: [s.start, s.stop] for k, s in env.observation_slices.items()},
        "choices": list(env.maneuver_names),
        "velocity_dim": int(env.action_space["velocity"].shape[0]),
        "v_max": float(env.vehicle.v_max),
        "ray_range": float(env.ray_range),
        "modes": [m.name for m in env.vehicle.modes],
        "dt": float(env.vehicle.dt),
    }


def require_same_env(trained: dict[str, Any], here: dict[str, Any], who: str,
                     where: str = "here") -> None:
    """Refuse an env (spec ``here``) whose observation or action means something else than in
    the env ``who`` was trained on (spec ``trained``), naming the first difference."""
    for k in trained:
        if here.get(k) != trained[k]:
            raise ValueError(f"{who} was trained on another env: {k} is {trained[k]!r} there "
                             f"and {here.get(k)!r} {where}")


def observation_masks(obs: np.ndarray, spec: dict[str, Any]) -> np.ndarray:
    """The action masks ``(B, P + 1)`` that observations ``(B, obs_size)`` of the env of
    ``spec`` carry: "fly the mode" always allowed, a maneuver where its entry flag is set."""
    obs = np.atleast_2d(obs)
    a, b = spec["observation_slices"]["maneuvers"]
    return np.concatenate([np.ones((obs.shape[0], 1), bool), obs[:, a:b] > 0.5], axis=1)


class HybridPolicyNet(nn.Module):
    """Masked categorical over the choices, a Gaussian mixture over the command per choice."""

    def __init__(self, obs_size: int, n_choices: int, velocity_dim: int,
                 hidden: tuple[int, ...] = (256, 256), components: int = 4) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        size = obs_size
        for h in hidden:
            layers += [nn.Linear(size, h), nn.ReLU()]
            size = h
        self.trunk = nn.Sequential(*layers)
        self.n_choices, self.dim, self.components = n_choices, velocity_dim, components
        self.choice = nn.Linear(size, n_choices)
        self.mixture = nn.Linear(size, n_choices * components)
        self.mean = nn.Linear(size, n_choices * components * velocity_dim)
        self.log_std = nn.Linear(size, n_choices * components * velocity_dim)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """``(choice logits (B, C), mixture logits (B, C, K), means (B, C, K, D) in [-1, 1],
        log std (B, C, K, D))``, commands in units of ``v_max``."""
        h = self.trunk(obs)
        b, c, k, d = obs.shape[0], self.n_choices, self.components, self.dim
        return (self.choice(h), self.mixture(h).view(b, c, k),
                torch.tanh(self.mean(h)).view(b, c, k, d),
                self.log_std(h).view(b, c, k, d).clamp(-5.0, 1.0))

    def loss(self, obs: torch.Tensor, masks: torch.Tensor, choices: torch.Tensor,
             commands: torch.Tensor, weights: torch.Tensor | None = None
             ) -> tuple[torch.Tensor, dict[str, float]]:
        """Cross-entropy of the masked choice plus the mixture's negative log-likelihood of the
        command (in units of ``v_max``) under the chosen branch."""
        logits, mix, mean, log_std = self(obs)
        masks = masks | nn.functional.one_hot(choices, self.n_choices).bool()
        logits = logits.masked_fill(~masks, -1e9)
        ce = nn.functional.cross_entropy(logits, choices, reduction="none")
        idx = torch.arange(obs.shape[0])
        mix_b, mean_b, ls_b = mix[idx, choices], mean[idx, choices], log_std[idx, choices]
        z = (commands[:, None, :] - mean_b) / ls_b.exp()
        comp_ll = (-0.5 * z * z - ls_b - 0.5 * np.log(2 * np.pi)).sum(-1)
        nll = -torch.logsumexp(torch.log_softmax(mix_b, -1) + comp_ll, -1)
        w = torch.ones_like(ce) if weights is None else weights
        total = ((ce + nll) * w).sum() / w.sum()
        with torch.no_grad():
            parts = {"ce": float((ce * w).sum() / w.sum()), "nll": float((nll * w).sum() / w.sum())}
        return total, parts

    @torch.no_grad()
    def decide(self, obs: torch.Tensor, masks: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Most likely allowed choice and its most likely component's mean (units of v_max)."""
        logits, mix, mean, _ = self(obs)
        choice = logits.masked_fill(~masks, -torch.inf).argmax(-1)
        idx = torch.arange(obs.shape[0])
        comp = mix[idx, choice].argmax(-1)
        return choice, mean[idx, choice, comp]


def _log_softmax(z: np.ndarray) -> np.ndarray:
    """Log-softmax over the last axis; -inf entries (masked) stay -inf."""
    top = z.max(axis=-1, keepdims=True)
    return z - top - np.log(np.exp(z - top).sum(axis=-1, keepdims=True))


class LearnedPolicy:
    """A trained :class:`HybridPolicyNet` acting on raw observations (normalised inside)."""

    def __init__(self, net: HybridPolicyNet, obs_mean: np.ndarray, obs_std: np.ndarray,
                 spec: dict[str, Any], kind: str = "bc", meta: dict[str, Any] | None = None,
                 path: str | None = None, features: tuple[str, ...] = ()) -> None:
        self.net = net.eval()
        self.obs_mean = np.asarray(obs_mean, dtype=np.float32)
        self.obs_std = np.asarray(obs_std, dtype=np.float32)
        self.spec, self.kind, self.meta, self.path = spec, kind, dict(meta or {}), path
        self.v_max = float(spec["v_max"])
        self._checked: int | None = None
        self._net1: CompiledNet | None = None
        self.features = tuple(features)
        """Extra inputs besides the observation (``route``, ``local``: :mod:`training.features`)."""

    def reset(self) -> None:
        pass

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """The env's observation settings at training (``LTIMAEnv(..., **env_kwargs)``)."""
        a, b = self.spec["observation_slices"]["ranges"]
        return {"n_rays": b - a, "ray_range": self.spec["ray_range"]}

    def check_env(self, env: LTIMAEnv) -> None:
        """Refuse an env whose observation or action means something else than at training."""
        env = env.unwrapped if hasattr(env, "unwrapped") else env
        if self._checked == id(env):
            return
        require_same_env(self.spec, env_spec(env), f"policy {self.path or self.kind}")
        self._checked = id(env)

    def masks_from(self, obs: np.ndarray) -> np.ndarray:
        """The action mask an observation carries (0 = fly the mode, always allowed)."""
        return observation_masks(obs, self.spec)

    def predict(self, observations: np.ndarray, masks: np.ndarray | None = None,
                extra: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Choices ``(B,)`` and commands ``(B, D)`` [m/s] for a batch of raw observations
        (and, for a policy trained with features, their ``extra`` inputs ``(B, F)``)."""
        obs = np.atleast_2d(np.asarray(observations, dtype=np.float32))
        if obs.shape[1] != self.spec["obs_size"]:
            raise ValueError(f"observations must have {self.spec['obs_size']} entries, got "
                             f"{obs.shape[1]}")
        masks = self.masks_from(obs) if masks is None else np.atleast_2d(masks).astype(bool)
        if self.features:
            if extra is None:
                raise ValueError(f"this policy also takes {self.features} features: pass extra=")
            obs = np.concatenate([obs, np.atleast_2d(extra).astype(np.float32)], axis=1)
        x = torch.from_numpy((obs - self.obs_mean) / self.obs_std)
        choice, command = self.net.decide(x, torch.from_numpy(masks))
        return choice.numpy(), command.numpy().astype(np.float32) * self.v_max

    def _input(self, observation: np.ndarray, env: LTIMAEnv | None
               ) -> tuple[np.ndarray, np.ndarray]:
        """The normalised network input for one raw observation, and its action mask (both
        read from ``env`` where given: the mask, and the features the policy takes)."""
        mask = None
        if env is not None:
            env = env.unwrapped if hasattr(env, "unwrapped") else env
            self.check_env(env)
            mask = env.action_masks()
        obs = np.asarray(observation, dtype=np.float32).reshape(-1)
        if obs.shape[0] != self.spec["obs_size"]:
            raise ValueError(f"observations must have {self.spec['obs_size']} entries, got "
                             f"{obs.shape[0]}")
        if mask is None:
            mask = self.masks_from(obs)[0]
        x = np.empty(self.obs_mean.size, dtype=np.float32)
        x[:obs.shape[0]] = obs
        if self.features:
            if env is None:
                raise ValueError(f"this policy computes {self.features} features from the env: "
                                 f"pass it to act()")
            x[obs.shape[0]:] = feature_inputs(env.world, env.state[None, :2], self.features)[0]
        x -= self.obs_mean
        x /= self.obs_std
        return x, mask

    def proposals(self, observation: np.ndarray, env: LTIMAEnv, limit: int = 8
                  ) -> list[dict[str, Any]]:
        """Up to ``limit`` actions, most likely first: every allowed choice with each of its
        mixture components' mean command, ranked by their joint probability (the compiled
        trunk, numpy heads)."""
        x, mask = self._input(observation, env)
        net = self._compiled()
        h = net.trunk(x)
        choice_w, mix_w, mean_w = net.choice, net.mixture, net.mean
        logits = np.where(mask, h @ choice_w[0] + choice_w[1], -np.inf)
        n, k, d = self.net.n_choices, self.net.components, self.net.dim
        mix = (h @ mix_w[0] + mix_w[1]).reshape(n, k)
        score = (_log_softmax(logits)[:, None] + _log_softmax(mix)).ravel()  # (C K,) joint
        mean = np.tanh(h @ mean_w[0] + mean_w[1]).reshape(n, k, d)
        out = []
        for flat in np.argsort(-score, kind="stable")[:limit]:
            if not np.isfinite(score[flat]):
                break
            c, j = divmod(int(flat), k)
            out.append({"maneuver": c, "velocity": (mean[c, j] * self.v_max).astype(np.float32)})
        return out

    def _compiled(self) -> CompiledNet:
        """The network's compiled batch-1 forward pass (:mod:`training.inference`), built once
        (from the weights at that moment)."""
        if self._net1 is None:
            self._net1 = CompiledNet(self.net)
        return self._net1

    def act(self, observation: np.ndarray, env: LTIMAEnv | None = None) -> dict[str, Any]:
        """The action for one raw observation (the action mask and any features read from
        ``env``), by the compiled batch-1 forward pass (:mod:`training.inference`): the same
        decision as :meth:`predict` (to float32 rounding), ~20x faster at batch size 1."""
        x, mask = self._input(observation, env)
        choice, command = self._compiled().decide(x, mask)
        return {"maneuver": choice, "velocity": (command * self.v_max).astype(np.float32)}


class RandomPolicy:
    """Uniform over the allowed choices and the velocity box: the 0 of the normalised score."""

    def __init__(self, seed: int = 0) -> None:
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        pass

    def act(self, observation: np.ndarray, env: LTIMAEnv) -> dict[str, Any]:
        env = env.unwrapped if hasattr(env, "unwrapped") else env
        allowed = np.flatnonzero(env.action_masks())
        v_max = env.vehicle.v_max
        dim = env.action_space["velocity"].shape[0]
        return {"maneuver": int(self.rng.choice(allowed)),
                "velocity": self.rng.uniform(-v_max, v_max, dim).astype(np.float32)}

    def predict(self, observations: np.ndarray, masks: np.ndarray,
                extra: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        masks = np.atleast_2d(masks)
        choices = np.array([self.rng.choice(np.flatnonzero(m)) for m in masks])
        return choices, self.rng.uniform(-1, 1, (len(masks), 2)).astype(np.float32)


def _versions() -> dict[str, str]:
    import gymnasium

    import ltima_gym

    return {"ltima_gym": ltima_gym.__version__, "torch": str(torch.__version__),
            "gymnasium": gymnasium.__version__, "numpy": np.__version__}


def save_policy(policy: LearnedPolicy, path: str | Path) -> Path:
    """Write ``policy`` as a checkpoint at ``path`` (a few hundred kB)."""
    net = policy.net
    hidden = tuple(m.out_features for m in net.trunk if isinstance(m, nn.Linear))
    data = {
        "format": CHECKPOINT_FORMAT, "kind": policy.kind,
        "net": {"obs_size": net.trunk[0].in_features, "n_choices": net.n_choices,
                "velocity_dim": net.dim, "hidden": list(hidden), "components": net.components},
        "state_dict": net.state_dict(),
        "obs_mean": policy.obs_mean.tolist(), "obs_std": policy.obs_std.tolist(),
        "env_spec": policy.spec, "meta": policy.meta, "versions": _versions(),
        "features": list(policy.features),
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(data, tmp)
    tmp.replace(path)
    return path


def load_policy(path: str | Path) -> LearnedPolicy:
    """Load a checkpoint written by :func:`save_policy` (BC, DAgger or hybrid PPO)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no policy checkpoint at {path} (and it is not one of {POLICY_NAMES})")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:
        raise ValueError(f"{path} is not a readable policy checkpoint "
                         f"({type(err).__name__}: {str(err).splitlines()[0][:200]})") from None
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not a {CHECKPOINT_FORMAT} checkpoint")
    n = data["net"]
    net = HybridPolicyNet(n["obs_size"], n["n_choices"], n["velocity_dim"], tuple(n["hidden"]),
                          n["components"])
    net.load_state_dict(data["state_dict"])
    return LearnedPolicy(net, np.array(data["obs_mean"]), np.array(data["obs_std"]),
                         data["env_spec"], data["kind"], data.get("meta"), str(path),
                         tuple(data.get("features", ())))


def file_digest(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def make_policy(spec: str, vehicle: Vehicle = XCELL, seed: int = 0) -> Any:
    """``"milp"`` (the receding-horizon expert, default config), ``"random"``, or a checkpoint
    path (``.pt``, or an SB3 baseline's ``.zip``); ``"shield:PATH"`` wraps a checkpoint in the
    safety shield with the expert as its fallback (and its stall watchdog), ``"filter:PATH"``
    with fixed commands checked first and no watchdog (:mod:`training.shield`)."""
    if spec == "milp":
        from experts.policy import MILPExpert

        return MILPExpert(vehicle)
    if spec == "random":
        return RandomPolicy(seed)
    prefix, inner = split_wrapper(spec)
    if prefix:
        from training.shield import STALL_PATIENCE, ShieldedPolicy

        if split_wrapper(inner)[0] or inner in POLICY_NAMES:
            raise ValueError(f"{spec!r}: {prefix} wraps a learned policy's checkpoint path "
                             f"(e.g. {prefix}training/checkpoints/dagger.pt), not {inner!r}")
        filtered = prefix == "filter:"
        return ShieldedPolicy(make_policy(inner, vehicle, seed), vehicle, candidates=filtered,
                              patience=None if filtered else STALL_PATIENCE)
    if spec.endswith(".zip"):  # an SB3 baseline (training/sb3_baselines.py)
        from training.sb3_baselines import load_sb3_policy

        return load_sb3_policy(spec)
    return load_policy(spec)
