"""The LP a strategy leaves, built once for every state of a region: bounds change, not models.

:func:`ltima.experts.binaries.solve_key` builds the LP of a key at one state in PuLP (about
6 ms) and solves it (about 2 ms). :class:`RegionLP` builds the receding-horizon MILP once for
every state whose cost-to-go region (the 100 m grid around the horizon's reach,
:func:`ltima.experts.terminal.terminal_choices`) is the same, as a
:attr:`~ltima.experts.milp.Formulation.parametric` model: ``p_0`` and ``v_0`` are columns,
nothing is pruned by the state, and it lives in one ``highspy.Highs``. A state and a key then
change only bounds, costs and right-hand sides:

* the binaries' columns are fixed to the key's values (the modes, maneuvers, arrival step,
  sectors, bands and reach count by name; the terminal's cell and node by their ranks at the
  state; every binary the state's own model holds as a constant, a pruned maneuver say, to that
  constant), ``p_0`` and ``v_0`` to the state;
* step 0's acceleration rows get the state's lens (:func:`ltima.experts.milp.step0_bound`), the
  tie-break's costs the state's route direction;
* obstacle rows come in groups, one per obstacle-step ``(family, box, step)``, added to the
  model the first time a key names one of its faces or a plan breaks it, and switched on or off
  by their row bounds: on with the key's face (or, for a step the key leaves free, the face the
  plan lies farthest beyond, as :class:`~ltima.experts.binaries.KeyValues` chooses it), off
  (free rows, free binaries) for every obstacle-step the key does not need; then the lazy loop
  of :func:`~ltima.experts.strategies.solve_formulation`, on bounds.

So the LP solved is the state's own LP of the key, row for row, and ``plan.ok`` means what it
means for :func:`solve_key`: optimal, and the plan keeps every obstacle-step's rows and every
other row of the state's MILP, the safe terminal included.
"""

from __future__ import annotations

import re
import time
from collections.abc import Sequence

import numpy as np
import pulp

from ltima.experts.binaries import KeyValues
from ltima.experts.milp import Formulation, step0_bound
from ltima.experts.rows import Infeasible, expr_value, is_constant
from ltima.experts.solvers import highs_lp, new_lp_solver, row_arrays
from ltima.experts.strategies import Plan, PlannerConfig, arrival_steps, receding_horizon_model
from ltima.experts.terminal import TIE_BREAK, terminal_choices, tie_break_lead

__all__ = ["RegionLP", "region_of"]

_FACE_BINARY = re.compile(r"(f_\d+_\d+_\d+|g_\d+_\d+_\d+_\d+|safe_face_k\d+_f\d+)")


def region_of(model: Formulation) -> tuple[float, float, float, float]:
    """The cost-to-go region of ``model``'s state: the :class:`RegionLP` that holds it."""
    from ltima.experts.terminal import _region

    return _region(model)


