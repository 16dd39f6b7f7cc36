"""LTI modes: discretisation, two-circle profile, saturation, against hand-computed values."""

import math

import numpy as np
import pytest

from ltima_gym import CRUISE, HOVER, LTIMode, Vehicle
from ltima_gym.modes import (
    XCELL_CLIMB,
    acceleration_circles,
    acceleration_scale,
    bilinear_discretize,
    continuous_matrices,
)


def test_bilinear_unit_parameters_match_hand_values():
    a, b = bilinear_discretize(*continuous_matrices(CRUISE, XCELL_CLIMB), 1.0)
    for axis in range(3):
        assert a[axis, axis] == pytest.approx(1.0)
        assert a[axis, 3 + axis] == pytest.approx(2 / 3)
        assert a[3 + axis, 3 + axis] == pytest.approx(1 / 3)
        assert b[axis, axis] == pytest.approx(1 / 3)
        assert b[3 + axis, axis] == pytest.approx(2 / 3)
    assert np.count_nonzero(np.abs(a) > 1e-12) == 9  # decoupled axes


def test_bilinear_half_second_step():
    # tau = k = 1, dt = 0.5: v+ = 0.6 v + 0.4 u, p+ = p + 0.4 v + 0.1 u (worked by hand)
    a, b = bilinear_discretize(*continuous_matrices(HOVER, XCELL_CLIMB), 0.5)
    assert a[3, 3] == pytest.approx(0.6) and b[3, 0] == pytest.approx(0.4)
    assert a[0, 3] == pytest.approx(0.4) and b[0, 0] == pytest.approx(0.1)


def test_bilinear_rejects_bad_dt():
    with pytest.raises(ValueError, match="dt"):
        bilinear_discretize(*continuous_matrices(HOVER, XCELL_CLIMB), 0.0)


def test_two_circles_swapped_case_reach_fwd_and_lat_limits():
    alpha, beta, along = acceleration_circles(CRUISE)  # a_fwd 3 < a_lat 3.49
    assert along
    assert alpha == pytest.approx((3.49**2 - 9.0) / 6.0)
    assert beta == pytest.approx(math.sqrt(alpha**2 + 3.49**2))
    assert beta - alpha == pytest.approx(3.0)  # extent along v
    assert math.sqrt(beta**2 - alpha**2) == pytest.approx(3.49)  # extent across v


def test_two_circles_paper_case_centres_across_velocity():
    mode = LTIMode("fast", 3.0, 20.0, a_fwd_max=4.0, a_lat_max=2.0)
    alpha, beta, along = acceleration_circles(mode)
    assert not along and alpha == pytest.approx(3.0) and beta == pytest.approx(5.0)
    # forward request of 8 m/s^2 at v = (10, 0) saturates to the 4 m/s^2 forward limit
    assert acceleration_scale(mode, 10.0, 0.0, 8.0, 0.0, 0.5) == pytest.approx(0.5)
    # lateral request of 8 saturates to 2
    assert acceleration_scale(mode, 10.0, 0.0, 0.0, 8.0, 0.5) == pytest.approx(0.25)


def test_acceleration_scale_forward_lateral_and_slow():
    assert acceleration_scale(CRUISE, 10.0, 0.0, 5.0, 0.0, 0.5) == pytest.approx(0.6)
    assert acceleration_scale(CRUISE, 10.0, 0.0, 0.0, -5.0, 0.5) == pytest.approx(3.49 / 5.0)
    assert acceleration_scale(CRUISE, 10.0, 0.0, 1.0, 1.0, 0.5) == 1.0
    # below v_floor: the disc of radius min(a_fwd, a_lat) = 3
    assert acceleration_scale(HOVER, 0.0, 0.0, 0.0, 6.0, 0.5) == pytest.approx(0.5)


def test_saturated_acceleration_lies_on_the_lens_boundary():
    rng = np.random.default_rng(0)
    alpha, beta, _ = acceleration_circles(CRUISE)
    for _ in range(200):
        v = rng.uniform(-15, 15, 2)
        if np.hypot(*v) < 1:
            continue
        a = rng.uniform(-10, 10, 2)
        s = acceleration_scale(CRUISE, *v, *a, 0.5)
        e = v / np.hypot(*v)
        worst = max(np.hypot(*(s * a - alpha * e)), np.hypot(*(s * a + alpha * e)))
        if s < 1:
            assert max(worst - beta, np.hypot(*(s * a)) - CRUISE.a_max) == pytest.approx(0, abs=1e-9)
        else:
            assert worst <= beta + 1e-9


