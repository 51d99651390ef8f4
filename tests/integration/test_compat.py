"""Run directories across versions and budgets (issue 12): a finished run extends with --resume --set
episodes=N; a 0.1 run directory (old config layout in config.yaml and checkpoint) still resumes, evaluates and
exports; --max-memory refuses a config that would not fit."""

from __future__ import annotations

import csv
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
import torch
import yaml

from somtd.cli.eval import main as eval_main
from somtd.cli.export import main as export_main
from somtd.cli.train import main as train_main
from somtd.config import normalise_config_dict

GOLDEN_CONFIGS = Path(__file__).resolve().parents[1] / "golden" / "configs"


def _rows(run: Path) -> list[dict]:
    with open(run / "episodes.csv") as f:
        return list(csv.DictReader(f))


def test_a_finished_run_extends_to_a_larger_budget(tmp_path: Path, train_tiny: Callable[..., Path]) -> None:
    short = train_tiny(tmp_path, "short", "episodes=6", "agent.epsilon=0.2")
    assert train_main(["--resume", str(short), "--set", "episodes=10", "--quiet"]) == 0
    long = train_tiny(tmp_path, "long", "episodes=10", "agent.epsilon=0.2")
    assert _rows(short) == _rows(long)  # one agent: extending is the same as training to 10 at once
    assert yaml.safe_load((short / "config.yaml").read_text())["episodes"] == 10


@pytest.mark.parametrize(
    ("flag", "why"),
    [(["--set", "agent.epsilon=0.5"], "only the budget"), (["--set", "episodes=3"], "may only raise")],
)
def test_resume_changes_nothing_but_a_larger_budget(tmp_path, train_tiny, capsys, flag, why) -> None:
    run = train_tiny(tmp_path, "r", "episodes=4")
    assert train_main(["--resume", str(run), *flag, "--quiet"]) == 2
    assert why in capsys.readouterr().err


def _as_v01(run: Path, frozen: str) -> None:
    """Rewrite a run's config.yaml and checkpoint config in the 0.1 layout (the frozen 0.1 config file, with the
    run's overrides), as a run directory written by somtd 0.1 holds them."""
    old = yaml.safe_load((GOLDEN_CONFIGS / frozen).read_text())
    old["env"]["map"] = "tiny5"
    old["episodes"] = 20
    old["agent"]["som"].update(rows=4, cols=4)
    old["pretrain"]["epochs"] = 5
    old.setdefault("logging", {}).update(tensorboard=False, eval_every=20, image_every=50)  # as the run trained
    (run / "config.yaml").write_text(yaml.safe_dump(old))
    ckpt = torch.load(run / "checkpoint.pt", weights_only=True)
    solo = dict(old, agents=1)
    assert normalise_config_dict(solo) == normalise_config_dict(ckpt["config"])  # the same run, old layout
    ckpt["config"] = solo
    torch.save(ckpt, run / "checkpoint.pt")


def test_a_v01_run_directory_resumes_evaluates_and_exports(tmp_path, train_tiny, capsys) -> None:
    run = train_tiny(tmp_path, "old", "episodes=20")
    _as_v01(run, "gridworld.yaml")
    assert eval_main([str(run), "--render", "none"]) == 0
    assert export_main([str(run), "--out", str(tmp_path / "p.npz")]) == 0
    assert train_main(["--resume", str(run), "--set", "episodes=22", "--quiet"]) == 0
    assert len(_rows(run)) == 22


def test_max_memory_refuses_a_config_that_does_not_fit(tmp_path, capsys) -> None:
    argv = ["--config", "gridworld.yaml", "--logdir", str(tmp_path), "--run-name", "m", "--quiet"]
    assert train_main([*argv, "--max-memory", "1K"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--max-memory" in err[0], err
    assert not (tmp_path / "m").exists()
    assert train_main([*argv, "--max-memory", "lots"]) == 2
    assert "--max-memory" in capsys.readouterr().err
    shutil.rmtree(tmp_path, ignore_errors=True)
