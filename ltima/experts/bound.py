"""A lower bound on eq. (16)'s arrival time by reachability: every state the model can be in
after ``t`` seconds, over-approximated on a grid, until one of them is in the goal.

Eq. (16)'s branch and bound proves little on long horizons among buildings (a 35-step slalom
keeps a bound near the route's time at top speed after 600 s): its big-M obstacle rows relax to
nothing. Reachability does not relax the obstacles; it relaxes the dynamics, a little, into a
form a grid of cells follows exactly. Every plan of eq. (16) maps to a path of the relaxation,
so a time the relaxation cannot arrive by, no plan arrives by.

The relaxation's state is a position sample ``p_k`` and the velocity of the segment flown into
it, ``w_{k-1} = (v_{k-1} + v_k) / 2`` (the model's Tustin update is ``p_{k+1} = p_k + w_k dt``):

- **Steps**: ``|w_k - w_{k-1}| = |(v_{k+1} - v_k) + (v_k - v_{k-1})| / 2 <= a dt``, a disc, with
  ``a`` eq. (32)'s merged disc beyond the first step; from the start ``|w_0 - v_0| <= a_0 dt /
  2`` and ``|w_1 - w_0| <= (a_0 + a) dt / 2``, ``a_0`` the largest acceleration of any mode's
  profile at the first step (the lens, eq. 24). The polygons are inscribed in these discs.
  ``|w| <= v_max``: the mean of two velocities in the speed polygon (eq. 27, inscribed).
- **Obstacles and walls**: eq. (36) keeps each segment out of every enlarged box, and so does
  the relaxation at :data:`SEGMENT_POINTS` points along it (a start cell is dropped for a
  velocity cell when, for every start and velocity in the two cells, one of the points lies
  inside a box) and at every sample; the street's band.
- **Maneuvers**: from a state whose sample velocity (within ``a dt / 2`` of the segment's)
  may be within the entry tolerance (eq. 34), the exit state ``Delta T_m`` later: the
  displacement and the reversed exit velocity over the cells' headings. The path between is
  not checked, nor the steady entry (eq. 35).
- **Arrival**: a sample in the goal's disc at a whole second (eq. 16 arrives at the samples).

The grid: velocity cells of ``h_v = a dt / (2 S)`` per axis (``S`` = :data:`SPREAD_CELLS`) and
position cells of ``h_p = a dt^2 / 12`` (``h_v dt / 2`` at ``S = 3``, so a half segment's
advance ``w dt / 2`` maps a cell onto exactly two; at other ``S`` onto the cells
:meth:`_Grid.offsets` names). A step's change reaches the cells a disc of radius ``2 S`` cells can reach
from a cell (the 13 x 13 box at ``S = 3``, less its corners); what the cells add is their
width: one velocity cell a step and one position cell a half segment. The states are bits
(``uint64`` words along ``y``), ``[wx, wy, x, y-word]``, stepped by :mod:`numba` kernels, three
grids of 0.3 GB on a 34 s street. Along ``x`` the grid covers what a flight arriving before
``t_cap`` can reach (farther out, the way there and back alone takes ``t_cap``), so the bound
is ``min(first arrival, t_cap)``.

Measured (``python -m ltima.training.evaluation.exact --reach``) on the 34 s slalom
``hard:2500010`` (eq. 16's best plan: 32 s, its branch and bound's 18.6 s after 600 s): no
arrival before 26 s, in 5.5 minutes on one core. The relaxation before (``"samples"``: the
buildings checked at the samples and segment midpoints only, a box of acceleration) proved
24 s: doubling its acceleration took it to 17 s, velocity cells half as wide to 25 s (13 min),
a disc in place of the box alone to 24 s; the segments between its points had cut the
buildings' corners.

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

__all__ = ["ReachBound", "reach_bound", "MAX_WORDS", "SPREAD_CELLS", "SEGMENT_POINTS", "METHOD"]

METHOD = "segments"
"""The relaxation's name, kept with every bound (``"samples"``: the earlier one, obstacles at the
samples and segment midpoints only, a box of acceleration)."""

MAX_WORDS = 120_000_000
"""Most 64-cell words one grid may hold (960 MB; three are held)."""

SPREAD_CELLS = 3
"""Velocity cells of half a step's change beyond the first step (``a dt / 2``): the cells are
``a dt / 6`` wide."""

_SECTORS = 256
"""Heading sectors by which a maneuver's exits are merged (1.4 degrees each; a cell's own
heading range is wider at every speed a maneuver is entered at)."""
_SECTOR = 2 * math.pi / _SECTORS

SEGMENT_POINTS = 16
"""Points per segment checked against the boxes: fractions ``1/16 .. 15/16`` (the samples are
checked as states), 1.25 m apart at 20 m/s."""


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
def _segments_free(out, lo, hi, x_lo, y_lo, h_p, step, j0, fractions, ny):
    """Clear, for every velocity cell ``(jx, jy)``, the start cells from which every segment
    ``p + s w dt`` (``p`` in the cell, ``w`` in the velocity cell, ``step = h_v dt``) has its
    point at some fraction ``s`` inside a box's interior."""
    nv, _, nx, _ = out.shape
    for jx in range(nv):
        for jy in range(nv):
            mx, my = jx - j0, jy - j0
            for o in range(lo.shape[0]):
                for s in fractions:
                    # x_lo + c h_p + s mx step > lo  and  x_lo + (c + 1) h_p + s (mx + 1) step <= hi
                    cx0 = int(math.floor((lo[o, 0] - x_lo - s * mx * step) / h_p)) + 1
                    cx1 = int(math.floor((hi[o, 0] - x_lo - s * (mx + 1) * step) / h_p)) - 1
                    cy0 = int(math.floor((lo[o, 1] - y_lo - s * my * step) / h_p)) + 1
                    cy1 = int(math.floor((hi[o, 1] - y_lo - s * (my + 1) * step) / h_p)) - 1
                    cx0, cx1, cy0, cy1 = max(cx0, 0), min(cx1, nx - 1), max(cy0, 0), min(cy1, ny - 1)
                    if cx0 <= cx1 and cy0 <= cy1:
                        _clear_rows(out[jx, jy], cx0, cx1, cy0, cy1)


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