def test_lti_step_saturates_forward_acceleration(xcell):
    # 12 -> command 20 asks 5.33 m/s^2; the controller delivers 3: v+ = 15, command 16.5
    step = xcell.lti_step(np.array([0, 0, 0, 12.0, 0, 0]), np.array([20.0, 0, 0]))
    assert step.state[3] == pytest.approx(15.0)
    assert step.command[0] == pytest.approx(16.5)
    assert step.scale == pytest.approx(3.0 / (2 / 3 * 8))
    np.testing.assert_allclose(step.state, xcell.A(step.mode) @ np.array(
        [0, 0, 0, 12.0, 0, 0]) + xcell.B(step.mode) @ step.command)


def test_lti_step_clips_command_radially(xcell):
    step = xcell.lti_step(np.array([0, 0, 0, 19.0, 0, 0]), np.array([20.0, 20.0, 0]))
    # requested 28.3 m/s radial -> 20 m/s at 45 deg
    assert np.hypot(*step.command[:2]) <= 20.0 + 1e-9
    # flying 20 m/s at 45 deg, the clipped command is the velocity itself: no acceleration, so
    # nothing else scales it; a per-axis clip (20, 20) or none would accelerate
    v = 20.0 / np.sqrt(2.0)
    step = xcell.lti_step(np.array([0, 0, 0, v, v, 0]), np.array([20.0, 20.0, 0]))
    assert step.scale == 1.0
    np.testing.assert_allclose(step.command[:2], [v, v], rtol=0, atol=1e-12)
    np.testing.assert_allclose(step.state[3:5], [v, v], rtol=0, atol=1e-12)


def test_unsaturated_step_is_exact_and_planar(xcell):
    x = np.array([1.0, 2.0, 0.0, 10.0, 1.0, 0.0])
    step = xcell.lti_step(x, np.array([11.0, 1.0, 5.0]))
    assert step.scale == 1.0
    assert step.state[0] == pytest.approx(1 + 2 / 3 * 10 + 1 / 3 * 11)
    assert step.state[2] == 0.0 and step.state[5] == 0.0  # planar ignores the climb command


def test_climb_channel_when_not_planar():
    veh = Vehicle(planar=False)
    step = veh.lti_step(np.zeros(6), np.array([0.0, 0.0, 3.0]))
    assert step.state[5] == pytest.approx(2.0)  # 2/3 * 3 = 2 m/s = the 2 m/s^2 bound
    step = veh.lti_step(np.zeros(6), np.array([0.0, 0.0, 10.0]))
    assert step.state[5] == pytest.approx(2.0)  # command clipped to 3, then accel to 2


def test_mode_scheduling(xcell):
    assert xcell.mode_of(np.array([0, 0, 0, 2.0, 0, 0])) == 0
    assert xcell.mode_of(np.array([0, 0, 0, 12.0, 0, 0])) == 1
    assert xcell.applicable_modes(3.0) == (0, 1)
    with pytest.raises(ValueError, match="no LTI mode"):
        xcell.mode_of(np.array([0, 0, 0, 25.0, 0, 0]))


@pytest.mark.parametrize("kwargs, match", [
    (dict(v_min=5.0, v_max=3.0), "must exceed"),
    (dict(v_min=-1.0, v_max=3.0), "v_min must be >= 0"),
    (dict(tau=0.0), "tau"),
    (dict(a_fwd_max=float("nan")), "finite"),
])
def test_mode_validation(kwargs, match):
    base = dict(name="m", v_min=0.0, v_max=3.0, a_fwd_max=3.0, a_lat_max=3.0)
    base.update(kwargs)
    with pytest.raises(ValueError, match=match):
        LTIMode(**base)


def test_vehicle_rejects_speed_gap_between_modes():
    with pytest.raises(ValueError, match="belong to no mode"):
        Vehicle(modes=(HOVER, LTIMode("cruise", 5.0, 20.0, 3.0, 3.49)))
