"""Obstacle rows of the MILP, per obstacle-step ``(k, i)``: eq. (36) for LTI steps, eq. (37)-(38)
for maneuver paths (and the terminal's braking segment, :func:`ltima.experts.terminal.safe_stop`),
and the machinery that decides which obstacle-steps get rows (:class:`ObstacleRows`, mixed into
:class:`ltima.experts.milp.Formulation`).

``obstacle_rows``: ``"all"`` every box within the horizon's reach at every step;
``"reachable"`` only the steps at which the vehicle can reach the box (a box out of reach at
step ``i`` cannot be touched by anything step ``i`` flies); ``"lazy"`` none up front, for
iterative constraint generation (Earl and D'Andrea, IEEE T-RO 2005): :meth:`ObstacleRows.violations`
checks a solution against every reachable obstacle-step's rows and the caller adds the violated
ones and re-solves (:func:`ltima.experts.strategies.solve_formulation`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np
import pulp

from ltima.experts.cost_to_go import planar_obstacles
from ltima.experts.rows import Expr, expr_value, is_constant, lin, maneuver_maps

if TYPE_CHECKING:
    from ltima.experts.milp import Formulation
    from ltima_gym.vehicle import Vehicle
    from ltima_gym.world import World

__all__ = ["OBSTACLE_ROWS", "ObstacleRows", "eq36_obstacles", "eq37_38_maneuver_paths",
           "beyond_selected_face"]

OBSTACLE_ROWS = ("all", "reachable", "lazy")


class ObstacleRows:
    """Which obstacle-steps a :class:`~ltima.experts.milp.Formulation` holds rows for, and the check
    of a solution against the ones it left out."""

    if TYPE_CHECKING:  # what the Formulation it is mixed into provides
        world: World
        vehicle: Vehicle
        horizon: int
        x_init: np.ndarray
        obstacle_rows: str
        parametric: bool
        axes: tuple[int, ...]
        constrained: set[tuple[str, int, int]]
        _families: dict[str, tuple[Callable, Callable, Sequence[int], float]]

        @property
        def step_reach(self) -> float: ...

        @property
        def move_reach(self) -> float: ...

    @functools.cached_property
    def _gaps(self) -> list[tuple[int, float]]:
        """``(k, distance from p_0 to enlarged box k)`` for the boxes the vehicle can meet."""
        geo = self.world.geometry
        if not geo.n:
            return []
        p0 = self.x_init[:3]
        gap = np.maximum(np.maximum(geo.lo - p0, p0 - geo.hi), 0.0)[:, list(self.axes)]
        dist = np.sqrt((gap * gap).sum(axis=1))
        keep = planar_obstacles(self.world) if self.vehicle.planar else np.ones(geo.n, bool)
        return [(int(k), float(dist[k])) for k in np.flatnonzero(keep)]

    def box_gaps(self) -> dict[int, float]:
        """Box index -> distance from ``p_0`` to the enlarged box, over the boxes the vehicle
        can meet."""
        return dict(self._gaps)

    def box_ranks(self) -> dict[int, int]:
        """Box index -> its rank by distance from ``p_0`` (nearest 0; ties by index), over the
        boxes the vehicle can meet: the world-free name of a box in a strategy
        (:func:`ltima.experts.binaries.canonical`)."""
        order = sorted(self._gaps, key=lambda kd: (kd[1], kd[0]))
        return {k: r for r, (k, _) in enumerate(order)}

    def reachable_steps(self, steps: Sequence[int], extra: float = 0.0
                        ) -> list[tuple[int, int]]:
        """``(k, i)`` for the steps ``i`` at which box k may be met: ``p_i`` lies within ``i``
        move reaches of ``p_0`` and the step's segment or maneuver path within one step reach
        of ``p_i`` (``extra`` added: a step ``i = T`` is the terminal's segment of that
        length); under ``"all"`` the horizon's whole reach at every step; in a parametric
        model (no known ``p_0``) every box at every step."""
        if self.parametric:
            return [(k, i) for k, _ in self._gaps for i in steps]
        out = []
        for k, gap in self._gaps:
            for i in steps:
                j = min(i, self.horizon)
                if self.obstacle_rows == "all" and i < self.horizon:
                    j = self.horizon - 1
                reach = j * self.move_reach + (self.step_reach if i < self.horizon else 0.0)
                if gap <= reach + extra:
                    out.append((k, i))
        return out

    def obstacle_family(self, family: str, steps: Sequence[int],
                        rows: Callable[[int, int], None],
                        segments: Callable[[int], list[tuple[np.ndarray, np.ndarray]]],
                        extra: float = 0.0) -> None:
        """Register a family of obstacle rows: ``rows(k, i)`` keeps step ``i`` clear of box k;
        ``segments(i)`` gives, from a solution, the point pairs those rows hold beyond one common
        face of the box. Rows go in now for every reachable obstacle-step unless lazy."""
        self._families[family] = (rows, segments, tuple(steps), extra)
        if self.obstacle_rows != "lazy":
            for k, i in self.reachable_steps(steps, extra):
                self.constrain(family, k, i)

    def seed(self, keys) -> None:
        """Add the rows of the ``(family, k, i)`` in ``keys`` that this model has (e.g. the
        obstacle-steps the previous plan needed); the others are ignored."""
        wanted = set(keys)
        for family, (_, _, steps, extra) in self._families.items():
            for k, i in self.reachable_steps(steps, extra):
                if (family, k, i) in wanted:
                    self.constrain(family, k, i)

    def constrain(self, family: str, k: int, i: int) -> None:
        """Add the rows of ``family`` for obstacle k at step i (once)."""
        if (family, k, i) not in self.constrained:
            self.constrained.add((family, k, i))
            self._families[family][0](k, i)

    def constrain_all(self) -> int:
        """Add the rows of every reachable obstacle-step the model does not hold yet (what a
        lazy model left out); returns how many."""
        added = 0
        for family, (_, _, steps, extra) in self._families.items():
            for k, i in self.reachable_steps(steps, extra):
                if (family, k, i) not in self.constrained:
                    self.constrain(family, k, i)
                    added += 1
        return added

    def violations(self, tol: float = 1e-6) -> list[tuple[str, int, int]]:
        """Obstacle-steps left out of the model whose rows the current solution breaks: some
        segment of the step not beyond any single face of the box (by more than ``tol``)."""
        geo = self.world.geometry
        axes = list(self.axes)
        out = []
        for family, (_, segments, steps, extra) in self._families.items():
            todo: dict[int, list[int]] = {}
            for k, i in self.reachable_steps(steps, extra):
                if (family, k, i) not in self.constrained:
                    todo.setdefault(i, []).append(k)
            for i, ks in todo.items():
                pairs = segments(i)
                if not pairs:
                    continue
                lo, hi = geo.lo[ks][:, axes], geo.hi[ks][:, axes]
                bad = np.zeros(len(ks), dtype=bool)
                for a, b in pairs:
                    a, b = np.asarray(a, float)[axes], np.asarray(b, float)[axes]
                    below = np.maximum(a, b)[None] <= lo + tol
                    above = np.minimum(a, b)[None] >= hi - tol
                    bad |= ~(below | above).any(axis=1)
                out += [(family, k, i) for k, b in zip(ks, bad) if b]
        return out

    def face_slacks(self, family: str, k: int, i: int) -> np.ndarray:
        """How far each end of each segment of obstacle-step ``(family, k, i)`` lies beyond
        each face of box k in the current solution, shape ``(segments, 2, faces)`` (faces in
        :func:`_faces`' order; negative: on the box's side of it). No segments where the step
        has nothing to keep clear (a maneuver, or the plan has arrived)."""
        geo = self.world.geometry
        faces = _faces(self)  # type: ignore[arg-type]  # (mixed into the Formulation)
        bounds = np.array([geo.lo[k][a] if s < 0 else geo.hi[k][a] for a, s in faces])
        signs = np.array([s for _, s in faces])
        pairs = self._families[family][1](i)
        pts = np.array([[np.asarray(a_pt, float), np.asarray(b_pt, float)]
                        for a_pt, b_pt in pairs]).reshape(len(pairs), 2, -1)
        axes = [a for a, _ in faces]
        return signs * (pts[:, :, axes] - bounds)

    def point(self, exprs: Sequence[Expr]) -> np.ndarray:
        """Value of a point's expressions in the current solution."""
        return np.array([expr_value(e) for e in exprs])


