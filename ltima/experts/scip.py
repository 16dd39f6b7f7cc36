"""SCIP through ``pyscipopt`` and PuLP's ``SCIP_PY`` (``pip install 'ltima-gym[scip]'``), as a
backend of :func:`ltima.experts.solvers.solve`: node and time limits, the dual bound, the gap
and the nodes read back from the SCIP model, the point checked against the model."""

from __future__ import annotations

import math
from collections.abc import Mapping

import pulp

from ltima.experts.outcome import Outcome, model_violation, relative_gap, set_warm_start

__all__ = ["run_scip", "scip_version"]


def scip_version() -> str:
    """``"10.0"``: the SCIP ``pyscipopt`` runs; a clear error where it is not installed."""
    try:
        import pyscipopt
    except ImportError:
        raise ValueError("solver backend 'scip' needs pyscipopt: pip install "
                         "'ltima-gym[scip]'") from None
    return str(pyscipopt.Model().version())


def run_scip(prob: pulp.LpProblem, time_limit: float | None, mip_gap: float,
             warm_start: Mapping[str, float] | None, node_limit: int | None) -> Outcome:
    """Solve ``prob`` (a minimisation) with SCIP; variable values are set where a solution
    exists."""
    scip_version()  # installed, or a clear error
    set_warm_start(prob, warm_start)
    solver = pulp.SCIP_PY(msg=False, timeLimit=time_limit, gapRel=mip_gap,
                          maxNodes=node_limit, warmStart=bool(warm_start))
    prob.solve(solver)
    model = prob.solverModel
    said = str(model.getStatus())
    nodes = int(model.getNTotalNodes())
    stopped_by = ("time" if said == "timelimit" else
                  "nodes" if said in ("nodelimit", "totalnodelimit") else None)
    sol = prob.sol_status
    if said in ("optimal", "gaplimit"):  # gaplimit: proven within mip_gap
        status = "optimal"
    elif said == "infeasible":
        status = "infeasible"
    elif sol in (pulp.LpSolutionIntegerFeasible, pulp.LpSolutionOptimal):
        status = "feasible"
    elif stopped_by is not None:
        status = "no_solution"
    else:
        return Outcome("error", nodes=nodes, message=f"SCIP status {said}")
    violation = model_violation(prob) if status in ("optimal", "feasible") else 0.0
    if violation > 1e-5:
        return Outcome("error", nodes=nodes, message=f"SCIP returned a point that violates "
                                                     f"the model by {violation:.1e}")
    constant = float(prob.objective.constant)  # (PuLP passes the objective without it)
    bound = float(model.getDualbound()) + constant if prob.sense == pulp.LpMinimize else None
    if bound is not None and not math.isfinite(bound):
        bound = None
    objective = float(pulp.value(prob.objective)) if status in ("optimal", "feasible") else None
    return Outcome(status, objective, relative_gap(objective, bound), said, bound, nodes,
                   stopped_by)
