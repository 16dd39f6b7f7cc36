"""Writing an evaluation: ``evaluation.md``, ``evaluation.json`` and the figures."""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from ltima.training.common.suites import SuiteCase

__all__ = ["write_report", "markdown_table", "policy_label", "strict_json", "write_json"]

_COLORS = ("k", "tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
           "tab:pink", "tab:olive", "tab:cyan")


def policy_label(name: str) -> str:
    """``milp``, ``random``, or a checkpoint's file name with its folder (``bc/policy.pt``)."""
    from ltima.training.policies.registry import POLICY_NAMES, split_wrapper

    if name in POLICY_NAMES:
        return name
    prefix, inner = split_wrapper(name)
    p = Path(inner)
    return prefix + (f"{p.parent.name}/{p.name}" if p.parent.name else p.name)


def _pct(x: float, digits: int = 1) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.{digits}f}"


def rate(r: dict) -> str:
    return f"{_pct(r['value'])} [{_pct(r['ci95'][0])}, {_pct(r['ci95'][1])}]"


def markdown_table(evaluation: dict[str, Any]) -> str:
    """One row per policy: the suite's metrics (rates in %, Wilson 95 % intervals; the score's
    a bootstrap over cases)."""
    rows = ["| policy | success % | collision % | timeout % | cost rate % | mean arrival [s] | "
            "regret vs expert median / p95 % | regret vs eq. 16 median (n) % | "
            "certified gap median / p95 (n) % | "
            "agreement all / contested / maneuvers % | score | latency p50 / p95 / p99 [ms] | "
            "fallbacks / to expert / smaller MILP % | clock backstops |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, m in evaluation["policies"].items():
        ag = m.get("agreement") or {}
        rx, re = m["regret_vs_expert"], m["regret_vs_exact"]
        cg = m.get("certified_gap", {"median": math.nan, "p95": math.nan, "n": 0})
        s = m["score"]
        lat = m["latency_ms"]
        mat = m["mean_arrival_time"]
        rows.append(
            f"| {policy_label(name)} | {rate(m['success'])} | {rate(m['collision'])} | "
            f"{_pct(m['timeout']['value'])} | {_pct(m['cost_rate'], 2)} | "
            f"{'-' if math.isnan(mat) else f'{mat:.2f}'} | "
            f"{_pct(rx['median'])} / {_pct(rx['p95'])} | {_pct(re['median'])} ({re['n']}) | "
            f"{_pct(cg['median'])} / {_pct(cg['p95'])} ({cg['n']}) | "
            f"{_pct(ag.get('all', math.nan))} / {_pct(ag.get('contested', math.nan))} / "
            f"{_pct(ag.get('maneuver_recall', math.nan))} | "
            f"{s['value']:.1f} [{s['ci95'][0]:.1f}, {s['ci95'][1]:.1f}] | "
            f"{lat['p50']:.3f} / {lat['p95']:.3f} / {lat['p99']:.3f} | "
            f"{_pct(m['fallback_rate'])} / {_pct(m.get('expert_rate', m['fallback_rate']))} / "
            f"{_pct(m.get('repair_rate', 0.0))} | "
            f"{m.get('backstops', '-')} |")
    return "\n".join(rows)


def _figure_cases(evaluation: dict[str, Any], limit: int = 6) -> list[str]:
    cases = evaluation["cases"]
    paper = [c for c in cases if c.startswith("paper:")]
    return (paper or [c for c in cases if c.startswith("file:")] or cases)[:limit]


def save_trajectories(evaluation: dict[str, Any], path: Path, columns: int = 2) -> None:
    """Every policy's path over the same scenarios (the paper's, else the hand-made ones)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from ltima_gym.rendering import plot_world

    keys = _figure_cases(evaluation)
    rows = -(-len(keys) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(7.5 * columns, 3.4 * rows), squeeze=False)
    for ax, key in zip(axes.flat, keys):
        scenario = SuiteCase(key).scenario()
        world = scenario.world
        flights = {n: next(r for r in res if r.case == key)
                   for n, res in evaluation["results"].items()}
        xs = [world.goal[0]] + [p[0] for r in flights.values() if r.policy != "random"
                                for p in r.path]
        x_lo, x_hi = min(xs) - 30.0, max(xs) + 30.0
        plot_world(ax, world, x_lo, x_hi)
        for (name, r), color in zip(flights.items(), _COLORS):
            if name == "random":
                continue
            p = np.array(r.path)
            end = "arrived" if r.success else ("collided" if r.collided else "timeout")
            ax.plot(p[:, 0], p[:, 1], "-", color=color, lw=1.4,
                    label=f"{policy_label(name)} ({end}"
                          f"{'' if not r.success else f', {r.arrival_time:.0f} s'})")
        if world.street is not None:
            ax.set_ylim(world.street.y_min - 12, world.street.y_max + 12)
        ax.set_xlim(x_lo, x_hi)
        ax.set_aspect("equal")
        ax.set_title(scenario.name)
        ax.legend(fontsize=7, loc="best")
    for ax in list(axes.flat)[len(keys):]:
        ax.set_visible(False)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def save_scores(evaluation: dict[str, Any], path: Path) -> None:
    """A bar per policy: the normalised score with its 95 % interval."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    names = list(evaluation["policies"])
    vals = [evaluation["policies"][n]["score"]["value"] for n in names]
    lo = [v - evaluation["policies"][n]["score"]["ci95"][0] for n, v in zip(names, vals)]
    hi = [evaluation["policies"][n]["score"]["ci95"][1] - v for n, v in zip(names, vals)]
    fig, ax = plt.subplots(figsize=(1.6 + 1.3 * len(names), 3.6))
    ax.bar(range(len(names)), vals, yerr=[lo, hi], color=_COLORS[: len(names)], capsize=4)
    ax.set_xticks(range(len(names)), [policy_label(n) for n in names], rotation=20, fontsize=8)
    ax.axhline(100, color="k", lw=0.8, ls="--")
    ax.set_ylabel("normalised score (100 = MILP expert, 0 = random)")
    ax.set_title(f"suite {evaluation['suite']} v{evaluation['version']}, "
                 f"{len(evaluation['cases'])} scenarios")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)



