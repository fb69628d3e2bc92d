"""The floors of the house (DESIGN.md, "Dependency rules"), read from the sources' imports.

Each srl package may import only the packages below it; nothing in the library imports
the console scripts; and the package-level import graph has no cycle, so no module needs a
lazy import to dodge one.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRL = Path(__file__).resolve().parents[1] / "srl"

#: What each package may import (besides itself). ``optim`` and ``rng`` are one-file
#: utilities.
ALLOWED = {
    "envs": set(),
    "optim": set(),
    "rng": set(),  # the checkpoints' torch generator state: torch only
    "records": set(),  # a run's small files: the standard library only
    "metrics": {"envs", "data"},
    "data": {"envs"},
    "nets": {"envs"},
    "evaluation": {"envs"},
    "rewards": {"envs", "data", "nets", "metrics", "optim", "rng"},
    "objectives": {"envs", "nets"},
    "trainers": {"envs", "data", "nets", "objectives", "evaluation", "optim", "rng"},
    "report": {"envs", "metrics", "records"},
    "config": {"envs", "data", "nets", "rewards", "objectives", "trainers", "metrics"},
    "jobs": {
        "envs",
        "data",
        "nets",
        "rewards",
        "objectives",
        "trainers",
        "evaluation",
        "metrics",
        "config",
        "optim",
        "records",
    },  # fmt: skip
    "pipeline": {"envs", "data", "rewards", "config", "jobs", "report", "metrics", "records"},
    "cli": None,  # the top floor: anything
}


def package_of(path: Path) -> str:
    """``srl/x/...`` and ``srl/x.py`` -> ``x``; ``""`` for ``srl/__init__.py`` and the
    configs (``srl/conf``, YAML with an ``__init__.py`` for Hydra)."""
    rel = path.relative_to(SRL)
    name = rel.parts[0].removesuffix(".py")
    return "" if name in ("__init__", "conf") else name


def srl_imports(path: Path) -> set[str]:
    """The srl packages ``path`` imports (``srl.x.y`` -> ``x``), type-checking-only ones left out."""
    tree = ast.parse(path.read_text())
    guarded = {
        id(node)
        for stmt in ast.walk(tree)
        if isinstance(stmt, ast.If) and "TYPE_CHECKING" in ast.unparse(stmt.test)
        for node in ast.walk(stmt)
    }
    found = set()
    for node in ast.walk(tree):
        if id(node) in guarded:
            continue
        names = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        found |= {n.split(".")[1] for n in names if n.startswith("srl.") and n.count(".") >= 1}
    return found


SOURCES = sorted(p for p in SRL.rglob("*.py") if package_of(p))


def test_every_package_has_a_floor():
    assert {package_of(p) for p in SOURCES} == set(ALLOWED)


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(SRL)))
def test_each_module_imports_only_the_floors_below_it(path):
    package = package_of(path)
    allowed = ALLOWED[package]
    if allowed is None:
        return
    wrong = srl_imports(path) - allowed - {package}
    assert not wrong, f"srl/{path.relative_to(SRL)} imports srl.{', srl.'.join(sorted(wrong))}"


def test_the_package_graph_has_no_cycle():
    graph: dict[str, set[str]] = {}
    for path in SOURCES:
        graph.setdefault(package_of(path), set()).update(srl_imports(path) - {package_of(path)})
    state: dict[str, int] = {}

    def visit(node: str, trail: list[str]) -> None:
        if state.get(node) == 1:
            raise AssertionError("import cycle: " + " -> ".join([*trail, node]))
        if state.get(node) == 2:
            return
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            visit(nxt, [*trail, node])
        state[node] = 2

    for node in sorted(graph):
        visit(node, [])


def test_the_checker_sees_a_forbidden_import(tmp_path):
    """The rule can fail: an envs module that imports srl.data is caught."""
    bad = tmp_path / "bad.py"
    bad.write_text("from srl.data import TrajectoryDataset\nimport srl.rewards.models\n")
    assert srl_imports(bad) == {"data", "rewards"}
