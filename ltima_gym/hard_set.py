"""The hard set: hand-made streets on which a planner can stall, cut corners or fly slowly.

Tight slaloms, a chicane and a zig-zag whose free passages are 2 m wide once the 5 m margins
are taken off, a street 70 % blocked, reversals at 3-18 m/s in 30 m and 50 m streets, open space
with the goal behind and to the side, a 300 m flight and a pop-out around a long building.
None of them is a paper scenario or a random street, so they can serve as held-out cases.

``hard_scenarios()`` builds them (a dict by name); ``save_scenario`` writes any of them as a
scenario file for ``ltima scenario FILE``. Every length in metres.
"""

from __future__ import annotations

import numpy as np

from ltima_gym.scenarios import OBSTACLE_HEIGHT, Scenario, leaves_passage
from ltima_gym.world import Box, Street, World

__all__ = ["hard_scenarios", "HARD_SET", "staggered_street", "hard_street"]

_H = OBSTACLE_HEIGHT
_MARGIN = 5.0


def _box(x0: float, x1: float, y0: float, y1: float) -> Box:
    return Box((x0, y0, -_H), (x1, y1, _H))


def staggered_street(
    name: str, n_buildings: int, spacing: float, passage: float = 2.0, width: float = 40.0,
    depth: float = 10.0, first_x: float = 40.0, speed: float = 10.0, first_side: float = -1.0,
) -> Scenario:
    """Buildings standing alternately on the south and north walls, each leaving a free passage
    of ``passage`` m beside the opposite margin, ``spacing`` m apart along x; start at the
    origin flying east at ``speed``, goal 40 m beyond the last building on the centre line."""
    street = Street(width=width)
    band = 0.5 * width - _MARGIN
    reach = band - passage - _MARGIN  # the building's face, so that its margin leaves `passage`
    boxes = []
    side = first_side
    for k in range(n_buildings):
        x0 = first_x + k * spacing
        if side < 0:  # on the south wall, the passage along the north margin
            boxes.append(_box(x0, x0 + depth, -0.5 * width - 1.0, reach))
        else:
            boxes.append(_box(x0, x0 + depth, -reach, 0.5 * width + 1.0))
        side = -side
    goal_x = first_x + (n_buildings - 1) * spacing + depth + 40.0
    world = World(goal=(goal_x, 0.0, 0.0), obstacles=tuple(boxes), street=street)
    return Scenario(name, world, np.array([0.0, 0.0, 0.0, speed, 0.0, 0.0]),
                    f"{n_buildings} staggered buildings {spacing:g} m apart, {passage:g} m "
                    f"passages in a {width:g} m street")


def _reversal(speed: float, width: float) -> Scenario:
    world = World(goal=(-100.0, 0.0, 0.0), street=Street(width=width))
    return Scenario(f"reversal-{speed:g}ms-{width:g}m", world,
                    np.array([0.0, 0.0, 0.0, speed, 0.0, 0.0]),
                    f"reverse from {speed:g} m/s east to a goal 100 m west, {width:g} m street")


def hard_scenarios() -> dict[str, Scenario]:
    """Every case of the hard set, by name (built fresh: scenarios are immutable anyway)."""
    cases = [
        staggered_street("slalom-4", 4, spacing=40.0),
        staggered_street("slalom-3", 3, spacing=50.0, passage=4.0, speed=12.0),
        staggered_street("chicane", 2, spacing=24.0, speed=8.0),
        staggered_street("zigzag-6", 6, spacing=32.0, width=36.0, speed=6.0, first_side=1.0),
    ]
    # the enlarged building covers 70 % of the 30 m free band of a 40 m street: a 9 m lane
    street = Street(width=40.0)
    cases.append(Scenario(
        "blocked-70", World(goal=(120.0, 0.0, 0.0), obstacles=(_box(50.0, 62.0, -21.0, 1.0),),
                            street=street),
        np.array([0.0, 0.0, 0.0, 15.0, 0.0, 0.0]), "a building blocking 70 % of a 40 m street's free band"))
    for width in (30.0, 50.0):
        for speed in (3.0, 9.0, 18.0):
            cases.append(_reversal(speed, width))
    cases.append(Scenario(
        "open-behind-side", World(goal=(-60.0, 70.0, 0.0)),
        np.array([0.0, 0.0, 0.0, 15.0, 0.0, 0.0]),
        "open space, goal behind and to the side"))
    cases.append(Scenario(
        "long-300m", World(goal=(300.0, 5.0, 0.0), street=Street(width=40.0), obstacles=(
            _box(60.0, 75.0, -21.0, 0.0), _box(140.0, 150.0, 2.0, 21.0),
            _box(220.0, 240.0, -6.0, 6.0))),
        np.array([0.0, 0.0, 0.0, 5.0, 0.0, 0.0]), "a 300 m flight past three buildings"))
    cases.append(Scenario(
        "pop-out", World(goal=(40.0, 60.0, 0.0), obstacles=(_box(-30.0, 70.0, 20.0, 30.0),)),
        np.array([0.0, 0.0, 0.0, 10.0, 0.0, 0.0]),
        "open space: the goal hides behind a 100 m long building; fly round its end"))
    return {s.name: s for s in cases}


