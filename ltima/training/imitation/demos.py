"""Demonstrations: the receding-horizon expert flies training streets, or labels the states a
learner visits (DAgger), and every episode lands in a dataset
(:mod:`ltima.training.common.dataset`).

Only training seeds are flown (:func:`ltima.training.common.suites.check_seeds`): the paper
scenarios and the
held-out files and seeds are evaluation cases and are refused here.
"""

from __future__ import annotations

import dataclasses
import math
import platform
from collections.abc import Iterable, Sequence
from multiprocessing import parent_process
from pathlib import Path
from typing import Any

import numpy as np

from ltima.experts.binaries import strategy_key
from ltima.experts.policy import MILPExpert
from ltima.experts.strategies import PlannerConfig
from ltima.training.common.dataset import (
    check_episodes,
    episode_id,
    episode_ids,
    init_dataset,
    read_episode,
    read_manifest,
    write_episode,
)
from ltima.training.common.parallel import run_tasks
from ltima.training.common.suites import KINDS, MAX_TIME, SuiteCase, check_seeds, train_seeds
from ltima_gym.env import LTIMAEnv
from ltima_gym.vehicle import XCELL

__all__ = ["rollout", "generate", "train_cases", "state_key", "reobserve"]



def train_cases(count: int, start: int = 0, kind: str = "street") -> list[SuiteCase]:
    """Training cases ``<kind>:<seed>`` (kind ``street`` or ``hard``) for ``count`` training
    seeds from ``start``."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    return [SuiteCase(f"{kind}:{s}") for s in train_seeds(count, start)]


def _check_training_case(case: SuiteCase) -> None:
    kind, ident = case.key.split(":", 1)
    if kind not in KINDS:
        raise ValueError(f"{case.key} is an evaluation case; demonstrations fly generated "
                         f"training streets only (street:<seed> or hard:<seed>, training seeds)")
    check_seeds([int(ident)], "train")


def state_key(state: np.ndarray, previous_velocity: np.ndarray) -> str:
    """What the expert's label depends on besides the world: the state and the last velocity."""
    return ",".join(f"{v:.9g}" for v in (*state, *previous_velocity))


