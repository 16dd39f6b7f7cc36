"""The LTI-maneuver automaton (LTI-MA, paper section II.D): modes, maneuvers and one step.

Pure numpy. The environment and the MILP expert both read a :class:`Vehicle`; nothing physical
is defined anywhere else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ltima_gym.maneuvers import HAMMERHEAD, SPLIT_S, Maneuver
from ltima_gym.modes import (
    CRUISE,
    HOVER,
    XCELL_CLIMB,
    ClimbDynamics,
    LTIMode,
    acceleration_scale,
    bilinear_discretize,
    continuous_matrices,
)

__all__ = ["Vehicle", "LTIStep", "XCELL"]


class LTIStep(NamedTuple):
    """Outcome of one LTI step of the automaton."""

    state: np.ndarray
    """Next state ``[x, y, z, vx, vy, vz]``."""
    mode: int
    """Index of the mode flown during the step."""
    command: np.ndarray
    """Velocity command actually applied ``[vx, vy, vz]`` after saturation [m/s]."""
    scale: float
    """Fraction of the requested velocity change that was applied (1 = not saturated)."""


@dataclass(frozen=True)
class Vehicle:
    """An LTI-MA: L velocity modes scheduled by planar speed, P maneuvers, shared climb channel.

    Command saturation (what the velocity controller does with an infeasible command):

    1. the planar command is scaled radially to ``|v_cmd| <= v_max`` (eq. 22) and the climb-rate
       command clipped to eq. (23a);
    2. among the modes whose speed range (eq. 21) holds the current speed, the one that needs the
       least saturation is flown; the requested planar acceleration ``(v+ - v) / dt`` is scaled
       toward zero until it lies in the mode's two-circle profile (eq. 24) and magnitude disc
       (eq. 32); the vertical acceleration is scaled into eq. (23b) on its own.

    The result is the command that produces the scaled velocity change, so ``x+ = A x + B u`` holds
    exactly for the reported command. Planar vehicles keep ``z = vz = 0``.
    """

    modes: tuple[LTIMode, ...] = (HOVER, CRUISE)
    maneuvers: tuple[Maneuver, ...] = (SPLIT_S, HAMMERHEAD)
    climb: ClimbDynamics = XCELL_CLIMB
    v_max: float = 20.0
    """Overall command bound of eq. (22) [m/s]."""
    dt: float = 1.0
    """Duration of one LTI step [s]."""
    planar: bool = True
    """Fly in the horizontal plane only, as the paper's scenarios do."""
    v_floor: float = 0.5
    """Below this planar speed the heading is undefined; see ``acceleration_scale`` [m/s]."""
    speed_tolerance: float = 1e-6
    """Slack on the mode speed ranges when scheduling a mode [m/s]."""
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        if not self.modes:
            raise ValueError("Vehicle needs at least one LTI mode")
        names = [m.name for m in self.modes] + [m.name for m in self.maneuvers]
        if len(set(names)) != len(names):
            raise ValueError(f"mode and maneuver names must be unique, got {names}")
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {self.dt}")
        if not (math.isfinite(self.v_max) and self.v_max > 0):
            raise ValueError(f"v_max must be a positive speed, got {self.v_max}")
        ordered = sorted(self.modes, key=lambda m: m.v_min)
        if ordered[0].v_min > 0:
            raise ValueError(f"the slowest mode must start at 0 m/s, {ordered[0].name} starts at "
                             f"{ordered[0].v_min}")
        for lo, hi in zip(ordered, ordered[1:]):
            if hi.v_min > lo.v_max:
                raise ValueError(f"speeds between {lo.name} (v_max {lo.v_max}) and {hi.name} "
                                 f"(v_min {hi.v_min}) belong to no mode")
        top = max(m.v_max for m in self.modes)
        if top < self.v_max:
            raise ValueError(f"v_max ({self.v_max}) exceeds the fastest mode's v_max ({top})")
        for m in self.maneuvers:
            for speed, what in ((m.v_in, "entry"), (m.v_ex, "exit")):
                if speed > self.v_max:
                    raise ValueError(f"{m.name}: {what} speed {speed} exceeds v_max {self.v_max}")
        mats = [bilinear_discretize(*continuous_matrices(m, self.climb), self.dt)
                for m in self.modes]
        self._cache["A"] = tuple(a for a, _ in mats)
        self._cache["B"] = tuple(b for _, b in mats)
        tol = self.speed_tolerance
        self._cache["ranges"] = tuple((m.v_min - tol, m.v_max + tol) for m in self.modes)
        # eq. (20) is decoupled per axis: p+ = p + apv v + bp u, v+ = avv v + bv u
        for a, b in mats:  # the per-axis form below relies on it
            mask = np.zeros((6, 6), dtype=bool)
            for r in range(3):
                mask[[r, r, 3 + r], [r, 3 + r, 3 + r]] = True
            if np.any(a[~mask]) or np.any(b[~np.vstack([np.eye(3), np.eye(3)]).astype(bool)]):
                raise ValueError("the LTI model must be decoupled per axis (eq. 20)")
        self._cache["axes"] = tuple(
            tuple((float(a[r, 3 + r]), float(b[r, r]), float(a[3 + r, 3 + r]), float(b[3 + r, r]))
                  for r in range(3)) for a, b in mats)

    # -- model data ---------------------------------------------------------------------------
    @property
    def n_modes(self) -> int:
        return len(self.modes)

    @property
    def n_maneuvers(self) -> int:
        return len(self.maneuvers)

    def A(self, mode: int) -> np.ndarray:
        """Discrete state matrix of mode ``mode`` (eq. 26)."""
        return self._cache["A"][mode]

    def B(self, mode: int) -> np.ndarray:
        """Discrete input matrix of mode ``mode`` (eq. 26)."""
        return self._cache["B"][mode]

    def maneuver_index(self, name: str) -> int:
        for i, m in enumerate(self.maneuvers):
            if m.name == name:
                return i
        raise KeyError(f"no maneuver {name!r}; the library has {[m.name for m in self.maneuvers]}")

    def applicable_modes(self, speed: float) -> tuple[int, ...]:
        """Indices of the modes whose speed range (eq. 21) holds ``speed`` [m/s]."""
        return tuple([i for i, (lo, hi) in enumerate(self._cache["ranges"]) if lo <= speed <= hi])

    def mode_of(self, state: np.ndarray) -> int:
        """The mode scheduled at ``state``: the slowest one whose speed range holds the speed."""
        speed = math.hypot(float(state[3]), float(state[4]))
        modes = self.applicable_modes(speed)
        if not modes:
            raise ValueError(f"planar speed {speed:.4f} m/s lies in no LTI mode "
                             f"(ranges {[(m.v_min, m.v_max) for m in self.modes]})")
        return modes[0]

    # -- one step of the automaton ------------------------------------------------------------
    def lti_step(self, state: np.ndarray, command: np.ndarray | tuple[float, ...]) -> LTIStep:
        """One LTI step of duration ``dt`` from ``state`` under velocity ``command`` (saturated)."""
        px, py, pz, vx, vy, vz = state.tolist() if isinstance(state, np.ndarray) else state
        cx, cy = float(command[0]), float(command[1])
        cz = 0.0 if self.planar or len(command) < 3 else float(command[2])
        norm = math.hypot(cx, cy)
        if norm > self.v_max:
            cx, cy = cx * self.v_max / norm, cy * self.v_max / norm
        climb = self.climb
        cz = min(max(cz, climb.climb_rate_min), climb.climb_rate_max)
        speed = math.hypot(vx, vy)
        modes = self.applicable_modes(speed)
        if not modes:
            raise ValueError(f"planar speed {speed:.4f} m/s lies in no LTI mode")
        coefs = self._cache["axes"]
        best, best_scale = modes[0], -1.0
        for i in modes:
            (_, _, avx, bvx), (_, _, avy, bvy), _ = coefs[i]
            ax = ((avx - 1.0) * vx + bvx * cx) / self.dt
            ay = ((avy - 1.0) * vy + bvy * cy) / self.dt
            s = acceleration_scale(self.modes[i], vx, vy, ax, ay, self.v_floor)
            if s > best_scale:
                best, best_scale = i, s
        (apx, bpx, avx, bvx), (apy, bpy, avy, bvy), (apz, bpz, avz, bvz) = coefs[best]
        if best_scale < 1.0:
            # command that yields v+ = v + s (v+_req - v): u = v (1 - a)(1 - s) / b + s u_req
            cx = (1.0 - best_scale) * (1.0 - avx) * vx / bvx + best_scale * cx
            cy = (1.0 - best_scale) * (1.0 - avy) * vy / bvy + best_scale * cy
        az = ((avz - 1.0) * vz + bvz * cz) / self.dt
        if az > climb.climb_accel_max or az < climb.climb_accel_min:
            s = (climb.climb_accel_max if az > 0 else climb.climb_accel_min) / az
            cz = (1.0 - s) * (1.0 - avz) * vz / bvz + s * cz
        if self.planar:
            nxt = (px + apx * vx + bpx * cx, py + apy * vy + bpy * cy, 0.0,
                   avx * vx + bvx * cx, avy * vy + bvy * cy, 0.0)
        else:
            nxt = (px + apx * vx + bpx * cx, py + apy * vy + bpy * cy, pz + apz * vz + bpz * cz,
                   avx * vx + bvx * cx, avy * vy + bvy * cy, avz * vz + bvz * cz)
        return LTIStep(state=np.array(nxt), mode=best, command=np.array((cx, cy, cz)),
                       scale=best_scale)

    def maneuver_step(self, state: np.ndarray, maneuver: int) -> np.ndarray:
        """Exit state of maneuver ``maneuver`` entered at ``state`` (eq. 33)."""
        mat, vec = self.maneuvers[maneuver].affine_map(self.planar)
        return mat @ state + vec

    def maneuver_path(self, state: np.ndarray, maneuver: int) -> np.ndarray:
        """``(J + 2, 3)`` positions along the maneuver: entry, the J samples of eq. (37), exit."""
        big, small = self.maneuvers[maneuver].path_maps(self.planar)
        inner = big @ state[:5] + small
        exit_state = self.maneuver_step(state, maneuver)
        return np.vstack([state[:3], inner, exit_state[:3]])

    def entry_violation(
        self, state: np.ndarray, previous_velocity: np.ndarray, maneuver: int
    ) -> str | None:
        """Why ``maneuver`` cannot start at ``state`` (eq. 34-35), or None if it can."""
        return self.maneuvers[maneuver].entry_violation(state[3:6], previous_velocity, self.dt)

    def available_maneuvers(self, state: np.ndarray, previous_velocity: np.ndarray) -> np.ndarray:
        """Boolean mask over the library: which maneuvers' entry conditions hold now."""
        return np.array(self.available_list(state, previous_velocity), dtype=bool)

    def available_list(self, state: np.ndarray, previous_velocity: np.ndarray) -> list[bool]:
        """``available_maneuvers`` as a plain list (the environment's hot path)."""
        vx, vy, vz = state[3:6].tolist()
        px, py = previous_velocity[:2].tolist()
        return [m.entry_ok(vx, vy, vz, px, py, self.dt) for m in self.maneuvers]

    def with_dt(self, dt: float) -> Vehicle:
        """The same vehicle discretised with another step ``dt`` [s]."""
        return Vehicle(self.modes, self.maneuvers, self.climb, self.v_max, dt, self.planar,
                       self.v_floor, self.speed_tolerance)


XCELL = Vehicle()
"""The paper's X-Cell model: hover and cruise (Table 2), split-S and hammerhead (Table 3)."""
