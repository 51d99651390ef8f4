"""A user env (tests/my_env.py: a 1-D corridor) runs through somtd-train and somtd-eval as module:Class."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from somtd.cli.eval import main as eval_main
from somtd.cli.train import main as train_main

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("value", ["som", "table"])
def test_corridor_learns_the_optimal_path(value: str, tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.syspath_prepend(str(REPO))  # so that ``tests.my_env`` imports whatever the pytest import mode
    argv = [
        "--config", str(REPO / "configs/gridworld.yaml"),
        "--set", "env.name=tests.my_env:Corridor",
        "--set", f"agent.value={value}",
        "--set", "episodes=15",
        "--set", "env.max_steps=100",
        "--set", "agent.som.rows=1",
        "--set", "agent.som.cols=6",
        "--set", "pretrain.epochs=20",
        "--set", "logging.tensorboard=false",
        "--logdir", str(tmp_path), "--run-name", "corridor", "--quiet",
    ]  # fmt: skip
    assert train_main(argv) == 0
    run = tmp_path / "corridor"
    summary = json.loads((run / "summary.json").read_text())
    agent = summary["agents"][0]
    assert summary["shortest_path"] == 6  # from cell 3 to cell 9
    assert agent["greedy_length"] == 6 and agent["greedy_return"] == -6.0
    # the learned values order the cells: closer to the goal is better
    from somtd.run.agents import RunLoadError, load

    with pytest.raises(RunLoadError, match="allow-import"):
        load(run)  # a run directory naming module:Class does not import it unasked
    a = load(run, allow_import=True)[0]
    cells = [[c / 9] for c in range(3, 9)]
    vals = a.value(cells)
    assert all(vals[i] < vals[i + 1] for i in range(len(vals) - 1)), vals
    assert a.act(next_obs=[[2 / 9], [4 / 9]], reward=[-1.0, -1.0]) == 1  # right
    with pytest.raises(ValueError, match="next_obs"):
        a.act([3 / 9])  # the corridor env has no state_from_obs
    # somtd-eval works for it too (no renderer for a custom env: --render none)
    assert eval_main([str(run), "--render", "none"]) == 2
    assert "--allow-import" in capsys.readouterr().err
    assert eval_main([str(run), "--render", "none", "--allow-import"]) == 0
    assert "-6.00" in capsys.readouterr().out
