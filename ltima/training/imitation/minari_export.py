"""Export demonstrations to Minari, the offline-RL dataset standard (optional extra).

``export_minari("data/demos", "ltima/milp-expert-v0")`` writes the expert's episodes (the actions
flown are the expert's labels) as a Minari dataset under ``$MINARI_DATASETS_PATH`` (default
``~/.minari/datasets``). The dataset describes what it holds:

* its env is the registered id that flew the episodes, ``ltima/RandomStreet-v0`` for random
  streets and ``ltima/HardStreet-v0`` for hard ones, made with the demonstrations' own env
  arguments (ray count and range, time limit), so its observation space is the data's;
* every episode carries the seed that reproduces it: ``env.reset(seed=episode.seed)`` draws the
  same street (a case ``street:S`` or ``hard:S`` is seed ``S``), and replaying the stored
  actions reproduces every stored observation; the episodes are ordered by seed.

A folder that mixes both kinds is refused (export each kind on its own: one Minari dataset has
one env). Needs ``pip install "ltima-gym[minari]"``. DAgger rounds are left out: their flown
actions are the learner's, not the expert's.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ltima.training.common.dataset import episode_ids, read_episode, read_manifest
from ltima.training.common.suites import MAX_TIME

__all__ = ["export_minari", "ENV_OF_KIND"]

ENV_OF_KIND = {"street": "ltima/RandomStreet-v0", "hard": "ltima/HardStreet-v0"}
"""The registered env whose ``reset(seed=S)`` draws the case ``<kind>:S``."""


def export_minari(root: str | Path, dataset_id: str, description: str | None = None) -> Any:
    """Write the expert episodes of the dataset at ``root`` as Minari dataset ``dataset_id``."""
    try:
        import minari
    except ImportError:
        raise ValueError('Minari export needs Minari: pip install "ltima-gym[minari]"') from None
    import gymnasium as gym
    from minari.data_collector import EpisodeBuffer

    import ltima_gym  # noqa: F401  (registers the env ids)

    root = Path(root)
    manifest = read_manifest(root)
    episodes = []
    for stem in episode_ids(root):
        ep = read_episode(root / "episodes" / f"{stem}.npz")
        if str(ep["source"]) == "expert":
            kind, number = str(ep["case"]).split(":")
            episodes.append((kind, int(number), ep))
    if not episodes:
        raise ValueError(f"{root} holds no expert episodes to export")
    kinds = sorted({k for k, _, _ in episodes})
    if len(kinds) > 1 or kinds[0] not in ENV_OF_KIND:
        raise ValueError(f"{root} holds episodes of the kinds {kinds}: a Minari dataset has one "
                         f"env, so export one of {sorted(ENV_OF_KIND)} per folder")
    env_kwargs = {**manifest.get("env_kwargs", {}), "max_time": manifest.get("max_time", MAX_TIME)}
    env = gym.make(ENV_OF_KIND[kinds[0]], **env_kwargs)
    buffer = []
    for i, (_, seed, ep) in enumerate(sorted(episodes, key=lambda e: e[1])):
        t = len(ep["choices"])
        term = np.zeros(t, bool)
        trunc = np.zeros(t, bool)
        term[-1], trunc[-1] = bool(ep["terminated"]), bool(ep["truncated"])
        buffer.append(EpisodeBuffer(
            id=i, seed=seed,
            observations=ep["obs"].astype(np.float32),
            actions={"maneuver": ep["flown_choices"].astype(np.int64),
                     "velocity": ep["flown_velocities"].astype(np.float32)},
            rewards=ep["rewards"].astype(np.float64).tolist(),
            terminations=term.tolist(), truncations=trunc.tolist(),
            infos={"label_ok": np.append(ep["label_ok"], True)}))
    return minari.create_dataset_from_buffers(
        dataset_id, buffer, env=env, algorithm_name="MILPExpert (receding horizon, HiGHS)",
        action_space=env.action_space, observation_space=env.observation_space,
        description=description or f"ltima-gym MILP expert demonstrations from {root}",
        author="ltima-gym", code_permalink="https://github.com/ltima-gym/ltima-gym")
