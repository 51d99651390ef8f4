"""Test-wide settings and fixtures.

One torch thread (bit-for-bit results need a fixed thread count, and one is fastest on this 2-core machine when
the other core is busy). ``train_tiny`` trains a tiny config through ``somtd-train`` (the one copy of what ten
test files used to rewrite); ``device`` runs a test on the CPU and, where CUDA exists, on the GPU (``gpu``
marker: ``pytest -m gpu`` selects the GPU cases).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
import torch

torch.set_num_threads(1)

REPO = Path(__file__).resolve().parents[1]
"""The repository root."""

TINY_GRIDWORLD = (
    "env.gridworld.map=tiny5",
    "episodes=20",
    "agent.som.rows=4",
    "agent.som.cols=4",
    "pretrain.epochs=5",
    "logging.tensorboard=false",
)
"""Overrides that make ``configs/gridworld.yaml`` a run of about a second (5x5 map, 4x4 SOM)."""

TINY_KHEPERA = (
    "episodes=3",
    "env.max_steps=20",
    "agent.som.rows=4",
    "agent.som.cols=4",
    "pretrain.sample=200",
    "pretrain.epochs=5",
    "logging.tensorboard=false",
)
"""Overrides that make ``configs/khepera.yaml`` a run of about a second."""

TINY = {"gridworld": TINY_GRIDWORLD, "khepera": TINY_KHEPERA}

TINY_GRID_QUIET = (
    "env.gridworld.map=tiny5",
    "agent.som.rows=4",
    "agent.som.cols=4",
    "pretrain.epochs=5",
    "logging.tensorboard=false",
    "logging.image_every=0",
    "logging.eval_every=0",
    "logging.eval_episodes=0",
)
"""Overrides of ``configs/gridworld.yaml`` for tests that build populations in-process: the tiny5 map, a 4x4
SOM and no logging, images, periodic or final evaluation. Test modules import it (``from conftest import
TINY_GRID_QUIET``: pytest puts ``tests/`` on ``sys.path`` for this file)."""


def tiny_argv(config: str = "gridworld", *overrides: str) -> list[str]:
    """``somtd-train`` arguments of a tiny run of ``configs/<config>.yaml``; ``overrides`` come last (win)."""
    argv = ["--config", str(REPO / "configs" / f"{config}.yaml"), "--quiet"]
    for o in (*TINY.get(config, ()), *overrides):
        argv += ["--set", o]
    return argv


TrainTiny = Callable[..., Path]


def _train_tiny(logdir: Path, name: str = "run", *overrides: str, config: str = "gridworld") -> Path:
    from somtd.cli.train import main

    rc = main([*tiny_argv(config, *overrides), "--logdir", str(logdir), "--run-name", name])
    assert rc == 0, f"somtd-train exited {rc}"
    return logdir / name


@pytest.fixture(scope="session")
def train_tiny() -> TrainTiny:
    """``train_tiny(logdir, name, *overrides, config="gridworld") -> run dir``: a tiny somtd-train run."""
    return _train_tiny


def _devices() -> list:
    return [
        "cpu",
        pytest.param(
            "cuda",
            marks=[pytest.mark.gpu, pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")],
        ),
    ]


@pytest.fixture(params=_devices())
def device(request: pytest.FixtureRequest) -> str:
    """``"cpu"``, and ``"cuda"`` where a CUDA device exists (skipped elsewhere; marked ``gpu``)."""
    return request.param
