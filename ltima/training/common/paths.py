"""Where the files shipped inside the package lie: the one place that computes their paths."""

from __future__ import annotations

from pathlib import Path

__all__ = ["PACKAGE_DIR", "CHECKPOINTS_DIR", "SUITES_DIR", "HANDMADE_DIR", "EXACT_FILE",
           "HYPERPARAMS_DIR"]

PACKAGE_DIR = Path(__file__).resolve().parents[1]
"""``ltima/training``, installed or in the source tree."""
CHECKPOINTS_DIR = PACKAGE_DIR / "checkpoints"
"""The shipped policies (``dagger.pt``, ``ppo.zip`` ...), each with its ``.md`` card."""
SUITES_DIR = PACKAGE_DIR / "suites"
HANDMADE_DIR = SUITES_DIR / "heldout"
"""The held-out suite's scenario files."""
EXACT_FILE = SUITES_DIR / "exact.json"
"""The exact eq. (16) reference of the suites (:mod:`ltima.training.evaluation.exact`)."""
HYPERPARAMS_DIR = PACKAGE_DIR / "hyperparams"
"""The shipped training recipes, ``{algo}.yml`` keyed by env id (the RL Zoo's layout)."""