def rollout(case_key: str, source: str = "expert", learner: str | None = None,
            beta: float = 1.0, seed: int = 0, config: dict[str, Any] | None = None,
            known_labels: dict[str, tuple] | None = None,
            env_kwargs: dict[str, Any] | None = None, label_margin: float = 0.0,
            strategies: bool = False) -> dict[str, Any]:
    """Fly one episode of ``case_key``, labelling every state with the expert.

    At each step the expert's label is flown with probability ``beta``, else the ``learner``'s
    action (a checkpoint or any policy spec; DAgger's mixture; ``learner=None`` means the
    expert flies throughout).
    ``known_labels`` (``state_key -> (choice, velocity, ok, status)``) skips solves for states
    labelled before. ``env_kwargs`` (``n_rays``, ``ray_range``) set the observation recorded.
    ``label_margin`` > 0 makes a robust demonstrator: the expert plans with every safety margin
    widened by it (the env still judges the true margin), so a learner's small imitation errors
    stay outside the margin. A state closer than that to the margin is labelled with the
    widening it leaves room for (graded, in 0.25 m steps); where the widened problem has no plan
    (a passage it closes) the label comes from the true margin. ``strategies`` records each
    label's strategy (its solve's :func:`~ltima.experts.binaries.canonical` key; a robust
    label's is that of the widened world).
    Returns the episode's fields (:data:`ltima.training.common.dataset.FIELDS`).
    """
    import torch

    if parent_process() is not None:  # a worker: one thread each; the caller keeps its own
        torch.set_num_threads(1)
    case = SuiteCase(case_key)
    env = LTIMAEnv(case.scenario(), max_time=MAX_TIME, **(env_kwargs or {}))
    expert = MILPExpert(XCELL, PlannerConfig(**(config or {})), keep_models=strategies)
    policy = None
    if learner is not None:  # a checkpoint, or any policy spec (strategy:PATH ...)
        from ltima.training.policies.registry import make_policy

        policy = make_policy(learner)
        if hasattr(policy, "reset"):
            policy.reset()
    rng = np.random.default_rng(seed)
    known = known_labels or {}
    obs, _ = env.reset(seed=0)
    assert env.scenario is not None  # (reset drew it)
    world = env.scenario.world
    widened: dict[float, Any] = {}  # extra margin -> the widened world (None: it swallows the goal)
    robust = MILPExpert(XCELL, expert.config, keep_models=strategies)
    rec: dict[str, list] = {k: [] for k in ("obs", "masks", "states", "prev_velocities",
                                            "choices", "velocities", "label_ok", "label_status",
                                            "solve_time", "strategies", "flown_choices",
                                            "flown_velocities", "rewards")}
    terminated = truncated = False
    while not (terminated or truncated):
        rec["obs"].append(obs)
        rec["masks"].append(env.action_masks())
        state, prev = env.state.copy(), env.previous_velocity.copy()
        rec["states"].append(state)
        rec["prev_velocities"].append(prev)
        key = state_key(state, prev)
        strategy = ""
        if key in known:
            choice, velocity, ok, status, strategy = known[key]
            solve_time = 0.0
        else:
            decision = None
            extra = _widening(world, state, label_margin)
            if extra > 0:
                if extra not in widened:
                    try:
                        widened[extra] = dataclasses.replace(
                            world, safety_margin=world.safety_margin + extra)
                    except ValueError:  # the widened margin swallows the goal or the street
                        widened[extra] = None
                if widened[extra] is not None:
                    decision = robust.decide(state, prev, widened[extra])
                    if decision.fallback is not None or decision.plan.status != "optimal":
                        decision = None
            if decision is None:
                decision = expert.decide(state, prev, world)
            choice = int(decision.action["maneuver"])
            velocity = np.asarray(decision.action["velocity"], dtype=np.float32)
            ok = decision.fallback is None and decision.plan.status == "optimal"
            status, solve_time = decision.plan.status, decision.plan.solve_time
            if ok and decision.model is not None:
                strategy = " ".join(strategy_key(decision.model))
        label = {"maneuver": choice, "velocity": np.asarray(velocity, dtype=np.float32)}
        rec["choices"].append(choice)
        rec["velocities"].append(label["velocity"])
        rec["label_ok"].append(bool(ok))
        rec["label_status"].append(str(status))
        rec["solve_time"].append(float(solve_time))
        rec["strategies"].append(strategy)
        action = label if (policy is None or rng.random() < beta) else policy.act(obs, env)
        rec["flown_choices"].append(int(action["maneuver"]))
        rec["flown_velocities"].append(np.asarray(action["velocity"], dtype=np.float32))
        obs, reward, terminated, truncated, _ = env.step(action)
        rec["rewards"].append(float(reward))
    rec["obs"].append(obs)
    rec["masks"].append(env.action_masks())
    out: dict[str, Any] = {k: np.asarray(v) for k, v in rec.items()}
    out["label_status"] = np.asarray(rec["label_status"], dtype="U16")
    out["strategies"] = np.asarray(rec["strategies"], dtype=str)
    traj = env.trajectory
    assert traj is not None
    out.update(terminated=terminated, truncated=truncated, arrived=traj.arrived,
               collided=traj.collided, case=case_key, source=source, beta=float(beta))
    return out


WIDENING_STEP = 0.25
"""The robust demonstrator widens margins in steps of this [m] (a few cached worlds a case)."""


def _widening(world: Any, state: np.ndarray, label_margin: float) -> float:
    """How much to widen the margins for labelling ``state``: ``label_margin``, or less where the
    state lies closer than that beyond the true margin (graded, so that a learner's state near a
    building still gets a label with some room), in steps of ``WIDENING_STEP``; 0 for none."""
    if label_margin <= 0:
        return 0.0
    room = world.clearance(state[:3]) - world.safety_margin - 0.01
    steps = math.floor(min(label_margin, room) / WIDENING_STEP + 1e-9)
    return max(0, steps) * WIDENING_STEP


def _manifest(config: PlannerConfig, env_kwargs: dict[str, Any] | None = None,
              label_margin: float = 0.0) -> dict[str, Any]:
    import gymnasium
    import highspy
    import pulp

    import ltima_gym
    from ltima.training.common.envs import env_spec

    return {
        "env_spec": env_spec(LTIMAEnv("paper1", **(env_kwargs or {}))),
        "env_kwargs": dict(env_kwargs or {}),
        "expert_config": {**dataclasses.asdict(config), "label_margin": float(label_margin)},
        "max_time": MAX_TIME,
        "versions": {"ltima_gym": ltima_gym.__version__, "gymnasium": gymnasium.__version__,
                     "pulp": pulp.__version__, "highspy": getattr(highspy, "__version__", "?"),
                     "numpy": np.__version__, "python": platform.python_version()},
    }


