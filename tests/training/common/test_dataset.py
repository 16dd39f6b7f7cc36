"""Demonstration datasets: round trips, resumes, and bad folders as clear errors."""

import dataclasses

import numpy as np
import pytest

from ltima.experts.policy import MILPExpert
from ltima.training.common.dataset import (
    FIELDS,
    episode_id,
    load_dataset,
    read_episode,
    write_episode,
)
from ltima.training.imitation.demos import generate, rollout, train_cases
from ltima_gym import XCELL


# -- datasets -----------------------------------------------------------------------------------
def test_dataset_round_trips_exactly_and_resumes(demos, tmp_path):
    episode = rollout("street:7")
    root = tmp_path / "d"
    from ltima.training.imitation.demos import _manifest, init_dataset

    init_dataset(root, _manifest(MILPExpert(XCELL).config))
    path = write_episode(root, episode)
    back = read_episode(path)
    for f in FIELDS:
        np.testing.assert_array_equal(back[f], np.asarray(episode[f]), err_msg=f)
    t = len(episode["choices"])
    assert back["obs"].shape[0] == t + 1 and episode["label_ok"].all()
    # resume: the three episodes there are kept, one new is written, none twice
    import shutil

    demos = shutil.copytree(demos, tmp_path / "resumed")  # the shared folder stays as it was
    counts = generate(demos, train_cases(4), progress=False)
    new = read_episode(demos / "episodes" / f"{episode_id('expert', 'street:3')}.npz")
    assert counts == {"written": 1, "skipped": 3, "steps": len(new["choices"]),
                      "failed_labels": 0}
    data = load_dataset(demos)
    assert sorted(e["case"] for e in data.episodes) == [f"street:{i}" for i in range(4)]
    # an interrupted write leaves a temp file, which loading ignores
    (demos / "episodes" / "expert-street-9.tmp.npz").write_bytes(b"partial")
    assert len(load_dataset(demos).episodes) == 4


def test_dataset_bad_input_is_a_clear_error(tmp_path, demos):
    with pytest.raises(ValueError, match="no dataset"):
        load_dataset(tmp_path / "missing")
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(demos, broken)
    f = sorted((broken / "episodes").glob("*.npz"))[0]
    f.write_bytes(f.read_bytes()[:200])
    with pytest.raises(ValueError, match="truncated"):
        load_dataset(broken)
    other = dataclasses.replace(MILPExpert(XCELL).config, horizon=7)
    with pytest.raises(ValueError, match="expert_config"):
        generate(demos, train_cases(1), config=other, progress=False)


def test_a_resumed_folder_adopts_nothing_it_cannot_check(tmp_path, demos):
    """Episodes without a manifest, an episode of another recipe (8 rays under a 16-ray
    manifest), a truncated episode file, a damaged manifest: each refused, naming the file,
    before any flight."""
    import shutil

    eight = tmp_path / "eight"
    generate(eight, train_cases(1), progress=False, env_kwargs={"n_rays": 8})
    orphan = tmp_path / "orphan"
    shutil.copytree(eight, orphan)
    (orphan / "manifest.json").unlink()
    with pytest.raises(ValueError, match="1 episode files but no manifest.json"):
        generate(orphan, train_cases(2), progress=False)
    mixed = shutil.copytree(demos, tmp_path / "mixed")
    stem = episode_id("expert", "street:0")
    shutil.copy(eight / "episodes" / f"{stem}.npz", mixed / "episodes" / f"{stem}.npz")
    for run in (lambda: generate(mixed, train_cases(3), progress=False),
                lambda: load_dataset(mixed)):  # nor does training read it
        with pytest.raises(ValueError, match=f"{stem}.npz holds observations of \\(20,\\) "
                                             f"entries, not the manifest's 28"):
            run()
    cut = shutil.copytree(demos, tmp_path / "cut")
    path = cut / "episodes" / f"{stem}.npz"
    path.write_bytes(path.read_bytes()[:300])
    with pytest.raises(ValueError, match=f"{stem}.npz is truncated"):
        generate(cut, train_cases(3), progress=False)
    for text, match in (('{"format": "ltima-demos/1", ', "not valid JSON"),
                        ("[1, 2, 3]", "is not the manifest"),
                        ('{"format": "ltima-demos/1", "env_spec": {}}', "env spec must be")):
        bad = shutil.copytree(demos, tmp_path / f"bad{len(text)}")
        (bad / "manifest.json").write_text(text)
        with pytest.raises(ValueError, match=match) as err:
            generate(bad, train_cases(3), progress=False)
        assert "manifest.json" in str(err.value)
        with pytest.raises(ValueError, match=match):
            load_dataset(bad)
