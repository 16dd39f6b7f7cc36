"""Planning strategies (paper section III.D): receding horizon (eq. 39-40), fixed horizon
(eq. 15) and exact shortest arrival time (eq. 16). Each returns a :class:`Plan`."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pulp

from ltima.experts.cost_to_go import cost_to_go
from ltima.experts.milp import (
    ENTRY_MARGIN,
    MAX_HORIZON,
    OBSTACLE_ROWS,
    Fixed,
    Formulation,
    Infeasible,
    build_core,
    expr_value,
    is_constant,
    lin,
)
from ltima.experts.solvers import SolveResult, require_backend, solve
from ltima.experts.terminal import SPEED_WEIGHT, cost_to_go_objective, safe_stop
from ltima_gym.vehicle import Vehicle
from ltima_gym.world import World

__all__ = ["PlannerConfig", "Plan", "receding_horizon_plan", "solve_receding_horizon",
           "receding_horizon_model", "solve_formulation", "fixed_horizon_plan",
           "shortest_time_plan", "arrival_rows", "shifted_rows", "spend", "TERMINALS",
           "ARRIVAL_INSET", "NODE_LIMIT", "LAZY_ROUNDS", "arrival_steps"]

TERMINALS = ("cost_to_go", "route", "eq39", "time_to_go")
ROUTE_TERMINALS = ("cost_to_go", "route")
"""Terminals that price the time beyond the horizon; with them the arrival switch is one model:
arrive within the horizon (eq. 16's binaries) or pay the terminal (:func:`receding_horizon_plan`)."""
NODE_LIMIT = 200
"""The default work budget of one decision [branch-and-bound nodes]; sized in
``benchmarks/budget.py``."""
LAZY_ROUNDS = 20
"""The default cap on one decision's lazy-row solves."""
ARRIVAL_INSET = 1e-4
"""The MILP's arrival region lies this far inside the environment's goal disc [m], so that a
plan the solver places on its edge still arrives when flown."""


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of the MILP planner (defaults: the paper's section V.A)."""

    horizon: int = 5
    """Decision steps T."""
    n_sides: int = 16
    """Sides N of the polygons approximating circles."""
    q: float = 1.0
    """Weight of the velocity term of eq. (39), per m/s of velocity toward the goal."""
    r: float = 1.0
    """Weight of the terminal 1-norm distance of eq. (39) [1/m]."""
    terminal: str = "cost_to_go"
    """``"cost_to_go"`` (default): elapsed time plus the time to go from the horizon's end, the
    larger of the shortest path around the obstacles at top speed and the steps the plan's own
    accelerations need to reach the goal from ``x_T`` (:mod:`ltima.experts.terminal`);
    ``"route"``: the shortest path alone (the default before 0.3); ``"eq39"``: the paper's
    heuristic cost; ``"time_to_go"``: elapsed time plus section VI's straight-line time-to-go."""
    entry_margin: float = ENTRY_MARGIN
    """Share of eq. (34b)/(35)'s bands a maneuver planned at step ``i >= 2`` keeps to spare in
    the receding-horizon model (:data:`ltima.experts.milp.ENTRY_MARGIN`); eq. (15)/(16) keep
    none, nor does the paper's formulation (:data:`ltima.experts.paper.PAPER_CONFIG`)."""
    speed_weight: float = SPEED_WEIGHT
    """Weight of the ``cost_to_go`` terminal's speed term
    (:func:`ltima.experts.terminal.speed_term`: the time still needed to reach top speed along
    the route, from the horizon's end); 0 turns it off."""
    safe_terminal: bool = True
    """Every receding-horizon plan ends in a state from which braking stays in free space
    (:func:`ltima.experts.terminal.safe_stop`; planar vehicles)."""
    normalize_direction: bool = True
    """Use the unit vector toward the goal in eq. (39); the paper's raw ``p_f - p_0`` makes the
    velocity term outweigh the position term by the distance to the goal."""
    backend: str = "highs"
    """One of :data:`ltima.experts.solvers.BACKENDS`: ``"highs"`` (default, the fastest in
    ``benchmarks/solvers.py``), ``"cbc"``, ``"cbc-current"`` or ``"scip"``."""
    time_limit: float = 1.0
    """Wall-clock backstop of one decision [s], model building included (the paper's real-time
    budget). The work budget below is what ends a solve, so that a decision is the same on any
    machine and under any load; a decision the clock cuts short says so (``Plan.backstop``)."""
    node_limit: int | None = NODE_LIMIT
    """Branch-and-bound nodes one decision may spend over all its solves (HiGHS
    ``mip_max_nodes``, CBC ``maxNodes``, SCIP ``limits/nodes``): the deterministic work budget.
    None: the clock only."""
    lazy_rounds: int = LAZY_ROUNDS
    """Most solves of the lazy-row loop in one decision."""
    mip_gap: float = 1e-4
    """Relative MIP gap at which a solve stops."""
    prune: bool = True
    """Drop modes and maneuvers that cannot apply within the horizon (section VI)."""
    warm_start: bool = True
    """Start each receding-horizon solve from the previous plan's binaries shifted by one step
    (HiGHS ``setSolution``, CBC initial values), so that branch and bound starts with an
    incumbent. The same arrivals on all 257 held-out cases and the hard set, the median
    decision as cold, the tail shorter (held-out decision p99 -21 to -25 %, the slowest halved;
    ``benchmarks/warm_start.py``, ``benchmarks/hard_set.py``'s ``cost_to_go-cold``). A
    decision from a state without a previous plan (a fresh expert, a labelled state) is cold."""
    acceleration_model: str = "disc"
    """Acceleration rows beyond the first step: ``"disc"`` or the paper's ``"v0"`` (see
    :func:`ltima.experts.milp.eq31_32_acceleration`)."""
    arrival_switch: bool = True
    """Once the goal may be reached within the horizon, solve eq. (16) over the horizon (the
    paper's "arrival constraints as soon as the waypoint is reachable") and fall back to the
    receding-horizon cost when that fails."""
    obstacle_rows: str = "lazy"
    """Obstacle rows (:mod:`ltima.experts.milp`): ``"all"`` (every box in reach at every step),
    ``"reachable"`` (only the steps that can reach each box) or ``"lazy"`` (iterative
    constraint generation: solve, add the violated obstacle-steps, re-solve; exact)."""

    def __post_init__(self) -> None:
        for name, top in (("speed_weight", math.inf), ("entry_margin", 1.0)):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)
                    and 0 <= value < top):
                raise ValueError(f"{name} must be a finite number in [0, {top:g}), got "
                                 f"{value!r}")
        if not (isinstance(self.horizon, int) and 1 <= self.horizon <= MAX_HORIZON):
            raise ValueError(f"horizon must be an integer in [1, {MAX_HORIZON}] steps, got "
                             f"{self.horizon!r}")
        if not (isinstance(self.n_sides, int) and self.n_sides >= 4):
            raise ValueError(f"n_sides must be an integer >= 4, got {self.n_sides!r}")
        require_backend(self.backend)  # one of BACKENDS, and installed here
        if self.terminal not in TERMINALS:
            raise ValueError(f"terminal must be one of {TERMINALS}, got {self.terminal!r}")
        for name in ("q", "r"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"{name} must be a finite weight >= 0")
        if not (math.isfinite(self.time_limit) and self.time_limit > 0):
            raise ValueError(f"time_limit must be a finite number > 0 [s], got {self.time_limit}")
        if self.node_limit is not None and not (isinstance(self.node_limit, int)
                                                and self.node_limit >= 2):
            raise ValueError(f"node_limit must be an integer >= 2 or None, got "
                             f"{self.node_limit!r}")
        if not (isinstance(self.lazy_rounds, int) and self.lazy_rounds >= 1):
            raise ValueError(f"lazy_rounds must be an integer >= 1, got {self.lazy_rounds!r}")
        if not (0 <= self.mip_gap < 1):
            raise ValueError(f"mip_gap must be in [0, 1), got {self.mip_gap}")
        if self.acceleration_model not in ("disc", "v0"):
            raise ValueError(f'acceleration_model must be "disc" or "v0", got '
                             f'{self.acceleration_model!r}')
        if self.obstacle_rows not in OBSTACLE_ROWS:
            raise ValueError(f"obstacle_rows must be one of {OBSTACLE_ROWS}, got "
                             f"{self.obstacle_rows!r}")


