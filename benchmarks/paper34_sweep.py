"""Where must the building of the paper's scenarios 3 and 4 stand? A sweep over placements.

The paper gives no coordinates. Scenario 3 (12 m/s) "changes heading, then executes the split-S"
clear of the building; scenario 4 (6 m/s) "makes a wider U-turn" round "the obstacle in the
middle". Each placement of a 10 m x 6 m building (south-west corner on a grid over the 40 m
street) is flown under the paper's formulation (``PAPER_CONFIG``): scenario 3 is reproduced by
:func:`ltima.experts.paper.paper_outcome`'s test, scenario 4 when it makes its U-turn in hover clear
of
the building and strays at least ``WIDER`` = 1 m farther from the centre line than scenario 2.
Prints every placement that reproduces one of them and draws the grid (``--figure``).

    python benchmarks/paper34_sweep.py [--figure docs/paper34_sweep.png]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ltima.experts.paper import WIDER, placement_sweep


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--x", type=float, nargs=3, default=[-80.0, 60.0, 10.0],
                        metavar=("FROM", "TO", "STEP"), help="west face x [m]")
    parser.add_argument("--y", type=float, nargs=3, default=[-18.0, 12.0, 1.5],
                        metavar=("FROM", "TO", "STEP"), help="south face y [m]")
    parser.add_argument("--figure", help="write the sweep's figure here")
    args = parser.parse_args()
    xs = np.arange(args.x[0], args.x[1] + 1e-9, args.x[2])
    ys = np.arange(args.y[0], args.y[1] + 1e-9, args.y[2])
    corners = [(float(x), float(y)) for x in xs for y in ys]
    t0 = time.perf_counter()
    lateral2, results = placement_sweep(corners)
    valid = [r for r in results if r.valid]
    both = [r for r in valid if r.scenario3 and r.scenario4]
    print(f"{len(corners)} placements, {len(valid)} leave the start and goal free "
          f"({time.perf_counter() - t0:.0f} s); scenario 2 strays {lateral2:.1f} m from the "
          f"centre line, so 'wider' means >= {lateral2 + WIDER:.1f} m")
    print(f"scenario 3 reproduced at {sum(r.scenario3 for r in valid)}, scenario 4 (wider "
          f"U-turn) at {sum(r.scenario4 for r in valid)}, both at {len(both)}")
    for r in valid:
        if r.scenario3 or r.scenario4:
            print(f"  corner ({r.x:+5.0f}, {r.y:+5.0f}): scenario 3 {'yes' if r.scenario3 else 'no '}"
                  f" ({r.detail3}); scenario 4 {'yes' if r.scenario4 else 'no '} (max |y| "
                  f"{r.lateral4:.1f} m)")
    if args.figure:
        draw(results, args.figure)
        print(f"wrote {args.figure}")


def draw(results, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    fig, ax = plt.subplots(figsize=(10, 4.2))
    styles = {(True, True): ("*", "tab:green", "both"), (True, False): ("o", "tab:blue",
                                                                         "scenario 3 only"),
              (False, True): ("s", "tab:orange", "scenario 4 only"),
              (False, False): ("x", "0.6", "neither")}
    seen = set()
    for r in results:
        if not r.valid:
            continue
        marker, colour, label = styles[(r.scenario3, r.scenario4)]
        ax.plot(r.x + 5.0, r.y + 3.0, marker, color=colour, ms=9 if marker == "*" else 6,
                label=None if label in seen else label)
        seen.add(label)
    ax.add_patch(Rectangle((0.0, -12.0), 10.0, 6.0, fill=False, ec="k", ls="--",
                           label="the project's building"))
    ax.axhline(20.0, color="k")
    ax.axhline(-20.0, color="k")
    ax.plot(0.0, 0.0, "k>", ms=8, label="start (flying east)")
    ax.plot(-100.0, 0.0, "k*", ms=10, mfc="none", label="goal")
    ax.set_xlabel("building centre x [m]")
    ax.set_ylabel("building centre y [m]")
    ax.set_title("Scenarios 3 (12 m/s) and 4 (6 m/s) with a 10 m x 6 m building centred here")
    ax.set_aspect("equal")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    main()