def _faces(f: Formulation) -> list[tuple[int, float]]:
    """``(axis, sign)`` of the faces of a box: outside face means ``sign * (p - bound) >= 0``."""
    return [(a, s) for a in f.axes for s in (-1.0, 1.0)]


def eq36_obstacles(f: Formulation) -> None:
    """Eq. (36) on segments: both ends of every LTI step beyond one common face of each box.

    ``f_ik`` one-hot over the faces of box k for an LTI step i, all zero during a maneuver
    (eq. 38 checks the maneuver's own path, whose end points are ``p_i`` and ``p_{i+1}``) and
    after the plan's arrival (:meth:`~ltima.experts.milp.Formulation.after_arrival`).
    """
    faces = _faces(f)
    geo = f.world.geometry

    def rows(k: int, i: int) -> None:
        # a face is chosen only for an LTI step before arrival: sum_j f = 1 - sum_m d_im - A_i
        sel = [f.binary(f"f_{i}_{k}_{j}") for j in range(len(faces))]
        f.add(pulp.lpSum(sel) == 1 - f.sum_d(i) - f.after_arrival(i), f"eq36_one_face_i{i}_k{k}")
        beyond_selected_face(f, (f.p[i], f.p[i + 1]), faces, sel, geo.lo[k], geo.hi[k],
                             f"eq36_avoid_i{i}_k{k}")

    def segments(i: int) -> list[tuple[np.ndarray, np.ndarray]]:
        if any(expr_value(d) > 0.5 for d in f.d[i]) or expr_value(f.after_arrival(i)) > 0.5:
            return []
        return [(f.point(f.p[i]), f.point(f.p[i + 1]))]

    f.obstacle_family("eq36", range(f.horizon), rows, segments)


