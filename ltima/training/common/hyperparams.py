"""Hyperparameters per algorithm and env id, in YAML files laid out as the RL Zoo's.

``ltima/training/hyperparams/<algo>.yml`` maps env ids to the arguments of that algorithm's
dataclass
(e.g. :class:`ltima.training.rl.hppo.HPPOArgs`); a key ``default`` applies to every env id the file
does
not name, and an env id neither names keeps the dataclass's defaults. A key that is not an
argument of the algorithm is an error naming the allowed ones.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from ltima.training.common.paths import HYPERPARAMS_DIR

__all__ = ["HYPERPARAMS_DIR", "load_hyperparams", "apply_hyperparams", "split_hyperparams",
           "require_positive"]


def load_hyperparams(algo: str, env_id: str, path: str | Path | None = None) -> dict[str, Any]:
    """The settings of ``algo`` for ``env_id`` from ``path`` (default the shipped file)."""
    import yaml

    path = Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}.yml"
    if not path.is_file():
        raise ValueError(f"no hyperparameter file {path}")
    try:
        table = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as err:
        raise ValueError(f"{path} is not valid YAML: {err}") from None
    if not isinstance(table, dict) or not all(isinstance(v, dict) for v in table.values()):
        raise ValueError(f"{path} must map env ids to tables of settings")
    return dict(table.get(env_id, table.get("default")) or {})


def apply_hyperparams(args: Any, settings: dict[str, Any], source: str = "hyperparameters") -> Any:
    """``args`` (a dataclass) with ``settings`` replaced; unknown keys are refused."""
    fields = {f.name: f for f in dataclasses.fields(args)}
    unknown = sorted(set(settings) - set(fields))
    if unknown:
        raise ValueError(f"{source}: {', '.join(unknown)} is not a setting of "
                         f"{type(args).__name__}; allowed: {', '.join(sorted(fields))}")
    clean = {}
    for key, value in settings.items():
        if isinstance(getattr(args, key), tuple) and isinstance(value, list):
            value = tuple(value)
        clean[key] = value
    return dataclasses.replace(args, **clean)


def split_hyperparams(args: Any, settings: dict[str, Any]) -> Any:
    """For the SB3 baselines: keys that are fields of ``args`` set them, the rest become
    ``args.params`` (keyword arguments of the SB3 algorithm, which refuses unknown ones)."""
    names = {f.name for f in dataclasses.fields(args)}
    own = {k: v for k, v in settings.items() if k in names and k != "params"}
    params = {**getattr(args, "params", {}), **{k: v for k, v in settings.items()
                                                 if k not in names}}
    return apply_hyperparams(args, {**own, "params": params})


def require_positive(args: Any, names: tuple[str, ...]) -> None:
    """Refuse any of the fields ``names`` of ``args`` that is not an integer >= 1."""
    for name in names:
        value = getattr(args, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
