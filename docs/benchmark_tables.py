"""The benchmarks' tables, each generated from the result file its benchmark wrote.

Every ``benchmarks/NAME.py --out docs/benchmarks/NAME.json`` writes a result file
(:func:`ltima.training.common.provenance.write_result`: the command, the commit, the machine);
each function here turns one file into the markdown the pages hold between their
``<!-- generated:bench-NAME -->`` markers (:data:`TABLES`), with a line saying what made it.
``docs/pages.py`` fills the blocks and its ``--check`` fails where a committed table differs.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ltima.training.common.provenance import read_result

BENCHMARKS = Path(__file__).resolve().parent / "benchmarks"
"""``docs/benchmarks``: the committed result files."""


def _load(stem: str, name: str | None = None) -> tuple[dict[str, Any], str]:
    """The results of ``docs/benchmarks/STEM.json`` (written by benchmark ``name``, default
    ``stem``) and the line that says what made them."""
    payload = read_result(BENCHMARKS / f"{stem}.json", name or stem)
    m, v = payload["machine"], payload["versions"]
    where = ", ".join(x for x in (m.get("processor"), m.get("memory_gib") and
                                  f"{m['memory_gib']} GiB") if x)
    made = (f"`{payload['command']}`, commit {payload['commit'][:7]}, "
            f"{payload['created'][:10]}, {m['cores']} cores" + (f" ({where})" if where else "")
            + (f", Python {v['python']}, HiGHS {v.get('highspy', '-')}" if v.get("python")
               else "") + f". Source: `docs/benchmarks/{stem}.json`"
            + (f" ({payload['note']})" if payload.get("note") else "") + ".")
    return payload["results"], made


def _ms3(d: dict[str, float], prefix: str = "") -> str:
    """``median / p95 / max`` of a summary in ms."""
    return " / ".join(f"{d[f'{prefix}{q}_ms']:.0f}" for q in ("median", "p95", "max"))


def _table(header: list[str], rows: list[list[Any]]) -> list[str]:
    return (["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
            + ["| " + " | ".join(str(c) for c in row) + " |" for row in rows])


def _done(lines: list[str], made: str) -> str:
    return "\n".join([*lines, "", made]) + "\n"


def env_step() -> str:
    r, made = _load("env_step")
    base = r["rates"]["raw env"]["median"]
    rows = [[name, f"{d['median']:,.0f}", f"{min(d['runs']):,.0f}-{max(d['runs']):,.0f}",
             f"x{d['median'] / base:.2f}"] for name, d in r["rates"].items()]
    lines = _table(["env", "median env-steps/s", "range over runs", "vs raw env"], rows)
    lines += ["", f"{r['steps']:,} steps x {r['repeats']} runs; a {r['world']['obstacles']}-"
              f"building street {r['world']['street_width']:g} m wide (collision checks, 16 rays "
              f"and trajectory recording on), then `RandomStreet-v0` under uniformly random "
              f"actions (a new street at every reset)."]
    return _done(lines, made)


def milp_shortest_time() -> str:
    r, made = _load("milp_shortest_time")
    rows = [[x["backend"], x["scenario"], x["horizon"], f"{x['median_s']:.2f}",
             f"{min(x['runs_s']):.2f}-{max(x['runs_s']):.2f}", x["status"],
             f"{x['arrival']:g} s", x["maneuvers"] or "-"] for x in r["rows"]]
    return _done(_table(["backend", "scenario", "T", "median wall [s]", "range [s]", "status",
                         "arrival", "maneuvers"], rows), made)


def milp_rh() -> str:
    r, made = _load("milp_rh")
    c = r["closed_loop"]
    rows = [["closed loop, default expert", r["iterations"], _ms3(c["build"]),
             _ms3(c["solve"]), _ms3(c["total"])]]
    for backend, b in r["backends"].items():
        status = ", ".join(f"{k} {v}" for k, v in sorted(b["status"].items()))
        rows.append([f"cold re-solve, {backend} ({status})", sum(b["status"].values()),
                     _ms3(b["build"]), _ms3(b["solve"]), "-"])
    w = r["warm_start"]
    rows.append(["HiGHS cold, states with a previous plan", w["states"], "-",
                 _ms3(w["cold_solve"]), "-"])
    rows.append(["HiGHS warm (previous plan shifted)", w["states"], "-",
                 _ms3(w["warm_solve"]), "-"])
    lines = _table(["run", "solves", "build median / p95 / max [ms]",
                    "solve median / p95 / max [ms]", "build + solve [ms]"], rows)
    if "cbc_vs_highs" in r:
        x = r["cbc_vs_highs"]
        lines += ["", f"CBC / HiGHS median solve time x{x['median_solve_ratio']:.1f}; the "
                  f"objectives agree on {x['agree']} of the {x['both_optimal']} states both "
                  f"solved to optimality. Scenarios: {', '.join(r['scenarios'])}."]
    return _done(lines, made)


def crowded() -> str:
    r, made = _load("crowded")
    rows = [[x["layout"], x["buildings"], f"{x['first_s']:.2f}", f"{x['later_median_ms']:.0f}",
             x["status"], f"{x['peak_rss_mb']:.0f}"] for x in r["rows"]]
    lines = _table(["layout", "buildings", "first decision [s]", "later decisions median [ms]",
                    "status", "peak RSS so far [MB]"], rows)
    lines += ["", f"{r['decisions']} decisions per world; the expert's obstacle limit is "
              f"{r['obstacle_limit']}."]
    return _done(lines, made)


def _flight(x: dict) -> str:
    state = ("collided" if x["collided"] else f"{x['arrival_time']:g} s" if x["arrived"]
             else "stalled")
    fb = f", {x['fallbacks']} fallbacks" if x["fallbacks"] else ""
    return f"{state}{fb}; {x['solve_median_ms']:.0f} / {x['solve_max_ms']:.0f} ms"


def hard_set() -> str:
    r, made = _load("hard_set")
    terms = r["terminals"]
    rows = [[f"`{name}`", *(_flight(per[t]) for t in terms)] for name, per in r["cases"].items()]
    rows.append(["**all**", *(
        f"{s['arrived']}/{s['cases']} arrived; solve {_ms3(s, 'solve_')} ms "
        f"({s['solves']} solves)" for s in (r["summary"][t] for t in terms))])
    lines = _table(["case", *(f"`{t}`: arrival; solve median / max" for t in terms)], rows)
    if "exact" in r:
        e = r["exact"]
        rows = []
        for name, x in e["cases"].items():
            if x["left_out"]:
                rows.append([f"`{name}`", "-", "left out", "-", f"{x['receding_horizon']:g} s"
                             if x["receding_horizon"] else "-", "-", "-"])
                continue
            gap = "-" if x["gap_s"] is None else f"{x['gap_s']:+.0f} s"
            best = "-" if x["exact"] is None else f"{x['exact']:g} s"
            rows.append([f"`{name}`", x["horizon"], x["status"], best,
                         f"{x['receding_horizon']:g} s", gap, f"{x['solve_s']:.1f}"])
        proven = [x for x in e["cases"].values() if not x["left_out"] and
                  x["status"] == "optimal"]
        within = sum(x["gap_s"] <= 1 + 1e-9 for x in proven)
        lines += ["", f"Eq. (16) from each start (`--exact`: T = the `{e['reference']}` flight's "
                  f"steps + 1, at most {e['max_horizon']}; "
                  f"{'its maneuvers as the incumbent' if e['incumbent'] else 'no incumbent'}; "
                  f"{e['time_limit']:g} s limit): {e['proven']} of {e['tried']} proven optimal, "
                  f"the receding horizon within 1 s of the optimum on {within} of them.", ""]
        lines += _table(["case", "T", "status", "eq. (16)", "receding horizon", "gap",
                         "solve [s]"], rows)
    return _done(lines, made)


def hard_generated() -> str:
    r, made = _load("hard_generated", "hard_set")
    g = r["generated"]
    rows = [[f"`{t}`", x["arrived"], x["collided"], x["stalled"], x["fallbacks"],
             f"{_ms3(x, 'solve_')} ({x['solves']:,})", ", ".join(x["not_clean"]) or "-"]
            for t, x in g["terminals"].items()]
    lines = [f"{g['streets']} streets of the hard generator, seeds {g['first_seed']:,}-"
             f"{g['first_seed'] + g['streets'] - 1:,}:", ""]
    lines += _table(["expert", "arrived", "collided", "stalled", "flights with a fallback",
                     "solve median / p95 / max [ms] (solves)", "not clean"], rows)
    return _done(lines, made)


def decision_latency() -> str:
    r, made = _load("decision_latency")
    base = r["expert"]["median_ms"]

    def row(name: str, d: dict, extra: str = "-", own: str = "-") -> list[Any]:
        return [name, d["n"], f"{d['median_ms']:.3g}", f"{d['p95_ms']:.3g}", f"{d['p99_ms']:.3g}",
                f"x{base / d['median_ms']:,.0f}", extra, own]

    rows = [row("MILP expert `decide`", r["expert"])]
    rows += [row(f"`{name}` act", d, f"{d['batch_us']:.2f}" if "batch_us" in d else "-")
             for name, d in r["policies"].items()]
    for name, d in r["wrapped"].items():
        own, later = d.get("own"), d.get("own_later")
        said = (f"{100 * d['fallback_share']:.1f} %; own p50 / p99 {own['median_ms']:.3g} / "
                f"{own['p99_ms']:.3g}" if own else "-")
        if own and later:
            said += f"; not a world's first {later['median_ms']:.3g} / {later['p99_ms']:.3g}"
        lp = d.get("own_no_repair")
        if d.get("repair_share") and lp:
            said += (f"; {100 * d['repair_share']:.1f} % a smaller MILP's, the rest "
                     f"{lp['median_ms']:.3g} / {lp['p99_ms']:.3g}")
        alone = d.get("own_lp_only")
        if d.get("repair_share") and alone:
            said += f"; neither a first nor a repair {alone['median_ms']:.3g} / {alone['p99_ms']:.3g}"
        rows.append(row(f"`{name}` act, own flights", d, "-", said))
    lines = _table(["decider", "decisions", "median [ms]", "p95 [ms]", "p99 [ms]",
                    "expert / it (medians)", "batch [us / decision]",
                    "not its own decision; its own (p50 / p99) [ms]"], rows)
    lines += ["", f"{r['states']} expert states of the first {r['cases']} held-out cases; the "
              f"wrapped policies fly those cases themselves."]
    return _done(lines, made)


def budget() -> str:
    r, made = _load("budget")
    rows = [[label, s["cases"], s["decisions"], s["arrived"], s["backstops"],
             f"{s['nodes_median']:.0f} / {s['nodes_p99']:.0f} / {s['nodes_max']}",
             " / ".join(f"{s[f'wall_{q}_ms']:.0f}" for q in ("median", "p95", "p99", "max"))]
            for label, s in r["summary"].items()]
    lines = _table(["run", "cases", "decisions", "arrived", "clock backstops",
                    "nodes per decision median / p99 / max", "decision median / p95 / p99 / "
                    "max [ms]"], rows)
    lines += ["", f"Node budget {r['node_limit']} per decision, clock backstop "
              f"{r['time_limit']:g} s."]
    if "differ" in r:
        lines.append(f"Flights that differ between the quiet and the loaded run: {r['differ']}.")
    return _done(lines, made)


def sb3_throughput() -> str:
    r, made = _load("sb3_throughput")
    rows = [[x["envs"], x["side"], f"{x['collection_steps_s']:,.0f}",
             f"{x['training_steps_s']:,.0f}", f"{100 * x['env_share']:.1f} %"] for x in r["rows"]]
    lines = _table(["envs", "vector env", "collection [steps/s]", "PPO training [steps/s]",
                    "env's share of training"], rows)
    lines.append("")
    by_envs: dict[int, list[dict]] = {}
    for x in r["rows"]:
        by_envs.setdefault(x["envs"], []).append(x)
    for n, (dummy, compiled) in by_envs.items():
        lines.append(f"- {n} envs: compiled / dummy collection x"
                     f"{compiled['collection_steps_s'] / dummy['collection_steps_s']:.1f}, "
                     f"training x{compiled['training_steps_s'] / dummy['training_steps_s']:.2f} "
                     f"(any vector env's ceiling x{1 / (1 - dummy['env_share']):.2f}).")
    lines += ["", f"{r['ppo_steps']:,} PPO steps each."]
    return _done(lines, made)


def milp_scaling() -> str:
    r, made = _load("milp_scaling")
    cells: dict[tuple[int, int], dict[str, dict]] = {}
    for x in r["rows"]:
        cells.setdefault((x["horizon"], x["buildings"]), {})[x["variant"]] = x

    def stat(x: dict | None) -> str:
        if x is None:
            return "-"
        note = {k: v for k, v in x["status"].items() if k != "optimal"}
        extra = (" (" + ", ".join(f"{k} {v}" for k, v in note.items()) + ")") if note else ""
        return f"{_ms3(x, 'solve_')}, {x['binaries']:.0f}{extra}"

    rows = []
    for (T, K), v in sorted(cells.items()):
        full, default = v.get("all"), v.get("lazy+seed")
        ratio = (f"{full['solve_median_ms'] / default['solve_median_ms']:.1f}"
                 if full and default else "-")
        others = " / ".join(f"{v[k]['solve_median_ms']:.0f}" if k in v else "-"
                            for k in ("reachable", "lazy"))
        rows.append([T, f"{K} ({next(iter(v.values()))['in_reach']:.0f})", stat(full),
                     stat(default), ratio, others])
    lines = _table(["T", "buildings (in reach)", "full formulation: solve median / p95 / max "
                    "[ms], binaries", "default expert (lazy, seeded): solve median / p95 / max "
                    "[ms], binaries", "median x", "reachable / lazy: solve median [ms]"], rows)
    lines += ["", f"Seeds 0-{r['seeds'] - 1}, up to {r['decisions']} decisions each, "
              f"{r['time_limit']:g} s limit, {r['seconds'] / 60:.0f} min in all."]
    targets = [(5, 8, "median", 50), (5, 16, "median", 100), (5, 8, "max", 250),
               (8, 8, "median", 250)]
    said = []
    for T, K, q, limit in targets:
        x = cells.get((T, K), {}).get("lazy+seed")
        if x is not None:
            value = x[f"solve_{q}_ms"]
            said.append(f"T = {T}, {K} buildings, {q} {value:.0f} ms (target {limit}: "
                        f"{'met' if value <= limit else 'missed'})")
    if said:
        lines += ["", "The clutter issue's targets for the default expert's solves in this run: "
                  + "; ".join(said) + "."]
    return _done(lines, made)


@functools.cache
def _solvers_benchmark() -> Any:
    """``benchmarks/solvers.py`` as a module (its ``table`` and ``load_runs``)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "ltima_benchmarks_solvers", BENCHMARKS.parents[1] / "benchmarks" / "solvers.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _solver_table(stem: str) -> str:
    from ltima.training.evaluation.reference import load_exact

    solvers = _solvers_benchmark()
    _, made = _load(stem, "solvers")
    text = solvers.table(solvers.load_runs(BENCHMARKS / f"{stem}.json"), load_exact())
    return _done([text, "", "The last column against the reference file as it is now "
                  "(`ltima/training/suites/exact.json`, its proven optima)."], made)


