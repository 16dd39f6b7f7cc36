"""A lower bound on eq. (16)'s arrival time by reachability: every state the model can be in
after ``t`` seconds, over-approximated on a grid, until one of them is in the goal.

Eq. (16)'s branch and bound proves little on long horizons among buildings (a 35-step slalom
keeps a bound near the route's time at top speed after 600 s): its big-M obstacle rows relax to
nothing. Reachability does not relax the obstacles; it relaxes the dynamics, a little, into a
form a grid of cells follows exactly. Every plan of eq. (16) maps to a path of the relaxation,
so a time the relaxation cannot arrive by, no plan arrives by.

Two relaxations (:data:`METHODS`; :data:`METHOD` the default):

``"pairs"``: the state is a sample ``(p_k, v_k)``, position and velocity, and a step pairs every
velocity cell with every cell its change reaches (the model's Tustin update is ``p_{k+1} = p_k
+ (v_k + v_{k+1}) dt / 2``):

- **Steps**: ``v_{k+1} - v_k`` in eq. (16)'s own polygons: at the first step the lens of
  eq. (31)-(32) at the start's known velocity (any mode its speed allows), beyond it the merged
  disc's polygon (eq. 32); the command polygon (eq. 28, ``u = (v_{k+1} - a v_k) / b`` on the
  pair's cells); ``v_{k+1}`` in the speed polygon (eq. 27). A cell pair is kept where the
  polygons meet the cells' difference (no separating axis among the polygon's normals).
- **Obstacles and walls**: eq. (36) puts both ends of each segment beyond one common face of
  every enlarged box (a segment that clears a box corner diagonally is not enough); a start
  cell is dropped for a pair when, for every start and every segment velocity ``w = (v_k +
  v_{k+1}) / 2`` in the pair's cells, some box has no such face. The samples stay out of the
  boxes; the street's band.
- **Maneuvers**: from a sample whose speed may be within the entry tolerance (eq. 34), the exit
  state ``Delta T_m`` later: the displacement and the reversed exit velocity over the cell's
  headings. The path between is not checked, nor the steady entry (eq. 35).
- **Arrival**: a sample in the goal's polygon (:func:`ltima.experts.strategies.arrival_rows`)
  at a whole second (eq. 16 arrives at the samples).

``"segments"`` (the default before): the state is ``p_k`` and the segment velocity ``w_{k-1}``,
``|w_k - w_{k-1}| <= a dt`` a disc (``a_0`` the lens's largest at the start), ``|w| <= v_max``,
the face rule on each segment (above), maneuver entries ``a dt / 2`` about the segment's
velocity, the goal's disc. Its ``w`` may turn by ``a dt`` at every step, where the samples'
velocities cannot (``w_k - w_{k-1}`` is the mean of two changes): a relaxation of the pairs'.

The grid: velocity cells of ``h_v = a dt / (2 S)`` per axis (``S`` = :data:`SPREAD_CELLS`) and
position cells of ``h_p = a dt^2 / 12`` (``h_v dt / 2`` at ``S = 3``: a half segment's advance
moves a cell onto exactly two, a pair's whole step onto three). What the cells add is their
width: one velocity cell a step and the cells a step's advance spans. The states are bits
(``uint64`` words along ``y``), ``[vx, vy, x, y-word]``, stepped by :mod:`numba` kernels, three
grids of 0.3 GB on a 34 s street (``"pairs"``: and the masks of the ``(2 n_v - 1)^2`` segment
velocities, four times a grid). Along ``x`` the grid covers what a flight arriving before
``t_cap`` can reach (farther out, the way there and back alone takes ``t_cap``), so the bound
is ``min(first arrival, t_cap)``.

Measured against eq. (16)'s proven optima (``t_cap`` = optimum + 1 s; ``"segments"`` in
brackets): the empty street from rest (9 s, by hand in the tests) 9 s (8 s), lee-north 8 s
(8 s; with the buildings checked at points along the segments, 7 s), lee-middle 8 s (8 s,
proven 9 s), ``hard:2500029`` 14 s (14 s; with the points, 13 s; proven 16 s), ``hard:2500017`` 12 s (12 s, proven
14 s), in the same time (41 s on ``hard:2500017``). What is left there is the cells: velocity
and position cells half as wide (``spread=6, fine=2``: 16 times the memory) gave
``hard:2500017`` 13 s; the maneuvers are not it (none: 12 s).

Planar vehicles in a street (a finite band) only; the bound is eq. (16)'s (the model's disc
beyond the first step): an environment flight, whose lens allows more, may beat it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numba
import numpy as np

from ltima.experts.cost_to_go import planar_obstacles
from ltima_gym.vehicle import Vehicle
from ltima_gym.world import World

__all__ = ["ReachBound", "reach_bound", "MAX_WORDS", "SPREAD_CELLS", "FACE_TOL", "METHOD", "METHODS"]

METHODS = ("segments", "pairs")
"""The relaxations :func:`reach_bound` offers (module docstring); ``"samples"`` names the earliest,
no longer offered (obstacles at the samples and segment midpoints only, a box of
acceleration)."""

METHOD = "pairs"
"""The default relaxation, kept with every bound."""

MAX_WORDS = 120_000_000
"""Most 64-cell words one grid may hold (960 MB; three are held)."""

SPREAD_CELLS = 3
"""Velocity cells of half a step's change beyond the first step (``a dt / 2``): the cells are
``a dt / 6`` wide."""

_SECTORS = 256
"""Heading sectors by which a maneuver's exits are merged (1.4 degrees each; a cell's own
heading range is wider at every speed a maneuver is entered at)."""
_SECTOR = 2 * math.pi / _SECTORS

FACE_TOL = 1e-6 + 1e-9
"""How far inside a face a plan's point may lie [m]: the lazy rows' tolerance
(:meth:`ltima.experts.obstacles.ObstacleRows.violations`), and a little."""


@dataclass
class ReachBound:
    """What :func:`reach_bound` proved."""

    bound: float
    """No plan of eq. (16) arrives before this [s]."""
    arrived: bool
    """The relaxation reached the goal (at ``bound``); False: it had not by ``T_cap`` (the
    bound is ``T_cap``)."""
    cells: tuple[int, ...]
    """Grid shape ``(vx, vy, x, y-words)``."""
    seconds: float
    """Wall time of the computation [s]."""


def _stencil(radius: float) -> np.ndarray:
    """Per velocity-x offset ``dx`` (index ``dx + R``), the largest ``|dy|`` of the cells a
    change of norm at most ``radius`` [cells] can reach from a cell (``-1``: none): the cells
    are half open, so an offset is reached iff ``max(|dx|-1, 0)^2 + max(|dy|-1, 0)^2 <
    radius^2``."""
    whole = abs(radius - round(radius)) < 1e-9
    r2 = round(radius) ** 2 if whole else radius * radius + 1e-9
    n = int(math.ceil(radius)) + 1
    ks = np.full(2 * n + 1, -1, np.int64)
    for dx in range(-n, n + 1):
        for dy in range(n + 1):
            if max(abs(dx) - 1, 0) ** 2 + max(dy - 1, 0) ** 2 < r2:
                ks[dx + n] = dy
    return ks


@numba.njit(cache=True)
def _spread_disc(src, dst, ks, live, out_live, ybuf):
    """``dst[jx + dx, jy + dy] = OR src[jx, jy]`` over ``|dy| <= ks[dx + R]`` (a disc's cells,
    :func:`_stencil`), by rows: ``ybuf[k]`` holds a row spread by ``k`` along ``vy``."""
    nvx, nvy, nx, nw = src.shape
    n = (ks.shape[0] - 1) // 2
    kmax = ks.max()
    dst[:] = 0
    out_live[:] = False
    for jx in range(nvx):
        row = False
        for jy in range(nvy):
            row |= live[jx, jy]
        if not row:
            continue
        for jy in range(nvy):
            if live[jx, jy]:
                ybuf[0, jy] = src[jx, jy]
            else:
                ybuf[0, jy] = 0
        for k in range(1, kmax + 1):
            for jy in range(nvy):
                ybuf[k, jy] = ybuf[k - 1, jy]
                if jy - k >= 0 and live[jx, jy - k]:
                    ybuf[k, jy] |= src[jx, jy - k]
                if jy + k < nvy and live[jx, jy + k]:
                    ybuf[k, jy] |= src[jx, jy + k]
        for i in range(ks.shape[0]):
            k, tx = ks[i], jx + i - n
            if k < 0 or tx < 0 or tx >= nvx:
                continue
            for jy in range(nvy):
                hit = False
                for j2 in range(max(0, jy - k), min(nvy, jy + k + 1)):
                    hit |= live[jx, j2]
                if hit:
                    out_live[tx, jy] = True
                    dst[tx, jy] |= ybuf[k, jy]


@numba.njit(cache=True)
def _shift_x(src, dst, lo, hi, live):
    """Each velocity-x slice ``jx`` moved along x by ``lo[jx] .. hi[jx]`` cells (its half
    segment's advance, :meth:`_Grid.offsets`)."""
    nvx, nvy, nx = src.shape[0], src.shape[1], src.shape[2]
    dst[:] = 0
    for jx in range(nvx):
        for jy in range(nvy):
            if not live[jx, jy]:
                continue
            for d in range(lo[jx], hi[jx] + 1):
                for x in range(max(0, -d), min(nx, nx - d)):
                    for w in range(src.shape[3]):
                        dst[jx, jy, x + d, w] |= src[jx, jy, x, w]


@numba.njit(cache=True)
def _shift_bits(word_src, word_dst, d, ny):
    """``word_dst |= word_src`` shifted by ``d`` bits (toward higher y), over ``ny`` bits."""
    nw = word_src.shape[0]
    if d >= 0:
        q, r = d // 64, d % 64
        for w in range(nw - 1, -1, -1):
            if w - q < 0:
                break
            v = word_src[w - q] << np.uint64(r)
            if r and w - q - 1 >= 0:
                v |= word_src[w - q - 1] >> np.uint64(64 - r)
            word_dst[w] |= v
    else:
        e = -d
        q, r = e // 64, e % 64
        for w in range(nw):
            if w + q >= nw:
                break
            v = word_src[w + q] >> np.uint64(r)
            if r and w + q + 1 < nw:
                v |= word_src[w + q + 1] << np.uint64(64 - r)
            word_dst[w] |= v
    last = ny - 64 * (nw - 1)  # clear the bits past the grid
    if last < 64:
        word_dst[nw - 1] &= (np.uint64(1) << np.uint64(last)) - np.uint64(1)


@numba.njit(cache=True)
def _shift_y(src, dst, lo, hi, ny, live):
    """Each velocity-y slice ``jy`` moved along y by ``lo[jy] .. hi[jy]`` cells."""
    nvx, nvy, nx = src.shape[0], src.shape[1], src.shape[2]
    dst[:] = 0
    for jx in range(nvx):
        for jy in range(nvy):
            if not live[jx, jy]:
                continue
            for x in range(nx):
                for d in range(lo[jy], hi[jy] + 1):
                    _shift_bits(src[jx, jy, x], dst[jx, jy, x], d, ny)


@numba.njit(cache=True)
def _shift_box(src, dst, dx0, dx1, dy0, dy1, ny):
    """``dst |= src`` moved by every ``(dx, dy)`` in the box, a slice ``[x, words]``: each
    row spread along ``y`` once, then ORed into every row it moves to."""
    nx, nw = src.shape
    row = np.zeros(nw, np.uint64)
    for x in range(nx):
        empty = True
        for w in range(nw):
            if src[x, w]:
                empty = False
        if empty:
            continue
        row[:] = 0
        for dy in range(dy0, dy1 + 1):
            _shift_bits(src[x], row, dy, ny)
        for dx in range(dx0, dx1 + 1):
            if 0 <= x + dx < nx:
                for w in range(nw):
                    dst[x + dx, w] |= row[w]


@numba.njit(cache=True)
def _mask(state, free, live):
    """``state &= free`` for every velocity; ``live`` set to the non-empty slices."""
    nvx, nvy, nx, nw = state.shape
    any_bit = False
    for jx in range(nvx):
        for jy in range(nvy):
            acc = np.uint64(0)
            for x in range(nx):
                for w in range(nw):
                    v = state[jx, jy, x, w] & free[x, w]
                    state[jx, jy, x, w] = v
                    acc |= v
            live[jx, jy] = acc != 0
            any_bit |= acc != 0
    return any_bit


@numba.njit(cache=True)
def _mask_each(state, keep, live):
    """``state &= keep`` slice by slice (a mask per velocity cell); live slices only."""
    nvx, nvy, nx, nw = state.shape
    for jx in range(nvx):
        for jy in range(nvy):
            if live[jx, jy]:
                for x in range(nx):
                    for w in range(nw):
                        state[jx, jy, x, w] &= keep[jx, jy, x, w]


@numba.njit(cache=True)
def _clear_rows(out, x0, x1, y0, y1):
    """Clear bits ``y0..y1`` of rows ``x0..x1`` of a packed ``[x, words]`` slice."""
    for x in range(x0, x1 + 1):
        for w in range(y0 // 64, y1 // 64 + 1):
            lo, hi = max(y0 - 64 * w, 0), min(y1 - 64 * w, 63)
            bits = ((np.uint64(1) << np.uint64(hi - lo + 1)) - np.uint64(1)) if hi - lo < 63 \
                else np.uint64(0xFFFFFFFFFFFFFFFF)
            out[x, w] &= ~(bits << np.uint64(lo))


@numba.njit(cache=True)
def _faces_free(out, lo, hi, x_lo, y_lo, h_p, v_lo, width, dt, tol, ny):
    """Clear, for every velocity cell ``(jx, jy)`` (``[v_lo[j], v_lo[j] + width)`` per axis),
    the start cells from which no segment ``p -> p + w dt`` (``p`` in the cell, ``w`` in the
    velocity cell) has both ends beyond one common face of some box (within ``tol``)."""
    nv, _, nx, _ = out.shape
    for jx in range(nv):
        for jy in range(nv):
            for o in range(lo.shape[0]):
                # face lo_a fails for every p, w: the ends' larger coordinate, c + max(0, w_lo
                # dt) at the cell's least, passes lo_a + tol; face hi_a fails for every p, w:
                # the ends' smaller one, below (c + h_p) + min(0, w_hi dt), stays under
                # hi_a - tol (the cells are half open: strict)
                ax0 = max(0.0, v_lo[jx] * dt)
                ax1 = min(0.0, (v_lo[jx] + width) * dt)
                ay0 = max(0.0, v_lo[jy] * dt)
                ay1 = min(0.0, (v_lo[jy] + width) * dt)
                cx0 = int(math.floor((lo[o, 0] + tol - ax0 - x_lo) / h_p)) + 1
                cx1 = int(math.ceil((hi[o, 0] - tol - ax1 - x_lo) / h_p - 1e-9)) - 2
                cy0 = int(math.floor((lo[o, 1] + tol - ay0 - y_lo) / h_p)) + 1
                cy1 = int(math.ceil((hi[o, 1] - tol - ay1 - y_lo) / h_p - 1e-9)) - 2
                cx0, cx1, cy0, cy1 = max(cx0, 0), min(cx1, nx - 1), max(cy0, 0), min(cy1, ny - 1)
                if cx0 <= cx1 and cy0 <= cy1:
                    _clear_rows(out[jx, jy], cx0, cx1, cy0, cy1)


@numba.njit(cache=True)
def _rows_used(state, live, rows):
    """``rows[jx, jy] = (first, last)`` row of ``x`` with a bit, per live velocity cell."""
    nvx, nvy, nx, nw = state.shape
    for jx in range(nvx):
        for jy in range(nvy):
            rows[jx, jy, 0], rows[jx, jy, 1] = nx, -1
            if not live[jx, jy]:
                continue
            for x in range(nx):
                for w in range(nw):
                    if state[jx, jy, x, w]:
                        rows[jx, jy, 0] = min(rows[jx, jy, 0], x)
                        rows[jx, jy, 1] = x
                        break


@numba.njit(cache=True)
def _full_rows(segments):
    """``[wx, wy, x]``: whether a segment mask's row keeps every cell (no box near)."""
    nv, _, nx, nw = segments.shape
    out = np.zeros((nv, nv, nx), np.bool_)
    every = np.uint64(0xFFFFFFFFFFFFFFFF)
    for wx in range(nv):
        for wy in range(nv):
            for x in range(nx):
                full = True
                for w in range(nw):
                    if segments[wx, wy, x, w] != every:
                        full = False
                        break
                out[wx, wy, x] = full
    return out


@numba.njit(cache=True)
def _pair_step(src, dst, live, out_live, rows, ks, ok, inside, segments, full, lo, hi, ny):
    """One step of the ``"pairs"`` relaxation: every live velocity cell ``j`` to every cell
    ``k`` its change reaches (``ks[dx] = (dy_lo, dy_hi)``, ``dx = kx - jx``, and
    ``ok[jx, dx, jy, dy]``, within ``inside``), its positions kept where the segment of the
    pair's velocity ``w`` (cell ``j + k``: ``segments``, ``full`` where a row keeps all) may keep
    clear of the boxes, then moved by ``w dt`` (``lo[j + k] .. hi[j + k]`` cells). The moves
    along ``y`` of a source's rows are made once per target ``ky`` (they depend on ``wy``
    only) and reused where the mask keeps the row whole."""
    nv, _, nx, nw = src.shape
    n = (ks.shape[0] - 1) // 2
    dst[:] = 0
    out_live[:] = False
    row = np.zeros(nw, np.uint64)
    buf = np.zeros(nw, np.uint64)
    q0, q1 = n, -n
    for i in range(ks.shape[0]):
        if ks[i, 0] <= ks[i, 1]:
            q0, q1 = min(q0, ks[i, 0]), max(q1, ks[i, 1])
    moved = np.zeros((max(q1 - q0 + 1, 1), nx, nw), np.uint64)
    used = np.zeros(nx, np.bool_)
    for jx in range(nv):
        for jy in range(nv):
            x0, x1 = rows[jx, jy, 0], rows[jx, jy, 1]
            if not live[jx, jy] or x1 < 0:
                continue
            for x in range(x0, x1 + 1):
                used[x] = False
                for w in range(nw):
                    if src[jx, jy, x, w]:
                        used[x] = True
                        break
            for q in range(q0, q1 + 1):
                ky = jy + q
                if ky < 0 or ky >= nv:
                    continue
                for x in range(x0, x1 + 1):
                    moved[q - q0, x, :] = 0
                    if used[x]:
                        for d in range(lo[jy + ky], hi[jy + ky] + 1):
                            _shift_bits(src[jx, jy, x], moved[q - q0, x], d, ny)
            for i in range(ks.shape[0]):
                kx = jx + i - n
                if kx < 0 or kx >= nv:
                    continue
                wx = jx + kx
                for ky in range(max(0, jy + ks[i, 0]), min(nv, jy + ks[i, 1] + 1)):
                    if not inside[kx, ky] or not ok[jx, i, jy, ky - jy + n]:
                        continue
                    wy, q = jy + ky, ky - jy - q0
                    hit = False
                    for x in range(x0, x1 + 1):
                        if not used[x]:
                            continue
                        if full[wx, wy, x]:
                            for w in range(nw):
                                buf[w] = moved[q, x, w]
                        else:
                            empty = True
                            for w in range(nw):
                                row[w] = src[jx, jy, x, w] & segments[wx, wy, x, w]
                                if row[w]:
                                    empty = False
                            if empty:
                                continue
                            buf[:] = 0
                            for d in range(lo[wy], hi[wy] + 1):
                                _shift_bits(row, buf, d, ny)
                        for d in range(lo[wx], hi[wx] + 1):
                            if 0 <= x + d < nx:
                                hit = True
                                for w in range(nw):
                                    dst[kx, ky, x + d, w] |= buf[w]
                    if hit:
                        out_live[kx, ky] = True


@numba.njit(cache=True)
def _meets(state, goal, live):
    nvx, nvy, nx, nw = state.shape
    for jx in range(nvx):
        for jy in range(nvy):
            if not live[jx, jy]:
                continue
            for x in range(nx):
                for w in range(nw):
                    if state[jx, jy, x, w] & goal[x, w]:
                        return True
    return False


def _pack(cells: np.ndarray) -> np.ndarray:
    """Bool ``[x, y]`` -> ``uint64`` ``[x, words]`` (bit ``y % 64`` of word ``y // 64``)."""
    nx, ny = cells.shape
    nw = (ny + 63) // 64
    padded = np.zeros((nx, nw * 64), bool)
    padded[:, :ny] = cells
    bits = padded.reshape(nx, nw, 64).astype(np.uint64)
    return (bits << np.arange(64, dtype=np.uint64)).sum(axis=2).astype(np.uint64)


def _meet(lo: np.ndarray, hi: np.ndarray, normals: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Whether the closed boxes ``[lo, hi]`` (``(..., 2)``) meet the polygon ``n . x <= c_n``:
    no separating axis among its normals (exact where they hold the box's axes, else a
    superset)."""
    reach = np.ones(lo.shape[:-1], bool)
    for (nx, ny), cn in zip(normals, c):
        least = np.minimum(nx * lo[..., 0], nx * hi[..., 0]) + np.minimum(ny * lo[..., 1],
                                                                         ny * hi[..., 1])
        reach &= least <= cn + 1e-9
    return reach


def _polygon_stencil(normals: np.ndarray, c: np.ndarray, h: float, centre: np.ndarray
                     ) -> np.ndarray:
    """Per velocity-x offset ``dx`` (index ``dx + R``), the ``(dy_lo, dy_hi)`` of the cells
    ``centre + cell offset`` a change in the polygon ``n . d <= c_n`` can reach from a cell
    (``centre``: per axis the offsets ``[lo, hi]`` of the target cell less the source, ``[-h,
    h]`` from a cell, ``[c - v, c + h - v]`` from a known velocity ``v`` in the cell of lowest
    velocity ``c``; empty: ``lo > hi``)."""
    extent = float(np.max(c)) / math.cos(math.pi / len(normals))  # (a polygon about 0)
    n = int(math.ceil(extent / h)) + 2
    d = np.arange(-n, n + 1) * h
    lo = np.stack(np.meshgrid(d + centre[0, 0], d + centre[1, 0], indexing="ij"), axis=-1)
    hi = np.stack(np.meshgrid(d + centre[0, 1], d + centre[1, 1], indexing="ij"), axis=-1)
    reach = _meet(lo, hi, normals, c)
    out = np.zeros((2 * n + 1, 2), np.int64)
    out[:, 0], out[:, 1] = 1, 0
    for i in range(2 * n + 1):
        dys = np.flatnonzero(reach[i]) - n
        if len(dys):
            out[i] = dys.min(), dys.max()
    return out


class _Grid:
    """Cell geometry of one case: velocity cells ``[j h_v, (j+1) h_v)`` for ``j - j0`` in
    ``[-n, n]``, position cells ``[x_lo + i h_p, ...)``, ``[y_lo + i h_p, ...)``."""

    def __init__(self, vehicle: Vehicle, world: World, start: np.ndarray, t_cap: float,
                 spread: int = SPREAD_CELLS, fine: int = 1) -> None:
        self.a = min(m.a_min for m in vehicle.modes)
        self.a0 = max(m.a_max for m in vehicle.modes)
        self.dt = vehicle.dt
        self.spread, self.fine = spread, fine
        self.h_v = self.a * self.dt / (2 * spread)
        self.h_p = self.a * self.dt ** 2 / (12 * fine)  # a half segment's quantum at 3 cells
        self.j0 = int(math.ceil(vehicle.v_max / self.h_v - 1e-9))
        self.nv = 2 * self.j0 + 1
        band = world.geometry.band
        goal = np.asarray(world.goal, float)
        x0, xg = float(start[0]), float(goal[0])
        # beyond [x_lo, x_hi] a flight covers 2 reach + |xg - x0| - R along x: t_cap at v_max
        reach = (vehicle.v_max * t_cap - abs(xg - x0) + world.goal_radius) / 2.0
        self.x_lo = min(x0, xg) - max(reach, 0.0) - self.h_p
        self.y_lo = float(band[0])
        self.nx = int(math.ceil((abs(xg - x0) + 2 * max(reach, 0.0)) / self.h_p)) + 3
        self.ny = int(math.floor((band[1] - band[0]) / self.h_p)) + 1
        self.nw = (self.ny + 63) // 64

    def offsets(self) -> tuple[np.ndarray, np.ndarray]:
        """Per velocity cell ``j``, the position cells ``lo[j] .. hi[j]`` a half segment moves
        a cell by: ``w dt / 2`` in ``[m, m + 1) 3 / S`` cells, ``m = j - j0``, plus the cell."""
        m = np.arange(self.nv) - self.j0
        s = self.spread
        q = 3 * self.fine
        return (q * m) // s, -((-q * (m + 1)) // s)

    def v_cell(self, v: float) -> int:
        return int(math.floor(v / self.h_v)) + self.j0

    def x_cell(self, x: float) -> int:
        return int(math.floor((x - self.x_lo) / self.h_p))

    def y_cell(self, y: float) -> int:
        return int(math.floor((y - self.y_lo) / self.h_p))

    def free(self, world: World) -> np.ndarray:
        """Cells not wholly inside an enlarged box's interior (packed)."""
        x = self.x_lo + self.h_p * np.arange(self.nx)
        y = self.y_lo + self.h_p * np.arange(self.ny)
        blocked = np.zeros((self.nx, self.ny), bool)
        geo = world.geometry
        keep = planar_obstacles(world) if geo.n else np.zeros(0, bool)
        for lo, hi in zip(geo.lo[keep], geo.hi[keep]):
            bx = (x > lo[0]) & (x + self.h_p <= hi[0])
            by = (y > lo[1]) & (y + self.h_p <= hi[1])
            blocked |= bx[:, None] & by[None, :]
        return _pack(~blocked)

    def segments_free(self, world: World, v_lo: np.ndarray) -> np.ndarray:
        """Per velocity cell ``[v_lo[j], v_lo[j] + h_v)`` per axis, the start cells from which
        a segment may keep both ends beyond one common face of every box (eq. 36):
        ``[vx, vy, x, y-word]``, packed."""
        geo = world.geometry
        keep = planar_obstacles(world) if geo.n else np.zeros(0, bool)
        lo = np.ascontiguousarray(geo.lo[keep][:, :2], dtype=np.float64)
        hi = np.ascontiguousarray(geo.hi[keep][:, :2], dtype=np.float64)
        n = len(v_lo)
        out = np.full((n, n, self.nx, self.nw), np.uint64(0xFFFFFFFFFFFFFFFF))
        _faces_free(out, lo, hi, self.x_lo, self.y_lo, self.h_p, np.asarray(v_lo, np.float64),
                    self.h_v, self.dt, FACE_TOL, self.ny)
        return out

    def pair_offsets(self) -> tuple[np.ndarray, np.ndarray]:
        """Per pair of velocity cells ``j + k`` (``w = (v_j + v_k) / 2`` in ``[M / 2, M / 2 + 1)
        h_v``, ``M = j + k - 2 j0``), the position cells ``lo .. hi`` a step moves a cell by:
        ``w dt`` in ``[M, M + 2) 3 / S`` cells, plus the cell."""
        m = np.arange(2 * self.nv - 1) - 2 * self.j0
        s = self.spread
        q = 3 * self.fine
        return (q * m) // s, -((-q * (m + 2)) // s)

    def axis_speeds(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per velocity cell of an axis: its lowest velocity, its smallest and largest |v|."""
        lo = (np.arange(self.nv) - self.j0) * self.h_v
        near = np.maximum(np.maximum(lo, -(lo + self.h_v)), 0.0)
        return lo, near, np.maximum(np.abs(lo), np.abs(lo + self.h_v))

    def within(self, speed: float) -> np.ndarray:
        """``[vx, vy]``: the velocity cells that meet the disc ``|v| <= speed``."""
        _, near, _ = self.axis_speeds()
        return np.hypot(near[:, None], near[None, :]) <= speed + 1e-9

    def goal(self, world: World) -> np.ndarray:
        """Cells that meet the goal's closed disc (packed)."""
        g = np.asarray(world.goal, float)
        x = self.x_lo + self.h_p * np.arange(self.nx)
        y = self.y_lo + self.h_p * np.arange(self.ny)
        dx = np.maximum(np.maximum(x - g[0], g[0] - (x + self.h_p)), 0.0)
        dy = np.maximum(np.maximum(y - g[1], g[1] - (y + self.h_p)), 0.0)
        return _pack(dx[:, None] ** 2 + dy[None, :] ** 2 <= world.goal_radius ** 2 + 1e-9)


def _maneuver_exits(grid: _Grid, vehicle: Vehicle, state: np.ndarray, live: np.ndarray,
                    pending: dict, t: int, slack: float) -> None:
    """Add the exit states of every maneuver a live cell may enter to ``pending[t + dT]`` (as
    ``(velocity cells, positions)`` pairs): the sample velocity is within ``slack`` [m/s] of
    the cell's."""
    h = grid.h_v
    corners = np.array([[0, 0], [1, 0], [0, 1], [1, 1], [0.5, 0.5]])
    lo_v, near1, far1 = grid.axis_speeds()
    near2 = np.maximum(np.hypot(near1[:, None], near1[None, :]) - slack, 0.0)
    far2 = np.hypot(far1[:, None], far1[None, :]) + slack
    for man in vehicle.maneuvers:
        lo_s, hi_s = man.v_in * (1 - man.speed_tolerance), man.v_in * (1 + man.speed_tolerance)
        arrive = t + int(round(man.duration / vehicle.dt))
        psi = np.deg2rad(man.dpsi_deg)
        c, s = math.cos(-psi), math.sin(-psi)  # heading change to the right
        reach = math.hypot(man.dx_h, man.dy_h)
        groups: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for jx, jy in zip(*np.nonzero(live & (near2 <= hi_s) & (far2 >= lo_s))):
            vs = np.array([lo_v[jx], lo_v[jy]]) + h * corners
            vs = vs[np.hypot(vs[:, 0], vs[:, 1]) > 1e-9]
            e = vs / np.hypot(vs[:, 0], vs[:, 1])[:, None]
            right = np.stack([e[:, 1], -e[:, 0]], axis=1)
            disp = man.dx_h * right + man.dy_h * e
            out = man.v_ex * np.stack([c * e[:, 0] - s * e[:, 1], s * e[:, 0] + c * e[:, 1]], 1)
            # heading range [rad]: the cell's corners, its width and the slack about them
            spread = (h * math.sqrt(2.0) + 2 * slack) / max(float(near2[jx, jy]), h)
            d_lo, d_hi = disp.min(0) - reach * spread, disp.max(0) + reach * spread
            o_lo, o_hi = out.min(0) - man.v_ex * spread, out.max(0) + man.v_ex * spread
            dx0, dx1 = int(math.floor(d_lo[0] / grid.h_p)), int(math.floor(d_hi[0] / grid.h_p)) + 1
            dy0, dy1 = int(math.floor(d_lo[1] / grid.h_p)), int(math.floor(d_hi[1] / grid.h_p)) + 1
            moved = np.zeros_like(state[jx, jy])
            _shift_box(state[jx, jy], moved, dx0, dx1, dy0, dy1, grid.ny)
            if not moved.any():
                continue
            # merged by the cell's heading sector: the union of the exits' velocity cells
            # with the union of their positions (a superset of the pairs)
            mid = np.array([lo_v[jx], lo_v[jy]]) + 0.5 * h
            sector = int(math.floor((math.atan2(mid[1], mid[0]) + math.pi) / _SECTOR)) % _SECTORS
            mask, union = groups.setdefault(sector, (np.zeros((grid.nv, grid.nv), np.bool_),
                                                     np.zeros_like(moved)))
            union |= moved
            ox0, ox1 = max(grid.v_cell(o_lo[0]), 0), min(grid.v_cell(o_hi[0]), grid.nv - 1)
            oy0, oy1 = max(grid.v_cell(o_lo[1]), 0), min(grid.v_cell(o_hi[1]), grid.nv - 1)
            mask[ox0:ox1 + 1, oy0:oy1 + 1] = True
        pending.setdefault(arrive, []).extend(groups.values())


@numba.njit(cache=True)
def _add_exits(state, live, mask, moved):
    """``state[jx, jy] |= moved`` for every velocity cell of ``mask``."""
    for jx in range(mask.shape[0]):
        for jy in range(mask.shape[1]):
            if mask[jx, jy]:
                live[jx, jy] = True
                for x in range(moved.shape[0]):
                    for w in range(moved.shape[1]):
                        state[jx, jy, x, w] |= moved[x, w]


class _Search:
    """The grids of one bound and one step of its relaxation (:func:`reach_bound`)."""

    def __init__(self, vehicle: Vehicle, world: World, x: np.ndarray, grid: _Grid,
                 method: str, n_sides: int = 16) -> None:
        self.vehicle, self.world, self.grid, self.method = vehicle, world, grid, method
        shape = (grid.nv, grid.nv, grid.nx, grid.nw)
        self.free = grid.free(world)
        a, a0, h, dt = grid.a, grid.a0, grid.h_v, grid.dt
        if method == "segments":  # the goal's disc and the speed disc
            self.goal = grid.goal(world)
            speed = max([vehicle.v_max, float(np.hypot(x[3], x[4]))]
                        + [m.v_ex for m in vehicle.maneuvers])
            self.inside = grid.within(speed)
            # a step's change of the segment velocity [cells], and the sample velocity's
            # distance from the stored one [m/s], at t = 0 (the start's v_0), 1 and beyond
            self.stencils = [_stencil(a0 * dt / (2 * h)), _stencil((a0 + a) * dt / (2 * h)),
                             _stencil(2 * grid.spread)]
            self.slack = [0.0, a0 * dt / 2, a * dt / 2]
            self.lo, self.hi = grid.offsets()
            self.segments = grid.segments_free(world, grid.axis_speeds()[0])
        else:  # the sample's own velocity, in the model's polygons
            self._polygons(vehicle, x, n_sides)
            self.slack = [0.0]
            self.lo, self.hi = grid.pair_offsets()
            w_lo = (np.arange(2 * grid.nv - 1) - 2 * grid.j0) * h / 2
            self.segments = grid.segments_free(world, w_lo)
            self.full = _full_rows(self.segments)
            self.rows = np.zeros((grid.nv, grid.nv, 2), np.int64)
        self.cur = np.zeros(shape, np.uint64)
        self.tmp = np.zeros(shape, np.uint64)
        self.ybuf = np.zeros((max(int(k.max()) for k in self.stencils) + 1, *shape[1:]),
                             np.uint64) if method == "segments" else None
        self.live = np.zeros(shape[:2], np.bool_)
        self.spread_live = np.zeros_like(self.live)
        jx, jy = grid.v_cell(x[3]), grid.v_cell(x[4])
        px, py = grid.x_cell(x[0]), grid.y_cell(x[1])
        self.cur[jx, jy, px, py // 64] = np.uint64(1) << np.uint64(py % 64)
        self.live[jx, jy] = True
        self.pending: dict[int, list] = {}

    def _polygons(self, vehicle: Vehicle, x: np.ndarray, n_sides: int) -> None:
        """The pairs' polygons, as eq. (16) builds them: the first step's lens (eq. 31-32 at
        the start's velocity, in any mode its speed allows) and the merged disc beyond (eq. 32),
        the command polygon (eq. 28: ``u = (v' - a v) / b``), the speed polygon (eq. 27) and
        the goal's (:func:`ltima.experts.strategies.arrival_rows`)."""
        from ltima.experts.milp import disc_radius, step0_lens
        from ltima.experts.rows import polygon_normals
        from ltima.experts.strategies import ARRIVAL_INSET

        grid, dt, h = self.grid, self.grid.dt, self.grid.h_v
        normals, shrink = polygon_normals(n_sides), math.cos(math.pi / n_sides)
        top = vehicle.v_max * shrink
        a_vv, b_v = float(vehicle.A(0)[3, 3]), float(vehicle.B(0)[3, 0])
        shared = all(np.allclose(vehicle.A(l), vehicle.A(0)) and np.allclose(vehicle.B(l),
                                                                               vehicle.B(0))
                     for l in range(vehicle.n_modes))
        radius = min(disc_radius(m, shrink) for m in vehicle.modes) * dt
        cell = np.array([[-h, h], [-h, h]])
        later = _polygon_stencil(normals, np.full(n_sides, radius), h, cell)
        # the start's change, from its known velocity v0: n . dv <= dt c_n (its modes' lens)
        # and n . (v0 + dv - a v0) <= b top (the command)
        v0 = x[3:5]
        j_lo = (np.floor(v0 / h) * h) - v0  # the start cell's corner, from v0
        stencils = []
        for l in vehicle.applicable_modes(float(np.hypot(*v0))) or range(vehicle.n_modes):
            c = np.array([dt * min(step0_lens(vehicle, shrink, normal, v0, l, kind)
                                   for kind in "abm") for normal in normals])
            if shared:
                c = np.minimum(c, b_v * top - (1 - a_vv) * (normals @ v0))
            stencils.append(_polygon_stencil(normals, c, h, np.stack([j_lo, j_lo + h], 1)))
        width = max(len(k) for k in stencils)
        first = np.tile(np.array([1, 0], np.int64), (width, 1))
        for k in stencils:  # the union of the modes' reach, on a common offset range
            pad = (width - len(k)) // 2
            for i, (lo, hi) in enumerate(k):
                if lo <= hi:
                    a, b = first[i + pad]
                    first[i + pad] = (lo, hi) if a > b else (min(a, lo), max(b, hi))
        self.stencils = [first, later]
        # the command polygon on the pair (v in cell j, v' in cell k) beyond the first step
        self.ok = []
        for k in self.stencils:
            n = (len(k) - 1) // 2
            j = (np.arange(grid.nv) - grid.j0) * h
            d = np.arange(-n, n + 1)
            kv = j[:, None] + d[None, :] * h  # [j, offset]: the target cell's lowest velocity
            lo, hi = kv - a_vv * (j[:, None] + h), kv + h - a_vv * j[:, None]
            ok = np.ones((grid.nv, 2 * n + 1, grid.nv, 2 * n + 1), np.bool_)
            if shared:
                for (nx, ny) in normals:
                    mx = np.minimum(nx * lo, nx * hi)
                    my = np.minimum(ny * lo, ny * hi)
                    ok &= mx[:, :, None, None] + my[None, None, :, :] <= b_v * top + 1e-9
            self.ok.append(ok)
        speed = max([top] + [m.v_ex for m in vehicle.maneuvers])
        lo_v = grid.axis_speeds()[0]
        box_lo = np.stack(np.meshgrid(lo_v, lo_v, indexing="ij"), -1)
        self.inside = _meet(box_lo, box_lo + h, normals, np.full(n_sides, speed))
        g = np.asarray(self.world.goal, float)[:2]
        rho = (self.world.goal_radius - ARRIVAL_INSET) * shrink
        xs = grid.x_lo + grid.h_p * np.arange(grid.nx)
        ys = grid.y_lo + grid.h_p * np.arange(grid.ny)
        cells = np.stack(np.meshgrid(xs - g[0], ys - g[1], indexing="ij"), -1)
        self.goal = _pack(_meet(cells, cells + grid.h_p, normals, np.full(n_sides, rho)))

    def _swap(self) -> None:
        self.cur, self.tmp = self.tmp, self.cur
        self.live, self.spread_live = self.spread_live, self.live

    def _half_shift(self) -> None:
        """The position moves by half a segment at the cell's velocity."""
        _shift_x(self.cur, self.tmp, self.lo, self.hi, self.live)
        _shift_y(self.tmp, self.cur, self.lo, self.hi, self.grid.ny, self.live)

    def step(self, t: int) -> bool:
        """Step ``t -> t + 1``; True if the state then meets the goal."""
        stencil = self.stencils[min(t, len(self.stencils) - 1)]
        _maneuver_exits(self.grid, self.vehicle, self.cur, self.live, self.pending, t,
                        self.slack[min(t, len(self.slack) - 1)])
        if self.method == "segments":
            # the next segment's velocity, within the speed disc, its segment clear of the
            # boxes; the position moves by it, to the segment's midpoint, then to the sample
            _spread_disc(self.cur, self.tmp, stencil, self.live, self.spread_live, self.ybuf)
            self._swap()
            self.live &= self.inside
            _mask_each(self.cur, self.segments, self.live)
            self._half_shift()
            _mask(self.cur, self.free, self.live)
            self._half_shift()
        else:  # every pair (v, v'), its segment at (v + v') / 2
            _rows_used(self.cur, self.live, self.rows)
            ok = self.ok[min(t, len(self.ok) - 1)]
            _pair_step(self.cur, self.tmp, self.live, self.spread_live, self.rows, stencil, ok,
                       self.inside, self.segments, self.full, self.lo, self.hi, self.grid.ny)
            self._swap()
        for mask, moved in self.pending.pop(t + 1, []):
            _add_exits(self.cur, self.live, mask, moved)
        _mask(self.cur, self.free, self.live)
        return bool(_meets(self.cur, self.goal, self.live))


def reach_bound(vehicle: Vehicle, world: World, state: np.ndarray, t_cap: float,
                max_words: int = MAX_WORDS, spread: int = SPREAD_CELLS,
                method: str = METHOD, fine: int = 1) -> ReachBound:
    """The first whole second at which the relaxation (module docstring) can be in the goal,
    or ``t_cap`` if it cannot before: no plan of eq. (16) from ``state`` arrives earlier.
    ``spread``: velocity cells of half a step's change (finer cells, a tighter bound: memory
    and time grow with its square); ``fine``: position cells ``1 / fine`` as wide (memory and
    time grow with its square); ``method``: one of :data:`METHODS`."""
    if not vehicle.planar:
        raise ValueError("reach_bound takes planar vehicles only")
    band = world.geometry.band
    if not (math.isfinite(band[0]) and math.isfinite(band[1])):
        raise ValueError("reach_bound needs a street (a finite band of y)")
    if not (math.isfinite(t_cap) and t_cap > 0):
        raise ValueError(f"t_cap must be a positive number of seconds, got {t_cap}")
    if isinstance(spread, bool) or not isinstance(spread, int) or spread < 1:
        raise ValueError(f"spread must be an integer >= 1 (cells), got {spread!r}")
    if isinstance(fine, bool) or not isinstance(fine, int) or fine < 1:
        raise ValueError(f"fine must be an integer >= 1 (position cells a cell), got {fine!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    t_start = time.perf_counter()
    x = np.asarray(state, float).reshape(-1)
    grid = _Grid(vehicle, world, x, t_cap, spread, fine)
    shape = (grid.nv, grid.nv, grid.nx, grid.nw)
    if int(np.prod(shape)) > max_words:
        raise ValueError(f"the grid {shape} has more than {max_words} words; lower t_cap")
    search = _Search(vehicle, world, x, grid, method)
    for t in range(int(math.floor(t_cap / vehicle.dt + 1e-9))):
        if search.step(t):
            return ReachBound((t + 1) * vehicle.dt, True, shape, time.perf_counter() - t_start)
    return ReachBound(t_cap, False, shape, time.perf_counter() - t_start)
