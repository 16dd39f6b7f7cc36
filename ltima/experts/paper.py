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

__all__ = ["PAPER_OUTCOMES", "PAPER_CONFIG", "paper_outcome", "run_scenario", "ScenarioResult",
           "Placement", "placement_sweep", "WIDER"]

PAPER_CONFIG = PlannerConfig(terminal="eq39", safe_terminal=False)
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


def _heading_deg(v: np.ndarray) -> float:
    return math.degrees(math.atan2(v[1], v[0]))


def paper_outcome(name: str, trajectory: Trajectory) -> tuple[bool, str]:
    """Whether ``trajectory`` shows the decision the paper reports for scenario ``name``."""
    steps = trajectory.steps
    maneuvers = [s for s in steps if s.maneuver is not None]
    hover = any(s.mode == "hover" for s in steps)
    ok_flight = trajectory.arrived and not trajectory.collided
    if name in ("paper1", "paper3", "paper5"):
        if len(maneuvers) != 1 or maneuvers[0].maneuver != "split-S":
            return False, f"maneuvers flown: {[s.maneuver for s in maneuvers]}"
        entry = maneuvers[0].state
        speed = math.hypot(entry[3], entry[4])
        heading = _heading_deg(entry[3:5])
        detail = f"split-S entered at {speed:.2f} m/s, heading {heading:+.1f} deg"
        if name == "paper1":
            return ok_flight and speed > 14.0, detail
        if name == "paper3":
            return ok_flight and abs(heading) >= 3.0, detail
        return ok_flight and heading >= 1.0, detail  # north-east: turned left of east first
    if name in ("paper2", "paper4"):
        lateral = max(abs(s.state[1]) for s in steps)
        detail = f"no maneuver: {not maneuvers}, hover: {hover}, max abs(y) {lateral:.1f} m"
        return ok_flight and not maneuvers and hover, detail
    if name == "paper6":
        lateral = max(abs(s.state[1]) for s in steps)
        detail = f"no maneuver: {not maneuvers}, hover: {hover}, max abs(y) {lateral:.3f} m"
        return ok_flight and not maneuvers and hover and lateral < 0.5, detail
    return ok_flight, "arrived without collision" if ok_flight else "did not arrive"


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
        reproduced, detail = paper_outcome(name, trajectory)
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

    def lateral(traj: Trajectory) -> float:
        return max(abs(float(s.state[1])) for s in traj.steps)

    lateral2 = lateral(run_scenario("paper2", config).trajectory)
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
        ok4, _ = paper_outcome("paper4", four.trajectory)
        wide = lateral(four.trajectory)
        out.append(Placement(x, y, True, bool(three.reproduced),
                             bool(ok4 and wide >= lateral2 + WIDER), wide, three.detail))
    return lateral2, out
