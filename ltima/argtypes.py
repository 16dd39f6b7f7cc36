"""argparse types shared by the commands: numbers that must be positive, seeds."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

__all__ = ["positive", "seed", "number", "fraction", "node_limit"]


def number(kind: type, what: str, low: float | None = None, high: float | None = None,
           low_open: bool = False) -> Callable[[str], int | float]:
    """An argparse type: a finite ``kind`` (int or float) in ``[low, high]`` (``(low, high]``
    with ``low_open``), errors naming ``what`` and what is allowed."""
    def parse(text: str) -> int | float:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{what} must be a{'n integer' if kind is int else ' number'}, got {text!r}"
            ) from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{what} must be finite, got {text!r}")
        below = low is not None and (value <= low if low_open else value < low)
        if below or (high is not None and value > high):
            lo = "" if low is None else f"{'>' if low_open else '>='} {low:g}"
            hi = "" if high is None else f"<= {high:g}"
            raise argparse.ArgumentTypeError(
                f"{what} must be {' and '.join(b for b in (lo, hi) if b)}, got {text!r}")
        return value
    return parse


def positive(kind: type, what: str, high: float | None = None) -> Callable[[str], int | float]:
    """An argparse type: a finite ``kind`` that must be > 0 (>= 1 for an int), at most
    ``high``."""
    if kind is int:
        return number(int, what, 1, high)
    return number(kind, what, 0.0, high, low_open=True)


def fraction(what: str) -> Callable[[str], int | float]:
    """An argparse type: a number in [0, 1]."""
    return number(float, what, 0.0, 1.0)


def seed(text: str) -> int:
    """An argparse type: a seed, an integer >= 0 (what numpy and gymnasium accept)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seed must be an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"--seed must be >= 0, got {text!r}")
    return value


def node_limit(text: str) -> int | None:
    """An argparse type: a work budget, an integer >= 2 (nodes), or ``none`` (no budget)."""
    if text.strip().lower() == "none":
        return None
    return int(number(int, "--node-limit", 2)(text))
