"""The hybrid PPO's agent: the policy's distribution over (choice, command), the critics, and
the losses its update takes (PPO's clipped value loss, the demonstration term).

The actor is a :class:`~ltima.training.policies.net.HybridPolicyNet`; :class:`HybridDistribution`
is its distribution at a batch of inputs under the action masks (the hybrid PPO's module
docstring gives the formulas).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

from ltima.training.common.dataset import inputs, load_dataset
from ltima.training.common.envs import require_same_env
from ltima.training.policies.net import HybridPolicyNet

__all__ = ["HybridDistribution", "policy_distribution", "mlp", "value_loss", "bc_loss",
           "BC_SIGMA", "demonstrations"]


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


def policy_distribution(actor: HybridPolicyNet, x: torch.Tensor, mask: torch.Tensor
                        ) -> HybridDistribution:
    """The actor's distribution at normalised observations ``x`` under action masks ``mask``."""
    logits, mix, mean, log_std = actor(x)
    return HybridDistribution(logits, mask, mix, mean, log_std)


def mlp(sizes: tuple[int, ...], out: int) -> nn.Sequential:
    """A tanh MLP of layer sizes ``sizes`` and ``out`` outputs (the critics)."""
    layers: list[nn.Module] = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), nn.Tanh()]
    layers.append(nn.Linear(sizes[-1], out))
    return nn.Sequential(*layers)


def value_loss(v: torch.Tensor, old: torch.Tensor, target: torch.Tensor, clip: float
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


def demonstrations(folders: tuple[str, ...], features: tuple[str, ...], obs_mean: np.ndarray,
                    obs_std: np.ndarray, spec: dict) -> tuple[torch.Tensor, ...]:
    """The good labels of the demonstration ``folders``: normalised inputs (the actor's
    features and normalisation), masks, choices and commands in units of ``v_max``."""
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
