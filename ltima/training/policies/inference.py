"""The learned policy's forward pass at batch size 1, compiled (numba): what ``act`` runs.

A numpy matrix-vector product reads every weight of a layer. After a ReLU, most inputs of the
next layer are zero (in the shipped 512-512-256 policies about half of the second layer's and
five sixths of the third's), so :func:`dense` adds up only the weight rows of the nonzero
inputs: half the time of numpy's BLAS on those nets, and the same values up to float32
summation order (relative differences below 1e-6). :func:`decide` then computes only the heads
a decision needs: the masked choice logits, the chosen choice's mixture logits and its most
likely component's mean.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numba import njit

if TYPE_CHECKING:
    from ltima.training.policies.net import HybridPolicyNet

__all__ = ["dense", "decide", "forward", "forward_decide", "CompiledNet", "linear_weights"]


@njit(cache=True, nogil=True)
def dense(h: np.ndarray, w: np.ndarray, b: np.ndarray, out: np.ndarray, relu: bool) -> None:
    """``out = h @ w + b`` (``w`` of shape ``(in, out)``), then ``max(., 0)`` if ``relu``,
    skipping the rows of ``w`` whose input is zero."""
    for j in range(out.size):
        out[j] = b[j]
    for i in range(h.size):
        hi = h[i]
        if hi != 0.0:
            for j in range(out.size):
                out[j] += hi * w[i, j]
    if relu:
        for j in range(out.size):
            if out[j] < 0.0:
                out[j] = 0.0


@njit(cache=True, nogil=True)
def decide(h: np.ndarray, mask: np.ndarray, choice_w: np.ndarray, choice_b: np.ndarray,
           mix_w: np.ndarray, mix_b: np.ndarray, mean_w: np.ndarray, mean_b: np.ndarray,
           components: int, dim: int, mean: np.ndarray) -> int:
    """The most likely allowed choice (returned) and, into ``mean``, the tanh mean of its most
    likely mixture component, from the trunk's features ``h``. Ties go to the lower index, as
    ``argmax`` breaks them."""
    best, choice = -math.inf, 0
    for c in range(choice_b.size):
        if not mask[c]:
            continue
        z = choice_b[c]
        for i in range(h.size):
            z += h[i] * choice_w[i, c]
        if z > best:
            best, choice = z, c
    best, comp = -math.inf, 0
    for k in range(components):
        col = choice * components + k
        z = mix_b[col]
        for i in range(h.size):
            z += h[i] * mix_w[i, col]
        if z > best:
            best, comp = z, k
    for d in range(dim):
        col = (choice * components + comp) * dim + d
        z = mean_b[col]
        for i in range(h.size):
            z += h[i] * mean_w[i, col]
        mean[d] = math.tanh(z)
    return choice


@njit(cache=True, nogil=True)
def forward(x: np.ndarray, weights: tuple, biases: tuple, buffers: tuple) -> None:
    """The trunk (ReLU after every layer) into ``buffers``; the last holds its features."""
    h = x
    for k in range(len(weights)):
        dense(h, weights[k], biases[k], buffers[k], True)
        h = buffers[k]


@njit(cache=True, nogil=True)
def forward_decide(x: np.ndarray, weights: tuple, biases: tuple, buffers: tuple,
                   mask: np.ndarray, choice_w: np.ndarray, choice_b: np.ndarray,
                   mix_w: np.ndarray, mix_b: np.ndarray, mean_w: np.ndarray,
                   mean_b: np.ndarray, components: int, dim: int, mean: np.ndarray) -> int:
    """:func:`forward`, then :func:`decide` on its features: one compiled call per decision."""
    forward(x, weights, biases, buffers)
    return decide(buffers[len(buffers) - 1], mask, choice_w, choice_b, mix_w, mix_b, mean_w,
                  mean_b, components, dim, mean)


def linear_weights(m: Any) -> tuple[np.ndarray, np.ndarray]:
    """A torch ``nn.Linear``'s weight, transposed to ``(in, out)``, and bias as contiguous
    float32 arrays (what :func:`dense` takes)."""
    return (np.ascontiguousarray(m.weight.detach().numpy().T, dtype=np.float32),
            np.ascontiguousarray(m.bias.detach().numpy(), dtype=np.float32))


class CompiledNet:
    """The weights of a :class:`ltima.training.policies.net.HybridPolicyNet` as float32 arrays, with
    the
    buffers of one batch-1 forward pass (not thread-safe: one per policy object)."""

    def __init__(self, net: HybridPolicyNet) -> None:
        from torch import nn

        grab = linear_weights
        layers = [grab(m) for m in net.trunk if isinstance(m, nn.Linear)]
        if not layers:
            raise ValueError("a compiled policy network needs at least one hidden layer")
        self.weights = tuple(w for w, _ in layers)
        self.biases = tuple(b for _, b in layers)
        self.choice, self.mixture, self.mean = grab(net.choice), grab(net.mixture), grab(net.mean)
        self.components, self.dim = int(net.components), int(net.dim)
        self._buffers = tuple(np.empty(b.size, dtype=np.float32) for b in self.biases)
        self._command = np.empty(self.dim, dtype=np.float32)

    def trunk(self, x: np.ndarray) -> np.ndarray:
        """The trunk's features of one normalised float32 input (a buffer the next call
        overwrites: copy it to keep it)."""
        forward(np.ascontiguousarray(x, dtype=np.float32), self.weights, self.biases,
                self._buffers)
        return self._buffers[-1]

    def decide(self, x: np.ndarray, mask: np.ndarray) -> tuple[int, np.ndarray]:
        """The choice and the command (units of ``v_max``, a fresh array) for one input."""
        c = forward_decide(np.ascontiguousarray(x, dtype=np.float32), self.weights, self.biases,
                           self._buffers, np.ascontiguousarray(mask, dtype=np.bool_),
                           *self.choice, *self.mixture, *self.mean, self.components, self.dim,
                           self._command)
        return int(c), self._command.copy()
