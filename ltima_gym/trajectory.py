"""The record of one flight and its JSON export.

Trajectory file keys (later tools depend on them)::

    scenario        name of the scenario flown
    world           {"walls": [box], "obstacles": [box], "goal": [x, y, z], "goal_radius": m,
                     "safety_margin": m}, a box being {"min": [x, y, z], "max": [x, y, z]}
    steps           [{"t": s at the start of the step, "state": [6 floats] at its start,
                      "mode": mode name at its start, "maneuver": null or name,
                      "command": null or [vx, vy, vz] applied, "duration": s, ...extra}]
    final_state     [6 floats]
    arrived, collided        booleans
    arrival_time    s, or null
    min_clearance   smallest distance from the flown path to an obstacle or wall (not enlarged), m
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ltima_gym.world import World

__all__ = ["StepRecord", "Trajectory"]


@dataclass
class StepRecord:
    """One step of the automaton, as flown."""

    t: float
    state: np.ndarray
    mode: str
    maneuver: str | None
    command: np.ndarray | None
    duration: float
    next_state: np.ndarray
    maneuver_path: np.ndarray | None = None
    """Entry, the J samples of eq. (37) and exit, for a maneuver step."""
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def path(self) -> np.ndarray:
        """Positions along the step: its two end points, or the maneuver's sampled path."""
        if self.maneuver_path is not None:
            return self.maneuver_path
        return np.vstack([self.state[:3], self.next_state[:3]])

    def to_dict(self) -> dict[str, Any]:
        out = {
            "t": self.t,
            "state": [float(v) for v in self.state],
            "mode": self.mode,
            "maneuver": self.maneuver,
            "command": None if self.command is None else [float(v) for v in self.command],
            "duration": self.duration,
        }
        out.update(self.extra)
        return out


@dataclass
class Trajectory:
    """Steps flown in one episode, with the outcome."""

    scenario: str
    world: World
    steps: list[StepRecord] = field(default_factory=list)
    final_state: np.ndarray | None = None
    arrived: bool = False
    collided: bool = False
    arrival_time: float | None = None

    @property
    def duration(self) -> float:
        return sum(s.duration for s in self.steps)

    def path(self) -> np.ndarray:
        """``(n, 3)``: the flown path as one polyline (maneuvers along their samples)."""
        if not self.steps:
            return np.empty((0, 3)) if self.final_state is None else self.final_state[None, :3]
        return np.vstack([self.steps[0].path[:1]] + [s.path[1:] for s in self.steps])

    def min_clearance(self) -> float:
        """Smallest distance from the flown path to the (not enlarged) obstacles and walls [m]."""
        pts = self.path()
        return math.inf if len(pts) == 0 else self.world.path_clearance(pts)

    def to_dict(self) -> dict[str, Any]:
        clearance = self.min_clearance()
        return {
            "scenario": self.scenario,
            "world": self.world.to_dict(),
            "steps": [s.to_dict() for s in self.steps],
            "final_state": None if self.final_state is None
            else [float(v) for v in self.final_state],
            "arrived": self.arrived,
            "collided": self.collided,
            "arrival_time": self.arrival_time,
            "min_clearance": clearance if math.isfinite(clearance) else None,
        }

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1) + "\n")
