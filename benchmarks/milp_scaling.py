"""The expert's cost as the street fills up and the horizon grows, per obstacle-row variant.

For each number of buildings K and horizon T, random streets (``random_street(rng, K,
min_gap=6)``, seeds 0..S-1) are flown by the default expert with horizon T for up to
``--decisions`` steps; every visited state is then re-solved cold by every variant of
``PlannerConfig.obstacle_rows``, side by side on the same states:

* ``all``: every building within the horizon's reach at every step (the formulation before
  issue 11),
* ``reachable``: only the steps at which the vehicle can reach each building,
* ``lazy``: ``reachable`` plus iterative constraint generation (solve without obstacles, add
  the violated obstacle-steps, re-solve),
* ``lazy+seed``: the expert's own closed-loop solves, lazy and started from the obstacle-steps
  the previous plan needed (what the default expert does).

Prints median, p95 and max of solve and build time [ms], the model's binaries and rows, the
lazy iterations, the buildings within reach, and the largest objective difference against
``all`` (the variants are exact: it must be within the MIP gap). ``--figure`` draws the median
decision time (build + solve) against the buildings, one line per horizon and variant.

    python benchmarks/milp_scaling.py [--buildings 0 4 8 16 32] [--horizons 5 8 12]
        [--seeds 5] [--decisions 8] [--time-limit 5] [--variants all reachable lazy]
        [--figure docs/milp_scaling.png] [--out JSON]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from ltima.experts.milp import OBSTACLE_ROWS
from ltima.experts.policy import MILPExpert
from ltima.experts.strategies import PlannerConfig, receding_horizon_plan
from ltima.training.common.provenance import write_result
from ltima_gym import XCELL, LTIMAEnv
from ltima_gym.scenarios import random_street


def visited_states(n_buildings: int, horizon: int, seeds: int, decisions: int,
                   config: PlannerConfig) -> tuple[list[tuple], list]:
    """``(world, state, previous_velocity)`` along expert flights, and the flights' plans."""
    out, plans = [], []
    for seed in range(seeds):
        scenario = random_street(np.random.default_rng(seed), n_obstacles=n_buildings, min_gap=6)
        env = LTIMAEnv(scenario)
        env.reset(seed=seed)
        expert = MILPExpert(XCELL, config)
        for _ in range(decisions):
            d = expert.decide(env.state, env.previous_velocity, env.world)
            out.append((env.world, env.state.copy(), env.previous_velocity.copy()))
            plans.append(d.plan)
            _, _, terminated, truncated, _ = env.step(d.action)
            if terminated or truncated:
                break
    return out, plans


def in_reach(world, state, horizon: int) -> int:
    geo = world.geometry
    if not geo.n:
        return 0
    reach = horizon * 15.0 * XCELL.dt * 1.05  # about the horizon's reach at top speed
    gap = np.maximum(np.maximum(geo.lo - state[:3], state[:3] - geo.hi), 0.0)[:, :2]
    return int((np.hypot(gap[:, 0], gap[:, 1]) <= reach).sum())


