"""Issue 15's kinds end to end: every new value and learner kind resumes exactly and agent k of a population is
its solo run (also when agents differ in ``agent.tiles.alpha`` and ``agent.sarsa.trace_decay``), and tiles +
Sarsa(lambda) learns MountainCar. The other kinds' population = solo cases are in test_population_solo.py."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import statistics
from pathlib import Path

import pytest
import torch
from conftest import TINY_GRID_QUIET

from somtd.config import load_config
from somtd.population import build_population, group_key, solo_configs
from somtd.run.loop import initial_loop_state, train_steps
from somtd.run.training import run_training

ROOT = Path(__file__).resolve().parents[2]
GRID = str(ROOT / "configs" / "gridworld.yaml")
TABLE = str(ROOT / "configs" / "gridworld_table.yaml")
TINY = [*TINY_GRID_QUIET, "agent.epsilon=0.2", "episodes=8", "agents=2", "env.num_envs=2"]
KINDS = {
    "tiles_sarsa": (GRID, ["agent.value=tiles", "agent.learner=sarsa"]),
    "tiles_qlearning": (GRID, ["agent.value=tiles", "agent.learner=qlearning"]),
    "tiles_td0": (GRID, ["agent.value=tiles"]),
    "som_sarsa_accumulating": (GRID, ["agent.learner=sarsa", "agent.sarsa.traces=accumulating", "online.eta2=0.3"]),
    "table_sarsa": (TABLE, ["agent.learner=sarsa", "agent.table.alpha=0.5"]),
}
"""name -> (config, overrides): the value x learner kinds of issue 15 (the TINY overrides come first)."""


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_resume_equals_uninterrupted(tmp_path: Path, kind: str) -> None:
    config, extra = KINDS[kind]
    cfg = load_config(config, [*TINY, *extra])
    full = run_training(cfg, tmp_path / "full", progress=False)
    part = run_training(cfg, tmp_path / "part", progress=False, stop_after_episodes=3)
    assert 3 <= len(part.rows) < len(full.rows)
    run_training(cfg, tmp_path / "part", progress=False, resume=True)
    assert (tmp_path / "part" / "episodes.csv").read_text() == (tmp_path / "full" / "episodes.csv").read_text()


def _mixed(cfg, alphas: list[float], decays: list[float]) -> list:
    """Solo configs of ``cfg`` whose agents differ in tiles.alpha and sarsa.trace_decay."""
    out = []
    for c, a, lam in zip(solo_configs(cfg), alphas, decays, strict=True):
        agent = dataclasses.replace(
            c.agent,
            tiles=dataclasses.replace(c.agent.tiles, alpha=a),
            sarsa=dataclasses.replace(c.agent.sarsa, trace_decay=lam),
        )
        out.append(dataclasses.replace(c, agent=agent))
    return out


def _run(cfgs: list):
    pop = build_population(cfgs)
    return pop, train_steps(pop, initial_loop_state(pop)).rows


@pytest.mark.parametrize("learner", ["qlearning", "sarsa"])
def test_agents_with_their_own_alpha_and_lambda_equal_their_solo_runs(learner: str) -> None:
    cfg = load_config(GRID, [*TINY, "agent.value=tiles", f"agent.learner={learner}", "agents=3", "seed=11"])
    cfgs = _mixed(cfg, [0.2, 0.5, 1.0], [0.0, 0.5, 0.95])
    assert len({group_key(c) for c in cfgs}) == 1  # per-agent keys: one population, not three
    pop, rows = _run(cfgs)
    for k in (0, 2):
        solo, solo_rows = _run([cfgs[k]])
        assert [r._replace(agent=0) for r in rows if r.agent == k] == solo_rows
        assert torch.equal(pop.value.w[k], solo.value.w[0])
    assert not torch.equal(pop.value.w[0], pop.value.w[2])  # the settings did differ


@pytest.mark.slow
def test_tiles_sarsa_learns_mountaincar_as_the_book() -> None:
    cfg = load_config(
        ROOT / "configs" / "mountaincar_tiles.yaml",
        ["episodes=20", "agents=4", "seed=1000", "env.max_steps=100000", "logging.tensorboard=false"],
    )
    pop = build_population(solo_configs(cfg))
    ls = train_steps(pop, initial_loop_state(pop))
    first = statistics.mean(r.length for r in ls.rows if r.episode == 1)
    last = statistics.mean(r.length for r in ls.rows if r.episode > 15)
    assert first > 400 and last < 250, (first, last)


def _script():
    spec = importlib.util.spec_from_file_location("reproduce_baselines", ROOT / "scripts" / "reproduce_baselines.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _cell(task: str, value: str, learner: str, figure: float, floats: int) -> dict:
    agents = [
        {"seed": 1000 + k, "episodes": 100, "eval_return100": figure + k, "solved_step": None, "failed": False}
        for k in range(5)
    ]
    return {
        "task": task,
        "value": value,
        "learner": learner,
        "overrides": _script().cell_overrides(task, value, learner, 5, 1000)[1],
        "first_ties": [{"eval_return100": figure - 50.0} for _ in agents],
        "status": "ok",
        "reward_threshold": figure + 3,
        "floats_per_agent": floats,
        "wall_s": 1.0,
        "agents": agents,
    }


def test_grid_cells_merge_into_the_raw_json_and_the_verdict_reads_them(tmp_path: Path, monkeypatch) -> None:
    pytest.importorskip("scipy")
    mod = _script()
    monkeypatch.setattr(mod, "RESULTS", tmp_path)
    figures = {("cartpole", "som"): 200.0, ("cartpole", "tiles"): 100.0, ("acrobot", "som"): -90.0}
    figures |= {("acrobot", "tiles"): -300.0, ("mountaincar", "som"): -200.0, ("mountaincar", "tiles"): -110.0}
    floats = {"som": 500, "tiles": 8000}
    monkeypatch.setattr(
        mod, "run_cell", lambda t, v, le, s, e: _cell(t, v, le, figures.get((t, v), 0.0), floats.get(v, 1))
    )
    mod.run_grid(["cartpole", "acrobot", "mountaincar"], ["tiles", "som"], ["sarsa"], 5, None)
    figures[("cartpole", "som")] = 50.0  # rerun one row: only its cells change
    mod.run_grid(["cartpole"], ["som"], ["sarsa"], 5, None)
    raw = json.loads((tmp_path / "baselines_raw_grid.json").read_text())
    assert len(raw["cells"]) == 6
    assert (
        next(c for c in raw["cells"] if c["task"] == "cartpole" and c["value"] == "som")["agents"][0]["eval_return100"]
        == 50.0
    )
    fig = mod.cell_figures(raw["cells"][0])  # sorted: mountaincar tiles first, eval -110 .. -106
    assert (fig["q1"], fig["median"], fig["q3"], fig["solved"]) == (-109.0, -108.0, -107.0, 2)
    cmp = {r["task"]: r["winner"] for r in mod.som_vs_tiles(raw["cells"])}
    assert cmp == {"mountaincar": "tiles", "cartpole": "tiles", "acrobot": "som"}
    text = "\n".join(mod.grid_section(raw))
    assert "the SOM beats tiles on 1 of 3 tasks (acrobot)" in text and "**no**" in text
    assert "- acrobot: SOM + Sarsa(lambda) (-88.0) against tiles + Sarsa(lambda) (-298.0): the SOM is better" in text
    # the same agents under the lowest-index tie rule, beside the random-ties figure
    assert "| tiles | Sarsa(lambda) | -108.0 random, -160.0 lowest index |" in text
    # a cell evaluated with lowest-index ties (an earlier round's) is marked and left out of the verdict
    raw["cells"][0]["overrides"] = [o for o in raw["cells"][0]["overrides"] if "eval_ties" not in o]
    assert "(lowest-index ties)" in "\n".join(mod.grid_section(raw))
    assert "mountaincar" not in {r["task"] for r in mod.som_vs_tiles(raw["cells"])}
