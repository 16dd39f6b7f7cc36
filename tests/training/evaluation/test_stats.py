"""Wilson score intervals against their closed forms, their definition and scipy."""

import pytest


def test_rates_carry_wilson_intervals_that_do_not_collapse_at_0_and_1():
    from ltima.training.evaluation.stats import wilson_interval

    z2 = 1.959963984540054 ** 2
    lo, hi = wilson_interval(0, 257)  # none in 257: the upper end is z^2 / (n + z^2) by hand
    assert lo == 0.0 and hi == pytest.approx(z2 / (257 + z2), rel=1e-12)
    lo, hi = wilson_interval(257, 257)
    assert hi == 1.0 and lo == pytest.approx(257 / (257 + z2), rel=1e-12)
    # Wilson's interval is the set of rates q with |p - q| <= z sqrt(q (1 - q) / n): both ends
    # solve it with equality, and they lie either side of p
    for k, n in ((1, 7), (3, 10), (229, 257)):
        p = k / n
        for q in wilson_interval(k, n):
            assert (p - q) ** 2 == pytest.approx(z2 * q * (1 - q) / n, rel=1e-9)
        assert wilson_interval(k, n)[0] < p < wilson_interval(k, n)[1]
    with pytest.raises(ValueError, match="0 <= k <= n"):
        wilson_interval(3, 2)


def test_wilson_intervals_equal_scipys():
    """Against an independent implementation (scipy, in the dev extra)."""
    import scipy.stats as scipy_stats

    from ltima.training.evaluation.stats import wilson_interval
    for k, n in ((0, 10), (3, 10), (229, 257), (257, 257)):
        ref = scipy_stats.binomtest(k, n).proportion_ci(method="wilson")
        assert wilson_interval(k, n) == pytest.approx((ref.low, ref.high), abs=1e-12)
