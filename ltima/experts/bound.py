"""A lower bound on eq. (16)'s arrival time by reachability: every state the model can be in
after ``t`` seconds, over-approximated on a grid, until one of them is in the goal.

Eq. (16)'s branch and bound proves little on long horizons among buildings (a 35-step slalom
keeps a bound near the route's time at top speed after 600 s): its big-M obstacle rows relax to
nothing. Reachability does not relax the obstacles; it relaxes the dynamics, a little, into a
form a grid of cells follows exactly. Every plan of eq. (16) maps to a path of the relaxation,
so a time the relaxation cannot arrive by, no plan arrives by:

- **LTI steps** (the model's Tustin update ``p' = p + (v + v') dt / 2``): per axis
  ``|v' - v| <= a dt`` with ``a`` the largest acceleration of any mode's profile at the first
  step (the lens, eq. 24) and of eq. (32)'s merged disc beyond it, and ``|v| <= v_max`` per axis
  (a box around the speed polygon). Each step is split at its segment's midpoint ``m = p + w
  dt / 2``, ``w = (v + v') / 2``, into two half-steps that are separable per axis: ``(p, v) ->
  (p + w dt/2, w)`` with ``|w - v| <= a dt / 2``, then ``(m, w) -> (m + w dt/2, v')`` with
  ``|v' - w| <= a dt / 2``.
- **Obstacles and walls** at every sample and every midpoint (eq. 36 keeps the whole segment
  out of each enlarged box); the street's band.
- **Maneuvers**: from a state whose speed is within the entry tolerance (eq. 34), the exit state
  ``Delta T_m`` later: the displacement and the reversed exit velocity over the cell's headings.
  The path between is not checked, nor the steady entry (eq. 35).
- **Arrival**: a sample in the goal's disc at a whole second (eq. 16 arrives at the samples).

The grid: velocity cells of ``h_v = a_disc dt / 6`` per axis (``a_disc`` the disc's; a
half-step's change ``a dt / 2`` is :data:`SPREAD_CELLS` cells beyond the first step) and
position cells of ``h_p = h_v dt / 2``, so a half-step's advance ``w dt / 2`` maps a cell onto
exactly two. What the cells add is their width, once per half-step: one velocity cell (the
change looks like 4 m/s^2 a step, not 3) and one position cell (0.25 m). The states are bits
(``uint64`` words along ``y``), ``[vx, vy, x, y-word]``, stepped by :mod:`numba` kernels, 0.4 GB
a grid on a 50 s street. Along ``x`` the grid covers what a flight arriving before ``t_cap``
can reach (farther out, the way there and back alone takes ``t_cap``), so the bound is
``min(first arrival, t_cap)``.

Measured (``python -m ltima.training.evaluation.exact --reach``): on the 34 s slalom
``hard:2500010`` it proves no arrival before 24 s where eq. (16)'s branch and bound proved
18.6 s in 600 s (its best plan: 32 s), in 4-5 minutes on one core; cells half as wide across
the street gave the same 24 s at four times the memory. What is left between 24 and 32 s is
the relaxation's: the box where the model has a disc (both axes at full acceleration at once),
the obstacles checked at the samples and midpoints only, and the cells.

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

__all__ = ["ReachBound", "reach_bound", "MAX_WORDS", "SPREAD_CELLS"]

MAX_WORDS = 120_000_000
"""Most 64-cell words one grid may hold (960 MB; two are held)."""

SPREAD_CELLS = 3
"""Velocity cells of a half-step's change beyond the first step (``a dt / 2``): the cells are
``a dt / 6`` wide. Six across the street gave the same bound on a 34 s slalom, at four times
the memory."""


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


@numba.njit(cache=True)
def _spread_v(src, dst, k, live):
    """``dst[j] = OR_{|i - j| <= k} src[i]`` along axis 0 (a velocity axis; the other one is
    spread through transposed views, :func:`_spread`)."""
    n0, n1, nx, nw = src.shape
    dst[:] = 0
    for j in range(n0):
        for i in range(max(0, j - k), min(n0, j + k + 1)):
            for j1 in range(n1):
                if live[i, j1]:
                    for x in range(nx):
                        for w in range(nw):
                            dst[j, j1, x, w] |= src[i, j1, x, w]


def _spread(src: np.ndarray, dst: np.ndarray, k: int, live: np.ndarray, axis: int) -> np.ndarray:
    """Spread ``src`` into ``dst`` by ``k`` cells along velocity ``axis``; returns the slices
    that may now hold states."""
    if axis == 0:
        _spread_v(src, dst, k, live)
    else:
        _spread_v(src.transpose(1, 0, 2, 3), dst.transpose(1, 0, 2, 3), k, live.T)
    return _dilate(live, k, axis)


@numba.njit(cache=True)
def _shift_x(src, dst, j0, live):
    """Each velocity-x slice moved along x by its own velocity: ``+ (jx - j0) + {0, 1}`` cells."""
    nvx, nvy, nx = src.shape[0], src.shape[1], src.shape[2]
    dst[:] = 0
    for jx in range(nvx):
        off = jx - j0
        for jy in range(nvy):
            if not live[jx, jy]:
                continue
            for s in range(2):
                d = off + s
                lo, hi = max(0, -d), min(nx, nx - d)
                for x in range(lo, hi):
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
def _shift_y(src, dst, j0, ny, live):
    nvx, nvy, nx = src.shape[0], src.shape[1], src.shape[2]
    dst[:] = 0
    for jx in range(nvx):
        for jy in range(nvy):
            if not live[jx, jy]:
                continue
            off = jy - j0
            for x in range(nx):
                for s in range(2):
                    _shift_bits(src[jx, jy, x], dst[jx, jy, x], off + s, ny)


@numba.njit(cache=True)
def _shift_box(src, dst, dx0, dx1, dy0, dy1, ny):
    """``dst |= src`` moved by every ``(dx, dy)`` in the box, a slice ``[x, words]``."""
    nx = src.shape[0]
    for x in range(nx):
        empty = True
        for w in range(src.shape[1]):
            if src[x, w]:
                empty = False
        if empty:
            continue
        for dx in range(dx0, dx1 + 1):
            if 0 <= x + dx < nx:
                for dy in range(dy0, dy1 + 1):
                    _shift_bits(src[x], dst[x + dx], dy, ny)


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


def _dilate(live: np.ndarray, k: int, axis: int) -> np.ndarray:
    """Slices that a spread of ``k`` cells along ``axis`` can fill."""
    out = live.copy()
    n = live.shape[axis]
    for d in range(1, k + 1):
        if axis == 0:
            out[d:] |= live[:n - d]
            out[:n - d] |= live[d:]
        else:
            out[:, d:] |= live[:, :n - d]
            out[:, :n - d] |= live[:, d:]
    return out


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

    def __init__(self, vehicle: Vehicle, world: World, start: np.ndarray, t_cap: float) -> None:
        self.a = min(m.a_min for m in vehicle.modes)
        self.a0 = max(m.a_max for m in vehicle.modes)
        self.dt = vehicle.dt
        self.h_v = self.a * self.dt / (2 * SPREAD_CELLS)
        self.h_p = self.h_v * self.dt / 2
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

    def goal(self, world: World) -> np.ndarray:
        """Cells that meet the goal's closed disc (packed)."""
        g = np.asarray(world.goal, float)
        x = self.x_lo + self.h_p * np.arange(self.nx)
        y = self.y_lo + self.h_p * np.arange(self.ny)
        dx = np.maximum(np.maximum(x - g[0], g[0] - (x + self.h_p)), 0.0)
        dy = np.maximum(np.maximum(y - g[1], g[1] - (y + self.h_p)), 0.0)
        return _pack(dx[:, None] ** 2 + dy[None, :] ** 2 <= world.goal_radius ** 2 + 1e-9)


