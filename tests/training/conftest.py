"""The learning layer: seed split, datasets, BC, DAgger's aggregation, the shield, evaluation."""

import dataclasses

import pytest

from ltima.experts.paper import PAPER_CONFIG
from ltima.training.common.dataset import load_dataset, write_episode
from ltima.training.imitation.demos import rollout


@pytest.fixture(autouse=True)
def _own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("LTIMA_CACHE", str(tmp_path / "cache"))


@pytest.fixture(scope="session")
def maneuver_data(tmp_path_factory):
    """The paper's formulation flies split-S in scenarios 1, 3 and 5: labels with maneuvers."""
    root = tmp_path_factory.mktemp("paper-demos")
    from ltima.training.imitation.demos import _manifest, init_dataset

    init_dataset(root, _manifest(PAPER_CONFIG))
    for name in ("paper1", "paper3", "paper5", "paper2"):
        write_episode(root, rollout(f"paper:{name}", config=dataclasses.asdict(PAPER_CONFIG)))
    return load_dataset(root)


@pytest.fixture
def short_hppo():
    """``short_hppo(tmp_path, **kw)``: the arguments of a hybrid PPO run of two updates."""
    from ltima.training.rl.hppo import HPPOArgs

    def make(tmp_path, **kw):
        args = dict(steps=512, num_envs=8, num_steps=32, minibatches=2, update_epochs=2,
                    eval_every=1, eval_episodes=2, out=str(tmp_path))
        args.update(kw)
        return HPPOArgs(**args)
    return make