HARD_SET: tuple[str, ...] = tuple(hard_scenarios())
"""Names of the hard-set cases, in a fixed order."""


def hard_street(rng: np.random.Generator, difficulty: float | None = None) -> Scenario:
    """A random hard street: buildings standing alternately on either wall (a slalom, or a
    chicane when they stand close), optional dead-end pockets beside them, and a free passage
    beside each building's margin of ``6 - 4 * difficulty`` to ``8 - 5 * difficulty`` m (2-3 m at
    difficulty 1, 6-8 m at 0). ``difficulty`` in [0, 1], drawn from ``rng`` when None; it also
    sets the number of buildings (1 + 4 * difficulty, rounded). The passages guarantee a way
    through: every building's enlarged box leaves its passage, and enlarged boxes of buildings on
    opposite walls never overlap along x, so the lane between them is open across the street.
    Start at the origin flying east (a fifth of the streets: the goal lies behind, a reversal)."""
    if difficulty is None:
        difficulty = float(rng.random())
    if not (isinstance(difficulty, (int, float)) and 0.0 <= difficulty <= 1.0):
        raise ValueError(f"difficulty must be a number in [0, 1], got {difficulty!r}")
    d = float(difficulty)
    width = 30.0 + 20.0 * rng.random()
    street = Street(width=width)
    band = 0.5 * width - _MARGIN
    count = int(round(1 + 4 * d))
    side = -1.0 if rng.random() < 0.5 else 1.0
    x = 35.0 + 15.0 * rng.random()
    boxes: list[Box] = []
    reverse = rng.random() < 0.2
    for _ in range(count):
        passage = (6.0 - 4.0 * d) + (2.0 - d) * rng.random()
        depth = 6.0 + 8.0 * rng.random()
        reach = band - passage - _MARGIN  # the building's face: its margin leaves `passage`
        lo_y, hi_y = (-0.5 * width - 1.0, reach) if side < 0 else (-reach, 0.5 * width + 1.0)
        boxes.append(_box(x, x + depth, lo_y, hi_y))
        if rng.random() < 0.4 * d:  # a dead-end pocket: a second building on the same wall
            gap = 2 * _MARGIN + 4.0 + 6.0 * rng.random()
            reach2 = reach - (4.0 + 8.0 * rng.random())
            x2 = x + depth + gap
            lo2, hi2 = (-0.5 * width - 1.0, reach2) if side < 0 else (-reach2, 0.5 * width + 1.0)
            boxes.append(_box(x2, x2 + 6.0, lo2, hi2))
            depth = x2 + 6.0 - x
        # the next building, on the other wall, leaves an open lane of at least `passage`
        x += depth + 2 * _MARGIN + passage + 25.0 * (1.0 - 0.6 * d) * rng.random()
        side = -side
    speed = 12.0 * rng.random()
    goal_x = x + 25.0 + 15.0 * rng.random()
    goal_y = (rng.random() - 0.5) * band
    start_x = 0.0
    if reverse:  # start east of the buildings flying east, the goal west of them
        start_x, goal_x = x + 10.0, 10.0 - 30.0 * rng.random()
    goal = (goal_x, goal_y, 0.0)
    if not leaves_passage(boxes, street, _MARGIN, min_gap=2.0 - 1e-9):
        raise AssertionError("hard_street built a blocked street")  # the construction forbids it
    world = World(goal=goal, obstacles=tuple(boxes), street=street)
    return Scenario("hard-street", world,
                    np.array([start_x, 0.0, 0.0, speed, 0.0, 0.0]),
                    f"{len(boxes)} buildings, difficulty {d:.2f}, {width:.0f} m street"
                    f"{', reversal' if reverse else ''}")