def _maneuver_exits(grid: _Grid, vehicle: Vehicle, state: np.ndarray, live: np.ndarray,
                    pending: dict, t: int) -> None:
    """Add the exit states of every maneuver a live cell may enter to ``pending[t + dT]``."""
    h, j0 = grid.h_v, grid.j0
    corners = np.array([[0, 0], [1, 0], [0, 1], [1, 1], [0.5, 0.5]])
    lo_v = (np.arange(grid.nv) - j0) * h  # per axis: each cell's lowest velocity,
    near1 = np.maximum(np.maximum(lo_v, -(lo_v + h)), 0.0)  # its smallest |v|
    far1 = np.maximum(np.abs(lo_v), np.abs(lo_v + h))  # and its largest
    near2 = np.hypot(near1[:, None], near1[None, :])
    far2 = np.hypot(far1[:, None], far1[None, :])
    for man in vehicle.maneuvers:
        lo_s, hi_s = man.v_in * (1 - man.speed_tolerance), man.v_in * (1 + man.speed_tolerance)
        arrive = t + int(round(man.duration / vehicle.dt))
        psi = np.deg2rad(man.dpsi_deg)
        c, s = math.cos(-psi), math.sin(-psi)  # heading change to the right
        reach = math.hypot(man.dx_h, man.dy_h)
        for jx, jy in zip(*np.nonzero(live & (near2 <= hi_s) & (far2 >= lo_s))):
            vs = np.array([lo_v[jx], lo_v[jy]]) + h * corners
            vs = vs[np.hypot(vs[:, 0], vs[:, 1]) > 1e-9]
            e = vs / np.hypot(vs[:, 0], vs[:, 1])[:, None]
            right = np.stack([e[:, 1], -e[:, 0]], axis=1)
            disp = man.dx_h * right + man.dy_h * e
            out = man.v_ex * np.stack([c * e[:, 0] - s * e[:, 1], s * e[:, 0] + c * e[:, 1]], 1)
            spread = h * math.sqrt(2.0) / max(float(near2[jx, jy]), h)  # heading range [rad]
            d_lo, d_hi = disp.min(0) - reach * spread, disp.max(0) + reach * spread
            o_lo, o_hi = out.min(0) - man.v_ex * spread, out.max(0) + man.v_ex * spread
            dx0, dx1 = int(math.floor(d_lo[0] / grid.h_p)), int(math.floor(d_hi[0] / grid.h_p)) + 1
            dy0, dy1 = int(math.floor(d_lo[1] / grid.h_p)), int(math.floor(d_hi[1] / grid.h_p)) + 1
            moved = np.zeros_like(state[jx, jy])
            _shift_box(state[jx, jy], moved, dx0, dx1, dy0, dy1, grid.ny)
            if not moved.any():
                continue
            box = pending.setdefault(arrive, {})
            for ox in range(grid.v_cell(o_lo[0]), grid.v_cell(o_hi[0]) + 1):
                for oy in range(grid.v_cell(o_lo[1]), grid.v_cell(o_hi[1]) + 1):
                    if 0 <= ox < grid.nv and 0 <= oy < grid.nv:
                        key = (ox, oy)
                        box[key] = box[key] | moved if key in box else moved.copy()


