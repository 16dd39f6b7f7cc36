"""The exact reference of the suites: eq. (16)'s proven shortest arrival times, per case.

One file per suite version (:data:`~ltima.training.common.paths.EXACT_FILE`, written by
:mod:`ltima.training.evaluation.exact`). It is loaded or refused: a missing, unreadable or stale
file (another suite version) is an error, never an empty reference.
"""

from __future__ import annotations

from pathlib import Path

from ltima.training.common.paths import EXACT_FILE
from ltima.training.common.suites import SUITE_VERSION
from ltima_gym.files import read_json

__all__ = ["load_exact", "load_bounds", "EXACT_FILE"]


def load_exact(path: str | Path = EXACT_FILE) -> dict[str, float]:
    """Proven-optimal eq. (16) arrival times by case key, from the reference file ``path``."""
    return {k: v["arrival_time"] for k, v in _cases(path).items() if v.get("status") == "optimal"}


def load_bounds(path: str | Path = EXACT_FILE) -> dict[str, float]:
    """Proven lower bounds on the arrival time by case key: the optimum where eq. (16) is
    proven, else the file's ``lower_bound`` where it has one (the certified gap's reference)."""
    out = {}
    for k, v in _cases(path).items():
        if v.get("status") == "optimal":
            out[k] = float(v["arrival_time"])
        elif isinstance(v.get("lower_bound"), (int, float)) and v["lower_bound"] > 0:
            out[k] = float(v["lower_bound"])
    return out


def _cases(path: str | Path) -> dict[str, dict]:
    """The reference file's cases, checked (module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"the exact reference {path} is missing: regenerate it with "
                         f"python -m ltima.training.evaluation.exact")
    data = read_json(path, "exact reference")
    if not isinstance(data, dict) or not isinstance(data.get("cases"), dict):
        raise ValueError(f"the exact reference {path} holds no 'cases' object")
    if data.get("suite_version") != SUITE_VERSION:
        raise ValueError(f"the exact reference {path} is for suite version "
                         f"{data.get('suite_version')!r}, not {SUITE_VERSION!r}: regenerate it "
                         f"with python -m ltima.training.evaluation.exact")
    return data["cases"]