def known_labels(root: str | Path, case_key: str,
                 stems: Iterable[str] | None = None) -> dict[str, tuple]:
    """Labels of every state already labelled for ``case_key`` in the dataset at ``root``
    (``stems``: its episode ids, when the caller has listed them already)."""
    out: dict[str, tuple] = {}
    folder = Path(root) / "episodes"
    suffix = "-" + case_key.replace(":", "-")
    for stem in episode_ids(root) if stems is None else stems:
        if not stem.endswith(suffix):
            continue
        ep = read_episode(folder / f"{stem}.npz")
        for i in range(len(ep["choices"])):
            out[state_key(ep["states"][i], ep["prev_velocities"][i])] = (
                int(ep["choices"][i]), ep["velocities"][i], bool(ep["label_ok"][i]),
                str(ep["label_status"][i]), str(ep["strategies"][i]))
    return out


def generate(out: str | Path, cases: Sequence[SuiteCase], source: str = "expert",
             learner: str | None = None, beta: float = 1.0, workers: int = 1,
             config: PlannerConfig | None = None, ray_address: str | None = None,
             progress: bool = True, label_roots: Sequence[str | Path] = (),
             env_kwargs: dict[str, Any] | None = None, label_margin: float = 0.0,
             strategies: bool = False) -> dict[str, int]:
    """Fly ``cases`` into the dataset at ``out``, skipping episodes it already holds (resume);
    ``env_kwargs`` (``n_rays``, ``ray_range``) set the observation recorded; ``label_margin``
    widens the expert's margins, ``strategies`` records each label's strategy (see
    :func:`rollout`).

    Returns counts: ``written``, ``skipped``, ``steps``, ``failed_labels``."""
    from tqdm import tqdm

    for case in cases:
        _check_training_case(case)
    config = config or PlannerConfig()
    root = init_dataset(out, _manifest(config, env_kwargs, label_margin))
    have = episode_ids(root)
    todo = [c for c in cases if episode_id(source, c.key) not in have]
    check_episodes(root, {episode_id(source, c.key) for c in cases} & have)  # adopted as done
    cfg = dataclasses.asdict(config)
    # a learner's states may repeat ones labelled before: list each dataset's episodes once
    listed = {r: episode_ids(r) for r in (*label_roots, root)} if learner is not None else {}
    tasks = []
    for c in todo:
        labels: dict[str, tuple] = {}
        for r, stems in listed.items():
            labels.update(known_labels(r, c.key, stems))
        seed = int(c.key.split(":")[1]) * 1000 + len(source)
        tasks.append((c.key, source, learner, beta, seed, cfg, labels, env_kwargs, label_margin,
                      strategies))
    counts = {"written": 0, "skipped": len(cases) - len(todo), "steps": 0, "failed_labels": 0}
    bar = tqdm(total=len(cases), initial=counts["skipped"], desc=source, unit="ep",
               disable=not progress, leave=False)
    for episode in run_tasks(rollout, tasks, workers, ray_address):
        write_episode(root, episode)
        counts["written"] += 1
        counts["steps"] += len(episode["choices"])
        counts["failed_labels"] += int((~episode["label_ok"]).sum())
        bar.update()
    bar.close()
    return counts


def _replay(path: str, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    episode = dict(read_episode(path))
    env = LTIMAEnv(SuiteCase(str(episode["case"])).scenario(), max_time=MAX_TIME, **env_kwargs)
    obs, _ = env.reset(seed=0)
    observations, masks = [obs], [env.action_masks()]
    for i in range(len(episode["choices"])):
        if not np.allclose(env.state, episode["states"][i], atol=1e-9):
            raise ValueError(f"{path}: replay left the recorded states at step {i}")
        obs, *_ = env.step({"maneuver": int(episode["flown_choices"][i]),
                            "velocity": episode["flown_velocities"][i]})
        observations.append(obs)
        masks.append(env.action_masks())
    episode["obs"], episode["masks"] = np.asarray(observations), np.asarray(masks)
    return episode


def reobserve(source: str | Path, out: str | Path, env_kwargs: dict[str, Any],
              workers: int = 1) -> int:
    """Copy the dataset at ``source`` to ``out`` with observations of another env setting
    (``n_rays``, ``ray_range``): every episode is replayed (the automaton is deterministic, and
    the replay is checked against the recorded states), no solve is repeated. Resumes."""
    source, out = Path(source), Path(out)
    cfg = dict(read_manifest(source)["expert_config"])
    label_margin = cfg.pop("label_margin", 0.0)
    fields: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in cfg.items()}
    config = PlannerConfig(**fields)
    meta = _manifest(config, env_kwargs, label_margin)
    meta["reobserved_from"] = str(source)
    root = init_dataset(out, meta)
    have = episode_ids(root)
    tasks = [(str(source / "episodes" / f"{stem}.npz"), env_kwargs)
             for stem in sorted(episode_ids(source)) if stem not in have]
    for episode in run_tasks(_replay, tasks, workers):
        write_episode(root, episode)
    return len(tasks)
