"""Pre-programmed maneuvers as fixed-duration affine jumps of the state (paper section IV.B).

No gymnasium. A maneuver is given by body-frame parameters (Table 3) and turned into

* the affine exit map ``x+ = C x + d`` of eq. (33),
* ``J`` sample points along the flown path, affine in entry position and velocity, eq. (37),
* entry conditions (eq. 34-35) checked with stated tolerances.

Body-frame convention (Fig. 8). We read ``y_h`` as the forward axis and ``x_h`` as the axis to
the right, so ``gamma = atan2(-dx_h, dy_h)`` is the counter-clockwise angle from the entry velocity
to the displacement, and a positive ``dpsi`` is a turn to the right (``delta = -dpsi``). With this
reading the split-S ends 10 m ahead and 6.5 m to the right, so it fits the 20 m street of the
paper's
scenario 5 after a small turn, as the paper reports; with ``x_h`` forward it would end 10 m to the
side and could not.

Path model. The paper gives only the end points. Between them we take the cubic Hermite curve that
leaves with the entry velocity ``v_in`` and arrives with the exit velocity ``v_ex`` over the
duration ``dT`` (in the body frame, so it turns with the entry heading). A maneuver may instead be
given explicit body-frame samples through ``path_body``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ltima_gym import kernel

__all__ = ["Maneuver", "SPLIT_S", "HAMMERHEAD", "hermite_weights"]


def hermite_weights(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cubic Hermite basis ``(h00, h10, h01, h11)`` at fractions ``s`` of the maneuver."""
    s2, s3 = s * s, s * s * s
    return 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2