@dataclass
class Plan:
    """Outcome of one MILP solve: status, cost, timing and the planned trajectory."""

    strategy: str
    status: str
    """``optimal``, ``feasible`` (incumbent only, e.g. time limit), ``infeasible``,
    ``no_solution`` or ``error`` (see :mod:`ltima.experts.solvers`)."""
    objective: float | None
    gap: float | None
    build_time: float
    solve_time: float
    backend: str
    message: str = ""
    states: np.ndarray | None = None
    """``(T + 1, 6)`` planned states, ``states[0]`` the current one."""
    commands: np.ndarray | None = None
    """``(T, 3)`` planned velocity commands."""
    modes: list[int] = field(default_factory=list)
    maneuvers: list[int | None] = field(default_factory=list)
    durations: np.ndarray | None = None
    """Duration of each planned step [s]."""
    arrival_step: int | None = None
    """Step index at which eq. (16) places the arrival."""
    binaries: dict[str, float] = field(default_factory=dict, repr=False)
    iterations: int = 1
    """Solves it took (more than one under lazy obstacle rows)."""
    n_binaries: int = 0
    n_rows: int = 0
    """Size of the (last) model solved."""
    constrained: frozenset = frozenset()
    """``(family, k, i)``: the obstacle-steps whose rows the model held."""
    incumbent_time: float | None = None
    """Eq. (16) with an incumbent: the arrival time of the incumbent's maneuver sequence."""
    bound: float | None = None
    """A proven lower bound on the full model's optimal objective (the solver's dual bound;
    under lazy rows the best over the iterations, each a relaxation of the full model), also
    where no plan was found; None where the solver reports none."""
    nodes: int = 0
    """Branch-and-bound nodes spent (the work budget's unit)."""
    backstop: bool = False
    """The wall-clock backstop ended a solve of this plan (the work budget did not)."""

    @property
    def ok(self) -> bool:
        return self.status in ("optimal", "feasible") and self.states is not None

    @property
    def arrival_time(self) -> float | None:
        if self.arrival_step is None or self.durations is None:
            return None
        return float(self.durations[: self.arrival_step].sum())

    def action(self, step: int = 0, planar: bool = True) -> dict:
        """The environment action of planned step ``step``."""
        if not self.ok:
            raise ValueError(f"plan has no solution (status {self.status})")
        assert self.commands is not None  # (a plan that is ok has its commands)
        man = self.maneuvers[step]
        cmd = self.commands[step][: 2 if planar else 3].astype(np.float32)
        return {"maneuver": 0 if man is None else man + 1, "velocity": cmd}


