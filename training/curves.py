"""Learning curves of RL runs: validation success against environment steps and wall time.

Every run folder (``runs/hppo__*``, ``runs/ppo__*``, ``runs/sac__*``, ``runs/maskppo__*``)
writes ``curve.csv``; runs of one agent (the ``args.json`` algorithm and start) are drawn as
their seeds' mean with the range shaded, the expert's level as a line.

    python -m training.curves RUN [RUN ...] --out docs/learning_curves.png
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path

import numpy as np

__all__ = ["ValidationLog", "read_curve", "agent_name", "plot_curves"]

CURVE_HEADER = "global_step,wall_s,val_success,val_collision,val_return"


class ValidationLog:
    """A run's ``curve.csv``, one row per validation, and which validation is the best so far
    (highest success minus collision rate: arrive, and do not collide), read back from the
    file when a run resumes."""

    def __init__(self, run: Path) -> None:
        self.path = Path(run) / "curve.csv"
        if not self.path.exists():
            self.path.write_text(CURVE_HEADER + "\n")
        rows = list(csv.DictReader(self.path.open()))
        self.best = max((float(r["val_success"]) - float(r["val_collision"]) for r in rows),
                        default=-math.inf)

    def record(self, global_step: int, wall_s: float, val: dict[str, float]) -> bool:
        """Append one validation (``success``, ``collision``, ``mean_return``); True if it is
        the best so far (the caller keeps that checkpoint)."""
        with self.path.open("a", newline="") as fh:
            csv.writer(fh).writerow([global_step, f"{wall_s:.1f}", val["success"],
                                     val["collision"], val["mean_return"]])
        score = val["success"] - val["collision"]
        if score > self.best:
            self.best = score
            return True
        return False


def read_curve(run: Path) -> dict[str, np.ndarray]:
    """``global_step``, ``wall_s``, ``val_success``, ``val_collision`` of a run's validations."""
    path = Path(run) / "curve.csv"
    if not path.is_file():
        raise ValueError(f"{run} has no curve.csv (not a hybrid PPO or SB3 run folder)")
    rows = list(csv.DictReader(path.open()))
    keys = ("global_step", "wall_s", "val_success", "val_collision")
    return {k: np.array([float(r[k]) for r in rows]) for k in keys}


def agent_name(run: Path) -> str:
    args = json.loads((Path(run) / "args.json").read_text())
    algo = args.get("algo", "hppo")
    if algo == "hppo":
        if args.get("cost_limit") is not None:
            return "hybrid PPO-Lagrangian, from scratch"
        return "hybrid PPO, after BC" if args.get("init") else "hybrid PPO, from scratch"
    return {"ppo": "SB3 PPO (flat Box)", "sac": "SB3 SAC (flat Box)",
            "maskppo": "MaskablePPO (discrete)"}.get(algo, algo)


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
            y = np.array([cv["val_success"][:n] for cv in curves])
            ax.plot(x, 100 * y.mean(0), color=f"C{c}", label=f"{name} ({len(curves)} seeds)")
            ax.fill_between(x, 100 * y.min(0), 100 * y.max(0), color=f"C{c}", alpha=0.2)
    for ax in axes:
        ax.axhline(100 * expert_success, color="k", ls="--", lw=0.8, label="MILP expert")
        ax.set_ylim(0, 105)
        ax.grid(alpha=0.3)
    axes[0].set_xlabel("environment steps [millions]")
    axes[1].set_xscale("log")  # SAC takes 20x longer per step than the PPOs
    axes[1].set_xlabel("wall time [minutes, one core, log scale]")
    axes[0].set_ylabel("validation success [%] (60 streets: 30 random, 30 hard)")
    axes[1].legend(fontsize=8, loc="lower right")
    fig.suptitle("RL on RandomStreet-v0: validation success during training (mean, range over seeds)")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, default=Path("out/learning_curves.png"))
    args = parser.parse_args()
    print(plot_curves(args.runs, args.out))


if __name__ == "__main__":
    main()
