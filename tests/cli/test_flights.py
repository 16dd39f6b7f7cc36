"""The flight commands (``ltima scenario``, ``scenarios``, ``shortest-time``): outputs, exit codes,
and bad input as a clear error."""

import json
import math
import re

import numpy as np
import pytest

from ltima_gym import Box, Scenario, Street, World, paper_scenario
from ltima_gym.scenarios import save_scenario


def _strict_json(text: str):
    def refuse(name):
        raise AssertionError(f"{name} is not JSON")
    return json.loads(text, parse_constant=refuse)


# -- the command line -----------------------------------------------------------------------
def _fly(argv, capsys):
    from ltima.cli import main

    try:
        rc = main(argv)
    except SystemExit as stop:  # argparse's own errors
        rc = stop.code
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_a_preset_name_means_the_preset_even_beside_a_file_of_that_name(tmp_path, monkeypatch,
                                                                       capsys):
    monkeypatch.chdir(tmp_path)
    other = paper_scenario("paper6").to_dict() | {"name": "my-file"}
    (tmp_path / "paper1").write_text(json.dumps(other))
    rc, out, _ = _fly(["scenario", "paper1", "--max-time", "3"], capsys)
    assert out.startswith("paper1:")
    rc, out, _ = _fly(["scenario", "./paper1", "--max-time", "3"], capsys)
    assert out.startswith("my-file:")


def test_generated_streets_are_seeded_from_the_command_line(tmp_path, capsys):
    paths = []
    for seed in (3, 3, 4):
        path = tmp_path / f"r{len(paths)}.json"
        _fly(["scenario", "hard", "--seed", str(seed), "--max-time", "4", "--json", str(path)],
             capsys)
        paths.append(_strict_json(path.read_text())["world"])
    assert paths[0] == paths[1] != paths[2]


def test_outputs_are_checked_before_the_flight(tmp_path, capsys):
    rc, out, err = _fly(["scenario", "paper1", "--plot", "/proc/no/x.png"], capsys)
    assert rc == 2 and out == "" and "--plot /proc/no/x.png: cannot write there" in err
    rc, out, err = _fly(["scenario", "paper1", "--plot", str(tmp_path / "x.txt")], capsys)
    assert rc == 2 and out == "" and ".png" in err
    (tmp_path / "d.json").mkdir()
    rc, out, err = _fly(["scenario", "paper1", "--json", str(tmp_path / "d.json")], capsys)
    assert rc == 2 and out == "" and "is a folder" in err
    (tmp_path / "file").write_text("")
    rc, out, err = _fly(["scenarios", "--out", str(tmp_path / "file")], capsys)
    assert rc == 2 and out == "" and "is a file" in err
    # a missing folder for the trajectory is made, as a user expects
    rc, out, err = _fly(["scenario", "paper6", "--json", str(tmp_path / "new" / "t.json")],
                        capsys)
    assert rc == 0 and (tmp_path / "new" / "t.json").is_file()


def test_a_flight_cut_off_by_max_time_says_so_and_fails(capsys):
    rc, out, err = _fly(["scenario", "paper1", "--max-time", "5"], capsys)
    # (the flight stops at the first step past 5 s: a split-S under way runs to its end)
    assert rc == 1 and re.search(r"did not arrive within [5-9] s \(--max-time 5\)", err)
    rc, out, err = _fly(["scenario", "paper1", "--max-time", "0"], capsys)
    assert rc == 2 and "--max-time must be > 0" in err


# -- fuzzing --------------------------------------------------------------------------------






def test_a_negative_seed_is_refused_by_the_parser(capsys):
    for argv in (["scenario", "hard", "--seed", "-1"], ["shortest-time", "hard", "--seed", "-3"],
                 ["train", "ppo", "--seed", "x"]):
        rc, out, err = _fly(argv, capsys)
        assert rc == 2 and out == "" and "--seed must be" in err and "Traceback" not in err





def test_cli_scenario_writes_figure_and_trajectory(tmp_path, capsys):
    from ltima.cli import main

    rc = main(["scenario", "paper6", "--json", str(tmp_path / "t.json"),
               "--plot", str(tmp_path / "f.png"), "--terminal", "eq39", "--no-safe-terminal"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "paper6" in out and "paper: reproduced" in out
    # the default expert is not judged by the paper's decisions, and says so
    assert main(["scenario", "paper6"]) == 0
    assert "judged under --terminal eq39 --no-safe-terminal" in capsys.readouterr().out
    data = json.loads((tmp_path / "t.json").read_text())
    assert data["arrived"]
    assert {"solve_time", "solve_status", "solve_message"} <= set(data["steps"][0])
    assert (tmp_path / "f.png").stat().st_size > 10_000


def test_cli_bad_input_is_a_clear_error(capsys):
    from ltima.cli import main

    assert main(["scenario", "paper9"]) == 2
    assert "paper1" in capsys.readouterr().err
    with pytest.raises(SystemExit) as stop:  # argparse's own check: usage line, exit 2
        main(["scenario", "paper1", "--horizon", "0"])
    assert stop.value.code == 2 and "--horizon must be >= 1" in capsys.readouterr().err


def test_shortest_time_cli_prints_nothing_but_json():
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "ltima", "shortest-time", "paper2",
                          "--horizon", "12"], capture_output=True, text=True, check=True).stdout
    data = json.loads(out)  # the HiGHS banner used to come first on stdout
    # 11 s: the 1-D oracle's (tests/experts/test_milp.py::test_paper2s_reversal_time_is_the_oracles)
    assert data["status"] == "optimal" and data["arrival_time"] == pytest.approx(11.0)


def test_cli_terminal_choices_are_the_planner_terminals():
    from ltima.cli import build_parser
    from ltima.experts.strategies import TERMINALS

    action = next(a for a in build_parser()._subparsers._group_actions[0].choices["scenario"]
                  ._actions if a.dest == "terminal")
    assert tuple(action.choices) == TERMINALS


def test_cli_scenario_exit_code_reports_a_failed_flight(tmp_path, capsys):
    from ltima.cli import main
    from ltima_gym import save_scenario

    # the goal walled off: the expert hovers at the wall until max_time
    walled = Scenario("walled", World(goal=(-100.0, 0.0, 0.0), street=Street(width=40.0),
                                      obstacles=(Box((-60.0, -21.0, -100.0), (-50.0, 21.0, 100.0)),)),
                      np.array([0.0, 0.0, 0.0, 3.0, 0.0, 0.0]))
    save_scenario(walled, tmp_path / "walled.json")
    assert main(["scenario", str(tmp_path / "walled.json")]) == 1
    assert "did not arrive" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["scenarios", "--st-time-limit", "0"])


def test_eq16_from_a_scenario_file_starts_from_the_receding_horizon_flight(tmp_path, capsys):
    from ltima.cli import main
    from ltima_gym.hard_set import hard_scenarios

    save_scenario(hard_scenarios()["reversal-9ms-30m"], tmp_path / "rev.json")
    assert main(["shortest-time", str(tmp_path / "rev.json"), "--time-limit", "120"]) == 0
    data = json.loads(capsys.readouterr().out)
    rh = data["receding_horizon_arrival"]
    assert data["status"] == "optimal" and data["global"]
    assert data["horizon"] == math.ceil(rh) + 1
    # the incumbent is the flight's own maneuver sequence: eq. (16) never does worse than it
    assert data["arrival_time"] <= data["incumbent_arrival"] + 1e-9
