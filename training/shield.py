"""A shielded policy: the learned policy proposes, the compiled kernel checks, the expert steps in.

The check (:func:`ltima_gym.kernel.step_then_brake`): the proposed step, followed by braking
with a zero velocity command until the vehicle stops, stays out of every enlarged obstacle and
wall (or arrives on the way). A proposal that passes leaves the vehicle in a state from which it
can stay safe indefinitely; one that fails is replaced by the MILP expert's decision from the
current state, and counted (``fell_back``, ``fallbacks``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from experts.policy import MILPExpert
from ltima_gym import kernel
from ltima_gym.env import LTIMAEnv
from ltima_gym.vehicle import Vehicle

__all__ = ["ShieldedPolicy", "proposal_is_safe"]


def proposal_is_safe(env: LTIMAEnv, action: dict[str, Any]) -> bool:
    """Whether ``action`` from the env's current state, then braking, stays safe."""
    env = env.unwrapped if hasattr(env, "unwrapped") else env
    maneuver, (cx, cy, cz) = env._parse_action(action)
    boxes, world = env.world.packed
    path = np.empty((max([m.n_samples for m in env.vehicle.maneuvers], default=0) + 2, 3))
    obs = np.empty(env.observation_space.shape[0], dtype=np.float32)
    return kernel.step_then_brake(*env.vehicle.packed, boxes, world, env._ray_inv, env.ray_range,
                                  env.state, env.previous_velocity, maneuver, cx, cy, cz, path,
                                  obs) > 0


class ShieldedPolicy:
    """``learner`` behind a safety filter, with the MILP expert as the fallback."""

    def __init__(self, learner: Any, vehicle: Vehicle, expert: MILPExpert | None = None) -> None:
        self.learner = learner
        self.expert = expert or MILPExpert(vehicle)
        self.fell_back = False
        self.fallbacks = 0
        self.steps = 0
        self.path = getattr(learner, "path", None)

    def reset(self) -> None:
        self.learner.reset()
        self.expert.reset()
        self.fell_back = False

    def act(self, observation: np.ndarray, env: LTIMAEnv) -> dict[str, Any]:
        env = env.unwrapped if hasattr(env, "unwrapped") else env
        proposal = self.learner.act(observation, env)
        self.steps += 1
        self.fell_back = not proposal_is_safe(env, proposal)
        if not self.fell_back:
            return proposal
        self.fallbacks += 1
        return self.expert.decide(env.state, env.previous_velocity, env.world).action

    def predict(self, observations: np.ndarray, masks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.learner.predict(observations, masks)
