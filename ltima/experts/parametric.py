"""The LP a strategy leaves, built once per world: bounds change between decisions, not models.

:func:`ltima.experts.binaries.solve_key` builds the LP of a key at one state in PuLP (about
6 ms) and solves it (about 2 ms). :class:`WorldLP` builds the receding-horizon MILP once for
every state of a world, as a :attr:`~ltima.experts.milp.Formulation.parametric` model (``p_0``
and ``v_0`` are columns, nothing is pruned by the state), in one ``highspy.Highs``. A state and
a key then change bounds, costs and right-hand sides only:

* the binaries' columns are fixed to the key's values (modes, maneuvers, arrival step,
  sectors, band by name, as :class:`~ltima.experts.binaries.KeyValues` gives them; every
  binary the state's own model holds as a constant, a pruned maneuver say, to that constant),
  ``p_0`` and ``v_0`` to the state;
* step 0's acceleration rows get the state's lens (:class:`ltima.experts.milp.Step0Bounds`),
  the tie-break's costs the state's route direction (:func:`ltima.experts.terminal.tie_break_lead`);
* the terminal comes in blocks, one per cost-to-go region (the cells a state's terminal
  chooses among are those of its region, :func:`ltima.experts.terminal.region_of`): built the
  first time a state of the region asks (:func:`~ltima.experts.terminal.cost_to_go_rows`), the
  state's block on (its ``theta`` in the objective, the key's cell, node and reach count by
  their ranks at the state), the others off (free rows and binaries, no cost);
* obstacle rows come in groups, one per obstacle-step ``(family, box, step)``, added the first
  time a key names one of its faces or a plan breaks it, and switched by their row bounds: on
  with the key's face (for a step the key leaves free, the face the plan lies farthest beyond,
  as ``KeyValues`` chooses it), off for every obstacle-step the key does not need; then the
  lazy loop of :func:`~ltima.experts.strategies.solve_formulation`, on bounds.

So the LP solved is the state's own LP of the key, row for row, and ``plan.ok`` means what it
means for :func:`solve_key`: optimal, and the plan keeps every obstacle-step's rows and every
other row of the state's MILP, the safe terminal included.
"""

from __future__ import annotations

import dataclasses
import re
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pulp

from ltima.experts.binaries import KeyValues, terminal_ranks
from ltima.experts.cost_to_go import cost_to_go
from ltima.experts.milp import Formulation, Step0Bounds
from ltima.experts.rows import Infeasible, expr_value, is_constant
from ltima.experts.solvers import highs_lp, new_lp_solver, row_arrays
from ltima.experts.strategies import Plan, PlannerConfig, arrival_steps, receding_horizon_model
from ltima.experts.terminal import (
    TIE_BREAK,
    cost_to_go_rows,
    region_of,
    speed_direction,
    speed_tangents,
    terminal_choices,
    tie_break_lead,
)

__all__ = ["WorldLP", "MARGIN"]

MARGIN = 400.0
"""How far beyond the goal, the buildings and the first state a world's model holds the
vehicle [m] (its big-M's are valid there; a state beyond falls back to a model of its own)."""

_FACE_BINARY = re.compile(r"f_\d+_\d+_\d+|g_\d+_\d+_\d+_\d+|safe_face_k\d+_f\d+")


@dataclass
class _Rows:
    """Rows and columns a part of the model added (an obstacle-step, a terminal block)."""

    rows: np.ndarray
    binaries: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))


@dataclass
class _Block:
    """One region's terminal: its rows, ``theta``'s column and its one-hot columns."""

    rows: _Rows
    theta: int
    cells: dict[int, int]
    """``id(cell) -> column`` (the region's cells, as :func:`terminal_choices` returns them)."""
    nodes: dict[int, int]
    reach: dict[str, int]
    """``"ctg_reach_t{t}" -> column``."""
    speed: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    """:func:`~ltima.experts.terminal.speed_term`'s rows (their ``v_T`` coefficients are the
    state's: :meth:`WorldLP._speed`)."""