def solvers() -> str:
    return _solver_table("solvers")


def solvers_heldout() -> str:
    return _solver_table("solvers_heldout")


def warm_start() -> str:
    """The expert with and without its warm start on the held-out suite
    (``benchmarks/warm_start.py --out``)."""
    r, made = _load("warm_start")
    rows = []
    for name, v in r["variants"].items():
        d, s = v["decide"], v["solve"]
        rows.append([f"`{name}`", f"{v['decisions']:,}", f"{v['arrived']}/{r['cases']}",
                     " / ".join(f"{d[f'{q}_ms']:.0f}" for q in ("median", "p95", "p99", "max")),
                     " / ".join(f"{s[f'{q}_ms']:.0f}" for q in ("median", "p95", "p99", "max")),
                     f"{v['nodes_mean']:.2f}", f"{v['total_s']:.0f}"])
    lines = _table(["expert", "decisions", "arrived", "decision (build + solve) median / p95 / p99 / max [ms]",
                    "solve median / p95 / p99 / max [ms]", "nodes (mean)", "total [s]"], rows)
    differ = r["arrivals_differ"]
    lines += ["", f"The first {r['cases']} held-out cases, each flown by both, alternating which "
              f"goes first; the arrival differs on {len(differ)} of them"
              + (f" ({', '.join(differ)})." if differ else ".")]
    return _done(lines, made)


