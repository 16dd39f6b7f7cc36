"""The import graph: no circles between modules, layers that point down, no private name
imported across modules, and one copy of every module (the source tree never shadows the
installed names)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import grimp
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ltima", "ltima_gym")
ALLOWED_CIRCLES = [{"ltima.experts.milp", "ltima.experts.obstacles"}]
"""The one pair allowed, and only through a ``TYPE_CHECKING`` import (the obstacle rows are
typed by the formulation that calls them, which imports them at run time)."""


def _graph(type_checking: bool) -> grimp.ImportGraph:
    return grimp.build_graph(*PACKAGES, exclude_type_checking_imports=not type_checking,
                             cache_dir=None)


def _circles(graph: grimp.ImportGraph) -> list[set[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[set[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.find_modules_directly_imported_by(v):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(comp)

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    for m in sorted(graph.modules):
        if m not in index:
            visit(m)
    return out


def test_no_import_circle_between_modules() -> None:
    assert _circles(_graph(type_checking=False)) == []


def test_the_only_circle_is_the_allowed_type_checking_pair() -> None:
    assert _circles(_graph(type_checking=True)) == ALLOWED_CIRCLES


def test_the_circle_checker_finds_a_circle() -> None:
    class Two:  # a stand-in graph: a imports b, b imports a
        modules = {"a", "b", "c"}

        @staticmethod
        def find_modules_directly_imported_by(m: str) -> set[str]:
            return {"a": {"b"}, "b": {"a", "c"}, "c": set()}[m]

    assert _circles(Two()) == [{"a", "b"}]  # type: ignore[arg-type]


def test_layer_contracts_hold() -> None:
    """``lint-imports`` (import-linter, configured in pyproject.toml): the command line on
    top, training, the expert, the env; the learning layer's rooms pointing down; nothing
    importing the command line."""
    done = subprocess.run([sys.executable, "-c", "import sys; from importlinter.cli import "
                           "lint_imports; sys.exit(lint_imports(no_cache=True))"],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:]


def _private_imports() -> list[str]:
    """``from project.module import _name`` anywhere in the packages, where ``_name`` is not
    a submodule."""
    found = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if (isinstance(node, ast.ImportFrom) and node.level == 0 and node.module
                        and node.module.split(".")[0] in PACKAGES):
                    for alias in node.names:
                        sub = ROOT.joinpath(*node.module.split("."), alias.name)
                        if alias.name.startswith("_") and not alias.name.endswith("__") and not (
                                sub.with_suffix(".py").is_file() or sub.is_dir()):
                            found.append(f"{path.relative_to(ROOT)}: {node.module}.{alias.name}")
    return found


def test_no_private_name_crosses_a_module() -> None:
    assert _private_imports() == []


def test_one_copy_of_every_module() -> None:
    """Every project module imported in this process is the one its installed name says:
    no ``ltima.experts.milp`` or ``training.x`` loaded a second time from the source tree."""
    import ltima.cli
    import ltima.training.evaluation.evaluate
    import ltima.training.rl.hppo  # noqa: F401

    wrong = []
    for name, module in list(sys.modules.items()):
        file = getattr(module, "__file__", None)
        if not file or not Path(file).resolve().is_relative_to(ROOT):
            continue
        rel = Path(file).resolve().relative_to(ROOT).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        if parts and parts[0] in PACKAGES and ".".join(parts) != name:
            wrong.append(f"{name} from {rel}")
    assert wrong == []
    assert "training" not in sys.modules and "experts" not in sys.modules


@pytest.mark.parametrize("name", ["training", "experts"])
def test_no_top_level_package_that_a_user_could_shadow(name: str) -> None:
    assert not (ROOT / name).exists()