class WorldLP:
    """The receding-horizon MILP of every state of ``world`` near ``state`` (within
    :data:`MARGIN`), solved for one state and one key at a time as the LP the key leaves
    (module docstring)."""

    def __init__(self, vehicle, world, config: PlannerConfig, state: np.ndarray) -> None:
        t0 = time.perf_counter()
        if not vehicle.planar:
            raise ValueError("the world's LP is built for planar vehicles (Vehicle(planar=True)); "
                             "use ltima.experts.binaries.solve_key for a 3-D one")
        self.vehicle, self.world = vehicle, world
        self.config = dataclasses.replace(config, obstacle_rows="lazy")
        self.region = _world_region(world, np.asarray(state, float))
        centre = np.array([(self.region[0] + self.region[2]) / 2,
                           (self.region[1] + self.region[3]) / 2, 0, 0, 0, 0])
        self.f, _ = receding_horizon_model(vehicle, world, centre, np.zeros(3), self.config,
                                           region=self.region)
        f = self.f
        lp, variables, integer, _ = highs_lp(f.prob)
        self.h = new_lp_solver()
        self.h.passModel(lp)
        self.vars = list(variables)
        self.names = [v.name for v in variables]
        self.col = {n: j for j, n in enumerate(self.names)}
        self.binary = np.array([j for j, k in enumerate(integer) if k], dtype=np.int32)
        self.row = {c.name: r for r, c in enumerate(f.prob.constraints())}
        self.row_lower = np.asarray(lp.row_lower_, dtype=float).copy()
        self.row_upper = np.asarray(lp.row_upper_, dtype=float).copy()
        self.groups: dict[tuple[str, int, int], _Rows] = {}
        self.active: set[tuple[str, int, int]] = set()
        self.blocks: dict[tuple[float, float, float, float], _Block] = {}
        self.block: _Block | None = None
        self._step0_rows = np.array([self.row[name] for name, *_ in f.step0_rows],
                                    dtype=np.int32)
        self._step0_bounds = Step0Bounds(vehicle, f.shrink, [(l, kind, f.normals[n])
                                                             for _, l, kind, n in f.step0_rows])
        self._step0_modes = np.array([l for _, l, _, _ in f.step0_rows], dtype=np.intp)
        self.tie = np.array([self.col[f.p[i][a].name] for i in range(1, f.horizon + 1)
                             for a in (0, 1)], dtype=np.int32)
        self.start = np.array([self.col[v.name] for v in (*f.p[0][:2], *f.v[0][:2])],
                              dtype=np.int32)
        self._kind = [self._kind_of(self.names[j]) for j in self.binary]
        self._position = {self.names[j]: n for n, j in enumerate(self.binary)}
        self.build_time = time.perf_counter() - t0

    def holds(self, state: np.ndarray) -> bool:
        """Whether every point a plan from ``state`` can reach lies in the model's region."""
        reach = self.f.horizon * self.f.step_reach + 1.0
        x0, y0, x1, y1 = self.region
        return (x0 + reach <= state[0] <= x1 - reach
                and (y0 + reach <= state[1] <= y1 - reach
                     or self.world.street is not None))

    @staticmethod
    def _kind_of(name: str) -> str:
        for prefix in ("b_", "d_", "r_"):
            if name.startswith(prefix):
                return prefix
        return "literal"

    # -- parts added on demand ---------------------------------------------------------------
    def _transfer(self, before: int) -> _Rows:
        """Copy the PuLP rows after the first ``before`` (and their new columns) to HiGHS."""
        new = self.f.prob.constraints()[before:]
        fresh: list[pulp.LpVariable] = []
        for con in new:
            for v in con:
                if v.name not in self.col:
                    self.col[v.name] = len(self.names)
                    self.names.append(v.name)
                    self.vars.append(v)
                    fresh.append(v)
        if fresh:
            self.h.addVars(len(fresh),
                           np.array([-np.inf if v.lowBound is None else v.lowBound for v in fresh]),
                           np.array([np.inf if v.upBound is None else v.upBound for v in fresh]))
        starts, cols, vals, lower, upper = row_arrays(new, self.col)
        first = self.h.getNumRow()
        self.h.addRows(len(new), lower, upper, len(cols), starts[:-1], cols, vals)
        self.row_lower = np.concatenate([self.row_lower, lower])
        self.row_upper = np.concatenate([self.row_upper, upper])
        binaries = [self.col[v.name] for v in fresh if v.cat == pulp.LpInteger]
        return _Rows(np.arange(first, first + len(new), dtype=np.int32),
                     np.array(binaries, dtype=np.int32))

    def _switch(self, part: _Rows, on: bool) -> None:
        rows = part.rows
        if on:
            self.h.changeRowsBounds(len(rows), rows, self.row_lower[rows], self.row_upper[rows])
            return
        self.h.changeRowsBounds(len(rows), rows, np.full(len(rows), -np.inf),
                                np.full(len(rows), np.inf))
        b = part.binaries
        self.h.changeColsBounds(len(b), b, np.zeros(len(b)), np.ones(len(b)))

    def _fix(self, cols: Sequence[int] | np.ndarray, values: Sequence[float] | np.ndarray) -> None:
        idx = np.asarray(cols, dtype=np.int32)
        v = np.asarray(values, dtype=float)
        self.h.changeColsBounds(len(idx), idx, v, v)

    def _group(self, group: tuple[str, int, int], values: KeyValues) -> None:
        """Obstacle-step ``group`` on, its faces fixed as ``values`` chooses them."""
        if group not in self.groups:
            before = len(self.f.prob.constraints())
            self.f.constrain(*group)
            self.groups[group] = self._transfer(before)
        part = self.groups[group]
        self._switch(part, True)
        self._fix(part.binaries, [float(values(self.f, self.names[j]) or 0)
                                  for j in part.binaries])
        self.active.add(group)

    def _terminal(self, region: tuple[float, float, float, float]) -> _Block:
        """The terminal block of ``region`` (made the first time), on; the one before off."""
        block = self.blocks.get(region)
        if block is None:
            f = self.f
            assert f.terminal_args is not None  # (a parametric model keeps them)
            cells = cost_to_go(self.world).cells(region)
            nodes = sorted({j for c in cells for j in c.candidates})
            before = len(f.prob.constraints())
            suffix = f"_R{len(self.blocks)}"
            arrived, dynamic, weight = f.terminal_args
            theta = cost_to_go_rows(f, arrived, dynamic, (cells, nodes), suffix,
                                    speed_weight=weight)
            names = [c.name for c in f.prob.constraints()[before:]]
            part = self._transfer(before)
            block = _Block(part, self.col[theta.name],
                           {id(c): self.col[f"ctg_cell_k{k}{suffix}"] for k, c in enumerate(cells)},
                           {j: self.col[f"ctg_node_j{j}{suffix}"] for j in nodes},
                           {n[: -len(suffix)]: self.col[n] for n in self.names
                            if n.startswith("ctg_reach_t") and n.endswith(suffix)},
                           np.array([r for r, n in zip(part.rows, names)
                                     if n.startswith("ctg_speed_k")], dtype=np.int32))
            self.blocks[region] = block
        if self.block is not block:
            if self.block is not None:
                self._switch(self.block.rows, False)
                self.h.changeColCost(self.block.theta, 0.0)
            self._switch(block.rows, True)
            self.h.changeColCost(block.theta, 1.0)
            self.block = block
        return block

    # -- one state, one key ------------------------------------------------------------------
    def solve(self, state: np.ndarray, previous_velocity: np.ndarray, key: Sequence[str],
              context: Formulation) -> Plan:
        """The LP ``key`` leaves at ``state`` (``context``: the state's own model, built or
        not, from ``state`` and ``previous_velocity``, which enters through it: the maneuvers
        it lets start now; :meth:`holds` the state): the plan
        :func:`~ltima.experts.binaries.solve_key` returns, from bounds."""
        t0 = time.perf_counter()
        f, state = self.f, np.asarray(state, float)
        try:
            cells, nodes = terminal_choices(context)
        except Infeasible as err:
            return Plan("strategy", "infeasible", None, None, time.perf_counter() - t0, 0.0,
                        "highs", f"row {err} cannot hold")
        values = KeyValues(key)
        f.x_init = state  # (the key's boxes by their ranks at this state)
        f.__dict__.pop("_gaps", None)
        fixed = self._values(values, context)
        self._fix(self.binary, fixed)
        self._fix(self.start, [state[0], state[1], state[3], state[4]])
        mode0 = [expr_value(b) if is_constant(b) else float(fixed[self._position[b.name]])
                 for b in f.b[0]]
        maneuver0 = any(fixed[self._position[d.name]] > 0.5 for d in f.d[0]
                        if not is_constant(d))
        self._step0(state[3:5], mode0, maneuver0)
        lead, norm = tie_break_lead(f, state)
        costs = [-TIE_BREAK * float(lead[a]) if norm > 1e-9 else 0.0
                 for _ in range(f.horizon) for a in (0, 1)]
        self.h.changeColsCost(len(self.tie), self.tie, np.array(costs))
        block = self._terminal(region_of(context))
        self._speed(block, state)
        cell_rank, node_rank = terminal_ranks(context, cells, nodes)
        chosen_cell = next((id(cells[k]) for k, r in cell_rank.items() if r == values.cell), None)
        chosen_node = next((j for j, r in node_rank.items() if r == values.node), None)
        self._fix(list(block.cells.values()), [float(c == chosen_cell) for c in block.cells])
        self._fix(list(block.nodes.values()), [float(j == chosen_node) for j in block.nodes])
        self._fix(list(block.reach.values()), [float(n in values.literal) for n in block.reach])
        wanted = values.rows(f)
        for group in list(self.active - wanted):
            self._switch(self.groups[group], False)
            self.active.discard(group)
        # a face the key leaves free in a step it names is chosen, as solve_key chooses it,
        # on the model before any solve: only the state's values known
        for v in self.vars:
            v.varValue = None
        for v, x in zip((*f.p[0][:2], *f.v[0][:2]), (state[0], state[1], state[3], state[4])):
            v.varValue = float(x)
        for group in wanted:
            self._group(group, values)
        return self._lazy(t0, values)

    def _speed(self, block: _Block, state: np.ndarray) -> None:
        """The speed term's rows at ``state``: its direction's coefficients on ``v_T``, or off
        where :func:`~ltima.experts.terminal.speed_direction` turns the term off."""
        if not len(block.speed):
            return
        e = speed_direction(self.world, state)
        rows = block.speed
        if e is None:
            self.h.changeRowsBounds(len(rows), rows, np.full(len(rows), -np.inf),
                                    np.full(len(rows), np.inf))
            return
        self.h.changeRowsBounds(len(rows), rows, self.row_lower[rows], self.row_upper[rows])
        f = self.f
        cols = [self.col[f.v[f.horizon][a].name] for a in (0, 1)]
        weight = f.terminal_args[2] if f.terminal_args else 0.0
        for r, (_, slope) in zip(rows, speed_tangents(self.vehicle, f.n_sides, weight)):
            for a in (0, 1):
                self.h.changeCoeff(int(r), cols[a], slope * float(e[a]))

    def _values(self, values: KeyValues, context: Formulation) -> np.ndarray:
        """The base model's binaries at this state and key (faces and the terminal aside)."""
        f = self.f
        arrive = set(arrival_steps(context, self.world, self.config))
        out = np.zeros(len(self.binary))
        for n, j in enumerate(self.binary):
            name, kind = self.names[j], self._kind[n]
            if kind in ("b_", "d_"):
                i, x = (int(t) for t in name[2:].split("_"))
                held = (context.b if kind == "b_" else context.d)[i][x]
                out[n] = expr_value(held) if is_constant(held) else float(values(f, name) or 0)
            elif kind == "r_":
                out[n] = float(name in values.literal and int(name[2:]) in arrive)
            else:
                out[n] = float(name in values.literal)
        return out

    def _step0(self, velocity: np.ndarray, modes: list[float], maneuver: bool) -> None:
        rows = self._step0_rows
        if maneuver:  # the LTI copy is zero: the rows hold whatever their bound
            up = np.full(len(rows), np.inf)
        else:
            on = np.asarray(modes, dtype=float)[self._step0_modes] > 0.5
            up = self.row_upper[rows] + np.where(on, self._step0_bounds(velocity), 0.0)
        self.h.changeRowsBounds(len(rows), rows, self.row_lower[rows], up)

    def _lazy(self, t0: float, values: KeyValues) -> Plan:
        """Solve; switch on the obstacle-steps the plan breaks (their faces as ``values``
        chooses them: the one the plan lies farthest beyond) and solve again, as
        :func:`~ltima.experts.strategies.solve_formulation` does with rows."""
        import highspy

        f = self.f
        build = time.perf_counter() - t0
        solve_time, rounds = 0.0, 0
        status = highspy.HighsModelStatus
        while True:
            rounds += 1
            t1 = time.perf_counter()
            self.h.run()
            solve_time += time.perf_counter() - t1
            st = self.h.getModelStatus()
            if st != status.kOptimal:
                what = ("infeasible" if st in (status.kInfeasible,
                                               status.kUnboundedOrInfeasible) else "error")
                return Plan("strategy", what, None, None, build, solve_time, "highs",
                            self.h.modelStatusToString(st), iterations=rounds)
            for v, x in zip(self.vars, self.h.getSolution().col_value):
                v.varValue = x
            t1 = time.perf_counter()
            saved, f.constrained = f.constrained, set(self.active)
            try:
                missing = f.violations()
            finally:
                f.constrained = saved
            for group in missing:
                self._group(group, values)
            build += time.perf_counter() - t1
            if not missing:
                break
            if rounds >= self.config.lazy_rounds:
                return Plan("strategy", "no_solution", None, None, build, solve_time, "highs",
                            f"{rounds} lazy rounds with {len(missing)} obstacle-steps still "
                            f"violated", iterations=rounds)
        objective = float(self.h.getInfo().objective_function_value)
        plan = Plan("strategy", "optimal", objective, 0.0, build, solve_time, "highs",
                    "the world's LP", iterations=rounds, n_rows=self.h.getNumRow(),
                    constrained=frozenset(self.active), bound=objective)
        vals = f.values()
        plan.states, plan.commands = vals["states"], vals["commands"]
        plan.modes, plan.maneuvers = vals["modes"], vals["maneuvers"]
        return plan


def _world_region(world, state: np.ndarray) -> tuple[float, float, float, float]:
    """The positions a world's model holds: :data:`MARGIN` around the goal, the buildings and
    ``state``."""
    geo = world.geometry
    xs = [float(world.goal[0]), float(state[0])]
    ys = [float(world.goal[1]), float(state[1])]
    if geo.n:
        xs += [float(geo.lo[:, 0].min()), float(geo.hi[:, 0].max())]
        ys += [float(geo.lo[:, 1].min()), float(geo.hi[:, 1].max())]
    return min(xs) - MARGIN, min(ys) - MARGIN, max(xs) + MARGIN, max(ys) + MARGIN
