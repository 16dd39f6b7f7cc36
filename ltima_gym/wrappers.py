"""Wrappers that make the hybrid action usable by off-the-shelf agents."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["FlatBoxAction", "flat_to_hybrid"]


def flat_to_hybrid(actions: np.ndarray, n_choices: int, v_max: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """:class:`FlatBoxAction`'s map on a batch ``(B, P + 1 + D)``: maneuver indices ``(B,)``
    (argmax of the preferences, ties to the lowest) and commands ``(B, D)`` [m/s]."""
    a = np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)
    return np.argmax(a[:, :n_choices], axis=1), a[:, n_choices:] * v_max


class FlatBoxAction(gym.ActionWrapper):
    """Map the hybrid ``Dict`` action to one ``Box(-1, 1, (P + 1 + D,))`` for SB3's PPO and SAC.

    The first ``P + 1`` entries are preferences: the maneuver index is their argmax (ties go to
    the lowest index, so all-equal means "no maneuver"). The last ``D`` entries, times ``v_max``,
    are the velocity command [m/s].
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        space = env.action_space
        if not (isinstance(space, spaces.Dict) and set(space.spaces) == {"maneuver", "velocity"}):
            raise ValueError(f"FlatBoxAction wraps the LTI-MA Dict action space, got {space}")
        self._n_choices = int(space["maneuver"].n)
        self._v_max = float(space["velocity"].high[0])
        self._dim = int(space["velocity"].shape[0])
        self.action_space = spaces.Box(-1.0, 1.0, (self._n_choices + self._dim,), np.float32)

    def action(self, action: Any) -> dict[str, Any]:
        a = np.asarray(action, dtype=float)
        if a.shape != self.action_space.shape or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be a finite array of shape {self.action_space.shape}, "
                             f"got {a!r}")
        maneuver, velocity = flat_to_hybrid(a[None], self._n_choices, self._v_max)
        return {"maneuver": int(maneuver[0]), "velocity": velocity[0]}

    def to_flat(self, action: dict[str, Any]) -> np.ndarray:
        """The flat action that this wrapper maps back to ``action`` (for demonstrations)."""
        flat = np.full(self.action_space.shape, -1.0, dtype=np.float32)
        flat[int(action["maneuver"])] = 1.0
        flat[self._n_choices:] = np.asarray(action["velocity"], dtype=float) / self._v_max
        return flat