class _Grid:
    """Cell geometry of one case: velocity cells ``[j h_v, (j+1) h_v)`` for ``j - j0`` in
    ``[-n, n]``, position cells ``[x_lo + i h_p, ...)``, ``[y_lo + i h_p, ...)``."""

    def __init__(self, vehicle: Vehicle, world: World, start: np.ndarray, t_cap: float,
                 spread: int = SPREAD_CELLS) -> None:
        self.a = min(m.a_min for m in vehicle.modes)
        self.a0 = max(m.a_max for m in vehicle.modes)
        self.dt = vehicle.dt
        self.spread = spread
        self.h_v = self.a * self.dt / (2 * spread)
        self.h_p = self.a * self.dt ** 2 / 12  # a half segment's quantum at 3 cells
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
        return (3 * m) // s, -((-(s + 3 * (m + 1))) // s) - 1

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

    def segments_free(self, world: World) -> np.ndarray:
        """Per velocity cell, the start cells whose segments are not sure to cross a box
        (:data:`SEGMENT_POINTS`): ``[vx, vy, x, y-word]``, packed."""
        geo = world.geometry
        keep = planar_obstacles(world) if geo.n else np.zeros(0, bool)
        lo = np.ascontiguousarray(geo.lo[keep][:, :2], dtype=np.float64)
        hi = np.ascontiguousarray(geo.hi[keep][:, :2], dtype=np.float64)
        out = np.full((self.nv, self.nv, self.nx, self.nw), np.uint64(0xFFFFFFFFFFFFFFFF))
        fractions = np.arange(1, SEGMENT_POINTS) / SEGMENT_POINTS
        _segments_free(out, lo, hi, self.x_lo, self.y_lo, self.h_p, self.h_v * self.dt,
                       self.j0, fractions, self.ny)
        return out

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


