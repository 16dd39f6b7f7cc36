"""Training the strategy predictor (:mod:`ltima.training.policies.strategy`) on the strategies
the expert's labels record (``ltima demos --strategies``).

Each good label with a strategy becomes one row: the features of its state (computed here from
the case's world, so a change of features needs no new solves) and one class per head. Rows
whose key the heads cannot say whole (a box, cell or node ranked beyond what they see) are
kept, with what the heads can say, and counted. Episodes are split into training and
validation (the best epoch by validation loss is kept); the evaluation suites are never in
the data (``ltima demos`` flies training seeds only).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ltima.experts.strategies import PlannerConfig
from ltima.training.common.dataset import episode_ids, read_episode, read_manifest
from ltima.training.common.parallel import run_tasks
from ltima.training.common.runs import jsonable, run_dir
from ltima.training.common.suites import SuiteCase
from ltima.training.policies.strategy import (
    TOP_K,
    Heads,
    StrategyNet,
    heads_for,
    save_strategy,
    strategy_features,
)
from ltima_gym.vehicle import XCELL

__all__ = ["StrategyArgs", "strategy_rows", "fit_strategy", "train_strategy", "STD_FLOOR"]

STD_FLOOR = 0.1
"""Least scale of an input's standardisation: the features are in units of order one already
(:func:`~ltima.training.policies.strategy.strategy_features`), and one that is nearly constant
in training (a far box that is rarely there) must not be blown up a thousandfold."""


@dataclass
class StrategyArgs:
    data: Sequence[str] = ("data/strategies",)
    """Dataset folders made with ``ltima demos --strategies`` (several are aggregated)."""
    out: str = "runs"
    """Parent of the run folder."""
    seed: int = 0
    epochs: int = 80
    batch_size: int = 256
    lr: float = 1e-3
    weight_decay: float = 1e-4
    hidden: tuple[int, ...] = (256, 256)
    val_fraction: float = 0.1
    """Fraction of episodes held out to pick the best epoch."""
    top_k: int = TOP_K
    """Candidates the shipped planner tries before the MILP decides."""
    workers: int = 1
    """Processes computing the features."""
    threads: int = 1


def _episode_rows(path: str, config: dict[str, Any]) -> tuple[np.ndarray, list[str], str]:
    """Features and keys of one episode's good labels that have a strategy."""
    ep = read_episode(path)
    cfg = PlannerConfig(**config)
    world = SuiteCase(str(ep["case"])).scenario().world
    rows, keys = [], []
    for i in range(len(ep["choices"])):
        if ep["label_ok"][i] and ep["strategies"][i]:
            rows.append(strategy_features(XCELL, world, ep["states"][i],
                                          ep["prev_velocities"][i], cfg))
            keys.append(str(ep["strategies"][i]))
    x = np.array(rows, dtype=np.float32).reshape(len(rows), -1)
    return x, keys, str(ep["case"])


def _planner_config(manifest: dict[str, Any]) -> PlannerConfig:
    cfg = dict(manifest["expert_config"])
    if float(cfg.pop("label_margin", 0.0)) > 0:
        raise ValueError("the strategies of a robust demonstrator (--label-margin > 0) are those "
                         "of a widened world: record them with the default expert "
                         "(ltima demos --strategies, no --label-margin)")
    fields: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in cfg.items()}
    return PlannerConfig(**fields)


def strategy_rows(roots: Sequence[str | Path], workers: int = 1
                  ) -> tuple[np.ndarray, list[str], np.ndarray, PlannerConfig]:
    """Features, keys (space-joined), the episode of each row, and the expert's config, over
    every dataset in ``roots`` (one expert config for all: a mix is an error)."""
    configs = {json.dumps(dataclasses.asdict(_planner_config(read_manifest(r))), sort_keys=True)
               for r in roots}
    if len(configs) != 1:
        raise ValueError(f"the datasets {list(map(str, roots))} were made with different "
                         f"expert configs: train on one")
    config = _planner_config(read_manifest(roots[0]))
    tasks = [(str(Path(r) / "episodes" / f"{stem}.npz"), dataclasses.asdict(config))
             for r in roots for stem in sorted(episode_ids(r))]
    xs, keys, episodes = [], [], []
    for e, (x, k, _) in enumerate(run_tasks(_episode_rows, tasks, workers)):
        xs.append(x)
        keys += k
        episodes += [e] * len(k)
    if not keys:
        raise ValueError(f"{list(map(str, roots))} hold no recorded strategies: make them with "
                         f"ltima demos --strategies")
    return np.concatenate(xs), keys, np.array(episodes), config


