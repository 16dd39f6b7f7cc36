"""The suites and the seed split; the suites' geometry under the seam bridges."""

import numpy as np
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


def test_seam_bridges_change_no_suite_flight():
    """Every suite's margins are wide enough that touching boxes overlap once enlarged: the
    planner's geometry has no bridge, and where a world's physical boxes touch, the bridges the
    kernel's box sets gain are redundant (the same collisions and range readings)."""
    from ltima_gym.world import GeometryCache

    rng = np.random.default_rng(0)
    bridged = 0
    for case in suite("all"):
        world = case.scenario().world
        assert world.geometry.n == len(world.obstacles)
        if world.contact_geometry.n == len(world.obstacles):
            continue
        bridged += 1
        plain, full = world.geometry, GeometryCache(world, world.safety_margin, bridges=True)
        lo, hi = np.concatenate([plain.lo, [[-100, -60, 0]]]), np.concatenate([plain.hi, [[300, 60, 0]]])
        p0 = rng.uniform(lo.min(0), hi.max(0), (4000, 3)) * [1, 1, 0]
        p1 = p0 + rng.normal(0, 20, (4000, 3)) * [1, 1, 0]
        assert (plain.segments_collide(p0, p1) == full.segments_collide(p0, p1)).all()
        dirs = np.array([[np.cos(a), np.sin(a), 0.0] for a in np.linspace(0, 6.2, 16)])
        for p in p0[:200]:
            assert np.allclose(plain.ray_ranges(p, dirs, 60.0), full.ray_ranges(p, dirs, 60.0))
    assert bridged >= 1  # the check covers a world whose physical boxes touch
