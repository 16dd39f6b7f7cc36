"""The Minari export of a demonstrations folder."""

import numpy as np
import pytest

from ltima.training.common.dataset import load_dataset, read_episode


def test_minari_export_reloads_the_expert_episodes(demos, tmp_path, monkeypatch):
    extra = "the minari extra: pip install -e '.[minari]'"
    minari = pytest.importorskip("minari", reason=extra)
    pytest.importorskip("h5py", reason=extra)
    from ltima.training.imitation.minari_export import export_minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    export_minari(demos, "ltima/test-expert-v0")
    data = minari.load_dataset("ltima/test-expert-v0")
    ours = load_dataset(demos)
    assert data.total_episodes == len(ours.episodes) and data.total_steps == len(ours)
    ep = next(data.iterate_episodes())
    first = read_episode(next(iter(sorted((demos / "episodes").glob("*.npz")))))
    np.testing.assert_array_equal(ep.observations, first["obs"])
    np.testing.assert_array_equal(ep.actions["velocity"], first["flown_velocities"])
