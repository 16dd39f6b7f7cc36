"""The suite's metrics on hand-built flights of three policies: every number by hand, so a
formula that is wrong anywhere but at the expert and random (where the score is 100 and 0 by
construction) fails."""

from __future__ import annotations

import numpy as np
import pytest

from ltima.training.evaluation.evaluate import EpisodeResult, agreement, score
from ltima.training.evaluation.stats import wilson_interval


def _result(case, policy, ret, arrival=None, collided=False, steps=10, cost=0, latencies=(),
            fallbacks=0, observations=(), masks=(), choices=()):
    return EpisodeResult(case=case, policy=policy, arrived=arrival is not None,
                         collided=collided, timeout=arrival is None and not collided,
                         arrival_time=arrival, episode_return=ret, steps=steps, cost_steps=cost,
                         fallbacks=fallbacks, latencies=list(latencies), choices=list(choices),
                         path=[], wall_time=1.0, observations=[list(o) for o in observations],
                         masks=[list(m) for m in masks])


CASES = ("a", "b", "c")
EXPERT = [_result(c, "milp", r, t) for c, r, t in zip(CASES, (90.0, 80.0, 70.0), (10.0, 12.0, 14.0))]
RANDOM = [_result(c, "random", -100.0, collided=True) for c in CASES]
THIRD = [_result("a", "p", 50.0, 12.0, cost=2, latencies=(0.001, 0.003)),
         _result("b", "p", 80.0, 12.0, latencies=(0.002,), fallbacks=1),
         _result("c", "p", -100.0, None, collided=True, cost=4, latencies=(0.004,))]


def test_the_score_of_a_third_policy_by_hand():
    m = score(THIRD, EXPERT, RANDOM, exact={"a": 9.0, "b": 12.0, "c": 13.0})
    # 100 (mean R - mean R_random) / (mean R_expert - mean R_random) = 100 * 110 / 180
    assert m["score"]["value"] == pytest.approx(100 * 110 / 180)
    assert m["success"]["value"] == pytest.approx(2 / 3)
    assert m["success"]["ci95"] == list(wilson_interval(2, 3))
    assert m["collision"]["value"] == pytest.approx(1 / 3) and m["timeout"]["value"] == 0.0
    assert m["cost_rate"] == pytest.approx(6 / 30)
    assert m["mean_arrival_time"] == pytest.approx(12.0)
    # regret over the cases both arrived: a 12 / 10 - 1, b 0
    assert m["regret_vs_expert"] == {"n": 2, "median": pytest.approx(0.1),
                                     "p95": pytest.approx(np.percentile([0.2, 0.0], 95))}
    # against eq. (16): a 12 / 9 - 1, b 0 (c flew no arrival)
    assert m["regret_vs_exact"]["n"] == 2
    assert m["regret_vs_exact"]["median"] == pytest.approx((12 / 9 - 1) / 2)
    assert m["latency_ms"]["p50"] == pytest.approx(2.5) and m["decisions"] == 4
    assert m["fallback_rate"] == pytest.approx(1 / 4)
    lo, hi = m["score"]["ci95"]
    assert lo < m["score"]["value"] < hi


def test_the_score_compares_the_same_cases():
    """The normalisation is per case: a policy as good as the expert on every case scores 100
    whatever the cases' spread."""
    same = [_result(r.case, "p", r.episode_return, r.arrival_time) for r in EXPERT]
    m = score(same, EXPERT, RANDOM, exact={})["score"]
    assert m["value"] == pytest.approx(100.0)
    assert m["ci95"] == [pytest.approx(100.0), pytest.approx(100.0)]  # every resample too
    half = [_result(r.case, "p", 0.5 * (r.episode_return - 100.0), r.arrival_time)
            for r in EXPERT]
    m = score(half, EXPERT, RANDOM, exact={})["score"]
    assert m["value"] == pytest.approx(50.0)
    assert m["ci95"] == [pytest.approx(50.0), pytest.approx(50.0)]


class _Picker:
    """Observation-only: picks maneuver 1 wherever it is allowed, else "fly the mode"."""

    def predict(self, observations, masks, extra=None):
        masks = np.asarray(masks)
        return np.where(masks[:, 1], 1, 0), np.zeros((len(masks), 2), np.float32)


def test_agreement_counts_all_contested_and_maneuver_steps():
    # four states: two where a maneuver could start (contested), the expert starting it in one
    masks = [(True, False), (True, True), (True, True), (True, False)]
    obs = [(0.0,), (1.0,), (2.0,), (3.0,)]
    expert = [_result("a", "milp", 90.0, 10.0, observations=obs[:2], masks=masks[:2],
                      choices=(0, 1)),
              _result("b", "milp", 80.0, 12.0, observations=obs[2:], masks=masks[2:],
                      choices=(0, 0))]
    a = agreement(_Picker(), expert)
    assert a["all"] == pytest.approx(3 / 4)  # wrong only on the contested state b0
    assert a["contested_steps"] == 2 and a["contested"] == pytest.approx(1 / 2)
    assert a["maneuver_steps"] == 1 and a["maneuver_recall"] == 1.0
    assert agreement(object(), expert) is None  # a policy that needs the env


def test_the_certified_gap_is_against_the_bound_where_no_optimum_is_proven():
    """Case a has a proven optimum (9 s); b only a lower bound (10 s); c none: the certified
    gap is arrival / bound - 1 over a and b, the regret vs eq. (16) over a alone."""
    m = score(THIRD, EXPERT, RANDOM, exact={"a": 9.0}, bounds={"a": 9.0, "b": 10.0})
    assert m["regret_vs_exact"]["n"] == 1
    assert m["regret_vs_exact"]["median"] == pytest.approx(12 / 9 - 1)
    assert m["certified_gap"]["n"] == 2
    assert m["certified_gap"]["median"] == pytest.approx(((12 / 9 - 1) + (12 / 10 - 1)) / 2)
