"""Declarative registration of the environments (done on ``import ltima_gym``)."""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

__all__ = ["ENV_IDS", "register_envs"]

_ENTRY = "ltima_gym.env:LTIMAEnv"
_VECTOR_ENTRY = "ltima_gym.vector:LTIMAVectorEnv"  # gymnasium.make_vec(..., "vector_entry_point")
_SPECS: list[dict] = [
    # Configurable: pass scenario=..., vehicle=..., reward=... to gymnasium.make.
    dict(id="ltima/Helicopter-v0", kwargs={"scenario": "paper1"},
         max_episode_steps=100, reward_threshold=75.0),
    *(dict(id=f"ltima/PaperScenario{i}-v0", kwargs={"scenario": f"paper{i}"},
           max_episode_steps=100, reward_threshold=75.0) for i in range(1, 7)),
    # A new procedural street at every reset, drawn from reset(seed=...).
    dict(id="ltima/RandomStreet-v0", kwargs={"scenario": "random"},
         max_episode_steps=100, reward_threshold=60.0),
    # Streets of the hard generator (slaloms, chicanes, pockets; ltima_gym.hard_set), and an
    # even mix of the two generators.
    dict(id="ltima/HardStreet-v0", kwargs={"scenario": "hard"},
         max_episode_steps=100, reward_threshold=50.0),
    dict(id="ltima/MixedStreet-v0", kwargs={"scenario": "mixed"},
         max_episode_steps=100, reward_threshold=55.0),
]
ENV_IDS: tuple[str, ...] = tuple(spec["id"] for spec in _SPECS)


def register_envs() -> None:
    """Register every id once (idempotent)."""
    for spec in _SPECS:
        if spec["id"] not in registry:
            register(entry_point=_ENTRY, vector_entry_point=_VECTOR_ENTRY, **spec)
