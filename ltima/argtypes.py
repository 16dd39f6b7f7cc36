"""argparse types shared by the commands: numbers that must be positive, seeds."""

from __future__ import annotations

import argparse
from collections.abc import Callable

__all__ = ["positive", "seed"]


def positive(kind: type, what: str) -> Callable[[str], int | float]:
    """An argparse type: a ``kind`` (int or float) that must be > 0, errors naming ``what``."""
    def parse(text: str) -> int | float:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{what} must be a {kind.__name__}, got {text!r}") from None
        if not value > 0:
            raise argparse.ArgumentTypeError(
                f"{what} must be {'>= 1' if kind is int else '> 0'}, got {text!r}")
        return value
    return parse


def seed(text: str) -> int:
    """An argparse type: a seed, an integer >= 0 (what numpy and gymnasium accept)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seed must be an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"--seed must be >= 0, got {text!r}")
    return value
