"""The hybrid policy network: masked choices are never picked."""

import numpy as np
import torch

from ltima.training.policies.learned import LearnedPolicy
from ltima.training.policies.net import HybridPolicyNet
from ltima_gym import XCELL


# -- the policy network ---------------------------------------------------------------------------
def test_masked_head_never_picks_an_unavailable_maneuver(paper_spec):
    torch.manual_seed(0)
    spec = paper_spec
    net = HybridPolicyNet(spec["obs_size"], 3, 2)
    with torch.no_grad():
        net.choice.bias[:] = torch.tensor([-5.0, 5.0, 5.0])  # it wants maneuvers
    policy = LearnedPolicy(net, np.zeros(spec["obs_size"]), np.ones(spec["obs_size"]), spec)
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(500, spec["obs_size"])).astype(np.float32)
    masks = np.ones((500, 3), bool)
    masks[:, 1:] = rng.random((500, 2)) < 0.5
    choice, command = policy.predict(obs, masks)
    assert masks[np.arange(500), choice].all()
    assert (choice > 0).mean() > 0.5  # where a maneuver is allowed, it takes it
    assert np.all(np.abs(command) <= XCELL.v_max)
