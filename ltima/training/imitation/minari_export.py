"""Export demonstrations to Minari, the offline-RL dataset standard (optional extra).

``export_minari("data/demos", "ltima/milp-expert-v0")`` writes the expert's episodes (the actions
flown are the expert's labels) as a Minari dataset under ``$MINARI_DATASETS_PATH`` (default
``~/.minari/datasets``), with the env ``ltima/RandomStreet-v0``'s spaces. Needs
``pip install "ltima-gym[minari]"``. DAgger rounds are left out: their flown actions are the
learner's, not the expert's.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ltima.training.common.dataset import episode_ids, read_episode

__all__ = ["export_minari"]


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
    buffer: list[dict[str, Any]] = []
    for stem in sorted(episode_ids(root)):
        ep = read_episode(root / "episodes" / f"{stem}.npz")
        if str(ep["source"]) != "expert":
            continue
        t = len(ep["choices"])
        term = np.zeros(t, bool)
        trunc = np.zeros(t, bool)
        term[-1], trunc[-1] = bool(ep["terminated"]), bool(ep["truncated"])
        buffer.append(EpisodeBuffer(
            id=len(buffer), seed=0,
            observations=ep["obs"].astype(np.float32),
            actions={"maneuver": ep["flown_choices"].astype(np.int64),
                     "velocity": ep["flown_velocities"].astype(np.float32)},
            rewards=ep["rewards"].astype(np.float64).tolist(),
            terminations=term.tolist(), truncations=trunc.tolist(),
            infos={"label_ok": np.append(ep["label_ok"], True)}))
    if not buffer:
        raise ValueError(f"{root} holds no expert episodes to export")
    env = gym.make("ltima/RandomStreet-v0")
    return minari.create_dataset_from_buffers(
        dataset_id, buffer, env=env, algorithm_name="MILPExpert (receding horizon, HiGHS)",
        action_space=env.action_space, observation_space=env.observation_space,
        description=description or f"ltima-gym MILP expert demonstrations from {root}",
        author="ltima-gym", code_permalink="https://github.com/ltima-gym/ltima-gym")
