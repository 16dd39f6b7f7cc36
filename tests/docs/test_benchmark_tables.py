"""The benchmarks' result files: a benchmark's ``--out`` file is what its table is made from, and
a missing, foreign or stale-format file is an error that says so."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

from ltima.training.common.provenance import RESULT_FORMAT, read_result, write_result

ROOT = Path(__file__).resolve().parents[2]


def _tables():
    spec = importlib.util.spec_from_file_location("ltima_docs_benchmark_tables",
                                                  ROOT / "docs" / "benchmark_tables.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_result_file_says_what_made_it(tmp_path):
    path = write_result(tmp_path / "x.json", "demo", {"value": __import__("numpy").float64(1.5)},
                        argv=["benchmarks/demo.py", "--out", "x.json"])
    payload = read_result(path, "demo")
    assert payload["format"] == RESULT_FORMAT
    assert payload["command"] == "python benchmarks/demo.py --out x.json"
    assert payload["results"] == {"value": 1.5}
    assert payload["machine"]["cores"] >= 1 and "python" in payload["versions"]
    assert len(payload["commit"]) >= 7


def test_bad_result_files_are_clear_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="run the benchmark with --out"):
        read_result(tmp_path / "missing.json")
    (tmp_path / "old.json").write_text(json.dumps({"feasible_within": [1.0]}))
    with pytest.raises(ValueError, match="not a result file"):
        read_result(tmp_path / "old.json")
    write_result(tmp_path / "a.json", "crowded", {})
    with pytest.raises(ValueError, match="results of 'crowded', not 'env_step'"):
        read_result(tmp_path / "a.json", "env_step")
    with pytest.raises(TypeError, match="JSON cannot"):
        write_result(tmp_path / "b.json", "demo", {"x": object()})


def test_every_generated_block_is_on_a_page_and_its_file_is_committed():
    tables = _tables()
    pages = "".join(p.read_text() for p in (ROOT / "docs").glob("*.md"))
    for name, (source, _) in tables.TABLES.items():
        assert f"<!-- generated:{name} " in pages, name
        assert (ROOT / source).is_file(), source


def test_a_benchmark_run_is_the_table_made_from_its_file(tmp_path, monkeypatch):
    """``milp_shortest_time.py`` solves eq. (16) for paper scenarios 1 and 2 to optimality, and
    its table shows what the run wrote: each scenario's status, arrival and the command."""
    out = tmp_path / "milp_shortest_time.json"
    run = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "milp_shortest_time.py"),
                          "--repeats", "1", "--out", str(out)],
                         capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    rows = read_result(out, "milp_shortest_time")["results"]["rows"]
    assert [(r["scenario"], r["status"]) for r in rows] == [("paper1", "optimal"),
                                                            ("paper2", "optimal")]
    tables = _tables()
    monkeypatch.setattr(tables, "BENCHMARKS", tmp_path)
    table = tables.milp_shortest_time()
    for r in rows:
        assert f"| highs | {r['scenario']} | 14 | {r['median_s']:.2f} |" in table
        assert f"| optimal | {r['arrival']:g} s |" in table
    assert "python benchmarks/milp_shortest_time.py --repeats 1" in table
