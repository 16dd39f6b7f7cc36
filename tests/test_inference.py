"""The compiled batch-1 forward pass against torch, and the compiled cost-to-go queries against
their numpy definitions."""

import math

import numpy as np
import pytest
import torch

from ltima.experts.cost_to_go import cost_to_go
from ltima.training.policies.inference import CompiledNet, dense
from ltima.training.policies.net import HybridPolicyNet
from ltima.training.common.suites import SuiteCase


def test_dense_skips_zero_inputs_and_equals_the_matrix_product():
    rng = np.random.default_rng(0)
    w = rng.standard_normal((40, 24)).astype(np.float32)
    b = rng.standard_normal(24).astype(np.float32)
    h = np.maximum(rng.standard_normal(40), 0).astype(np.float32)  # about half zeros
    out = np.empty(24, np.float32)
    dense(h, w, b, out, False)
    np.testing.assert_allclose(out, h @ w + b, rtol=1e-5, atol=1e-5)
    dense(h, w, b, out, True)
    np.testing.assert_allclose(out, np.maximum(h @ w + b, 0), rtol=1e-5, atol=1e-5)
    assert (out == 0).any() and (out > 0).any()


@pytest.mark.parametrize("hidden", [(16,), (64, 32), (128, 128, 64)])
def test_compiled_decision_equals_the_torch_network(hidden):
    torch.manual_seed(len(hidden))
    net = HybridPolicyNet(obs_size=20, n_choices=3, velocity_dim=2, hidden=hidden, components=4)
    compiled = CompiledNet(net)
    rng = np.random.default_rng(1)
    x = rng.standard_normal((300, 20)).astype(np.float32)
    masks = np.ones((300, 3), bool)
    masks[::3, 1] = False
    masks[::2, 2] = False
    masks[5] = [True, False, False]  # only "fly the mode"
    choice, mean = net.decide(torch.from_numpy(x), torch.from_numpy(masks))
    for i in range(len(x)):
        c, command = compiled.decide(x[i], masks[i])
        assert c == int(choice[i]) and masks[i, c]
        np.testing.assert_allclose(command, mean[i].numpy(), atol=1e-5)
        h = compiled.trunk(x[i])
        np.testing.assert_allclose(h, net.trunk(torch.from_numpy(x[i:i + 1]))[0].detach().numpy(),
                                   rtol=1e-5, atol=1e-5)


def test_compiled_net_needs_a_hidden_layer():
    with pytest.raises(ValueError, match="hidden layer"):
        CompiledNet(HybridPolicyNet(obs_size=4, n_choices=3, velocity_dim=2, hidden=()))


def _first_node_numpy(ctg, p):
    """The definition: the visible node of least |p - q_j| + c_j, lowest index on a tie."""
    p = np.asarray(p, dtype=float)[:2]
    visible = ctg.segments_clear(np.broadcast_to(p, ctg.nodes.shape), ctg.nodes)
    total = np.where(visible, np.linalg.norm(ctg.nodes - p, axis=1) + ctg.cost, np.inf)
    j = int(np.argmin(total))
    return j if math.isfinite(total[j]) else -1


def test_compiled_first_node_and_waypoints_follow_their_definition():
    rng = np.random.default_rng(2)
    checked = cut_off = 0
    for key in ("street:1000001", "hard:1000002", "hard:1000007", "paper:paper3", "file:chicane"):
        world = SuiteCase(key).scenario().world
        ctg = cost_to_go(world)
        x = sorted([0.0, float(world.goal[0])])
        pts = np.column_stack([rng.uniform(x[0] - 20, x[1] + 20, 150),
                               rng.uniform(-30, 30, 150)])
        pts = np.vstack([pts, ctg.nodes, ctg.nodes + rng.normal(0, 1e-9, ctg.nodes.shape)])
        way = ctg.waypoints(pts)
        for p, row in zip(pts, way):
            j = _first_node_numpy(ctg, p)
            assert ctg.first_node(p) == j
            if j < 0:  # goal cut off: the goal twice and the straight distance
                cut_off += 1
                np.testing.assert_array_equal(row[:4], np.tile(ctg.nodes[0], 2))
                assert row[4] == pytest.approx(np.linalg.norm(ctg.nodes[0] - p))
                continue
            k = ctg.next_hop[j] if ctg.next_hop[j] >= 0 else j
            np.testing.assert_array_equal(row[:2], ctg.nodes[j])
            np.testing.assert_array_equal(row[2:4], ctg.nodes[k])
            assert row[4] == pytest.approx(ctg.value(p))
            checked += 1
    assert checked > 300 and cut_off > 0, (checked, cut_off)