def _formulate(vehicle: Vehicle, world: World, state: np.ndarray, previous_velocity: np.ndarray,
               horizon: int, config: PlannerConfig, name: str, arrival: float | None = None,
               fixed: Fixed | None = None, region: tuple[float, float, float, float] | None = None,
               entry_margin: float = 0.0) -> tuple[Formulation, dict[int, pulp.LpVariable]]:
    """The core model; with ``arrival`` (a radius [m]), eq. (16)'s arrival binaries too, made
    before the obstacle rows so that those after the arrival are relaxed
    (:func:`arrival_binaries`); with ``region``, the parametric model of that region
    (:attr:`~ltima.experts.milp.Formulation.parametric`)."""
    f = Formulation(vehicle, world, state, previous_velocity, horizon, config.n_sides,
                    config.prune and region is None, name, config.acceleration_model,
                    config.obstacle_rows, parametric=region is not None, region=region,
                    fixed=fixed, entry_margin=entry_margin)
    r = {} if arrival is None else arrival_binaries(f, arrival)
    return build_core(f), r


def arrival_binaries(f: Formulation, radius: float) -> dict[int, pulp.LpVariable]:
    """Eq. (16)'s ``r_i`` (1: the plan arrives at ``p_i``), for the steps whose distance from
    the goal ``i`` move reaches can cover, with :func:`arrival_rows` relaxed by ``1 - r_i`` and at
    most one arrival. ``f.arrived`` then frees the steps after the arrival of the obstacle rows
    (the episode ends on arrival, so rows there could only forbid a plan that arrives), and
    no maneuver is flown after it (it would only add time). Call before the constraint families."""
    r = {}
    for i in _steps_that_may_arrive(f, radius):
        r[i] = f.binary(f"r_{i}")
        arrival_rows(f, i, 1 - r[i], radius, "eq16_arrive")
    if r:
        f.add(pulp.lpSum(r.values()) <= 1, "eq16_one_arrival")
    for i in range(1, f.horizon):
        arrived = [ri for k, ri in r.items() if k <= i]
        if arrived:
            f.arrived[i] = pulp.lpSum(arrived)
            live = [d for d in f.d[i] if not is_constant(d)]
            if live:
                f.add(pulp.lpSum(live) + f.arrived[i] <= 1, f"eq16_no_maneuver_after_i{i}")
    return r