def strategy_accuracy() -> str:
    """The strategy predictor's candidates against k on the expert's held-out states
    (``benchmarks/strategy_accuracy.py --out``)."""
    data, made = _load("strategy_accuracy")
    rows = [[k, f"{100 * f:.1f} %", f"{100 * e:.1f} %"] for k, (f, e) in
            enumerate(zip(data["feasible_within"], data["exact_within"]), start=1)]
    g = data["objective_gap"]
    lines = _table(["k", "a feasible LP within k", "the expert's key within k"], rows)
    lines += ["", f"{data['states']} expert states of the {data['cases']} held-out cases; the "
              f"first feasible candidate's objective equals the MILP's on "
              f"{100 * g['zero']:.1f} % of them (median gap {g['median']:.3f}, p95 "
              f"{g['p95']:.2f}, max {g['max']:.1f} in the objective's seconds)."]
    rp = data.get("repair")
    if rp and rp["states"]:
        gap = ("" if rp["objective_gap_median"] is None else
               f"; their objective {rp['objective_gap_median']:.3f} above the MILP's at the "
               f"median, {rp['objective_gap_p95']:.2f} at the p95")
        lines += ["", f"Where none of the {data['k']} is feasible ({rp['states']} states), the "
                  f"planner's smaller MILPs certify a plan on {rp['certified']} (median "
                  f"{rp['ms_median']:.0f} ms{gap}): a certified plan without the full MILP on "
                  f"{100 * rp['feasible_within_k_or_repaired']:.1f} % of the states."]
    return _done(lines, made)


TABLES: dict[str, tuple[str, Callable[[], str]]] = {
    f"bench-{make.__name__.replace('_', '-')}": (f"docs/benchmarks/{make.__name__}.json", make)
    for make in (env_step, milp_shortest_time, milp_rh, crowded, hard_set, hard_generated,
                 decision_latency, warm_start, budget, sb3_throughput, milp_scaling, solvers,
                 solvers_heldout)
}
"""Block name -> (result file, generator): each generator reads the file named after it."""
