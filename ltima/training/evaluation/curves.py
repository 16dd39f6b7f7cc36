"""Learning curves of RL runs: success against environment steps and wall time.

Every run folder (``runs/hppo__*``, ``runs/ppo__*``, ``runs/sac__*``, ``runs/maskppo__*``)
writes ``curve.csv`` (validation streets, which pick the best checkpoint) and keeps every
validated checkpoint in ``snapshots/``. Runs of one agent (the ``args.json`` algorithm and
start) are drawn as their seeds' mean with the range shaded, the expert's level as a line.

    python -m ltima.training.evaluation.curves RUN [RUN ...] --out docs/learning_curves.png
    python -m ltima.training.evaluation.curves RUN [RUN ...] --heldout --points 10 --out
    docs/heldout_curves.png

``--heldout`` flies every snapshot over the held-out suite (``ltima evaluate``'s cases and
scoring: success, and median arrival regret against the expert) and draws those; a run's
results are kept in ``heldout.csv`` so a re-run flies only new snapshots. The held-out suite
only reports here: no checkpoint is chosen by it.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ltima.training.common.runs import SNAPSHOTS, read_curve

__all__ = ["agent_name", "plot_curves", "heldout_curve", "plot_heldout_curves"]

HELDOUT_HEADER = "global_step,wall_s,success,collision,regret_median,regret_n"




def _seeds(n: int) -> str:
    """A legend's seed count: "1 seed", "3 seeds"."""
    return f"{n} seed{'s' if n > 1 else ''}"


def agent_name(run: Path) -> str:
    """The legend entry of a run: its algorithm, its start (``after dagger.pt``), the hybrid
    PPO's shaping, reverse curriculum and demonstration term where used and, when not
    ``RandomStreet-v0``, its env."""
    args = json.loads((Path(run) / "args.json").read_text())
    algo = args.get("algo", "hppo")
    if algo == "hsac":
        name = "hybrid SAC, from scratch"
        extras = [label for key, label in (("shaping", "shaped"),
                                           ("reverse_curriculum", "reverse curriculum"))
                  if args.get(key)]
        if extras:
            name += ", " + " + ".join(extras)
    elif algo == "hppo":
        if args.get("cost_limit") is not None:
            name = "hybrid PPO-Lagrangian, from scratch"
        elif args.get("init"):
            name = f"hybrid PPO, after {Path(args['init']).name}"
        else:
            name = "hybrid PPO, from scratch"
        extras = [label for key, label in (("shaping", "shaped"),
                                           ("reverse_curriculum", "reverse curriculum"),
                                           ("bc_coef", "demonstrations in the loss"))
                  if args.get(key)]
        if extras:
            name += ", " + " + ".join(extras)
    else:
        name = {"ppo": "SB3 PPO (flat Box)", "sac": "SB3 SAC (flat Box)",
                "maskppo": "MaskablePPO (discrete)"}.get(algo, algo)
    env = args.get("env", "ltima/RandomStreet-v0")
    return name if env == "ltima/RandomStreet-v0" else f"{name} ({env.split('/')[-1]})"


def plot_curves(runs: list[Path], out: Path, expert_success: float = 1.0) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, list[dict[str, np.ndarray]]] = {}
    for run in runs:
        curve = read_curve(run)
        if len(curve["global_step"]):  # a run that has not validated yet draws nothing
            groups.setdefault(agent_name(run), []).append(curve)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for c, (name, curves) in enumerate(sorted(groups.items())):
        for ax, x_key, scale in ((axes[0], "global_step", 1e6), (axes[1], "wall_s", 60.0)):
            n = min(len(cv[x_key]) for cv in curves)
            x = np.mean([cv[x_key][:n] for cv in curves], axis=0) / scale
            y = 100 * np.array([cv["val_success"][:n] for cv in curves])
            _band(ax, x, y, f"C{c}", f"{name} ({_seeds(len(curves))})")
    for ax in axes:
        ax.axhline(100 * expert_success, color="k", ls="--", lw=0.8, label="MILP expert")
        ax.set_ylim(0, 105)
        ax.grid(alpha=0.3)
    axes[0].set_xlabel("environment steps [millions]")
    _log_minutes(axes[1])  # SAC takes 20x longer per step than the PPOs
    axes[1].set_xlabel("wall time [minutes, one core, log scale]")
    axes[0].set_ylabel("validation success [%] (60 streets: 30 random, 30 hard)")
    axes[1].legend(fontsize=8, loc="lower right")
    fig.suptitle("RL: validation success during training (mean, range over seeds; on "
                 "RandomStreet-v0 unless the legend names another env)")
    return _save(fig, out)


def _log_minutes(ax: Any) -> None:
    """A log axis of minutes labelled in plain numbers (0.5, 1, 2, 5, ...)."""
    from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter

    ax.set_xscale("log")
    ax.xaxis.set_major_locator(FixedLocator([0.1, 0.2, 0.5, 1, 2, 5, 10, 20, 50, 100]))
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())