def solve_formulation(
    f: Formulation, strategy: str, config: PlannerConfig, t_start: float,
    warm: Mapping[str, float] | None = None, time_limit: float | None = None,
    rows: Iterable[tuple[str, int, int]] = (), *, node_limit: int | None,
) -> Plan:
    """Solve ``f``; under lazy obstacle rows, start from the obstacle-steps ``rows``, add those
    the solution violates and re-solve until it violates none (its optimum is then that of the
    model with every reachable obstacle-step: the rows left out hold at the relaxation's
    optimum).

    The budget is work: at most ``node_limit`` branch-and-bound nodes over all the solves
    (None: no limit) and ``config.lazy_rounds`` solves, so
    that the same model ends at the same point on any machine. The wall clock
    (``time_limit``, from ``t_start``: model building counts) is a backstop; a solve it ends
    sets ``plan.backstop``."""
    if f.obstacle_rows == "lazy":
        f.seed(rows)
    build_time = time.perf_counter() - t_start
    limit = time_limit or config.time_limit
    nodes_left = node_limit
    solve_time, added, iterations, nodes = 0.0, 0.0, 0, 0
    bound: float | None = None
    backstop = False
    while True:
        iterations += 1
        result: SolveResult = solve(f.prob, config.backend,
                                    max(limit - (time.perf_counter() - t_start), 1e-3),
                                    config.mip_gap, warm, node_limit=nodes_left)
        solve_time += result.wall_time
        nodes += result.nodes
        backstop |= result.stopped_by == "time"
        if nodes_left is not None:
            nodes_left = max(nodes_left - max(result.nodes, 1), 0)
        if result.bound is not None:  # the rows only grow: every model relaxes the full one
            bound = result.bound if bound is None else max(bound, result.bound)
        if not result.has_solution or f.obstacle_rows != "lazy":
            break
        t0 = time.perf_counter()
        missing = f.violations()
        for key in missing:
            f.constrain(*key)
        added += time.perf_counter() - t0
        if not missing:
            break
        spent = ("the node budget" if nodes_left == 0 else
                 f"{iterations} lazy rounds" if iterations >= config.lazy_rounds else
                 "the time backstop" if time.perf_counter() - t_start >= limit else None)
        if spent is not None:
            backstop |= spent == "the time backstop"
            result = SolveResult("no_solution", None, None, result.wall_time, result.backend,
                                 f"{spent} spent after {iterations} lazy iterations with "
                                 f"{len(missing)} obstacle-steps still violated",
                                 stopped_by="time" if backstop else "nodes")
            break
    binaries = [v for v in f.prob.variables() if v.cat == pulp.LpInteger]
    plan = Plan(strategy, result.status, result.objective, result.gap, build_time + added,
                solve_time, result.backend, result.message, iterations=iterations,
                n_binaries=len(binaries),
                n_rows=len(f.prob.constraints()), constrained=frozenset(f.constrained),
                bound=bound, nodes=nodes, backstop=backstop)
    if result.has_solution:
        vals = f.values()
        plan.states, plan.commands = vals["states"], vals["commands"]
        plan.modes, plan.maneuvers = vals["modes"], vals["maneuvers"]
        veh = f.vehicle
        plan.durations = np.array([veh.dt if m is None else veh.maneuvers[m].duration
                                   for m in plan.maneuvers])
        plan.binaries = {v.name: float(round(v.varValue)) for v in binaries
                         if v.varValue is not None}
    return plan


def _failed(strategy: str, config: PlannerConfig, t0: float, message: str) -> Plan:
    return Plan(strategy, "infeasible", None, None, time.perf_counter() - t0, 0.0,
                config.backend, message)


def _direction(f: Formulation, normalize: bool) -> np.ndarray:
    g = np.asarray(f.world.goal)[list(f.axes)] - f.x_init[list(f.axes)]
    norm = float(np.linalg.norm(g))
    return g / norm if normalize and norm > 0 else g


def _l1_distance(f: Formulation, i: int) -> pulp.LpAffineExpression:
    """``|p_i - p_f|_1`` through one auxiliary variable per axis."""
    goal = f.world.goal
    terms = []
    for a in f.axes:
        w = f.var(f"w_{i}_{'xyz'[a]}", 0)
        f.add(w >= f.p[i][a] - goal[a], f"eq39_abs_up_{'xyz'[a]}")
        f.add(w >= goal[a] - f.p[i][a], f"eq39_abs_lo_{'xyz'[a]}")
        terms.append(w)
    return pulp.lpSum(terms)


def eq39_objective(f: Formulation, config: PlannerConfig) -> None:
    """Eq. (39): ``sum_i -q v_i . (p_f - p_0) + r |p_T - p_f|_1``."""
    g = _direction(f, config.normalize_direction)
    velocity = pulp.lpSum(-config.q * float(g[k]) * f.v[i][a]
                          for i in range(f.horizon + 1) for k, a in enumerate(f.axes))
    f.prob += velocity + config.r * _l1_distance(f, f.horizon)


def elapsed_time(f: Formulation) -> pulp.LpAffineExpression:
    """Duration of the horizon [s]: ``T dt + sum_im d_im (dT_m - dt)``."""
    veh = f.vehicle
    extra = pulp.lpSum((veh.maneuvers[m].duration - veh.dt) * f.d[i][m]
                       for i in range(f.horizon) for m in range(veh.n_maneuvers)
                       if not is_constant(f.d[i][m]))
    return f.horizon * veh.dt + extra


