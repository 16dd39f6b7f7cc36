"""Solver backends for PuLP models: HiGHS (through highspy), CBC (PuLP's bundled binary or a
current build, :mod:`ltima.experts.cbc`) and SCIP (:mod:`ltima.experts.scip`).

``solve`` never raises for a solver failure: every outcome comes back as a :class:`SolveResult`
whose ``status`` is one of

* ``"optimal"``     proven optimal (within the gap),
* ``"feasible"``    an incumbent exists but optimality was not proven (time limit),
* ``"infeasible"``  proven infeasible,
* ``"no_solution"`` no incumbent within the limits,
* ``"error"``       the solver failed (message says why).

HiGHS is driven directly: the PuLP model is copied into a ``highspy.Highs`` in one bulk call
(PuLP's own HiGHS interface adds rows one by one and ignores warm starts), a warm start is
passed with the sparse ``setSolution``, and the MIP gap is read back.
"""

from __future__ import annotations

import functools
import math
import os
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pulp

from ltima.experts.cbc import CBC_BACKENDS, cbc_binary, run_cbc
from ltima.experts.outcome import Outcome
from ltima.experts.scip import run_scip, scip_version

__all__ = ["SolveResult", "solve", "require_backend", "BACKENDS"]

BACKENDS = ("highs", *CBC_BACKENDS, "scip")
"""``highs`` (highspy, the default), ``cbc`` (PuLP's bundled CBC 2.10.3), ``cbc-current`` (the
``cbcbox`` wheel's current CBC, ``pip install 'ltima-gym[cbc]'``; :mod:`ltima.experts.cbc`),
``scip`` (pyscipopt, ``pip install 'ltima-gym[scip]'``; :mod:`ltima.experts.scip`)."""


@dataclass(frozen=True)
class SolveResult:
    status: str
    objective: float | None
    gap: float | None
    """Relative MIP gap at the end (None where the backend does not report it)."""
    wall_time: float
    """Seconds spent in the solver call, conversion included."""
    backend: str
    message: str = ""
    bound: float | None = None
    """The solver's proven lower bound on the objective (a minimisation), where it reports one
    (HiGHS's and SCIP's dual bound, also when no incumbent was found; CBC's reported bound)."""
    nodes: int = 0
    """Branch-and-bound nodes the solve took (0 where the backend does not report it)."""
    stopped_by: str | None = None
    """What ended an unfinished solve: ``"nodes"`` (the work budget), ``"time"`` (the wall
    clock), or None (it finished: optimal, infeasible, or an error)."""

    @property
    def has_solution(self) -> bool:
        return self.status in ("optimal", "feasible")


@functools.cache
def _installed(backend: str) -> bool:
    if backend in CBC_BACKENDS:
        cbc_binary(backend)  # raises, naming what to install
    elif backend == "scip":
        scip_version()
    return True


def require_backend(backend: str) -> None:
    """Raise ``ValueError`` (naming what to install) unless ``backend`` can run here."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown solver backend {backend!r}; choose one of {BACKENDS}")
    _installed(backend)


def solve(
    prob: pulp.LpProblem,
    backend: str = "highs",
    time_limit: float | None = 1.0,
    mip_gap: float = 1e-4,
    warm_start: Mapping[str, float] | None = None,
    threads: int = 1,
    node_limit: int | None = None,
) -> SolveResult:
    """Solve ``prob`` in place (variable values are set when a solution exists).

    ``node_limit``: the most branch-and-bound nodes (HiGHS ``mip_max_nodes``, CBC
    ``maxNodes``, SCIP ``limits/nodes``), a limit on work that ends a solve at the same point
    on any machine and under any load; ``time_limit`` [s] is the wall clock's."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown solver backend {backend!r}; choose one of {BACKENDS}")
    if time_limit is not None and not (math.isfinite(time_limit) and time_limit > 0):
        raise ValueError(f"time_limit must be > 0 s or None, got {time_limit}")
    if node_limit is not None and not (isinstance(node_limit, int) and node_limit >= 1):
        raise ValueError(f"node_limit must be an integer >= 1 or None, got {node_limit!r}")
    t0 = time.perf_counter()
    try:
        if backend == "highs":
            out = _solve_highs(prob, time_limit, mip_gap, warm_start, threads, node_limit)
        elif backend == "scip":
            out = run_scip(prob, time_limit, mip_gap, warm_start, node_limit)
        else:
            out = run_cbc(prob, backend, time_limit, mip_gap, warm_start, threads, node_limit)
    except Exception as err:  # a solver crash must not take the caller down
        out = Outcome("error", message=f"{type(err).__name__}: {err}")
    return SolveResult(out.status, out.objective, out.gap, time.perf_counter() - t0, backend,
                       out.message, out.bound, out.nodes, out.stopped_by)