def pct(xs, q) -> float:
    return float(np.percentile(1000 * np.asarray(xs), q))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--buildings", nargs="+", type=int, default=[0, 4, 8, 16, 32])
    parser.add_argument("--horizons", nargs="+", type=int, default=[5, 8, 12])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--decisions", type=int, default=8)
    parser.add_argument("--time-limit", type=float, default=5.0)
    parser.add_argument("--variants", nargs="+", default=list(OBSTACLE_ROWS),
                        choices=OBSTACLE_ROWS)
    parser.add_argument("--figure", default=None, help="write the figure here (PNG)")
    parser.add_argument("--out", type=Path, default=None, help="write the rows here (JSON)")
    args = parser.parse_args()
    rows = []
    print(f"random streets, min_gap 6 m, seeds 0..{args.seeds - 1}, up to {args.decisions} "
          f"decisions each, HiGHS, time limit {args.time_limit:g} s; times in ms")
    header = (f"{'K':>3} {'T':>3} {'variant':9} {'reach':>5} | {'solve med':>9} {'p95':>7} "
              f"{'max':>7} | {'build med':>9} | {'total med':>9} {'p95':>7} {'max':>7} | "
              f"{'bins':>5} {'rows':>6} {'iter':>4} | {'dobj':>8} status")
    print(header)
    print("-" * len(header))
    medians: dict[tuple[str, int], list[tuple[int, float]]] = {}
    t_run = time.perf_counter()
    for T in args.horizons:
        for K in args.buildings:
            base = PlannerConfig(horizon=T, time_limit=args.time_limit)
            states, flown = visited_states(K, T, args.seeds, args.decisions,
                                           dataclasses.replace(base, obstacle_rows="lazy"))
            reach = [in_reach(w, x, T) for w, x, _ in states]
            plans = {}
            for variant in args.variants:
                cfg = dataclasses.replace(base, obstacle_rows=variant)
                plans[variant] = [receding_horizon_plan(XCELL, w, x, pv, cfg)
                                  for w, x, pv in states]
            plans["lazy+seed"] = flown
            ref = plans.get("all")
            for variant, ps in plans.items():
                solve = [p.solve_time for p in ps]
                build = [p.build_time for p in ps]
                total = [p.solve_time + p.build_time for p in ps]
                status: dict[str, int] = {}
                for p in ps:
                    status[p.status] = status.get(p.status, 0) + 1
                dobj = float("nan")
                if ref is not None:
                    diffs = [abs(p.objective - r.objective) / max(1.0, abs(r.objective))
                             for p, r in zip(ps, ref)
                             if p.status == r.status == "optimal"]
                    dobj = max(diffs) if diffs else float("nan")
                print(f"{K:3d} {T:3d} {variant:9} {np.median(reach):5.0f} | "
                      f"{pct(solve, 50):9.1f} {pct(solve, 95):7.1f} {pct(solve, 100):7.1f} | "
                      f"{pct(build, 50):9.1f} | "
                      f"{pct(total, 50):9.1f} {pct(total, 95):7.1f} {pct(total, 100):7.1f} | "
                      f"{np.median([p.n_binaries for p in ps]):5.0f} "
                      f"{np.median([p.n_rows for p in ps]):6.0f} "
                      f"{np.median([p.iterations for p in ps]):4.0f} | {dobj:8.1e} "
                      + " ".join(f"{k}:{v}" for k, v in sorted(status.items())), flush=True)
                medians.setdefault((variant, T), []).append((K, pct(total, 50)))
                rows.append({"buildings": K, "horizon": T, "variant": variant,
                             "in_reach": float(np.median(reach)), "states": len(ps),
                             **{f"solve_{q}_ms": pct(solve, v) for q, v in
                                (("median", 50), ("p95", 95), ("max", 100))},
                             "build_median_ms": pct(build, 50),
                             **{f"total_{q}_ms": pct(total, v) for q, v in
                                (("median", 50), ("p95", 95), ("max", 100))},
                             "binaries": float(np.median([p.n_binaries for p in ps])),
                             "rows": float(np.median([p.n_rows for p in ps])),
                             "iterations": float(np.median([p.iterations for p in ps])),
                             "max_objective_difference": None if np.isnan(dobj) else dobj,
                             "status": status})
            if "all" in plans and "lazy" in plans:
                ratio = np.median([a.solve_time + a.build_time for a in plans["all"]]) / \
                    np.median([b.solve_time + b.build_time for b in plans["lazy"]])
                print(f"{'':17}all / lazy median decision time: x{ratio:.1f} "
                      f"({len(states)} states)")
    print(f"({time.perf_counter() - t_run:.0f} s)")
    if args.out:
        write_result(args.out, "milp_scaling", {
            "seeds": args.seeds, "decisions": args.decisions, "time_limit": args.time_limit,
            "seconds": time.perf_counter() - t_run, "rows": rows})
    if args.figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6.5, 4.2))
        styles = {"all": "--", "reachable": ":", "lazy": "-.", "lazy+seed": "-"}
        for (variant, T), pts in sorted(medians.items(), key=lambda kv: (kv[0][1], kv[0][0])):
            ks, ms = zip(*pts)
            ax.plot(ks, ms, styles.get(variant, "-"), marker="o", color=f"C{args.horizons.index(T)}",
                    label=f"T = {T}, {variant}")
        ax.set_yscale("log")
        ax.set_xlabel("buildings in the street")
        ax.set_ylabel("median decision time (build + solve) [ms]")
        ax.axhline(50, color="grey", lw=0.6)
        ax.set_title("MILP expert on random streets (HiGHS, 1 thread)")
        ax.legend(fontsize=7, ncol=2)
        fig.tight_layout()
        fig.savefig(args.figure, dpi=120)
        print(f"figure: {args.figure}")


if __name__ == "__main__":
    main()
