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

__all__ = [
    "Box",
    "Street",
    "World",
    "CONTACT_TOLERANCE",
    "GeometryCache",
    "inverse_directions",
    "segment_meets",
    "ray_ranges",
    "ranges_from_cast",
]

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
        # Axis-major copies for the hot loops, (3, 1, n); z = 0 facts for planar flight.
        self._lo_t = np.ascontiguousarray(self.lo_in.T[:, None, :])
        self._hi_t = np.ascontiguousarray(self.hi_in.T[:, None, :])
        self._raw_lo_t = np.ascontiguousarray(raw_lo.T)
        self._raw_hi_t = np.ascontiguousarray(raw_hi.T)
        self._z0_block = np.where((self.lo_in[:, 2] < 0.0) & (self.hi_in[:, 2] > 0.0),
                                  -math.inf, math.inf)
        z_out = np.maximum(np.maximum(raw_lo[:, 2], -raw_hi[:, 2]), 0.0)
        self._z0_dist2 = z_out * z_out

    def cast(
        self, origins: np.ndarray, inv_directions: np.ndarray, planar: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """Slab test of lines against the enlarged boxes: ``(enter, leave)``, each ``(R, n)``.

        Line ``r`` is ``origins[r] + t / inv_directions[r]``; it is inside box ``k`` for
        ``enter < t < leave``. Build ``inv_directions`` with :func:`inverse_directions`.
        ``planar=True`` promises every line lies in the plane z = 0 and skips the z slabs.
        """
        k = 2 if planar else 3
        o = origins.T[:k, :, None]
        inv = inv_directions.T[:k, :, None]
        t1 = (self._lo_t[:k] - o) * inv
        t2 = (self._hi_t[:k] - o) * inv
        near, far = np.minimum(t1, t2), np.maximum(t1, t2)
        enter, leave = np.maximum(near[0], near[1]), np.minimum(far[0], far[1])
        if planar:
            np.maximum(enter, self._z0_block, out=enter)
        else:
            np.maximum(enter, near[2], out=enter)
            np.minimum(leave, far[2], out=leave)
        return enter, leave

    def segments_collide(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """Per segment ``p0[s] -> p1[s]``: does it enter an enlarged obstacle or wall?"""
        y_lo, y_hi = self.band_in
        hit = ((p0[:, 1] < y_lo) | (p0[:, 1] > y_hi) | (p1[:, 1] < y_lo) | (p1[:, 1] > y_hi))
        if self.n:
            enter, leave = self.cast(p0, inverse_directions(p1 - p0))
            hit |= segment_meets(enter, leave).any(axis=1)
        return hit

    def point_clearance(self, p: np.ndarray, planar: bool = False) -> float:
        """Distance from ``p`` to the nearest box or wall; minus the depth inside a box.

        ``planar=True`` promises ``p[2] == 0``.
        """
        py = float(p[1])
        best = min(py - self.raw_band[0], self.raw_band[1] - py)
        if self.n:
            k = 2 if planar else 3
            q = p[:k, None]
            out = np.maximum(np.maximum(self._raw_lo_t[:k] - q, q - self._raw_hi_t[:k]), 0.0)
            d2 = (out * out).sum(axis=0)
            if planar:
                d2 += self._z0_dist2
            nearest = float(d2.min())
            if nearest == 0.0:
                depth = np.minimum(p - self.raw_lo, self.raw_hi - p).min(axis=1)
                return min(best, -float(depth[d2 == 0.0].max()))
            best = min(best, math.sqrt(nearest))
        return best

    def segment_clearance(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """Smallest signed clearance along each segment (negative: depth inside a box)."""
        walls = np.minimum(np.minimum(p0[:, 1], p1[:, 1]) - self.raw_band[0],
                           self.raw_band[1] - np.maximum(p0[:, 1], p1[:, 1]))
        if not self.n:
            return walls
        d = p1 - p0

        def dist(s: np.ndarray) -> np.ndarray:  # (S, n) signed distance to the raw boxes
            p = p0[:, None, :] + s[..., None] * d[:, None, :]
            q = np.maximum(self.raw_lo - p, p - self.raw_hi)
            out = np.maximum(q, 0.0)
            return np.sqrt((out * out).sum(axis=-1)) + np.minimum(q.max(axis=-1), 0.0)

        # The signed distance to a convex set is convex, so golden section finds its minimum.
        a = np.zeros((len(p0), self.n))
        b = np.ones_like(a)
        g = (math.sqrt(5) - 1) / 2
        for _ in range(60):
            c, e = b - g * (b - a), a + g * (b - a)
            left = dist(c) < dist(e)
            b = np.where(left, e, b)
            a = np.where(left, a, c)
        boxes = np.minimum(np.minimum(dist(a), dist(np.zeros_like(a))), dist(np.ones_like(a)))
        return np.minimum(walls, boxes.min(axis=1))


_TINY = 1e-200


def segment_meets(enter: np.ndarray, leave: np.ndarray) -> np.ndarray:
    """From a :meth:`GeometryCache.cast` of segments (``t`` in ``[0, 1]``): does the segment
    enter the open box, i.e. ``max(enter, 0) < min(leave, 1)``?"""
    return np.maximum(enter, 0.0) < np.minimum(leave, 1.0)


def inverse_directions(directions: np.ndarray) -> np.ndarray:
    """``1 / d`` with zero components replaced by ``1 / 1e-200``, for :meth:`GeometryCache.cast`.

    A line parallel to a slab then gets ``+-inf``-like parameters: inside the slab when its
    origin is strictly between the faces, empty otherwise, with no special case.
    """
    return 1.0 / np.where(directions == 0.0, _TINY, directions)


def ray_ranges(
    cache: GeometryCache, p: np.ndarray, inv_directions: np.ndarray, max_range: float,
    planar: bool = False,
) -> np.ndarray:
    """Distance [m] from ``p`` along each ray to the enlarged world, capped at ``max_range``.

    ``inv_directions`` is :func:`inverse_directions` of ``(K, 3)`` unit horizontal directions.
    0 where ``p`` is already inside an enlarged obstacle.
    """
    enter, leave = cache.cast(np.broadcast_to(p, inv_directions.shape), inv_directions, planar)
    return ranges_from_cast(cache, p, inv_directions, enter, leave, max_range)


def ranges_from_cast(
    cache: GeometryCache, p: np.ndarray, inv_directions: np.ndarray, enter: np.ndarray,
    leave: np.ndarray, max_range: float,
) -> np.ndarray:
    """Ray ranges from a :meth:`GeometryCache.cast` already done (rows = rays from ``p``)."""
    inv_y = inv_directions[:, 1]
    y_lo, y_hi = cache.band
    to_wall = np.maximum((y_hi - p[1]) * inv_y, (y_lo - p[1]) * inv_y)
    if cache.n:
        hits = np.where((enter < leave) & (leave > 0.0), enter, np.inf).min(axis=1)
        np.minimum(to_wall, hits, out=to_wall)
    np.maximum(to_wall, 0.0, out=to_wall)  # np.clip costs several times more on small arrays
    return np.minimum(to_wall, max_range, out=to_wall)
