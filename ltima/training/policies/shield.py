"""A shielded policy: the learned policy proposes, the compiled kernel checks, the expert steps in.

The check (:func:`ltima_gym.kernel.step_then_brake`): the proposed step, followed by braking
with a zero velocity command until the vehicle stops, stays out of every enlarged obstacle and
wall (or arrives on the way). A proposal that passes leaves the vehicle in a state from which it
can stay safe indefinitely. The learner's own action is checked first (its fast path), then its
proposals, most likely first (its choices and mixture components, up to ``alternatives``); when
none passes, the MILP expert decides from the current state, and the step is counted
(``fell_back``, ``fallbacks``, ``expert_steps``).

With ``candidates=True`` (``filter:PATH`` in :func:`ltima.training.policies.registry.make_policy`) a
second,
cheap tier comes before the expert: fixed velocity commands (:func:`command_candidates`: the
learner's command scaled and turned, then :func:`ltima_gym.wrappers.command_table`), nearest
the learner's command first, checked the same way in one compiled loop
(:func:`first_safe_command`). Once a checked step has been flown,
braking (the zero command, in the table) passes the check at the next step, so this tier always
finds a safe step and the expert is only called where the start state itself fails the check;
the price is progress: a filtered flight can hover where the expert would have threaded through.

A watchdog (``patience``; :data:`STALL_PATIENCE` for ``shield:PATH``) catches a stalled
flight: after ``patience`` steps in which the shortest path to the goal
(:func:`ltima.experts.cost_to_go.cost_to_go`) has not shrunk by ``progress`` metres, the expert
decides the next ``patience`` steps, then the learner again; those steps are counted as
fallbacks and expert steps.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from numba import njit

from ltima.experts.cost_to_go import cost_to_go
from ltima.experts.policy import MILPExpert
from ltima_gym import kernel
from ltima_gym.env import LTIMAEnv, unwrapped
from ltima_gym.vehicle import Vehicle

__all__ = ["ShieldedPolicy", "proposal_is_safe", "command_candidates", "first_safe_command",
           "STALL_PATIENCE"]

_NO_RAYS = np.empty((0, 3))


@njit(cache=True, nogil=True)
def _first_safe(modes: np.ndarray, params: np.ndarray, mtab: np.ndarray, maff: np.ndarray,
                mpath: np.ndarray, boxes: np.ndarray, world: np.ndarray, ray_inv: np.ndarray,
                ray_range: float, state: np.ndarray, prev_v: np.ndarray, commands: np.ndarray,
                path: np.ndarray, obs: np.ndarray) -> int:
    """Index of the first of ``commands`` ``(M, 3)`` (velocity steps, no maneuver) that passes
    :func:`ltima_gym.kernel.step_then_brake`; -1 if none does."""
    for i in range(commands.shape[0]):
        if kernel.step_then_brake(modes, params, mtab, maff, mpath, boxes, world, ray_inv,
                                  ray_range, state, prev_v, 0, commands[i, 0], commands[i, 1],
                                  commands[i, 2], path, obs) > 0:
            return i
    return -1


def first_safe_command(env: LTIMAEnv, commands: np.ndarray) -> int:
    """Index of the first velocity command of ``commands`` ``(M, D)`` whose step, then braking,
    stays safe from the env's current state (:func:`proposal_is_safe` for each, in one compiled
    loop); -1 if none."""
    env = unwrapped(env)
    cmd = np.zeros((len(commands), 3))
    cmd[:, :np.shape(commands)[1]] = commands
    boxes, world = env.world.packed
    return int(_first_safe(*env.vehicle.packed, boxes, world, _NO_RAYS, env.ray_range,
                           env.state, env.previous_velocity, cmd, *_buffers(env)))


def _buffers(env: LTIMAEnv) -> tuple[np.ndarray, np.ndarray]:
    """Scratch arrays of the kernel's step: a maneuver's path samples, an observation."""
    path = np.empty((max([m.n_samples for m in env.vehicle.maneuvers], default=0) + 2, 3))
    return path, np.empty(env.obs_size, dtype=np.float32)


_SCALES = (0.75, 0.5, 0.25)
_TURNS = np.deg2rad((15.0, -15.0, 30.0, -30.0, 60.0, -60.0))


def proposal_is_safe(env: LTIMAEnv, action: dict[str, Any]) -> bool:
    """Whether ``action`` from the env's current state, then braking, stays safe."""
    env = unwrapped(env)
    maneuver, (cx, cy, cz) = env.parse_action(action)
    boxes, world = env.world.packed
    # no rays: the check needs the path's collisions, not the observation along it
    return kernel.step_then_brake(*env.vehicle.packed, boxes, world, _NO_RAYS, env.ray_range,
                                  env.state, env.previous_velocity, maneuver, cx, cy, cz,
                                  *_buffers(env)) > 0


@functools.cache
def _table(dim: int) -> np.ndarray:
    from ltima_gym.wrappers import command_table

    return command_table(dim)