def reach_bound(vehicle: Vehicle, world: World, state: np.ndarray, t_cap: float,
                max_words: int = MAX_WORDS, spread: int = SPREAD_CELLS) -> ReachBound:
    """The first whole second at which the relaxation (module docstring) can be in the goal,
    or ``t_cap`` if it cannot before: no plan of eq. (16) from ``state`` arrives earlier.
    ``spread``: velocity cells of half a step's change (finer cells, a tighter bound: memory
    and time grow with its square)."""
    if not vehicle.planar:
        raise ValueError("reach_bound takes planar vehicles only")
    band = world.geometry.band
    if not (math.isfinite(band[0]) and math.isfinite(band[1])):
        raise ValueError("reach_bound needs a street (a finite band of y)")
    if not (math.isfinite(t_cap) and t_cap > 0):
        raise ValueError(f"t_cap must be a positive number of seconds, got {t_cap}")
    if isinstance(spread, bool) or not isinstance(spread, int) or spread < 1:
        raise ValueError(f"spread must be an integer >= 1 (cells), got {spread!r}")
    t_start = time.perf_counter()
    x = np.asarray(state, float).reshape(-1)
    grid = _Grid(vehicle, world, x, t_cap, spread)
    lo, hi = grid.offsets()
    shape = (grid.nv, grid.nv, grid.nx, grid.nw)
    if int(np.prod(shape)) > max_words:
        raise ValueError(f"the grid {shape} has more than {max_words} words; lower t_cap")
    free, goal = grid.free(world), grid.goal(world)
    segments = grid.segments_free(world)
    speed = max([vehicle.v_max, float(np.hypot(x[3], x[4]))] + [m.v_ex for m in vehicle.maneuvers])
    inside = grid.within(speed)
    a, a0, h, dt = grid.a, grid.a0, grid.h_v, grid.dt
    # a step's change of the segment velocity [cells], and the sample velocity's distance from
    # the stored one [m/s], at t = 0 (the start's v_0), 1 and beyond
    stencils = [_stencil(a0 * dt / (2 * h)), _stencil((a0 + a) * dt / (2 * h)),
                _stencil(2 * spread)]
    slack = [0.0, a0 * dt / 2, a * dt / 2]
    cur = np.zeros(shape, np.uint64)
    tmp = np.zeros(shape, np.uint64)
    ybuf = np.zeros((max(int(k.max()) for k in stencils) + 1, *shape[1:]), np.uint64)
    live = np.zeros(shape[:2], np.bool_)
    spread_live = np.zeros_like(live)
    jx, jy = grid.v_cell(x[3]), grid.v_cell(x[4])
    px, py = grid.x_cell(x[0]), grid.y_cell(x[1])
    cur[jx, jy, px, py // 64] = np.uint64(1) << np.uint64(py % 64)
    live[jx, jy] = True
    pending: dict[int, list] = {}
    steps = int(math.floor(t_cap / vehicle.dt + 1e-9))
    for t in range(steps):
        _maneuver_exits(grid, vehicle, cur, live, pending, t, slack[min(t, 2)])
        # the next segment's velocity, within the speed disc, its segment clear of the boxes
        _spread_disc(cur, tmp, stencils[min(t, 2)], live, spread_live, ybuf)
        cur, tmp, live, spread_live = tmp, cur, spread_live, live
        live &= inside
        _mask_each(cur, segments, live)
        # the position moves by it, to the segment's midpoint, then to the next sample
        _shift_x(cur, tmp, lo, hi, live)
        _shift_y(tmp, cur, lo, hi, grid.ny, live)
        _mask(cur, free, live)
        _shift_x(cur, tmp, lo, hi, live)
        _shift_y(tmp, cur, lo, hi, grid.ny, live)
        for mask, moved in pending.pop(t + 1, []):
            _add_exits(cur, live, mask, moved)
        _mask(cur, free, live)
        if _meets(cur, goal, live):
            return ReachBound((t + 1) * vehicle.dt, True, shape, time.perf_counter() - t_start)
    return ReachBound(t_cap, False, shape, time.perf_counter() - t_start)
