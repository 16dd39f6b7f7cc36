"""Scenarios: a world plus a start state. Paper presets, a seeded generator, JSON files.

Scenario file format (``"format": "ltima-scenario/1"``), every length in metres::

    {
      "format": "ltima-scenario/1",
      "name": "my-street",
      "description": "free text (optional)",
      "start": {"position": [0, 0, 0], "velocity": [12, 0, 0]},
      "goal": [-100, 0, 0],
      "goal_radius": 5.0,           # optional, default 5
      "safety_margin": 5.0,         # optional, default 5
      "street": {"width": 40, "center_y": 0,    # optional; null or absent for open space;
                 "length": 600, "wall_thickness": 10},  # optional: the drawn wall boxes
      "obstacles": [{"min": [-45, -5, -100], "max": [-35, 5, 100]}]
    }

Bounds: every coordinate (start, goal, box corners, the walls' outer edges) within
``MAX_COORDINATE`` = 100 km of the origin on each axis; start speed components within
``MAX_SPEED`` = 1000 m/s; goal radius in (0, 1000] m, safety margin in [0, 1000] m; at most
``MAX_OBSTACLES`` = 100,000 obstacles (the MILP expert plans among at most 1,000).
Unknown keys, missing keys, wrong types, values out of bounds, a start or goal inside an
(enlarged) obstacle are errors that name the offending entry.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ltima_gym.files import read_json
from ltima_gym.world import MAX_COORDINATE, MAX_OBSTACLES, Box, Street, World

MAX_SPEED = 1e3
"""Bound on each start velocity component [m/s] (the vehicle's own limits are checked by the
environment)."""

__all__ = [
    "Scenario",
    "MAX_SPEED",
    "PAPER_SCENARIOS",
    "paper_scenario",
    "random_street",
    "load_scenario",
    "save_scenario",
    "scenario_from_dict",
    "FORMAT",
]

FORMAT = "ltima-scenario/1"
OBSTACLE_HEIGHT = 100.0
"""Obstacles span z in [-100, 100] m: buildings taller than any altitude flown."""


@dataclass(frozen=True)
class Scenario:
    """A named world and the state the vehicle starts in."""

    name: str
    world: World
    start_state: np.ndarray = field(repr=False)
    """``[x, y, z, vx, vy, vz]`` at t = 0."""
    description: str = ""

    def __post_init__(self) -> None:
        state = np.asarray(self.start_state, dtype=float).reshape(-1)
        if state.shape != (6,) or not np.all(np.isfinite(state)):
            raise ValueError(f"scenario {self.name!r}: start state must be 6 finite numbers "
                             f"[x, y, z, vx, vy, vz], got {self.start_state!r}")
        if np.abs(state[:3]).max() > MAX_COORDINATE:
            raise ValueError(f"scenario {self.name!r}: the start position must lie within "
                             f"{MAX_COORDINATE:g} m of the origin on every axis, got "
                             f"{state[:3].tolist()}")
        if np.abs(state[3:]).max() > MAX_SPEED:
            raise ValueError(f"scenario {self.name!r}: start velocity components must be within "
                             f"{MAX_SPEED:g} m/s, got {state[3:].tolist()}")
        state.setflags(write=False)
        object.__setattr__(self, "start_state", state)
        if self.world.point_collides(state[:3]):
            raise ValueError(f"scenario {self.name!r}: the start {state[:3].tolist()} lies inside "
                             f"an obstacle, a wall or their {self.world.safety_margin} m margin")

    def to_dict(self) -> dict[str, Any]:
        w = self.world
        return {
            "format": FORMAT,
            "name": self.name,
            "description": self.description,
            "start": {"position": self.start_state[:3].tolist(),
                      "velocity": self.start_state[3:].tolist()},
            "goal": list(w.goal),
            "goal_radius": w.goal_radius,
            "safety_margin": w.safety_margin,
            "street": None if w.street is None else {
                "width": w.street.width, "center_y": w.street.center_y,
                "length": w.street.length, "wall_thickness": w.street.wall_thickness},
            "obstacles": [b.to_dict() for b in w.obstacles],
        }


_KEYS = {"format", "name", "description", "start", "goal", "goal_radius", "safety_margin",
         "street", "obstacles"}


def _number(value: Any, what: str) -> float:
    """A JSON number (not a string, not a boolean), as float."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{what} must be a number, got {value!r}")
    return float(value)


def _numbers(value: Any, what: str) -> list[float]:
    if not isinstance(value, list) or len(value) != 3:
        raise ValueError(f"{what} must be a list of 3 numbers [x, y, z], got {value!r}")
    return [_number(v, what) for v in value]


