"""Extra inputs a learner may take besides the env's observation, computed from the world.

The env's observation sees the world through 16 range readings, 22.5 degrees apart: a building
corner between two rays is invisible, and a 2 m passage 30 m away falls between them. The expert
plans against the exact boxes and the shortest path around them. Two features give a learner
what it lacks, each a cheap query (tens of microseconds, no MILP):

- ``route`` (5 numbers, metres): the vector to the first and the second waypoint of the current
  shortest path to the goal (:mod:`ltima.experts.cost_to_go`, a visibility graph solved once per
  world)
  and its length. It says which side of a building the route passes.
- ``local`` (``2 + 5 LOCAL_BOXES`` numbers): the two street walls' enlarged edges (y minus the
  position's y) and the ``LOCAL_BOXES`` nearest enlarged obstacles crossing ``z = 0``, nearest
  first, each as its x and y extent relative to the position plus a flag 1 (padding: 0 and
  zeros). Coordinates are clipped to +-``LOCAL_RANGE``. It says exactly where the margins are.

A policy trained with features computes them in ``act`` from the env's world and state, and its
latency includes them. :func:`feature_inputs` is the one place they are computed, for training
rows and for decisions alike.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numba import njit

from ltima.experts.cost_to_go import cost_to_go, planar_obstacles
from ltima_gym.world import World

__all__ = ["ROUTE_SIZE", "LOCAL_BOXES", "LOCAL_RANGE", "LOCAL_SIZE", "route_features",
           "local_features", "FEATURES", "feature_size", "feature_inputs", "check_features",
           "mirror_inputs"]

ROUTE_SIZE = 5
LOCAL_BOXES = 6
LOCAL_RANGE = 100.0
"""[m] local coordinates are clipped to this (a wall or box farther away reads as this far)."""
LOCAL_SIZE = 2 + 5 * LOCAL_BOXES


def route_features(world: World, positions: np.ndarray) -> np.ndarray:
    """``(N, 5)``: first waypoint minus position (x, y), second waypoint minus position, and the
    shortest-path length to the goal, for every planar position in ``positions`` ``(N, >=2)``.
    Where the goal is cut off (inside a margin) the goal itself is the waypoint."""
    pos = np.atleast_2d(np.asarray(positions, dtype=float))
    way = cost_to_go(world).waypoints(pos)
    out = np.empty(way.shape, dtype=np.float32)
    _relative_route(way, pos, out)
    return out


@njit(cache=True, nogil=True)
def _relative_route(way: np.ndarray, pos: np.ndarray, out: np.ndarray) -> None:
    """Waypoints minus the position, clipped to +-1e4 m, as float32 into ``out``."""
    for i in range(way.shape[0]):
        for c in range(5):
            v = way[i, c] - (pos[i, c % 2] if c < 4 else 0.0)
            out[i, c] = min(max(v, -1e4), 1e4)


def local_features(world: World, positions: np.ndarray) -> np.ndarray:
    """``(N, LOCAL_SIZE)``: for every planar position ``(N, >=2)``, the enlarged walls' y minus
    the position's (lower, upper), then the ``LOCAL_BOXES`` nearest enlarged planar obstacles by
    distance to their footprint, each ``(x_lo, x_hi, y_lo, y_hi)`` minus the position's ``(x, x,
    y, y)`` and a flag 1; missing boxes are zeros with flag 0. Clipped to +-``LOCAL_RANGE``."""
    pos = np.atleast_2d(np.asarray(positions, dtype=float))[:, :2]
    geo = world.geometry
    out = np.zeros((len(pos), LOCAL_SIZE), dtype=np.float32)
    out[:, 0] = geo.band[0] - pos[:, 1]
    out[:, 1] = geo.band[1] - pos[:, 1]
    planar = planar_obstacles(world)
    lo, hi = geo.lo[planar, :2], geo.hi[planar, :2]
    if len(lo):
        # (N, B) planar distance from each position to each enlarged footprint (0 inside)
        gap = np.maximum(np.maximum(lo[None] - pos[:, None], pos[:, None] - hi[None]), 0.0)
        dist = np.hypot(gap[..., 0], gap[..., 1])
        k = min(LOCAL_BOXES, len(lo))
        nearest = np.argsort(dist, axis=1, kind="stable")[:, :k]  # (N, k)
        rel = np.stack([lo[nearest, 0] - pos[:, None, 0], hi[nearest, 0] - pos[:, None, 0],
                        lo[nearest, 1] - pos[:, None, 1], hi[nearest, 1] - pos[:, None, 1],
                        np.ones(nearest.shape)], axis=-1)  # (N, k, 5)
        out[:, 2:2 + 5 * k] = rel.reshape(len(pos), 5 * k)
    return np.clip(out, -LOCAL_RANGE, LOCAL_RANGE)


FEATURES: dict[str, tuple[int, Callable[[World, np.ndarray], np.ndarray]]] = {
    "route": (ROUTE_SIZE, route_features),
    "local": (LOCAL_SIZE, local_features),
}
"""Name -> (size, function of the world and planar positions) of every optional input."""


def check_features(features: Sequence[str]) -> tuple[str, ...]:
    """``features`` as a tuple, refusing unknown or repeated names."""
    features = tuple(features)
    unknown = [f for f in features if f not in FEATURES]
    if unknown:
        raise ValueError(f"unknown features {unknown}; choose from {sorted(FEATURES)}")
    if len(set(features)) != len(features):
        raise ValueError(f"features {list(features)} name one twice")
    return features


def feature_size(features: Sequence[str]) -> int:
    """Number of extra inputs ``features`` add."""
    return sum(FEATURES[f][0] for f in check_features(features))


def feature_inputs(world: World, positions: np.ndarray, features: Sequence[str]) -> np.ndarray:
    """``(N, feature_size(features))``: the requested features at ``positions``, in order."""
    pos = np.atleast_2d(np.asarray(positions, dtype=float))
    parts = [FEATURES[f][1](world, pos) for f in check_features(features)]
    if len(parts) == 1:
        return parts[0]
    return (np.concatenate(parts, axis=1) if parts
            else np.zeros((len(pos), 0), dtype=np.float32))


def mirror_inputs(x: np.ndarray, spec: dict[str, Any], features: Sequence[str]) -> np.ndarray:
    """Rows ``(N, obs_size + feature_size)`` of network inputs as seen in the world mirrored in
    ``y = 0`` (the env of ``spec``, planar): every y component negated, ray ``k`` (at angle
    ``2 pi k / K``) swapped with ray ``K - k``, the walls' and boxes' y extents negated and
    swapped. The automaton and the rules are symmetric in y, so a label's velocity command with
    its y negated is the expert's in the mirrored world (its maneuvers are not mirrored: keep
    rows where one may start out)."""
    if spec["velocity_dim"] != 2:
        raise ValueError("mirroring is defined for the planar vehicle (velocity_dim 2)")
    sl = {k: slice(*v) for k, v in spec["observation_slices"].items()}
    out = np.array(x, dtype=np.float32, copy=True)
    for name in ("velocity", "goal", "previous_velocity"):
        out[:, sl[name].start + 1] *= -1.0
    r = sl["ranges"]
    k = r.stop - r.start
    out[:, r] = x[:, r][:, (-np.arange(k)) % k] if k else x[:, r]
    at = spec["obs_size"]
    for f in check_features(features):
        size = FEATURES[f][0]
        block = out[:, at:at + size]
        if f == "route":
            block[:, [1, 3]] *= -1.0
        elif f == "local":
            block[:, [0, 1]] = -x[:, at:at + 2][:, ::-1]
            for b in range(LOCAL_BOXES):
                y = at + 2 + 5 * b + 2
                block[:, 2 + 5 * b + 2:2 + 5 * b + 4] = -x[:, y:y + 2][:, ::-1]
        at += size
    return out