def reach_bound(vehicle: Vehicle, world: World, state: np.ndarray, t_cap: float,
                max_words: int = MAX_WORDS) -> ReachBound:
    """The first whole second at which the relaxation (module docstring) can be in the goal,
    or ``t_cap`` if it cannot before: no plan of eq. (16) from ``state`` arrives earlier."""
    if not vehicle.planar:
        raise ValueError("reach_bound takes planar vehicles only")
    band = world.geometry.band
    if not (math.isfinite(band[0]) and math.isfinite(band[1])):
        raise ValueError("reach_bound needs a street (a finite band of y)")
    if not (math.isfinite(t_cap) and t_cap > 0):
        raise ValueError(f"t_cap must be a positive number of seconds, got {t_cap}")
    t_start = time.perf_counter()
    x = np.asarray(state, float).reshape(-1)
    grid = _Grid(vehicle, world, x, t_cap)
    shape = (grid.nv, grid.nv, grid.nx, grid.nw)
    if int(np.prod(shape)) > max_words:
        raise ValueError(f"the grid {shape} has more than {max_words} words; lower t_cap")
    free, goal = grid.free(world), grid.goal(world)
    cur = np.zeros(shape, np.uint64)
    tmp = np.zeros(shape, np.uint64)
    live = np.zeros(shape[:2], np.bool_)
    jx, jy = grid.v_cell(x[3]), grid.v_cell(x[4])
    px, py = grid.x_cell(x[0]), grid.y_cell(x[1])
    cur[jx, jy, px, py // 64] = np.uint64(1) << np.uint64(py % 64)
    live[jx, jy] = True
    pending: dict[int, dict] = {}
    steps = int(math.floor(t_cap / vehicle.dt + 1e-9))
    first = int(math.ceil(0.5 * grid.a0 * grid.dt / grid.h_v - 1e-9))
    for t in range(steps):
        _maneuver_exits(grid, vehicle, cur, live, pending, t)
        k = first if t == 0 else SPREAD_CELLS
        # half-step A: the velocity spreads, then the position moves by the new velocity
        live = _spread(cur, tmp, k, live, 0)
        live = _spread(tmp, cur, k, live, 1)
        _shift_x(cur, tmp, grid.j0, live)
        _shift_y(tmp, cur, grid.j0, grid.ny, live)
        _mask(cur, free, live)
        # half-step B: the position moves by the midpoint's velocity, then the velocity spreads
        _shift_x(cur, tmp, grid.j0, live)
        _shift_y(tmp, cur, grid.j0, grid.ny, live)
        live = _spread(cur, tmp, k, live, 0)
        live = _spread(tmp, cur, k, live, 1)
        for (ox, oy), moved in pending.pop(t + 1, {}).items():
            cur[ox, oy] |= moved
            live[ox, oy] = True
        _mask(cur, free, live)
        if _meets(cur, goal, live):
            return ReachBound((t + 1) * vehicle.dt, True, shape, time.perf_counter() - t_start)
    return ReachBound(t_cap, False, shape, time.perf_counter() - t_start)
