"""Cost-to-go around the obstacles (Bellingham, Richards and How, ACC 2002; paper section VI).

The shortest planar path from a point to the goal among the enlarged boxes bends only at box
corners. So the cost-to-go is computed once per world on a visibility graph: nodes are the goal
and the corners of the enlarged obstacles that lie in free space, edges join mutually visible
nodes, and Dijkstra from the goal gives every node its cost ``c_j`` and next hop. From any free
point ``p`` the cost-to-go is ``min_j |p - q_j| + c_j`` over the nodes ``q_j`` visible from ``p``.

For the MILP, visibility is pre-computed per region: the free space is cut into rectangular
cells (a vertical decomposition at every enlarged box's x-edges), and each cell gets the nodes
visible from *all* of its points (the convex hull of the cell and the node is clear). A node
whose next hop is also visible from the whole cell is dropped: by the triangle inequality the
next hop never costs more. Cells that see no node are split until they do.

Only obstacles that cross the plane ``z = 0`` take part (the planar vehicle's world); walls are
the street's band, which is convex and needs no nodes.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ltima_gym.kernel import segment_hits
from ltima_gym.world import World

__all__ = ["CostToGo", "Cell", "cost_to_go", "require_plannable", "planar_obstacles",
           "MAX_OBSTACLES"]

MAX_OBSTACLES = 1000
"""Most obstacles (crossing ``z = 0``) the cost-to-go takes: its visibility graph has up to
``4 K`` nodes and ``8 K^2`` edges, each checked against every box, once per world (1,000
buildings on an open grid: 12 s and 1 GB on 2 cores; 2,000: 85 s)."""

_MAX_SPLITS = 6
"""Depth to which a cell that sees no node is halved before it keeps an optimistic candidate."""


@njit(cache=True, nogil=True)
def _first_node(px: float, py: float, nodes: np.ndarray, cost: np.ndarray, lo: np.ndarray,
                hi: np.ndarray, y_lo: float, y_hi: float) -> int:
    """:meth:`CostToGo.first_node` on the enlarged boxes ``lo``/``hi`` and band (touching
    allowed), at ``z = 0``."""
    n = nodes.shape[0]
    total = np.empty(n)
    for j in range(n):
        dx, dy = nodes[j, 0] - px, nodes[j, 1] - py
        total[j] = math.sqrt(dx * dx + dy * dy) + cost[j]
    for j in np.argsort(total, kind="mergesort"):
        if not math.isfinite(total[j]):
            return -1
        if not segment_hits(lo, hi, y_lo, y_hi, px, py, 0.0, nodes[j, 0], nodes[j, 1], 0.0):
            return j
    return -1


@njit(cache=True, nogil=True)
def _waypoints(pos: np.ndarray, nodes: np.ndarray, cost: np.ndarray, hop: np.ndarray,
               lo: np.ndarray, hi: np.ndarray, y_lo: float, y_hi: float, out: np.ndarray) -> None:
    """:meth:`CostToGo.waypoints` into ``out``."""
    for i in range(pos.shape[0]):
        px, py = pos[i, 0], pos[i, 1]
        j = _first_node(px, py, nodes, cost, lo, hi, y_lo, y_hi)
        if j < 0:  # node 0 is the goal
            k = 0
            out[i, 4] = math.sqrt((nodes[0, 0] - px) ** 2 + (nodes[0, 1] - py) ** 2)
            j = 0
        else:
            k = hop[j] if hop[j] >= 0 else j
            dx, dy = nodes[j, 0] - px, nodes[j, 1] - py
            out[i, 4] = math.sqrt(dx * dx + dy * dy) + cost[j]
        out[i, 0], out[i, 1] = nodes[j, 0], nodes[j, 1]
        out[i, 2], out[i, 3] = nodes[k, 0], nodes[k, 1]


@dataclass(frozen=True)
class Cell:
    """A free rectangle ``lo <= (x, y) <= hi`` and the node indices it may aim for."""

    lo: tuple[float, float]
    hi: tuple[float, float]
    candidates: tuple[int, ...]
    exact: bool = True
    """False when no node is visible from the whole cell and the candidate is a best guess."""


class CostToGo:
    """Visibility graph, Dijkstra costs and cells of one world (see the module docstring)."""

    def __init__(self, world: World) -> None:
        self.world = world
        geo = world.geometry
        spans = require_plannable(world)
        self.box_lo = geo.lo[spans, :2].copy()
        self.box_hi = geo.hi[spans, :2].copy()
        self._lo_in, self._hi_in = geo.lo_in[spans], geo.hi_in[spans]
        self.band = geo.band
        listed = []
        for lo, hi in zip(self.box_lo, self.box_hi):
            listed += [(lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1])]
        corners = np.array(listed, dtype=float).reshape(-1, 2)
        if len(corners):  # drop corners inside another enlarged box or beyond the band
            corners = corners[self.segments_clear(corners, corners)]
        self.nodes = np.vstack([np.asarray(world.goal[:2], dtype=float)[None], corners])
        """``(n, 2)``: node 0 is the goal, then the free corners of the enlarged boxes [m]."""
        self.cost, self.next_hop = self._dijkstra()
        """``cost[j]``: shortest path length from node j to the goal [m] (inf if cut off);
        ``next_hop[j]``: the node after j on that path (-1 for the goal and cut-off nodes)."""

    # -- geometry -----------------------------------------------------------------------------
    def segments_clear(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Per segment ``a[s] -> b[s]`` (planar): does it stay out of every enlarged box and
        inside the band (touching allowed)?"""
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        z = np.zeros((len(a), 1))
        return ~self.world.geometry.segments_collide(np.hstack([a, z]), np.hstack([b, z]))

    def _dijkstra(self) -> tuple[np.ndarray, np.ndarray]:
        nodes = self.nodes
        n = len(nodes)
        ii, jj = np.triu_indices(n, 1)
        clear = self.segments_clear(nodes[ii], nodes[jj])
        dist = np.full((n, n), np.inf)
        length = np.linalg.norm(nodes[ii] - nodes[jj], axis=1)
        dist[ii[clear], jj[clear]] = length[clear]
        dist[jj[clear], ii[clear]] = length[clear]
        cost = np.full(n, np.inf)
        hop = np.full(n, -1, dtype=int)
        done = np.zeros(n, dtype=bool)
        cost[0] = 0.0
        for _ in range(n):
            open_cost = np.where(done, np.inf, cost)
            k = int(np.argmin(open_cost))
            if not math.isfinite(open_cost[k]):
                break
            done[k] = True
            better = ~done & (cost[k] + dist[k] < cost)
            cost[better] = cost[k] + dist[k, better]
            hop[better] = k
        return cost, hop

    # -- queries ------------------------------------------------------------------------------
    def value(self, p: np.ndarray) -> float:
        """Exact cost-to-go [m] of the free planar point ``p``; inf if the goal is cut off."""
        j = self.first_node(p)
        return math.inf if j < 0 else float(np.linalg.norm(self.nodes[j] - p[:2]) + self.cost[j])

    def first_node(self, p: np.ndarray) -> int:
        """The node a shortest path from ``p`` heads for first (-1 if none is reachable): the
        visible node of least ``|p - q_j| + c_j``, the lowest index on a tie (compiled: nodes
        in that order, the first visible one wins, so most queries test one or two segments)."""
        geo = self.world.geometry
        return int(_first_node(float(p[0]), float(p[1]), self.nodes, self.cost, geo.lo_in,
                               geo.hi_in, geo.band_in[0], geo.band_in[1]))

    def waypoints(self, positions: np.ndarray) -> np.ndarray:
        """``(N, 5)`` for planar ``positions`` ``(N, >=2)``: the first and the second waypoint of
        the shortest path to the goal (x, y each) and its length [m]. Where the goal is cut off
        the goal is both waypoints and the length is the straight distance (compiled, batch)."""
        pos = np.asarray(positions, dtype=float)
        pos = np.ascontiguousarray(pos.reshape(-1, pos.shape[-1])[:, :2])
        out = np.empty((len(pos), 5))
        geo = self.world.geometry
        _waypoints(pos, self.nodes, self.cost, self.next_hop, geo.lo_in, geo.hi_in,
                   geo.band_in[0], geo.band_in[1], out)
        return out

    def path(self, p: np.ndarray) -> np.ndarray:
        """The shortest path from ``p`` to the goal, ``(k, 2)`` points starting at ``p``."""
        pts = [np.asarray(p, dtype=float)[:2]]
        j = self.first_node(p)
        while j >= 0:
            pts.append(self.nodes[j])
            j = self.next_hop[j]
        return np.array(pts)

    # -- cells --------------------------------------------------------------------------------
    def cells(self, region: tuple[float, float, float, float]) -> list[Cell]:
        """The cells of the free space inside ``region = (x0, y0, x1, y1)`` (clipped to the
        band), each with its candidate nodes."""
        return list(_cells(self, tuple(float(v) for v in region)))

    def decompose(self, region: tuple[float, float, float, float]) -> list[tuple]:
        """Free rectangles ``((x0, y0), (x1, y1))`` of the vertical decomposition of ``region``."""
        x0, y0, x1, y1 = region
        y0, y1 = max(y0, self.band[0]), min(y1, self.band[1])
        lo, hi = self.box_lo, self.box_hi
        cuts = sorted({x0, x1} | {float(v) for v in np.concatenate([lo[:, 0], hi[:, 0]])
                                  if x0 < v < x1})
        # a band narrowed to a line (a street exactly two margins wide) has cells of no height
        min_height = -1e-9 if y1 - y0 <= 1e-9 else 1e-9
        rects = []
        for xa, xb in zip(cuts, cuts[1:]):
            if xb - xa <= 1e-9:
                continue
            over = (lo[:, 0] < xb - 1e-9) & (hi[:, 0] > xa + 1e-9)
            blocked = sorted(zip(lo[over, 1], hi[over, 1]))
            cursor = y0
            for ya, yb in blocked + [(y1, y1)]:
                if ya - cursor > min_height:
                    rects.append(((xa, cursor), (xb, min(ya, y1))))
                cursor = max(cursor, yb)
                if cursor > y1 or (cursor == y1 and min_height > 0):
                    break
        return rects

    def visible_from_cells(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """``(C, n)``: is node j visible from every point of cell c (separating-axis test of the
        convex hull of the cell and the node against every enlarged box)?"""
        lo = np.ascontiguousarray(lo, dtype=float).reshape(-1, 2)
        hi = np.ascontiguousarray(hi, dtype=float).reshape(-1, 2)
        out = np.empty((len(lo), len(self.nodes)), dtype=bool)
        _hulls_clear(lo, hi, np.ascontiguousarray(self.nodes),
                     np.ascontiguousarray(self._lo_in[:, :2]),
                     np.ascontiguousarray(self._hi_in[:, :2]), out)
        return out


@njit(cache=True, nogil=True)
def _hulls_clear(lo: np.ndarray, hi: np.ndarray, nodes: np.ndarray, blo: np.ndarray,
                 bhi: np.ndarray, out: np.ndarray) -> None:
    """``out[c, j]``: the convex hull of cell ``c`` and node ``j`` meets no box (touching
    allowed, 1e-9 m). Separating axes: x, y and the normals of the four corner-to-node segments
    (a node on a cell corner gives no axis); a pair stops at the first box that blocks it."""
    cx = np.empty(4)
    cy = np.empty(4)
    ax = np.empty(4)
    ay = np.empty(4)
    for c in range(lo.shape[0]):
        cx[0], cy[0], cx[1], cy[1] = lo[c, 0], lo[c, 1], hi[c, 0], lo[c, 1]
        cx[2], cy[2], cx[3], cy[3] = hi[c, 0], hi[c, 1], lo[c, 0], hi[c, 1]
        for j in range(nodes.shape[0]):
            qx, qy = nodes[j, 0], nodes[j, 1]
            x0, x1 = min(lo[c, 0], qx), max(hi[c, 0], qx)
            y0, y1 = min(lo[c, 1], qy), max(hi[c, 1], qy)
            n_axes = 0
            for a in range(4):
                nx, ny = cy[a] - qy, qx - cx[a]
                norm = math.sqrt(nx * nx + ny * ny)
                if norm > 1e-12:
                    ax[n_axes], ay[n_axes] = nx / norm, ny / norm
                    n_axes += 1
            clear = True
            for k in range(blo.shape[0]):
                if (x1 <= blo[k, 0] + 1e-9 or bhi[k, 0] <= x0 + 1e-9
                        or y1 <= blo[k, 1] + 1e-9 or bhi[k, 1] <= y0 + 1e-9):
                    continue
                separated = False
                for a in range(n_axes):
                    pmin = pmax = ax[a] * qx + ay[a] * qy
                    for i in range(4):
                        v = ax[a] * cx[i] + ay[a] * cy[i]
                        pmin, pmax = min(pmin, v), max(pmax, v)
                    bmin = bmax = ax[a] * blo[k, 0] + ay[a] * blo[k, 1]
                    for v in (ax[a] * bhi[k, 0] + ay[a] * blo[k, 1],
                              ax[a] * bhi[k, 0] + ay[a] * bhi[k, 1],
                              ax[a] * blo[k, 0] + ay[a] * bhi[k, 1]):
                        bmin, bmax = min(bmin, v), max(bmax, v)
                    if pmax <= bmin + 1e-9 or bmax <= pmin + 1e-9:
                        separated = True
                        break
                if not separated:
                    clear = False
                    break
            out[c, j] = clear


@functools.lru_cache(maxsize=64)
def _cells(ctg: CostToGo, region: tuple[float, float, float, float]) -> tuple[Cell, ...]:
    rects = ctg.decompose(region)
    out: list[Cell] = []
    depth = 0
    while rects:
        lo = np.array([r[0] for r in rects])
        hi = np.array([r[1] for r in rects])
        vis = ctg.visible_from_cells(lo, hi) & np.isfinite(ctg.cost)[None]
        hop = ctg.next_hop
        hop_vis = np.where(hop[None] >= 0, vis[:, np.maximum(hop, 0)], False)
        cand = vis & ~hop_vis
        retry = []
        for c, r in enumerate(rects):
            idx = tuple(int(j) for j in np.flatnonzero(cand[c]))
            if idx:
                out.append(Cell(r[0], r[1], idx))
            elif depth < _MAX_SPLITS:
                (xa, ya), (xb, yb) = r
                if xb - xa >= yb - ya:
                    xm = 0.5 * (xa + xb)
                    retry += [((xa, ya), (xm, yb)), ((xm, ya), (xb, yb))]
                else:
                    ym = 0.5 * (ya + yb)
                    retry += [((xa, ya), (xb, ym)), ((xa, ym), (xb, yb))]
            else:  # optimistic: the best node by distance from the centre, visible or not
                centre = 0.5 * (np.asarray(r[0]) + np.asarray(r[1]))
                total = np.linalg.norm(ctg.nodes - centre, axis=1) + ctg.cost
                if np.isfinite(total.min()):
                    out.append(Cell(r[0], r[1], (int(np.argmin(total)),), exact=False))
        rects, depth = retry, depth + 1
    return tuple(_merge(out))


def _merge(cells: list[Cell]) -> list[Cell]:
    """Join neighbouring cells that keep the same candidates and whose union is a rectangle
    (same x-span stacked in y, or same y-span side by side in x): each point of the union keeps
    the nodes it saw, so the cost-to-go is unchanged and the MILP has fewer cell binaries."""
    cells = list(cells)
    for axis in (0, 1, 0):  # along x, then y, then x again (y merges can make x merges possible)
        other = 1 - axis
        groups: dict[tuple, list[Cell]] = {}
        for c in cells:
            groups.setdefault((c.lo[other], c.hi[other], c.candidates, c.exact), []).append(c)
        merged = []
        for run in groups.values():
            run.sort(key=lambda c: c.lo[axis])
            cur = run[0]
            for c in run[1:]:
                if abs(c.lo[axis] - cur.hi[axis]) <= 1e-9:
                    lo, hi = list(cur.lo), list(cur.hi)
                    hi[axis] = c.hi[axis]
                    cur = Cell((lo[0], lo[1]), (hi[0], hi[1]), cur.candidates, cur.exact)
                else:
                    merged.append(cur)
                    cur = c
            merged.append(cur)
        cells = merged
    return cells


def planar_obstacles(world: World) -> np.ndarray:
    """Which (enlarged) obstacles cross the plane ``z = 0``: the planar vehicle's world."""
    geo = world.geometry
    return (geo.lo[:, 2] < 0.0) & (geo.hi[:, 2] > 0.0) if geo.n else np.zeros(0, bool)


def require_plannable(world: World) -> np.ndarray:
    """Raise ``ValueError`` if ``world`` has more obstacles than the cost-to-go takes; else
    return :func:`planar_obstacles`."""
    planar = planar_obstacles(world)
    count = int(planar.sum())
    if count > MAX_OBSTACLES:
        raise ValueError(f"the MILP expert plans among at most {MAX_OBSTACLES} obstacles "
                         f"crossing z = 0 (ltima.experts.cost_to_go.MAX_OBSTACLES); this world has "
                         f"{count}")
    return planar


def cost_to_go(world: World) -> CostToGo:
    """The :class:`CostToGo` of ``world``, computed once and cached (the last world asked for
    is recognised by identity first: a flight asks about one world again and again, and hashing
    a :class:`World` costs more than a route query)."""
    global _LAST
    last = _LAST  # one tuple, replaced whole: never a world paired with another's graph
    if last[0] is not world:
        last = _LAST = (world, _cost_to_go(world))
    return last[1]


_LAST: tuple = (None, None)


@functools.lru_cache(maxsize=64)
def _cost_to_go(world: World) -> CostToGo:
    return CostToGo(world)
