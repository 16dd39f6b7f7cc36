"""What the receding-horizon plan owes beyond its horizon: a cost-to-go that knows the obstacles
(Bellingham, Richards and How, ACC 2002) and a terminal state that can stop safely
(Schouwenaars, How and Feron, ACC 2004).

Safety beyond the horizon (:func:`safe_stop`)
--------------------------------------------
The braking law ``B``: keep the velocity's direction and let the speed fall as a zero command
would, ``|v+| = a |v|`` (``a = A_vv``, 1/3 for the X-Cell), but by no more than ``r dt``, ``r``
the radius of the MILP's acceleration disc (:func:`ltima.experts.milp.disc_radius`). The MILP can
fly
``B`` at every step ``i >= 1`` (the disc), the environment's zero command brakes at least as
hard (its lens reaches ``a_fwd >= r`` along ``v``), and both move along the ray of ``v``. From
``x_T`` the braking path is the segment from ``p_T`` to ``p_T + L(|v_T|) v_T / |v_T|``, ``L``
its stopping distance. The plan must keep that segment in free space, with ``L`` bounded
linearly per speed band: ``v_T = sum_j y_j``, band ``j`` holding ``|y_j|`` within ``V_j`` (one
binary per band), the stop point ``p_T + sum_j kappa_j y_j``. Bands are ``r dt`` wide, so one
braking step always drops the speed a band, and ``kappa_j`` is computed from ``kappa_{j-1}``.

Guarantee (planar vehicles): if ``x_T`` satisfies this, then (1) braking with a zero velocity
command from ``x_T`` keeps the vehicle in free space forever, coming to hover on the segment, and
(2) the previous plan's steps 1..T-1 followed by one step of ``B`` satisfy every row of the next
iteration's MILP, the terminal row included: a feasible plan always exists. So the expert's
fallback (the previous plan, then braking) never flies into a wall. Not covered: a start state
that is not itself safe, obstacles that do not cross ``z = 0``, and the climb channel.

Cost-to-go (:func:`cost_to_go_objective`)
----------------------------------------
The horizon's end ``p_T`` lies in one cell of :class:`ltima.experts.cost_to_go.CostToGo` (one-hot
binaries per cell within reach) and aims for one node ``q_j`` that cell sees (one-hot binaries
per node, a node allowed only if the selected cell has it). The terminal time is
``theta >= (n . (p_T - q_j) + c_j) / v_max`` for the N polygon normals ``n``: the shortest path
around the obstacles at top speed (polygonal norm), linear in the node binaries, so N rows in
all and no big-M (except through the arrival binaries, where the plan may arrive). Section VI's
velocity-alignment term is left out on purpose: with the safe terminal it values a fast final
state above a far one, and waiting in order to end fast brings the stall back. A tie-break charges
``epsilon`` per metre that each planned position lags along the first leg of the current
shortest path, so "wait, then go" never ties with "go now".

What the route's length at top speed does not see is the vehicle, twice. First, speed: a plan
that leaves the horizon at 3 m/s costs the same as one at 15 m/s at the same point, yet the slow
one still has seconds of acceleration ahead. In a winding passage the safe terminal allows only
slow final states (the braking segment must stay clear), so the plan ended slow at every
decision and the slaloms were flown 2 s slower than eq. (16)'s optimum (the 18 m/s reversal too,
below). :func:`speed_term` adds ``psi >= w_s (V - w)^2 / (2 a V)`` to the route rows, ``w =
e . v_T`` the final speed along the route's direction from ``p_0`` (``e``, the direction to the
first node), ``a`` the acceleration disc: the time a vehicle at ``w`` loses to reaching top speed
over a long leg, charged at weight ``w_s`` (:data:`SPEED_WEIGHT`, a quarter; three tangent rows,
no binaries). It is no lower bound (a short leg never reaches top speed), and it is Section VI's
velocity term in another form, so it carries that term's risk: a premium on final speed at a
point the plan cannot pass within the horizon makes waiting, to pass it faster, pay. At weight
1/2 the hard set's pop-out and chicane stall; at 1/4 none of the hard set, the held-out suite or
70 validation streets does, provided the term is off where the route's first node is the goal
or the goal's last corner (:func:`speed_direction`): there the reach term below prices the
goal, and a plan pinned at that corner (the cells beyond it see the goal and cost more) waited
at a held-out street's corner for the rest of the episode.

Second, braking and turning: flying at 16 m/s past a goal
20 m to the side costs it one second, braking and turning there costs five. Where ``p_T`` lies in
a cell that sees the goal, :func:`reach_steps` adds ``theta >= t dt`` for the fewest LTI steps
``t`` after which the goal disc can meet the plan's own reachable set from ``x_T`` (a disc around
``p_T + t dt v_T`` growing with the acceleration disc; up to :data:`REACH_STEPS`). Like the
route term it is a lower bound of the LTI plan's time to go (it ignores the speed cap and the
maneuvers), so ``theta`` is at least the larger of two lower bounds (plus the speed term). It
is aimed at the goal only: aimed at route corners it cost the hard set's slaloms 2-8 s. It counts
up to 10 steps (it counted 6): braking from 18 m/s and turning back takes more than 6, so at 6 the
reversal in a 30 m street braked to a stop (18 s) where a split-S arrives in 16. Counting further
once priced long reversals above the split-S the plan then kept postponing (+3-4 s on 4 held-out
streets): the plan rode eq. (34b) and (35)'s bounds exactly and the state flown missed them by
1e-7, which :data:`ltima.experts.milp.ENTRY_MARGIN` now leaves room for; at 8 steps the reversal
still brakes to a stop.

With the arrival switch the receding-horizon model also holds eq. (16)'s arrival binaries
(:func:`ltima.experts.strategies.receding_horizon_plan`): a plan either arrives at step
``i <= T`` and costs ``i dt`` (the terminal's rows, the safe terminal's included, then drop) or
pays the terminal. Before 0.3 the switch solved eq. (16) over the horizon alone, which in a
building's lee chose "four steps, then a hammerhead into the goal" (11 s) over flying on
(9 s beyond the horizon), and renewed that choice every step: the continuation of each such
plan was infeasible because the steps after its arrival still had to clear the building.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
import pulp

from ltima.experts.cost_to_go import cost_to_go
from ltima.experts.milp import Formulation, Infeasible, beyond_selected_face, disc_radius, lin
from ltima.experts.rows import Expr, expr_value, is_constant, polygon_normals
from ltima_gym.vehicle import Vehicle

__all__ = ["braking_bands", "safe_stop", "cost_to_go_objective", "cost_to_go_rows",
           "terminal_choices", "region_of", "tie_break_lead",
           "reach_steps", "reach_radius", "stop_reach", "speed_term", "speed_tangents",
           "speed_direction", "TIE_BREAK", "REACH_STEPS", "SPEED_WEIGHT", "SPEED_TANGENTS"]

TIE_BREAK = 1e-3
"""Weight of the earlier-progress tie-break [s per m of lag, summed over the horizon]."""


@functools.lru_cache(maxsize=16)
def braking_bands(vehicle: Vehicle, n_sides: int) -> tuple[tuple[float, float], ...]:
    """``((V_j, kappa_j), ...)``: speed bands (rows ``n . y <= V_j``, so ``|y| <= V_j / cos(pi/N)``)
    and the stop-point factor that bounds braking law ``B``'s stopping distance in each."""
    A, B = vehicle.A(0), vehicle.B(0)
    dt = vehicle.dt
    a = float(A[3, 3])
    alpha = float(A[0, 3] - B[0, 0] * A[3, 3] / B[3, 0])  # p+ = p + alpha v + beta v+
    beta = float(B[0, 0] / B[3, 0])
    shrink = math.cos(math.pi / n_sides)
    r = min(disc_radius(m, shrink) for m in vehicle.modes) * dt
    if not (0.0 <= a < 1.0 and r > 0):
        raise ValueError("safe_stop needs a stable velocity loop (0 <= A_vv < 1) and r > 0")
    top = shrink * r / (1.0 - a)  # below top / cos the zero command never saturates
    kappa = (alpha + beta * a) / (1.0 - a)  # geometric series of the zero-command steps
    bands = [(top, kappa)]
    while top / shrink < vehicle.v_max:
        prev_top, prev_kappa = top, kappa
        top = shrink * (prev_top + r)
        v = np.linspace(prev_top, top / shrink, 200)
        w = np.maximum(v - r, a * v)  # one braking step; w <= prev_top: the band below
        kappa = float(np.max((alpha * v + beta * w + prev_kappa * w) / v)) * (1 + 1e-9)
        bands.append((top, kappa))
    return tuple(bands)