def beyond_selected_face(f: Formulation, points: Sequence[Sequence[Expr]],
                         faces: Sequence[tuple[int, float]], sel: Sequence[Expr],
                         lo: np.ndarray, hi: np.ndarray, name: str) -> None:
    """Every point beyond face ``h`` of box ``[lo, hi]`` when ``sel[h] = 1`` (eq. 36's rows).

    Outside means ``p <= lo`` (``s = -1``) or ``p >= hi`` (``s = +1``): ``s (bound - p) <= 0``.
    All points beyond one common face keep the segments between them out of the box.
    """
    for h, (a, s) in enumerate(faces):
        bound = float(lo[a]) if s < 0 else float(hi[a])
        for e, point in enumerate(points):
            f.add_relaxed(lin([(-s, point[a])], s * bound), 1 - sel[h], f"{name}_f{h}_e{e}")


def eq37_38_maneuver_paths(f: Formulation) -> None:
    """Eq. (37)-(38): the J samples of a maneuver's path, and the segments between them, clear of
    every box and inside the street, when the maneuver is executed.

    The samples are affine in ``(p_i, v_i)``: ``P_mj [p_i; v_i] + p_mj``. Segment binaries
    ``g_ijk`` are shared by all maneuvers, as the paper does.
    """
    veh = f.vehicle
    faces = _faces(f)
    band = f.world.geometry.band
    geo = f.world.geometry
    live_at, paths_at = {}, {}
    for i in range(f.horizon):
        live = [m for m in range(veh.n_maneuvers) if not is_constant(f.d[i][m])]
        if not live:
            continue
        live_at[i] = live
        paths_at[i] = paths = {m: _maneuver_points(f, i, m) for m in live}
        for m in live:
            off = 1 - f.d[i][m]
            for j, q in enumerate(paths[m][1:-1], start=1):
                if math.isfinite(band[1]):
                    f.add_relaxed(q[1] - band[1], off, f"eq38_street_n_i{i}_m{m}_j{j}")
                    f.add_relaxed(band[0] - q[1], off, f"eq38_street_s_i{i}_m{m}_j{j}")

    def rows(k: int, i: int) -> None:
        live, paths = live_at[i], paths_at[i]
        lo, hi = geo.lo[k], geo.hi[k]
        n_seg = len(next(iter(paths.values()))) - 1
        single = len(live) == 1
        for j in range(n_seg):
            # a face is chosen only when a maneuver is flown: sum_h g = sum_m d_im
            sel = [f.binary(f"g_{i}_{j}_{k}_{h}") for h in range(len(faces))]
            f.add(pulp.lpSum(sel) == f.sum_d(i), f"eq38_one_face_i{i}_j{j}_k{k}")
            for h, (a, s) in enumerate(faces):
                bound = float(lo[a]) if s < 0 else float(hi[a])
                for m in live:
                    off = (1 - sel[h]) if single else (1 - sel[h]) + (1 - f.d[i][m])
                    for e, q in enumerate((paths[m][j], paths[m][j + 1])):
                        f.add_relaxed(lin([(-s, q[a])], s * bound), off,
                                      f"eq38_avoid_i{i}_j{j}_k{k}_f{h}_m{m}_e{e}")

    def segments(i: int) -> list[tuple[np.ndarray, np.ndarray]]:
        flown = [m for m in live_at.get(i, ()) if expr_value(f.d[i][m]) > 0.5]
        if not flown:
            return []
        pts = [f.point(q) for q in paths_at[i][flown[0]]]
        return list(zip(pts[:-1], pts[1:]))

    f.obstacle_family("eq38", sorted(live_at), rows, segments)


def _maneuver_points(f: Formulation, i: int, m: int) -> list[list[Expr]]:
    """Entry, the J samples of eq. (37), and exit of maneuver m started at step i."""
    veh = f.vehicle
    big, small = maneuver_maps(veh.maneuvers[m], veh.planar)[1]
    pv = f.p[i] + f.v[i][:2]
    points = [f.p[i]]
    for j in range(big.shape[0]):
        points.append([lin([(float(big[j, r, c]), pv[c]) for c in range(5) if big[j, r, c]],
                           float(small[j, r])) for r in range(3)])
    points.append(f.p[i + 1])
    return points
