"""The documentation: generated pages current, every registered id with its page, the snippets
of the README and the pages run as printed."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _pages():
    spec = importlib.util.spec_from_file_location("ltima_docs_pages", ROOT / "docs" / "pages.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_committed_pages_are_what_their_files_generate(capsys):
    assert _pages().main(["--check"]) == 0, capsys.readouterr().out


def test_every_registered_id_has_its_page():
    import gymnasium as gym

    import ltima_gym  # noqa: F401

    pages = _pages().env_pages()
    for env_id in (k for k in gym.registry if k.startswith("ltima/")):
        text = pages[ROOT / "docs" / "envs" / f"{env_id.replace('/', '-')}.md"]
        assert f"# {env_id}" in text
        for section in ("Action Space", "Observation Space", "Rewards", "Episode End",
                        "Arguments", "Version History"):
            assert f"## {section}" in text, (env_id, section)


def test_a_stale_block_is_regenerated_and_an_unknown_one_refused():
    pages = _pages()
    stale = "before\n<!-- generated:heldout -->\n| old | table |\n<!-- end:heldout -->\nafter"
    fresh = pages.fill(stale, "x.md")
    assert "| old | table |" not in fresh and "`milp`" in fresh and fresh.endswith("after")
    assert pages.fill(fresh, "x.md") == fresh
    with pytest.raises(ValueError, match="unknown generated block 'nope'"):
        pages.fill("<!-- generated:nope -->\n<!-- end:nope -->", "x.md")


def _markdown() -> list[tuple[Path, str]]:
    """The README and the docs' pages, with their text: where the snippets are."""
    return [(p, p.read_text()) for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]]


def _python_blocks() -> list[tuple[str, str]]:
    """Every ```python block of the README and the docs' pages, by where it is; a block the
    line ``<!-- not run: REASON -->`` precedes is left out, and so is the own-agent example
    (``tests/training/evaluation/test_entry.py`` runs it on two cases)."""
    out = []
    for path, text in _markdown():
        for m in re.finditer(r"(<!-- not run: [^>]+-->\n)?```python\n(.*?)```", text, re.S):
            if m.group(1) is None and "class Cautious" not in m.group(2):
                out.append((f"{path.name}:{text[:m.start()].count(chr(10)) + 1}", m.group(2)))
    return out


@pytest.mark.parametrize("where,code", _python_blocks(), ids=lambda v: v if ":" in v else "")
def test_python_snippet_runs_as_printed(where, code, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # what a snippet writes stays out of the tree
    exec(compile(code, where, "exec"), {"__name__": "__snippet__"})


def _shell_blocks() -> list[tuple[str, list[str]]]:
    """The ```bash blocks that the line ``<!-- run ... -->`` precedes (commands that finish in
    seconds; training and long commands are left unmarked), as their command lines."""
    out = []
    for path, text in _markdown():
        for m in re.finditer(r"<!-- run[ (][^>]*-->\n```bash\n(.*?)```", text, re.S):
            lines = [ln.split("  #")[0].strip() for ln in m.group(1).splitlines()]
            out.append((f"{path.name}:{text[:m.start()].count(chr(10)) + 1}",
                        [ln for ln in lines if ln]))
    return out


def test_some_shell_snippets_are_marked_to_run():
    assert _shell_blocks(), "the README's quick commands carry the <!-- run --> marker"


@pytest.mark.parametrize("where,lines", _shell_blocks(), ids=lambda v: v if isinstance(v, str) else "")
def test_shell_snippet_runs_as_printed(where, lines, tmp_path):
    """Each line exits 0, run where ``my_street.json`` is a scenario file (the held-out
    chicane), with the ``ltima`` this interpreter installed."""
    import shlex
    import shutil
    import subprocess
    import sys

    shutil.copy(ROOT / "ltima" / "training" / "suites" / "heldout" / "chicane.json",
                tmp_path / "my_street.json")
    ltima = str(Path(sys.executable).parent / "ltima")
    for line in lines:
        argv = shlex.split(line)
        assert argv[0] == "ltima", f"{where}: only ltima commands are run, not {line!r}"
        done = subprocess.run([ltima, *argv[1:]], cwd=tmp_path, capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, f"{where}: {line!r} exited {done.returncode}: {done.stderr}"


def test_the_scenario_check_ignores_timings_and_catches_a_changed_flight(tmp_path):
    pages = _pages()
    committed = (ROOT / "docs" / "scenarios" / "scenarios.md").read_text()
    retimed = re.sub(r"\| (\d+) / (\d+) \|", "| 999 / 9999 |", committed)
    assert retimed != committed
    (tmp_path / "a.md").write_text(retimed)
    assert pages.check_scenarios(tmp_path / "a.md") == []
    changed = committed.replace("| paper3 | 16.0 |", "| paper3 | 17.0 |", 1)
    assert changed != committed
    (tmp_path / "b.md").write_text(changed)
    diffs = pages.check_scenarios(tmp_path / "b.md")
    assert len(diffs) == 1 and "17.0" in diffs[0]
