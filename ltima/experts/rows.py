"""Row-building helpers of the MILP (:mod:`ltima.experts.milp`, :mod:`ltima.experts.obstacles`):
affine
expressions built in one pass, interval bounds for big-M values, Gray-code distances, the
polygon normals and the maneuvers' maps without rounding residue."""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pulp

from ltima_gym.world import CONTACT_TOLERANCE

__all__ = ["Expr", "lin", "hamming", "polygon_normals", "row_slack", "CONSTANT_ROW_TOL"]


CONSTANT_ROW_TOL = CONTACT_TOLERANCE
"""How far a row on known values alone may be violated [m]: the environment's tolerance for
touching an obstacle, so that the state a plan ended in is never "infeasible" by the solver's
own 1e-7 tolerance."""

Expr = Any  # float | pulp.LpVariable | pulp.LpAffineExpression


def polygon_normals(n_sides: int) -> np.ndarray:
    """``(N, 2)`` face normals of the paper's polygons: ``(sin 2 pi n / N, cos 2 pi n / N)``."""
    ang = 2.0 * np.pi * np.arange(1, n_sides + 1) / n_sides
    normals = np.stack([np.sin(ang), np.cos(ang)], axis=1)
    normals[np.abs(normals) < 1e-12] = 0.0  # sin(pi) is 1.2e-16: no such coefficient
    return normals


_AFFINE = pulp.LpAffineExpression
_VARIABLE = pulp.LpVariable
_NUMBER = (int, float)


def _affine(terms: dict, constant: float) -> pulp.LpAffineExpression:
    """``LpAffineExpression(terms, constant)`` without its constructor's type dispatch and
    copy (the model's most frequent call): the same object, ``terms`` taken over."""
    if not math.isfinite(constant):
        raise pulp.PulpError(f"Invalid constant value: {constant}. It must be a finite number.")
    expr = _AFFINE.__new__(_AFFINE)
    dict.update(expr, terms)
    expr.constant = constant
    expr._LpAffineExpression__name = None  # (what the constructor's ``name = None`` sets)
    return expr


def expr_bounds(expr: Expr) -> tuple[float, float]:
    """Interval of an affine expression over the box bounds of its variables."""
    if isinstance(expr, _NUMBER):
        return float(expr), float(expr)
    if isinstance(expr, _VARIABLE):
        expr = _AFFINE(expr)
    lo = hi = float(expr.constant)
    inf = math.inf
    for var, c in expr.items():
        vlo, vhi = var.lowBound, var.upBound
        a = c * (-inf if vlo is None else vlo)
        b = c * (inf if vhi is None else vhi)
        if a <= b:
            lo += a
            hi += b
        else:  # (also a NaN, 0 times an infinite bound, as min and max treat it)
            lo += min(a, b)
            hi += max(a, b)
    return lo, hi


def lin(pairs: Sequence[tuple[float, Expr]], const: float = 0.0) -> pulp.LpAffineExpression:
    """``sum coef * expr + const`` built in one dictionary pass (PuLP's operators build an
    intermediate expression per operation, which dominated model building)."""
    terms: dict = {}
    get = terms.get
    for coef, e in pairs:
        if coef == 0.0:
            continue
        kind = type(e)
        if kind is _VARIABLE:
            terms[e] = get(e, 0.0) + coef
        elif isinstance(e, _NUMBER):
            const += coef * e
        else:
            for v, a in e.items():
                terms[v] = get(v, 0.0) + coef * a
            const += coef * e.constant
    for a in terms.values():
        if -1e-12 < a < 1e-12:  # rounding residue, e.g. cos(pi/2)
            terms = {v: a for v, a in terms.items() if abs(a) >= 1e-12}
            break
    return _affine(terms, const)


def hamming(bits: Sequence[Expr], code: Sequence[int]) -> pulp.LpAffineExpression:
    """Hamming distance of binaries ``bits`` to ``code``: 0 when they spell it, >= 1 otherwise
    (``sum_k (1 - z_k)`` over the code's ones plus ``sum_k z_k`` over its zeros)."""
    return lin([(-1.0 if c else 1.0, z) for z, c in zip(bits, code)], float(sum(code)))


def is_constant(expr: Expr) -> bool:
    kind = type(expr)
    if kind is _AFFINE:
        return len(expr) == 0
    if kind is _VARIABLE:
        return False
    return isinstance(expr, _NUMBER) or (isinstance(expr, _AFFINE) and len(expr) == 0)


def row_slack(con: pulp.LpConstraint) -> float:
    """How far ``con`` holds at the values its variables hold (a variable without one counts
    0): ``-lhs`` for ``lhs <= 0``, ``lhs`` for ``lhs >= 0``, ``-|lhs|`` for ``lhs = 0``;
    negative where it is violated."""
    lhs = sum(c * (v.varValue or 0.0) for v, c in con.items()) + con.constant
    if con.sense == pulp.LpConstraintLE:
        return -lhs
    if con.sense == pulp.LpConstraintGE:
        return lhs
    return -abs(lhs)


def expr_value(expr: Expr) -> float:
    if isinstance(expr, (int, float)):
        return float(expr)
    v = pulp.value(expr)
    return 0.0 if v is None else float(v)


@functools.lru_cache(maxsize=64)
def maneuver_maps(man: Any, planar: bool
                  ) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """Maneuver ``man``'s eq. (33) and eq. (37) maps with rounding residue (``sin pi`` is
    1.2e-16) set to zero, so that no row carries a coefficient the solver drops anyway."""
    out: list[tuple[np.ndarray, np.ndarray]] = []
    for pair in (man.affine_map(planar), man.path_maps(planar)):
        arrays = []
        for a in pair:
            a = np.array(a, dtype=float)
            a[np.abs(a) < 1e-12] = 0.0
            arrays.append(a)
        out.append((arrays[0], arrays[1]))
    return out[0], out[1]


class Infeasible(Exception):
    """A row that no choice can satisfy (a constant row violated)."""