def stop_reach(vehicle: Vehicle, n_sides: int) -> float:
    """Longest stopping segment the bands allow [m]."""
    top, kappa = braking_bands(vehicle, n_sides)[-1]
    return kappa * min(top / math.cos(math.pi / n_sides), vehicle.v_max)


def safe_stop(f: Formulation, arrived: Expr = 0.0) -> None:
    """The braking segment from ``x_T`` stays in free space (module docstring), unless
    ``arrived`` (an expression in binaries) is 1: a plan that arrives within the horizon ends
    the episode, and ``v_T`` is then a free copy with no stopping segment."""
    veh = f.vehicle
    T = f.horizon
    bands = braking_bands(veh, f.n_sides)
    planar = (0, 1)
    w = [f.binary(f"safe_band_j{j}") for j in range(len(bands))]
    f.add(pulp.lpSum(w) == 1 - arrived, "safe_one_band")  # not indexed by step: never shifted
    copies: list[list[Expr]] = []
    for j, (top, _) in enumerate(bands):
        if is_constant(w[j]) and expr_value(w[j]) < 0.5:  # a fixed strategy's other bands
            copies.append([0.0, 0.0])
            continue
        vmax = top / f.shrink
        y = [f.var(f"safe_y_j{j}_{'xy'[a]}", -vmax, vmax) for a in planar]
        for n, (sx, cy) in enumerate(f.normals):
            f.add(lin([(float(sx), y[0]), (float(cy), y[1]), (-top, w[j])]) <= 0,
                  f"safe_band_j{j}_row_n{n}")
        copies.append(y)
    free: list[Expr] = [0.0, 0.0]
    if not (is_constant(arrived) and expr_value(arrived) < 0.5):  # (a fixed strategy: 1)
        free = [f.var(f"safe_free_{'xy'[a]}", -veh.v_max, veh.v_max) for a in planar]
        for n, (sx, cy) in enumerate(f.normals):
            f.add(lin([(float(sx), free[0]), (float(cy), free[1])])
                  <= veh.v_max * arrived, f"safe_free_row_n{n}")
    for a in planar:
        f.add(f.v[T][a] == pulp.lpSum(y[a] for y in copies) + free[a], f"safe_split_{'xy'[a]}")
    stop = [lin([(1.0, f.p[T][a])] + [(kappa, y[a]) for (_, kappa), y in zip(bands, copies)])
            for a in planar]
    band = f.world.geometry.band
    if math.isfinite(band[1]):
        f.add(stop[1] <= band[1], "safe_street_n")
        f.add(stop[1] >= band[0], "safe_street_s")
    faces = [(a, s) for a in planar for s in (-1.0, 1.0)]
    geo = f.world.geometry

    def rows(k: int, i: int) -> None:
        sel = [f.binary(f"safe_face_k{k}_f{h}") for h in range(len(faces))]
        f.add(pulp.lpSum(sel) == 1 - arrived, f"safe_one_face_k{k}")
        beyond_selected_face(f, (f.p[T], stop), faces, sel, geo.lo[k], geo.hi[k],
                             f"safe_avoid_k{k}")

    def segments(i: int) -> list[tuple[np.ndarray, np.ndarray]]:
        if expr_value(arrived) > 0.5:
            return []
        end = f.point(f.p[T])
        return [(end, np.append(f.point(stop), end[2]))]

    f.obstacle_family("safe", [T], rows, segments, extra=stop_reach(veh, f.n_sides))


