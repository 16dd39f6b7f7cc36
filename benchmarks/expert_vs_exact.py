"""The expert against the exact reference: (expert - eq. 16) arrival over the proven cases of the
held-out suite and the hard-set files, the worst cases, and the reference's coverage.

    python benchmarks/expert_vs_exact.py [--reference FILE] [--fly [--workers 2]] [--out JSON]

Reads the reference file (``python -m ltima.training.evaluation.exact``), which records the
expert's flight per case. ``--fly`` flies the current expert over the suite's cases instead (the
same ``fly_suite`` the evaluation uses, cached by source digest) and adds its decision times
(model build and solve per decision, in ``--workers`` processes); use it to check a change of the
expert before re-running the reference. ``--out`` writes the summary as JSON.
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path
from typing import Any

import numpy as np

from ltima.training.common.paths import EXACT_FILE

KINDS = (("held-out", ""), ("hard streets", "hard:"), ("files", "file:"))


def _flown(cases: dict[str, dict], workers: int) -> tuple[dict[str, float | None], list[float]]:
    """The current expert's arrival per case and every decision's latency [s]."""
    from ltima.training.common.suites import SuiteCase
    from ltima.training.evaluation.evaluate import fly_suite

    results = fly_suite("milp", [SuiteCase(k) for k in cases], workers, progress=False)
    arrival = {r.case: (r.arrival_time if r.success else None) for r in results}
    return arrival, [t for r in results for t in r.latencies]


def gap_summary(cases: dict[str, dict], arrival: dict[str, float | None]) -> dict[str, Any]:
    """Per kind of case: (expert - eq. 16) over the proven cases, the histogram and the worst."""
    out: dict[str, Any] = {}
    for kind, prefix in KINDS:
        gaps = {k: arrival[k] - v["arrival_time"] for k, v in cases.items()
                if k.startswith(prefix) and v["status"] == "optimal" and arrival.get(k) is not None}
        failed = sorted(k for k, v in cases.items()
                        if k.startswith(prefix) and arrival.get(k) is None)
        if not gaps:
            continue
        g = np.array(list(gaps.values()))
        out[kind] = {
            "proven": len(g), "median": float(np.median(g)), "mean": float(g.mean()),
            "max": float(g.max()), "within_1s": float((g <= 1 + 1e-9).mean()),
            "histogram": {str(k): n for k, n in
                          sorted(collections.Counter(np.round(g).astype(int).tolist()).items())},
            "worst": [[k, float(v)] for k, v in sorted(gaps.items(), key=lambda kv: -kv[1])[:5]],
            "not_arrived": failed,
        }
    return out


def _print(data: dict, summary: dict[str, Any], latency: list[float] | None, source: str) -> None:
    cases = summary["cases"]
    status = collections.Counter(v["status"] for v in cases.values())
    print(f"reference (suite {data.get('suite')}, commit {str(data.get('commit'))[:10]}, "
          f"{data['time_limit']} s a case): {dict(status)} of {len(cases)} held-out cases; "
          f"expert: {source}")
    for kind, s in summary["gaps"].items():
        print(f"\n{kind}: {s['proven']} proven; expert - eq. 16 [s]: median {s['median']:.1f}, "
              f"mean {s['mean']:.2f}, max {s['max']:.1f}; within 1 s: "
              f"{s['within_1s'] * 100:.1f} %; histogram {s['histogram']}")
        print("  worst: " + ", ".join(f"{k} +{v:.0f} s" for k, v in s["worst"]))
        if s["not_arrived"]:
            print(f"  not arrived: {s['not_arrived']}")
    cov = summary["coverage"]
    if cov["not_proven"]:
        print(f"\nnot proven: {len(cov['not_proven'])} (" + ", ".join(cov["not_proven"][:6])
              + ", ...)")
        if cov["certified_gaps"]:
            cg = cov["certified_gaps"]
            print(f"  certified gaps of the feasible ones: {min(cg) * 100:.0f}-"
                  f"{max(cg) * 100:.0f} %")
    t = cov["solve_time"]
    print(f"\nreference solve time [s]: median {t['median']:.2f}, p95 {t['p95']:.1f}, "
          f"sum {t['sum'] / 60:.0f} min")
    if latency is not None:
        lat = np.array(latency) * 1e3
        print(f"expert decisions: {lat.size}, latency [ms] median {np.median(lat):.0f}, "
              f"p99 {np.percentile(lat, 99):.0f}, max {lat.max():.0f}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--reference", type=Path, default=EXACT_FILE)
    p.add_argument("--fly", action="store_true", help="fly the current expert")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, default=None, help="write the summary as JSON")
    args = p.parse_args()
    data = json.loads(args.reference.read_text())
    cases = {k: v for k, v in data["cases"].items() if not k.startswith("paper:")}
    latency = None
    if args.fly:
        arrival, latency = _flown(cases, args.workers)
    else:
        arrival = {k: v["expert"]["arrival_time"] for k, v in cases.items()}
    open_cases = {k: v for k, v in cases.items() if v["status"] != "optimal"}
    times = [v["solve_time"] for v in cases.values() if "solve_time" in v]
    summary: dict[str, Any] = {
        "cases": cases,
        "gaps": gap_summary(cases, arrival),
        "coverage": {
            "status": dict(collections.Counter(v["status"] for v in cases.values())),
            "not_proven": sorted(f"{k} {v['status']}" for k, v in open_cases.items()),
            "certified_gaps": [v["arrival_time"] / v["lower_bound"] - 1
                               for v in open_cases.values()
                               if v["arrival_time"] and v["lower_bound"]],
            "solve_time": {"median": float(np.median(times)),
                           "p95": float(np.percentile(times, 95)), "sum": float(sum(times))},
        },
    }
    _print(data, summary, latency, "flown now" if args.fly else "the reference's flights")
    if args.out is not None:
        summary.pop("cases")
        summary["reference"] = {k: data.get(k) for k in ("suite", "suite_version", "commit",
                                                         "time_limit", "created")}
        summary["expert"] = "flown now" if args.fly else "the reference's flights"
        if latency is not None:
            lat = np.array(latency)
            summary["latency_s"] = {"n": int(lat.size), "median": float(np.median(lat)),
                                    "p99": float(np.percentile(lat, 99)), "max": float(lat.max())}
        args.out.write_text(json.dumps(summary, indent=1) + "\n")


if __name__ == "__main__":
    main()
