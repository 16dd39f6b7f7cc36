"""Every policy by name: the one grammar of policy specs, above everything it builds (as
``pulp.apis.getSolver`` is above the solvers).

A spec is resolved in this order:

1. ``shield:INNER`` and ``filter:INNER`` wrap the learned policy ``INNER`` (a short name or a
   checkpoint path) in the safety shield, with the expert as the fallback: ``shield:`` with the
   stall watchdog, ``filter:`` with fixed commands checked first and no watchdog
   (:mod:`ltima.training.policies.shield`). ``strategy:INNER`` is the learned strategy planner
   (:mod:`ltima.training.policies.strategy`) of the strategy checkpoint ``INNER`` (a short
   name or a path); ``strategy:INNER@K`` tries ``K`` candidates, ``strategy:INNER@K+R`` the
   smaller MILPs of the first ``R`` of them too, before the MILP decides.
2. The built-ins: ``milp`` (the receding-horizon expert, default config), ``random``,
   ``goal-seeker`` (:class:`~ltima.training.policies.baselines.GoalSeeker`) and
   ``route-follower`` (:class:`~ltima.training.policies.baselines.RouteFollower`).
3. A shipped checkpoint by its short name: the file's stem in
   :data:`~ltima.training.common.paths.CHECKPOINTS_DIR` (``dagger``, ``hppo-dagger``, ``ppo``
   ...), the same from any folder.
4. ``package.module:attr``: an importable policy object, or a class or factory called with no
   arguments that returns one (anything with ``act(observation, env)``).
5. Anything else is a checkpoint path: ``.pt`` (a policy,
   :func:`~ltima.training.policies.learned.load_policy`, or a strategy predictor, flown by
   its planner as under 1), an SB3 ``.zip`` with its ``.json``
   sidecar, or an RL Zoo run folder (``logs/ppo/ltima-RandomStreet-v0_1``:
   :func:`~ltima.training.policies.sb3.load_zoo_run`).

Ambiguity: the earlier rule wins. A short name never names a file in the current folder (a path
needs its suffix: ``./dagger.pt``); an import path whose module is ``shield``, ``filter`` or ``strategy`` reads
as a wrapper (name the module by a dotted path instead); a spec with a path separator or a
``.pt``/``.zip`` suffix is never an import path.
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ltima.training.common.paths import CHECKPOINTS_DIR

if TYPE_CHECKING:  # the registry itself stays light: ltima evaluate --help reads SPEC_HELP
    from ltima_gym.vehicle import Vehicle

__all__ = ["POLICY_NAMES", "WRAPPERS", "CHECKPOINT_SUFFIXES", "split_wrapper", "make_policy",
           "shipped_names", "shipped_policies", "checkpoint_path", "is_import_path", "SPEC_HELP"]

POLICY_NAMES = ("milp", "random", "goal-seeker", "route-follower")
"""The built-in policies (``goal-seeker``: 12 m/s straight at the goal, the heuristic floor;
``route-follower``: the cost-to-go's shortest path at a speed it can brake from)."""
WRAPPERS = ("shield:", "filter:")
"""Prefixes that wrap a learned policy in the safety shield."""
CHECKPOINT_SUFFIXES = (".pt", ".zip")
_IMPORT_PATH = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*(\.[A-Za-z_]\w*)*")

SPEC_HELP = ("a policy spec: shield:SPEC or filter:SPEC around a learned one; milp, random, "
             "goal-seeker, route-follower; a shipped checkpoint's short name (dagger, hppo-dagger, ppo, ...); "
             "an import path package.module:attr (a policy object, or a class or factory "
             "returning one); strategy:CHECKPOINT[@K[+R]] (the learned strategy planner, K "
             "candidates, R repairs); or a checkpoint path (.pt, an SB3 .zip, or an RL Zoo run folder); "
             "resolved in that order")
STRATEGY = "strategy:"


def split_wrapper(spec: str) -> tuple[str, str]:
    """``("shield:", "INNER")`` for ``"shield:INNER"``; ``("", spec)`` for an unwrapped one."""
    prefix = next((w for w in WRAPPERS if spec.startswith(w)), "")
    return prefix, spec[len(prefix):]


def shipped_names() -> list[str]:
    """The short names of the shipped checkpoints, sorted."""
    return sorted(p.stem for p in CHECKPOINTS_DIR.iterdir()
                  if p.suffix in CHECKPOINT_SUFFIXES and p.is_file())


def shipped_policies() -> list[str]:
    """The specs ``ltima evaluate`` flies by default: the two heuristics, every shipped
    checkpoint by its short name, and the DAgger policy behind the shield and behind the
    filter."""
    names = shipped_names()
    return ["goal-seeker", "route-follower", *names,
            *(f"{w}dagger" for w in WRAPPERS if "dagger" in names)]


def is_import_path(spec: str) -> bool:
    """Whether ``spec`` reads as ``package.module:attr`` (rule 4 of the module docstring)."""
    return (_IMPORT_PATH.fullmatch(spec) is not None
            and not spec.endswith(CHECKPOINT_SUFFIXES))


def checkpoint_path(spec: str) -> Path | None:
    """The checkpoint file a learned policy's spec names (a short name or a path; wrappers and
    ``strategy:``'s ``@K`` stripped), or None for a built-in or an import path."""
    inner = split_wrapper(spec)[1]
    if inner.startswith(STRATEGY):
        inner = inner[len(STRATEGY):].partition("@")[0]
    elif inner in POLICY_NAMES or is_import_path(inner):
        return None
    for suffix in CHECKPOINT_SUFFIXES:
        shipped = CHECKPOINTS_DIR / f"{inner}{suffix}"
        if "/" not in inner and shipped.is_file():
            return shipped
    return Path(inner)


def _imported(spec: str) -> Any:
    """The policy an import path names: the object, or what calling it with no arguments gives."""
    module_name, _, attr = spec.partition(":")
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as err:
        raise ValueError(f"policy {spec!r}: cannot import {module_name!r} ({err})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"policy {spec!r}: {module_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if isinstance(obj, type) or (not hasattr(obj, "act") and callable(obj)):
        obj = obj()  # a class, or a factory
    if not callable(getattr(obj, "act", None)):
        raise ValueError(f"policy {spec!r} is not a policy: it needs act(observation, env)")
    return obj


def make_policy(spec: str, vehicle: Vehicle | None = None, seed: int = 0) -> Any:
    """The policy ``spec`` names (the grammar of the module docstring) for ``vehicle`` (default
    :data:`~ltima_gym.vehicle.XCELL`); a spec that names nothing is a ``ValueError`` that says
    what is allowed."""
    if vehicle is None:
        from ltima_gym.vehicle import XCELL

        vehicle = XCELL
    if not isinstance(spec, str) or not spec:
        raise ValueError(f"a policy spec must be a non-empty string, got {spec!r}: {SPEC_HELP}")
    prefix, inner = split_wrapper(spec)
    if prefix:
        from ltima.training.policies.shield import STALL_PATIENCE, ShieldedPolicy

        if split_wrapper(inner)[0] or inner in POLICY_NAMES:
            raise ValueError(f"{spec!r}: {prefix} wraps a learned policy (e.g. {prefix}dagger), "
                             f"not {inner!r}")
        filtered = prefix == "filter:"
        return ShieldedPolicy(make_policy(inner, vehicle, seed), vehicle, candidates=filtered,
                              patience=None if filtered else STALL_PATIENCE)
    if spec == "milp":
        from ltima.experts.policy import MILPExpert

        return MILPExpert(vehicle)
    if spec == "random":
        from ltima.training.policies.baselines import RandomPolicy

        return RandomPolicy(seed)
    if spec == "goal-seeker":
        from ltima.training.policies.baselines import GoalSeeker

        return GoalSeeker()
    if spec == "route-follower":
        from ltima.training.policies.baselines import RouteFollower

        return RouteFollower()
    if spec.startswith(STRATEGY):
        return _strategy_planner(spec, vehicle)
    if is_import_path(spec):
        return _imported(spec)
    path = checkpoint_path(spec)
    assert path is not None
    if path.is_dir():
        from ltima.training.policies.sb3 import load_zoo_run

        return load_zoo_run(path)
    if path.suffix == ".zip":  # an SB3 baseline (ltima.training.rl.sb3_baselines)
        from ltima.training.policies.sb3 import load_sb3_policy

        return load_sb3_policy(path)
    if not path.is_file() and path.suffix not in CHECKPOINT_SUFFIXES:
        raise ValueError(f"unknown policy {spec!r}: not a built-in {POLICY_NAMES}, not a shipped "
                         f"checkpoint {shipped_names()} and no checkpoint file; {SPEC_HELP}")
    from ltima.training.policies.strategy import is_strategy_checkpoint, load_strategy

    if path.suffix == ".pt" and path.is_file() and is_strategy_checkpoint(path):
        return load_strategy(path, vehicle=vehicle)
    from ltima.training.policies.learned import load_policy

    return load_policy(path)


def _strategy_planner(spec: str, vehicle: Vehicle) -> Any:
    """``strategy:INNER[@K[+R]]``: the strategy planner of checkpoint ``INNER``."""
    from ltima.training.policies.strategy import load_strategy

    inner, at, tail = spec[len(STRATEGY):].partition("@")
    if not inner:
        raise ValueError(f"{spec!r}: name a strategy checkpoint, e.g. strategy:strategy or "
                         f"strategy:runs/strategy__0__.../policy.pt")
    k, plus, r = tail.partition("+")
    top_k = repairs = None
    if at:
        if not k.isdigit() or int(k) < 1:
            raise ValueError(f"{spec!r}: the number of candidates after @ must be an integer "
                             f">= 1, got {k!r}")
        top_k = int(k)
    if plus and top_k is not None:
        if not r.isdigit() or int(r) > top_k:
            raise ValueError(f"{spec!r}: the number of repairs after + must be an integer "
                             f"from 0 to the candidates ({top_k}), got {r!r}")
        repairs = int(r)
    path = checkpoint_path(inner)
    assert path is not None
    if not path.is_file():
        raise ValueError(f"{spec!r}: no strategy checkpoint {inner!r} (not a shipped name "
                         f"{shipped_names()} nor a file)")
    return load_strategy(path, top_k, vehicle, repairs)
