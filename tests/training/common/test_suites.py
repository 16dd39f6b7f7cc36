"""The learning layer: seed split, datasets, BC, DAgger's aggregation, the shield, evaluation."""

import pytest

from ltima.training.common.suites import SEED_RANGES, SuiteCase, check_seeds, suite
from ltima.training.imitation.demos import generate, train_cases


# -- the seed split ------------------------------------------------------------------------------
def test_heldout_suite_uses_only_heldout_seeds_and_training_refuses_them(tmp_path):
    cases = suite("heldout")
    seeds = [int(c.key.split(":")[1]) for c in cases if c.key.split(":")[0] in ("street", "hard")]
    assert len(seeds) >= 250 and all(s in SEED_RANGES["heldout"] for s in seeds)
    assert not set(SEED_RANGES["train"]) & set(SEED_RANGES["heldout"])
    assert not set(SEED_RANGES["validation"]) & set(SEED_RANGES["heldout"])
    assert {c.key.split(":")[0] for c in cases} == {"file", "street", "hard"}
    with pytest.raises(ValueError, match="heldout"):
        check_seeds([seeds[0]], "train")
    with pytest.raises(ValueError, match="evaluation case"):
        generate(tmp_path / "d", [SuiteCase("paper:paper1")], progress=False)
    with pytest.raises(ValueError, match="not a train seed"):
        generate(tmp_path / "d", [SuiteCase(f"street:{seeds[0]}")], progress=False)
    assert not (tmp_path / "d").exists()  # refused before anything was written
    from ltima.training.imitation.dagger import DAggerArgs

    a = DAggerArgs()
    last = a.first_seed + a.rounds * a.episodes_per_round
    assert last in SEED_RANGES["train"]
    assert a.validation_episodes < len(SEED_RANGES["validation"])
    with pytest.raises(ValueError, match="heldout"):
        train_cases(1, start=SEED_RANGES["heldout"].start, kind="hard")
