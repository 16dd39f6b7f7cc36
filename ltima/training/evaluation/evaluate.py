"""The evaluation suite: every policy flown over the same scenarios by the same code, scored.

``evaluate(["milp", "random", "runs/bc/policy.pt"], "heldout")`` flies each policy over every
case of the suite (one process per worker, a progress bar), then scores it (:func:`score`):
success (arrived without collision), collisions, safety-margin cost rate, timeouts, mean arrival
time over successes, arrival-time regret against the receding-horizon expert and against the
exact shortest time (eq. 16, shipped per case in ``ltima/training/suites/exact.json``), agreement
with
the expert's choices on the expert's own states, a normalised score (100 = expert, 0 = random),
and decision latency at batch size 1. Rates carry Wilson score 95 % intervals (a percentile
bootstrap of a rate that is 0 or 1 on every case collapses to a point), the score a bootstrap
interval over cases.

The expert's and random policy's flights are cached (``$LTIMA_CACHE``, default
``~/.cache/ltima-gym``) under a key made of the suite version, the case, the policy and a digest
of the model's and the expert's source, so re-evaluating a learned policy costs seconds.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from multiprocessing import parent_process
from pathlib import Path
from typing import Any

import numpy as np

from ltima.training.common.parallel import run_tasks
from ltima.training.common.suites import (
    MAX_TIME,
    SEED_RANGES,
    SUITE_VERSION,
    SuiteCase,
    check_seeds,
    suite,
)
from ltima.training.evaluation.reference import load_bounds, load_exact
from ltima.training.evaluation.stats import bootstrap_interval, rate, regret
from ltima_gym.env import LTIMAEnv

__all__ = ["EpisodeResult", "run_episode", "fly_suite", "fly_policy", "policy_name", "score",
           "evaluate", "source_digest", "validate", "agreement"]

_CACHED = ("milp", "random")


@dataclass
class EpisodeResult:
    """One policy's flight over one case."""

    case: str
    policy: str
    arrived: bool
    collided: bool
    timeout: bool
    arrival_time: float | None
    episode_return: float
    steps: int
    cost_steps: int
    fallbacks: int
    latencies: list[float]
    """Seconds per decision, wall time of ``act`` at batch size 1."""
    choices: list[int]
    path: list[list[float]]
    """x, y of every point flown (maneuver samples included)."""
    wall_time: float
    observations: list[list[float]] = field(default_factory=list)
    masks: list[list[bool]] = field(default_factory=list)
    """Kept for the expert only: its states, to measure the learners' agreement on them."""
    expert_steps: int = 0
    """Steps a shielded policy handed to the MILP expert."""
    repairs: int = 0
    """Decisions of the strategy planner that a candidate's smaller MILP made
    (:data:`ltima.training.policies.strategy.REPAIRS`)."""
    backstops: int = 0
    """Decisions of the MILP expert that the wall-clock backstop cut short (the work budget
    did not): where a flight may differ on another machine or under another load."""

    @property
    def success(self) -> bool:
        return self.arrived and not self.collided


def run_episode(policy: Any, case: SuiteCase, policy_name: str, max_time: float = MAX_TIME,
                keep_states: bool = False) -> EpisodeResult:
    """Fly ``policy`` over ``case`` once, in a fresh env, timing every decision. A learned
    policy's observation settings (``policy.env_kwargs``: its rays) configure the env; the
    automaton, the world and the rules are the same for every policy."""
    import torch

    env = LTIMAEnv(case.scenario(), max_time=max_time, **getattr(policy, "env_kwargs", {}))
    obs, _ = env.reset(seed=0)
    if callable(getattr(policy, "reset", None)):  # optional in the policy protocol
        policy.reset()
    latencies, choices, observations, masks = [], [], [], []
    total, cost_steps, fallbacks, expert_steps, backstops, repairs = 0.0, 0, 0, 0, 0, 0
    t_start = time.perf_counter()
    terminated = truncated = False
    with torch.inference_mode():
        while not (terminated or truncated):
            if keep_states:
                observations.append(obs.tolist())
                masks.append(env.action_masks().tolist())
            t0 = time.perf_counter()
            action = policy.act(obs, env)
            latencies.append(time.perf_counter() - t0)
            fallbacks += bool(getattr(policy, "fell_back", False))
            backstops += bool(getattr(policy, "hit_backstop", False))
            expert_steps += bool(getattr(policy, "by_expert", False))
            repairs += bool(getattr(policy, "repaired", False))
            choices.append(int(action["maneuver"]))
            obs, reward, terminated, truncated, info = env.step(action)
            total += reward
            cost_steps += int(info["cost"] > 0)
    traj = env.trajectory
    assert traj is not None  # (reset made it)
    return EpisodeResult(
        case=case.key, policy=policy_name, arrived=bool(traj.arrived),
        collided=bool(traj.collided), timeout=bool(truncated and not terminated),
        arrival_time=traj.arrival_time, episode_return=float(total), steps=len(traj.steps),
        cost_steps=cost_steps, fallbacks=fallbacks, latencies=latencies, choices=choices,
        path=np.round(traj.path()[:, :2], 3).tolist(), wall_time=time.perf_counter() - t_start,
        observations=observations, masks=masks, expert_steps=expert_steps, backstops=backstops,
        repairs=repairs)


