"""The learned policy's network: an MLP trunk, a masked categorical over the ``P + 1`` discrete
choices ("fly the mode" and the maneuvers), and for every choice a mixture of ``K`` Gaussians
over the velocity command.

The expert is multimodal (left or right of a building): a mixture keeps both modes where a mean
would average them into the building. Acting picks the most likely allowed choice and the mean of
its most likely component.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

__all__ = ["HybridPolicyNet", "relu_trunk"]


def relu_trunk(n_in: int, hidden: Sequence[int]) -> tuple[nn.Sequential, int]:
    """Linear layers of the ``hidden`` widths, each followed by a ReLU, and the width of its
    output (``n_in`` without layers)."""
    layers: list[nn.Module] = []
    width = int(n_in)
    for h in hidden:
        layers += [nn.Linear(width, int(h)), nn.ReLU()]
        width = int(h)
    return nn.Sequential(*layers), width


class HybridPolicyNet(nn.Module):
    """Masked categorical over the choices, a Gaussian mixture over the command per choice."""

    def __init__(self, obs_size: int, n_choices: int, velocity_dim: int,
                 hidden: tuple[int, ...] = (256, 256), components: int = 4) -> None:
        super().__init__()
        self.trunk, size = relu_trunk(obs_size, hidden)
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