def time_to_go_objective(f: Formulation, config: PlannerConfig) -> None:
    """Section VI's alternative: elapsed time plus a piecewise-linear time-to-go from ``x_T``.

    ``ttg = delta / v_max + (v_max - v_T . e) / (2 a)``, ``delta >= (p_T - p_f) . n`` for all N
    normals (the polygonal distance to the goal), ``e`` the unit direction to the goal and
    ``a`` the largest forward acceleration: the time to cover the distance at top speed plus
    the time to turn the velocity toward the goal.
    """
    veh = f.vehicle
    g = _direction(f, True)
    goal = f.world.goal
    delta = f.var("delta_goal", 0)
    for n, (sx, cy) in enumerate(f.normals):
        f.add(delta >= float(sx) * (f.p[f.horizon][0] - goal[0])
              + float(cy) * (f.p[f.horizon][1] - goal[1]), f"ttg_distance_n{n}")
    a_fwd = max(m.a_fwd_max for m in veh.modes)
    align = pulp.lpSum(float(g[k]) * f.v[f.horizon][a] for k, a in enumerate(f.axes[:2]))
    f.prob += elapsed_time(f) + delta * (1.0 / veh.v_max) + (veh.v_max - align) * (
        0.5 / a_fwd)


SMOOTHING = 1e-4
"""Weight of the smoothness tie-break [objective units per m/s of velocity change]."""


def smoothing_tie_break(f: Formulation) -> None:
    """Add ``SMOOTHING * sum_i |v_{i+1} - v_i|_1`` over the LTI steps to the objective.

    Time-optimal plans are far from unique: the lateral velocities of a plan that arrives at
    the same step can zig-zag freely, and which vertex the solver returns changes with the
    formulation. The expert's commands are the learners' labels, so among (nearly) equal plans
    the one that changes velocity least is taken. Maneuver steps are exempt (their velocity
    change is the maneuver's), so the tie-break never weighs against a maneuver. Its weight is
    1e-3 s for 10 m/s of velocity change: it can trade only milliseconds of the continuous
    cost-to-go, never a step of the arrival (whole seconds).
    """
    terms = []
    bound = 2 * f.vehicle.v_max  # |v_{i+1} - v_i|
    for i in range(f.horizon):
        off = f.sum_d(i)
        for a in f.axes:
            dv = f.v[i + 1][a] - f.v[i][a]
            if is_constant(dv):
                continue
            w = f.var(f"smooth_{i}_{'xyz'[a]}", 0, bound)
            f.add_relaxed(dv - w, off, f"smooth_up_i{i}_{'xyz'[a]}", bound)
            f.add_relaxed(-dv - w, off, f"smooth_lo_i{i}_{'xyz'[a]}", bound)
            terms.append(w)
    if terms:
        f.prob.setObjective(f.prob.objective + SMOOTHING * pulp.lpSum(terms))


def receding_horizon_plan(
    vehicle: Vehicle, world: World, state: np.ndarray, previous_velocity: np.ndarray,
    config: PlannerConfig = PlannerConfig(), warm: Mapping[str, float] | None = None,
    rows: Iterable[tuple[str, int, int]] = (),
) -> Plan:
    return solve_receding_horizon(vehicle, world, state, previous_velocity, config, warm,
                                  rows)[0]


def solve_receding_horizon(
    vehicle: Vehicle, world: World, state: np.ndarray, previous_velocity: np.ndarray,
    config: PlannerConfig = PlannerConfig(), warm: Mapping[str, float] | None = None,
    rows: Iterable[tuple[str, int, int]] = (),
) -> tuple[Plan, Formulation | None]:
    """One receding-horizon iteration: eq. (40) (or the time-to-go terminal) from ``state``.

    With ``config.arrival_switch``, once the goal lies within the horizon's reach: under a
    route terminal (:data:`ROUTE_TERMINALS`) one model holds both ways to finish, arriving at
    step ``i`` (eq. 16's ``r_i``, cost ``i dt``) or flying the whole horizon and paying the
    terminal, which is dropped when the plan arrives (so is the safe terminal: the episode ends
    there); otherwise the iteration solves eq. (16) over the horizon alone, and keeps eq. (40)
    if that finds no plan. Eq. (16) alone cannot see past the horizon: it flies a plan that
    arrives late within it (a hammerhead at the last step) over one that arrives sooner just
    beyond it, and renews that choice at every step (the [yardstick] issue's lee streets).
    ``rows``: obstacle-steps to start lazy constraint generation from (:func:`shifted_rows`).
    Returns the plan and the solved model (None where eq. 16's separate switch planned, or
    no model could be built), whose variables hold the solution
    (:mod:`ltima.experts.binaries` reads its strategy).
    """
    t0 = time.perf_counter()
    near = config.arrival_switch and _goal_within_reach(vehicle, world, state, config)
    unified = config.terminal in ROUTE_TERMINALS
    if near and not unified:
        plan = shortest_time_plan(vehicle, world, state, previous_velocity, config.horizon,
                                  config, time_limit=config.time_limit, rows=rows,
                                  node_limit=config.node_limit)
        if plan.ok:
            return plan, None
        config = spend(config, plan)  # eq. (40) gets what is left of the decision's budget
    try:
        f, r = receding_horizon_model(vehicle, world, state, previous_velocity, config,
                                      arrival=near and unified)
    except Infeasible as err:
        return _failed("receding_horizon", config, t0, f"row {err} cannot hold"), None
    plan = solve_formulation(f, "receding_horizon", config, t0, warm, rows=rows,
                              node_limit=config.node_limit)
    if plan.ok and r:
        plan.arrival_step = next((i for i, ri in r.items() if (ri.varValue or 0) > 0.5), None)
    return plan, f


