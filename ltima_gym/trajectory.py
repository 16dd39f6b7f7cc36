"""The record of one flight and its JSON file (``"format": "ltima-trajectory/1"``).

Trajectory file keys (later tools depend on them; :meth:`Trajectory.load` reads them back)::

    format          "ltima-trajectory/1"
    scenario        name of the scenario flown
    world           {"goal": [x, y, z], "goal_radius": m, "safety_margin": m,
                     "street": null or {"width", "center_y", "length", "wall_thickness"} [m],
                     "obstacles": [box], "walls": [box] (the street's walls as drawn)},
                    a box being {"min": [x, y, z], "max": [x, y, z]}
    steps           [{"t": s at the start of the step, "state": [6 floats] at its start,
                      "mode": mode name at its start, "maneuver": null or name,
                      "command": null or [vx, vy, vz] applied, "duration": s,
                      "next_state": [6 floats] at its end,
                      "path": null, or for a maneuver its entry, the J samples of eq. (37)
                              and its exit, [[x, y, z], ...],
                      ...extra (e.g. the expert's "solve_time", "solve_status", "fallback")}]
    final_state     [6 floats], or null before the first step
    arrived, collided        booleans
    arrival_time    s, or null
    min_clearance   smallest distance from the flown path to an obstacle or wall (not enlarged),
                    m, or null in an empty world

Numbers that are not finite (in ``extra``) are written as the strings "inf", "-inf" and "nan"
(JSON has no such numbers) and read back as floats.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ltima_gym.files import read_json
from ltima_gym.world import Box, Street, World

__all__ = ["StepRecord", "Trajectory", "FORMAT"]

FORMAT = "ltima-trajectory/1"
_NON_FINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}
_STEP_KEYS = {"t", "state", "mode", "maneuver", "command", "duration", "next_state", "path"}


def _encode(value: Any) -> Any:
    """``value`` with non-finite floats as strings and numpy scalars and arrays as JSON types."""
    if isinstance(value, dict):
        return {str(k): _encode(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_encode(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    return value


def _decode(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _decode(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_decode(v) for v in value]
    if isinstance(value, str) and value in _NON_FINITE:
        return _NON_FINITE[value]
    return value


def _array(value: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be numbers, got {value!r}") from None
    if arr.ndim != len(shape) or any(n >= 0 and n != m for n, m in zip(shape, arr.shape)):
        raise ValueError(f"{what} must have shape {shape} (-1: any), got {arr.shape}")
    return arr



def _name(value: Any, what: str) -> str:
    """A mode's or a maneuver's name: a non-empty string (a number is not a name)."""
    if not isinstance(value, str) or not value:
        raise ValueError(f"{what} must be a name (a non-empty string), got {value!r}")
    return value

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
            "t": float(self.t),
            "state": [float(v) for v in self.state],
            "mode": self.mode,
            "maneuver": self.maneuver,
            "command": None if self.command is None else [float(v) for v in self.command],
            "duration": float(self.duration),
            "next_state": [float(v) for v in self.next_state],
            "path": None if self.maneuver_path is None
            else [[float(v) for v in p] for p in self.maneuver_path],
        }
        clash = _STEP_KEYS & set(self.extra)
        if clash:
            raise ValueError(f"StepRecord.extra may not use the step keys {sorted(clash)}")
        out.update(_encode(self.extra))
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any], what: str = "step") -> StepRecord:
        missing = _STEP_KEYS - set(data)
        if missing:
            raise ValueError(f"{what}: missing keys {sorted(missing)}")
        return cls(
            t=float(data["t"]),
            state=_array(data["state"], (6,), f"{what}.state"),
            mode=_name(data["mode"], f"{what}.mode"),
            maneuver=None if data["maneuver"] is None else _name(data["maneuver"],
                                                                 f"{what}.maneuver"),
            command=None if data["command"] is None
            else _array(data["command"], (-1,), f"{what}.command"),
            duration=float(data["duration"]),
            next_state=_array(data["next_state"], (6,), f"{what}.next_state"),
            maneuver_path=None if data["path"] is None
            else _array(data["path"], (-1, 3), f"{what}.path"),
            extra=_decode({k: v for k, v in data.items() if k not in _STEP_KEYS}),
        )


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
        w = self.world
        street = None if w.street is None else {
            "width": w.street.width, "center_y": w.street.center_y,
            "length": w.street.length, "wall_thickness": w.street.wall_thickness}
        return {
            "format": FORMAT,
            "scenario": self.scenario,
            "world": {"goal": list(w.goal), "goal_radius": w.goal_radius,
                      "safety_margin": w.safety_margin, "street": street,
                      "obstacles": [b.to_dict() for b in w.obstacles],
                      "walls": [b.to_dict() for b in w.walls]},
            "steps": [s.to_dict() for s in self.steps],
            "final_state": None if self.final_state is None
            else [float(v) for v in self.final_state],
            "arrived": self.arrived,
            "collided": self.collided,
            "arrival_time": self.arrival_time,
            "min_clearance": clearance if math.isfinite(clearance) else None,
        }

    def save(self, path: str | Path) -> None:
        """Write the file format above (valid JSON: no NaN or Infinity)."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n")

    @classmethod
    def from_dict(cls, data: Any, source: str = "trajectory") -> Trajectory:
        """The trajectory of a :meth:`to_dict` (file format above); errors name ``source``."""
        if not isinstance(data, dict):
            raise ValueError(f"{source}: a trajectory must be a JSON object")
        if data.get("format") != FORMAT:
            raise ValueError(f"{source}: format must be {FORMAT!r}, got {data.get('format')!r}")
        try:
            w = data["world"]
            street = None if w["street"] is None else Street(**w["street"])
            world = World(goal=tuple(w["goal"]),
                          obstacles=tuple(Box.from_dict(b) for b in w["obstacles"]),
                          street=street, goal_radius=w["goal_radius"],
                          safety_margin=w["safety_margin"])
            steps = [StepRecord.from_dict(s, f"{source}: steps[{i}]")
                     for i, s in enumerate(data["steps"])]
            final = data["final_state"]
            return cls(scenario=str(data["scenario"]), world=world, steps=steps,
                       final_state=None if final is None
                       else _array(final, (6,), f"{source}: final_state"),
                       arrived=bool(data["arrived"]), collided=bool(data["collided"]),
                       arrival_time=None if data["arrival_time"] is None
                       else float(data["arrival_time"]))
        except KeyError as err:
            raise ValueError(f"{source}: missing key {err}") from None
        except (TypeError, ValueError) as err:
            if str(err).startswith(source):
                raise
            raise ValueError(f"{source}: {err}") from None

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a trajectory file written by :meth:`save`."""
        path = Path(path)
        return cls.from_dict(read_json(path, "trajectory file"), str(path))
