"""Wrappers that make the hybrid action usable by off-the-shelf agents."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["FlatBoxAction", "flat_to_hybrid", "DiscreteAction", "command_table",
           "discrete_to_hybrid", "discrete_masks", "COMMAND_SPEEDS", "COMMAND_HEADINGS"]

COMMAND_SPEEDS = (5.0, 10.0, 15.0, 20.0)
"""Speeds [m/s] of :class:`DiscreteAction`'s velocity commands (and hover, 0)."""
COMMAND_HEADINGS = 16
"""Headings of :class:`DiscreteAction`'s velocity commands, evenly spaced from east."""


def _hybrid_spaces(space: spaces.Dict) -> tuple[spaces.Discrete, spaces.Box]:
    """The ``maneuver`` and ``velocity`` parts of the LTI-MA action space."""
    maneuver, velocity = space["maneuver"], space["velocity"]
    assert isinstance(maneuver, spaces.Discrete) and isinstance(velocity, spaces.Box)
    return maneuver, velocity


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
        maneuver, velocity = _hybrid_spaces(space)
        self._n_choices = int(maneuver.n)
        self._v_max = float(velocity.high[0])
        self._dim = int(velocity.shape[0])
        self._shape = (self._n_choices + self._dim,)
        self.action_space = spaces.Box(-1.0, 1.0, self._shape, np.float32)

    def action(self, action: Any) -> dict[str, Any]:
        a = np.asarray(action, dtype=float)
        if a.shape != self._shape or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be a finite array of shape {self._shape}, "
                             f"got {a!r}")
        maneuver, velocity = flat_to_hybrid(a[None], self._n_choices, self._v_max)
        return {"maneuver": int(maneuver[0]), "velocity": velocity[0]}

    def to_flat(self, action: dict[str, Any]) -> np.ndarray:
        """The flat action that this wrapper maps back to ``action`` (for demonstrations)."""
        flat = np.full(self._shape, -1.0, dtype=np.float32)
        flat[int(action["maneuver"])] = 1.0
        flat[self._n_choices:] = np.asarray(action["velocity"], dtype=float) / self._v_max
        return flat


def command_table(dim: int = 2, speeds: tuple[float, ...] = COMMAND_SPEEDS,
                  headings: int = COMMAND_HEADINGS) -> np.ndarray:
    """``(1 + len(speeds) * headings, dim)`` planar velocity commands [m/s]: zero (hover),
    then every speed at every heading (``2 pi k / headings`` from +x)."""
    angles = 2.0 * np.pi * np.arange(headings) / headings
    rows = [np.zeros(dim)]
    for speed in speeds:
        for a in angles:
            row = np.zeros(dim)
            row[:2] = speed * np.cos(a), speed * np.sin(a)
            rows.append(row)
    return np.array(rows)


def discrete_to_hybrid(actions: np.ndarray, table: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """:class:`DiscreteAction`'s map on a batch ``(B,)``: index ``k < K = len(table)`` flies
    the mode with command ``table[k]``; ``K + m`` starts maneuver ``m`` (maneuver index
    ``m + 1``, zero command)."""
    a = np.asarray(actions).astype(np.int64).reshape(-1)
    n = len(table)
    maneuver = np.where(a >= n, a - n + 1, 0)
    velocity = np.where((a < n)[:, None], table[np.minimum(a, n - 1)], 0.0)
    return maneuver, velocity


def discrete_masks(masks: np.ndarray, n_commands: int) -> np.ndarray:
    """:class:`DiscreteAction`'s masks ``(B, K + P)`` from the hybrid action's ``(B, P + 1)``:
    every one of the ``K`` commands allowed (they fly the mode), then the maneuvers' flags."""
    masks = np.atleast_2d(np.asarray(masks, dtype=bool))
    return np.concatenate([np.ones((len(masks), n_commands), bool), masks[:, 1:]], axis=1)


class DiscreteAction(gym.ActionWrapper):
    """Map the hybrid ``Dict`` action to one ``Discrete(K + P)`` for sb3-contrib's MaskablePPO.

    The first ``K`` actions fly the mode with a fixed velocity command (:func:`command_table`:
    hover and 4 speeds x 16 headings by default); action ``K + m`` starts maneuver ``m``.
    :meth:`action_masks` allows every command and the maneuvers the env allows now.
    """

    def __init__(self, env: gym.Env, table: np.ndarray | None = None) -> None:
        super().__init__(env)
        space = env.action_space
        if not (isinstance(space, spaces.Dict) and set(space.spaces) == {"maneuver", "velocity"}):
            raise ValueError(f"DiscreteAction wraps the LTI-MA Dict action space, got {space}")
        maneuver, velocity = _hybrid_spaces(space)
        dim = int(velocity.shape[0])
        self.table = command_table(dim) if table is None else np.asarray(table, dtype=float)
        if self.table.ndim != 2 or self.table.shape[1] != dim:
            raise ValueError(f"table must be (K, {dim}) velocity commands, got "
                             f"{self.table.shape}")
        self._n_maneuvers = int(maneuver.n) - 1
        self._n_actions = len(self.table) + self._n_maneuvers
        self.action_space = spaces.Discrete(self._n_actions)

    def action(self, action: Any) -> dict[str, Any]:
        if isinstance(action, np.ndarray) and action.shape == ():
            action = action.item()
        if (isinstance(action, bool) or not isinstance(action, (int, np.integer))
                or not 0 <= action < self._n_actions):
            raise ValueError(f"action must be an integer in [0, {self._n_actions - 1}], "
                             f"got {action!r}")
        maneuver, velocity = discrete_to_hybrid(np.array([action]), self.table)
        return {"maneuver": int(maneuver[0]), "velocity": velocity[0].astype(np.float32)}

    def action_masks(self) -> np.ndarray:
        """``(K + P,)``: every command, and the maneuvers the wrapped env allows now."""
        masks = self.env.unwrapped.action_masks()  # type: ignore[attr-defined]
        return discrete_masks(masks, len(self.table))[0]