def _save(fig: Any, out: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _band(ax: Any, x: np.ndarray, y: np.ndarray, color: str, label: str) -> None:
    """Seeds' mean of ``y`` ``(seeds, n)`` as a line, their range shaded (NaN: seeds without
    a value there, e.g. no regret before any arrival)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        mid, lo, hi = np.nanmean(y, 0), np.nanmin(y, 0), np.nanmax(y, 0)
    ax.plot(x, mid, color=color, label=label)
    ax.fill_between(x, lo, hi, color=color, alpha=0.2)


def heldout_curve(run: Path, workers: int = 1, points: int | None = None
                  ) -> dict[str, np.ndarray]:
    """Held-out success, collision rate and median arrival regret against the expert of the
    snapshots of ``run`` (every one, or every k-th counted back from the last so that at most
    about ``points`` are flown), with their environment steps and wall time (from
    ``curve.csv``); flown once per snapshot, then read from ``heldout.csv``."""
    from ltima.training.common.suites import suite
    from ltima.training.evaluation.evaluate import fly_suite
    from ltima.training.evaluation.stats import regret

    run = Path(run)
    snaps = sorted(p for p in (run / SNAPSHOTS).glob("step-*") if p.suffix in (".pt", ".zip"))
    if not snaps:
        raise ValueError(f"{run} has no {SNAPSHOTS}/ (a run from before snapshots were kept)")
    if points is not None and points < 1:
        raise ValueError(f"points must be >= 1, got {points}")

    def step_of(snap: Path) -> int:
        return int(snap.stem.split("-")[1])

    budget = json.loads((run / "args.json").read_text()).get("steps")
    if budget:  # SB3 runs before a fix validated at every step past the budget: the first only
        last = next((i for i, p in enumerate(snaps) if step_of(p) >= budget), len(snaps) - 1)
        snaps = snaps[:last + 1]
    every = 1 if points is None else max(1, math.ceil(len(snaps) / points))
    snaps = snaps[::-1][::every][::-1]  # the last one always
    wall = dict(zip(*(read_curve(run)[k] for k in ("global_step", "wall_s"))))
    path = run / "heldout.csv"
    if not path.is_file():
        path.write_text(HELDOUT_HEADER + "\n")
    done = {int(float(r["global_step"])): r for r in csv.DictReader(path.open())}
    todo = [p for p in snaps if step_of(p) not in done]
    cases = suite("heldout")
    expert = {r.case: r.arrival_time for r in fly_suite("milp", cases, workers, progress=False)
              if r.success} if todo else {}
    for snap in todo:
        step = step_of(snap)
        results = fly_suite(str(snap), cases, workers, progress=False)
        times = {r.case: r.arrival_time for r in results if r.success}
        late = regret(times, expert)
        row = [step, f"{wall.get(step, math.nan):.1f}", np.mean([r.success for r in results]),
               np.mean([r.collided for r in results]), late["median"], late["n"]]
        with path.open("a", newline="") as fh:
            csv.writer(fh).writerow(row)
        done[step] = dict(zip(HELDOUT_HEADER.split(","), map(str, row)))
    wanted = {step_of(p) for p in snaps}
    rows = [done[k] for k in sorted(done) if k in wanted]
    keys = ("global_step", "wall_s", "success", "collision", "regret_median")
    return {k: np.array([float(r[k]) for r in rows]) for k in keys}


def plot_heldout_curves(runs: list[Path], out: Path, workers: int = 1,
                        points: int | None = None) -> Path:
    """Held-out success and median regret against steps and wall time, every agent."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, list[dict[str, np.ndarray]]] = {}
    for run in runs:
        groups.setdefault(agent_name(run), []).append(heldout_curve(run, workers, points))
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), sharex="col")
    for c, (name, curves) in enumerate(sorted(groups.items())):
        for col, x_key, scale in ((0, "global_step", 1e6), (1, "wall_s", 60.0)):
            n = min(len(cv[x_key]) for cv in curves)
            x = np.mean([cv[x_key][:n] for cv in curves], axis=0) / scale
            for row, y_key in ((0, "success"), (1, "regret_median")):
                y = 100 * np.array([cv[y_key][:n] for cv in curves])
                _band(axes[row, col], x, y, f"C{c}", f"{name} ({_seeds(len(curves))})")
    for col in (0, 1):
        axes[0, col].axhline(100.0, color="k", ls="--", lw=0.8, label="MILP expert")
        axes[1, col].axhline(0.0, color="k", ls="--", lw=0.8, label="MILP expert")
        axes[0, col].set_ylim(0, 105)
        axes[1, col].set_ylim(-5, 100)
        for row in (0, 1):
            axes[row, col].grid(alpha=0.3)
    axes[1, 0].set_xlabel("environment steps [millions]")
    _log_minutes(axes[1, 1])
    axes[1, 1].set_xlabel("wall time [minutes, one core, log scale]")
    axes[0, 0].set_ylabel("held-out success [%] (257 cases)")
    axes[1, 0].set_ylabel("median arrival regret vs expert [%]")
    axes[0, 1].legend(fontsize=8, loc="lower right")
    fig.suptitle("RL: held-out suite during training (mean, range over seeds)")
    return _save(fig, out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, default=Path("out/learning_curves.png"))
    parser.add_argument("--heldout", action="store_true",
                        help="fly every snapshot over the held-out suite and draw that")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--points", type=int, default=None,
                        help="--heldout: fly about this many snapshots per run (default all)")
    args = parser.parse_args()
    if args.heldout:
        print(plot_heldout_curves(args.runs, args.out, args.workers, args.points))
    else:
        print(plot_curves(args.runs, args.out))


if __name__ == "__main__":
    main()
