"""The per-step computations of the LTI-MA, compiled: one source for every step of the model.

Plain Python on floats and numpy arrays, compiled by numba (``NUMBA_DISABLE_JIT=1`` runs the
same code as Python, for debugging). :class:`~ltima_gym.vehicle.Vehicle`,
:class:`~ltima_gym.world.GeometryCache`, :class:`~ltima_gym.env.LTIMAEnv` and
:class:`~ltima_gym.vector.LTIMAVectorEnv` all call these functions; none of them steps the model
another way. The model's data arrive packed into arrays by ``Vehicle.packed`` and
``World.packed`` in the layouts below (the column constants are the only coupling).

Geometry. Boxes are open: a path may touch a face. A line ``o + t d`` is inside box ``k`` for
``enter < t < leave`` (slab test); a zero component of ``d`` inverts to ``INV_ZERO``, which makes a
line parallel to a slab inside it exactly when its origin lies strictly between the faces
(components smaller than ``1 / INV_ZERO`` count as zero).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "INV_ZERO",
    "OBS_BOUND",
    "acceleration_scale",
    "mode_of",
    "lti_step",
    "entry_ok",
    "maneuver_step",
    "segment_hits",
    "segments_hit",
    "path_hits",
    "path_reaches",
    "point_clearance",
    "ray_ranges",
    "observe",
    "env_step",
    "vector_step",
    "step_then_brake",
]

INV_ZERO = 1e200
"""What a zero direction component inverts to in the slab test."""

# -- packed vehicle -------------------------------------------------------------------------------
# modes (L, MODE_COLS): speed range, per-axis (x, y, z) coefficients of eq. (26) in the form
# p+ = p + apv v + bp u, v+ = avv v + bv u, the two-circle profile (eq. 24-25) and discs (eq. 32).
M_LO, M_HI = 0, 1
M_AXES = 2  # M_AXES + 4 r + (0 apv, 1 bp, 2 avv, 3 bv) for axis r
M_ALPHA, M_BETA, M_ALONG, M_AMAX, M_AMIN = 14, 15, 16, 17, 18
MODE_COLS = 19
# params (PARAM_COLS,)
P_VMAX, P_DT, P_VFLOOR, P_PLANAR, P_CR_MIN, P_CR_MAX, P_CA_MIN, P_CA_MAX = range(8)
PARAM_COLS = 8
# maneuver table (P, MAN_COLS); affine maps (P, 6, 7) = [C | d] of eq. (33); path maps
# (P, J_max, 3, 6) = [P | p] of eq. (37), padded by repeating the last sample.
MN_VIN, MN_SPEED_TOL, MN_ACCEL_TOL, MN_CLIMB_TOL, MN_DURATION, MN_NPATH = range(6)
MAN_COLS = 6

# -- packed world ---------------------------------------------------------------------------------
# boxes (BOX_SETS, n, 3): the enlarged boxes shrunk by the contact tolerance (margin), the raw
# boxes shrunk by it (contact), the raw boxes (clearance).
B_MARGIN_LO, B_MARGIN_HI, B_CONTACT_LO, B_CONTACT_HI, B_RAW_LO, B_RAW_HI = range(6)
BOX_SETS = 6
# scalars (WORLD_COLS,): street bands y_lo, y_hi (+-inf without a street; margin and contact
# widened by the contact tolerance), goal, radius^2
W_MARGIN_BAND, W_CONTACT_BAND, W_RAW_BAND = 0, 2, 4
W_GOAL, W_GOAL_R2 = 6, 9
WORLD_COLS = 10

_jit = njit(cache=True, nogil=True)


# -- the vehicle ----------------------------------------------------------------------------------
@_jit
def _disc_exit(ax: float, ay: float, cx: float, cy: float, radius: float) -> float:
    """Largest ``s >= 0`` with ``|s a - c| <= radius``, for a disc that contains the origin."""
    aa = ax * ax + ay * ay
    ac = ax * cx + ay * cy
    disc = ac * ac - aa * (cx * cx + cy * cy - radius * radius)
    return (ac + math.sqrt(max(disc, 0.0))) / aa


@_jit
def acceleration_scale(alpha: float, beta: float, along: bool, a_max: float, a_min: float,
                       vx: float, vy: float, ax: float, ay: float, v_floor: float) -> float:
    """Largest ``s`` in ``[0, 1]`` with ``s a`` inside eq. (24) and (32) at velocity ``v``.

    Every admissible set is a disc containing the origin, so the saturation is closed form and
    keeps the direction. Below ``v_floor`` the heading is undefined: the disc of radius ``a_min``.
    """
    if ax == 0.0 and ay == 0.0:
        return 1.0
    speed = math.hypot(vx, vy)
    if speed < v_floor:
        return min(1.0, _disc_exit(ax, ay, 0.0, 0.0, a_min))
    if along:
        ex, ey = vx / speed, vy / speed
    else:
        ex, ey = -vy / speed, vx / speed
    cx, cy = alpha * ex, alpha * ey
    return min(1.0, _disc_exit(ax, ay, cx, cy, beta), _disc_exit(ax, ay, -cx, -cy, beta),
               _disc_exit(ax, ay, 0.0, 0.0, a_max))


@_jit
def mode_of(modes: np.ndarray, vx: float, vy: float) -> int:
    """First mode (the slowest) whose speed range holds the planar speed; -1 if none."""
    speed = math.hypot(vx, vy)
    for i in range(modes.shape[0]):
        if modes[i, M_LO] <= speed <= modes[i, M_HI]:
            return i
    return -1


@_jit
def lti_step(modes: np.ndarray, params: np.ndarray, state: np.ndarray, cx: float, cy: float,
             cz: float, out_state: np.ndarray, out_command: np.ndarray) -> tuple[int, float]:
    """One LTI step (eq. 26) under a saturated command; writes the next state and the command.

    Returns ``(mode flown, scale)``, ``mode = -1`` when the speed lies in no mode. The rule is
    :class:`~ltima_gym.vehicle.Vehicle`'s: radial ``v_max`` and climb-rate clips, then the mode
    needing the least scaling of the requested acceleration, then eq. (23b) on the climb axis.
    """
    v_max, dt, v_floor = params[P_VMAX], params[P_DT], params[P_VFLOOR]
    planar = params[P_PLANAR] != 0.0
    px, py, pz, vx, vy, vz = state[0], state[1], state[2], state[3], state[4], state[5]
    if planar:
        cz = 0.0
    norm = math.hypot(cx, cy)
    if norm > v_max:
        cx, cy = cx * v_max / norm, cy * v_max / norm
    cz = min(max(cz, params[P_CR_MIN]), params[P_CR_MAX])
    speed = math.hypot(vx, vy)
    best, best_scale = -1, -1.0
    for i in range(modes.shape[0]):
        m = modes[i]
        if not (m[M_LO] <= speed <= m[M_HI]):
            continue
        ax = ((m[M_AXES + 2] - 1.0) * vx + m[M_AXES + 3] * cx) / dt
        ay = ((m[M_AXES + 6] - 1.0) * vy + m[M_AXES + 7] * cy) / dt
        s = acceleration_scale(m[M_ALPHA], m[M_BETA], m[M_ALONG] != 0.0, m[M_AMAX], m[M_AMIN],
                               vx, vy, ax, ay, v_floor)
        if s > best_scale:
            best, best_scale = i, s
    if best < 0:
        return -1, 0.0
    m = modes[best]
    apx, bpx, avx, bvx = m[M_AXES], m[M_AXES + 1], m[M_AXES + 2], m[M_AXES + 3]
    apy, bpy, avy, bvy = m[M_AXES + 4], m[M_AXES + 5], m[M_AXES + 6], m[M_AXES + 7]
    apz, bpz, avz, bvz = m[M_AXES + 8], m[M_AXES + 9], m[M_AXES + 10], m[M_AXES + 11]
    if best_scale < 1.0:
        # the command that yields v+ = v + s (v+_req - v): u = v (1 - a)(1 - s) / b + s u_req
        cx = (1.0 - best_scale) * (1.0 - avx) * vx / bvx + best_scale * cx
        cy = (1.0 - best_scale) * (1.0 - avy) * vy / bvy + best_scale * cy
    az = ((avz - 1.0) * vz + bvz * cz) / dt
    if az > params[P_CA_MAX] or az < params[P_CA_MIN]:
        s = (params[P_CA_MAX] if az > 0 else params[P_CA_MIN]) / az
        cz = (1.0 - s) * (1.0 - avz) * vz / bvz + s * cz
    out_state[0] = px + apx * vx + bpx * cx
    out_state[1] = py + apy * vy + bpy * cy
    out_state[3] = avx * vx + bvx * cx
    out_state[4] = avy * vy + bvy * cy
    if planar:
        out_state[2] = 0.0
        out_state[5] = 0.0
    else:
        out_state[2] = pz + apz * vz + bpz * cz
        out_state[5] = avz * vz + bvz * cz
    out_command[0], out_command[1], out_command[2] = cx, cy, cz
    return best, best_scale


@_jit
def entry_ok(man: np.ndarray, vx: float, vy: float, vz: float, prev_vx: float, prev_vy: float,
             dt: float) -> bool:
    """Eq. (34)-(35) within the tolerances of maneuver row ``man`` (of the maneuver table)."""
    v_in = man[MN_VIN]
    return (abs(math.hypot(vx, vy) - v_in) <= man[MN_SPEED_TOL] * v_in
            and math.hypot(vx - prev_vx, vy - prev_vy) <= man[MN_ACCEL_TOL] * dt
            and abs(vz) <= man[MN_CLIMB_TOL])


@_jit
def maneuver_step(aff: np.ndarray, path_map: np.ndarray, n_path: int, state: np.ndarray,
                  out_state: np.ndarray, out_path: np.ndarray) -> None:
    """Exit state (eq. 33) and the ``n_path`` path points (entry, eq. 37 samples, exit)."""
    for r in range(6):
        acc = aff[r, 6]
        for c in range(6):
            acc += aff[r, c] * state[c]
        out_state[r] = acc
    for r in range(3):
        out_path[0, r] = state[r]
        out_path[n_path - 1, r] = out_state[r]
    for j in range(n_path - 2):
        for r in range(3):
            acc = path_map[j, r, 5]
            for c in range(5):
                acc += path_map[j, r, c] * state[c]
            out_path[j + 1, r] = acc


# -- the world ------------------------------------------------------------------------------------
@_jit
def _inverse(d: float) -> float:
    """``1 / d``; components below ``1 / INV_ZERO`` count as zero (so no product is inf * 0)."""
    return 1.0 / d if abs(d) > 1.0 / INV_ZERO else INV_ZERO


@_jit
def _slab(lo: np.ndarray, hi: np.ndarray, k: int, o0: float, o1: float, o2: float, i0: float,
          i1: float, i2: float) -> tuple[float, float]:
    """``(enter, leave)`` of the line ``o + t / i`` through box ``k``."""
    t1, t2 = (lo[k, 0] - o0) * i0, (hi[k, 0] - o0) * i0
    enter, leave = min(t1, t2), max(t1, t2)
    t1, t2 = (lo[k, 1] - o1) * i1, (hi[k, 1] - o1) * i1
    enter, leave = max(enter, min(t1, t2)), min(leave, max(t1, t2))
    t1, t2 = (lo[k, 2] - o2) * i2, (hi[k, 2] - o2) * i2
    return max(enter, min(t1, t2)), min(leave, max(t1, t2))


@_jit
def segment_hits(lo: np.ndarray, hi: np.ndarray, y_lo: float, y_hi: float, a0: float, a1: float,
                 a2: float, b0: float, b1: float, b2: float) -> bool:
    """Does the segment ``a -> b`` enter an open box ``(lo[k], hi[k])`` or leave the street band
    ``y_lo <= y <= y_hi``? (The band is convex, so its end points decide.)"""
    if not (y_lo <= a1 <= y_hi and y_lo <= b1 <= y_hi):
        return True
    i0, i1, i2 = _inverse(b0 - a0), _inverse(b1 - a1), _inverse(b2 - a2)
    for k in range(lo.shape[0]):
        enter, leave = _slab(lo, hi, k, a0, a1, a2, i0, i1, i2)
        if max(enter, 0.0) < min(leave, 1.0):
            return True
    return False


@_jit
def path_hits(lo: np.ndarray, hi: np.ndarray, y_lo: float, y_hi: float, path: np.ndarray,
              n: int) -> bool:
    """:func:`segment_hits` along the polyline through ``path[:n]``."""
    if n == 1:
        return segment_hits(lo, hi, y_lo, y_hi, path[0, 0], path[0, 1], path[0, 2],
                            path[0, 0], path[0, 1], path[0, 2])
    for s in range(n - 1):
        if segment_hits(lo, hi, y_lo, y_hi, path[s, 0], path[s, 1], path[s, 2],
                        path[s + 1, 0], path[s + 1, 1], path[s + 1, 2]):
            return True
    return False


@_jit
def segments_hit(lo: np.ndarray, hi: np.ndarray, y_lo: float, y_hi: float, p0: np.ndarray,
                 p1: np.ndarray, out: np.ndarray) -> None:
    """:func:`segment_hits` for each segment ``p0[s] -> p1[s]``, into ``out[s]``."""
    for s in range(p0.shape[0]):
        out[s] = segment_hits(lo, hi, y_lo, y_hi, p0[s, 0], p0[s, 1], p0[s, 2], p1[s, 0],
                              p1[s, 1], p1[s, 2])


@_jit
def path_reaches(gx: float, gy: float, gz: float, r2: float, path: np.ndarray, n: int) -> bool:
    """Does the polyline through ``path[:n]`` pass within ``sqrt(r2)`` of the goal?"""
    for s in range(max(n - 1, 1)):
        e = min(s + 1, n - 1)
        ax, ay, az = path[s, 0], path[s, 1], path[s, 2]
        dx, dy, dz = path[e, 0] - ax, path[e, 1] - ay, path[e, 2] - az
        rx, ry, rz = gx - ax, gy - ay, gz - az
        dd = dx * dx + dy * dy + dz * dz
        f = 0.0 if dd == 0.0 else min(max((rx * dx + ry * dy + rz * dz) / dd, 0.0), 1.0)
        cx, cy, cz = rx - f * dx, ry - f * dy, rz - f * dz
        if cx * cx + cy * cy + cz * cz <= r2:
            return True
    return False


@_jit
def point_clearance(lo: np.ndarray, hi: np.ndarray, y_lo: float, y_hi: float, p0: float,
                    p1: float, p2: float) -> float:
    """Distance from ``p`` to the nearest box or band edge; minus the depth inside a box."""
    best = min(p1 - y_lo, y_hi - p1)
    nearest, depth = math.inf, -math.inf
    for k in range(lo.shape[0]):
        o0 = max(lo[k, 0] - p0, p0 - hi[k, 0], 0.0)
        o1 = max(lo[k, 1] - p1, p1 - hi[k, 1], 0.0)
        o2 = max(lo[k, 2] - p2, p2 - hi[k, 2], 0.0)
        d2 = o0 * o0 + o1 * o1 + o2 * o2
        if d2 == 0.0:
            depth = max(depth, min(p0 - lo[k, 0], hi[k, 0] - p0, p1 - lo[k, 1], hi[k, 1] - p1,
                                   p2 - lo[k, 2], hi[k, 2] - p2))
        nearest = min(nearest, d2)
    if nearest == 0.0:
        return min(best, -depth)
    return min(best, math.sqrt(nearest))


@_jit
def ray_ranges(lo: np.ndarray, hi: np.ndarray, y_lo: float, y_hi: float, p0: float, p1: float,
               p2: float, ray_inv: np.ndarray, max_range: float, out: np.ndarray) -> None:
    """Distance from ``p`` along each ray (``ray_inv`` = inverse directions, ``(K, 3)``) to the
    boxes and the band edges, clipped to ``[0, max_range]`` (0 inside a box or off the band)."""
    outside = not (y_lo <= p1 <= y_hi)
    for r in range(ray_inv.shape[0]):
        if outside:
            out[r] = 0.0
            continue
        i0, i1, i2 = ray_inv[r, 0], ray_inv[r, 1], ray_inv[r, 2]
        best = max((y_hi - p1) * i1, (y_lo - p1) * i1)
        for k in range(lo.shape[0]):
            enter, leave = _slab(lo, hi, k, p0, p1, p2, i0, i1, i2)
            if enter < leave and leave > 0.0 and enter < best:
                best = enter
        out[r] = min(max(best, 0.0), max_range)


# -- the environment ------------------------------------------------------------------------------
OBS_BOUND = 1.0e4
"""Every observation entry lies in ``[-OBS_BOUND, OBS_BOUND]``."""


@_jit
def _clip(x: float) -> float:
    return min(max(x, -OBS_BOUND), OBS_BOUND)


@_jit
def observe(modes: np.ndarray, params: np.ndarray, mtab: np.ndarray, boxes: np.ndarray,
            world: np.ndarray, ray_inv: np.ndarray, ray_range: float, state: np.ndarray,
            prev_v: np.ndarray, obs: np.ndarray) -> tuple[int, float]:
    """Fill the observation (the table of :class:`~ltima_gym.env.LTIMAEnv`).

    Returns ``(mode scheduled, clearance)``; the clearance is to the raw obstacles and walls.
    """
    d = 2 if params[P_PLANAR] != 0.0 else 3
    gx, gy, gz = world[W_GOAL], world[W_GOAL + 1], world[W_GOAL + 2]
    rx, ry, rz = gx - state[0], gy - state[1], gz - state[2]
    i = 0
    for a in range(d):
        obs[i] = state[3 + a]
        i += 1
    obs[i] = math.hypot(state[3], state[4])
    i += 1
    obs[i], obs[i + 1] = _clip(rx), _clip(ry)
    i += 2
    if d == 3:
        obs[i] = _clip(rz)
        i += 1
    obs[i] = min(math.sqrt(rx * rx + ry * ry + rz * rz), OBS_BOUND)
    i += 1
    for a in range(d):
        obs[i] = prev_v[a]
        i += 1
    mode = mode_of(modes, state[3], state[4])
    for m in range(modes.shape[0]):
        obs[i] = 1.0 if m == mode else 0.0
        i += 1
    dt = params[P_DT]
    for m in range(mtab.shape[0]):
        ok = entry_ok(mtab[m], state[3], state[4], state[5], prev_v[0], prev_v[1], dt)
        obs[i] = 1.0 if ok else 0.0
        i += 1
    k = ray_inv.shape[0]
    ray_ranges(boxes[B_MARGIN_LO], boxes[B_MARGIN_HI], world[W_MARGIN_BAND],
               world[W_MARGIN_BAND + 1],
               state[0], state[1], state[2], ray_inv, min(ray_range, OBS_BOUND), obs[i:i + k])
    clearance = point_clearance(boxes[B_RAW_LO], boxes[B_RAW_HI], world[W_RAW_BAND],
                                world[W_RAW_BAND + 1], state[0], state[1], state[2])
    return mode, float(clearance)  # a Python float under NUMBA_DISABLE_JIT too


@_jit
def env_step(modes: np.ndarray, params: np.ndarray, mtab: np.ndarray, maff: np.ndarray,
             mpath: np.ndarray, boxes: np.ndarray, world: np.ndarray, ray_inv: np.ndarray,
             ray_range: float, contact: bool, state: np.ndarray, prev_v: np.ndarray,
             maneuver: int, cx: float, cy: float, cz: float, nxt: np.ndarray,
             command: np.ndarray, path: np.ndarray, obs: np.ndarray
             ) -> tuple[int, float, int, int, float, bool, bool, bool, float, float]:
    """One step of the environment: the automaton, collision, arrival and the new observation.

    ``maneuver`` is 0 (LTI step) or 1 + the library index. Writes ``nxt``, ``command`` (the
    applied command; unchanged for a maneuver), ``path[:n_path]`` and ``obs``. Returns
    ``(mode flown, scale, executed maneuver or -1, n_path, duration, margin hit, collided,
    arrived, goal distance after, clearance after)``; ``mode flown = -1`` when the speed lies in
    no mode (nothing else is then meaningful).
    """
    dt = params[P_DT]
    executed = -1
    if maneuver > 0:
        m = maneuver - 1
        if entry_ok(mtab[m], state[3], state[4], state[5], prev_v[0], prev_v[1], dt):
            executed = m
    if executed < 0:
        flown, scale = lti_step(modes, params, state, cx, cy, cz, nxt, command)
        if flown < 0:
            return -1, 0.0, -1, 0, 0.0, False, False, False, 0.0, 0.0
        n_path, duration = 2, dt
        for r in range(3):
            path[0, r], path[1, r] = state[r], nxt[r]
    else:
        flown, scale = mode_of(modes, state[3], state[4]), 1.0
        n_path, duration = int(mtab[executed, MN_NPATH]), mtab[executed, MN_DURATION]
        maneuver_step(maff[executed], mpath[executed], n_path, state, nxt, path)
    margin_hit = path_hits(boxes[B_MARGIN_LO], boxes[B_MARGIN_HI], world[W_MARGIN_BAND],
                           world[W_MARGIN_BAND + 1], path, n_path)
    if contact:
        collided = path_hits(boxes[B_CONTACT_LO], boxes[B_CONTACT_HI], world[W_CONTACT_BAND],
                             world[W_CONTACT_BAND + 1], path, n_path)
    else:
        collided = margin_hit
    arrived = (not collided) and path_reaches(world[W_GOAL], world[W_GOAL + 1],
                                              world[W_GOAL + 2], world[W_GOAL_R2], path, n_path)
    _, clearance = observe(modes, params, mtab, boxes, world, ray_inv, ray_range, nxt,
                           state[3:6], obs)
    rx, ry, rz = world[W_GOAL] - nxt[0], world[W_GOAL + 1] - nxt[1], world[W_GOAL + 2] - nxt[2]
    distance = math.sqrt(rx * rx + ry * ry + rz * rz)
    # float()/bool() are no-ops compiled; under NUMBA_DISABLE_JIT they turn numpy scalars into
    # the Python types the env returns (observe already returns clearance as a float).
    return (flown, float(scale), executed, n_path, float(duration), bool(margin_hit),
            bool(collided), bool(arrived), float(distance), clearance)


@_jit
def vector_step(modes: np.ndarray, params: np.ndarray, mtab: np.ndarray, maff: np.ndarray,
                mpath: np.ndarray, boxes: np.ndarray, counts: np.ndarray, world: np.ndarray,
                ray_inv: np.ndarray, ray_range: float, contact: bool, state: np.ndarray,
                prev_v: np.ndarray, maneuver: np.ndarray, cmd: np.ndarray, nxt: np.ndarray,
                obs: np.ndarray, out: np.ndarray) -> int:
    """:func:`env_step` for each env ``i`` of a batch (boxes ``[i, :, :counts[i]]``).

    ``out[i]`` receives ``(executed, duration, margin hit, collided, arrived, goal distance
    before, goal distance after)``. Returns the first env whose speed lies in no mode, or -1.
    """
    path = np.empty((mpath.shape[1] + 2, 3))
    command = np.empty(3)
    for i in range(state.shape[0]):
        w = world[i]
        r0, r1, r2 = w[W_GOAL] - state[i, 0], w[W_GOAL + 1] - state[i, 1], w[W_GOAL + 2] - state[i, 2]
        before = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        cz = cmd[i, 2] if cmd.shape[1] > 2 else 0.0
        res = env_step(modes, params, mtab, maff, mpath, boxes[i, :, :counts[i]], w, ray_inv,
                       ray_range, contact, state[i], prev_v[i], maneuver[i], cmd[i, 0],
                       cmd[i, 1], cz, nxt[i], command, path, obs[i])
        if res[0] < 0:
            return i
        out[i, 0], out[i, 1] = res[2], res[4]
        out[i, 2], out[i, 3], out[i, 4] = res[5], res[6], res[7]
        out[i, 5], out[i, 6] = before, res[8]
    return -1


BRAKE_STEPS = 40
"""Braking steps :func:`step_then_brake` flies at most before it calls the vehicle stopped."""
STOPPED_SPEED = 1e-3
"""Speed [m/s] below which braking counts as stopped (a hover that stays put)."""


@_jit
def step_then_brake(modes: np.ndarray, params: np.ndarray, mtab: np.ndarray, maff: np.ndarray,
                    mpath: np.ndarray, boxes: np.ndarray, world: np.ndarray, ray_inv: np.ndarray,
                    ray_range: float, state: np.ndarray, prev_v: np.ndarray, maneuver: int,
                    cx: float, cy: float, cz: float, path: np.ndarray, obs: np.ndarray) -> int:
    """Whether one step, then braking with a zero velocity command until stopped, stays out of
    every enlarged obstacle and wall: 1 it arrives on the way, 2 it stops safely, 0 it enters a
    margin (or does not stop within ``BRAKE_STEPS``). A safety filter's check: a state that can
    brake to hover inside the free space can stay safe indefinitely."""
    nxt, command = np.empty(6), np.empty(3)
    s, pv = state.copy(), prev_v.copy()
    m, ux, uy, uz = maneuver, cx, cy, cz
    for _ in range(BRAKE_STEPS + 1):
        res = env_step(modes, params, mtab, maff, mpath, boxes, world, ray_inv, ray_range, False,
                       s, pv, m, ux, uy, uz, nxt, command, path, obs)
        if res[0] < 0 or res[5]:
            return 0
        if res[7]:
            return 1
        pv[0], pv[1], pv[2] = s[3], s[4], s[5]
        s[:] = nxt
        if math.sqrt(s[3] * s[3] + s[4] * s[4] + s[5] * s[5]) < STOPPED_SPEED:
            return 2
        m, ux, uy, uz = 0, 0.0, 0.0, 0.0
    return 0
