"""The README's commands work (issue 12): every code block is extracted from README.md itself (not copied here)
and each command runs from a temporary directory on the installed console scripts, with its episode counts cut
down by ``--set``. Commands the README marks as long (``make install``, ``make test``, the reproduce scripts, the
Optuna search marked "(long)") are only checked to exist and to parse (``--help`` / ``make -n``)."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
README = REPO / "README.md"
BIN = Path(sys.executable).parent
SHORT = [
    "episodes=3",
    "pretrain.epochs=2",
    "pretrain.sample=200",
    "agent.som.rows=4",
    "agent.som.cols=4",
    "logging.eval_every=0",
    "logging.image_every=0",
]
"""Overrides that make any shipped config a run of a few seconds."""


def blocks(lang: str) -> list[str]:
    """The README's fenced code blocks of one language."""
    return re.findall(rf"^```{lang}\n(.*?)^```", README.read_text(), re.S | re.M)


def commands() -> list[tuple[str, bool]]:
    """(command, long) of every line of the README's bash blocks; ``\\`` continuations joined."""
    out = []
    for block in blocks("bash"):
        text = block.replace("\\\n", " ")
        for line in text.splitlines():
            cmd, _, comment = line.partition("  #")
            cmd = cmd.strip()
            if cmd and not cmd.startswith("#"):
                out.append((cmd, "(long)" in comment))
    return out


def _run(argv: list[str], cwd: Path, timeout: float = 240) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)


def _exe(name: str) -> str:
    """A console script: ``.venv/bin/somtd-train`` and ``somtd-train`` both mean the installed one."""
    return str(BIN / Path(name).name)


def _sets() -> list[str]:
    return [x for o in SHORT for x in ("--set", o)]


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A directory outside the repository with two tiny trained runs, ``runs/a`` and ``runs/b``."""
    work = tmp_path_factory.mktemp("readme")
    for name in ("a", "b"):
        argv = [_exe("somtd-train"), "--config", "gridworld.yaml", *_sets(), "--logdir", "runs", "--run-name", name]
        res = _run([*argv, "--set", "env.gridworld.map=tiny5", "--quiet"], work)
        assert res.returncode == 0, res.stderr
    return work


def _prepare(cmd: str, work: Path) -> tuple[list[str], bool]:
    """The argv to run for a README command (shortened), and whether it only gets checked (long)."""
    argv = shlex.split(cmd.replace("runs/<run>", "runs/a"))
    tool = Path(argv[0]).name
    if tool == "make":
        return ["make", "-n", "-C", str(REPO), *argv[1:]], True
    if tool == "python" and len(argv) > 1 and argv[1].startswith("scripts/"):
        return [sys.executable, str(REPO / argv[1]), "--help"], True
    if tool == "somtd-train":
        extra = [] if ("--list-configs" in argv or "--print-config" in argv) else [*_sets(), "--logdir", "runs"]
        return [_exe(tool), *argv[1:], *extra], False
    if tool == "somtd-sweep":
        return [_exe(tool), *argv[1:], *_sets(), "--seeds", "1", "--logdir", "sweeps"], False
    if tool.startswith("somtd-"):
        return [_exe(tool), *argv[1:]], False
    raise AssertionError(f"README command not covered by this test: {cmd}")


def test_the_readme_has_the_three_setup_commands() -> None:
    first = [c for c, _ in commands()][:3]
    assert first[0] == "make install" and first[1] == "make test" and "somtd-train" in first[2]


@pytest.mark.parametrize(("cmd", "long"), commands(), ids=[c for c, _ in commands()])
def test_readme_command(cmd: str, long: bool, workdir: Path) -> None:
    argv, check_only = _prepare(cmd, workdir)
    if long and argv[0] != "make":  # marked (long) in the README: parse it, do not run it
        argv = [*argv, "--help"]
    res = _run(argv, workdir)
    assert res.returncode == 0, f"{cmd!r} -> {argv}: exit {res.returncode}\n{res.stderr[-2000:]}"
    assert "Traceback" not in res.stderr


@pytest.mark.parametrize("code", blocks("python"))
def test_readme_python_block(code: str, tmp_path: Path) -> None:
    res = _run([sys.executable, "-c", code], tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]


def test_readme_config_block_is_a_valid_config(tmp_path: Path) -> None:
    (yaml_block,) = blocks("yaml")
    (tmp_path / "c.yaml").write_text(yaml_block)
    res = _run([_exe("somtd-train"), "--print-config", "--config", "c.yaml"], tmp_path)
    assert res.returncode == 0, res.stderr
    assert yaml.safe_load(res.stdout)["env"]["gridworld"]["map"] == "paper17"
