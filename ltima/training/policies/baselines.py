"""Baseline policies that need no training: the random policy (the 0 of the normalised score)
and the straight goal-seeker (what any learned policy should beat)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ltima_gym.env import LTIMAEnv, unwrapped

__all__ = ["RandomPolicy", "GoalSeeker"]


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
