"""Entering an agent: a policy object or an import path is scored like the shipped ones; the
goal-seeker floor; results as strict JSON."""

from __future__ import annotations

import json
import sys
import types

import numpy as np
import pytest

from ltima.training.evaluation.evaluate import evaluate
from ltima.training.evaluation.report import write_report


class Brake:
    """A user's own policy: brake to hover wherever it is."""

    name = "brake"

    def act(self, observation, env):
        return {"maneuver": 0, "velocity": np.zeros(2, dtype=np.float32)}


def test_a_policy_object_is_scored_beside_the_anchors(tmp_path):
    out = evaluate([Brake()], "paper", episodes=2, progress=False)
    m = out["policies"]["brake"]
    assert m["success"]["value"] == 0.0 and m["timeout"]["value"] == 1.0  # hovers until cut off
    assert m["agreement"] is None  # it has no batch predict: agreement is not defined
    assert -1.0 < m["score"]["value"] / 100 < 1.0


def test_an_import_path_is_scored_and_results_are_strict_json(tmp_path, monkeypatch):
    module = types.ModuleType("entrants")
    module.Brake = Brake
    monkeypatch.setitem(sys.modules, "entrants", module)
    out = evaluate(["entrants:Brake", "goal-seeker"], "paper", progress=False)
    assert set(out["policies"]) == {"milp", "random", "entrants:Brake", "goal-seeker"}
    assert out["policies"]["goal-seeker"]["success"]["value"] == 1.0  # the paper's open streets
    write_report(out, tmp_path)

    def refuse(name):
        raise AssertionError(f"{name} is not JSON")

    data = json.loads((tmp_path / "evaluation.json").read_text(), parse_constant=refuse)
    assert data["policies"]["entrants:Brake"]["mean_arrival_time"] is None  # was NaN
    assert not any("/" in name for name in data["policies"])  # keyed by names, not paths
    scores = {n: [c["normalised_score"] for c in cases] for n, cases in data["per_case"].items()}
    assert scores["milp"] == [1.0] * 6 and scores["random"] == [0.0] * 6  # per case
    agreement = data["policies"]["random"]["agreement"]  # a number, or null where no step
    assert all(v is None or 0.0 <= v <= 1.0 for v in agreement.values())  # offered a choice


def test_something_that_cannot_act_is_refused():
    with pytest.raises(ValueError, match="is not a policy"):
        evaluate([object()], "paper", episodes=1, progress=False)


def test_the_readmes_own_agent_example_runs_as_written(capsys):
    """The README's example of a hand-written agent, run as printed (the first 2 cases of the
    held-out suite instead of all 257)."""
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[3] / "README.md").read_text()
    block = next(b.split("```", 1)[0] for b in readme.split("```python\n")[1:]
                 if "class Cautious" in b)
    assert block.count('evaluate([Cautious()], "heldout")') == 1
    exec(block.replace('"heldout")', '"heldout", episodes=2, progress=False)'), {})
    printed = capsys.readouterr().out
    assert "'value'" in printed and "ci95" in printed
