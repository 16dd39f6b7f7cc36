"""The top of the command line: its version, and help that reads as plain text."""

from __future__ import annotations

import importlib.metadata

import pytest

import ltima
import ltima_gym
from ltima.cli import build_parser, main

COMMANDS = ("scenario", "scenarios", "shortest-time", "evaluate", "demos", "train")


def test_version_is_the_packages(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip() == f"ltima {ltima.__version__}"
    assert ltima.__version__ == ltima_gym.__version__ == importlib.metadata.version("ltima-gym")


@pytest.mark.parametrize("command", (None, *COMMANDS))
def test_help_has_no_restructuredtext_markup(command, capsys):
    with pytest.raises(SystemExit):
        main(["--help"] if command is None else [command, "--help"])
    text = capsys.readouterr().out
    assert "``" not in text and ":func:" not in text and ":mod:" not in text


def test_evaluate_help_states_the_spec_grammar(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["evaluate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for part in ("milp, random", "short name", "package.module:attr", "shield:SPEC",
                 "resolved in that order"):
        assert part in text
