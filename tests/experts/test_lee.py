"""A goal in a building's lee (the [yardstick] issue's streets): eq. (16) proves 9 s and 8 s.
The default expert overflies both goals and comes back (23 s and 20 s): the issue's open target,
tested once its terminal cost knows braking and turning."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ltima.experts.strategies import shortest_time_plan
from ltima_gym import XCELL, load_scenario

DATA = Path(__file__).parents[1] / "data"
EQ16 = {"lee-middle": 9.0, "lee-north": 8.0}


@pytest.mark.parametrize("name", list(EQ16))
def test_eq16_proves_the_lee_optima(name):
    sc = load_scenario(DATA / f"{name}.json")
    x = np.asarray(sc.start_state)
    plan = shortest_time_plan(XCELL, sc.world, x, x[3:], int(EQ16[name]) + 2, time_limit=60)
    assert plan.status == "optimal" and plan.arrival_time == EQ16[name]

