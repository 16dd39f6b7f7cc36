"""The world: a straight street, axis-aligned box obstacles, a goal, a safety margin.

No gymnasium. Obstacles and walls are enlarged by the safety margin (paper section IV.C), and the
vehicle, a point, must stay out of the enlarged sets. Touching an enlarged boundary is allowed
(to within ``CONTACT_TOLERANCE``), so a plan that rides a margin exactly, as the paper's 10 m
street of scenario 6 forces, is not a collision.

Paths are checked continuously: an LTI step is the straight segment between its end points (the
paper's linear interpolation), a maneuver the polyline through its path samples (eq. 37).

Boxes that touch are one solid: where two boxes share part of a face (or a box meets a street
wall), the seam is inside their union, not a passage along two boundaries. Every geometry adds a
bridge box across each such seam (:func:`seam_bridges`), inside the union, so every check that
reads the geometry (collisions, arrival, range readings, the MILP's rows, the cost-to-go) sees
the union. A margin above twice the contact tolerance makes the enlarged boxes overlap, so the
margin's geometry needs no bridge and stays as it was.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ltima_gym import kernel

__all__ = [
    "Box",
    "Street",
    "World",
    "CONTACT_TOLERANCE",
    "MAX_COORDINATE",
    "MAX_RADIUS",
    "MAX_OBSTACLES",
    "GeometryCache",
    "inverse_directions",
    "seam_bridges",
]

CONTACT_TOLERANCE = 1e-6
"""Depth [m] by which a path may enter an enlarged obstacle and still count as touching it."""
MAX_COORDINATE = 1e5
"""Bound on every coordinate [m] (box corners, goal, street edges and walls): 100 km either way."""
MAX_RADIUS = 1e3
"""Bound on the goal radius and the safety margin [m]."""
MAX_OBSTACLES = 100_000
"""Most obstacles a world holds (the environment's step is linear in them; the MILP expert's
cost-to-go takes fewer, :data:`ltima.experts.cost_to_go.MAX_OBSTACLES`)."""


def _vec3(value: Any, what: str) -> tuple[float, float, float]:
    if type(value) is tuple and len(value) == 3 and all(type(v) is float for v in value):
        if all(-MAX_COORDINATE <= v <= MAX_COORDINATE for v in value):  # the generator's path
            return value
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be 3 numbers [x, y, z], got {value!r}") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be 3 finite numbers [x, y, z], got {value!r}")
    if np.abs(arr).max() > MAX_COORDINATE:
        raise ValueError(f"{what} must lie within {MAX_COORDINATE:g} m of the origin on every "
                         f"axis, got {arr.tolist()}")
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
        outer = abs(self.center_y) + 0.5 * self.width + self.wall_thickness
        if outer > MAX_COORDINATE or 0.5 * self.length > MAX_COORDINATE:
            raise ValueError(f"the street's walls must lie within {MAX_COORDINATE:g} m of the "
                             f"origin (|center_y| + width / 2 + wall_thickness and length / 2), "
                             f"got {outer:g} m and {0.5 * self.length:g} m")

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
    """Arrival when the path comes within this distance of the goal [m] (to within
    ``CONTACT_TOLERANCE``, as for touching an obstacle)."""
    safety_margin: float = 5.0
    """Enlargement of every obstacle and wall [m]."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "goal", _vec3(self.goal, "World.goal"))
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        if len(self.obstacles) > MAX_OBSTACLES:
            raise ValueError(f"a world holds at most {MAX_OBSTACLES} obstacles, got "
                             f"{len(self.obstacles)}")
        for b in self.obstacles:
            if not isinstance(b, Box):
                raise ValueError(f"World.obstacles must hold Box objects, got {b!r}")
        for name, zero_allowed in (("goal_radius", False), ("safety_margin", True)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"{name} must be a number [m], got {v!r}")
            above_zero = v >= 0 if zero_allowed else v > 0
            if not (math.isfinite(v) and above_zero and v <= MAX_RADIUS):
                raise ValueError(f"{name} must be {'>=' if zero_allowed else '>'} 0 m and <= "
                                 f"{MAX_RADIUS:g} m, got {v}")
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

    @property
    def bridges(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)`` ``(B, 3)``: the bridge boxes across the seams of touching boxes
        (:func:`seam_bridges`), not enlarged."""
        cache = self.__dict__.get("_bridges")
        if cache is None:
            lo = np.array([b.min for b in self.obstacles], dtype=float).reshape(-1, 3)
            hi = np.array([b.max for b in self.obstacles], dtype=float).reshape(-1, 3)
            band = None if self.street is None else (self.street.y_min, self.street.y_max)
            cache = seam_bridges(lo, hi, band)
            object.__setattr__(self, "_bridges", cache)
        return cache

    @property
    def packed(self) -> tuple[np.ndarray, np.ndarray]:
        """``(boxes, scalars)`` in the layouts of :mod:`ltima_gym.kernel`."""
        packed = self.__dict__.get("_packed")
        if packed is None:
            g, c, k = self.geometry, self.contact_geometry, kernel
            if g.n != c.n:  # the kernel's box sets align: the margin's too holds the bridges
                g = GeometryCache(self, self.safety_margin, bridges=True)
            boxes = np.ascontiguousarray(np.stack([g.lo_in, g.hi_in, c.lo_in, c.hi_in, g.raw_lo,
                                                   g.raw_hi]))
            scalars = np.zeros(k.WORLD_COLS)
            scalars[k.W_MARGIN_BAND:k.W_MARGIN_BAND + 2] = g.band_in
            scalars[k.W_CONTACT_BAND:k.W_CONTACT_BAND + 2] = c.band_in
            scalars[k.W_RAW_BAND:k.W_RAW_BAND + 2] = g.raw_band
            scalars[k.W_GOAL:k.W_GOAL + 3] = self.goal
            # arrival allows the same tolerance as touching an obstacle
            scalars[k.W_GOAL_R2] = (self.goal_radius + CONTACT_TOLERANCE) ** 2
            packed = (boxes, scalars)
            object.__setattr__(self, "_packed", packed)
        return packed

    def point_collides(self, p: np.ndarray) -> bool:
        """Whether point ``p`` lies inside an enlarged obstacle or beyond an enlarged wall."""
        p = np.asarray(p, dtype=float)
        return bool(self.geometry.segments_collide(p[None], p[None]).any())

    def path_collides(self, points: np.ndarray) -> bool:
        """Whether the polyline through ``points`` (shape ``(n, 3)``) enters an enlarged
        obstacle."""
        pts = np.asarray(points, dtype=float)
        return bool(self.geometry.segments_collide(pts[:-1], pts[1:]).any())

    def clearance(self, p: np.ndarray) -> float:
        """Euclidean distance from ``p`` to the nearest obstacle or wall, not enlarged [m].

        Negative inside an obstacle (minus the depth); ``inf`` in an empty world.
        """
        return self.geometry.point_clearance(np.asarray(p, dtype=float))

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
    """Arrays of the world enlarged by ``margin``, built once, for the hot collision checks.

    The obstacles are the world's boxes, then the bridges across their seams
    (:attr:`World.bridges`) where the enlarged boxes would only touch (``margin`` at most twice
    the contact tolerance; ``bridges`` forces them in or out). The checks themselves are those of
    :mod:`ltima_gym.kernel`, which the environment runs.
    """

    def __init__(self, world: World, margin: float, bridges: bool | None = None) -> None:
        m, tol = margin, CONTACT_TOLERANCE
        raw_lo = np.array([b.min for b in world.obstacles], dtype=float).reshape(-1, 3)
        raw_hi = np.array([b.max for b in world.obstacles], dtype=float).reshape(-1, 3)
        if bridges if bridges is not None else margin <= 2 * tol:
            b_lo, b_hi = world.bridges
            raw_lo, raw_hi = np.concatenate([raw_lo, b_lo]), np.concatenate([raw_hi, b_hi])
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
        p0 = np.ascontiguousarray(p0, dtype=float).reshape(-1, 3)
        p1 = np.ascontiguousarray(p1, dtype=float).reshape(-1, 3)
        out = np.empty(len(p0), dtype=bool)
        kernel.segments_hit(self.lo_in, self.hi_in, *self.band_in, p0, p1, out)
        return out

    def point_clearance(self, p: np.ndarray) -> float:
        """Distance from ``p`` to the nearest box or wall, not enlarged; minus the depth inside a
        box; ``inf`` in an empty world."""
        return kernel.point_clearance(self.raw_lo, self.raw_hi, *self.raw_band, float(p[0]),
                                      float(p[1]), float(p[2]))

    def ray_ranges(self, p: np.ndarray, directions: np.ndarray, max_range: float) -> np.ndarray:
        """Distance [m] from ``p`` along each of the ``(K, 3)`` ``directions`` to the enlarged
        world, capped at ``max_range``; 0 where ``p`` is inside an enlarged obstacle."""
        out = np.empty(len(directions))
        kernel.ray_ranges(self.lo_in, self.hi_in, *self.band_in, float(p[0]), float(p[1]),
                          float(p[2]), inverse_directions(directions), float(max_range), out)
        return out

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


def seam_bridges(lo: np.ndarray, hi: np.ndarray, band: tuple[float, float] | None = None,
                 tol: float = CONTACT_TOLERANCE) -> tuple[np.ndarray, np.ndarray]:
    """Bridge boxes ``(lo, hi)`` across the seams of boxes ``lo``/``hi`` ``(n, 3)`` that touch.

    Boxes ``A`` and ``B`` touch across axis ``a`` when ``A.max[a]`` and ``B.min[a]`` are within
    ``2 tol`` (a path between them would enter each by less than the contact tolerance) and their
    extents on the other two axes overlap by more than ``2 tol`` (a face, not an edge or a
    corner). The bridge spans that overlap and, across the seam ``s``, ``[s - h_A, s + h_B]``
    with ``h`` half each box's thickness along ``a``: it lies inside ``A | B``. A box whose side
    meets a street wall (``y = band[0]`` or ``band[1]``, the walls being everything beyond)
    gets a bridge from half its thickness inside to as far into the wall. Sorting by the seam
    coordinate keeps this ``O(n log n)`` plus the touching pairs."""
    lo = np.asarray(lo, dtype=float).reshape(-1, 3)
    hi = np.asarray(hi, dtype=float).reshape(-1, 3)
    out_lo: list[np.ndarray] = []
    out_hi: list[np.ndarray] = []
    half = 0.5 * (hi - lo)
    for a in range(3):
        others = [b for b in range(3) if b != a]
        order = np.argsort(lo[:, a], kind="stable")
        starts = lo[order, a]
        first = np.searchsorted(starts, hi[:, a] - 2 * tol, side="left")
        last = np.searchsorted(starts, hi[:, a] + 2 * tol, side="right")
        for i in np.flatnonzero(last > first):
            for j in order[first[i]:last[i]]:
                if j == i:
                    continue
                o_lo = np.maximum(lo[i, others], lo[j, others])
                o_hi = np.minimum(hi[i, others], hi[j, others])
                if np.all(o_hi - o_lo > 2 * tol):
                    seam = 0.5 * (hi[i, a] + lo[j, a])
                    b_lo, b_hi = np.empty(3), np.empty(3)
                    b_lo[others], b_hi[others] = o_lo, o_hi
                    b_lo[a], b_hi[a] = seam - half[i, a], seam + half[j, a]
                    out_lo.append(b_lo)
                    out_hi.append(b_hi)
    if band is not None:
        for side, wall in ((0, band[0]), (1, band[1])):
            face = lo[:, 1] if side == 0 else hi[:, 1]
            for i in np.flatnonzero(np.abs(face - wall) <= 2 * tol):
                b_lo, b_hi = lo[i].copy(), hi[i].copy()
                b_lo[1], b_hi[1] = wall - half[i, 1], wall + half[i, 1]
                out_lo.append(b_lo)
                out_hi.append(b_hi)
    if not out_lo:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return np.array(out_lo), np.array(out_hi)


def inverse_directions(directions: np.ndarray) -> np.ndarray:
    """``1 / d`` with components below ``1 / INV_ZERO`` replaced by
    :data:`ltima_gym.kernel.INV_ZERO` (the slab test's convention)."""
    d = np.asarray(directions, dtype=float)
    tiny = np.abs(d) <= 1.0 / kernel.INV_ZERO
    return np.ascontiguousarray(np.where(tiny, kernel.INV_ZERO, 1.0 / np.where(tiny, 1.0, d)))
