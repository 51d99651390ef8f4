"""The architecture is enforced, not just drawn: imports point one way (cli -> run/sweep -> population ->
learners -> values -> som, envs beside), argparse lives only under somtd/cli, no module is over 600 lines, and
neither is a script under scripts/ (but the listed exceptions)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[2] / "somtd"
SCRIPTS = PKG.parent / "scripts"
SCRIPT_EXCEPTIONS: set[str] = set()
"""Scripts allowed over 600 lines: none (bench_core.py and bench_som.py were until their helpers moved to
scripts/_bench_grid_env.py and scripts/_bench_som_runs.py); split a long script into helper modules instead."""

RANK = {
    "rng": 0,
    "som": 1,
    "envs": 2,
    "values": 3,
    "learners": 4,
    "config": 5,
    "population": 6,
    "viz": 6,
    "run": 7,
    "sweep": 8,
    "cli": 9,
}
"""Layer of each top-level part of somtd: a module may import its own part or parts of a lower layer only."""


def _modules() -> list[Path]:
    return sorted(p for p in PKG.rglob("*.py") if "__pycache__" not in p.parts)


def _part(path: Path) -> str:
    rel = path.relative_to(PKG).parts
    return rel[0].removesuffix(".py")


def _type_only(tree: ast.AST) -> set[int]:
    """ids of the import nodes under ``if TYPE_CHECKING:`` (annotations only: no runtime dependency)."""
    ids: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            ids |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return ids


def _somtd_imports(path: Path) -> list[tuple[int, str]]:
    """(line, imported top-level part) of every runtime ``somtd.X`` import in ``path``, function-local ones
    included (imports under ``if TYPE_CHECKING:`` are annotations only and do not count)."""
    tree = ast.parse(path.read_text(), str(path))
    skip = _type_only(tree)
    out = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + ([f"{node.module}.{a.name}" for a in node.names] if node.module == "somtd" else [])
        else:
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] == "somtd" and len(parts) > 1 and parts[1] in RANK:
                out.append((node.lineno, parts[1]))
    return out


def test_every_part_has_a_rank() -> None:
    parts = {_part(p) for p in _modules()} - {"__init__"}
    assert parts <= set(RANK), f"parts without a layer: {parts - set(RANK)}"


def test_imports_point_down() -> None:
    bad = []
    for path in _modules():
        part = _part(path)
        if part == "__init__":  # the package facade (somtd.load, registration) may reach anything lazily
            continue
        for line, target in _somtd_imports(path):
            if target != part and RANK[target] >= RANK[part]:
                bad.append(f"{path.relative_to(PKG.parent)}:{line}: {part} imports {target}")
    assert not bad, "imports that point up or sideways:\n" + "\n".join(bad)


def test_envs_import_neither_values_nor_learners() -> None:
    bad = [
        f"{p.relative_to(PKG.parent)}:{line}"
        for p in _modules()
        if _part(p) == "envs"
        for line, target in _somtd_imports(p)
        if target in ("values", "learners", "population", "run", "sweep", "cli", "config")
    ]
    assert not bad, bad


def test_values_do_not_import_envs() -> None:
    bad = [
        f"{p.relative_to(PKG.parent)}:{line}"
        for p in _modules()
        if _part(p) == "values"
        for line, target in _somtd_imports(p)
        if target == "envs"
    ]
    assert not bad, bad


def test_argparse_only_under_cli() -> None:
    bad = [str(p.relative_to(PKG.parent)) for p in _modules() if _part(p) != "cli" and "argparse" in _imported(p)]
    assert not bad, f"argparse imported outside somtd/cli: {bad}"


def _imported(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PKG)))
def test_no_module_over_600_lines(path: Path) -> None:
    n = len(path.read_text().splitlines())
    assert n <= 600, f"{path.relative_to(PKG.parent)} has {n} lines"


def _scripts() -> list[Path]:
    return sorted(p for p in SCRIPTS.rglob("*.py") if "__pycache__" not in p.parts and p.name not in SCRIPT_EXCEPTIONS)


@pytest.mark.parametrize("path", _scripts(), ids=lambda p: str(p.relative_to(SCRIPTS)))
def test_no_script_over_600_lines(path: Path) -> None:
    n = len(path.read_text().splitlines())
    assert n <= 600, f"{path.relative_to(PKG.parent)} has {n} lines: split it into helper modules under scripts/"


def test_the_checker_catches_an_upward_import(tmp_path: Path) -> None:
    bad = tmp_path / "x.py"
    bad.write_text(
        "from typing import TYPE_CHECKING\nfrom somtd.run.loop import train_steps\nimport somtd.cli.train\n"
        "if TYPE_CHECKING:\n    from somtd.config import Config\n"
        "def f():\n    from somtd.sweep import driver\n"
    )
    assert [t for _, t in _somtd_imports(bad)] == ["run", "cli", "sweep"]


def test_package_is_typed() -> None:
    """PEP 561: ``py.typed`` ships, so type checkers read somtd's annotations."""
    assert (PKG / "py.typed").is_file()
    assert '"py.typed"' in (PKG.parent / "pyproject.toml").read_text()
