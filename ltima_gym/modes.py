"""LTI velocity-control modes of the helicopter (paper section IV.A, eq. 19-32).

No gymnasium. Every quantity is SI: metres, seconds, m/s, m/s^2.

State ``x = [x, y, z, vx, vy, vz]`` (inertial, z up) and input ``u = [vx_cmd, vy_cmd, vz_cmd]``,
as in eq. (20).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ltima_gym import kernel

__all__ = [
    "LTIMode",
    "ClimbDynamics",
    "continuous_matrices",
    "bilinear_discretize",
    "acceleration_circles",
    "acceleration_scale",
    "HOVER",
    "CRUISE",
    "XCELL_CLIMB",
]


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


@dataclass(frozen=True)
class LTIMode:
    """One gain-scheduled velocity-control mode (a row of the paper's Table 2)."""

    name: str
    v_min: float
    """Lower bound of the planar speed in this mode, eq. (21) [m/s]."""
    v_max: float
    """Upper bound of the planar speed in this mode, eq. (21) [m/s]."""
    a_fwd_max: float
    """Largest acceleration along the velocity (forward) [m/s^2]."""
    a_lat_max: float
    """Largest acceleration across the velocity (lateral) [m/s^2]."""
    tau: float = 1.0
    """Time constant of the planar velocity loop, eq. (19) [s]."""
    k: float = 1.0
    """Gain of the planar velocity loop, eq. (19) [-]."""

    def __post_init__(self) -> None:
        for field in ("v_min", "v_max", "a_fwd_max", "a_lat_max", "tau", "k"):
            value = getattr(self, field)
            _require(
                isinstance(value, (int, float)) and math.isfinite(value),
                f"LTIMode {self.name!r}: {field} must be a finite number, got {value!r}",
            )
        _require(self.v_min >= 0.0, f"LTIMode {self.name!r}: v_min must be >= 0, got {self.v_min}")
        _require(
            self.v_max > self.v_min,
            f"LTIMode {self.name!r}: v_max ({self.v_max}) must exceed v_min ({self.v_min})",
        )
        _require(
            self.a_fwd_max > 0 and self.a_lat_max > 0,
            f"LTIMode {self.name!r}: a_fwd_max and a_lat_max must be > 0, "
            f"got {self.a_fwd_max} and {self.a_lat_max}",
        )
        _require(self.tau > 0, f"LTIMode {self.name!r}: tau must be > 0 s, got {self.tau}")
        _require(self.k > 0, f"LTIMode {self.name!r}: k must be > 0, got {self.k}")

    @functools.cached_property
    def circles(self) -> tuple[float, float, bool]:
        """``acceleration_circles(self)``, computed once."""
        return acceleration_circles(self)

    @property
    def a_max(self) -> float:
        """Magnitude bound of eq. (32): max(a_fwd_max, a_lat_max) [m/s^2]."""
        return max(self.a_fwd_max, self.a_lat_max)

    @property
    def a_min(self) -> float:
        """Radius of the direction-free disc used when the speed is too low to define a heading."""
        return min(self.a_fwd_max, self.a_lat_max)


@dataclass(frozen=True)
class ClimbDynamics:
    """The one climb/descent mode shared by all LTI modes (eq. 19 z-row, eq. 23).

    The paper gives no numbers for the vertical channel; the defaults are ours.
    """

    tau_z: float = 1.0
    """Time constant of the climb-rate loop [s]."""
    k_z: float = 1.0
    """Gain of the climb-rate loop [-]."""
    climb_rate_min: float = -3.0
    """Lowest climb-rate command (descent), eq. (23a) [m/s]."""
    climb_rate_max: float = 3.0
    """Highest climb-rate command, eq. (23a) [m/s]."""
    climb_accel_min: float = -2.0
    """Lowest vertical acceleration, eq. (23b) [m/s^2]."""
    climb_accel_max: float = 2.0
    """Highest vertical acceleration, eq. (23b) [m/s^2]."""

    def __post_init__(self) -> None:
        _require(self.tau_z > 0, f"ClimbDynamics: tau_z must be > 0 s, got {self.tau_z}")
        _require(self.k_z > 0, f"ClimbDynamics: k_z must be > 0, got {self.k_z}")
        _require(
            self.climb_rate_min <= 0.0 <= self.climb_rate_max,
            "ClimbDynamics: need climb_rate_min <= 0 <= climb_rate_max, "
            f"got [{self.climb_rate_min}, {self.climb_rate_max}]",
        )
        _require(
            self.climb_accel_min < 0.0 < self.climb_accel_max,
            "ClimbDynamics: need climb_accel_min < 0 < climb_accel_max, "
            f"got [{self.climb_accel_min}, {self.climb_accel_max}]",
        )


def continuous_matrices(mode: LTIMode, climb: ClimbDynamics) -> tuple[np.ndarray, np.ndarray]:
    """``(A_cl, B_cl)`` of eq. (20): decoupled first-order velocity loops, integrated to
    position."""
    a = np.zeros((6, 6))
    b = np.zeros((6, 3))
    a[0:3, 3:6] = np.eye(3)
    a[3, 3] = a[4, 4] = -1.0 / mode.tau
    a[5, 5] = -1.0 / climb.tau_z
    b[3, 0] = b[4, 1] = mode.k / mode.tau
    b[5, 2] = climb.k_z / climb.tau_z
    return a, b


def bilinear_discretize(
    a_cl: np.ndarray, b_cl: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear (Tustin) transform of eq. (26) with sample time ``dt`` [s].

    ``A = (I - dt/2 A_cl)^-1 (I + dt/2 A_cl)`` and ``B = (I - dt/2 A_cl)^-1 B_cl dt``. The paper
    prints ``B`` without the factor ``dt``, which its ``dt = 1 s`` hides; it is needed for ``B`` to
    have units of seconds. With ``tau = k = dt = 1`` each axis reads ``p+ = p + 2/3 v + 1/3 u`` and
    ``v+ = 1/3 v + 2/3 u``.
    """
    _require(math.isfinite(dt) and dt > 0, f"dt must be a positive number of seconds, got {dt}")
    n = a_cl.shape[0]
    left = np.linalg.inv(np.eye(n) - 0.5 * dt * a_cl)
    return left @ (np.eye(n) + 0.5 * dt * a_cl), left @ b_cl * dt


def acceleration_circles(mode: LTIMode) -> tuple[float, float, bool]:
    """``(alpha, beta, along_velocity)`` of the two-circle profile, eq. (24)-(25).

    The admissible planar acceleration is the intersection of two discs of radius ``beta`` centred
    at ``+-alpha e``. For ``a_fwd_max >= a_lat_max`` (the paper's cruise case) ``e`` is the unit
    normal ``v_perp / |v|`` and ``along_velocity`` is False. Otherwise (both X-Cell modes: 3 < 3.14
    and 3 < 3.49) the roles swap: ``e = v / |v|`` and ``along_velocity`` is True. Either way the
    lens reaches exactly ``a_fwd_max`` along ``v`` and ``a_lat_max`` across it.
    """
    big, small = mode.a_fwd_max, mode.a_lat_max
    along_velocity = small > big
    if along_velocity:
        big, small = small, big
    alpha = (big * big - small * small) / (2.0 * small)
    beta = math.sqrt(alpha * alpha + big * big)
    return alpha, beta, along_velocity


def acceleration_scale(
    mode: LTIMode, vx: float, vy: float, ax: float, ay: float, v_floor: float
) -> float:
    """Largest ``s`` in ``[0, 1]`` such that ``s a`` satisfies eq. (24) and (32) at velocity ``v``.

    Every admissible set is a disc containing the origin, so scaling the requested acceleration
    toward zero is a closed-form saturation that keeps its direction. Below ``v_floor`` [m/s] the
    heading is undefined and the profile is the disc of radius ``min(a_fwd_max, a_lat_max)``.
    (Computed by :func:`ltima_gym.kernel.acceleration_scale`, which the step uses.)
    """
    alpha, beta, along = mode.circles
    return kernel.acceleration_scale(alpha, beta, along, mode.a_max, mode.a_min, float(vx),
                                     float(vy), float(ax), float(ay), float(v_floor))


HOVER = LTIMode("hover", v_min=0.0, v_max=3.0, a_fwd_max=3.0, a_lat_max=3.14, tau=1.0, k=1.0)
"""Table 2, hover: turns on the spot and side slip allowed, up to 3 m/s."""
CRUISE = LTIMode("cruise", v_min=3.0, v_max=20.0, a_fwd_max=3.0, a_lat_max=3.49, tau=1.0, k=1.0)
"""Table 2, cruise: coordinated turns only, 3 to 20 m/s."""
XCELL_CLIMB = ClimbDynamics()
