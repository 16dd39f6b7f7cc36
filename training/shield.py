"""A shielded policy: the learned policy proposes, the compiled kernel checks, the expert steps in.

The check (:func:`ltima_gym.kernel.step_then_brake`): the proposed step, followed by braking
with a zero velocity command until the vehicle stops, stays out of every enlarged obstacle and
wall (or arrives on the way). A proposal that passes leaves the vehicle in a state from which it
can stay safe indefinitely. The learner's proposals are tried most likely first (its choice and
mixture components, up to ``alternatives``); when none passes, the MILP expert decides from the
current state, and the step is counted (``fell_back``, ``fallbacks``).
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

    def __init__(self, learner: Any, vehicle: Vehicle, expert: MILPExpert | None = None,
                 alternatives: int = 8) -> None:
        self.learner = learner
        self.alternatives = alternatives
        self.expert = expert or MILPExpert(vehicle)
        self.fell_back = False
        self.fallbacks = 0
        """Steps handed to the expert since the policy was made."""
        self.env_kwargs = getattr(learner, "env_kwargs", {})

    def reset(self) -> None:
        self.learner.reset()
        self.expert.reset()
        self.fell_back = False

    def act(self, observation: np.ndarray, env: LTIMAEnv) -> dict[str, Any]:
        env = env.unwrapped if hasattr(env, "unwrapped") else env
        if hasattr(self.learner, "proposals"):
            proposals = self.learner.proposals(observation, env, self.alternatives)
        else:
            proposals = [self.learner.act(observation, env)]
        for proposal in proposals:
            if proposal_is_safe(env, proposal):
                self.fell_back = False
                return proposal
        self.fell_back = True
        self.fallbacks += 1
        return self.expert.decide(env.state, env.previous_velocity, env.world).action

    @property
    def spec(self) -> dict[str, Any] | None:
        return getattr(self.learner, "spec", None)

    @property
    def features(self) -> tuple[str, ...]:
        return getattr(self.learner, "features", ())

    def predict(self, observations: np.ndarray, masks: np.ndarray,
                extra: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        return self.learner.predict(observations, masks, extra)
