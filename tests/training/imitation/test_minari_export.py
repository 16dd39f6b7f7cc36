"""The Minari export: a dataset per street kind whose recovered env, reset from each episode's
stored seed, replays the stored actions into every stored observation."""

import numpy as np
import pytest

from ltima.training.common.dataset import load_dataset
from ltima.training.imitation.demos import generate, train_cases

EXTRA = "the minari extra: pip install -e '.[minari]'"


def _seeds(dataset):
    """The stored seed of every episode (Minari keeps it in the episode's metadata)."""
    meta = dataset.storage.get_episode_metadata(dataset.episode_indices)
    return [int(m["seed"]) for m in meta]


def _replays(dataset):
    env = dataset.recover_environment()
    for ep, seed in zip(dataset.iterate_episodes(), _seeds(dataset)):
        obs, _ = env.reset(seed=seed)
        np.testing.assert_array_equal(obs, ep.observations[0])
        for t in range(len(ep.rewards)):
            action = {"maneuver": int(ep.actions["maneuver"][t]),
                      "velocity": ep.actions["velocity"][t]}
            obs, reward, term, trunc, _ = env.step(action)
            np.testing.assert_array_equal(obs, ep.observations[t + 1])
            assert reward == pytest.approx(ep.rewards[t])
        assert term == bool(ep.terminations[-1]) and trunc == bool(ep.truncations[-1])


@pytest.mark.parametrize("kind, n_rays, env_id", [("street", 8, "ltima/RandomStreet-v0"),
                                                  ("hard", 16, "ltima/HardStreet-v0")])
def test_a_dataset_per_kind_replays_from_its_seeds(tmp_path, monkeypatch, kind, n_rays, env_id):
    minari = pytest.importorskip("minari", reason=EXTRA)
    pytest.importorskip("h5py", reason=EXTRA)
    from ltima.training.imitation.minari_export import export_minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    demos = tmp_path / "demos"
    cases = train_cases(12 if kind == "street" else 1, kind=kind)  # street:10 sorts before :2
    generate(demos, cases, progress=False, env_kwargs={"n_rays": n_rays})
    export_minari(demos, f"ltima/test-{kind}-v0")
    data = minari.load_dataset(f"ltima/test-{kind}-v0")
    ours = load_dataset(demos)
    assert data.total_episodes == len(ours.episodes) and data.total_steps == len(ours)
    assert data.spec.env_spec.id == env_id and data.spec.env_spec.kwargs["n_rays"] == n_rays
    assert data.observation_space.shape == (ours.obs.shape[1],)
    seeds = _seeds(data)
    assert seeds == sorted(int(c.key.split(":")[1]) for c in cases)
    _replays(data)


def test_a_folder_of_both_kinds_is_refused(tmp_path, monkeypatch, demos):
    pytest.importorskip("minari", reason=EXTRA)
    import shutil

    from ltima.training.imitation.minari_export import export_minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    mixed = shutil.copytree(demos, tmp_path / "mixed")
    generate(mixed, train_cases(1, kind="hard"), progress=False)
    with pytest.raises(ValueError, match="kinds \\['hard', 'street'\\]"):
        export_minari(mixed, "ltima/test-mixed-v0")