def receding_horizon_model(vehicle: Vehicle, world: World, state: np.ndarray,
                           previous_velocity: np.ndarray, config: PlannerConfig,
                           arrival: bool | None = None, fixed: Fixed | None = None,
                           region: tuple[float, float, float, float] | None = None
                           ) -> tuple[Formulation, dict[int, pulp.LpVariable]]:
    """The model :func:`receding_horizon_plan` solves (unsolved), and eq. (16)'s arrival
    binaries where ``arrival`` (the goal within the horizon's reach under a route terminal;
    None: decided as :func:`receding_horizon_plan` decides it);
    with ``fixed``, a strategy's every binary built in as a constant: the LP it leaves
    (:attr:`~ltima.experts.milp.Formulation.fixed`); with ``region``, the model of every state
    in that region (:mod:`ltima.experts.parametric`: eq. 16's arrival binaries at every step,
    which the state's strategy sets). Raises :class:`~ltima.experts.rows.Infeasible` where a
    row on known values cannot hold."""
    if region is not None:
        arrival = config.terminal in ROUTE_TERMINALS and config.arrival_switch
    if arrival is None:
        arrival = (config.terminal in ROUTE_TERMINALS and config.arrival_switch
                   and _goal_within_reach(vehicle, world, state, config))
    f, r = _formulate(vehicle, world, state, previous_velocity, config.horizon, config,
                      "receding_horizon", arrival=_arrival_radius(world, None) if arrival else None,
                      fixed=fixed, region=region, entry_margin=config.entry_margin)
    arrived = pulp.lpSum(r.values()) if r else 0.0
    if config.safe_terminal and vehicle.planar:
        safe_stop(f, arrived)
    if config.terminal == "eq39":
        eq39_objective(f, config)
    elif config.terminal == "time_to_go":
        time_to_go_objective(f, config)
    else:
        early = pulp.lpSum((config.horizon - i) * vehicle.dt * ri for i, ri in r.items())
        dynamic = config.terminal == "cost_to_go"
        cost_to_go_objective(f, elapsed_time(f) - early, arrived, dynamic=dynamic,
                             speed_weight=config.speed_weight if dynamic else 0.0)
    smoothing_tie_break(f)
    return f, r


def spend(config: PlannerConfig, plan: Plan) -> PlannerConfig:
    """``config`` with the budget ``plan`` used taken off: its nodes and its seconds."""
    nodes = None if config.node_limit is None else max(config.node_limit - plan.nodes, 2)
    seconds = max(config.time_limit - plan.build_time - plan.solve_time, 1e-3)
    return dataclasses.replace(config, node_limit=nodes, time_limit=seconds)


def arrival_steps(f: Formulation, world: World, config: PlannerConfig) -> list[int]:
    """The steps ``i`` at which the receding-horizon model from ``f``'s state (``f`` built or
    not) holds eq. (16)'s arrival binary ``r_i`` (none where it holds no arrival): what a
    strategy's arrival step may be."""
    if not (config.terminal in ROUTE_TERMINALS and config.arrival_switch
            and _goal_within_reach(f.vehicle, world, f.x_init, config)):
        return []
    return _steps_that_may_arrive(f, _arrival_radius(world, None))


def _steps_that_may_arrive(f: Formulation, radius: float) -> list[int]:
    """Steps ``i`` whose ``i`` move reaches from ``p_0`` can cover the distance to within
    ``radius`` of the goal."""
    if f.parametric:  # (no known p_0: every step)
        return list(range(1, f.horizon + 1))
    reach = f.move_reach if f.vehicle.planar else f.step_reach
    gap = np.asarray(f.world.goal)[list(f.axes)] - f.x_init[list(f.axes)]
    dist0 = float(np.linalg.norm(gap))
    return [i for i in range(1, f.horizon + 1) if dist0 - i * reach <= radius]


def _goal_within_reach(vehicle: Vehicle, world: World, state: np.ndarray,
                       config: PlannerConfig) -> bool:
    """Whether LTI flight could reach the goal within the horizon: accelerating toward it at
    the largest acceleration from the current velocity component, capped at ``v_max``, over
    the shortest path around the obstacles."""
    axes = [0, 1] if vehicle.planar else [0, 1, 2]
    gap = np.asarray(world.goal)[axes] - np.asarray(state)[axes]
    dist = float(np.linalg.norm(gap))
    if dist > world.goal_radius and world.obstacles:
        dist = max(dist, cost_to_go(world).value(np.asarray(state)))
    if dist <= world.goal_radius:
        return True
    toward = float(np.asarray(state)[[3 + a for a in axes]] @ gap) / dist
    a_max = max(m.a_max for m in vehicle.modes) * vehicle.dt
    reach, v = 0.0, toward
    for _ in range(config.horizon):
        v = min(v + a_max, vehicle.v_max)
        reach += max(v, 0.0) * vehicle.dt
    return dist - world.goal_radius <= reach