def command_candidates(command: np.ndarray, v_max: float) -> np.ndarray:
    """``(M, D)`` velocity commands to try when the learner's own fail, nearest ``command``
    first: it scaled by 3/4, 1/2, 1/4, it turned by +-15, +-30, +-60 degrees, then the fixed
    table (hover and 5-20 m/s at 16 headings), all inside the ``v_max`` disc."""
    command = np.asarray(command, dtype=float)
    c, s = np.cos(_TURNS), np.sin(_TURNS)
    turned = np.zeros((len(_TURNS), len(command)))
    turned[:, 0] = c * command[0] - s * command[1]
    turned[:, 1] = s * command[0] + c * command[1]
    near = np.concatenate([np.outer(_SCALES, command), turned])
    table = _table(len(command))
    table = table[np.argsort(np.linalg.norm(table - command, axis=1), kind="stable")]
    out = np.concatenate([near, table])
    speed = np.linalg.norm(out[:, :2], axis=1, keepdims=True)
    return out * np.minimum(1.0, v_max / np.maximum(speed, 1e-12))


STALL_PATIENCE = 10
"""The watchdog's patience of ``shield:PATH``
(:func:`ltima.training.policies.registry.make_policy`), chosen on
the 400 validation streets: behind the shield 100 % arrive with it (the expert on 3.6 % of the
steps), 99.75 % without (3.4 %). ``filter:PATH``, the tier without the MILP, leaves it off:
behind the filter it lifts 99.5 to 100 % only by calling the MILP on 0.2-0.4 % of the steps,
each a 40-300 ms solve."""


class ShieldedPolicy:
    """``learner`` behind a safety filter, with the MILP expert as the fallback."""

    def __init__(self, learner: Any, vehicle: Vehicle, expert: MILPExpert | None = None,
                 alternatives: int = 8, candidates: bool = False,
                 patience: int | None = None, progress: float = 1.0) -> None:
        if patience is not None and not (isinstance(patience, int) and patience >= 1):
            raise ValueError(f"patience must be an integer >= 1 or None, got {patience!r}")
        if not (math.isfinite(progress) and progress > 0):
            raise ValueError(f"progress must be > 0 m, got {progress!r}")
        self.learner = learner
        self.patience, self.progress = patience, float(progress)
        """The stall watchdog: after ``patience`` steps in which the shortest path to the goal
        has not shrunk by ``progress`` metres, the expert decides the next ``patience`` steps
        (``None``: off)."""
        self._best, self._since, self._handover = math.inf, 0, 0
        self.alternatives = alternatives
        self.candidates = candidates
        self.vehicle = vehicle
        self.expert = expert or MILPExpert(vehicle)
        self.fell_back = False
        """Whether the last step was not one of the learner's own proposals."""
        self.by_expert = False
        """Whether the last step was the expert's."""
        self.fallbacks = 0
        """Steps not the learner's own since the policy was made."""
        self.expert_steps = 0
        """Steps handed to the expert since the policy was made."""
        self.env_kwargs = getattr(learner, "env_kwargs", {})
        if candidates:  # compile the candidates' loop now, not inside the first decision
            env = LTIMAEnv("paper1")
            env.reset()
            first_safe_command(env, np.zeros((1, 2)))

    def reset(self) -> None:
        self.learner.reset()
        self.expert.reset()
        self.fell_back = self.by_expert = False
        self._best, self._since, self._handover = math.inf, 0, 0

    def _stalled(self, env: LTIMAEnv) -> bool:
        """Whether the watchdog hands this step to the expert (:attr:`patience`)."""
        if self.patience is None:
            return False
        if self._handover > 0:  # the expert has the controls for a while
            self._handover -= 1
            if self._handover == 0:  # then the learner again, the watchdog re-armed
                self._best, self._since = math.inf, 0
            return True
        left = cost_to_go(env.world).value(env.state)
        if left < self._best - self.progress:
            self._best, self._since = left, 0
        else:
            self._since += 1
        if self._since >= self.patience:
            self._handover = self.patience - 1  # this step and patience - 1 more
            return True
        return False

    def act(self, observation: np.ndarray, env: LTIMAEnv) -> dict[str, Any]:
        env = unwrapped(env)
        self.by_expert = False
        if self._stalled(env):
            self.fell_back = True
            self.fallbacks += 1
            return self._expert_step(env)
        first = self.learner.act(observation, env)  # the learner's own choice (its fast path)
        if proposal_is_safe(env, first):
            self.fell_back = False
            return first
        proposals = [first]
        if hasattr(self.learner, "proposals"):  # its other choices and mixture components
            proposals = self.learner.proposals(observation, env, self.alternatives)
        for proposal in proposals:  # (the first may repeat: its check is ~10 us)
            if proposal_is_safe(env, proposal):
                self.fell_back = False
                return proposal
        self.fell_back = True
        self.fallbacks += 1
        if self.candidates and proposals:
            # checked as flown: the action's float32 command
            commands = command_candidates(proposals[0]["velocity"], self.vehicle.v_max
                                          ).astype(np.float32)
            i = first_safe_command(env, commands.astype(float))
            if i >= 0:
                return {"maneuver": 0, "velocity": commands[i]}
        return self._expert_step(env)

    @property
    def hit_backstop(self) -> bool:
        """Whether the last step was the expert's and its clock backstop cut it short."""
        return self.by_expert and self.expert.hit_backstop

    def _expert_step(self, env: LTIMAEnv) -> dict[str, Any]:
        """The expert's action from the current state, counted as an expert step."""
        self.by_expert = True
        self.expert_steps += 1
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
