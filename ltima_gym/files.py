"""Reading the files a user hands us (scenarios, trajectories, manifests, references, recipes):
one place that turns a missing, unreadable, non-UTF-8 or malformed file into a ``ValueError``
naming the file."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

__all__ = ["read_text", "read_json"]


def read_text(path: str | Path, what: str = "file") -> str:
    """The UTF-8 text of ``path`` (``what`` names it in the error: "trajectory file" ...)."""
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise ValueError(f"{path}: not UTF-8 text ({err.reason} at byte {err.start})") from None
    except OSError as err:
        raise ValueError(f"cannot read {what} {str(path)!r} ({err.strerror})") from None


def read_json(path: str | Path, what: str = "file") -> Any:
    """The JSON document in ``path``, or a ``ValueError`` naming the file and the problem."""
    try:
        return json.loads(read_text(path, what))
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from None