_PRESOLVE_RULES_OFF = (1 << 12) | (1 << 13) | (1 << 16)
"""HiGHS presolve rules switched off (bit = ``PresolveRuleType``): aggregator (12), parallel
rows and columns (13), enumeration (16)."""

_HIGHS_BANNER_SHOWN = False


def _new_highs(highspy):
    """A ``highspy.Highs``; the first one of the process prints a banner on the C-level stdout
    before any option can silence it, so that one is built with stdout sent to /dev/null
    (nothing but results belongs on stdout, e.g. ``ltima shortest-time``'s JSON)."""
    global _HIGHS_BANNER_SHOWN
    if _HIGHS_BANNER_SHOWN:
        return highspy.Highs()
    sys.stdout.flush()
    saved, devnull = os.dup(1), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        h = highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)
    _HIGHS_BANNER_SHOWN = True
    return h


def highs_lp(prob: pulp.LpProblem):
    """``prob`` as a ``highspy.HighsLp`` (rowwise), with its variables in column order,
    whether each is integer, and the objective's sense (1 minimise, -1 maximise)."""
    import highspy

    variables = prob.variables()
    index = {v.name: j for j, v in enumerate(variables)}
    n = len(variables)
    inf = highspy.kHighsInf
    lp = highspy.HighsLp()
    lp.num_col_ = n
    cost = np.zeros(n)
    for v, c in prob.objective.items():
        cost[index[v.name]] = c
    sense = 1.0 if prob.sense == pulp.LpMinimize else -1.0
    lp.col_cost_ = sense * cost
    lp.offset_ = sense * float(prob.objective.constant)
    lp.col_lower_ = np.array([-inf if v.lowBound is None else v.lowBound for v in variables],
                             dtype=float)
    lp.col_upper_ = np.array([inf if v.upBound is None else v.upBound for v in variables],
                             dtype=float)
    starts, cols, vals, lower, upper = row_arrays(prob.constraints(), index)
    lp.num_row_ = len(lower)
    lp.row_lower_ = lower
    lp.row_upper_ = upper
    lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
    lp.a_matrix_.start_ = starts
    lp.a_matrix_.index_ = cols
    lp.a_matrix_.value_ = vals
    integer = [v.cat == pulp.LpInteger for v in variables]
    return lp, variables, integer, sense


def row_arrays(constraints, index: Mapping[str, int]):
    """PuLP constraints as rowwise sparse arrays ``(starts, columns, values, lower, upper)``,
    columns by ``index`` (variable name -> column)."""
    import highspy

    inf = highspy.kHighsInf
    le, ge = pulp.LpConstraintLE, pulp.LpConstraintGE
    starts: list[int] = [0]
    cols: list[int] = []
    vals: list[float] = []
    lower: list[float] = []
    upper: list[float] = []
    add_col, add_val = cols.append, vals.append
    for con in constraints:
        for v, c in con.items():
            if c != 0:
                add_col(index[v.name])
                add_val(c)
        starts.append(len(cols))
        rhs = -con.constant
        sense = con.sense
        low, up = (-inf, rhs) if sense == le else (rhs, inf) if sense == ge else (rhs, rhs)
        lower.append(low)
        upper.append(up)
    return (np.array(starts, dtype=np.int32), np.array(cols, dtype=np.int32),
            np.array(vals, dtype=float), np.array(lower, dtype=float),
            np.array(upper, dtype=float))


def new_lp_solver(threads: int = 1):
    """A quiet ``highspy.Highs`` with the options every solve here uses."""
    import highspy

    h = _new_highs(highspy)
    h.setOptionValue("output_flag", False)
    h.setOptionValue("threads", int(threads))
    # Three of HiGHS 1.16's presolve rules give wrong answers on these models: the parallel
    # rows and columns rule declared a feasible lazy model infeasible (tests/data) and, with
    # the aggregator or the enumeration rule, returned "optimal" at 14.49 and 15.29 where CBC
    # and HiGHS without presolve find 11.99 and 10.02 (the family of ERGO-Code/HiGHS#2204,
    # #1164, #2402). With those three off: the same objectives as without presolve on 232
    # states of 4-32-building streets, and faster than with all rules (hard set solve median
    # 56 vs 74 ms, p95 126 vs 219 ms; without presolve 122 / 270 ms).
    h.setOptionValue("presolve_rule_off", _PRESOLVE_RULES_OFF)
    return h