def strict_json(x: Any) -> Any:
    """``x`` as strict JSON: NaN and infinities (an undefined median, a rate over no case)
    become null, which every JSON parser reads."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: strict_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [strict_json(v) for v in x]
    if isinstance(x, np.generic):
        return strict_json(x.item())
    return x


def write_json(data: Any, path: str | Path) -> Path:
    """``data`` as strict JSON (:func:`strict_json`) in ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(strict_json(data), indent=1, default=float, allow_nan=False) + "\n")
    return path


def write_report(evaluation: dict[str, Any], out: str | Path, command: str = "") -> list[Path]:
    """Write ``evaluation.md``, ``evaluation.json``, ``trajectories.png`` and ``scores.png``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = evaluation["results"]
    expert = {r.case: r.episode_return for r in results["milp"]}
    rand = {r.case: r.episode_return for r in results["random"]}

    def normalised(r: Any) -> float:  # per case: expert 1, random 0 (rliable's input)
        span = expert[r.case] - rand[r.case]
        return (r.episode_return - rand[r.case]) / span if span else math.nan

    per_case = {n: [{**{k: v for k, v in asdict(r).items()
                        if k not in ("observations", "masks", "latencies", "path", "choices")},
                     "normalised_score": normalised(r)}
                    for r in res] for n, res in results.items()}
    data = {k: v for k, v in evaluation.items() if k != "results"}
    data["per_case"] = per_case
    json_path = write_json(data, out / "evaluation.json")
    md = [f"# Evaluation: suite `{evaluation['suite']}` (version {evaluation['version']}, "
          f"{len(evaluation['cases'])} scenarios)", ""]
    if command:
        md += [f"Reproduce: `{command}`", ""]
    md += [markdown_table(evaluation), "",
           "Success: arrived without collision. Rates in % with Wilson score 95 % intervals "
           "(the score: a bootstrap over scenarios). Cost rate: steps entering a safety margin "
           "per step. Regret: arrival time "
           "over the receding-horizon MILP expert's (or eq. 16's proven optimum, on "
           f"{len(evaluation['exact_cases'])} cases) minus 1, over scenarios both flew "
           "successfully. Certified gap: arrival time over the proven lower bound on it "
           "(the optimum where proven, else the solver's bound; "
           f"{len(evaluation.get('bound_cases', []))} "
           "cases) minus 1: an upper bound on the regret against the unknown optimum. "
           "Agreement: the policy's choice on the expert's own states (all steps; "
           "steps where a maneuver could start; steps where the expert started one). Score: mean "
           "return normalised so that the expert is 100 and the uniform random policy 0. "
           "Latency: wall time of one `act` at batch size 1 on this CPU (the expert's includes "
           "building its MILP). Fallbacks: steps the expert (or a shield) did not take the "
           "policy's own first choice.", "",
           "![trajectories](trajectories.png)", "", "![scores](scores.png)", ""]
    md_path = out / "evaluation.md"
    md_path.write_text("\n".join(md))
    save_trajectories(evaluation, out / "trajectories.png")
    save_scores(evaluation, out / "scores.png")
    return [md_path, json_path, out / "trajectories.png", out / "scores.png"]
