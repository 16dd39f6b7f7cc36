"""An SB3 ``VecEnv`` over the compiled :class:`~ltima_gym.vector.LTIMAVectorEnv`.

``LTIMAVecEnv(n_envs, env_kwargs)`` steps every env in one compiled loop, with the flat Box
action of :class:`~ltima_gym.wrappers.FlatBoxAction` (what SB3's PPO and SAC act on) or, with
``action="discrete"``, :class:`~ltima_gym.wrappers.DiscreteAction`'s (sb3-contrib's
MaskablePPO, which reads ``env_method("action_masks")``), SB3's
same-step autoreset, and ``info["terminal_observation"]``, ``info["is_success"]`` and
``info["episode"]`` on the step an episode ends, as SB3 and the RL Zoo read them. ``DummyVecEnv`` of
``FlatBoxAction(LTIMAEnv)``
is the same MDP, stepped one Python env at a time.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from ltima.training.common.envs import env_spec, observation_masks
from ltima_gym.vector import LTIMAVectorEnv
from ltima_gym.wrappers import command_table, discrete_masks, discrete_to_hybrid, flat_to_hybrid

__all__ = ["LTIMAVecEnv"]


class LTIMAVecEnv(VecEnv):
    """``n_envs`` LTI-MA envs for SB3, stepped by the compiled vector kernel."""

    def __init__(self, n_envs: int, env_kwargs: dict[str, Any] | None = None,
                 max_episode_steps: int | None = 100, action: str = "box") -> None:
        if action not in ("box", "discrete"):
            raise ValueError(f'action must be "box" or "discrete", got {action!r}')
        self.vec = LTIMAVectorEnv(n_envs, max_episode_steps=max_episode_steps,
                                  **(env_kwargs or {}))
        velocity = self.vec.single_env.action_space["velocity"]
        assert isinstance(velocity, spaces.Box)
        self._n_choices = len(self.vec.single_env.maneuver_names)
        self._v_max = float(velocity.high[0])
        dim = self.vec.single_env.velocity_dim
        self.table = command_table(dim) if action == "discrete" else None
        space: spaces.Space = (
            spaces.Box(-1.0, 1.0, (self._n_choices + dim,), np.float32) if self.table is None
            else spaces.Discrete(len(self.table) + self._n_choices - 1))
        super().__init__(n_envs, self.vec.single_observation_space, space)
        self.env_spec = env_spec(self.vec.single_env)
        """The env's spec (:func:`ltima.training.common.envs.env_spec`): what a checkpoint
        records."""
        self._obs: np.ndarray | None = None
        self._actions: np.ndarray | None = None
        self._seed: int | None = None
        self._returns = np.zeros(n_envs)
        self._lengths = np.zeros(n_envs, dtype=np.int64)

    def reset(self) -> np.ndarray:
        obs, _ = self.vec.reset(seed=self._seed)
        self._seed = None
        self._returns[:] = 0.0
        self._lengths[:] = 0
        self._obs = obs
        return obs

    def action_masks(self) -> np.ndarray:
        """``(n_envs, K + P)`` under ``action="discrete"``: every command, and the maneuvers
        each env's current observation allows."""
        if self.table is None:
            raise AttributeError("action masks belong to the discrete action")
        if self._obs is None:
            raise ValueError("no observation before reset(): call reset() first")
        return discrete_masks(observation_masks(self._obs, self.env_spec), len(self.table))

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        if self.table is None:
            man, vel = flat_to_hybrid(self._actions, self._n_choices, self._v_max)
        else:
            man, vel = discrete_to_hybrid(self._actions, self.table)
        obs, reward, terminated, truncated, info = self.vec.step(
            {"maneuver": man.astype(np.int64), "velocity": vel})
        done = terminated | truncated
        self._returns += reward
        self._lengths += 1
        arrived = info["rewards"]["goal"] > 0
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done.any():
            terminal = obs.copy()
            obs = self.vec.reset_done(done)
            for i in np.flatnonzero(done):
                infos[i] = {"terminal_observation": terminal[i],
                            "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                            "is_success": bool(arrived[i]),
                            "episode": {"r": float(self._returns[i]),
                                        "l": int(self._lengths[i])}}
            self._returns[done] = 0.0
            self._lengths[done] = 0
        self._obs = obs
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        pass

    def seed(self, seed: int | None = None) -> Sequence[None]:
        self._seed = seed
        return [None] * self.num_envs

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.vec, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.vec, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        if method_name == "action_masks" and self.table is not None:
            masks = self.action_masks()
            return [masks[i] for i in self._indices(indices)]
        raise NotImplementedError(f"LTIMAVecEnv has no per-env method {method_name!r} (only "
                                  f"action_masks, under the discrete action); use .vec")

    def has_attr(self, attr_name: str) -> bool:
        if attr_name == "action_masks":
            return self.table is not None
        return hasattr(self.vec, attr_name)

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def _indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)