def _arrival_radius(world: World, epsilon: float | None) -> float:
    radius = world.goal_radius - ARRIVAL_INSET if epsilon is None else epsilon
    if not (math.isfinite(radius) and 0 < radius <= world.goal_radius):
        raise ValueError(f"arrival radius epsilon must be in (0, goal_radius = "
                         f"{world.goal_radius}] m, got {epsilon}")
    return radius


def arrival_rows(f: Formulation, i: int, off, radius: float, name: str) -> None:
    """``p_i`` inside the ball of ``radius`` around the goal when ``off = 0``: the N-gon
    inscribed in the planar circle (and, in 3-D, the inscribed cylinder ``|dz| <= radius /
    sqrt 2`` under the N-gon of radius ``radius / sqrt 2``), so every point it admits arrives."""
    goal = f.world.goal
    rho = radius if f.vehicle.planar else radius / math.sqrt(2.0)
    for n, (sx, cy) in enumerate(f.normals):
        row = lin([(float(sx), f.p[i][0]), (float(cy), f.p[i][1])],
                  -float(sx) * goal[0] - float(cy) * goal[1] - rho * f.shrink)
        f.add_relaxed(row, off, f"{name}_i{i}_n{n}")
    if not f.vehicle.planar:
        f.add_relaxed(lin([(1.0, f.p[i][2])], -goal[2] - rho), off, f"{name}_i{i}_z_up")
        f.add_relaxed(lin([(-1.0, f.p[i][2])], goal[2] - rho), off, f"{name}_i{i}_z_lo")


def fixed_horizon_plan(
    vehicle: Vehicle, world: World, state: np.ndarray, previous_velocity: np.ndarray,
    horizon: int, config: PlannerConfig = PlannerConfig(), epsilon: float | None = None,
    time_limit: float | None = None,
) -> Plan:
    """Eq. (15): arrive within ``epsilon`` (default: the goal radius less
    :data:`ARRIVAL_INSET`) of the goal at step ``T`` (:func:`arrival_rows`); minimise the
    horizon's duration (maneuvers cost ``dT_m - dt`` more than an LTI step)."""
    t0 = time.perf_counter()
    try:
        f, _ = _formulate(vehicle, world, state, previous_velocity, horizon, config,
                          "fixed_horizon")
        arrival_rows(f, horizon, 0.0, _arrival_radius(world, epsilon), "eq15_arrive")
    except Infeasible as err:
        return _failed("fixed_horizon", config, t0, f"row {err} cannot hold")
    f.prob += elapsed_time(f)
    smoothing_tie_break(f)
    plan = solve_formulation(f, "fixed_horizon", config, t0, time_limit=time_limit,
                              node_limit=config.node_limit)
    if plan.ok:
        plan.arrival_step = horizon
    return plan