class RegionLP:
    """The receding-horizon MILP of every state in ``region`` (``x0, y0, x1, y1``), solved for
    one state and one key at a time as the LP the key leaves (module docstring)."""

    def __init__(self, vehicle, world, config: PlannerConfig,
                 region: tuple[float, float, float, float]) -> None:
        t0 = time.perf_counter()
        self.vehicle, self.world, self.region = vehicle, world, tuple(float(v) for v in region)
        self.config = config
        lazy = PlannerConfig(**{**config.__dict__, "obstacle_rows": "lazy"})
        centre = np.array([(region[0] + region[2]) / 2, (region[1] + region[3]) / 2, 0, 0, 0, 0])
        self.f, _ = receding_horizon_model(vehicle, world, centre, np.zeros(3), lazy,
                                           region=self.region)
        f = self.f
        lp, variables, integer, _ = highs_lp(f.prob)
        self.h = new_lp_solver()
        self.h.passModel(lp)
        self.names = [v.name for v in variables]
        self.vars = list(variables)
        self.col = {n: j for j, n in enumerate(self.names)}
        self.binary = [j for j, k in enumerate(integer) if k]
        self.row = {c.name: r for r, c in enumerate(f.prob.constraints())}
        self.row_lower = np.asarray(lp.row_lower_, dtype=float).copy()
        self.row_upper = np.asarray(lp.row_upper_, dtype=float).copy()
        self.groups: dict[tuple[str, int, int], list[int]] = {}
        """Obstacle-step -> its rows in the model (added the first time one is needed)."""
        self.group_binaries: dict[tuple[str, int, int], list[int]] = {}
        self.active: set[tuple[str, int, int]] = set()
        self.step0 = [(self.row[name], l, kind, n) for name, l, kind, n in f.step0_rows]
        self.tie = [(self.col[v.name], a) for i in range(1, f.horizon + 1)
                    for a, v in enumerate(f.p[i][:2]) if not is_constant(v)]
        self.p0 = [self.col[v.name] for v in f.p[0][:2]]
        self.v0 = [self.col[v.name] for v in f.v[0][:2]]
        self.cells = {id(c): k for k, c in enumerate(f.terminal_cells)}
        self._kinds = {j: self._kind(self.names[j]) for j in self.binary}
        self.build_time = time.perf_counter() - t0

    @staticmethod
    def _kind(name: str) -> str:
        if _FACE_BINARY.fullmatch(name):
            return "face"
        for prefix in ("b_", "d_", "r_", "ctg_cell_k", "ctg_node_j"):
            if name.startswith(prefix):
                return prefix
        return "literal"

    # -- groups of obstacle rows ---------------------------------------------------------------
    def _add_group(self, group: tuple[str, int, int]) -> None:
        """Add obstacle-step ``group``'s rows (and its face binaries) to the model."""
        f = self.f
        before = len(f.prob.constraints())
        f.constrain(*group)
        new = f.prob.constraints()[before:]
        fresh: list[pulp.LpVariable] = []
        for con in new:
            for v in con:
                if v.name not in self.col:
                    self.col[v.name] = len(self.names)
                    self.names.append(v.name)
                    self.vars.append(v)
                    fresh.append(v)
        if fresh:
            lo = np.array([0.0 if v.lowBound is None else v.lowBound for v in fresh])
            hi = np.array([1.0 if v.upBound is None else v.upBound for v in fresh])
            self.h.addVars(len(fresh), lo, hi)
        starts, cols, vals, lower, upper = row_arrays(new, self.col)
        first = self.h.getNumRow()
        self.h.addRows(len(new), lower, upper, len(cols), starts[:-1], cols, vals)
        self.row_lower = np.concatenate([self.row_lower, lower])
        self.row_upper = np.concatenate([self.row_upper, upper])
        for r, con in enumerate(new):
            self.row[con.name] = first + r
        self.groups[group] = list(range(first, first + len(new)))
        self.group_binaries[group] = [self.col[v.name] for v in fresh
                                      if _FACE_BINARY.fullmatch(v.name)]

    def _switch(self, group: tuple[str, int, int], on: bool) -> None:
        rows = np.array(self.groups[group], dtype=np.int32)
        inf = np.inf
        lo = self.row_lower[rows] if on else np.full(len(rows), -inf)
        hi = self.row_upper[rows] if on else np.full(len(rows), inf)
        self.h.changeRowsBounds(len(rows), rows, lo, hi)

    # -- one state, one key --------------------------------------------------------------------
    def solve(self, state: np.ndarray, previous_velocity: np.ndarray, key: Sequence[str],
              context: Formulation) -> Plan:
        """The LP ``key`` leaves at ``state`` (``context``: the state's own model, built or
        not, whose region is this one's): the plan :func:`~ltima.experts.binaries.solve_key`
        returns, from bounds."""
        t0 = time.perf_counter()
        f = self.f
        state = np.asarray(state, float)
        values = KeyValues(key)
        f.x_init = state  # (the key's boxes by their ranks at this state)
        f.__dict__.pop("_gaps", None)
        f.previous_velocity = np.asarray(previous_velocity, float)
        arrive = set(arrival_steps(context, self.world, self.config))
        try:
            cells, nodes = terminal_choices(context)
        except Infeasible as err:
            return _failed(t0, f"row {err} cannot hold")
        from ltima.experts.binaries import terminal_ranks

        cell_rank, node_rank = terminal_ranks(context, cells, nodes)
        cell = next((self.cells.get(id(cells[k])) for k, r in cell_rank.items()
                     if r == values.cell), None)
        node = next((j for j, r in node_rank.items() if r == values.node), None)
        lo = np.zeros(len(self.binary))
        for n, j in enumerate(self.binary):
            name, kind = self.names[j], self._kinds[j]
            if kind == "face":
                continue  # (set with the groups below)
            if kind in ("b_", "d_"):
                i, x = (int(t) for t in name[2:].split("_"))
                held = (context.b if kind == "b_" else context.d)[i][x]
                lo[n] = expr_value(held) if is_constant(held) else float(name in values.literal)
            elif kind == "r_":
                lo[n] = float(name in values.literal and int(name[2:]) in arrive)
            elif kind == "ctg_cell_k":
                lo[n] = float(cell is not None and int(name[10:]) == cell)
            elif kind == "ctg_node_j":
                lo[n] = float(node is not None and int(name[10:]) == node)
            else:
                lo[n] = float(name in values.literal)
        maneuver0 = any(expr_value(d) > 0.5 if is_constant(d) else f"d_0_{m}" in values.literal
                        for m, d in enumerate(context.d[0]))
        at = {j: n for n, j in enumerate(self.binary)}
        mode0 = [expr_value(b) if is_constant(b) else float(lo[at[self.col[b.name]]])
                 for b in f.b[0]]
        idx = np.array(self.binary, dtype=np.int32)
        self.h.changeColsBounds(len(idx), idx, lo, lo)
        xs = np.array([*self.p0, *self.v0], dtype=np.int32)
        x = np.array([state[0], state[1], state[3], state[4]])
        self.h.changeColsBounds(len(xs), xs, x, x)
        self._step0(state[3:5], mode0, maneuver0)
        lead, norm = tie_break_lead(f, state)
        cols = np.array([j for j, _ in self.tie], dtype=np.int32)
        costs = np.array([-TIE_BREAK * float(lead[a]) if norm > 1e-9 else 0.0
                          for _, a in self.tie])
        self.h.changeColsCost(len(cols), cols, costs)
        wanted = values.rows(f)
        for group in list(self.active - wanted):
            self._off(group)
        # a face the key leaves free in a group it names is chosen, as solve_key chooses it,
        # on the model before any solve: only the state's values known
        for v in self.vars:
            v.varValue = None
        for v, value in zip([*f.p[0][:2], *f.v[0][:2]], x):
            v.varValue = float(value)
        for group in wanted:
            self._on(group, values)
        return self._lazy(t0, values)

    def _step0(self, velocity: np.ndarray, modes: list[float], maneuver: bool) -> None:
        rows = np.array([r for r, *_ in self.step0], dtype=np.int32)
        if maneuver:  # the LTI copy is zero: the rows hold whatever their bound
            up = np.full(len(rows), np.inf)
        else:
            up = np.array([self.row_upper[r] + (step0_bound(self.f, velocity, l, kind, n)
                                                if modes[l] > 0.5 else 0.0)
                           for r, l, kind, n in self.step0])
        self.h.changeRowsBounds(len(rows), rows, self.row_lower[rows], up)

    def _off(self, group: tuple[str, int, int]) -> None:
        self._switch(group, False)
        b = np.array(self.group_binaries[group], dtype=np.int32)
        self.h.changeColsBounds(len(b), b, np.zeros(len(b)), np.ones(len(b)))
        self.active.discard(group)

    def _on(self, group: tuple[str, int, int], values: KeyValues) -> None:
        if group not in self.groups:
            self._add_group(group)
        self._switch(group, True)
        b = self.group_binaries[group]
        v = np.array([float(values(self.f, self.names[j])) for j in b])
        bb = np.array(b, dtype=np.int32)
        self.h.changeColsBounds(len(bb), bb, v, v)
        self.active.add(group)

    def _lazy(self, t0: float, values: KeyValues) -> Plan:
        """Solve; add the obstacle-steps the plan breaks (their faces as ``values`` chooses
        them: the one the plan lies farthest beyond) and solve again, as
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
            x = self.h.getSolution().col_value
            for v, value in zip(self.vars, x):
                v.varValue = value
            t1 = time.perf_counter()
            saved = f.constrained
            f.constrained = set(self.active)
            try:
                missing = f.violations()
            finally:
                f.constrained = saved
            for group in missing:
                self._on(group, values)
            build += time.perf_counter() - t1
            if not missing:
                break
            if rounds >= self.config.lazy_rounds:
                return Plan("strategy", "no_solution", None, None, build, solve_time, "highs",
                            f"{rounds} lazy rounds with {len(missing)} obstacle-steps still "
                            f"violated", iterations=rounds)
        objective = float(self.h.getInfo().objective_function_value)
        plan = Plan("strategy", "optimal", objective, 0.0, build, solve_time, "highs",
                    "parametric LP", iterations=rounds, n_rows=self.h.getNumRow(),
                    constrained=frozenset(self.active), bound=objective)
        vals = f.values()
        plan.states, plan.commands = vals["states"], vals["commands"]
        plan.modes, plan.maneuvers = vals["modes"], vals["maneuvers"]
        return plan


def _failed(t0: float, message: str) -> Plan:
    return Plan("strategy", "infeasible", None, None, time.perf_counter() - t0, 0.0, "highs",
                message)
