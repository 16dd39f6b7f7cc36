"""The expert's limits as clear errors, and its geometry against a reference implementation."""

import numpy as np
import pytest

from ltima.experts.cost_to_go import MAX_OBSTACLES, cost_to_go
from ltima.experts.policy import MILPExpert
from ltima_gym import XCELL, Box, World
from ltima_gym.hard_set import hard_street
from ltima_gym.scenarios import random_street


def test_the_expert_refuses_more_obstacles_than_its_cost_to_go_takes():
    boxes = tuple(Box((200.0 + 3 * i, 10.0, -100.0), (201.0 + 3 * i, 11.0, 100.0))
                  for i in range(MAX_OBSTACLES + 1))
    world = World(goal=(-100.0, 0.0, 0.0), obstacles=boxes)
    with pytest.raises(ValueError, match="at most 1000 obstacles"):
        MILPExpert(XCELL).decide(np.array([0.0, 0, 0, 10, 0, 0]), np.zeros(3), world)


def _reference_visible(ctg, lo, hi):
    """The separating-axis test written with numpy over every (cell, node, box) at once."""
    C, n = len(lo), len(ctg.nodes)
    corners = np.stack([lo, np.stack([hi[:, 0], lo[:, 1]], 1), hi,
                        np.stack([lo[:, 0], hi[:, 1]], 1)], axis=1)
    d = ctg.nodes[None, :, None, :] - corners[:, None, :, :]
    normals = np.stack([-d[..., 1], d[..., 0]], axis=-1)
    norm = np.linalg.norm(normals, axis=-1, keepdims=True)
    normals = np.where(norm > 1e-12, normals / np.maximum(norm, 1e-12), 0.0)
    axes = np.concatenate([normals, np.broadcast_to(np.eye(2), (C, n, 2, 2))], axis=2)
    valid = np.concatenate([norm[..., 0] > 1e-12, np.ones((C, n, 2), bool)], axis=2)
    poly = np.concatenate([np.broadcast_to(corners[:, None], (C, n, 4, 2)),
                           np.broadcast_to(ctg.nodes[None, :, None, :], (C, n, 1, 2))], axis=2)
    proj = np.einsum("cnap,cnkp->cnak", axes, poly)
    pmin, pmax = proj.min(-1), proj.max(-1)
    visible = np.ones((C, n), dtype=bool)
    for blo, bhi in zip(ctg._lo_in[:, :2], ctg._hi_in[:, :2]):
        bc = np.array([blo, [bhi[0], blo[1]], bhi, [blo[0], bhi[1]]])
        bproj = np.einsum("cnap,kp->cnak", axes, bc)
        sep = (pmax <= bproj.min(-1) + 1e-9) | (bproj.max(-1) <= pmin + 1e-9)
        visible &= (sep & valid).any(axis=-1)
    return visible


@pytest.mark.parametrize("seed", range(4))
def test_compiled_cell_visibility_equals_the_separating_axis_reference(seed):
    rng = np.random.default_rng(seed)
    world = (hard_street(rng) if seed % 2 else random_street(rng, n_obstacles=16)).world
    ctg = cost_to_go(world)
    lo = rng.uniform(-150, 150, (60, 2))
    hi = lo + rng.uniform(0.1, 30, (60, 2))
    k = min(5, len(ctg.nodes) - 1)
    lo[:k] = hi[:k] = ctg.nodes[1:k + 1]  # cells with a corner on a node
    hi[:k] += 1.0
    got = ctg.visible_from_cells(lo, hi)
    want = _reference_visible(ctg, lo, hi)
    assert 0.05 < want.mean() < 0.95  # both answers occur
    np.testing.assert_array_equal(got, want)


def test_a_time_limited_cbc_never_calls_a_feasible_state_infeasible():
    from ltima.experts.strategies import PlannerConfig, receding_horizon_plan
    from ltima_gym.hard_set import hard_scenarios

    sc = hard_scenarios()["slalom-4"]
    x = np.array(sc.start_state)
    highs = receding_horizon_plan(XCELL, sc.world, x, x[3:],
                                  PlannerConfig(horizon=10, time_limit=30.0, node_limit=None))
    assert highs.status == "optimal"  # the state is feasible
    # CBC 2.10.3 cut off after 10 ms by its time limit answered "Integer infeasible" here
    cbc = receding_horizon_plan(XCELL, sc.world, x, x[3:],
                                PlannerConfig(horizon=10, backend="cbc", time_limit=0.01))
    assert cbc.status != "infeasible", cbc.message
