"""The LTI-maneuver automaton (LTI-MA, paper section II.D): modes, maneuvers and one step.

No gymnasium. The environment and the MILP expert both read a :class:`Vehicle`; nothing physical
is defined anywhere else. Its steps run through :mod:`ltima_gym.kernel` on the arrays of
:attr:`Vehicle.packed`, as the environments' steps do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ltima_gym import kernel
from ltima_gym.maneuvers import HAMMERHEAD, SPLIT_S, Maneuver
from ltima_gym.modes import (
    CRUISE,
    HOVER,
    XCELL_CLIMB,
    ClimbDynamics,
    LTIMode,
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
        self._cache["packed"] = self._pack(mats)

    def _pack(self, mats: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, ...]:
        """The model as the arrays :mod:`ltima_gym.kernel` steps (its layouts)."""
        k = kernel
        modes = np.zeros((self.n_modes, k.MODE_COLS))
        for i, (m, (a, b)) in enumerate(zip(self.modes, mats)):
            modes[i, k.M_LO], modes[i, k.M_HI] = self._cache["ranges"][i]
            for r in range(3):  # per axis: apv, bp, avv, bv
                modes[i, k.M_AXES + 4 * r: k.M_AXES + 4 * r + 4] = (
                    a[r, 3 + r], b[r, r], a[3 + r, 3 + r], b[3 + r, r])
            alpha, beta, along = m.circles
            modes[i, [k.M_ALPHA, k.M_BETA, k.M_ALONG, k.M_AMAX, k.M_AMIN]] = (
                alpha, beta, float(along), m.a_max, m.a_min)
        params = np.zeros(k.PARAM_COLS)
        c = self.climb
        params[[k.P_VMAX, k.P_DT, k.P_VFLOOR, k.P_PLANAR, k.P_CR_MIN, k.P_CR_MAX, k.P_CA_MIN,
                k.P_CA_MAX]] = (self.v_max, self.dt, self.v_floor, float(self.planar),
                                c.climb_rate_min, c.climb_rate_max, c.climb_accel_min,
                                c.climb_accel_max)
        n_man = self.n_maneuvers
        j_max = max([m.n_samples for m in self.maneuvers], default=0)
        table = np.zeros((n_man, k.MAN_COLS))
        aff = np.zeros((n_man, 6, 7))
        path = np.zeros((n_man, j_max, 3, 6))
        for i, man in enumerate(self.maneuvers):
            table[i] = man.table_row()
            mat, vec = man.affine_map(self.planar)
            aff[i, :, :6], aff[i, :, 6] = mat, vec
            big, small = man.path_maps(self.planar)
            path[i, :, :, :5] = big[-1]  # padding repeats the last sample
            path[i, :, :, 5] = small[-1]
            path[i, :len(big), :, :5], path[i, :len(big), :, 5] = big, small
        return modes, params, table, aff, path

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
        mode = kernel.mode_of(self._cache["packed"][0], float(state[3]), float(state[4]))
        if mode < 0:
            raise ValueError(f"planar speed {math.hypot(state[3], state[4]):.4f} m/s lies in no "
                             f"LTI mode (ranges {[(m.v_min, m.v_max) for m in self.modes]})")
        return mode

    # -- one step of the automaton ------------------------------------------------------------
    @property
    def packed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(modes, params, maneuver table, affine maps, path maps)`` in the layouts of
        :mod:`ltima_gym.kernel`, which every step of this vehicle runs through."""
        return self._cache["packed"]

    def lti_step(self, state: np.ndarray, command: np.ndarray | tuple[float, ...]) -> LTIStep:
        """One LTI step of duration ``dt`` from ``state`` under velocity ``command`` (saturated)."""
        state = np.ascontiguousarray(state, dtype=float)
        if state.shape != (6,):
            raise ValueError(f"state must be 6 numbers [x, y, z, vx, vy, vz], got {state.shape}")
        cz = 0.0 if self.planar or len(command) < 3 else float(command[2])
        nxt, applied = np.empty(6), np.empty(3)
        modes, params = self._cache["packed"][:2]
        mode, scale = kernel.lti_step(modes, params, state, float(command[0]),
                                      float(command[1]), cz, nxt, applied)
        if mode < 0:
            raise ValueError(f"planar speed {math.hypot(state[3], state[4]):.4f} m/s lies in no "
                             f"LTI mode (ranges {[(m.v_min, m.v_max) for m in self.modes]})")
        return LTIStep(state=nxt, mode=mode, command=applied, scale=scale)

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
        vx, vy, vz = (float(v) for v in state[3:6])
        px, py = float(previous_velocity[0]), float(previous_velocity[1])
        return np.array([m.entry_ok(vx, vy, vz, px, py, self.dt) for m in self.maneuvers],
                        dtype=bool)

    def with_dt(self, dt: float) -> Vehicle:
        """The same vehicle discretised with another step ``dt`` [s]."""
        return Vehicle(self.modes, self.maneuvers, self.climb, self.v_max, dt, self.planar,
                       self.v_floor, self.speed_tolerance)


XCELL = Vehicle()
"""The paper's X-Cell model: hover and cruise (Table 2), split-S and hammerhead (Table 3)."""
