"""Demonstration datasets: one file per episode, a manifest, exact reload, safe resume.

Layout of a dataset folder (format ``ltima-demos/2``; ``/1``, without ``strategies``, still
reads)::

    manifest.json          format, env_spec (what observations and actions mean), expert
                           config, package versions, created, and the fields below
    episodes/<id>.npz      one episode, written whole (temp file, then rename): an interrupted
                           run leaves no partial episode, and a re-run skips the ids it finds

Per episode, following the ``imitation`` library's layout (observations one longer than the
actions), T steps:

=================== ========== ==============================================================
field               shape      meaning
=================== ========== ==============================================================
obs                 (T+1, O)   observations, the last one after the final step
masks               (T+1, C)   action masks (0 = fly the mode, 1.. the maneuvers)
states              (T, 6)     the env's state before each step (what the expert planned from)
prev_velocities     (T, 3)     the velocity one step earlier (eq. 35)
choices             (T,)       the expert's label: 0 fly the mode, k > 0 maneuver k - 1
velocities          (T, D)     the expert's label: velocity command [m/s]
label_ok            (T,)       True when the label is the first step of a fresh optimal plan;
                               False for a fallback or failed solve (flagged, not trained on)
label_status        (T,)       solver status of the label's solve
solve_time          (T,)       seconds
flown_choices       (T,)       what was flown (the label, or the learner's choice in DAgger)
flown_velocities    (T, D)     the command flown
rewards             (T,)       env reward of the flown step
terminated          ()         episode ended by arrival or collision
truncated           ()         episode cut by max_time
arrived, collided   ()
strategies          (T,)       the label's strategy: the canonical key of its solve
                               (:func:`ltima.experts.binaries.canonical`, items joined by
                               spaces; ``""`` where none was recorded: ``ltima demos`` without
                               ``--strategies``, a fallback, a ``/1`` file)
case                ()         suite case key (``street:123``), its seed inside
source              ()         ``expert`` or ``dagger-r<k>`` (the learner that flew)
beta                ()         probability that the expert's label was flown at each step
=================== ========== ==============================================================
"""

from __future__ import annotations

import json
import time
import zipfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ltima_gym.files import read_json

__all__ = ["DATASET_FORMAT", "FIELDS", "write_episode", "read_episode", "episode_ids",
           "init_dataset", "load_dataset", "read_manifest", "Dataset", "episode_id", "inputs",
           "check_episodes"]

DATASET_FORMAT = "ltima-demos/2"
READS = ("ltima-demos/1", DATASET_FORMAT)
"""Formats this version reads: ``/1`` lacks ``strategies`` (read as none recorded)."""
FIELDS = ("obs", "masks", "states", "prev_velocities", "choices", "velocities", "label_ok",
          "label_status", "solve_time", "strategies", "flown_choices", "flown_velocities",
          "rewards", "terminated", "truncated", "arrived", "collided", "case", "source", "beta")


def episode_id(source: str, case: str) -> str:
    """File stem of an episode: ``expert-street-123``, ``dagger-r2-street-123``."""
    return f"{source}-{case.replace(':', '-')}"


def init_dataset(root: str | Path, manifest: dict[str, Any]) -> Path:
    """Create ``root`` with its manifest, or check that an existing one was made the same way
    (same env spec and expert config), so resuming never mixes two kinds of labels."""
    root = Path(root)
    if root.exists() and not root.is_dir():
        raise ValueError(f"dataset path {root} is a file; name a folder")
    path = root / "manifest.json"
    if not path.is_file() and episode_ids(root):
        raise ValueError(f"{root} holds {len(episode_ids(root))} episode files but no "
                         f"manifest.json, so they cannot be checked against this recipe: use a "
                         f"new --out folder (or restore its manifest)")
    if path.is_file():
        old = _manifest_file(path)
        new = json.loads(json.dumps(manifest, default=str))  # as it would read back
        old["expert_config"] = {"label_margin": 0.0, **old.get("expert_config", {})}
        for key in ("env_spec", "expert_config"):
            if old.get(key) != new.get(key):
                raise ValueError(f"{root} holds a dataset with another {key}; use a new --out "
                                 f"folder (its {key}: {old.get(key)!r})")
        return root
    (root / "episodes").mkdir(parents=True, exist_ok=True)
    data = {"format": DATASET_FORMAT, "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "fields": list(FIELDS), **manifest}
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1, default=str) + "\n")
    tmp.replace(path)
    return root


def write_episode(root: str | Path, episode: dict[str, Any]) -> Path:
    """Write one episode atomically; its id comes from its source and case."""
    missing = [f for f in FIELDS if f not in episode]
    if missing:
        raise ValueError(f"episode lacks fields {missing}")
    path = Path(root) / "episodes" / f"{episode_id(str(episode['source']), str(episode['case']))}.npz"
    tmp = path.with_name(path.stem + ".tmp.npz")
    np.savez_compressed(tmp, **{f: np.asarray(episode[f]) for f in FIELDS})  # type: ignore[arg-type]
    tmp.replace(path)
    return path


