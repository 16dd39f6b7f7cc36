"""The compiled batch-1 forward pass against torch, and the compiled cost-to-go queries against
their numpy definitions."""

import numpy as np
import pytest
import torch

from ltima.training.imitation.bc import BCArgs, fit
from ltima.training.policies.inference import CompiledNet, dense
from ltima.training.policies.net import HybridPolicyNet
from ltima_gym import LTIMAEnv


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





def test_numpy_act_matches_the_torch_network(maneuver_data):
    data = maneuver_data
    policy, _ = fit(data, BCArgs(epochs=5, val_fraction=0.0, hidden=(32, 32)),
                    data.manifest["env_spec"])
    env = LTIMAEnv("paper3")
    obs, _ = env.reset()
    for _ in range(6):
        action = policy.act(obs, env)
        choice, command = policy.predict(obs, env.action_masks()[None])
        assert action["maneuver"] == choice[0]
        np.testing.assert_allclose(action["velocity"], command[0], atol=1e-4)
        obs, _, term, trunc, _ = env.step(action)
        if term or trunc:
            break
