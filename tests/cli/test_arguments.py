"""Every number on the command line is checked by argparse before any work starts: a clear
one-line error (exit 2), no traceback; at the boundaries, what is allowed is accepted."""

from __future__ import annotations

import argparse
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from ltima.argtypes import fraction, number, positive
from ltima.cli import build_parser, main


@pytest.mark.parametrize("argv, match", [
    (["scenario", "paper1", "--horizon", "10000"], "--horizon must be >= 1 and <= 120"),
    (["shortest-time", "paper1", "--horizon", "10000"], "--horizon must be >= 1 and <= 120"),
    (["scenario", "paper1", "--max-time", "inf"], "--max-time must be finite"),
    (["scenario", "paper1", "--time-limit", "inf"], "--time-limit must be finite"),
    (["scenario", "paper1", "--time-limit", "nan"], "--time-limit must be finite"),
    (["scenarios", "--st-horizon", "0"], "--st-horizon must be >= 1"),
    (["train", "dagger", "--hard-fraction", "2"], "--hard-fraction must be >= 0 and <= 1"),
    (["train", "dagger", "--beta0", "-0.1"], "--beta0 must be >= 0"),
    (["train", "hppo", "--cost-limit", "-1"], "--cost-limit must be >= 0"),
    (["demos", "--label-margin", "6"], "--label-margin must be >= 0 and <= 5"),
    (["demos", "--ray-range", "0"], "--ray-range must be > 0"),
    (["demos", "--first-seed", "-3"], "--first-seed must be >= 0"),
])
def test_bad_numbers_are_refused_before_any_work(argv, match, capsys):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err


def test_the_boundaries_themselves_are_accepted():
    parser = build_parser()
    args = parser.parse_args(["scenario", "paper1", "--horizon", "120", "--time-limit", "1e-3"])
    assert args.horizon == 120 and args.time_limit == 1e-3
    args = parser.parse_args(["train", "dagger", "--hard-fraction", "0", "--beta0", "1"])
    assert args.hard_fraction == 0.0 and args.beta0 == 1.0


def test_the_planner_options_reach_the_config():
    from ltima.cli.flights import config_from_args

    parser = build_parser()
    default = config_from_args(parser.parse_args(["scenario", "paper1"]))
    assert default.warm_start and default.safe_terminal and default.node_limit == 200
    cold = config_from_args(parser.parse_args(
        ["scenario", "paper1", "--no-warm-start", "--no-safe-terminal", "--node-limit", "none",
         "--solver", "cbc", "--terminal", "eq39", "--horizon", "7"]))
    assert not cold.warm_start and not cold.safe_terminal and cold.node_limit is None
    assert cold.backend == "cbc" and cold.terminal == "eq39" and cold.horizon == 7


@given(st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 5)))
def test_a_number_type_accepts_exactly_the_finite_values_in_range(x):
    parse = number(float, "--x", 0.0, 1.0)
    ok = math.isfinite(x) and 0.0 <= x <= 1.0
    try:
        value = parse(repr(float(x)))
    except argparse.ArgumentTypeError as err:
        assert not ok and str(err).startswith("--x must be")
    else:
        assert ok and value == float(x)
    assert fraction("--f")("0.5") == 0.5


@given(st.integers(-10**6, 10**6))
def test_a_positive_int_type_accepts_exactly_1_to_its_bound(n):
    parse = positive(int, "--n", 120)
    try:
        value = parse(str(n))
    except argparse.ArgumentTypeError:
        assert not 1 <= n <= 120
    else:
        assert 1 <= n <= 120 and value == n
