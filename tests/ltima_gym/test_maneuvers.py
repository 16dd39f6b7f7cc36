"""Maneuvers: eq. (33) exit states, eq. (37) path samples, eq. (34)-(35) entry conditions."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ltima_gym import HAMMERHEAD, SPLIT_S, Maneuver, Vehicle


def test_split_s_heading_east():
    mat, vec = SPLIT_S.affine_map(planar=True)
    out = mat @ np.array([0, 0, 0, 15.0, 0, 0]) + vec
    # 10 m ahead (east), 6.5 m to the right (south), reversed at 18 m/s
    np.testing.assert_allclose(out, [10.0, -6.5, 0, -18.0, 0, 0], atol=1e-9)


def test_split_s_heading_north_and_altitude():
    mat, vec = SPLIT_S.affine_map(planar=False)
    out = mat @ np.array([1.0, 2.0, 50.0, 0, 15.0, 0]) + vec
    np.testing.assert_allclose(out, [1 + 6.5, 2 + 10.0, 20.0, 0, -18.0, 0], atol=1e-9)


def test_hammerhead_ends_behind_and_left():
    mat, vec = HAMMERHEAD.affine_map(planar=True)
    out = mat @ np.array([0, 0, 0, 18.0, 0, 0]) + vec
    np.testing.assert_allclose(out, [-6.0, 20.0, 0, -18.0, 0, 0], atol=1e-9)


def test_constants_follow_eq33():
    assert SPLIT_S.gamma == pytest.approx(-math.atan(6.5 / 10.0))
    assert SPLIT_S.c == pytest.approx(math.hypot(6.5, 10) / 15)
    assert SPLIT_S.d == pytest.approx(18 / 15)
    assert HAMMERHEAD.gamma == pytest.approx(math.atan2(20.0, -6.0))  # beyond +-90 deg


def test_hermite_path_leaves_along_entry_and_ends_at_exit():
    samples = SPLIT_S.body_samples()
    assert samples.shape == (3, 3)
    assert samples[0, 1] > 0 and abs(samples[0, 0]) < samples[0, 1]  # first sample ahead
    assert samples[:, 1].max() > 10.0  # overshoots the exit before coming back
    veh = Vehicle()
    path = veh.maneuver_path(np.array([0, 0, 0, 15.0, 0, 0]), 0)
    np.testing.assert_allclose(path[0], [0, 0, 0])
    np.testing.assert_allclose(path[-1], [10.0, -6.5, 0], atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.floats(0, 2 * math.pi), st.floats(-100, 100), st.floats(-100, 100))
def test_path_maps_are_the_body_samples_rotated(heading, px, py):
    """Eq. (37): P [p; v] + p equals the body-frame samples turned with the entry heading."""
    v = 15.0 * np.array([math.cos(heading), math.sin(heading)])
    big, small = SPLIT_S.path_maps(planar=True)
    got = big @ np.array([px, py, 0.0, *v]) + small
    fwd = np.array([math.cos(heading), math.sin(heading)])
    right = np.array([math.sin(heading), -math.cos(heading)])
    for j, (r, f, _) in enumerate(SPLIT_S.body_samples()):
        np.testing.assert_allclose(got[j, :2], [px, py] + f * fwd + r * right, atol=1e-9)


def test_entry_conditions_with_tolerances():
    v = np.array([15.0, 0, 0])
    assert SPLIT_S.entry_violation(v, v, 1.0) is None
    assert SPLIT_S.entry_violation(np.array([15.4, 0, 0]), np.array([15.4, 0, 0]), 1.0) is None
    assert "entry speed" in SPLIT_S.entry_violation(np.array([14.4, 0, 0]),
                                                    np.array([14.4, 0, 0]), 1.0)
    assert "zero acceleration" in SPLIT_S.entry_violation(v, np.array([14.5, 0, 0]), 1.0)
    assert "level flight" in SPLIT_S.entry_violation(np.array([15.0, 0, 0.5]), v, 1.0)


@settings(max_examples=200, deadline=None)
@given(st.floats(10, 20), st.floats(-2, 2), st.floats(-0.2, 0.2), st.floats(-0.1, 0.1),
       st.floats(-0.1, 0.1))
def test_fast_check_agrees_with_diagnosis(vx, vy, vz, dvx, dvy):
    ok = SPLIT_S.entry_ok(vx, vy, vz, vx - dvx, vy - dvy, 1.0)
    msg = SPLIT_S.entry_violation(np.array([vx, vy, vz]), np.array([vx - dvx, vy - dvy, 0]), 1.0)
    assert ok == (msg is None)


@pytest.mark.parametrize("kwargs, match", [
    (dict(duration=-1.0), "duration"),
    (dict(v_in=0.0), "v_in"),
    (dict(dx_h=0.0, dy_h=0.0), "displacement"),
    (dict(path_body=((1.0, 2.0),)), "path_body"),
])
def test_maneuver_validation(kwargs, match):
    base = dict(name="m", dx_h=1.0, dy_h=1.0, dz=0.0, dpsi_deg=90.0, duration=2.0, v_in=10.0,
                v_ex=10.0)
    base.update(kwargs)
    with pytest.raises(ValueError, match=match):
        Maneuver(**base)
