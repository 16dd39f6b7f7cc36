"""The row helpers: affine expressions as PuLP builds them, interval bounds by hand."""

import math

import pulp
import pytest

from ltima.experts.rows import expr_bounds, is_constant, lin


def _vars(*bounds):
    prob = pulp.LpProblem("p")
    return prob, [prob.add_variable(f"v{k}", lo, hi) for k, (lo, hi) in enumerate(bounds)]


def test_lin_is_the_expression_pulp_builds():
    prob, (x, y) = _vars((0, 4), (-1, 2))
    e = 2 * x + y
    got = lin([(1.5, e), (-3.0, y), (2.0, 4.0), (0.0, x), (1.0, x)], 0.5)
    want = 1.5 * e - 3.0 * y + 8.0 + x + 0.5
    assert dict(got) == {x: 4.0, y: -1.5} == dict(want)
    assert got.constant == want.constant == 8.5
    assert got.name is None and isinstance(got, pulp.LpAffineExpression)
    assert str(got) == str(want)
    con = pulp.LpConstraint(got, pulp.LpConstraintLE, "c", 0.0)  # usable as PuLP's own
    prob.addConstraint(con)
    assert [c.name for c in prob.constraints()] == ["c"] and prob.variables() == [x, y]


def test_lin_drops_rounding_residue_and_refuses_an_infinite_constant():
    _, (x, y) = _vars((None, None), (None, None))
    got = lin([(math.cos(math.pi / 2), x), (1.0, y)])
    assert list(got) == [y]
    with pytest.raises(pulp.PulpError, match="finite"):
        lin([(1.0, x)], math.inf)


def test_expr_bounds_and_constants_by_hand():
    _, (x, y, free) = _vars((0, 4), (-1, 2), (None, None))
    assert expr_bounds(lin([(2.0, x), (-3.0, y)], 1.0)) == (-5.0, 12.0)
    assert expr_bounds(x) == (0.0, 4.0)
    assert expr_bounds(3.0) == (3.0, 3.0)
    assert expr_bounds(lin([(1.0, free)])) == (-math.inf, math.inf)
    assert is_constant(2.0) and is_constant(lin([], 1.0)) and not is_constant(x)
    assert not is_constant(lin([(1.0, x)]))
