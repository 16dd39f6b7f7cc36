"""The expert against the exact reference: (expert - eq. 16) arrival over the proven cases of the
held-out suite and the hard-set files, the worst cases, and the reference's coverage.

    python benchmarks/expert_vs_exact.py [--reference FILE]

Reads the reference file (``python -m ltima.training.evaluation.exact``), which records the
expert's flight per case: no flying here. Re-run the reference after the expert changes.
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path

import numpy as np

from ltima.training.common.paths import EXACT_FILE


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--reference", type=Path, default=EXACT_FILE)
    args = p.parse_args()
    data = json.loads(args.reference.read_text())
    cases = {k: v for k, v in data["cases"].items() if not k.startswith("paper:")}
    status = collections.Counter(v["status"] for v in cases.values())
    print(f"reference {args.reference} (suite {data.get('suite')}, commit "
          f"{str(data.get('commit'))[:10]}, {data['time_limit']} s a case): "
          f"{dict(status)} of {len(cases)} held-out cases")
    for kind, prefix in (("held-out", ""), ("hard streets", "hard:"), ("files", "file:")):
        gaps = {k: v["expert"]["arrival_time"] - v["arrival_time"] for k, v in cases.items()
                if k.startswith(prefix) and v["status"] == "optimal"
                and v["expert"]["arrival_time"] is not None}
        if not gaps:
            continue
        g = np.array(list(gaps.values()))
        print(f"\n{kind}: {len(g)} proven; expert - eq. 16 [s]: median {np.median(g):.1f}, "
              f"mean {g.mean():.2f}, max {g.max():.1f}; within 1 s: "
              f"{(g <= 1 + 1e-9).mean() * 100:.1f} %; histogram "
              f"{dict(sorted(collections.Counter(np.round(g).astype(int).tolist()).items()))}")
        worst = sorted(gaps.items(), key=lambda kv: -kv[1])[:5]
        print("  worst: " + ", ".join(f"{k} +{v:.0f} s" for k, v in worst))
    open_cases = {k: v for k, v in cases.items() if v["status"] != "optimal"}
    cg = [v["arrival_time"] / v["lower_bound"] - 1 for v in open_cases.values()
          if v["arrival_time"] and v["lower_bound"]]
    if open_cases:
        print(f"\nnot proven: {len(open_cases)} (" + ", ".join(
            f"{k} {v['status']}" for k, v in sorted(open_cases.items())[:6]) + ", ...)")
        if cg:
            print(f"  certified gaps of the feasible ones: {min(cg) * 100:.0f}-"
                  f"{max(cg) * 100:.0f} %")
    times = sorted(v["solve_time"] for v in cases.values() if "solve_time" in v)
    print(f"\nsolve time [s]: median {np.median(times):.2f}, p95 {np.percentile(times, 95):.1f}, "
          f"sum {sum(times) / 60:.0f} min")


if __name__ == "__main__":
    main()
