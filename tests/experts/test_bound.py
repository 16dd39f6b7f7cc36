"""The reachability lower bound on eq. (16)'s arrival time (ltima.experts.bound)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from ltima.experts.bound import reach_bound
from ltima.experts.strategies import PlannerConfig, shortest_time_plan
from ltima_gym.scenarios import load_scenario
from ltima_gym.vehicle import XCELL
from ltima_gym.world import Box, Street, World

DATA = Path(__file__).resolve().parents[1] / "data"
EMPTY = World(goal=(100.0, 0.0, 0.0), street=Street(width=40.0))


def test_an_empty_street_from_rest_against_the_hand_computed_optimum():
    # eq. (16) by hand: from rest the disc (3 m/s^2 per step) gives v_k = 3k up to 20 m/s and
    # p_k = 1.5, 6, 13.5, 24, 37.5, 54, 73, 93, 113 m: the goal disc (95 m) at 9 s, as the MILP
    # proves. The relaxation may be faster, by its cells (at most one velocity cell, 0.5 m/s,
    # and one position cell, 0.25 m, per half-step: even at 5 m/s per step it covers only
    # 2.5, 10, 22.5, 40, 60.25, 80.75 m plus 3 m by 6 s), so it arrives at 7 or 8 s.
    x = np.zeros(6)
    plan = shortest_time_plan(XCELL, EMPTY, x, x[3:], 12, PlannerConfig(node_limit=None),
                              time_limit=60)
    assert plan.status == "optimal" and plan.arrival_time == 9.0
    b = reach_bound(XCELL, EMPTY, x, 10.0, method="segments")
    assert b.arrived and 7.0 <= b.bound <= plan.arrival_time
    # the pairs follow the samples' velocities in the model's own polygons (the lens, then
    # the 16-gon of 2.93 m/s^2 inside the disc, the speed polygon of 19.6 m/s): 9 s exactly
    pairs = reach_bound(XCELL, EMPTY, x, 10.0)
    assert pairs.arrived and pairs.bound == plan.arrival_time


def test_the_bound_sees_the_building_and_stays_below_the_proven_optimum():
    # lee-middle: eq. (16) proves 9 s (tests/experts/test_lee.py); without its building the
    # goal 92 m ahead is 87 m away at 16-20 m/s
    sc = load_scenario(DATA / "lee-middle.json")
    x = np.asarray(sc.start_state, dtype=float)
    walled = reach_bound(XCELL, sc.world, x, 10.0)
    open_street = reach_bound(XCELL, dataclasses.replace(sc.world, obstacles=()), x, 10.0)
    assert walled.arrived and open_street.arrived
    assert open_street.bound < walled.bound <= 9.0


@pytest.mark.parametrize("method", ["pairs", "segments"])
def test_the_face_rule_meets_lee_norths_proven_optimum(method):
    # lee-north: eq. (16) proves 8 s (tests/experts/test_lee.py); with the buildings checked
    # at points along each segment (a segment that clears a corner diagonally allowed, where
    # eq. 36 wants both ends beyond one face) the relaxation arrived at 7 s
    sc = load_scenario(DATA / "lee-north.json")
    x = np.asarray(sc.start_state, dtype=float)
    assert reach_bound(XCELL, sc.world, x, 9.0, method=method).bound == 8.0


def test_a_wall_thinner_than_a_step_is_not_jumped():
    # a 3 m wall across the street (no safety margin): at 15-20 m/s a step covers 15-20 m, so
    # the samples and the segments' midpoints alone (7.5-10 m apart) can fall on either side
    # of it; the segment's points (1.25 m apart at 20 m/s) cannot
    wall = Box((50.0, -30.0, -100.0), (53.0, 30.0, 100.0))
    world = World(goal=(100.0, 0.0, 0.0), street=Street(width=20.0), obstacles=(wall,),
                  safety_margin=0.0)
    start = np.array([0.0, 0.0, 0.0, 15.0, 0.0, 0.0])
    assert reach_bound(XCELL, dataclasses.replace(world, obstacles=()), start, 8.0).arrived
    for method in ("pairs", "segments"):
        b = reach_bound(XCELL, world, start, 8.0, method=method)
        assert not b.arrived and b.bound == 8.0


@pytest.mark.parametrize("key", ["hard:2500007", pytest.param("hard:2500044", marks=pytest.mark.slow),
                                 pytest.param("hard:2500017", marks=pytest.mark.slow)])
def test_the_bound_never_passes_the_proven_optimum_of_a_held_out_case(key):
    # the reference's proofs (eq. 16 by branch and bound, 60 s): hard:2500007 7 s and
    # hard:2500044 8 s, where the relaxation meets the optimum, hard:2500017 14 s (12 s)
    from ltima.training.common.suites import SuiteCase
    from ltima.training.evaluation.reference import EXACT_FILE

    rec = json.loads(EXACT_FILE.read_text())["cases"][key]
    assert rec["status"] == "optimal" and "proof" not in rec  # (branch and bound's proof)
    sc = SuiteCase(key).scenario()
    b = reach_bound(XCELL, sc.world, np.asarray(sc.start_state, dtype=float),
                    rec["arrival_time"] + 1.0)
    assert b.arrived and rec["arrival_time"] - 3.0 <= b.bound <= rec["arrival_time"]


def test_no_arrival_before_the_cap_returns_the_cap():
    b = reach_bound(XCELL, EMPTY, np.zeros(6), 6.0)
    assert not b.arrived and b.bound == 6.0


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="street"):
        reach_bound(XCELL, World(goal=(100.0, 0.0, 0.0)), np.zeros(6), 10.0)
    with pytest.raises(ValueError, match="t_cap"):
        reach_bound(XCELL, EMPTY, np.zeros(6), 0.0)
    with pytest.raises(ValueError, match="spread"):
        reach_bound(XCELL, EMPTY, np.zeros(6), 10.0, spread=0)
    with pytest.raises(ValueError, match="fine"):
        reach_bound(XCELL, EMPTY, np.zeros(6), 10.0, fine=0)
    with pytest.raises(ValueError, match="method must be one of segments, pairs"):
        reach_bound(XCELL, EMPTY, np.zeros(6), 10.0, method="samples")
    with pytest.raises(ValueError, match="planar"):
        reach_bound(dataclasses.replace(XCELL, planar=False), EMPTY, np.zeros(6), 10.0)