def scenario_from_dict(data: Any, source: str = "scenario") -> Scenario:
    """Build a :class:`Scenario` from the file format above, with errors that name the entry."""
    if not isinstance(data, dict):
        raise ValueError(f"{source}: a scenario must be a JSON object, got {type(data).__name__}")
    unknown = set(data) - _KEYS
    if unknown:
        raise ValueError(f"{source}: unknown keys {sorted(unknown)}; allowed: {sorted(_KEYS)}")
    if data.get("format", FORMAT) != FORMAT:
        raise ValueError(f"{source}: format must be {FORMAT!r}, got {data.get('format')!r}")
    for key in ("name", "start", "goal"):
        if key not in data:
            raise ValueError(f"{source}: missing required key {key!r}")
    start = data["start"]
    if not isinstance(start, dict) or set(start) != {"position", "velocity"}:
        raise ValueError(f'{source}: "start" must be {{"position": [x, y, z], '
                         f'"velocity": [vx, vy, vz]}}, got {start!r}')
    try:
        street = data.get("street")
        if street is not None:
            keys = {"width", "center_y", "length", "wall_thickness"}
            if not isinstance(street, dict) or not set(street) <= keys:
                raise ValueError(f'"street" must be {{"width": w, "center_y": y}} (optionally '
                                 f'"length", "wall_thickness"), got {street!r}')
            if "width" not in street:
                raise ValueError('"street" needs its "width" [m] (or "street": null for open '
                                 'space)')
            street = Street(**{k: _number(v, f'"street.{k}"') for k, v in street.items()})
        obstacles = data.get("obstacles", [])
        if not isinstance(obstacles, list):
            raise ValueError(f'"obstacles" must be a list of boxes, got {obstacles!r}')
        if len(obstacles) > MAX_OBSTACLES:
            raise ValueError(f'"obstacles" holds {len(obstacles)} boxes; at most {MAX_OBSTACLES}')
        boxes = []
        for i, b in enumerate(obstacles):
            if isinstance(b, dict):
                for k in ("min", "max"):
                    if k in b:
                        _numbers(b[k], f'"obstacles[{i}].{k}"')
            try:
                boxes.append(Box.from_dict(b))
            except ValueError as err:
                raise ValueError(f'"obstacles[{i}]": {err}') from None
        for key in ("name", "description"):
            if key in data and not isinstance(data[key], str):
                raise ValueError(f'"{key}" must be a string, got {data[key]!r}')
        gx, gy, gz = _numbers(data["goal"], '"goal"')
        world = World(goal=(gx, gy, gz), obstacles=tuple(boxes), street=street,
                      goal_radius=_number(data.get("goal_radius", 5.0), '"goal_radius"'),
                      safety_margin=_number(data.get("safety_margin", 5.0), '"safety_margin"'))
        state = np.array(_numbers(start["position"], '"start.position"')
                         + _numbers(start["velocity"], '"start.velocity"'))
        return Scenario(str(data["name"]), world, state, str(data.get("description", "")))
    except KeyError as err:
        raise ValueError(f"{source}: the required key {err} is missing") from None
    except (ValueError, TypeError) as err:
        raise ValueError(f"{source}: {err}") from None


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario file (format above)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no scenario file {str(path)!r}; the presets are "
                         f"{', '.join(PAPER_SCENARIOS)} and the generated 'random', 'hard', "
                         f"'mixed'")
    return scenario_from_dict(read_json(path, "scenario file"), source=str(path))


def save_scenario(scenario: Scenario, path: str | Path) -> None:
    Path(path).write_text(json.dumps(scenario.to_dict(), indent=2) + "\n")


# -- the paper's six scenarios (section V.B) -------------------------------------------------
# The paper gives no coordinates for the street or the obstacle. Ours: a 40 m street for
# scenarios 1-4 (free band +-15 m once the 5 m margins are taken off); for scenarios 3-4 a
# 10 m x 6 m building at x in [0, 10], y in [-12, -6], in the lane where the split-S of
# scenario 1 comes out heading west, so that flying straight out of it faces the enlarged
# building at 18 m/s with no room to turn; 20 m and 10 m streets for scenarios 5 and 6.
_PAPER_OBSTACLE = Box((0.0, -12.0, -OBSTACLE_HEIGHT), (10.0, -6.0, OBSTACLE_HEIGHT))
_PAPER = {
    "paper1": (12.0, 40.0, (), "12 m/s, 40 m street: speed up to 15 m/s and split-S, ~12 s"),
    "paper2": (6.0, 40.0, (), "6 m/s, 40 m street: slow into hover and U-turn, ~10 s"),
    "paper3": (12.0, 40.0, (_PAPER_OBSTACLE,),
               "12 m/s, obstacle: heading change, then split-S, then around the obstacle"),
    "paper4": (6.0, 40.0, (_PAPER_OBSTACLE,), "6 m/s, obstacle: a wider U-turn"),
    "paper5": (12.0, 20.0, (), "12 m/s, 20 m street: turn north-east, then split-S"),
    "paper6": (12.0, 10.0, (), "12 m/s, 10 m street: slow down and turn on the spot"),
}
PAPER_SCENARIOS: tuple[str, ...] = tuple(_PAPER)


