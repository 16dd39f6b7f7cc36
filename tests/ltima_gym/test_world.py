"""World geometry: continuous collision checks, clearance and rays against hand values."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ltima_gym import Box, Street, World

BOX = Box((0.0, 0.0, -100.0), (10.0, 10.0, 100.0))


def world(margin=0.0, street=None, boxes=(BOX,)):
    return World(goal=(-50.0, 0.0, 0.0), obstacles=boxes, street=street, safety_margin=margin)


def test_segment_that_cuts_a_corner_collides_though_both_ends_are_clear():
    w = world()
    path = np.array([[-1.0, 5.0, 0.0], [5.0, -1.0, 0.0]])  # both ends outside, crosses a corner
    assert not w.point_collides(path[0]) and not w.point_collides(path[1])
    assert w.path_collides(path)


def test_touching_a_face_is_not_a_collision():
    w = world()
    assert not w.path_collides(np.array([[-5.0, 0.0, 0.0], [15.0, 0.0, 0.0]]))  # along y = 0
    assert not w.path_collides(np.array([[-5.0, 5.0, 0.0], [0.0, 5.0, 0.0]]))  # ends on x = 0
    assert w.path_collides(np.array([[-5.0, 5.0, 0.0], [0.01, 5.0, 0.0]]))


def test_margin_enlarges_the_box_and_the_walls():
    w = world(margin=5.0, street=Street(width=40.0))
    assert w.point_collides(np.array([-4.0, 5.0, 0.0]))
    assert not w.point_collides(np.array([-6.0, 5.0, 0.0]))
    assert w.point_collides(np.array([-30.0, 15.5, 0.0]))  # wall at 20, margin 5
    assert not w.point_collides(np.array([-30.0, 14.5, 0.0]))


def test_clearance_hand_values():
    w = world(street=Street(width=100.0))
    assert w.clearance(np.array([13.0, 14.0, 0.0])) == pytest.approx(5.0)  # 3-4-5 to a corner
    assert w.clearance(np.array([5.0, 8.0, 0.0])) == pytest.approx(-2.0)  # 2 m deep
    assert w.clearance(np.array([-20.0, 45.0, 0.0])) == pytest.approx(5.0)  # to the north wall
    path = np.array([[-10.0, 13.0, 0.0], [20.0, 13.0, 0.0]])
    assert w.path_clearance(path) == pytest.approx(3.0)  # passes 3 m above the top face


def test_rays_hand_values():
    w = world(margin=1.0, street=Street(width=40.0))
    dirs = np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0], [0, -1.0, 0]])
    r = w.geometry.ray_ranges(np.array([-11.0, 5.0, 0.0]), dirs, 60.0)
    np.testing.assert_allclose(r, [10.0, 14.0, 60.0, 24.0])
    # above the box (it spans z -100..100, enlarged to 101) the east ray sees nothing
    r = w.geometry.ray_ranges(np.array([-11.0, 5.0, 102.0]), dirs, 60.0)
    np.testing.assert_allclose(r, [60.0, 14.0, 60.0, 24.0])
    assert w.geometry.ray_ranges(np.array([5.0, 5.0, 0.0]), dirs, 60.0).tolist() == [0.0] * 4


@settings(max_examples=200, deadline=None)
@given(st.floats(-30, 30), st.floats(-30, 30), st.floats(0, 2 * math.pi))
def test_ray_range_is_where_marching_along_the_ray_first_collides(x, y, angle):
    w = world(margin=2.0, street=Street(width=50.0))
    p, d = np.array([x, y, 0.0]), np.array([[math.cos(angle), math.sin(angle), 0.0]])
    r = float(w.geometry.ray_ranges(p, d, 40.0)[0])
    if w.point_collides(p):
        assert r == 0.0
        return
    s = np.linspace(0.0, 40.0, 8001)
    inside = [w.point_collides(p + t * d[0]) for t in s]
    first = s[inside.index(True)] if any(inside) else 40.0
    assert r == pytest.approx(first, abs=0.01)


coords = st.floats(-20, 30, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(coords, coords, coords, coords)
def test_segment_check_agrees_with_dense_sampling(x0, y0, x1, y1):
    w = world()
    p0, p1 = np.array([x0, y0, 0.0]), np.array([x1, y1, 0.0])
    s = np.linspace(0, 1, 4001)[:, None]
    pts = p0 + s * (p1 - p0)
    depth = np.minimum(np.minimum(pts[:, 0], 10 - pts[:, 0]), np.minimum(pts[:, 1], 10 - pts[:, 1]))
    hit = w.path_collides(np.vstack([p0, p1]))
    if depth.max() > 1e-2:
        assert hit
    if hit:
        assert depth.max() > -1e-2


@settings(max_examples=100, deadline=None)
@given(coords, coords, coords, coords)
def test_segment_clearance_is_the_minimum_over_the_segment(x0, y0, x1, y1):
    w = world()
    pts = np.array([[x0, y0, 0.0]]) + np.linspace(0, 1, 2001)[:, None] * np.array(
        [[x1 - x0, y1 - y0, 0.0]])
    sampled = min(w.clearance(p) for p in pts[::40])
    exact = w.path_clearance(np.array([[x0, y0, 0.0], [x1, y1, 0.0]]))
    assert exact <= sampled + 1e-9
    dense = min(max(w.clearance(p), 0.0) for p in pts)
    assert max(exact, 0.0) == pytest.approx(dense, abs=0.05)


def test_world_validation():
    with pytest.raises(ValueError, match="goal"):
        World(goal=(5.0, 5.0, 0.0), obstacles=(BOX,))
    with pytest.raises(ValueError, match="min < max"):
        Box((0, 0, 0), (0, 1, 1))
    with pytest.raises(ValueError, match="no room"):
        World(goal=(0, 0, 0), street=Street(width=8.0), safety_margin=5.0)
    with pytest.raises(ValueError, match="3 finite numbers"):
        World(goal=(0, math.nan, 0))
