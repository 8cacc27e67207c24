"""The shape of the code: the layer contract of `pyproject.toml` holds, it would catch a
forbidden import, and no module takes part in an import cycle."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import grimp
import pytest

from support.paths import ROOT

LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")


def _lint_imports(root: Path) -> subprocess.CompletedProcess[str]:
    """`lint-imports` on the packages under `root`, with `root`'s contract."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), str(root / "api")])}
    return subprocess.run(
        [str(LINT_IMPORTS), "--config", str(root / "pyproject.toml"), "--no-cache"],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.fixture
def copy_of_the_code(tmp_path: Path) -> Path:
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "static", "templates")
    shutil.copytree(ROOT / "lmas_kg", tmp_path / "lmas_kg", ignore=ignore)
    shutil.copytree(ROOT / "api", tmp_path / "api", ignore=ignore)
    shutil.copytree(ROOT / "lmas_fleet", tmp_path / "lmas_fleet", ignore=ignore)
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path


def _append(path: Path, line: str) -> None:
    path.write_text(path.read_text(encoding="utf-8") + f"\n{line}\n", encoding="utf-8")


def test_the_layer_contract_holds() -> None:
    result = _lint_imports(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "broken" in result.stdout and " 0 broken" in result.stdout


def test_the_contract_holds_on_the_copy_the_next_tests_break(copy_of_the_code: Path) -> None:
    result = _lint_imports(copy_of_the_code)
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.parametrize(
    ("module", "line", "broken"),
    [
        (  # the knowledge layer reaching up into the application
            "lmas_kg/knowledge/store.py",
            "import lmas_kg.service  # noqa",
            "entry points -> application -> engines -> knowledge BROKEN",
        ),
        (  # a domain engine knowing the web framework
            "lmas_kg/holons/bus.py",
            "import fastapi  # noqa",
            "only the entry points know the web framework BROKEN",
        ),
        (  # the API calling the planner instead of the service
            "api/lmas_api/deps.py",
            "import lmas_kg.planning.scheduler  # noqa",
            "the API never talks to a solver or an engine directly BROKEN",
        ),
        (  # the fleet simulator borrowing the master's VDA 5050 code
            "lmas_fleet/protocol.py",
            "import lmas_kg.devices.vda5050.messages  # noqa",
            "the fleet simulator is a vehicle written from the VDA 5050 spec alone: no master",
        ),
    ],
)
def test_a_forbidden_import_breaks_the_contract(
    copy_of_the_code: Path, module: str, line: str, broken: str
) -> None:
    _append(copy_of_the_code / module, line)
    result = _lint_imports(copy_of_the_code)
    assert result.returncode != 0
    assert broken in result.stdout
    assert " 1 broken" in result.stdout  # that contract and no other


def _import_cycles(graph: grimp.ImportGraph) -> list[list[str]]:
    """The strongly connected groups of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def imported(module: str) -> list[str]:
        return sorted(m for m in graph.find_modules_directly_imported_by(module) if m in modules)

    modules = graph.modules
    for root in sorted(modules):
        if root in index:
            continue
        work = [(root, iter(imported(root)))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            module, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(imported(child))))
                elif child in on_stack:
                    low[module] = min(low[module], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[module])
            if low[module] == index[module]:
                group = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    group.append(member)
                    if member == module:
                        break
                if len(group) > 1:
                    cycles.append(sorted(group))
    return cycles


def test_no_module_takes_part_in_an_import_cycle() -> None:
    graph = grimp.build_graph("lmas_kg", "lmas_api", cache_dir=None)
    assert _import_cycles(graph) == []


def test_the_cycle_finder_finds_a_cycle() -> None:
    graph = grimp.ImportGraph()
    for module in ("pkg", "pkg.a", "pkg.b", "pkg.c"):
        graph.add_module(module)
    graph.add_import(importer="pkg.a", imported="pkg.b")
    graph.add_import(importer="pkg.b", imported="pkg.a")
    graph.add_import(importer="pkg.b", imported="pkg.c")
    assert _import_cycles(graph) == [["pkg.a", "pkg.b"]]
