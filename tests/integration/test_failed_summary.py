"""A run whose agent diverges still ends finished, with a summary that marks that agent failed.

Under a step budget with ``episodes: 0`` a failed agent stops before its steps are used up; it used to count as
not done, so the run ended unfinished and wrote no summary.json (found while tuning tiles on Acrobot).
"""

from __future__ import annotations

import json
from pathlib import Path

from somtd.config import load_config
from somtd.population import build_population, solo_configs
from somtd.run.training import run_training

REPO = Path(__file__).resolve().parents[2]
TINY = ("env.gridworld.map=tiny5", "agent.som.rows=4", "agent.som.cols=4", "pretrain.epochs=5", "env.max_steps=60")


def test_step_budget_run_with_a_diverged_agent_writes_its_summary(tmp_path):
    cfg = load_config(
        REPO / "configs" / "gridworld.yaml",
        [*TINY, "agents=2", "episodes=0", "steps=400", "logging.tensorboard=false"],
    )
    pop = build_population(solo_configs(cfg))
    orig = pop.learner.learn
    calls = {"n": 0}

    def learn(obs, res, active):
        calls["n"] += 1
        if calls["n"] == 50:
            pop.value.v[1, 0] = float("nan")  # [A, N] one output weight of agent 1
        return orig(obs, res, active)

    pop.learner.learn = learn
    res = run_training(cfg, tmp_path / "run", progress=False, pop=pop)
    meta = json.loads((tmp_path / "run" / "meta.json").read_text())
    assert meta["finished"] is True
    agents = json.loads((tmp_path / "run" / "summary.json").read_text())["agents"]
    assert [a["failed"] for a in agents] == [False, True]
    assert agents[0]["total_steps"] == 400  # the healthy agent used its whole budget
    assert agents[1]["total_steps"] < 400
    assert res.summary["agents"] == agents
