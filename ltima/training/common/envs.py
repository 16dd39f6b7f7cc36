"""What an env's observations and actions mean, and how the trainers build envs.

A checkpoint records :func:`env_spec` of the env it was trained on; :func:`require_same_env`
refuses an env whose observation or action means something else. :func:`registered_spec` and
:func:`make_vector_env` build the compiled vector env of a registered ``ltima/`` id.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from ltima_gym.env import LTIMAEnv, RewardWeights, unwrapped
from ltima_gym.vector import LTIMAVectorEnv

__all__ = ["env_spec", "require_same_env", "observation_masks", "registered_spec",
           "make_vector_env", "check_env_spec"]


def env_spec(env: LTIMAEnv) -> dict[str, Any]:
    """What an observation and an action of ``env`` mean: a checkpoint is valid only for this."""
    env = unwrapped(env)
    return {
        "obs_size": env.obs_size,
        "observation_slices": {k: [s.start, s.stop] for k, s in env.observation_slices.items()},
        "choices": list(env.maneuver_names),
        "velocity_dim": env.velocity_dim,
        "v_max": float(env.vehicle.v_max),
        "ray_range": float(env.ray_range),
        "modes": [m.name for m in env.vehicle.modes],
        "dt": float(env.vehicle.dt),
    }



def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_positive(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and 0 < x < float("inf")


def check_env_spec(spec: Any, where: str) -> dict[str, Any]:
    """``spec`` if it is a complete env spec (what :func:`env_spec` writes), else a
    ``ValueError`` naming ``where`` and the first entry that is missing or malformed."""
    if not isinstance(spec, dict) or not spec:
        raise ValueError(f"{where}: the env spec must be a non-empty object, got {spec!r:.80}")
    checks = {
        "obs_size": lambda v: _is_int(v) and v > 0,
        "observation_slices": lambda v: isinstance(v, dict) and "maneuvers" in v and all(
            isinstance(s, list) and len(s) == 2 and all(map(_is_int, s)) for s in v.values()),
        "choices": lambda v: isinstance(v, list) and v and all(isinstance(c, str) for c in v),
        "velocity_dim": lambda v: v in (2, 3) and _is_int(v),
        "v_max": _is_positive, "ray_range": _is_positive, "dt": _is_positive,
        "modes": lambda v: isinstance(v, list) and all(isinstance(m, str) for m in v),
    }
    for key, ok in checks.items():
        if key not in spec:
            raise ValueError(f"{where}: the env spec has no {key!r} (it holds {sorted(spec)})")
        if not ok(spec[key]):
            raise ValueError(f"{where}: the env spec's {key!r} is malformed: {spec[key]!r:.80}")
    return spec

def require_same_env(trained: dict[str, Any], here: dict[str, Any], who: str,
                     where: str = "here") -> None:
    """Refuse an env (spec ``here``) whose observation or action means something else than in
    the env ``who`` was trained on (spec ``trained``), naming the first difference."""
    for k in trained:
        if here.get(k) != trained[k]:
            raise ValueError(f"{who} was trained on another env: {k} is {trained[k]!r} there "
                             f"and {here.get(k)!r} {where}")


def observation_masks(obs: np.ndarray, spec: dict[str, Any]) -> np.ndarray:
    """The action masks ``(B, P + 1)`` that observations ``(B, obs_size)`` of the env of
    ``spec`` carry: "fly the mode" always allowed, a maneuver where its entry flag is set."""
    obs = np.atleast_2d(obs)
    a, b = spec["observation_slices"]["maneuvers"]
    return np.concatenate([np.ones((obs.shape[0], 1), bool), obs[:, a:b] > 0.5], axis=1)



def registered_spec(env_id: str) -> gym.envs.registration.EnvSpec:
    """The gymnasium spec of a registered ``ltima/`` id; an unknown id is a clear error."""
    import ltima_gym  # noqa: F401 (registers the ids)

    ids = sorted(k for k in gym.registry if k.startswith("ltima/"))
    if env_id not in ids:
        raise ValueError(f"unknown env id {env_id!r}; choose one of {ids}")
    return gym.spec(env_id)


def make_vector_env(env_id: str, num_envs: int, scenario: Any = None,
                    reward: RewardWeights | None = None) -> LTIMAVectorEnv:
    """The compiled vector env of a registered ``ltima/`` id, through ``gymnasium.make_vec``
    (its ``vector_entry_point``, kwargs and step limit; ``scenario`` and ``reward``, if given,
    replace the id's)."""
    registered_spec(env_id)
    kwargs: dict[str, Any] = {} if scenario is None else {"scenario": scenario}
    if reward is not None:
        kwargs["reward"] = reward
    vec = gym.make_vec(env_id, num_envs, vectorization_mode="vector_entry_point", **kwargs)
    assert isinstance(vec, LTIMAVectorEnv)
    return vec