# -- the cache ---------------------------------------------------------------------------------
@functools.cache
def source_digest() -> str:
    """A digest of the model's and the expert's source: cached flights are stale without it."""
    import ltima_gym
    from ltima import experts

    h = hashlib.sha256(SUITE_VERSION.encode())
    for pkg in (ltima_gym, experts):
        for p in sorted(Path(pkg.__path__[0]).glob("*.py")):
            h.update(p.name.encode() + p.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    return Path(os.environ.get("LTIMA_CACHE", Path.home() / ".cache" / "ltima-gym"))


def _cache_path(policy: str, case: SuiteCase, digest: str) -> Path:
    safe = case.key.replace(":", "-")
    return cache_dir() / "evaluation" / f"{policy}-{digest}" / f"{safe}.json"


# -- flying a suite ----------------------------------------------------------------------------
_WORKER: dict[tuple[str, tuple[int, int] | None], Any] = {}


def _policy_for(spec: str) -> Any:
    """The policy of ``spec``, loaded once per process and checkpoint version (a checkpoint
    that is rewritten, e.g. a training run's ``last.pt``, is loaded again; the file's
    modification time and size tell, without reading it at every episode)."""
    from ltima.training.policies.registry import checkpoint_path, make_policy

    path = checkpoint_path(spec)
    stat = path.stat() if path is not None and path.is_file() else None
    key = (spec, None if stat is None else (stat.st_mtime_ns, stat.st_size))
    if key not in _WORKER:
        for old in [k for k in _WORKER if k[0] == spec]:
            del _WORKER[old]
        _WORKER[key] = make_policy(spec)
    return _WORKER[key]


def _fly_one(spec: str, key: str, max_time: float) -> dict[str, Any]:
    import torch

    if parent_process() is not None:  # a worker: one thread each; the caller keeps its own
        torch.set_num_threads(1)
    case = SuiteCase(key)
    if spec == "random":  # seeded by the case, so its flights are the same in any process
        from ltima.training.policies.baselines import RandomPolicy

        policy = RandomPolicy(int(hashlib.sha256(key.encode()).hexdigest()[:8], 16))
    else:
        policy = _policy_for(spec)
    return asdict(run_episode(policy, case, spec, max_time, keep_states=spec == "milp"))


def fly_suite(spec: str, cases: Sequence[SuiteCase], workers: int = 1, progress: bool = True,
              max_time: float = MAX_TIME, use_cache: bool = True,
              ray_address: str | None = None) -> list[EpisodeResult]:
    """Fly policy ``spec`` (``milp``, ``random``, a checkpoint path, ``shield:PATH``,
    ``filter:PATH``) over
    ``cases`` in ``workers`` processes (or on Ray); the expert's and random flights are cached."""
    from tqdm import tqdm

    digest = source_digest()
    cacheable = use_cache and spec in _CACHED and max_time == MAX_TIME
    out: dict[str, dict] = {}
    todo = []
    for case in cases:
        p = _cache_path(spec, case, digest)
        if cacheable and p.is_file():
            out[case.key] = json.loads(p.read_text())
        else:
            todo.append(case)
    if spec not in _CACHED:
        _policy_for(spec)  # a bad path or checkpoint fails here, before any process starts
    bar = tqdm(total=len(cases), initial=len(cases) - len(todo), desc=f"{Path(spec).name}",
               disable=not progress, unit="ep", leave=False)

    def done(result: dict) -> None:
        out[result["case"]] = result
        if cacheable:
            p = _cache_path(spec, SuiteCase(result["case"]), digest)
            p.parent.mkdir(parents=True, exist_ok=True)
            p.with_suffix(".tmp").write_text(json.dumps(result))
            p.with_suffix(".tmp").replace(p)
        bar.update()

    for result in run_tasks(_fly_one, [(spec, c.key, max_time) for c in todo], workers,
                            ray_address):
        done(result)
    bar.close()
    return [EpisodeResult(**out[c.key]) for c in cases]


# -- scoring -----------------------------------------------------------------------------------










def agreement(policy: Any, expert: Sequence[EpisodeResult]) -> dict[str, Any] | None:
    """How often ``policy`` picks the expert's choice on the expert's own states: over all
    steps, over the contested ones (where a maneuver could start, so there was a choice), and
    over those where the expert starts one; None for policies that need the env."""
    if not hasattr(policy, "predict"):
        return None
    obs = np.array([o for r in expert for o in r.observations], dtype=np.float32)
    masks = np.array([m for r in expert for m in r.masks], dtype=bool)
    target = np.array([c for r in expert for c in r.choices])
    spec = getattr(policy, "spec", None)
    if len(obs) == 0 or (spec is not None and spec["obs_size"] != obs.shape[1]):
        return None  # no expert states in this policy's observation
    extra = None
    if getattr(policy, "features", ()) and spec is not None:
        from ltima.training.common.features import feature_inputs

        parts = []
        for r in expert:  # the position is the goal minus the observation's goal vector
            world = SuiteCase(r.case).scenario().world
            goal = slice(*spec["observation_slices"]["goal"])
            o = np.array(r.observations)
            parts.append(feature_inputs(world, np.asarray(world.goal)[:2] - o[:, goal][:, :2],
                                        policy.features))
        extra = np.concatenate(parts)
    choice, _ = policy.predict(obs, masks, extra)
    hit = choice == target
    man, contested = target > 0, masks.sum(axis=1) > 1
    # on an uncontested step only "fly the mode" is allowed: any policy agrees, so the rate over
    # all steps is defined only where some step offered a choice
    return {"all": float(hit.mean()) if contested.any() else math.nan,
            "contested_steps": int(contested.sum()),
            "contested": float(hit[contested].mean()) if contested.any() else math.nan,
            "maneuver_steps": int(man.sum()),
            "maneuver_recall": float(hit[man].mean()) if man.any() else math.nan}


def score(results: Sequence[EpisodeResult], expert: Sequence[EpisodeResult],
          random: Sequence[EpisodeResult], exact: dict[str, float] | None = None,
          bounds: dict[str, float] | None = None) -> dict[str, Any]:
    """The suite's metrics of one policy's ``results`` (same cases as ``expert``, ``random``)."""
    exact = load_exact() if exact is None else exact
    bounds = load_bounds() if bounds is None else bounds
    t_exp = {r.case: r.arrival_time for r in expert if r.success}
    times = {r.case: r.arrival_time for r in results if r.success}
    ret = np.array([r.episode_return for r in results])
    r_exp = np.array([r.episode_return for r in expert])
    r_rnd = np.array([r.episode_return for r in random])
    span = r_exp.mean() - r_rnd.mean()

    def norm(idx: np.ndarray) -> float:
        s = r_exp[idx].mean() - r_rnd[idx].mean()
        return float(100 * (ret[idx].mean() - r_rnd[idx].mean()) / s) if s else math.nan

    lat = np.array([x for r in results for x in r.latencies]) * 1e3
    steps = sum(r.steps for r in results)
    return {
        "episodes": len(results),
        "success": rate(r.success for r in results),
        "collision": rate(r.collided for r in results),
        "timeout": rate(r.timeout for r in results),
        "cost_rate": sum(r.cost_steps for r in results) / max(steps, 1),
        "mean_arrival_time": (float(np.mean(np.fromiter(times.values(), float))) if times
                              else math.nan),
        "regret_vs_expert": regret(times, t_exp),
        "regret_vs_exact": regret(times, exact),
        "certified_gap": regret(times, bounds),
        "score": {"value": float(100 * (ret.mean() - r_rnd.mean()) / span) if span else math.nan,
                  "ci95": list(bootstrap_interval(np.arange(len(ret)), norm))},
        "mean_return": float(ret.mean()),
        "latency_ms": {q: float(np.percentile(lat, p)) if len(lat) else math.nan
                       for q, p in (("p50", 50), ("p95", 95), ("p99", 99))},
        "decisions": int(len(lat)),
        "fallback_rate": sum(r.fallbacks for r in results) / max(len(lat), 1),
        "backstops": sum(r.backstops for r in results),
        "expert_rate": sum(r.expert_steps for r in results) / max(len(lat), 1),
        "repair_rate": sum(r.repairs for r in results) / max(len(lat), 1),
        "wall_time_s": float(sum(r.wall_time for r in results)),
    }


def policy_name(policy: Any) -> str:
    """The name a policy object is reported under: its ``name``, else its class's."""
    name = getattr(policy, "name", None)
    return name if isinstance(name, str) and name else type(policy).__name__


def fly_policy(policy: Any, cases: Sequence[SuiteCase], name: str | None = None,
               max_time: float = MAX_TIME) -> list[EpisodeResult]:
    """Fly a policy object (anything with ``act(observation, env)``, optionally ``reset()``)
    over ``cases`` in this process."""
    if not callable(getattr(policy, "act", None)):
        raise ValueError(f"{policy!r:.80} is not a policy: it needs act(observation, env)")
    name = name or policy_name(policy)
    return [run_episode(policy, c, name, max_time) for c in cases]


def evaluate(policies: Sequence[Any], suite_name: str = "heldout", episodes: int | None = None,
             workers: int = 1, progress: bool = True, ray_address: str | None = None
             ) -> dict[str, Any]:
    """Fly and score ``policies`` (plus the expert and random, the two anchors) on a suite:
    spec strings (the registry's grammar), flown in ``workers`` processes, or policy objects,
    flown in this process under their :func:`policy_name`. Returns ``{"suite", "version",
    "cases", "policies": {name: metrics}, "results": ...}``."""
    cases = suite(suite_name, episodes)
    objects = {policy_name(p): p for p in policies if not isinstance(p, str)}
    names = list(dict.fromkeys(["milp", "random", *(p if isinstance(p, str) else policy_name(p)
                                                    for p in policies)]))
    for name in names:  # a bad name or checkpoint fails before any flight
        if name not in _CACHED and name not in objects:
            _policy_for(name)
    results = {n: fly_policy(objects[n], cases, n) if n in objects
               else fly_suite(n, cases, workers, progress, ray_address=ray_address)
               for n in names}
    exact, bounds = load_exact(), load_bounds()
    metrics = {}
    for n in names:
        metrics[n] = score(results[n], results["milp"], results["random"], exact, bounds)
        metrics[n]["agreement"] = (
            {"all": 1.0, "contested": 1.0, "maneuver_recall": 1.0} if n == "milp"
            else agreement(objects[n] if n in objects else _policy_for(n), results["milp"]))
    return {"suite": suite_name, "version": SUITE_VERSION, "cases": [c.key for c in cases],
            "exact_cases": sorted(k for k in exact if k in {c.key for c in cases}),
            "bound_cases": sorted(k for k in bounds if k in {c.key for c in cases}),
            "policies": metrics, "results": results}


def validate(policy: str | Path, episodes: int, workers: int = 1,
             hard_fraction: float = 0.5) -> dict[str, float]:
    """Success and collision rate and mean return of policy ``policy`` (a spec or checkpoint
    path) on the first validation streets, random and hard (never held-out seeds): what
    training uses to pick checkpoints."""
    start = SEED_RANGES["validation"].start
    n_hard = int(round(hard_fraction * episodes))
    seeds = check_seeds(range(start, start + episodes), "validation")
    cases = ([SuiteCase(f"street:{s}") for s in seeds[: episodes - n_hard]]
             + [SuiteCase(f"hard:{s}") for s in seeds[:n_hard]])
    results = fly_suite(str(policy), cases, workers, progress=False)
    return {"success": float(np.mean([r.success for r in results])),
            "collision": float(np.mean([r.collided for r in results])),
            "mean_return": float(np.mean([r.episode_return for r in results]))}