def region_of(f: Formulation) -> tuple[float, float, float, float]:
    """The decomposition's region: the horizon's reach, widened to a 100 m grid (so that the
    cached cells are reused while the vehicle flies). Only cells in reach enter the MILP, so the
    rest of the world is never decomposed (a street of 1000 buildings costs what its reach
    costs). The cells a state's terminal chooses among lie in its region."""
    reach = f.move_reach * f.horizon + 1.0
    lo = np.floor((f.x_init[:2] - reach) / 100.0) * 100.0
    hi = np.ceil((f.x_init[:2] + reach) / 100.0) * 100.0
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def terminal_choices(f: Formulation) -> tuple[list[Any], list[int]]:
    """The cost-to-go cells ``p_T`` may end in (those within the horizon's reach of ``p_0``)
    and the nodes they see: what the terminal's one-hot binaries choose among. Raises
    :class:`~ltima.experts.rows.Infeasible` where no free cell is in reach."""
    ctg = cost_to_go(f.world)
    reach = f.move_reach * f.horizon
    x0 = f.x_init[:2]
    cells = [cell for cell in ctg.cells(region_of(f))
             if not (cell.hi[0] < x0[0] - reach or cell.lo[0] > x0[0] + reach
                     or cell.hi[1] < x0[1] - reach or cell.lo[1] > x0[1] + reach)]
    if not cells:
        raise Infeasible("ctg_no_free_cell_in_reach")
    return cells, sorted({j for c in cells for j in c.candidates})


