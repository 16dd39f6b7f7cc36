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

    python benchmarks/solvers.py [--heldout 20 | --suite heldout] [--backends highs cbc]
        [--backstop 10] [--workers 1] [--out FILE.json]
    python benchmarks/solvers.py --table FILE.json    # the table of a saved run

``--out`` writes a result file (:mod:`ltima.training.common.provenance`) with every flight; the
solver page's tables are generated from ``docs/benchmarks/solvers.json`` (the paper scenarios,
the hard set and the lee streets) and ``docs/benchmarks/solvers_heldout.json`` (the held-out
suite) by ``docs/pages.py``, against the reference file as it is then.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from ltima.experts.paper import PAPER_CONFIG, run_scenario
from ltima.experts.solvers import BACKENDS, require_backend
from ltima.experts.strategies import PlannerConfig
from ltima.training.common.provenance import read_result, write_result
from ltima_gym import load_scenario
from ltima_gym.hard_set import hard_scenarios

FORMULATIONS = {"default": PlannerConfig(), "paper": PAPER_CONFIG}
LEE_FILES = [Path(__file__).parents[1] / "tests" / "data" / f"lee-{side}.json"
             for side in ("middle", "north")]


def case_keys(heldout: int, suite_name: str | None) -> list[str]:
    """The paper's scenarios, the hard set, the lee streets, then the first ``heldout`` held-out
    hard streets, or every case of suite ``suite_name``."""
    if suite_name is not None:
        from ltima.training.common.suites import suite

        return [c.key for c in suite(suite_name)]
    from ltima.training.common.suites import HARD_SEEDS_START

    return ([f"paper:paper{k}" for k in range(1, 7)]
            + [f"hard-set:{name}" for name in hard_scenarios()]
            + [f"lee:{p.stem}" for p in LEE_FILES]
            + [f"hard:{s}" for s in range(HARD_SEEDS_START, HARD_SEEDS_START + heldout)])


def scenario_of(key: str):
    from ltima.training.common.suites import SuiteCase

    kind, _, name = key.partition(":")
    if kind == "hard-set":
        return hard_scenarios()[name]
    if kind == "lee":
        return load_scenario(Path(__file__).parents[1] / "tests" / "data" / f"{name}.json")
    return SuiteCase(key).scenario()


def fly_one(key: str, config: PlannerConfig) -> dict:
    r = run_scenario(scenario_of(key), config)
    t = r.trajectory
    return {"case": key, "arrival_time": t.arrival_time if t.arrived and not t.collided else None,
            "collided": t.collided, "reproduced": r.reproduced,
            "solve": [s.extra["solve_time"] + s.extra["build_time"] for s in t.steps],
            "backstops": sum(bool(s.extra.get("backstop")) for s in t.steps),
            "fallbacks": sum(bool(s.extra.get("fallback")) for s in t.steps)}


def fly(keys: list[str], config: PlannerConfig, workers: int) -> dict:
    from ltima.training.common.parallel import run_tasks

    out = {r["case"]: r for r in run_tasks(fly_one, [(k, config) for k in keys], workers)}
    return {k: out[k] for k in keys}


def load_runs(path: Path) -> dict[tuple[str, str], dict]:
    """``(backend, formulation) -> flights`` of a file ``--out`` wrote."""
    runs = read_result(path, "solvers")["results"]["runs"]
    return {tuple(k.split("/")): v for k, v in runs.items()}  # type: ignore[misc]


def table(rows: dict, exact: dict) -> str:
    lines = ["| backend | formulation | decisions | decision median / p95 / max [ms] | "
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
    p.add_argument("--heldout", type=int, default=20, help="first N held-out hard streets")
    p.add_argument("--suite", default=None, help="fly this suite's cases instead (e.g. heldout)")
    p.add_argument("--workers", type=int, default=1, help="processes (timings: use 1)")
    p.add_argument("--backstop", type=float, default=None,
                   help="wall-clock backstop per decision [s] for the backends other than "
                        "HiGHS (default: the expert's 1 s); their times are reported, not bound")
    p.add_argument("--backends", nargs="+", choices=BACKENDS, default=None,
                   help="default: every backend installed here")
    p.add_argument("--formulations", nargs="+", choices=list(FORMULATIONS),
                   default=list(FORMULATIONS))
    p.add_argument("--out", type=Path, default=None, help="write every flight here (JSON)")
    p.add_argument("--table", type=Path, default=None, metavar="JSON",
                   help="print the table of an earlier run's --out file and stop")
    args = p.parse_args()
    if args.table:
        print(table(load_runs(args.table), load_exact()))
        return
    backends = args.backends or []
    if not backends:
        for b in BACKENDS:
            try:
                require_backend(b)
                backends.append(b)
            except ValueError as err:
                print(f"skipping {b}: {err}")
    keys = case_keys(args.heldout, args.suite)
    exact = load_exact()
    rows = {}
    for form in args.formulations:
        for backend in backends:
            t0 = time.perf_counter()
            config = dataclasses.replace(FORMULATIONS[form], backend=backend)
            if backend != "highs" and args.backstop is not None:
                config = dataclasses.replace(config, time_limit=args.backstop)
            rows[(backend, form)] = fly(keys, config, args.workers)
            print(f"{backend} / {form}: {time.perf_counter() - t0:.0f} s", flush=True)
    text = table(rows, exact)
    print(text)
    if args.out:
        write_result(args.out, "solvers", {"runs": {f"{b}/{f}": run for (b, f), run in
                                                    rows.items()}}, indent=None)


if __name__ == "__main__":
    main()