def paper_scenario(name: str) -> Scenario:
    """One of the paper's scenarios ``paper1`` ... ``paper6``: start at the origin flying east,
    reverse toward (-100, 0) as fast as possible."""
    if name not in _PAPER:
        raise ValueError(f"unknown paper scenario {name!r}; choose one of {list(_PAPER)}")
    speed, width, obstacles, text = _PAPER[name]
    world = World(goal=(-100.0, 0.0, 0.0), obstacles=obstacles, street=Street(width=width),
                  goal_radius=5.0, safety_margin=5.0)
    return Scenario(name, world, np.array([0.0, 0.0, 0.0, speed, 0.0, 0.0]), text)


# -- procedural streets ----------------------------------------------------------------------
def random_street(
    rng: np.random.Generator,
    n_obstacles: int | tuple[int, int] = (0, 4),
    width: tuple[float, float] = (24.0, 60.0),
    goal_distance: tuple[float, float] = (60.0, 160.0),
    start_speed: tuple[float, float] = (0.0, 15.0),
    safety_margin: float = 5.0,
    goal_radius: float = 5.0,
    min_gap: float = 6.0,
    max_tries: int = 1000,
) -> Scenario:
    """A random straight street with box obstacles, a start and a goal, drawn from ``rng``.

    The start is at the origin flying along +-x; the goal lies ahead or behind within
    ``goal_distance``. At every x the enlarged obstacles leave a free gap of at least
    ``min_gap`` m across the street, so it is never blocked, and they keep clear of the start
    (by more than its stopping distance) and of the goal.
    """
    lo_n, hi_n = (n_obstacles, n_obstacles) if isinstance(n_obstacles, int) else n_obstacles
    if not (0 <= lo_n <= hi_n):
        raise ValueError(f"n_obstacles must be an int >= 0 or a range (lo, hi), got {n_obstacles}")
    def uniform(lo: float, hi: float) -> float:  # rng.uniform's draw, without its overhead
        return lo + (hi - lo) * rng.random()

    w = uniform(*width)
    if w < 2 * safety_margin + min_gap:
        raise ValueError(f"width {w:.1f} m cannot hold a {min_gap} m gap between two "
                         f"{safety_margin} m margins")
    half_free = 0.5 * w - safety_margin
    direction = 1.0 if rng.random() < 0.5 else -1.0
    speed = uniform(*start_speed)
    start = np.array([0.0, uniform(-0.5, 0.5) * half_free, 0.0, speed * direction, 0.0, 0.0])
    goal_x = uniform(*goal_distance) * (1.0 if rng.random() < 0.5 else -1.0)
    goal = (goal_x, uniform(-0.8, 0.8) * half_free, 0.0)
    street = Street(width=w)
    keep_clear = ((0.0, float(start[1])), goal)
    # keep clear of the goal, and of the start by more than its stopping distance
    clears = (safety_margin + 8.0 + 0.5 * speed * speed / 3.0 + 2.0 * speed, safety_margin + 8.0)
    count = int(rng.integers(lo_n, hi_n + 1))
    obstacles: list[Box] = []
    span = max(abs(goal_x), 40.0) + 40.0
    y_min, y_max = street.y_min, street.y_max
    for _ in range(max_tries):
        if len(obstacles) == count:
            break
        sx, sy = uniform(3.0, 12.0), uniform(3.0, 12.0)
        cx, cy = uniform(-span, span), uniform(y_min, y_max)
        lo = (cx - sx / 2, cy - sy / 2, -OBSTACLE_HEIGHT)
        hi = (cx + sx / 2, cy + sy / 2, OBSTACLE_HEIGHT)
        if any(lo[0] - c < p[0] < hi[0] + c and lo[1] - c < p[1] < hi[1] + c
               for p, c in zip(keep_clear, clears)):
            continue
        candidate = Box(lo, hi)
        if not leaves_passage(obstacles + [candidate], street, safety_margin, min_gap):
            continue
        obstacles.append(candidate)
    if len(obstacles) < count:
        raise RuntimeError(f"could not place {count} obstacles in {max_tries} tries")
    world = World(goal=goal, obstacles=tuple(obstacles), street=street,
                  goal_radius=goal_radius, safety_margin=safety_margin)
    return Scenario("random-street", world, start,
                    f"random street {w:.0f} m wide, {count} obstacles")



def leaves_passage(obstacles: list[Box], street: Street, margin: float, min_gap: float) -> bool:
    """Whether, at every x where enlarged obstacles stand, a free interval of the street's band
    at least ``min_gap`` wide remains beside them."""
    band = (street.y_min + margin, street.y_max - margin)
    edges = sorted({b.min[0] - margin for b in obstacles} | {b.max[0] + margin for b in obstacles})
    for x0, x1 in zip(edges, edges[1:]):
        x = 0.5 * (x0 + x1)
        blocked = sorted((b.min[1] - margin, b.max[1] + margin) for b in obstacles
                         if b.min[0] - margin < x < b.max[0] + margin)
        best, cursor = 0.0, band[0]
        for y0, y1 in blocked:
            best = max(best, y0 - cursor)
            cursor = max(cursor, y1)
        best = max(best, band[1] - cursor)
        if blocked and best < min_gap:
            return False
    return True