def fit_strategy(x: np.ndarray, keys: Sequence[str], episodes: np.ndarray, heads: Heads,
                 args: StrategyArgs) -> tuple[StrategyNet, np.ndarray, np.ndarray, dict]:
    """Train the heads on the rows; returns the best-validation net, the input mean and
    std, and the history (per epoch: losses, the validation share of rows whose every head
    is right, the top-1 key's exact match)."""
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    encoded = [heads.encode(k.split()) for k in keys]
    y = torch.from_numpy(np.stack([c for c, _ in encoded]))
    whole = np.array([w for _, w in encoded])
    rng = np.random.default_rng(args.seed)
    ids = np.unique(episodes)
    n_val = (max(1, int(round(args.val_fraction * len(ids))))
             if len(ids) > 1 and args.val_fraction > 0 else 0)
    val_eps = rng.permutation(ids)[:n_val]
    in_val = np.isin(episodes, val_eps)
    train_idx, val_idx = np.flatnonzero(~in_val), np.flatnonzero(in_val)
    if not len(val_idx):
        val_idx = train_idx
    mean = x[train_idx].mean(0)
    std = np.maximum(x[train_idx].std(0), STD_FLOOR)
    xt = torch.from_numpy(((x - mean) / std).astype(np.float32))
    sizes = [s for _, s in heads.sizes()]
    net = StrategyNet(x.shape[1], sizes, args.hidden)
    opt = torch.optim.AdamW(net.parameters(), lr=args.lr, weight_decay=args.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=args.epochs)
    gen = torch.Generator().manual_seed(args.seed)

    def loss_of(idx: torch.Tensor) -> torch.Tensor:
        out = net(xt[idx])
        return torch.stack([torch.nn.functional.cross_entropy(z, y[idx, h])
                            for h, z in enumerate(out)]).sum()

    ti, vi = torch.from_numpy(train_idx), torch.from_numpy(val_idx)
    best, best_state, history = float("inf"), None, []
    for epoch in range(args.epochs):
        net.train()
        perm = ti[torch.randperm(len(ti), generator=gen)]
        losses = []
        for start in range(0, len(perm), args.batch_size):
            loss = loss_of(perm[start:start + args.batch_size])
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
        sched.step()
        net.eval()
        with torch.no_grad():
            val = float(loss_of(vi))
            pred = torch.stack([z.argmax(-1) for z in net(xt[vi])], dim=1)
            right = (pred == y[vi]).all(dim=1).float().mean()
        history.append({"epoch": epoch, "train_loss": float(np.mean(losses)), "val_loss": val,
                        "val_all_heads_right": float(right)})
        if val < best:
            best, best_state = val, {k: v.clone() for k, v in net.state_dict().items()}
    assert best_state is not None
    net.load_state_dict(best_state)
    info = {"history": history, "best_val_loss": best, "train_rows": int(len(train_idx)),
            "val_rows": int(len(val_idx)), "whole_keys": float(whole.mean()),
            "distinct_keys": len(set(keys))}
    return net, mean, std, info


def train_strategy(args: StrategyArgs) -> Path:
    """One run: features from the datasets, the heads trained, the checkpoint written (with
    its history and data summary beside it); returns the checkpoint's path."""
    t0 = time.perf_counter()
    x, keys, episodes, config = strategy_rows(list(args.data), args.workers)
    heads = heads_for(XCELL, config)
    run = run_dir("strategy", args.seed, args.out)
    (run / "args.json").write_text(json.dumps(jsonable(dataclasses.asdict(args)), indent=1))
    net, mean, std, info = fit_strategy(x, keys, episodes, heads, args)
    info["wall_s"] = time.perf_counter() - t0
    meta = {"args": jsonable(dataclasses.asdict(args)), "top_k": args.top_k,
            **{k: v for k, v in info.items() if k != "history"}}
    path = save_strategy(run / "policy.pt", net, heads, mean, std, config, meta)
    (run / "history.json").write_text(json.dumps(info["history"], indent=1))
    return path
