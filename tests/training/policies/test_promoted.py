"""The policies the README promotes, flown: behind the filter no collision on generated
held-out streets, and each one's success on the paper suite held at its floor."""

from __future__ import annotations

import pytest

from ltima.training.common.suites import suite
from ltima.training.evaluation.evaluate import fly_suite

PAPER_FLOOR = {"filter:dagger": 6, "hppo-dagger": 5, "dagger": 5, "hppo-reverse": 5}
"""Paper scenarios each promoted policy arrives in without collision (of 6; the bare networks
collide on scenario 6's zero-width corridor, the [off-policy] issue's exact command heads)."""


@pytest.mark.parametrize("spec", list(PAPER_FLOOR))
def test_promoted_policies_hold_their_paper_suite_floor(spec):
    results = fly_suite(spec, suite("paper"), progress=False, use_cache=False)
    assert sum(r.success for r in results) >= PAPER_FLOOR[spec], [
        (r.case, r.arrived, r.collided) for r in results]


def test_the_filter_never_collides_on_generated_streets():
    """30 held-out streets (random and hard; reported on, never trained or selected on)."""
    cases = [c for c in suite("heldout") if c.key.startswith(("street:", "hard:"))]
    sample = cases[:20] + [c for c in cases if c.key.startswith("hard:")][:10]
    results = fly_suite("filter:dagger", sample, progress=False, use_cache=False)
    assert not any(r.collided for r in results), [r.case for r in results if r.collided]
    assert sum(r.success for r in results) >= 28
