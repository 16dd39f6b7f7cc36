"""Baseline policies that need no training: the random policy (the 0 of the normalised score),
the straight goal-seeker and the route follower (what any learned policy should beat)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from ltima.experts.cost_to_go import CostToGo, cost_to_go
from ltima.experts.milp import disc_radius
from ltima_gym.env import LTIMAEnv, unwrapped
from ltima_gym.world import World

__all__ = ["RandomPolicy", "GoalSeeker", "RouteFollower"]


class RandomPolicy:
    """Uniform over the allowed choices and the velocity box: the 0 of the normalised score."""

    def __init__(self, seed: int = 0) -> None:
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        pass

    def act(self, observation: np.ndarray, env: LTIMAEnv) -> dict[str, Any]:
        env = unwrapped(env)
        allowed = np.flatnonzero(env.action_masks())
        v_max = env.vehicle.v_max
        dim = env.velocity_dim
        return {"maneuver": int(self.rng.choice(allowed)),
                "velocity": self.rng.uniform(-v_max, v_max, dim).astype(np.float32)}

    def predict(self, observations: np.ndarray, masks: np.ndarray,
                extra: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        masks = np.atleast_2d(masks)
        choices = np.array([self.rng.choice(np.flatnonzero(m)) for m in masks])
        return choices, self.rng.uniform(-1, 1, (len(masks), 2)).astype(np.float32)


class GoalSeeker:
    """Fly ``speed`` [m/s] straight at the goal, no maneuver, whatever stands in the way: the
    heuristic floor (it ignores obstacles and walls, so it arrives where the way is clear)."""

    name = "goal-seeker"

    def __init__(self, speed: float = 12.0) -> None:
        if not (isinstance(speed, (int, float)) and 0 < speed < float("inf")):
            raise ValueError(f"speed must be a finite number > 0 [m/s], got {speed!r}")
        self.speed = float(speed)

    def reset(self) -> None:
        pass

    def act(self, observation: np.ndarray, env: LTIMAEnv) -> dict[str, Any]:
        env = unwrapped(env)
        dim = env.velocity_dim
        to_goal = np.asarray(env.world.goal, dtype=float)[:dim] - env.state[:dim]
        norm = float(np.linalg.norm(to_goal))
        speed = min(self.speed, env.vehicle.v_max)
        command = to_goal / norm * speed if norm > 1e-9 else np.zeros(dim)
        return {"maneuver": 0, "velocity": command.astype(np.float32)}


class RouteFollower:
    """Fly the shortest path around the obstacles (the expert's cost-to-go graph, built on the
    margins widened by ``clearance`` so that the path keeps clear of the true ones), heading for
    its next corner at a speed from which the vehicle can still brake to a stop there:
    ``min(speed, sqrt(2 a d))``, ``a`` the fraction ``brake`` of the plan's acceleration disc
    (3 m/s^2 for the X-Cell; less than all of it, for the velocity loop's lag), ``d`` the
    distance to the corner, at least ``floor``; the goal is flown at ``speed``. No maneuver. The
    heuristic that knows the map, but not the vehicle. Defaults chosen on 80 validation streets
    (40 random, 40 hard; clearance 0.5-4.5 m, brake 0.1-1, speed 12-15 m/s): 64/80 arrive, the
    random ones all, 24 of the hard ones (the goal-seeker: 36/80, no hard one)."""

    name = "route-follower"

    def __init__(self, speed: float = 15.0, clearance: float = 0.5, brake: float = 0.15,
                 floor: float = 3.0) -> None:
        for what, value in (("speed", speed), ("floor", floor), ("brake", brake),
                            ("clearance", clearance)):
            ok = isinstance(value, (int, float)) and math.isfinite(value)
            if not (ok and (value >= 0 if what == "clearance" else value > 0)):
                raise ValueError(f"{what} must be a finite number "
                                 f"{'>= 0 [m]' if what == 'clearance' else '> 0'}, got {value!r}")
        self.speed, self.clearance, self.floor = float(speed), float(clearance), float(floor)
        self.brake = float(brake)
        self._world: World | None = None
        self._graphs: tuple[CostToGo, ...] = ()

    def reset(self) -> None:
        self._world, self._graphs = None, ()

    def _route(self, world: World) -> tuple[CostToGo, ...]:
        """The widened world's graph, then the true one's (for a state inside a widened margin)."""
        if world is not self._world:
            try:
                widened = dataclasses.replace(world,
                                              safety_margin=world.safety_margin + self.clearance)
                self._graphs = (cost_to_go(widened), cost_to_go(world))
            except ValueError:  # a street too narrow for the wider margin
                self._graphs = (cost_to_go(world),)
            self._world = world
        return self._graphs

    def act(self, observation: np.ndarray, env: LTIMAEnv) -> dict[str, Any]:
        env = unwrapped(env)
        p = np.asarray(env.state[:2], dtype=float)
        target, corner = np.asarray(env.world.goal[:2], dtype=float), False
        for graph in self._route(env.world):
            j = graph.first_node(p)
            if j >= 0:
                target, corner = graph.nodes[j], j != 0  # node 0 is the goal
                break
        gap = target - p
        d = float(np.linalg.norm(gap))
        speed = min(self.speed, env.vehicle.v_max)
        if corner:
            a = self.brake * min(disc_radius(m, 1.0) for m in env.vehicle.modes)
            speed = min(speed, max(self.floor, math.sqrt(2.0 * a * d)))
        command = gap / d * speed if d > 1e-9 else np.zeros(2)
        if env.velocity_dim == 3:
            command = np.append(command, 0.0)
        return {"maneuver": 0, "velocity": command.astype(np.float32)}
