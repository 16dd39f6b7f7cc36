"""A training run's folder: its name, its ``args.json`` and its validation log.

Every trainer (BC, DAgger, the hybrid PPO, the SB3 baselines) writes
``runs/<kind>__<seed>__<time>/``; the RL trainers log each validation to ``curve.csv`` and keep
every validated checkpoint in ``snapshots/`` (:class:`ValidationLog`).
"""

from __future__ import annotations

import csv
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["run_dir", "jsonable", "ValidationLog", "read_curve", "CURVE_HEADER", "SNAPSHOTS"]

CURVE_HEADER = "global_step,wall_s,val_success,val_collision,val_return"
SNAPSHOTS = "snapshots"
"""A run's folder of validated checkpoints, ``step-<global step>.pt`` (or ``.zip`` + ``.json``)."""


def run_dir(kind: str, seed: int, parent: str | Path = "runs") -> Path:
    """``runs/<kind>__<seed>__<YYYYmmdd-HHMMSS>``, created; a new run started in the same
    second gets ``-2``, ``-3``... (it must never resume another run's state)."""
    stem = Path(parent) / f"{kind}__{seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    Path(parent).mkdir(parents=True, exist_ok=True)
    path, n = stem, 1
    while True:
        try:
            path.mkdir()
            return path
        except FileExistsError:
            n += 1
            path = stem.with_name(f"{stem.name}-{n}")


def jsonable(x: Any) -> Any:
    """``x`` as plain JSON types (tuples as lists): what a run's ``args.json`` holds."""
    return json.loads(json.dumps(x, default=list))


class ValidationLog:
    """A run's ``curve.csv``, one row per validation, and which validation is the best so far
    (highest success minus collision rate: arrive, and do not collide), read back from the
    file when a run resumes."""

    def __init__(self, run: Path) -> None:
        self.path = Path(run) / "curve.csv"
        if not self.path.exists():
            self.path.write_text(CURVE_HEADER + "\n")
        rows = list(csv.DictReader(self.path.open()))
        self.best = max((float(r["val_success"]) - float(r["val_collision"]) for r in rows),
                        default=-math.inf)

    def record(self, global_step: int, wall_s: float, val: dict[str, float],
               checkpoint: Path | None = None) -> bool:
        """Append one validation (``success``, ``collision``, ``mean_return``) of
        ``checkpoint`` (kept in ``snapshots/`` with its sidecar ``.json``, if any); True if it
        is the best so far (the caller keeps that checkpoint)."""
        if checkpoint is not None:
            import shutil

            checkpoint = Path(checkpoint)
            folder = self.path.parent / SNAPSHOTS
            folder.mkdir(exist_ok=True)
            sources = [checkpoint]
            if checkpoint.suffix == ".zip":  # an SB3 model: its sidecar goes with it
                sources.append(checkpoint.with_suffix(".json"))
            for src in sources:
                shutil.copyfile(src, folder / f"step-{global_step:010d}{src.suffix}")
        with self.path.open("a", newline="") as fh:
            csv.writer(fh).writerow([global_step, f"{wall_s:.1f}", val["success"],
                                     val["collision"], val["mean_return"]])
        score = val["success"] - val["collision"]
        if score > self.best:
            self.best = score
            return True
        return False


def read_curve(run: Path) -> dict[str, np.ndarray]:
    """``global_step``, ``wall_s``, ``val_success``, ``val_collision`` of a run's validations."""
    path = Path(run) / "curve.csv"
    if not path.is_file():
        raise ValueError(f"{run} has no curve.csv (not a hybrid PPO or SB3 run folder)")
    rows = list(csv.DictReader(path.open()))
    keys = ("global_step", "wall_s", "val_success", "val_collision")
    return {k: np.array([float(r[k]) for r in rows]) for k in keys}
