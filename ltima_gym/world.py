"""The world: a straight street, axis-aligned box obstacles, a goal, a safety margin.

Pure numpy. Obstacles and walls are enlarged by the safety margin (paper section IV.C), and the
vehicle, a point, must stay out of the enlarged sets. Touching an enlarged boundary is allowed
(to within ``CONTACT_TOLERANCE``), so a plan that rides a margin exactly, as the paper's 10 m
street of scenario 6 forces, is not a collision.

Paths are checked continuously: an LTI step is the straight segment between its end points (the
paper's linear interpolation), a maneuver the polyline through its path samples (eq. 37).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Box", "Street", "World", "CONTACT_TOLERANCE", "GeometryCache", "ray_ranges"]

CONTACT_TOLERANCE = 1e-6
"""Depth [m] by which a path may enter an enlarged obstacle and still count as touching it."""


def _vec3(value: Any, what: str) -> tuple[float, float, float]:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be 3 numbers [x, y, z], got {value!r}") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be 3 finite numbers [x, y, z], got {value!r}")
    return float(arr[0]), float(arr[1]), float(arr[2])


@dataclass(frozen=True)
class Box:
    """An axis-aligned box ``min <= p <= max`` [m]."""

    min: tuple[float, float, float]
    max: tuple[float, float, float]

    def __post_init__(self) -> None:
        lo, hi = _vec3(self.min, "Box.min"), _vec3(self.max, "Box.max")
        if not all(a < b for a, b in zip(lo, hi)):
            raise ValueError(f"Box needs min < max on every axis, got min={lo} max={hi}")
        object.__setattr__(self, "min", lo)
        object.__setattr__(self, "max", hi)

    def inflated(self, margin: float) -> Box:
        return Box(tuple(a - margin for a in self.min), tuple(b + margin for b in self.max))

    def to_dict(self) -> dict[str, list[float]]:
        return {"min": list(self.min), "max": list(self.max)}

    @classmethod
    def from_dict(cls, data: Any) -> Box:
        if not isinstance(data, dict) or set(data) != {"min", "max"}:
            raise ValueError(f'a box must be {{"min": [x, y, z], "max": [x, y, z]}}, got {data!r}')
        return cls(data["min"], data["max"])


@dataclass(frozen=True)
class Street:
    """A straight street along x: free where ``|y - center_y| < width / 2``, walls beyond.

    The walls are unbounded along x for collision checks; ``length`` and ``wall_thickness`` only
    size the wall boxes written to files and drawn in figures.
    """

    width: float
    """Distance between the two walls [m]."""
    center_y: float = 0.0
    """y of the street's centre line [m]."""
    length: float = 600.0
    """Length of the exported wall boxes, centred on x = 0 [m]."""
    wall_thickness: float = 10.0
    """Thickness of the exported wall boxes [m]."""

    def __post_init__(self) -> None:
        for f in ("width", "center_y", "length", "wall_thickness"):
            v = getattr(self, f)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"Street.{f} must be a finite number, got {v!r}")
        if self.width <= 0 or self.length <= 0 or self.wall_thickness <= 0:
            raise ValueError("Street width, length and wall_thickness must be > 0 m, got "
                             f"{self.width}, {self.length}, {self.wall_thickness}")

    @property
    def y_min(self) -> float:
        return self.center_y - 0.5 * self.width

    @property
    def y_max(self) -> float:
        return self.center_y + 0.5 * self.width

    def wall_boxes(self) -> tuple[Box, Box]:
        half, th, z = 0.5 * self.length, self.wall_thickness, 100.0
        return (Box((-half, self.y_min - th, -z), (half, self.y_min, z)),
                Box((-half, self.y_max, -z), (half, self.y_max + th, z)))