def cost_to_go_objective(f: Formulation, elapsed: Expr, arrived: Expr = 0.0,
                         dynamic: bool = True, speed_weight: float = 0.0) -> None:
    """Set the objective ``elapsed + theta + tie-break`` (module docstring); ``elapsed`` is the
    horizon's duration (:func:`ltima.experts.strategies.elapsed_time`), or the time to the
    arrival for a plan that may arrive. ``arrived`` (1 when the plan arrives within the horizon)
    drops every terminal row, so ``theta = 0`` then. ``dynamic``: ``theta`` is also at least
    :func:`reach_steps`'s time (else it prices the route alone). A parametric model gets no
    ``theta`` here: its caller adds one :func:`cost_to_go_rows` block per region
    (``f.terminal_args`` keeps ``arrived``, ``dynamic`` and ``speed_weight`` for it).
    ``speed_weight``: :func:`speed_term`'s weight (0: none)."""
    T = f.horizon
    if f.parametric:
        f.terminal_args = (arrived, dynamic, speed_weight)
        f.prob += lin([(1.0, elapsed)])
        return
    theta = cost_to_go_rows(f, arrived, dynamic, speed_weight=speed_weight)
    tie = []
    lead, norm = tie_break_lead(f, f.x_init)
    if norm > 1e-9:
        tie = [(-TIE_BREAK * float(lead[a]), f.p[i][a]) for i in range(1, T + 1) for a in (0, 1)]
    f.prob += lin([(1.0, elapsed), (1.0, theta)] + tie)


def cost_to_go_rows(f: Formulation, arrived: Expr, dynamic: bool,
                    choices: tuple[list[Any], list[int]] | None = None,
                    suffix: str = "", speed_weight: float = 0.0) -> pulp.LpVariable:
    """The time to go from ``p_T``, ``theta``, and its rows: one cell of ``choices`` (default
    :func:`terminal_choices`) and one node it sees, each one-hot, ``theta`` at least the
    route's time from ``p_T`` through that node (and :func:`reach_steps`'s where
    ``dynamic``). Every name ends in ``suffix`` (a parametric model's blocks, one per region);
    the plain block sets ``f.terminal_cells`` and ``f.terminal_nodes``."""
    veh, T = f.vehicle, f.horizon
    ctg = cost_to_go(f.world)
    cells, node_ids = terminal_choices(f) if choices is None else choices
    # theta's bound: the farthest cell corner from a node it sees, plus that node's cost
    top = max(float(np.linalg.norm(np.array(corner) - ctg.nodes[j])) + float(ctg.cost[j])
              for c in cells for j in c.candidates
              for corner in ((c.lo[0], c.lo[1]), (c.hi[0], c.lo[1]), c.hi, (c.lo[0], c.hi[1])))
    top = top / veh.v_max + 1.0
    if dynamic:
        top = max(top, (REACH_STEPS + 1) * veh.dt)
    theta = f.var(f"ctg_time{suffix}", 0.0, top)
    # one cell and one node, each one-hot; the node must be one the cell sees (fewer binaries
    # than one per cell-node pair: 35 instead of 69 in a 16-building street)
    if not suffix:
        f.terminal_cells, f.terminal_nodes = cells, node_ids
    wc = [f.binary(f"ctg_cell_k{k}{suffix}") for k in range(len(cells))]
    u = {j: f.binary(f"ctg_node_j{j}{suffix}") for j in node_ids}
    f.add(pulp.lpSum(wc) == 1 - arrived, f"ctg_one_cell{suffix}")
    f.add(pulp.lpSum(u.values()) == 1 - arrived, f"ctg_one_node{suffix}")
    for j in node_ids:
        f.add(u[j] <= pulp.lpSum(w for c, w in zip(cells, wc) if j in c.candidates),
              f"ctg_node_seen_j{j}{suffix}")
    for a in (0, 1):
        f.add_relaxed(lin([(float(c.lo[a]), w) for c, w in zip(cells, wc)] + [(-1.0, f.p[T][a])]),
                      arrived, f"ctg_cell_lo_{'xy'[a]}{suffix}")
        f.add_relaxed(lin([(-float(c.hi[a]), w) for c, w in zip(cells, wc)] + [(1.0, f.p[T][a])]),
                      arrived, f"ctg_cell_hi_{'xy'[a]}{suffix}")
    # theta >= (n . (p_T - q_j) + c_j) / v_max for every normal n, the node's q_j and c_j
    # selected by one-hot binaries: linear in them, so N rows in all (big-M only through
    # ``arrived``, where the plan may arrive)
    nodes, costs = ctg.nodes[node_ids], ctg.cost[node_ids]
    extra: list[tuple[float, Expr]] = []
    if speed_weight > 0:
        e = np.array([1.0, 1.0]) if f.parametric else speed_direction(f.world, f.x_init)
        if e is not None:
            extra = [(1.0, speed_term(f, e, speed_weight, suffix))]
    for n, normal in enumerate(f.normals):
        sx, cy = float(normal[0]) / veh.v_max, float(normal[1]) / veh.v_max
        node = nodes @ np.array([sx, cy])
        row = lin([(sx, f.p[T][0]), (cy, f.p[T][1]), (-1.0, theta)]
                  + [(float(c / veh.v_max - q), u[j]) for c, q, j in zip(costs, node, node_ids)]
                  + extra)
        f.add_relaxed(row, arrived, f"ctg_time_n{n}{suffix}")
    seeing = [w for c, w in zip(cells, wc) if 0 in c.candidates]  # node 0 is the goal
    if dynamic and seeing:
        reach_steps(f, theta, pulp.lpSum(seeing), suffix)
    return theta


