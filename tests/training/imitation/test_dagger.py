"""DAgger: the learner's own states labelled; the beta schedule; resume refusals."""

import dataclasses
import json

import numpy as np
import pytest

from ltima.experts.policy import MILPExpert
from ltima.training.common.dataset import load_dataset, read_episode
from ltima.training.common.suites import SuiteCase
from ltima.training.imitation.bc import BCArgs, fit
from ltima.training.imitation.demos import generate, train_cases
from ltima.training.policies.learned import save_policy
from ltima_gym import XCELL


# -- DAgger
# -----------------------------------------------------------------------------------------
def test_dagger_labels_the_learners_own_states(tmp_path, demos):
    data = load_dataset(demos)
    policy, _ = fit(data, BCArgs(epochs=3, val_fraction=0.0, hidden=(16,)),
                    data.manifest["env_spec"], "bc")
    ckpt = save_policy(policy, tmp_path / "p.pt")
    counts = generate(tmp_path / "r1", train_cases(1, start=500), source="dagger-r1",
                      learner=str(ckpt), beta=0.0, progress=False)
    ep = read_episode(next((tmp_path / "r1" / "episodes").glob("*.npz")))
    # the learner flew (beta = 0): the flown commands are its own ...
    choice, command = policy.predict(ep["obs"][:-1], ep["masks"][:-1])
    np.testing.assert_allclose(ep["flown_velocities"], command, atol=1e-5)
    # ... and every state it visited carries the expert's label for that state
    i = len(ep["choices"]) // 2
    decision = MILPExpert(XCELL).decide(ep["states"][i], ep["prev_velocities"][i],
                                        SuiteCase("street:500").scenario().world)
    np.testing.assert_allclose(ep["velocities"][i], decision.action["velocity"], atol=1e-3)
    assert not np.allclose(ep["velocities"], ep["flown_velocities"], atol=1e-2)
    both = load_dataset([demos, tmp_path / "r1"])
    assert len(both) == len(data) + counts["steps"]
    # a re-run labels nothing again: every state is known or the episode is there
    assert generate(tmp_path / "r1", train_cases(1, start=500), source="dagger-r1",
                    learner=str(ckpt), beta=0.0, progress=False)["written"] == 0


def test_dagger_refuses_to_resume_a_run_with_another_recipe(tmp_path, demos):
    from ltima.training.imitation.dagger import DAggerArgs, train_dagger

    run = tmp_path / "run"
    run.mkdir()
    made = DAggerArgs(demos=(str(demos),), run=str(run), episodes_per_round=5)
    (run / "args.json").write_text(json.dumps(dataclasses.asdict(made), default=list))
    with pytest.raises(ValueError, match="episodes_per_round = 5, not 6"):
        train_dagger(dataclasses.replace(made, episodes_per_round=6))
    with pytest.raises(ValueError, match="bc.mirror = False, not True"):
        train_dagger(dataclasses.replace(made, bc=BCArgs(mirror=True)))
    assert not (run / "round-1").exists()


def test_dagger_beta_falls_linearly_to_zero():
    from ltima.training.imitation.dagger import beta_schedule

    assert [beta_schedule(i, 4, 0.5) for i in range(1, 5)] == [0.375, 0.25, 0.125, 0.0]