@dataclass(frozen=True)
class World:
    """Obstacles, an optional street, the goal and the safety margin."""

    goal: tuple[float, float, float]
    """Goal position [m]."""
    obstacles: tuple[Box, ...] = ()
    street: Street | None = None
    goal_radius: float = 5.0
    """Arrival when the path comes within this distance of the goal [m]."""
    safety_margin: float = 5.0
    """Enlargement of every obstacle and wall [m]."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "goal", _vec3(self.goal, "World.goal"))
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        for b in self.obstacles:
            if not isinstance(b, Box):
                raise ValueError(f"World.obstacles must hold Box objects, got {b!r}")
        if not (math.isfinite(self.goal_radius) and self.goal_radius > 0):
            raise ValueError(f"goal_radius must be > 0 m, got {self.goal_radius}")
        if not (math.isfinite(self.safety_margin) and self.safety_margin >= 0):
            raise ValueError(f"safety_margin must be >= 0 m, got {self.safety_margin}")
        if self.street is not None and self.street.width < 2 * self.safety_margin:
            raise ValueError(f"a street of width {self.street.width} m leaves no room between "
                             f"two safety margins of {self.safety_margin} m")
        if self.point_collides(np.asarray(self.goal)):
            raise ValueError(f"the goal {self.goal} lies inside an obstacle, a wall or their "
                             f"{self.safety_margin} m safety margin")

    # -- geometry -----------------------------------------------------------------------------
    @property
    def walls(self) -> tuple[Box, ...]:
        return () if self.street is None else self.street.wall_boxes()

    @property
    def geometry(self) -> GeometryCache:
        """Arrays of the world enlarged by the safety margin (what the planner must avoid)."""
        cache = self.__dict__.get("_geometry")
        if cache is None:
            cache = GeometryCache(self, self.safety_margin)
            object.__setattr__(self, "_geometry", cache)
        return cache

    @property
    def contact_geometry(self) -> GeometryCache:
        """Arrays of the world as built, without the margin (physical contact)."""
        cache = self.__dict__.get("_contact_geometry")
        if cache is None:
            cache = GeometryCache(self, 0.0)
            object.__setattr__(self, "_contact_geometry", cache)
        return cache

    def point_collides(self, p: np.ndarray) -> bool:
        """Whether point ``p`` lies inside an enlarged obstacle or beyond an enlarged wall."""
        p = np.asarray(p, dtype=float)
        return bool(self.geometry.segments_collide(p[None], p[None]).any())

    def path_collides(self, points: np.ndarray) -> bool:
        """Whether the polyline through ``points`` (shape ``(n, 3)``) enters an enlarged obstacle."""
        pts = np.asarray(points, dtype=float)
        return bool(self.geometry.segments_collide(pts[:-1], pts[1:]).any())

    def clearance(self, p: np.ndarray) -> float:
        """Euclidean distance from ``p`` to the nearest obstacle or wall, not enlarged [m].

        Negative inside an obstacle (minus the depth); ``inf`` in an empty world.
        """
        return float(self.geometry.point_clearance(np.asarray(p, dtype=float)))

    def path_clearance(self, points: np.ndarray) -> float:
        """Smallest clearance [m] along the polyline through ``points`` (exact up to 1e-9 m)."""
        pts = np.asarray(points, dtype=float)
        if len(pts) == 1:
            return self.clearance(pts[0])
        return float(self.geometry.segment_clearance(pts[:-1], pts[1:]).min())

    def to_dict(self) -> dict[str, Any]:
        """The trajectory-file view: walls and obstacles as boxes."""
        return {
            "walls": [b.to_dict() for b in self.walls],
            "obstacles": [b.to_dict() for b in self.obstacles],
            "goal": list(self.goal),
            "goal_radius": self.goal_radius,
            "safety_margin": self.safety_margin,
        }


class GeometryCache:
    """Arrays of the world enlarged by ``margin``, built once, for the hot collision checks."""

    def __init__(self, world: World, margin: float) -> None:
        m, tol = margin, CONTACT_TOLERANCE
        raw_lo = np.array([b.min for b in world.obstacles], dtype=float).reshape(-1, 3)
        raw_hi = np.array([b.max for b in world.obstacles], dtype=float).reshape(-1, 3)
        self.raw_lo, self.raw_hi = raw_lo, raw_hi
        self.lo, self.hi = raw_lo - m, raw_hi + m
        self.lo_in, self.hi_in = self.lo + tol, self.hi - tol
        if world.street is None:
            self.band = (-math.inf, math.inf)
            self.raw_band = (-math.inf, math.inf)
        else:
            self.raw_band = (world.street.y_min, world.street.y_max)
            self.band = (world.street.y_min + m, world.street.y_max - m)
        self.band_in = (self.band[0] - tol, self.band[1] + tol)
        self.n = len(raw_lo)

    def segments_collide(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """Per segment ``p0[s] -> p1[s]``: does it enter an enlarged obstacle or wall?"""
        y_lo, y_hi = self.band_in
        hit = ((p0[:, 1] < y_lo) | (p0[:, 1] > y_hi) | (p1[:, 1] < y_lo) | (p1[:, 1] > y_hi))
        if self.n:
            hit |= _slab_hits(p0, p1 - p0, self.lo_in, self.hi_in, 1.0).any(axis=1)
        return hit

    def point_clearance(self, p: np.ndarray) -> float:
        best = min(p[1] - self.raw_band[0], self.raw_band[1] - p[1])
        if self.n:
            out = np.maximum(np.maximum(self.raw_lo - p, p - self.raw_hi), 0.0)
            dist = np.sqrt((out * out).sum(axis=1))
            inside = dist == 0.0
            if inside.any():
                depth = np.minimum(p - self.raw_lo, self.raw_hi - p).min(axis=1)
                dist = np.where(inside, -depth, dist)
            best = min(best, float(dist.min()))
        return best

    def segment_clearance(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """Smallest clearance along each segment: golden-section search on a convex function."""
        # The distance to a convex set is convex along a segment, so golden section is exact.
        walls = np.minimum(np.minimum(p0[:, 1], p1[:, 1]) - self.raw_band[0],
                           self.raw_band[1] - np.maximum(p0[:, 1], p1[:, 1]))
        if not self.n:
            return walls
        d = p1 - p0

        def dist(s: np.ndarray) -> np.ndarray:  # s: (S, n) -> (S, n) distance to raw boxes
            p = p0[:, None, :] + s[..., None] * d[:, None, :]
            out = np.maximum(np.maximum(self.raw_lo - p, p - self.raw_hi), 0.0)
            return np.sqrt((out * out).sum(axis=-1))

        a = np.zeros((len(p0), self.n))
        b = np.ones_like(a)
        g = (math.sqrt(5) - 1) / 2
        for _ in range(60):
            c, e = b - g * (b - a), a + g * (b - a)
            left = dist(c) < dist(e)
            b = np.where(left, e, b)
            a = np.where(left, a, c)
        boxes = np.minimum(np.minimum(dist(a), dist(np.zeros_like(a))), dist(np.ones_like(a)))
        inside = _slab_hits(p0, d, self.raw_lo, self.raw_hi, 1.0)
        boxes = np.where(inside, np.minimum(boxes, 0.0), boxes)
        return np.minimum(walls, boxes.min(axis=1))


def _slab_hits(
    origin: np.ndarray, direction: np.ndarray, lo: np.ndarray, hi: np.ndarray, t_max: float
) -> np.ndarray:
    """``(S, n)``: does ``origin[s] + t direction[s]``, ``0 <= t <= t_max``, enter open box n?"""
    enter, leave = _slab_interval(origin, direction, lo, hi)
    return (enter < leave) & (enter < t_max) & (leave > 0.0)


def _slab_interval(
    origin: np.ndarray, direction: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Parameter interval ``(enter, leave)``, each ``(S, n)``, of each line inside each open box."""
    o = origin[:, None, :]
    d = direction[:, None, :]
    flat = d == 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1 = (lo - o) * inv
        t2 = (hi - o) * inv
    inside = (o > lo) & (o < hi)
    t_lo = np.where(flat, np.where(inside, -math.inf, math.inf), np.minimum(t1, t2))
    t_hi = np.where(flat, np.where(inside, math.inf, -math.inf), np.maximum(t1, t2))
    return t_lo.max(axis=-1), t_hi.min(axis=-1)


def ray_ranges(
    cache: GeometryCache, p: np.ndarray, directions: np.ndarray, max_range: float
) -> np.ndarray:
    """Distance [m] along each unit ``direction`` (``(K, 3)``) from ``p`` to the enlarged world.

    0 where ``p`` is already inside an enlarged obstacle; capped at ``max_range``.
    """
    ranges = np.full(len(directions), float(max_range))
    dy = directions[:, 1]
    y_lo, y_hi = cache.band
    with np.errstate(divide="ignore", invalid="ignore"):
        to_wall = np.where(dy > 0, (y_hi - p[1]) / dy, np.where(dy < 0, (y_lo - p[1]) / dy, np.inf))
    ranges = np.minimum(ranges, np.maximum(to_wall, 0.0))
    if cache.n:
        enter, leave = _slab_interval(p[None], directions, cache.lo, cache.hi)
        hit = (enter < leave) & (leave > 0.0)
        dist = np.where(hit, np.maximum(enter, 0.0), np.inf).min(axis=1)
        ranges = np.minimum(ranges, dist)
    return ranges