SPEED_WEIGHT = 0.25
"""Share of the speed term's time the default expert charges (:func:`speed_term`), chosen on 70
validation streets (hard seeds 1,000,000-1,000,039, random 1,000,000-1,000,029) among 0, 1/4 and
1/2: a quarter flew them in 1,311 s in all against 1,332 s without the term and stalled on none;
a half stalled on 2 (and on the hard set's pop-out and chicane). The rows as shipped (three
tangents, with the 10-step reach term and the entry margin): 1,314 s, no stall."""

SPEED_TANGENTS = (0.6, 0.2, -0.4)
"""Where :func:`speed_term`'s tangents touch its parabola, in units of ``v_max`` of ``w``."""


def speed_tangents(vehicle: Vehicle, n_sides: int, weight: float) -> list[tuple[float, float]]:
    """``(c_k, s_k)``: the speed term's rows ``psi >= c_k + s_k w`` (tangents of
    ``weight (V - w)^2 / (2 a V)`` at :data:`SPEED_TANGENTS`; ``a`` the plan's acceleration
    disc, as in :func:`reach_radius`)."""
    V = vehicle.v_max
    a = min(disc_radius(m, math.cos(math.pi / n_sides)) for m in vehicle.modes)
    out = []
    for t in SPEED_TANGENTS:
        w = t * V
        g, slope = weight * (V - w) ** 2 / (2 * a * V), -weight * (V - w) / (a * V)
        out.append((g - slope * w, slope))
    return out


def speed_direction(world, state: np.ndarray) -> np.ndarray | None:
    """The direction :func:`speed_term` measures speed along at ``state``: the unit vector to the
    route's first node; None where the term is off: no route, or the first node is the goal or
    the goal's last corner (the reach term prices braking and turning into the goal there, and
    a premium on speed at the corner the reach term pins the plan to brings the stall back:
    the vehicle waits, to pass the corner faster)."""
    ctg = cost_to_go(world)
    p = np.asarray(state, float)[:2]
    first = ctg.first_node(p)
    if first <= 0 or ctg.next_hop[first] == 0:
        return None
    lead = ctg.nodes[first] - p
    norm = float(np.linalg.norm(lead))
    return lead / norm if norm > 1e-9 else None


def speed_term(f: Formulation, direction: np.ndarray, weight: float, suffix: str = ""
               ) -> pulp.LpVariable:
    """``psi >= weight (V - w)^2 / (2 a V)``, ``w = e . v_T`` (``e`` = ``direction``), as
    :func:`speed_tangents`' rows: the time a vehicle that leaves the horizon at ``w`` along the
    route loses to reaching top speed ``V`` at acceleration ``a``, which the route's time at top
    speed does not see (module docstring). ``psi`` is added to the route rows."""
    T = f.horizon
    V = f.vehicle.v_max
    tangents = speed_tangents(f.vehicle, f.n_sides, weight)
    psi = f.var(f"ctg_speed{suffix}", 0.0, max(c + s * -V for c, s in tangents))
    for k, (c, slope) in enumerate(tangents):
        row = lin([(slope * float(direction[0]), f.v[T][0]),
                   (slope * float(direction[1]), f.v[T][1]), (-1.0, psi)], c)
        f.add(row <= 0, f"ctg_speed_k{k}{suffix}")
    return psi