def read_episode(path: str | Path) -> dict[str, np.ndarray]:
    """One episode file, checked whole; a truncated or foreign file is a clear error."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {f: z[f] for f in FIELDS if f != "strategies" or f in z.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as err:
        raise ValueError(f"episode file {path} is truncated or not an ltima episode "
                         f"({type(err).__name__}: {err}); delete it and re-run to regenerate") from None
    t = len(data["choices"])
    data.setdefault("strategies", np.full(t, "", dtype="U1"))
    if data["obs"].shape[0] != t + 1 or data["masks"].shape[0] != t + 1:
        raise ValueError(f"episode file {path}: {t} actions but {data['obs'].shape[0]} observations")
    return data


def episode_ids(root: str | Path) -> set[str]:
    """Ids of the episodes already written (temp files of an interrupted run are ignored)."""
    folder = Path(root) / "episodes"
    return {p.stem for p in folder.glob("*.npz") if not p.stem.endswith(".tmp")} \
        if folder.is_dir() else set()


@dataclass
class Dataset:
    """All steps of a dataset, concatenated (row i is a state and its expert label)."""

    obs: np.ndarray
    masks: np.ndarray
    choices: np.ndarray
    velocities: np.ndarray
    label_ok: np.ndarray
    episode: np.ndarray
    """Index into ``episodes`` of each row."""
    episodes: list[dict[str, Any]]
    manifest: dict[str, Any]
    states: np.ndarray
    """The env state of each row (what the expert planned from)."""

    def __len__(self) -> int:
        return len(self.choices)

    @property
    def cases(self) -> set[str]:
        return {e["case"] for e in self.episodes}


def _manifest_file(path: Path) -> dict[str, Any]:
    """A dataset's ``manifest.json``, checked: JSON, an object, this format, a complete env
    spec; a ``ValueError`` naming the file otherwise."""
    from ltima.training.common.envs import check_env_spec

    m = read_json(path, "dataset manifest")
    if not isinstance(m, dict) or m.get("format") not in READS:
        found = m.get("format") if isinstance(m, dict) else type(m).__name__
        raise ValueError(f"{path} is not the manifest of an ltima demonstrations dataset "
                         f"(formats {', '.join(READS)}): found {found!r}")
    check_env_spec(m.get("env_spec"), str(path))
    return m


def read_manifest(root: str | Path) -> dict[str, Any]:
    """The manifest of the dataset at ``root``; a clear error where there is none."""
    root = Path(root)
    path = root / "manifest.json"
    if not path.is_file():
        raise ValueError(f"no dataset at {root} (no manifest.json); make one with ltima demos")
    return _manifest_file(path)


def check_episodes(root: str | Path, stems: Iterable[str]) -> None:
    """Every episode ``stems`` of the dataset at ``root`` reads whole and carries observations
    of the manifest's env (a resume adopts them as done); a ``ValueError`` naming the first
    that does not."""
    root = Path(root)
    size = read_manifest(root)["env_spec"]["obs_size"]
    for stem in sorted(stems):
        path = root / "episodes" / f"{stem}.npz"
        _require_width(read_episode(path), path, size)


def _require_width(ep: dict[str, np.ndarray], path: Path, size: int) -> None:
    if ep["obs"].ndim != 2 or ep["obs"].shape[1] != size:
        raise ValueError(f"episode file {path} holds observations of {ep['obs'].shape[1:]} "
                         f"entries, not the manifest's {size}: it belongs to another recipe; "
                         f"use a new folder")


def load_dataset(roots: str | Path | Iterable[str | Path]) -> Dataset:
    """Load one or several dataset folders (DAgger aggregates rounds) into one :class:`Dataset`."""
    roots = [roots] if isinstance(roots, (str, Path)) else list(roots)
    parts: dict[str, list] = {k: [] for k in ("obs", "masks", "choices", "velocities", "label_ok",
                                             "episode", "states")}
    episodes: list[dict[str, Any]] = []
    manifest: dict[str, Any] = {}
    for root in roots:
        root = Path(root)
        m = read_manifest(root)
        if manifest and m["env_spec"] != manifest["env_spec"]:
            raise ValueError(f"{root} was made for another env than {roots[0]}")
        manifest = manifest or m
        size = m["env_spec"]["obs_size"]
        for stem in sorted(episode_ids(root)):
            path = root / "episodes" / f"{stem}.npz"
            ep = read_episode(path)
            _require_width(ep, path, size)
            t = len(ep["choices"])
            parts["obs"].append(ep["obs"][:t])
            parts["masks"].append(ep["masks"][:t])
            parts["choices"].append(ep["choices"])
            parts["velocities"].append(ep["velocities"])
            parts["label_ok"].append(ep["label_ok"])
            parts["states"].append(ep["states"])
            parts["episode"].append(np.full(t, len(episodes)))
            episodes.append({"id": stem, "root": str(root), "case": str(ep["case"]),
                             "source": str(ep["source"]), "steps": t,
                             "arrived": bool(ep["arrived"]), "collided": bool(ep["collided"])})
    if not episodes:
        raise ValueError(f"dataset {', '.join(map(str, roots))} holds no episodes")
    cat = {k: np.concatenate(v) for k, v in parts.items()}
    return Dataset(cat["obs"].astype(np.float32), cat["masks"].astype(bool),
                   cat["choices"].astype(np.int64), cat["velocities"].astype(np.float32),
                   cat["label_ok"].astype(bool), cat["episode"], episodes, manifest,
                   cat["states"].astype(float))


def inputs(data: Dataset, features: tuple[str, ...]) -> np.ndarray:
    """The network's inputs for every row: the observation, then the requested features."""
    from ltima.training.common.features import feature_inputs, feature_size
    from ltima.training.common.suites import SuiteCase

    size = feature_size(features)  # (and refuses unknown names)
    if not size:
        return data.obs
    extra = np.empty((len(data), size), dtype=np.float32)
    for e, ep in enumerate(data.episodes):
        rows = np.flatnonzero(data.episode == e)
        world = SuiteCase(ep["case"]).scenario().world
        extra[rows] = feature_inputs(world, data.states[rows, :2], features)
    return np.concatenate([data.obs, extra], axis=1)
