"""The policies the README promotes, flown: behind the filter no collision on generated
held-out streets, and each one's success on the paper suite held at its floor."""

from __future__ import annotations

import pytest

from ltima.training.common.suites import suite
from ltima.training.evaluation.evaluate import fly_suite

PAPER_FLOOR = {"filter:dagger": 6, "hppo-dagger": 6, "dagger": 6, "hppo-reverse": 6, "hsac": 6}
"""Paper scenarios each promoted policy arrives in without collision (of 6: bare, the networks
fly scenario 6's zero-width corridor through the exact corridor head,
:mod:`ltima.training.policies.corridor`)."""


@pytest.mark.parametrize("spec", list(PAPER_FLOOR))
def test_promoted_policies_hold_their_paper_suite_floor(spec):
    results = fly_suite(spec, suite("paper"), progress=False, use_cache=False)
    assert sum(r.success for r in results) >= PAPER_FLOOR[spec], [
        (r.case, r.arrived, r.collided) for r in results]


@pytest.mark.parametrize("spec", ["dagger", "ppo"])
def test_without_the_exact_head_the_bare_networks_collide_in_the_zero_width_corridor(spec):
    from ltima.training.common.suites import SuiteCase
    from ltima.training.evaluation.evaluate import run_episode
    from ltima.training.policies.registry import make_policy

    policy = make_policy(spec)
    policy.exact_corridor = False
    raw = run_episode(policy, SuiteCase("paper:paper6"), spec)
    policy.exact_corridor = True
    exact = run_episode(policy, SuiteCase("paper:paper6"), spec)
    assert raw.collided and exact.success
    assert max(abs(y) for _, y in exact.path) == 0.0  # on the centre line, exactly


def test_the_filter_never_collides_on_generated_streets():
    """30 held-out streets (random and hard; reported on, never trained or selected on)."""
    cases = [c for c in suite("heldout") if c.key.startswith(("street:", "hard:"))]
    sample = cases[:20] + [c for c in cases if c.key.startswith("hard:")][:10]
    results = fly_suite("filter:dagger", sample, progress=False, use_cache=False)
    assert not any(r.collided for r in results), [r.case for r in results if r.collided]
    assert sum(r.success for r in results) >= 28
