"""Where a result came from: the commit, the machine, the library versions, the command.

Every result file the project ships (the exact reference, the demonstrations, the benchmarks'
outputs under ``docs/benchmarks/``) says which code on which machine made it, so a table
generated from it can say so too, and a stale one can be told from a current one.
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

from ltima.training.common.paths import PACKAGE_DIR

__all__ = ["commit", "machine", "versions", "write_result", "read_result", "RESULT_FORMAT"]

RESULT_FORMAT = "ltima-result/1"
"""The format tag of a file :func:`write_result` writes."""

_PACKAGES = ("ltima-gym", "numpy", "gymnasium", "highspy", "pulp", "torch",
             "stable-baselines3", "numba")


def commit() -> str:
    """The source's git commit (``+dirty`` where the tracked files differ from it), or
    ``"unknown"`` outside a checkout."""
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=PACKAGE_DIR, text=True,
                              capture_output=True, timeout=10)
        if head.returncode != 0:
            return "unknown"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=PACKAGE_DIR, text=True, capture_output=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def versions(packages: Sequence[str] = _PACKAGES) -> dict[str, str]:
    """The installed version of each of ``packages`` that is installed, and Python's."""
    out = {"python": platform.python_version()}
    for name in packages:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out


def machine() -> dict[str, Any]:
    """The machine a result was measured on: processor, cores this process may use, memory."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    memory = None
    with contextlib.suppress(AttributeError, ValueError, OSError):
        memory = round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30, 1)
    return {"platform": platform.platform(), "processor": platform.processor() or
            platform.machine(), "cores": cores, "memory_gib": memory}


def write_result(path: str | Path, name: str, results: Mapping[str, Any],
                 argv: Sequence[str] | None = None, indent: int | None = 1) -> Path:
    """Write ``results`` (anything JSON can hold) as ``path``, with what made them: the
    benchmark's ``name``, the command line (``argv``, default this process's), the commit,
    the date, the machine and the versions (``indent=None``: on one line, for long lists)."""
    argv = list(sys.argv if argv is None else argv)
    if argv and argv[0].endswith(".py"):
        argv[0] = os.path.relpath(argv[0], PACKAGE_DIR.parents[1]) if Path(
            argv[0]).is_absolute() else argv[0]
    payload = {"format": RESULT_FORMAT, "name": name,
               "command": " ".join(["python", *argv]), "commit": commit(),
               "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
               "machine": machine(), "versions": versions(), "results": dict(results)}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(payload, indent=indent, default=_plain) + "\n")
    return path


def _plain(value: Any) -> Any:
    """numpy's scalars and arrays as JSON's numbers and lists."""
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"a result holds {type(value).__name__}, which JSON cannot")


def read_result(path: str | Path, name: str | None = None) -> dict[str, Any]:
    """A file :func:`write_result` wrote; a missing file, another format or (with ``name``)
    another benchmark's file is an error that says so."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no result file {path}: run the benchmark with --out {path}")
    try:
        payload = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{path} is not JSON ({err})") from None
    if not isinstance(payload, dict) or payload.get("format") != RESULT_FORMAT:
        raise ValueError(f"{path} is not a result file (format {RESULT_FORMAT!r} expected, got "
                         f"{payload.get('format') if isinstance(payload, dict) else payload!r})")
    if name is not None and payload.get("name") != name:
        raise ValueError(f"{path} holds the results of {payload.get('name')!r}, not {name!r}")
    return payload