@dataclass(frozen=True)
class Maneuver:
    """One maneuver of the library (a row of the paper's Table 3)."""

    name: str
    dx_h: float
    """Displacement to the right of the entry heading [m]."""
    dy_h: float
    """Displacement along the entry heading [m]."""
    dz: float
    """Altitude change [m] (ignored in planar worlds, as in the paper)."""
    dpsi_deg: float
    """Heading change, positive to the right [deg]."""
    duration: float
    """Duration Delta T_m [s]."""
    v_in: float
    """Entry speed [m/s]."""
    v_ex: float
    """Exit speed [m/s]."""
    speed_tolerance: float = 0.03
    """Accepted relative deviation of the entry speed from ``v_in`` (eq. 34) [-]."""
    accel_tolerance: float = 0.05
    """Accepted planar acceleration over the step before entry (eq. 35) [m/s^2]."""
    climb_tolerance: float = 0.05
    """Accepted climb rate at entry (eq. 35) [m/s]."""
    n_samples: int = 3
    """Number J of path samples strictly between entry and exit (eq. 37)."""
    path_body: tuple[tuple[float, float, float], ...] | None = None
    """Optional explicit samples ``(right, forward, up)`` [m]; overrides the Hermite path."""
    _maps: dict = field(default_factory=dict, init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        def need(ok: bool, msg: str) -> None:
            if not ok:
                raise ValueError(f"Maneuver {self.name!r}: {msg}")

        for f in ("dx_h", "dy_h", "dz", "dpsi_deg", "duration", "v_in", "v_ex"):
            value = getattr(self, f)
            need(isinstance(value, (int, float)) and math.isfinite(value),
                 f"{f} must be a finite number, got {value!r}")
        need(self.duration > 0, f"duration must be > 0 s, got {self.duration}")
        need(self.v_in > 0 and self.v_ex > 0,
             f"v_in and v_ex must be > 0 m/s, got {self.v_in} and {self.v_ex}")
        need(math.hypot(self.dx_h, self.dy_h) > 0, "the planar displacement must not be zero")
        need(0 <= self.speed_tolerance < 0.5,
             f"speed_tolerance must be in [0, 0.5), got {self.speed_tolerance}")
        need(self.accel_tolerance >= 0 and self.climb_tolerance >= 0,
             "accel_tolerance and climb_tolerance must be >= 0")
        if self.path_body is not None:
            need(len(self.path_body) >= 1 and all(len(p) == 3 for p in self.path_body),
                 "path_body must be a non-empty sequence of (right, forward, up) triples")
            object.__setattr__(self, "n_samples", len(self.path_body))
        need(isinstance(self.n_samples, int) and self.n_samples >= 1,
             f"n_samples must be an integer >= 1, got {self.n_samples!r}")

    # -- eq. (33) constants -------------------------------------------------------------------
    @property
    def gamma(self) -> float:
        """Direction of the displacement relative to the entry velocity [rad], eq. (33)."""
        return math.atan2(-self.dx_h, self.dy_h)

    @property
    def delta(self) -> float:
        """Rotation of the velocity vector [rad]: ``-dpsi``."""
        return -math.radians(self.dpsi_deg)

    @property
    def c(self) -> float:
        """Displacement per unit entry speed [s]: ``|d_h| / v_in``."""
        return math.hypot(self.dx_h, self.dy_h) / self.v_in

    @property
    def d(self) -> float:
        """Speed ratio ``v_ex / v_in`` [-]."""
        return self.v_ex / self.v_in

    def affine_map(self, planar: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """``(C_m, d_m)`` of eq. (33): ``x_exit = C_m x_entry + d_m`` (``dz`` dropped if planar)."""
        key = ("map", planar)
        if key not in self._maps:
            cm, sg, cg = self.c, math.sin(self.gamma), math.cos(self.gamma)
            dm, sd, cd = self.d, math.sin(self.delta), math.cos(self.delta)
            mat = np.eye(6)
            mat[0, 3:5] = cm * cg, -cm * sg
            mat[1, 3:5] = cm * sg, cm * cg
            mat[3, 3:5] = dm * cd, -dm * sd
            mat[4, 3:5] = dm * sd, dm * cd
            vec = np.zeros(6)
            vec[2] = 0.0 if planar else self.dz
            self._maps[key] = (mat, vec)
        return self._maps[key]

    # -- eq. (37) path samples ----------------------------------------------------------------
    def body_samples(self) -> np.ndarray:
        """``(J, 3)`` body-frame samples ``(right, forward, up)`` strictly inside the maneuver."""
        if self.path_body is not None:
            return np.asarray(self.path_body, dtype=float)
        s = np.arange(1, self.n_samples + 1) / (self.n_samples + 1)
        _, h10, h01, h11 = hermite_weights(s)
        psi = math.radians(self.dpsi_deg)
        right = h01 * self.dx_h + h11 * self.duration * self.v_ex * math.sin(psi)
        fwd = (h10 * self.duration * self.v_in + h01 * self.dy_h
               + h11 * self.duration * self.v_ex * math.cos(psi))
        up = (3 * s * s - 2 * s ** 3) * self.dz
        return np.stack([right, fwd, up], axis=1)

    def path_maps(self, planar: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """``(P, p)`` of eq. (37): sample ``j`` is ``P[j] @ [x, y, z, vx, vy] + p[j]``.

        ``P`` has shape ``(J, 3, 5)`` and ``p`` shape ``(J, 3)``. Exact when the entry speed is
        ``v_in`` (the body frame is ``v / v_in``), which the entry condition guarantees to within
        ``speed_tolerance``.
        """
        key = ("path", planar)
        if key not in self._maps:
            samples = self.body_samples()
            n = len(samples)
            big = np.zeros((n, 3, 5))
            small = np.zeros((n, 3))
            for j, (r, f, u) in enumerate(samples):
                big[j, :, 0:3] = np.eye(3)
                # body (right, forward) -> inertial, with unit heading v / v_in
                big[j, 0, 3:5] = f / self.v_in, r / self.v_in
                big[j, 1, 3:5] = -r / self.v_in, f / self.v_in
                small[j, 2] = 0.0 if planar else u
            self._maps[key] = (big, small)
        return self._maps[key]

    # -- eq. (34)-(35) entry conditions -------------------------------------------------------
    def table_row(self) -> np.ndarray:
        """This maneuver's row of the packed maneuver table (layout in :mod:`ltima_gym.kernel`)."""
        if "row" not in self._maps:
            row = np.zeros(kernel.MAN_COLS)
            row[kernel.MN_VIN] = self.v_in
            row[kernel.MN_SPEED_TOL] = self.speed_tolerance
            row[kernel.MN_ACCEL_TOL] = self.accel_tolerance
            row[kernel.MN_CLIMB_TOL] = self.climb_tolerance
            row[kernel.MN_DURATION] = self.duration
            row[kernel.MN_NPATH] = self.n_samples + 2
            self._maps["row"] = row
        return self._maps["row"]

    def entry_ok(self, vx: float, vy: float, vz: float, prev_vx: float, prev_vy: float,
                 dt: float) -> bool:
        """Whether eq. (34)-(35) hold within the tolerances (the fast form of
        ``entry_violation``)."""
        return kernel.entry_ok(self.table_row(), float(vx), float(vy), float(vz),
                               float(prev_vx), float(prev_vy), float(dt))

    def entry_violation(
        self, velocity: np.ndarray, previous_velocity: np.ndarray, dt: float
    ) -> str | None:
        """Why the maneuver cannot start from ``velocity`` now, or None if it can.

        ``previous_velocity`` is the velocity one LTI step earlier: eq. (35) asks for zero
        acceleration over that step. Each condition holds within its stated tolerance.
        """
        vx, vy, vz = float(velocity[0]), float(velocity[1]), float(velocity[2])
        if self.entry_ok(vx, vy, vz, float(previous_velocity[0]), float(previous_velocity[1]), dt):
            return None
        speed = math.hypot(vx, vy)
        if abs(speed - self.v_in) > self.speed_tolerance * self.v_in:
            return (f"{self.name} needs entry speed {self.v_in:g} m/s "
                    f"(+-{100 * self.speed_tolerance:g}%), speed is {speed:.3f} m/s")
        accel = math.hypot(velocity[0] - previous_velocity[0],
                           velocity[1] - previous_velocity[1]) / dt
        if accel > self.accel_tolerance:
            return (f"{self.name} needs zero acceleration at entry "
                    f"(<= {self.accel_tolerance:g} m/s^2), it is {accel:.3f} m/s^2")
        return (f"{self.name} needs level flight at entry "
                f"(|vz| <= {self.climb_tolerance:g} m/s), vz is {vz:.3f} m/s")


SPLIT_S = Maneuver("split-S", dx_h=6.5, dy_h=10.0, dz=-30.0, dpsi_deg=180.0, duration=5.0,
                   v_in=15.0, v_ex=18.0)
"""Table 3, split-S: reversal with 30 m altitude loss, 15 -> 18 m/s in 5 s."""
HAMMERHEAD = Maneuver("hammerhead", dx_h=-20.0, dy_h=-6.0, dz=0.0, dpsi_deg=180.0, duration=7.0,
                      v_in=18.0, v_ex=18.0)
"""Table 3, hammerhead: reversal at constant altitude, 18 -> 18 m/s in 7 s."""
