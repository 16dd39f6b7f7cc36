"""Route features: what the expert's cost-to-go knows, given to a learner as observation.

The env's observation sees the world through 16 range readings; the expert plans against the
shortest path around every building (:mod:`experts.cost_to_go`, a visibility graph solved once
per world). A learner that sees only the rays cannot tell which side of a building a slalom's
next passage lies on. ``route_features`` adds, from the same cached graph, the vector to the
first and the second waypoint of the current shortest path to the goal and its length
(5 numbers, metres): a cheap query (~25 us), no MILP. A policy trained with them computes
them in ``act`` from the env's world and state, and its latency includes them.
"""

from __future__ import annotations

import numpy as np

from experts.cost_to_go import cost_to_go
from ltima_gym.world import World

__all__ = ["ROUTE_SIZE", "route_features", "FEATURES"]

ROUTE_SIZE = 5
FEATURES = ("route",)
"""Optional input features a learned policy may be trained with."""


def route_features(world: World, positions: np.ndarray) -> np.ndarray:
    """``(N, 5)``: first waypoint minus position (x, y), second waypoint minus position, and the
    shortest-path length to the goal, for every planar position in ``positions`` ``(N, >=2)``.
    Where the goal is cut off (inside a margin) the goal itself is the waypoint."""
    ctg = cost_to_go(world)
    goal = np.asarray(world.goal, dtype=float)[:2]
    pos = np.atleast_2d(np.asarray(positions, dtype=float))[:, :2]
    out = np.empty((len(pos), ROUTE_SIZE), dtype=np.float32)
    for i, p in enumerate(pos):
        j = ctg.first_node(p)
        if j < 0:  # the goal is cut off from here
            w1 = w2 = goal
            length = float(np.linalg.norm(goal - p))
        else:
            w1 = ctg.nodes[j]
            k = ctg.next_hop[j]
            w2 = ctg.nodes[k] if k >= 0 else w1
            length = float(np.linalg.norm(w1 - p) + ctg.cost[j])
        out[i, 0:2], out[i, 2:4], out[i, 4] = w1 - p, w2 - p, length
    return np.clip(out, -1e4, 1e4)
