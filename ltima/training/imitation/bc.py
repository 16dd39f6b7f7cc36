"""Behaviour cloning of the MILP expert (CleanRL-style: one dataclass of arguments, one run).

``ltima train bc --data data/demos`` trains a :class:`~ltima.training.policies.net.HybridPolicyNet`
on the
dataset's good labels (failed solves and fallbacks are left out), holding out a tenth of the
episodes to pick the best epoch, and writes ``runs/bc__<seed>__<time>/`` with ``policy.pt``
(the best epoch), ``args.json`` and TensorBoard logs.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ltima.training.common.dataset import Dataset, inputs, load_dataset
from ltima.training.common.runs import jsonable, run_dir
from ltima.training.policies.learned import LearnedPolicy, save_policy
from ltima.training.policies.net import HybridPolicyNet

__all__ = ["BCArgs", "train_bc", "fit"]


@dataclass
class BCArgs:
    data: Sequence[str] = ("data/demos",)
    """Dataset folders (several are aggregated)."""
    out: str = "runs"
    """Parent of the run folder."""
    seed: int = 0
    epochs: int = 60
    batch_size: int = 256
    lr: float = 1e-3
    weight_decay: float = 1e-5
    hidden: tuple[int, ...] = (256, 256)
    components: int = 4
    maneuver_weight: float = 1.0
    """Weight of a row whose label is a maneuver. The choice's cross-entropy is zero wherever
    no maneuver is allowed, so this weighs only the contested states, where the expert starts a
    maneuver about half the time: 10 (the earlier default) tipped nearly all of them into
    maneuvers (2 % agreement there)."""
    features: tuple[str, ...] = ()
    """Extra inputs (:mod:`ltima.training.common.features`): ``route`` (the cost-to-go's next
    waypoints),
    ``local`` (the nearest enlarged obstacles and walls)."""
    learner_weight: float = 1.0
    """Weight of a row from a state the learner visited (DAgger rounds) against the expert's."""
    mirror: bool = False
    """Also train on every uncontested row mirrored in ``y = 0`` (an exact symmetry of the
    automaton and the rules: :func:`ltima.training.common.features.mirror_inputs`), doubling the
    data."""
    val_fraction: float = 0.1
    """Fraction of episodes held out to pick the best epoch."""
    threads: int = 1




