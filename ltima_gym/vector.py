"""A batch of LTI-MA environments stepped in one compiled loop, for high-throughput learning.

Each env steps through :func:`ltima_gym.kernel.env_step`, the function
:class:`~ltima_gym.env.LTIMAEnv` steps through, so the physics is the same by construction;
``tests/test_vector.py`` checks the batching (same scenarios and actions give the same
observations, rewards and episode ends as the single env).

What it leaves out: trajectory recording, rendering and the per-step ``info`` dictionaries
(``info`` holds batched ``t``, ``maneuver_executed`` and the reward components). Autoreset follows
Gymnasium's ``NEXT_STEP`` mode.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector.utils import batch_space

from ltima_gym import kernel
from ltima_gym.env import LTIMAEnv, RewardWeights, check_reset_options, check_seed
from ltima_gym.scenarios import Scenario
from ltima_gym.vehicle import XCELL, Vehicle

__all__ = ["LTIMAVectorEnv"]

# columns of the kernel's per-env results
_EXECUTED, _DURATION, _MARGIN, _COLLIDED, _ARRIVED, _DIST0, _DIST1 = range(7)


class LTIMAVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` LTI-MA environments stepped together.

    Arguments as :class:`LTIMAEnv` (``scenario``, ``vehicle``, ``max_time``, ``n_rays``,
    ``ray_range``, ``reward``, ``collision_on``, ``random_options``), plus ``num_envs`` and
    ``max_episode_steps``. Obstacle arrays grow to the largest obstacle count loaded so far.
    """

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int, scenario: Any = "random", vehicle: Vehicle = XCELL,
                 max_time: float = 60.0, n_rays: int = 16, ray_range: float = 60.0,
                 reward: RewardWeights | None = None, random_options: dict | None = None,
                 max_episode_steps: int | None = None, render_mode: str | None = None,
                 collision_on: str = "margin") -> None:
        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError("LTIMAVectorEnv does not render; use LTIMAEnv(render_mode=...)")
        if max_episode_steps is not None and not (
                isinstance(max_episode_steps, int) and max_episode_steps >= 1):
            raise ValueError(f"max_episode_steps must be an integer >= 1 or None, got "
                             f"{max_episode_steps!r}")
        self.max_episode_steps = max_episode_steps
        """Also truncate after this many steps (what ``gymnasium.make``'s TimeLimit does)."""
        # the single env validates the arguments and owns the spaces and scenario source
        self._proto = LTIMAEnv(scenario, vehicle, max_time, n_rays, ray_range, reward,
                               collision_on, random_options)
        self.num_envs = num_envs
        self.vehicle = vehicle
        self.single_action_space = self._proto.action_space
        self.single_observation_space = self._proto.observation_space
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        B = num_envs
        self._dim = 2 if vehicle.planar else 3
        self.state = np.zeros((B, 6))
        self.previous_velocity = np.zeros((B, 3))
        self.t = np.zeros(B)
        self._steps = np.zeros(B, dtype=np.int64)
        self.scenarios: list[Scenario | None] = [None] * B
        self._boxes = np.zeros((B, kernel.BOX_SETS, 0, 3))
        self._counts = np.zeros(B, dtype=np.int64)
        self._world = np.zeros((B, kernel.WORLD_COLS))
        self._obs = np.zeros((B, self._proto._obs_size), dtype=np.float32)
        self._out = np.zeros((B, 7))
        self._autoreset = np.zeros(B, dtype=bool)
        self._was_reset = False
        self._env_rngs: list[np.random.Generator] | None = None

    @property
    def single_env(self) -> LTIMAEnv:
        """The single env of the same arguments that owns the spaces and the scenario source
        (never stepped): what an observation and an action of every sub-env mean."""
        return self._proto

    def scenario(self, i: int) -> Scenario:
        """The scenario sub-env ``i`` flies now (a ``ValueError`` before the first reset)."""
        sc = self.scenarios[i]
        if sc is None:
            raise ValueError("the vector env has no scenario before reset(): call reset() first")
        return sc

    # -- resets -------------------------------------------------------------------------------
    def _load(self, i: int, options: dict | None) -> None:
        proto = self._proto
        source = proto._scenario_source
        if options and "scenario" in options:
            source = proto._scenario_factory(options["scenario"])
        sc = source(self.np_random if self._env_rngs is None else self._env_rngs[i])
        if self.vehicle.planar and (sc.start_state[2] != 0.0 or sc.start_state[5] != 0.0):
            raise ValueError(f"scenario {sc.name!r}: a planar vehicle needs z = vz = 0 at the "
                             f"start, got z={sc.start_state[2]}, vz={sc.start_state[5]}")
        self.vehicle.mode_of(sc.start_state)
        boxes, scalars = sc.world.packed
        n = boxes.shape[1]
        if n > self._boxes.shape[2]:  # grow for everyone
            grown = np.zeros((self.num_envs, kernel.BOX_SETS, n, 3))
            grown[:, :, :self._boxes.shape[2]] = self._boxes
            self._boxes = grown
        self._boxes[i, :, :n] = boxes
        self._counts[i] = n
        self._world[i] = scalars
        self.scenarios[i] = sc
        self.state[i] = sc.start_state
        self.previous_velocity[i] = sc.start_state[3:6]
        self.t[i] = 0.0
        self._steps[i] = 0
        modes, params, table = self.vehicle.packed[:3]
        kernel.observe(modes, params, table, self._boxes[i, :, :n], scalars,
                       self._proto._ray_inv, self._proto.ray_range, self.state[i],
                       self.previous_velocity[i], self._obs[i])

    def reset(self, *, seed: int | list[int] | None = None,
              options: dict | None = None) -> tuple[np.ndarray, dict]:
        check_reset_options(options)
        if isinstance(seed, (list, tuple)):  # one seed per env, as SyncVectorEnv takes them
            if len(seed) != self.num_envs:
                raise ValueError(f"seed must be one integer or a list of {self.num_envs} (one per "
                                 f"env), got a list of {len(seed)}")
            for s in seed:
                check_seed(s)
            self._np_random, self._np_random_seed = gym.utils.seeding.np_random(seed[0])
            self._env_rngs = [gym.utils.seeding.np_random(s)[0] for s in seed]
        else:
            check_seed(seed)
            self._env_rngs = None
            if seed is not None:
                self._np_random, self._np_random_seed = gym.utils.seeding.np_random(seed)
            elif not hasattr(self, "_np_random") or self._np_random is None:
                self._np_random, self._np_random_seed = gym.utils.seeding.np_random()
        for i in range(self.num_envs):
            self._load(i, options)
        self._autoreset[:] = False
        self._was_reset = True
        return self._obs.copy(), {}

    def reset_done(self, done: np.ndarray) -> np.ndarray:
        """Restart now the envs where ``done`` (a ``(B,)`` bool array) instead of at the next
        step (same-step autoreset, what stable-baselines3 expects); returns the observations."""
        done = np.asarray(done, dtype=bool)
        if done.shape != (self.num_envs,):
            raise ValueError(f"done must be a ({self.num_envs},) bool array, got {done.shape}")
        for i in np.flatnonzero(done):
            self._load(int(i), None)
        self._autoreset &= ~done
        return self._obs.copy()

    # -- the batched automaton ----------------------------------------------------------------
    def step(self, actions: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        if not self._was_reset:
            raise gym.error.ResetNeeded("call reset() before step(): no env has a scenario yet")
        B, veh = self.num_envs, self.vehicle
        try:
            man = np.asarray(actions["maneuver"])
            cmd = np.asarray(actions["velocity"])
        except (KeyError, TypeError, IndexError):
            raise ValueError('actions must be a dict {"maneuver": (B,) integers, "velocity": '
                             f'(B, {self._dim}) numbers}}, got {type(actions).__name__}') from None
        if man.shape != (B,) or cmd.shape != (B, self._dim):
            raise ValueError(f"actions need maneuver shape ({B},) and velocity ({B}, "
                             f"{self._dim}), got {man.shape} and {cmd.shape}")
        if man.dtype.kind not in "iu":  # 1.9 is not a maneuver; True is not an index
            raise ValueError(f"maneuver must hold integers, got dtype {man.dtype}")
        if cmd.dtype.kind not in "iuf":
            raise ValueError(f"velocity must hold numbers, got dtype {cmd.dtype}")
        cmd = cmd.astype(float)
        if not (np.all((man >= 0) & (man <= veh.n_maneuvers)) and np.all(
                np.abs(cmd) <= veh.v_max * (1 + 1e-6))):  # False for NaN
            raise ValueError(f"maneuver must be in [0, {veh.n_maneuvers}] and velocity finite "
                             f"within +-{veh.v_max} m/s")
        proto, out = self._proto, self._out
        nxt = np.empty_like(self.state)
        bad = kernel.vector_step(*veh.packed, self._boxes, self._counts, self._world,
                                 proto._ray_inv, proto.ray_range, proto._contact_only,
                                 self.state, self.previous_velocity,
                                 np.ascontiguousarray(man, dtype=np.int64),
                                 np.ascontiguousarray(cmd), nxt, self._obs, out)
        if bad >= 0:
            veh.mode_of(self.state[bad])  # raises: the speed lies in no mode
            raise AssertionError("the kernel and Vehicle.mode_of disagree on the mode")
        duration = out[:, _DURATION].copy()
        arrived, collided = out[:, _ARRIVED] > 0, out[:, _COLLIDED] > 0
        executed = out[:, _EXECUTED] >= 0
        progress = (out[:, _DIST0] - out[:, _DIST1]) / veh.v_max
        w = proto.reward_weights
        reward = (-w.time * duration + w.goal * arrived - w.collision * collided
                  + w.progress * progress)
        self.previous_velocity = self.state[:, 3:6].copy()
        self.state = nxt
        self.t = self.t + duration
        terminated = arrived | collided
        self._steps += 1
        truncated = ~terminated & (self.t >= proto.max_time - 1e-9)
        if self.max_episode_steps is not None:
            truncated |= ~terminated & (self._steps >= self.max_episode_steps)
        cost = out[:, _MARGIN] > 0  # info["cost"] of the single env: entered a safety margin
        # -- autoreset (NEXT_STEP): envs that ended last step restart now --
        if self._autoreset.any():
            r = self._autoreset
            cost = cost & ~r
            for i in np.flatnonzero(r):
                self._load(int(i), None)
            reward = np.where(r, 0.0, reward)
            terminated = terminated & ~r
            truncated = truncated & ~r
            executed = executed & ~r
        self._autoreset = terminated | truncated
        info = {"t": self.t.copy(), "maneuver_executed": executed, "cost": cost.astype(float),
                "rewards": {"time": -duration, "goal": arrived.astype(float),
                            "collision": collided.astype(float), "progress": progress}}
        return self._obs.copy(), reward, terminated, truncated, info
