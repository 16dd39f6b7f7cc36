"""The expert under every solver backend, side by side in one run: solve times, outcomes and
arrival times against eq. (16) and against HiGHS.

Cases: the paper's six scenarios, the hard set with the two lee streets, and the first
``--heldout N`` held-out hard streets. Formulations: the default expert (``cost_to_go`` with
the safe terminal) and the paper's (``eq39``, no safe terminal; the paper's six outcomes are
judged under it, :func:`ltima.experts.paper.paper_outcome`). Backends: every one installed
(``highs``; ``cbc``, PuLP's bundled 2.10.3; ``cbc-current``, the cbcbox wheel; ``scip``,
pyscipopt), each flown under the same work budget and clock backstop. Per backend and
formulation: decisions, solve time per decision (median / p95 / max, model building
included), clock backstops, fallbacks, arrivals, the paper outcomes reproduced, arrivals equal
to HiGHS's, and the gap to the proven eq. (16) optimum of the reference file where it has one.

    python benchmarks/solvers.py [--heldout 20] [--backends highs cbc] [--out FILE.json]
        [--markdown FILE.md]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from ltima.experts.paper import PAPER_CONFIG, run_scenario
from ltima.experts.solvers import BACKENDS, require_backend
from ltima.experts.strategies import PlannerConfig
from ltima_gym import load_scenario
from ltima_gym.hard_set import hard_scenarios

FORMULATIONS = {"default": PlannerConfig(), "paper": PAPER_CONFIG}
LEE_FILES = [Path(__file__).parents[1] / "tests" / "data" / f"lee-{side}.json"
             for side in ("middle", "north")]


def cases(heldout: int) -> dict:
    """Case key -> scenario (or preset name): the reference file's keys where it has them."""
    from ltima.training.common.suites import HARD_SEEDS_START, SuiteCase

    out: dict = {f"paper:paper{k}": f"paper{k}" for k in range(1, 7)}
    out.update({f"hard-set:{name}": sc for name, sc in hard_scenarios().items()})
    out.update({f"file:{p.stem}": load_scenario(p) for p in LEE_FILES})
    for seed in range(HARD_SEEDS_START, HARD_SEEDS_START + heldout):
        out[f"hard:{seed}"] = SuiteCase(f"hard:{seed}").scenario()
    return out


def fly(all_cases: dict, config: PlannerConfig) -> dict:
    out = {}
    for key, sc in all_cases.items():
        r = run_scenario(sc, config)
        t = r.trajectory
        out[key] = {
            "arrival_time": t.arrival_time if t.arrived and not t.collided else None,
            "collided": t.collided, "reproduced": r.reproduced,
            "solve": [s.extra["solve_time"] + s.extra["build_time"] for s in t.steps],
            "backstops": sum(bool(s.extra.get("backstop")) for s in t.steps),
            "fallbacks": sum(bool(s.extra.get("fallback")) for s in t.steps),
        }
    return out


def table(rows: dict, exact: dict) -> str:
    lines = ["| backend | formulation | decisions | solve median / p95 / max [ms] | "
             "backstops | fallbacks | arrived | paper reproduced | = HiGHS's arrival | "
             "vs eq. 16: within 1 s (n) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for (backend, form), run in rows.items():
        solve = np.concatenate([r["solve"] for r in run.values()]) * 1e3
        ref = rows.get(("highs", form), {})
        same = [run[k]["arrival_time"] == ref[k]["arrival_time"] for k in run if k in ref]
        paper = [r["reproduced"] for r in run.values() if r["reproduced"] is not None]
        proven = [k for k in run if k in exact and run[k]["arrival_time"] is not None]
        within = sum(run[k]["arrival_time"] - exact[k] <= 1.0 + 1e-9 for k in proven)
        lines.append(
            f"| {backend} | {form} | {len(solve)} | {np.median(solve):.0f} / "
            f"{np.percentile(solve, 95):.0f} / {solve.max():.0f} | "
            f"{sum(r['backstops'] for r in run.values())} | "
            f"{sum(r['fallbacks'] for r in run.values())} | "
            f"{sum(r['arrival_time'] is not None for r in run.values())}/{len(run)} | "
            f"{f'{sum(paper)}/{len(paper)}' if paper else '-'} | "
            f"{sum(same)}/{len(same)} | {within}/{len(proven)} |")
    return "\n".join(lines)


def main() -> None:
    from ltima.training.evaluation.reference import load_exact

    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--heldout", type=int, default=20)
    p.add_argument("--backends", nargs="+", choices=BACKENDS, default=None,
                   help="default: every backend installed here")
    p.add_argument("--formulations", nargs="+", choices=list(FORMULATIONS),
                   default=list(FORMULATIONS))
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--markdown", type=Path, default=None)
    args = p.parse_args()
    backends = args.backends or []
    if not backends:
        for b in BACKENDS:
            try:
                require_backend(b)
                backends.append(b)
            except ValueError as err:
                print(f"skipping {b}: {err}")
    all_cases = cases(args.heldout)
    exact = load_exact()
    rows = {}
    for form in args.formulations:
        for backend in backends:
            t0 = time.perf_counter()
            config = dataclasses.replace(FORMULATIONS[form], backend=backend)
            rows[(backend, form)] = fly(all_cases, config)
            print(f"{backend} / {form}: {time.perf_counter() - t0:.0f} s", flush=True)
    text = table(rows, exact)
    print(text)
    if args.markdown:
        args.markdown.write_text(f"Command: `python benchmarks/solvers.py --heldout "
                                 f"{args.heldout}`\n\n{text}\n")
    if args.out:
        args.out.write_text(json.dumps({f"{b}/{f}": run for (b, f), run in rows.items()}))


if __name__ == "__main__":
    main()
