"""The paper's six scenarios with the receding-horizon expert, and whether each outcome of
section V.B is reproduced (checked on the flown trajectory, not assumed)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ltima.experts.policy import MILPExpert, fly, summarize
from ltima.experts.strategies import PlannerConfig
from ltima_gym.env import LTIMAEnv
from ltima_gym.scenarios import Scenario
from ltima_gym.trajectory import Trajectory
from ltima_gym.vehicle import XCELL, Vehicle

__all__ = ["PAPER_OUTCOMES", "PAPER_CONFIG", "PAPER_TIMES", "TIME_TOLERANCE", "U_TURN",
           "paper_outcome", "run_scenario", "ScenarioResult", "Placement", "placement_sweep",
           "WIDER"]

PAPER_CONFIG = PlannerConfig(terminal="eq39", safe_terminal=False, entry_margin=0.0)
"""The paper's own formulation (eq. 39-40, nothing beyond the horizon), under which its
decisions of section V.B are judged. The default expert differs: see the README."""

PAPER_OUTCOMES = {
    "paper1": "speeds up to 15 m/s and executes the split-S; ~12 s to near the goal",
    "paper2": "slows into hover and makes a U-turn; ~10 s",
    "paper3": "changes heading, then executes the split-S, clear of the obstacle",
    "paper4": "makes a (wider) U-turn in hover, clear of the obstacle",
    "paper5": "turns north-east, then executes the split-S inside the 20 m street",
    "paper6": "slows down and turns on the spot in the 10 m street",
}
PAPER_TIMES = {"paper1": 12.0, "paper2": 10.0}
"""The arrival times the paper states ("~12 s", "~10 s") [s]."""
TIME_TOLERANCE = 1.0
"""How far a flown arrival may be from the paper's "~" time and still match it [s]: one
decision step."""
U_TURN = 1.0
"""A U-turn strays at least this far from the start's line [m]: turning back without it is a
stop-and-reverse (what scenario 6's "turns on the spot" describes), not a U-turn."""


def _heading_deg(v: np.ndarray) -> float:
    return math.degrees(math.atan2(v[1], v[0]))


def _lateral(trajectory: Trajectory) -> float:
    """Largest distance from the start's line ``y = y_0`` over every point flown [m]."""
    y0 = float(trajectory.steps[0].state[1]) if trajectory.steps else 0.0
    return float(np.abs(trajectory.path()[:, 1] - y0).max()) if trajectory.steps else 0.0


def _on_time(name: str, trajectory: Trajectory) -> tuple[bool, str]:
    """Whether the arrival is within :data:`TIME_TOLERANCE` of the paper's stated time."""
    if name not in PAPER_TIMES:
        return True, ""
    t, paper = trajectory.arrival_time, PAPER_TIMES[name]
    if t is None:
        return False, f"; paper ~{paper:.0f} s, did not arrive"
    ok = abs(t - paper) <= TIME_TOLERANCE
    return ok, f"; arrived at {t:.1f} s, paper ~{paper:.0f} s ({'within' if ok else 'beyond'} " \
               f"{TIME_TOLERANCE:.0f} s)"


def paper_outcome(name: str, trajectory: Trajectory, wider_than: float | None = None
                  ) -> tuple[bool, str]:
    """Whether ``trajectory`` shows what the paper's section V.B reports for scenario ``name``
    (:data:`PAPER_OUTCOMES`), judged by the words: the maneuver and when it starts, a U-turn's
    lateral excursion (scenario 4's "wider" one beyond ``wider_than`` + :data:`WIDER`, scenario
    2's excursion), a turn on the spot, and the stated times within :data:`TIME_TOLERANCE`."""
    steps = trajectory.steps
    maneuvers = [s for s in steps if s.maneuver is not None]
    hover = any(s.mode == "hover" for s in steps)
    ok_flight = trajectory.arrived and not trajectory.collided
    on_time, when = _on_time(name, trajectory)
    if not ok_flight:
        return False, "collided" if trajectory.collided else "did not arrive"
    if name in ("paper1", "paper3", "paper5"):
        if len(maneuvers) != 1 or maneuvers[0].maneuver != "split-S":
            return False, f"maneuvers flown: {[s.maneuver for s in maneuvers]}{when}"
        entry = maneuvers[0].state
        speed = math.hypot(entry[3], entry[4])
        heading = _heading_deg(entry[3:5])
        detail = f"split-S entered at {speed:.2f} m/s, heading {heading:+.1f} deg{when}"
        if name == "paper1":
            return speed > 14.0 and on_time, detail
        if name == "paper3":
            return abs(heading) >= 3.0, detail
        return heading >= 1.0, detail  # north-east: turned left of east first
    lateral = _lateral(trajectory)
    if name in ("paper2", "paper4"):
        need = U_TURN if wider_than is None else max(U_TURN, wider_than + WIDER)
        kind = "U-turn" if lateral >= U_TURN else "stop-and-reverse, no U-turn"
        detail = (f"{kind}: max lateral excursion {lateral:.1f} m (a "
                  f"{'wider ' if wider_than is not None else ''}U-turn needs >= {need:.1f} m), "
                  f"maneuvers {len(maneuvers)}, hover {hover}{when}")
        return not maneuvers and hover and lateral >= need and on_time, detail
    if name == "paper6":
        detail = f"no maneuver: {not maneuvers}, hover: {hover}, max lateral {lateral:.3f} m"
        return not maneuvers and hover and lateral < 0.5, detail
    return True, "arrived without collision"


@dataclass
class ScenarioResult:
    name: str
    trajectory: Trajectory
    summary: dict[str, Any]
    reproduced: bool | None
    detail: str


def run_scenario(scenario: str | Scenario, config: PlannerConfig = PlannerConfig(),
                 vehicle: Vehicle = XCELL, max_time: float = 60.0,
                 seed: int | None = None) -> ScenarioResult:
    """Fly one scenario (anything :class:`LTIMAEnv` takes) in closed loop with the
    receding-horizon expert; ``seed`` draws the street of ``"random"``, ``"hard"``, ``"mixed"``."""
    env = LTIMAEnv(scenario=scenario, vehicle=vehicle, max_time=max_time)
    trajectory = fly(env, MILPExpert(vehicle, config), seed=seed,
                     max_steps=int(math.ceil(max_time / vehicle.dt)) + 1)
    name = trajectory.scenario
    summary = summarize(trajectory)
    paper_formulation = (config.terminal, config.safe_terminal) == (PAPER_CONFIG.terminal,
                                                                    PAPER_CONFIG.safe_terminal)
    if name in PAPER_OUTCOMES and paper_formulation:
        wider = None
        if name == "paper4":  # "wider" than scenario 2's U-turn, flown the same way
            wider = _lateral(run_scenario("paper2", config, vehicle, max_time).trajectory)
        reproduced, detail = paper_outcome(name, trajectory, wider)
    elif name in PAPER_OUTCOMES:  # the paper's decisions belong to the paper's formulation
        reproduced = None
        detail = (f"{'arrived' if trajectory.arrived else 'did not arrive'}; the paper's "
                  f"decisions are judged under --terminal eq39 --no-safe-terminal")
    else:
        reproduced, detail = None, ("arrived" if trajectory.arrived else "did not arrive")
    return ScenarioResult(name, trajectory, summary, reproduced, detail)


# -- scenarios 3 and 4: where must the building stand? -----------------------------------------
WIDER = 1.0
"""A U-turn is "wider" than scenario 2's when it strays this much farther from the centre
line [m]."""


@dataclass(frozen=True)
class Placement:
    """Scenarios 3 and 4 flown with the building's south-west corner at ``(x, y)``."""

    x: float
    y: float
    valid: bool
    """False when the enlarged building covers the start or the goal."""
    scenario3: bool = False
    """The paper's scenario-3 decision: heading change, then the split-S, clear of it."""
    scenario4: bool = False
    """The paper's scenario-4 decision: a U-turn in hover, clear of it, wider than scenario 2's."""
    lateral4: float | None = None
    """Largest ``|y|`` of scenario 4's flight [m] (None for an invalid placement)."""
    detail3: str = ""


def placement_sweep(corners: list[tuple[float, float]], size: tuple[float, float] = (10.0, 6.0),
                    config: PlannerConfig = PAPER_CONFIG) -> tuple[float, list[Placement]]:
    """Fly scenarios 3 and 4 (12 and 6 m/s) with a ``size`` building at each corner; returns
    scenario 2's largest ``|y|`` (what "wider" is measured against) and one
    :class:`Placement` per corner."""
    from ltima_gym.scenarios import OBSTACLE_HEIGHT, paper_scenario
    from ltima_gym.world import Box, World

    lateral2 = _lateral(run_scenario("paper2", config).trajectory)
    out = []
    for x, y in corners:
        box = Box((x, y, -OBSTACLE_HEIGHT), (x + size[0], y + size[1], OBSTACLE_HEIGHT))
        flights = {}
        try:
            for name in ("paper3", "paper4"):
                base = paper_scenario(name)
                w = base.world
                world = World(goal=w.goal, obstacles=(box,), street=w.street,
                              goal_radius=w.goal_radius, safety_margin=w.safety_margin)
                flights[name] = Scenario(name, world, base.start_state, base.description)
        except ValueError:  # the start or the goal inside the enlarged building
            out.append(Placement(x, y, False))
            continue
        three = run_scenario(flights["paper3"], config)
        four = run_scenario(flights["paper4"], config)
        ok4, _ = paper_outcome("paper4", four.trajectory, lateral2)
        out.append(Placement(x, y, True, bool(three.reproduced), ok4, _lateral(four.trajectory),
                             three.detail))
    return lateral2, out
