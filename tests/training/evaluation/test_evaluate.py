"""Flying a suite: the expert and random anchors, the cache, Ray, rewritten checkpoints."""

import json

import numpy as np
import pytest

from ltima.training.common.dataset import read_episode
from ltima.training.common.suites import suite
from ltima.training.imitation.demos import generate, train_cases
from ltima.training.policies.learned import LearnedPolicy, save_policy
from ltima.training.policies.net import HybridPolicyNet


# -- evaluation -----------------------------------------------------------------------------------
def test_evaluate_scores_the_expert_100_and_random_0(tmp_path):
    from ltima.training.evaluation.evaluate import evaluate
    from ltima.training.evaluation.report import write_report

    out = evaluate([], "paper", episodes=2, progress=False)
    m = out["policies"]
    assert m["milp"]["score"]["value"] == pytest.approx(100.0)
    assert m["random"]["score"]["value"] == pytest.approx(0.0)
    assert m["milp"]["success"]["value"] == 1.0 and m["random"]["collision"]["value"] == 1.0
    assert m["milp"]["regret_vs_expert"]["median"] == 0.0
    lo, hi = m["milp"]["success"]["ci95"]  # 2 of 2: an interval, not the point 100 %
    assert hi == 1.0 and 0.2 < lo < 0.5
    assert m["milp"]["regret_vs_exact"]["n"] == 2  # paper1 and paper2 ship their eq. (16) times
    paths = write_report(out, tmp_path)
    data = json.loads((tmp_path / "evaluation.json").read_text())
    assert set(data["policies"]) == {"milp", "random"} and all(p.is_file() for p in paths)
    # the second evaluation reads the expert from the cache
    again = evaluate([], "paper", episodes=2, progress=False)
    assert again["results"]["milp"][0].latencies == out["results"]["milp"][0].latencies


@pytest.mark.slow
def test_ray_round_trip_matches_local_processes(tmp_path):
    """The same tasks on a local Ray instance give the same flights and the same episodes."""
    pytest.importorskip("ray", reason="the ray extra: pip install -e '.[ray]'")
    from ltima.training.evaluation.evaluate import fly_suite

    cases = suite("paper", 2)
    local = fly_suite("random", cases, workers=1, progress=False, use_cache=False)
    remote = fly_suite("random", cases, progress=False, use_cache=False, ray_address="local")
    assert [r.path for r in remote] == [r.path for r in local]
    generate(tmp_path / "ray", train_cases(2), ray_address="local", progress=False)
    generate(tmp_path / "inline", train_cases(2), progress=False)
    for a, b in zip(sorted((tmp_path / "ray" / "episodes").glob("*.npz")),
                    sorted((tmp_path / "inline" / "episodes").glob("*.npz"))):
        ea, eb = read_episode(a), read_episode(b)
        np.testing.assert_allclose(ea["obs"], eb["obs"], atol=1e-4)


def test_evaluation_reloads_a_checkpoint_that_was_rewritten(paper_spec, tmp_path):
    import os

    from ltima.training.evaluation.evaluate import _policy_for

    spec = paper_spec
    ones = np.ones(spec["obs_size"])
    path = tmp_path / "last.pt"
    for hidden in ((8,), (16,)):  # a training run rewriting its last checkpoint
        net = HybridPolicyNet(spec["obs_size"], 3, 2, hidden, components=1)
        save_policy(LearnedPolicy(net, ones * 0, ones, spec, "hppo"), path)
        os.utime(path, ns=(hidden[0], hidden[0]))  # a new version, even within one clock tick
        assert _policy_for(str(path)).net.trunk[0].out_features == hidden[0]
