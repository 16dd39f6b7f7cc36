"""What a solver backend returns (:class:`Outcome`), and its point checked against the model it
was given: a plan that breaks a row, a bound or integrality is never flown (the bundled CBC has
returned wrong "optimal" answers)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pulp

__all__ = ["Outcome", "model_violation"]


@dataclass(frozen=True)
class Outcome:
    """One backend's answer, before :func:`ltima.experts.solvers.solve` times it."""

    status: str
    objective: float | None = None
    gap: float | None = None
    message: str = ""
    bound: float | None = None
    nodes: int = 0
    stopped_by: str | None = None


def model_violation(prob: pulp.LpProblem) -> float:
    """Largest bound, row or integrality violation of the values PuLP holds for ``prob``."""
    worst = 0.0
    for v in prob.variables():
        x = v.varValue
        if x is None:
            return math.inf
        if v.lowBound is not None:
            worst = max(worst, v.lowBound - x)
        if v.upBound is not None:
            worst = max(worst, x - v.upBound)
        if v.cat == pulp.LpInteger:
            worst = max(worst, abs(x - round(x)))
    for con in prob.constraints():
        lhs = sum(c * (v.varValue or 0.0) for v, c in con.items()) + con.constant
        if con.sense == pulp.LpConstraintLE:
            worst = max(worst, lhs)
        elif con.sense == pulp.LpConstraintGE:
            worst = max(worst, -lhs)
        else:
            worst = max(worst, abs(lhs))
    return worst