def _solve_highs(prob, time_limit, mip_gap, warm_start, threads, node_limit) -> Outcome:
    import highspy

    lp, variables, integer, sense = highs_lp(prob)
    index = {v.name: j for j, v in enumerate(variables)}
    if any(integer):
        lp.integrality_ = [highspy.HighsVarType.kInteger if k else highspy.HighsVarType.kContinuous
                           for k in integer]
    h = new_lp_solver(threads)
    h.setOptionValue("mip_rel_gap", float(mip_gap))
    h.setOptionValue("mip_feasibility_tolerance", 1e-7)
    # Measured on the six paper scenarios (benchmarks/milp_rh.py): for these small models the
    # root restarts and symmetry detection cost more than they save (first iterations ~40% faster)
    h.setOptionValue("mip_allow_restart", False)
    h.setOptionValue("mip_detect_symmetry", False)
    # ... and the primal heuristics (sub-MIPs RINS/RENS, effort) cost more than the B&B needs
    # to find incumbents: first receding-horizon iterations ~3x faster without them.
    h.setOptionValue("mip_heuristic_run_rins", False)
    h.setOptionValue("mip_heuristic_run_rens", False)
    h.setOptionValue("mip_heuristic_effort", 0.0)
    # ... and so do feasibility jump and the analytic centre (an interior-point solve at the
    # root for central rounding): on the 277 solves of the hard set and lee streets feasibility
    # jump found no incumbent (the same nodes and objectives without it), and without both the
    # hard set's solve median fell from 85 to 63 ms (the reversals' from 52 to 29 ms) with
    # every flight arriving as before (measured side by side on one machine; CHANGELOG)
    h.setOptionValue("mip_heuristic_run_feasibility_jump", False)
    h.setOptionValue("mip_find_analytic_centre", False)
    if time_limit is not None:
        h.setOptionValue("time_limit", float(time_limit))
    if node_limit is not None:
        h.setOptionValue("mip_max_nodes", int(node_limit))
    h.passModel(lp)
    if warm_start:
        pairs = [(index[k], v) for k, v in warm_start.items() if k in index]
        if pairs:
            idx, val = zip(*pairs)
            h.setSolution(len(idx), np.array(idx, dtype=np.int32), np.array(val, dtype=float))
    h.run()
    S = highspy.HighsModelStatus
    model_status = h.getModelStatus()
    info = h.getInfo()
    nodes = max(int(info.mip_node_count), 0)
    has_primal = info.primal_solution_status == 2  # kSolutionStatusFeasible
    stopped_by = None
    if model_status == S.kOptimal:
        status = "optimal"
    elif model_status in (S.kInfeasible, S.kUnboundedOrInfeasible):
        status = "infeasible"
    elif model_status in (S.kTimeLimit, S.kIterationLimit, S.kInterrupt, S.kSolutionLimit,
                          S.kObjectiveBound, S.kObjectiveTarget):
        status = "feasible" if has_primal else "no_solution"
        # HiGHS reports its node limit as the "solution limit"
        stopped_by = "time" if model_status == S.kTimeLimit else (
            "nodes" if model_status == S.kSolutionLimit else None)
    else:
        return Outcome("error", message=f"HiGHS model status "
                                         f"{h.modelStatusToString(model_status)}", nodes=nodes)
    violation = _violation(h, lp, np.array(integer, dtype=bool))
    if status in ("optimal", "feasible") and violation > 1e-5:  # never a wrong plan
        return Outcome("error", message=f"HiGHS returned a point that violates the model by "
                                         f"{violation:.1e}", nodes=nodes)
    bound = _dual_bound(info, sense, any(integer), status)
    message = h.modelStatusToString(model_status)
    if stopped_by == "nodes":
        message = f"node limit reached ({nodes} nodes)"
    if status in ("optimal", "feasible"):
        values = h.getSolution().col_value
        for j, v in enumerate(variables):
            v.varValue = values[j]
        obj = sense * info.objective_function_value
        gap = float(info.mip_gap) if any(integer) and math.isfinite(info.mip_gap) else 0.0
        return Outcome(status, obj, gap, message, bound, nodes, stopped_by)
    return Outcome(status, None, None, message, bound, nodes, stopped_by)


def _dual_bound(info, sense: float, mip: bool, status: str) -> float | None:
    """HiGHS's proven bound on the minimised objective (None where it has none: an infeasible
    or a maximised model, or an LP stopped early)."""
    if sense != 1.0 or status == "infeasible":
        return None
    if mip:
        b = float(info.mip_dual_bound)
        return b if math.isfinite(b) else None
    return float(info.objective_function_value) if status == "optimal" else None


def _violation(h, lp, integer: np.ndarray) -> float:
    """Largest bound, row or integrality violation of HiGHS's solution in the model passed to
    it (0 when it has no primal solution)."""
    if h.getInfo().primal_solution_status != 2:
        return 0.0
    sol = h.getSolution()
    x, rows = np.asarray(sol.col_value), np.asarray(sol.row_value)
    worst = max(float(np.max(lp.col_lower_ - x, initial=0.0)),
                float(np.max(x - lp.col_upper_, initial=0.0)),
                float(np.max(lp.row_lower_ - rows, initial=0.0)),
                float(np.max(rows - lp.row_upper_, initial=0.0)))
    if integer.any():
        worst = max(worst, float(np.max(np.abs(x[integer] - np.round(x[integer])))))
    return worst
