"""Classic control and Gymnasium envs end to end (issue 13): learning, step budget, population = solo, errors."""

from __future__ import annotations

import dataclasses
import json

import pytest
import torch

from somtd.config import ConfigError, load_config
from somtd.population import build_population, solo_configs
from somtd.run.loop import initial_loop_state, train_steps
from somtd.run.rollout import evaluation_episodes
from somtd.run.training import run_training

QUICK = ["logging.tensorboard=false", "logging.checkpoint_every=0", "pretrain.sample=500", "logging.eval_episodes=8"]


def _train(config: str, *sets: str):
    cfg = load_config(config, [*QUICK, *sets])
    pop = build_population(solo_configs(cfg))
    ls = train_steps(pop, initial_loop_state(pop))
    return pop, ls


def test_run_writes_the_evaluation_fields(tmp_path):
    cfg = load_config("cartpole.yaml", [*QUICK, "steps=64", "env.num_envs=4", "agents=2"])
    res = run_training(cfg, tmp_path / "run", progress=False)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    for entry in summary["agents"]:
        assert entry["total_steps"] == 64 and entry["eval_episodes"] == 8 and entry["reward_threshold"] == 475
        for key in ("eval_return100", "return_last100", "solved_step", "eval_collisions", "eval_distance"):
            assert key in entry
        assert entry["eval_return100"] > 0 and entry["eval_collisions"] is None
    assert res.summary == summary
    written = (tmp_path / "run" / "config.yaml").read_text()
    assert "rows: auto" not in written and "cols: auto" not in written  # resolved sizes are recorded


def test_bad_space_and_missing_model_are_one_line_errors():
    with pytest.raises(ConfigError) as exc:
        build_population(solo_configs(load_config(None, ["env.name=gym:Pendulum-v1", "agent.learner=qlearning"])))
    assert str(exc.value).startswith("env.name: ") and "\n" not in str(exc.value) and "continuous" in str(exc.value)
    with pytest.raises(ConfigError) as exc:
        build_population(solo_configs(load_config(None, ["env.name=gym:CartPole-v1"])))
    assert str(exc.value).startswith("agent.learner: td0_model needs an env model") and "\n" not in str(exc.value)
    with pytest.raises(ConfigError, match="env.name: "):
        build_population(solo_configs(load_config(None, ["env.name=gym:NoSuchEnv-v9", "agent.learner=qlearning"])))


def test_gym_population_equals_solo_runs():
    sets = ["steps=60", "env.num_envs=3", "agents=2", "agent.epsilon=0.2"]
    cfg = load_config("gym_qsom.yaml", [*QUICK, *sets])
    pop = build_population(solo_configs(cfg))
    ls = train_steps(pop, initial_loop_state(pop))
    assert ls.agent_steps.tolist() == [60, 60]
    for k, c in enumerate(solo_configs(cfg)):
        solo = build_population([c])
        sls = train_steps(solo, initial_loop_state(solo))
        assert [r._replace(agent=0) for r in ls.rows if r.agent == k] == sls.rows
        assert torch.equal(pop.value.q[k], solo.value.q[0]) and torch.equal(pop.value.w[k], solo.value.w[0])


@pytest.mark.slow
def test_cartpole_som_td0_learns():
    pop, ls = _train("cartpole.yaml", "steps=4000")
    ev = evaluation_episodes(pop)
    assert float(ev.ret.mean()) > 100  # random: about 22


@pytest.mark.slow
def test_mountaincar_som_td0_reaches_the_goal():
    pop, ls = _train("mountaincar.yaml", "steps=9600")
    assert max(r.ret for r in ls.rows) > -200  # random never reaches the goal within 200 steps


@pytest.mark.slow
def test_acrobot_som_td0_learns():
    pop, ls = _train("acrobot.yaml", "steps=4000")
    rets = [r.ret for r in ls.rows]
    assert len(rets) >= 6 and sum(rets) / len(rets) > -400  # random: about -480 (most episodes hit the cap)


@pytest.mark.slow
def test_gym_cartpole_qsom_learns_something():
    pop, ls = _train("gym_qsom.yaml", "steps=8000")
    rets = [r.ret for r in ls.rows]
    assert sum(rets[-20:]) / 20 > sum(rets[:20]) / 20


def test_step_budget_with_a_partial_last_step():
    """E does not divide steps: an agent stops at the first multiple of E that is >= steps."""
    cfg = load_config("cartpole.yaml", [*QUICK, "steps=10", "env.num_envs=4"])
    cfg = dataclasses.replace(cfg, agent=dataclasses.replace(cfg.agent, learner="random"))
    pop = build_population(solo_configs(cfg))
    ls = train_steps(pop, initial_loop_state(pop))
    assert ls.agent_steps.tolist() == [12]
