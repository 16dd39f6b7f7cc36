"""Paper-style figures of a flight (matplotlib, imported only here and only when drawing)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ltima_gym.trajectory import Trajectory
from ltima_gym.vehicle import Vehicle
from ltima_gym.world import World

__all__ = ["Renderer", "plot_world", "plot_trajectory", "save_figure", "save_grid"]


def plot_world(ax: Any, world: World, x_lo: float, x_hi: float) -> None:
    """Draw the walls from ``x_lo`` to ``x_hi``, the obstacles with their safety margins
    (dotted) and the goal disc on ``ax``."""
    from matplotlib.patches import Circle, Rectangle

    m = world.safety_margin
    for box in world.obstacles:
        (x0, y0, _), (x1, y1, _) = box.min, box.max
        ax.add_patch(Rectangle((x0 - m, y0 - m), x1 - x0 + 2 * m, y1 - y0 + 2 * m,
                               facecolor="none", edgecolor="0.5", linestyle=":", lw=1))
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor="0.55", edgecolor="k"))
    if world.street is not None:
        s = world.street
        for y, sign in ((s.y_min, -1), (s.y_max, 1)):
            ax.add_patch(Rectangle((x_lo, y), x_hi - x_lo, sign * s.wall_thickness,
                                   facecolor="0.75", edgecolor="k"))
            ax.plot([x_lo, x_hi], [y - sign * m] * 2, color="0.5", ls=":", lw=1)
    ax.add_patch(Circle(world.goal[:2], world.goal_radius, facecolor="none", edgecolor="g"))
    ax.plot(*world.goal[:2], "g*", ms=12)


def plot_trajectory(ax: Any, trajectory: Trajectory, title: str | None = None) -> None:
    """Draw walls, obstacles with their safety margins, the goal and the flown path on ``ax``.

    LTI steps are solid with a dot per decision step; maneuvers are dashed jumps from entry to
    exit (as in the paper's figures) with their sampled path dotted.
    """
    world = trajectory.world
    path = trajectory.path()
    xs = [world.goal[0]] + ([] if len(path) == 0 else list(path[:, 0]))
    x_lo, x_hi = min(xs) - 30.0, max(xs) + 30.0
    plot_world(ax, world, x_lo, x_hi)
    for step in trajectory.steps:
        p = step.path
        if step.maneuver is None:
            ax.plot(p[:, 0], p[:, 1], "b-", lw=1.5)
            ax.plot(p[0, 0], p[0, 1], "b.", ms=5)
        else:
            ax.plot([p[0, 0], p[-1, 0]], [p[0, 1], p[-1, 1]], "r--", lw=1.5)
            ax.plot(p[:, 0], p[:, 1], "r:", lw=0.8)
            mid = 0.5 * (p[0] + p[-1])
            ax.annotate(step.maneuver, mid[:2], color="r", fontsize=8)
    if trajectory.final_state is not None:
        ax.plot(trajectory.final_state[0], trajectory.final_state[1], "bo", ms=4)
    y_lo = world.street.y_min - 12 if world.street else min(path[:, 1]) - 20
    y_hi = world.street.y_max + 12 if world.street else max(path[:, 1]) + 20
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(y_lo, y_hi)
    ax.set_aspect("equal")
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    ax.set_title(title or trajectory.scenario)


def save_figure(trajectory: Trajectory, path: str | Path, title: str | None = None) -> None:
    """Write the paper-style figure of ``trajectory`` to ``path`` (PNG, PDF, SVG...)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 4.5))
    plot_trajectory(ax, trajectory, title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def save_grid(trajectories: list[Trajectory], titles: list[str], path: str | Path,
              columns: int = 2) -> None:
    """Several flights side by side, one panel each, in one figure at ``path``."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    rows = -(-len(trajectories) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(7.5 * columns, 3.4 * rows), squeeze=False)
    for ax, traj, title in zip(axes.flat, trajectories, titles):
        plot_trajectory(ax, traj, title)
    for ax in list(axes.flat)[len(trajectories):]:
        ax.set_visible(False)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


class Renderer:
    """Draws the episode so far; ``"rgb_array"`` returns the frame, ``"human"`` shows it."""

    def __init__(self, mode: str) -> None:
        import matplotlib

        if mode == "rgb_array":
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        self._plt = plt
        self.mode = mode
        self.fig, self.ax = plt.subplots(figsize=(8, 4))

    def draw(self, trajectory: Trajectory, vehicle: Vehicle) -> np.ndarray | None:
        self.ax.clear()
        plot_trajectory(self.ax, trajectory)
        self.fig.tight_layout()
        self.fig.canvas.draw()
        if self.mode == "human":
            self._plt.pause(0.001)
            return None
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()  # type: ignore[attr-defined]

    def close(self) -> None:
        self._plt.close(self.fig)
