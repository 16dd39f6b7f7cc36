"""Cost per decision: the MILP expert against the learned policies, on the same states, one run.

    python benchmarks/decision_latency.py [--cases 20] [--policy PATH ...] [--wrapped SPEC ...]
        [--out JSON]

The states are those the expert visits flying the first ``--cases`` cases of the held-out
suite (hand-made files, then random streets). For each state: the expert's ``decide`` (model
build and HiGHS solve, along its own flight as it flies: one expert per case, each solve
started from its previous plan, a case's first decision cold) and each policy's ``act``
at batch size 1 (the learned policies' compiled forward pass,
:mod:`ltima.training.policies.inference`; SB3's
torch on one thread), in an env replaying the expert's flight, so that the mask and any route
features are the state's own, timed with ``perf_counter`` (a new world's first decision, which
builds its route graph, is left out as warm-up); also the policy's ``predict``
on all states in one batch (route features, where the policy takes them, computed inside the
timing). Prints medians, p95, p99 and the ratio of medians.

``--wrapped SPEC`` (repeatable: ``shield:PATH``, ``filter:PATH``, ``strategy:PATH``) also flies
those cases with a policy whose decisions depend on the state it is really in (the policy
behind the shield, :mod:`ltima.training.policies.shield`; the learned strategy planner,
:mod:`ltima.training.policies.strategy`) and times every ``act`` on its own flights (the
checks, the LPs, the fixed commands and any call to the expert included), over all decisions,
over its own (those that did not fall back), over its own but each world's first (where
the strategy planner builds the world's model, :class:`ltima.experts.parametric.WorldLP`), and
over its own that no smaller MILP repaired (the strategy planner's LP decisions).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ltima.experts.policy import MILPExpert
from ltima.training.common.provenance import write_result
from ltima.training.common.suites import suite
from ltima.training.policies.registry import make_policy, shipped_policies, split_wrapper
from ltima_gym.env import LTIMAEnv
from ltima_gym.vehicle import XCELL


def _states(n_cases: int):
    """(case, state, previous velocity, observation, mask, world, the expert's action) for
    every state the expert visits."""
    out = []
    for case in suite("heldout", n_cases):
        env = LTIMAEnv(case.scenario())
        obs, _ = env.reset()
        expert = MILPExpert(XCELL)
        done = False
        while not done:
            action = expert.act(obs, env)
            out.append((case, env.state.copy(), env.previous_velocity.copy(), obs.copy(),
                        env.action_masks().copy(), env.world, action))
            obs, _, term, trunc, _ = env.step(action)
            done = term or trunc
    return out


def _time_acts(policy, states) -> np.ndarray:
    """Milliseconds of ``policy.act`` at every state, in an env replaying the expert's flight
    (so the mask and any route features are those of the state's own world)."""
    ms, env = [], None
    for i, (case, _, _, obs, _, _, action) in enumerate(states):
        if i == 0 or case is not states[i - 1][0]:
            env = LTIMAEnv(case.scenario(), **getattr(policy, "env_kwargs", {}))
            env.reset()
            policy.act(obs, env)  # warm-up: the route graph of a new world, compiled code
        t0 = time.perf_counter()
        policy.act(obs, env)
        ms.append(1e3 * (time.perf_counter() - t0))
        env.step(action)
    return np.array(ms)


def _summary(ms: np.ndarray) -> dict[str, float | int]:
    return {"n": len(ms), "median_ms": float(np.median(ms)),
            "p95_ms": float(np.percentile(ms, 95)), "p99_ms": float(np.percentile(ms, 99))}


def _q(ms: np.ndarray) -> str:
    return (f"median {np.median(ms):8.3f}  p95 {np.percentile(ms, 95):8.3f}  "
            f"p99 {np.percentile(ms, 99):8.3f} ms")


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--cases", type=int, default=20)
    p.add_argument("--policy", action="append")
    p.add_argument("--wrapped", action="append", default=[], metavar="SPEC",
                   help="shield:PATH, filter:PATH or strategy:PATH, timed on its own flights")
    p.add_argument("--out", type=Path, default=None, help="write the latencies here (JSON)")
    args = p.parse_args()
    torch.set_num_threads(1)
    paths = args.policy or [s for s in shipped_policies() if not split_wrapper(s)[0]]
    states = _states(args.cases)
    print(f"{len(states)} states from the first {args.cases} held-out cases")
    expert_ms, expert = [], MILPExpert(XCELL)
    for i, (case, state, prev, _, _, world, _) in enumerate(states):
        if i and case is not states[i - 1][0]:
            expert = MILPExpert(XCELL)  # each case from a fresh expert, as when it flies
        t0 = time.perf_counter()
        expert.decide(state, prev, world)
        expert_ms.append(1e3 * (time.perf_counter() - t0))
    expert_ms = np.array(expert_ms)
    print(f"{'MILP expert decide':28s} {_q(expert_ms)}")
    out = {"cases": args.cases, "states": len(states), "expert": _summary(expert_ms),
           "policies": {}, "wrapped": {}}
    obs_all = np.array([s[3] for s in states])
    masks_all = np.array([s[4] for s in states])
    for path in paths:
        policy = make_policy(path)  # a .pt checkpoint or an SB3 baseline's .zip
        with torch.inference_mode():
            ms = _time_acts(policy, states)
        name = f"{Path(path).name} act (batch 1)"
        out["policies"][Path(path).name] = _summary(ms)
        if not hasattr(policy, "predict"):  # (the strategy planner: no batch of decisions)
            print(f"{name:28s} {_q(ms)}   expert / policy median: x{np.median(expert_ms) / np.median(ms):,.0f}")
            continue
        with torch.inference_mode():
            t0 = time.perf_counter()
            extra = None
            if getattr(policy, "features", ()):
                from ltima.training.common.features import feature_inputs

                extra = np.concatenate([feature_inputs(s[5], s[1][None, :2], policy.features)
                                        for s in states])
            policy.predict(obs_all, masks_all, extra)
            batch = time.perf_counter() - t0
        print(f"{name:28s} {_q(ms)}   expert / policy median: x{np.median(expert_ms) / np.median(ms):,.0f}")
        print(f"{'':28s} batch of {len(obs_all)}: {1e6 * batch / len(obs_all):.2f} us per decision")
        out["policies"][Path(path).name]["batch_us"] = 1e6 * batch / len(obs_all)
    for spec in args.wrapped:
        policy = make_policy(spec)
        ms, own, first, repaired = _time_flights(policy, suite("heldout", args.cases))
        prefix, inner = split_wrapper(spec)
        name = f"{prefix}{Path(inner).name} act" if prefix else f"{Path(spec).name} act"
        print(f"{name:28s} {_q(ms)}   expert / policy median: x{np.median(expert_ms) / np.median(ms):,.0f}")
        print(f"{'':28s} {len(ms)} decisions in flight, {100 * (~own).mean():.1f} % not "
              f"the policy's own (a fallback: the expert or fixed commands)")
        later = own & ~first
        if own.any() and not own.all():
            print(f"{'  its own decisions':28s} {_q(ms[own])}")
        if later.any():
            print(f"{'  own, not a world first':28s} {_q(ms[later])}")
        lp = own & ~repaired
        if repaired.any():
            print(f"{'':28s} {100 * repaired.mean():.1f} % repaired by a smaller MILP")
            print(f"{'  its own, no repair':28s} {_q(ms[lp])}")
        only_lp = later & ~repaired  # (neither a world's first nor a smaller MILP's)
        if repaired.any() and only_lp.any():
            print(f"{'  neither (the LPs alone)':28s} {_q(ms[only_lp])}")
        out["wrapped"][name.removesuffix(" act")] = _summary(ms) | {
            "fallback_share": float((~own).mean()),
            "repair_share": float(repaired.mean()),
            "own": _summary(ms[own]) if own.any() else None,
            "own_later": _summary(ms[later]) if later.any() else None,
            "own_no_repair": _summary(ms[lp]) if lp.any() else None,
            "own_lp_only": (_summary(ms[only_lp]) if repaired.any() and only_lp.any()
                            else None)}
    if args.out:
        write_result(args.out, "decision_latency", out)


def _time_flights(policy, cases) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Milliseconds of every ``act`` of ``policy`` flying ``cases`` itself, whether each was
    its own decision (not ``fell_back``), whether it was a world's first (where a policy
    that keeps a model per world builds it), and whether a smaller MILP made it (the strategy
    planner's ``repaired``)."""
    ms, own, first, repaired = [], [], [], []
    for case in cases:
        env = LTIMAEnv(case.scenario())
        obs, _ = env.reset(seed=0)
        if hasattr(policy, "reset"):
            policy.reset()
        done = False
        while not done:
            t0 = time.perf_counter()
            action = policy.act(obs, env)
            ms.append(1e3 * (time.perf_counter() - t0))
            own.append(not getattr(policy, "fell_back", False))
            first.append(len(first) == 0 or env.t == 0.0)
            repaired.append(bool(getattr(policy, "repaired", False)))
            obs, _, term, trunc, _ = env.step(action)
            done = term or trunc
    return (np.array(ms), np.array(own, dtype=bool), np.array(first, dtype=bool),
            np.array(repaired, dtype=bool))


if __name__ == "__main__":
    main()