def tie_break_lead(f: Formulation, state: np.ndarray) -> tuple[np.ndarray, float]:
    """The unit direction from ``state`` to the route's first node (the goal where it sees
    it), and the distance: the objective pays ``-TIE_BREAK * lead . p_i`` at every planned
    point (a tie between equally fast plans goes to the one further along the route)."""
    ctg = cost_to_go(f.world)
    first = ctg.first_node(np.asarray(state, float))
    lead = (ctg.nodes[first] - np.asarray(state, float)[:2]) if first >= 0 else np.zeros(2)
    norm = float(np.linalg.norm(lead))
    return (lead / norm if norm > 1e-9 else lead), norm


REACH_STEPS = 10
"""Most steps beyond the horizon :func:`reach_steps` counts (module docstring: 10 is the least
that prices the hard set's 18 m/s reversal); a goal farther than that in steps costs
``REACH_STEPS + 1`` steps there (the route row then takes over at top speed)."""
REACH_SIDES = 8
"""Sides of the polygons circumscribing :func:`reach_steps`'s discs (a lower bound needs only
that they contain the disc: 8 sides, 8 % wider, half the rows of 16)."""


def reach_radius(vehicle: Vehicle, steps: int) -> float:
    """How far ``steps`` LTI steps of the plan can move the vehicle from where flying on at
    ``v_T`` takes it [m]: each step changes the velocity by at most ``R = r dt`` (``r`` the
    plan's acceleration disc), and ``p+ = p + alpha v + beta v+`` with ``alpha + beta = dt``,
    so ``p_{T+t} = p_T + t dt v_T + sum_s delta_s ((t - s) dt + beta)`` and the offset's
    radius is ``R (dt t (t - 1) / 2 + beta t)``."""
    B = vehicle.B(0)
    beta = float(B[0, 0] / B[3, 0])
    r = min(disc_radius(m, 1.0) for m in vehicle.modes) * vehicle.dt
    return r * (vehicle.dt * steps * (steps - 1) / 2.0 + beta * steps)


def reach_steps(f: Formulation, theta: pulp.LpVariable, aimed: Expr, suffix: str = "") -> None:
    """``theta >= t dt`` when ``aimed`` (``p_T`` lies in a cell that sees the goal) for the
    fewest steps ``t`` after which the goal disc can meet the reachable set of the
    plan's own LTI steps from ``x_T``: the disc of :func:`reach_radius` around
    ``p_T + t dt v_T`` (circumscribed N-gon rows, so the count never exceeds the disc's). It
    ignores the speed cap and the maneuvers; what it knows is that a vehicle flying fast past
    the goal, or away from it, needs steps to brake and turn, which the route's length at top
    speed does not see (the [yardstick] issue's lee streets). Aimed at a route corner instead,
    the same rows cost the hard set's slaloms, chicane and zig-zag 2-8 s (a corner is a point to
    pass near, not to reach), so corners keep the route's time alone."""
    veh, T = f.vehicle, f.horizon
    goal = np.asarray(f.world.goal, dtype=float)[:2]
    rho = f.world.goal_radius
    z = [f.binary(f"ctg_reach_t{t}{suffix}") for t in range(REACH_STEPS + 2)]
    f.add(pulp.lpSum(z) == aimed, f"ctg_reach_one{suffix}")
    normals = polygon_normals(REACH_SIDES)
    for t in range(REACH_STEPS + 1):
        radius = rho + reach_radius(veh, t)
        for n, (sx, cy) in enumerate(normals):
            sx, cy = float(sx), float(cy)
            row = lin([(-sx, f.p[T][0]), (-cy, f.p[T][1]),
                       (-sx * t * veh.dt, f.v[T][0]), (-cy * t * veh.dt, f.v[T][1])],
                      sx * goal[0] + cy * goal[1] - radius)
            f.add_relaxed(row, 1 - z[t], f"ctg_reach_t{t}_n{n}{suffix}")
    f.add(theta >= pulp.lpSum(t * veh.dt * zt for t, zt in enumerate(z)), f"ctg_reach_time{suffix}")