def shortest_time_plan(
    vehicle: Vehicle, world: World, state: np.ndarray, previous_velocity: np.ndarray,
    horizon: int, config: PlannerConfig = PlannerConfig(), epsilon: float | None = None,
    time_limit: float | None = 600.0, rows: Iterable[tuple[str, int, int]] = (),
    incumbent: Sequence[int | None] | None = None, node_limit: int | None = None,
) -> Plan:
    """Eq. (16): the exact shortest arrival time within ``T`` steps.

    ``r_i`` selects the arrival step; ``J = sum_i r_i i dt + sum_im d_im (dT_m - dt)``. Steps
    that cannot reach the goal (distance beyond ``i`` step reaches) get ``r_i = 0`` up front.

    ``incumbent``: a maneuver sequence known to arrive (per step a maneuver index or None for an
    LTI step, e.g. a receding-horizon flight's; LTI steps after it). The model with those
    choices fixed is solved first (a small MILP: faces and modes are left); its solution starts
    the full solve, and its obstacle-steps seed the lazy rows. ``plan.incumbent_time`` is its
    arrival time; the full solve never returns worse. ``plan.bound`` is the full solve's
    proven lower bound, also where it found no plan.

    Limits: ``time_limit`` [s] on the wall clock, ``node_limit`` branch-and-bound nodes (None:
    none); the incumbent's solve takes at most half of each.
    """
    t0 = time.perf_counter()
    try:
        f, r = _formulate(vehicle, world, state, previous_velocity, horizon, config,
                          "shortest_time", arrival=_arrival_radius(world, epsilon))
        if not r:
            raise Infeasible("eq16_no_step_can_arrive")
        f.add(pulp.lpSum(r.values()) == 1, "eq16_arrive_once")
    except Infeasible as err:
        return _failed("shortest_time", config, t0, f"row {err} cannot hold")
    veh = vehicle
    f.prob += (pulp.lpSum(i * veh.dt * ri for i, ri in r.items())
               + elapsed_time(f) - horizon * veh.dt)
    smoothing_tie_break(f)
    limit = time_limit or config.time_limit

    def arrival_step() -> int:
        return next(i for i, ri in r.items() if (ri.varValue or 0) > 0.5)

    built = time.perf_counter() - t0  # the model; the incumbent's solve is not building
    start = None if incumbent is None else _incumbent_plan(f, incumbent, config, limit, rows,
                                                           node_limit)
    if start is not None and start.ok:
        start.arrival_step = arrival_step()
        rows = set(rows) | set(start.constrained)
    spent = 0.0 if start is None else start.solve_time + start.build_time
    nodes = node_limit if node_limit is None or start is None else max(
        node_limit - start.nodes, 1)
    warm = start.binaries if start is not None and start.ok else None
    plan = solve_formulation(f, "shortest_time", config, time.perf_counter() - built, warm=warm,
                              time_limit=max(limit - spent, 1e-3), rows=rows, node_limit=nodes)
    if start is not None:
        plan.nodes += start.nodes
        plan.backstop |= start.backstop
    if plan.ok:
        plan.arrival_step = arrival_step()
    if start is None:
        return plan
    plan.build_time += start.build_time
    plan.solve_time += start.solve_time
    if not start.ok:  # the fixed sequence gave no plan: say so
        plan.message = (f"{plan.message} (the incumbent's fixed-sequence solve: {start.status}, "
                        f"{start.message})")
        return plan
    plan.incumbent_time = start.arrival_time
    if (plan.ok and plan.objective is not None and start.objective is not None
            and plan.objective <= start.objective + 1e-9):
        return plan
    # never worse than the incumbent; the bound is the full model's (the fixed one's is none)
    start.status = "feasible"
    start.message = f"the full solve gave {plan.status} ({plan.message}); the incumbent's plan"
    start.incumbent_time = start.arrival_time
    start.build_time, start.solve_time = plan.build_time, plan.solve_time
    start.bound, start.gap = plan.bound, None
    return start


def _incumbent_plan(f: Formulation, sequence: Sequence[int | None], config: PlannerConfig,
                    limit: float, rows: Iterable[tuple[str, int, int]],
                    node_limit: int | None) -> Plan | None:
    """Solve ``f`` with its maneuver choices fixed to ``sequence`` (LTI after it) through the
    binaries' bounds, which are restored after. None if the sequence does not fit the model."""
    veh, T = f.vehicle, f.horizon
    if len(sequence) > T:
        return None
    fixed: list[tuple[Any, float | None, float | None]] = []
    for i in range(T):
        want = sequence[i] if i < len(sequence) else None
        for m in range(veh.n_maneuvers):
            d, value = f.d[i][m], 1.0 if want == m else 0.0
            if is_constant(d):
                if abs(expr_value(d) - value) > 1e-9:
                    return None  # the sequence asks for a maneuver the model rules out
                continue
            fixed.append((d, d.lowBound, d.upBound))
            d.lowBound = d.upBound = value
    t0 = time.perf_counter()
    try:
        return solve_formulation(f, "shortest_time", config, t0, time_limit=0.5 * limit,
                                  rows=rows,
                                  node_limit=None if node_limit is None else node_limit // 2)
    finally:
        for d, low, up in fixed:
            d.lowBound, d.upBound = low, up


def shifted_rows(constrained: Iterable[tuple[str, int, int]], horizon: int
                 ) -> set[tuple[str, int, int]]:
    """The obstacle-steps of the previous plan, one step earlier (the last step keeps those of
    the step before it, the terminal's stay): where the next lazy solve starts."""
    out = set()
    for family, k, i in constrained:
        if i >= horizon:  # the terminal's segment (safe stop)
            out.add((family, k, i))
            continue
        if i >= 1:
            out.add((family, k, i - 1))
        if i == horizon - 1:
            out.add((family, k, i))
    return out


def shifted_binaries(binaries: Mapping[str, float], horizon: int) -> dict[str, float]:
    """The previous plan's binaries moved one step earlier (``name_i_rest -> name_{i-1}_rest``);
    the last step repeats the one before. Names not indexed by step are dropped."""
    out: dict[str, float] = {}
    for name, value in binaries.items():
        family, _, rest = name.partition("_")
        idx, _, tail = rest.partition("_")
        if not idx.isdigit():
            continue
        i = int(idx)
        if i >= 1:
            out[f"{family}_{i - 1}_{tail}" if tail else f"{family}_{i - 1}"] = value
        if i == horizon - 1:
            out[f"{family}_{i}_{tail}" if tail else f"{family}_{i}"] = value
    return out
