"""A sweep worker SIGKILLed mid-study leaves RUNNING trials; the next run fails them once their heartbeat is
stale (``--heartbeat 1``: after 2 s) and finishes the study with exactly ``--trials`` complete trials."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

optuna = pytest.importorskip("optuna")

REPO = Path(__file__).resolve().parents[2]


def _argv(tmp_path: Path, storage: str) -> list[str]:
    out = [sys.executable, "-m", "somtd.cli.sweep", "--config", str(REPO / "configs/gridworld.yaml"), "--quiet"]
    for o in ("env.gridworld.map=tiny5", "episodes=6", "agent.som.rows=4", "agent.som.cols=4", "pretrain.epochs=5"):
        out += ["--set", o]
    out += ["--set", "logging.tensorboard=false", "--search", "agent.epsilon=0.0:0.3", "--trials", "4"]
    out += ["--batch", "2", "--storage", storage, "--study", "s", "--heartbeat", "1", "--sampler-seed", "0"]
    return out + ["--logdir", str(tmp_path), "--run-name", "sw"]


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["sqlite", "journal"])
def test_killed_worker_trials_are_failed_and_asked_again(tmp_path: Path, kind: str) -> None:
    storage = f"sqlite:///{tmp_path / 's.db'}" if kind == "sqlite" else f"journal:{tmp_path / 's.log'}"
    env = {**os.environ, "SOMTD_FAULT": "step@40"}
    first = subprocess.run(_argv(tmp_path, storage), env=env, capture_output=True, text=True)
    assert first.returncode == -9, first.stderr
    from somtd.sweep.study import open_storage

    study = optuna.load_study(study_name="s", storage=open_storage(storage, 1))
    states = [t.state.name for t in study.get_trials()]
    assert "RUNNING" in states  # what the killed worker left
    time.sleep(2.5)  # past the grace period (twice the heartbeat)
    env.pop("SOMTD_FAULT")
    second = subprocess.run(_argv(tmp_path, storage), env=env, capture_output=True, text=True, timeout=300)
    assert second.returncode == 0, second.stderr
    study = optuna.load_study(study_name="s", storage=open_storage(storage, 1))
    states = [t.state.name for t in study.get_trials()]
    assert states.count("COMPLETE") == 4 and "RUNNING" not in states, states
