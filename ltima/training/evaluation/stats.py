"""The statistics of a suite's scores: rates with Wilson intervals, bootstrap intervals over
cases, arrival-time regret."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["bootstrap_interval", "wilson_interval", "rate", "regret"]


def bootstrap_interval(values: Sequence[Any] | np.ndarray,
                       statistic: Callable[[np.ndarray], Any] = np.mean, n: int = 2000,
                       seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap 95 % interval of ``statistic`` over ``values`` (resampling cases;
    resamples where ``statistic`` is NaN are left out)."""
    v = np.asarray(values)
    if len(v) == 0:
        return (math.nan, math.nan)
    rng = np.random.default_rng(seed)
    stats = np.array([statistic(v[rng.integers(0, len(v), len(v))]) for _ in range(n)])
    return float(np.nanpercentile(stats, 2.5)), float(np.nanpercentile(stats, 97.5))

def wilson_interval(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson's score interval (95 % at the default ``z``) of a rate of ``k`` in ``n`` trials
    (Wilson 1927; Brown, Cai and DasGupta 2001 recommend it for small ``n`` and for rates near 0
    or 1, where the bootstrap and the normal approximation give an interval of width 0)."""
    if not (0 <= k <= n):
        raise ValueError(f"a rate needs 0 <= k <= n, got k = {k}, n = {n}")
    if n == 0:
        return (math.nan, math.nan)
    p, z2 = k / n, z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return (max(0.0, centre - half), min(1.0, centre + half))

def rate(flags: Iterable[bool]) -> dict[str, Any]:
    """A rate of true ``flags`` with its Wilson 95 % interval: ``{"value", "ci95"}``."""
    f = np.asarray(list(flags), dtype=bool)
    lo, hi = wilson_interval(int(f.sum()), len(f))
    return {"value": float(f.mean()) if len(f) else math.nan, "ci95": [lo, hi]}

def regret(times: Mapping[str, float | None], reference: Mapping[str, float | None]
           ) -> dict[str, Any]:
    """Arrival-time regret ``t / t_ref - 1`` over the cases both arrived in: ``{"n", "median",
    "p95"}``."""
    r = [t / ref - 1.0 for k, t in times.items()
         if t is not None and (ref := reference.get(k)) is not None and ref > 0]
    if not r:
        return {"n": 0, "median": math.nan, "p95": math.nan}
    return {"n": len(r), "median": float(np.median(r)), "p95": float(np.percentile(r, 95))}
