"""Touching boxes are one solid: a seam between two boxes (or a box and a wall) is inside their
union, never a passage, in every check that reads the geometry."""

from __future__ import annotations

import numpy as np
import pytest

from ltima_gym import Box, LTIMAEnv, Scenario, Street, World
from ltima_gym.world import CONTACT_TOLERANCE, seam_bridges

Z = (-100.0, 100.0)


def _box(x0, x1, y0, y1):
    return Box((x0, y0, Z[0]), (x1, y1, Z[1]))


def closed_street(margin=0.0):
    """The issue's street: 40 m wide, closed at x in [-50, -40] by two boxes meeting at y = 0."""
    return World(goal=(-80.0, 0.0, 0.0), obstacles=(_box(-50, -40, -20, 0), _box(-50, -40, 0, 20)),
                 street=Street(40.0), safety_margin=margin)


def ring(margin=0.0):
    """A goal enclosed by four boxes that share the faces at their corners."""
    return World(goal=(0.0, 0.0, 0.0), safety_margin=margin, obstacles=(
        _box(-10, -8, -10, 10), _box(8, 10, -10, 10), _box(-8, 8, -10, -8), _box(-8, 8, 8, 10)))


def test_bridges_by_hand():
    lo, hi = seam_bridges(np.array([[0, 0, 0], [2, 1, 0]]), np.array([[2, 4, 1], [6, 3, 1]]))
    # x-seam at 2: y overlap [1, 3], z [0, 1]; across the seam half of 2 and half of 4
    assert lo.tolist() == [[1.0, 1.0, 0.0]] and hi.tolist() == [[4.0, 3.0, 1.0]]
    gap = 1.5 * CONTACT_TOLERANCE  # within twice the tolerance: touching
    lo, _ = seam_bridges(np.array([[0, 0, 0], [1 + gap, 0, 0]]), np.array([[1, 1, 1], [2, 1, 1]]))
    assert len(lo) == 1
    apart = seam_bridges(np.array([[0, 0, 0], [1.01, 0, 0]]), np.array([[1, 1, 1], [2, 1, 1]]))
    corner = seam_bridges(np.array([[0, 0, 0], [1, 1, 0]]), np.array([[1, 1, 1], [2, 2, 1]]))
    assert len(apart[0]) == 0 and len(corner[0]) == 0  # a gap, and a contact at an edge only
    wall = seam_bridges(np.array([[0, -20, -1]]), np.array([[10, -5, 1]]), band=(-20.0, 20.0))
    assert wall[0].tolist() == [[0.0, -27.5, -1.0]] and wall[1].tolist() == [[10.0, -12.5, 1.0]]


def test_a_bridge_lies_inside_the_union_of_its_boxes():
    rng = np.random.default_rng(0)
    w = closed_street()
    lo, hi = w.bridges
    for b_lo, b_hi in zip(lo, hi):
        for p in rng.uniform(b_lo, b_hi, (200, 3)):
            inside_box = any(np.all(p >= b.min) and np.all(p <= b.max) for b in w.obstacles)
            assert inside_box or not (w.street.y_min <= p[1] <= w.street.y_max)


def test_the_seam_of_a_closed_street_is_no_passage():
    w = closed_street()
    seam = np.array([[0.0, 0.0, 0.0], [-100.0, 0.0, 0.0]])
    assert w.path_collides(seam)
    assert w.contact_geometry.segments_collide(seam[:1], seam[1:]).all()
    ranges = w.geometry.ray_ranges(np.zeros(3), np.array([[-1.0, 0.0, 0.0]]), 60.0)
    assert ranges[0] == pytest.approx(40.0, abs=1e-5)  # the ray stops at the wall's face
    env = LTIMAEnv(Scenario("closed", w, np.array([0.0, 0.0, 0.0, -10.0, 0.0, 0.0])))
    env.reset(seed=0)
    for _ in range(8):
        _, _, terminated, _, info = env.step({"maneuver": 0, "velocity": [-15.0, 0.0]})
        if terminated:
            break
    assert env.trajectory.collided and not env.trajectory.arrived


def test_a_wall_seam_is_no_passage():
    w = closed_street()
    along_wall = np.array([[-30.0, -20.0, 0.0], [-60.0, -20.0, 0.0]])
    assert w.path_collides(along_wall)
    open_street = World(goal=(-80.0, 0.0, 0.0), street=Street(40.0), safety_margin=0.0)
    assert not open_street.path_collides(along_wall)  # riding a bare wall is allowed


def test_the_ring_holds_its_goal_at_the_corner_seams():
    w = ring()
    for corner in ((-8.0, -10.0), (8.0, 10.0), (-10.0, 8.0), (10.0, -8.0)):
        inward = np.array([[corner[0], corner[1], 0.0],
                           [corner[0] + np.sign(-corner[0]) * 2, corner[1], 0.0],
                           [corner[0], corner[1] + np.sign(-corner[1]) * 2, 0.0]])
        assert w.path_collides(inward[[0, 1]]) or w.path_collides(inward[[0, 2]])
    # along each seam (a shared face between a side and the top or bottom box)
    for x in (-8.0, 8.0):
        assert w.path_collides(np.array([[x, -10.0, 0.0], [x, -8.0, 0.0]]))
        assert w.path_collides(np.array([[x, 10.0, 0.0], [x, 8.0, 0.0]]))


def test_margins_that_overlap_keep_the_geometry_as_it_was():
    for margin in (5.0, 3 * CONTACT_TOLERANCE):
        w = closed_street(margin)
        assert w.geometry.n == 2  # the enlarged boxes overlap: no bridge for the planner
        assert w.contact_geometry.n == 5  # the physical seams are bridged
        boxes, _ = w.packed  # the kernel's box sets align
        assert boxes.shape == (6, 5, 3)
        assert w.path_collides(np.array([[0.0, 0.0, 0.0], [-100.0, 0.0, 0.0]]))


def test_a_margin_corridor_between_boxes_apart_stays_flyable():
    """Boxes 10 m apart with 5 m margins leave the line y = 0 (scenario 6's corridor): a real
    gap, not a seam."""
    w = World(goal=(-80.0, 0.0, 0.0), safety_margin=5.0,
              obstacles=(_box(-50, -40, -20, -5), _box(-50, -40, 5, 20)))
    assert len(w.bridges[0]) == 0
    assert not w.path_collides(np.array([[0.0, 0.0, 0.0], [-100.0, 0.0, 0.0]]))
