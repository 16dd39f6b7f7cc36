"""Evaluation suites and the seed split: which scenarios train, which validate, which judge.

Every random street is ``random_street(np.random.default_rng(seed))`` (the generator behind
``ltima/RandomStreet-v0``), named ``street-<seed>``; every hard street is
``hard_street(np.random.default_rng(seed))`` (slaloms, chicanes and pockets with 2-8 m
passages, :func:`ltima_gym.hard_set.hard_street`), named ``hard-<seed>``. Seeds are split once,
here, for both kinds:

=========== ======================= ==============================================
purpose     seeds                   used by
=========== ======================= ==============================================
train       0 .. 999,999            demonstrations, DAgger roll-outs, RL training
validation  1,000,000 .. 1,099,999  model selection during training
heldout     2,000,000 .. 2,999,999  ``ltima evaluate --suite heldout`` only
=========== ======================= ==============================================

Training code asks :func:`check_seeds` before it draws a street, so a held-out seed can never
reach a learner. Suites are fixed and versioned (:data:`SUITE_VERSION`): ``paper`` is the six
paper scenarios, ``heldout`` the hand-made files in ``ltima/training/suites/heldout/`` (slalom,
chicane, narrowing, a street 70 % blocked, reversals at 3, 9 and 18 m/s), 200 random streets
(held-out seeds 2,000,000 ..) and 50 hard streets (held-out seeds 2,500,000 ..). Changing a
suite means bumping the version, which invalidates cached results.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from ltima.training.common.paths import HANDMADE_DIR
from ltima_gym.scenarios import (
    PAPER_SCENARIOS,
    Scenario,
    load_scenario,
    paper_scenario,
    random_street,
)

__all__ = ["SEED_RANGES", "SUITE_VERSION", "SUITES", "KINDS", "SuiteCase", "suite", "street",
           "hard", "check_seeds", "train_seeds", "HANDMADE_DIR", "MAX_TIME"]

SEED_RANGES: dict[str, range] = {
    "train": range(0, 1_000_000),
    "validation": range(1_000_000, 1_100_000),
    "heldout": range(2_000_000, 3_000_000),
}
SUITE_VERSION = "2"
HELDOUT_STREETS = 200
HELDOUT_HARD = 50
HARD_SEEDS_START = 2_500_000
KINDS = ("street", "hard")
"""Generated case kinds: ``street:<seed>`` (random_street), ``hard:<seed>`` (hard_street)."""
SUITES = ("paper", "heldout", "all")
MAX_TIME = 60.0
"""Every case is flown for at most this long [s], by demonstrations and evaluation alike."""


@dataclass(frozen=True)
class SuiteCase:
    """One scenario of a suite, rebuilt the same way in every process from its ``key``."""

    key: str
    """``paper:paper3``, ``street:2000017``, ``hard:2500003`` or ``file:chicane``."""

    @property
    def name(self) -> str:
        kind, ident = self.key.split(":", 1)
        return f"{kind}-{ident}" if kind in KINDS else ident

    def scenario(self) -> Scenario:
        kind, ident = self.key.split(":", 1)
        if kind == "paper":
            return paper_scenario(ident)
        if kind == "street":
            return street(int(ident))
        if kind == "hard":
            return hard(int(ident))
        if kind == "file":
            return load_scenario(HANDMADE_DIR / f"{ident}.json")
        raise ValueError(f"unknown suite case {self.key!r}")


def street(seed: int) -> Scenario:
    """The random street of ``seed`` (any purpose); named ``street-<seed>``."""
    sc = random_street(np.random.default_rng(int(seed)))
    return Scenario(f"street-{int(seed)}", sc.world, sc.start_state, sc.description)


def hard(seed: int) -> Scenario:
    """The hard street of ``seed`` (difficulty drawn from the seed too); named ``hard-<seed>``."""
    from ltima_gym.hard_set import hard_street

    sc = hard_street(np.random.default_rng(int(seed)))
    return Scenario(f"hard-{int(seed)}", sc.world, sc.start_state, sc.description)


def check_seeds(seeds: Iterable[int], purpose: str = "train") -> list[int]:
    """The seeds as a list, after checking that every one lies in ``purpose``'s range.

    Raises ``ValueError`` naming the first seed that does not (a held-out seed used for
    training is refused here, before anything is drawn or written)."""
    if purpose not in SEED_RANGES:
        raise ValueError(f"purpose must be one of {sorted(SEED_RANGES)}, got {purpose!r}")
    allowed = SEED_RANGES[purpose]
    out = []
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)):
            raise ValueError(f"seeds must be integers, got {s!r}")
        if int(s) not in allowed:
            owner = next((p for p, r in SEED_RANGES.items() if int(s) in r), None)
            never = " and is never trained on" if owner == "heldout" else ""
            raise ValueError(f"seed {s} is not a {purpose} seed (those are {allowed.start}.."
                             f"{allowed.stop - 1}); it belongs to {owner or 'no purpose'}{never}")
        out.append(int(s))
    return out


def _handmade() -> list[str]:
    return sorted(p.stem for p in HANDMADE_DIR.glob("*.json"))


def suite(name: str, episodes: int | None = None) -> list[SuiteCase]:
    """The cases of suite ``name`` (``paper``, ``heldout`` or ``all``), in a fixed order;
    ``episodes`` keeps the first N (the hand-made files of ``heldout`` come first)."""
    if name == "paper":
        cases = [SuiteCase(f"paper:{n}") for n in PAPER_SCENARIOS]
    elif name == "heldout":
        start = SEED_RANGES["heldout"].start
        cases = ([SuiteCase(f"file:{n}") for n in _handmade()]
                 + [SuiteCase(f"street:{s}") for s in range(start, start + HELDOUT_STREETS)]
                 + [SuiteCase(f"hard:{s}") for s in range(HARD_SEEDS_START,
                                                         HARD_SEEDS_START + HELDOUT_HARD)])
    elif name == "all":
        cases = suite("paper") + suite("heldout")
    else:
        raise ValueError(f"unknown suite {name!r}; choose one of {list(SUITES)}")
    if episodes is not None:
        if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
            raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
        cases = cases[:episodes]
    return cases


def train_seeds(count: int, start: int = 0) -> Sequence[int]:
    """``count`` training seeds from ``start`` (checked against the split)."""
    return check_seeds(range(start, start + count), "train")
