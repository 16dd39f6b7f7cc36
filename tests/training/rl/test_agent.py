"""The hybrid PPO's distribution and demonstration term against hand computations."""

import math

import numpy as np
import pytest
import torch

from ltima.training.policies.net import HybridPolicyNet
from ltima.training.rl.agent import HybridDistribution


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


def test_the_behaviour_cloning_term_by_hand():
    from ltima.training.rl.agent import BC_SIGMA, bc_loss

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
