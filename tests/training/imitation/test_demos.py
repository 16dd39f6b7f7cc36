"""Demonstrations: re-observation, the robust demonstrator's widened margins, the labels'
strategies and the format they are recorded in."""

import numpy as np
import pytest

from ltima.training.common.dataset import load_dataset, read_episode
from ltima.training.common.suites import SuiteCase
from ltima.training.imitation.demos import rollout
from ltima_gym import XCELL, World


def test_reobserve_replays_the_states_with_another_observation(demos, tmp_path):
    from ltima.training.imitation.demos import reobserve

    n = reobserve(demos, tmp_path / "r64", {"n_rays": 64}, workers=1)
    a, b = load_dataset(demos), load_dataset(tmp_path / "r64")
    assert n == len(a.episodes) and b.obs.shape == (len(a), a.obs.shape[1] + 48)
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.obs[:, :12], b.obs[:, :12])  # everything but the rays
    assert b.manifest["env_kwargs"] == {"n_rays": 64}


def test_robust_demonstrator_keeps_the_widened_margin():
    """With label_margin the expert plans round margins widened by it: its flight keeps that
    much more clearance than the nominal expert's, which comes within 0.25 m of the true margin
    on this street (since 0.3; hard:3 before, which the 0.3 expert flies 1.7 m clear)."""
    world = SuiteCase("hard:2").scenario().world
    clearance = {}
    for margin in (0.0, 0.75):
        ep = rollout("hard:2", label_margin=margin)
        assert ep["arrived"] and not ep["collided"]
        pts = np.c_[ep["states"][:, :2], np.zeros(len(ep["states"]))]
        clearance[margin] = world.path_clearance(pts)
    assert 5.0 - 1e-3 <= clearance[0.0] < 5.5
    assert clearance[0.75] >= 5.75 - 1e-3


def test_label_widening_is_graded_by_the_room_a_state_leaves():
    from ltima.training.imitation.demos import _widening
    from ltima_gym import Box

    world = World(goal=(100.0, 0.0, 0.0), obstacles=(Box((40.0, -30.0, -100.0), (50.0, -10.0, 100.0)),))
    at = lambda y: np.array([45.0, y, 0.0, 0.0, 0.0, 0.0])  # above the box's top face at y = -10
    assert _widening(world, at(0.0), 1.5) == 1.5           # 10 m from the box: room for all of it
    assert _widening(world, at(-4.4), 1.5) == 0.5          # 0.6 m beyond the 5 m margin
    assert _widening(world, at(-4.9), 1.5) == 0.0          # 0.1 m: no widening, the true margin
    assert _widening(world, at(0.0), 0.0) == 0.0


def test_recorded_strategies_solve_back_to_the_labels():
    from ltima.experts.binaries import solve_key
    from ltima.experts.strategies import PlannerConfig
    from ltima.training.common.suites import SuiteCase

    # (a 30 s clock: the node budget decides every label, as on any machine; the 1 s backstop
    # cut one of these decisions short on a slow clean-clone CI run)
    ep = rollout("hard:4", strategies=True, config={"time_limit": 30.0})
    assert ep["label_ok"].all() and all(ep["strategies"])  # every label has its key
    world = SuiteCase("hard:4").scenario().world
    for i in range(0, len(ep["choices"]), 4):
        plan = solve_key(XCELL, world, ep["states"][i], ep["prev_velocities"][i],
                         PlannerConfig(), ep["strategies"][i].split())
        assert plan.ok, plan.message
        label = plan.action(0, XCELL.planar)
        assert label["maneuver"] == ep["choices"][i]
        np.testing.assert_allclose(label["velocity"], ep["velocities"][i], atol=1e-3)
    assert not any(rollout("street:5")["strategies"])  # not asked: none recorded


def test_a_dataset_of_format_1_reads_with_no_strategies(demos, tmp_path):
    import json
    import shutil

    old = shutil.copytree(demos, tmp_path / "v1")
    manifest = json.loads((old / "manifest.json").read_text())
    manifest["format"] = "ltima-demos/1"
    (old / "manifest.json").write_text(json.dumps(manifest))
    path = sorted((old / "episodes").glob("*.npz"))[0]
    with np.load(path) as z:
        fields = {k: z[k] for k in z.files if k != "strategies"}
    np.savez_compressed(path, **fields)
    assert len(load_dataset(old).episodes) == len(list((old / "episodes").glob("*.npz")))
    ep = read_episode(path)
    assert not any(ep["strategies"]) and len(ep["strategies"]) == len(ep["choices"])
    manifest["format"] = "ltima-demos/9"
    (old / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match="formats ltima-demos/1, ltima-demos/2"):
        load_dataset(old)