def _split(data: Dataset, fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    n_ep = len(data.episodes)
    val_eps = set(rng.permutation(n_ep)[: max(1, int(round(fraction * n_ep)))].tolist()) \
        if n_ep > 1 and fraction > 0 else set()
    in_val = np.isin(data.episode, list(val_eps))
    ok = data.label_ok
    return np.flatnonzero(ok & ~in_val), np.flatnonzero(ok & in_val)


def fit(data: Dataset, args: BCArgs, spec: dict[str, Any], kind: str = "bc",
        writer: Any = None, init: LearnedPolicy | None = None) -> tuple[LearnedPolicy, dict]:
    """Train on ``data``'s good labels; returns the best-validation policy and its history."""
    for name in ("maneuver_weight", "learner_weight"):
        v = getattr(args, name)
        if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    train_idx, val_idx = _split(data, args.val_fraction, args.seed)
    if len(train_idx) == 0:
        raise ValueError("the dataset holds no good labels to train on")
    obs = inputs(data, tuple(args.features))
    masks, choices, commands = data.masks, data.choices, data.velocities
    from_learner = np.array([e["source"] != "expert" for e in data.episodes])[data.episode]
    if args.mirror:  # add the y-mirrored twin of every uncontested training row
        from ltima.training.common.features import mirror_inputs

        twin = train_idx[masks[train_idx].sum(axis=1) == 1]
        obs = np.concatenate([obs, mirror_inputs(obs[twin], spec, tuple(args.features))])
        masks = np.concatenate([masks, masks[twin]])
        choices = np.concatenate([choices, choices[twin]])
        commands = np.concatenate([commands, commands[twin] * np.array([1.0, -1.0])])
        from_learner = np.concatenate([from_learner, from_learner[twin]])
        train_idx = np.concatenate([train_idx, len(data) + np.arange(len(twin))])
    mean = obs[train_idx].mean(0)
    std = np.maximum(obs[train_idx].std(0), 1e-3)
    if init is not None:
        mean, std = init.obs_mean, init.obs_std
    v_max = float(spec["v_max"])
    x = torch.from_numpy(((obs - mean) / std).astype(np.float32))
    m = torch.from_numpy(masks)
    c = torch.from_numpy(choices)
    u = torch.from_numpy(np.clip(commands / v_max, -1.0, 1.0).astype(np.float32))
    w = torch.where(c > 0, args.maneuver_weight, 1.0)
    w = w * torch.from_numpy(np.where(from_learner, args.learner_weight, 1.0)).float()
    n_choices, dim = data.masks.shape[1], data.velocities.shape[1]
    net = HybridPolicyNet(obs.shape[1], n_choices, dim, tuple(args.hidden), args.components)
    if init is not None:
        net.load_state_dict(init.net.state_dict())
    opt = torch.optim.AdamW(net.parameters(), lr=args.lr, weight_decay=args.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=args.epochs)
    gen = torch.Generator().manual_seed(args.seed)
    best, best_state, history = float("inf"), None, []
    ti = torch.from_numpy(train_idx)
    vi = torch.from_numpy(val_idx if len(val_idx) else train_idx)
    for epoch in range(args.epochs):
        net.train()
        perm = ti[torch.randperm(len(ti), generator=gen)]
        losses = []
        for start in range(0, len(perm), args.batch_size):
            b = perm[start:start + args.batch_size]
            loss, _ = net.loss(x[b], m[b], c[b], u[b], w[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(loss.item())
        sched.step()
        net.eval()
        with torch.no_grad():
            val_loss, parts = net.loss(x[vi], m[vi], c[vi], u[vi], w[vi])
            choice, command = net.decide(x[vi], m[vi])
            acc = float((choice == c[vi]).float().mean())
            man = c[vi] > 0
            recall = float((choice[man] == c[vi][man]).float().mean()) if man.any() else float("nan")
            err = float(((command - u[vi]).norm(dim=-1) * v_max).median())
        row = {"epoch": epoch, "train_loss": float(np.mean(losses)), "val_loss": float(val_loss),
               "val_ce": parts["ce"], "val_nll": parts["nll"], "val_choice_accuracy": acc,
               "val_maneuver_recall": recall, "val_command_error_median": err}
        history.append(row)
        if writer is not None:
            for k, v in row.items():
                if k != "epoch":
                    writer.add_scalar(f"{kind}/{k}", v, epoch)
        if float(val_loss) < best:
            best = float(val_loss)
            best_state = {k: v.clone() for k, v in net.state_dict().items()}
    if best_state is None:
        raise ValueError("behaviour cloning never reached a finite validation loss (NaN from "
                         "the first epoch): check the data and the learning rate")
    net.load_state_dict(best_state)
    meta = {"args": jsonable(dataclasses.asdict(args)), "train_rows": int(len(train_idx)),
            "val_rows": int(len(val_idx)), "best_val_loss": best,
            "trained_on_cases": sorted(data.cases)}
    return (LearnedPolicy(net, mean, std, spec, kind, meta, features=tuple(args.features)),
            {"history": history, "best": best})






def train_bc(args: BCArgs) -> Path:
    """One BC run: returns the path of the checkpoint it wrote."""
    from torch.utils.tensorboard import SummaryWriter

    data = load_dataset(args.data)
    run = run_dir("bc", args.seed, args.out)
    (run / "args.json").write_text(json.dumps(jsonable(dataclasses.asdict(args)), indent=1))
    with SummaryWriter(str(run / "tb")) as writer:
        policy, info = fit(data, args, data.manifest["env_spec"], "bc", writer)
    path = save_policy(policy, run / "policy.pt")
    (run / "history.json").write_text(json.dumps(info["history"], indent=1))
    return path
