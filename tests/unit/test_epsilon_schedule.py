"""``agent.epsilon_final`` / ``agent.epsilon_decay_steps``: the linear exploration schedule of the training loop.

The epsilon each act (and Sarsa's next-action choice in learn) sees against the plain formula, one-line config
errors through somtd-train, kill/resume == uninterrupted with a schedule on, and population == solo when agents
have different schedules.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import TINY_GRID_QUIET

from somtd.cli.train import main
from somtd.config import load_config
from somtd.population import build_population, group_key, solo_configs
from somtd.run.loop import initial_loop_state, scheduled_epsilon, train_steps
from somtd.run.training import run_training

ROOT = Path(__file__).resolve().parents[2]
GRID = str(ROOT / "configs" / "gridworld.yaml")
TINY = list(TINY_GRID_QUIET)


def oracle(start: float, final: float, decay: int, t: int) -> float:
    """The schedule as the docs state it: linear from start to final over ``decay`` steps, then final."""
    return final if t >= decay else start + (final - start) * t / decay


def _with(cfg, **agent):
    return dataclasses.replace(cfg, agent=dataclasses.replace(cfg.agent, **agent))


def _rows(cfgs):
    pop = build_population(cfgs)
    return pop, train_steps(pop, initial_loop_state(pop)).rows


def test_scheduled_epsilon_at_start_mid_end_and_after():
    sched = (
        np.array([1.0, 0.5, 0.1]),  # start [A]
        np.array([0.05, 0.01, 0.1]),  # final [A]
        np.array([1000.0, 30.0, 1.0]),  # decay [A]
    )
    for t in (0, 1, 15, 500, 999, 1000, 1001, 10**9):
        eps = scheduled_epsilon(sched, torch.full((3,), t, dtype=torch.int64))  # [A]
        assert eps.dtype == torch.float32
        want = [oracle(1.0, 0.05, 1000, t), oracle(0.5, 0.01, 30, t), 0.1]
        assert eps.tolist() == pytest.approx(want, abs=1e-7), t
    end = scheduled_epsilon(sched, torch.tensor([1000, 30, 0]))  # [A]
    assert torch.equal(end, torch.tensor([0.05, 0.01, 0.1], dtype=torch.float32))  # exactly final from the end on


@pytest.mark.parametrize("learner", ["qlearning", "sarsa", "td0_model"])
def test_learner_sees_the_scheduled_epsilon_at_every_step(learner):
    e = 2
    cfg = load_config(GRID, [*TINY, f"agent.learner={learner}", "agents=2", f"env.num_envs={e}"])
    cfg = dataclasses.replace(cfg, episodes=0, steps=60)
    cfgs = [
        _with(solo_configs(cfg)[0], epsilon=1.0, epsilon_final=0.05, epsilon_decay_steps=40),
        _with(solo_configs(cfg)[1], epsilon=0.5, epsilon_final=0.2, epsilon_decay_steps=7),
    ]
    pop = build_population(cfgs)
    seen_act, seen_learn = [], []
    act, learn = pop.learner.act, pop.learner.learn

    def rec_act(*args, **kw):
        seen_act.append(pop.learner.epsilon.tolist())
        return act(*args, **kw)

    def rec_learn(*args, **kw):
        seen_learn.append(pop.learner.epsilon.tolist())
        return learn(*args, **kw)

    pop.learner.act, pop.learner.learn = rec_act, rec_learn
    ls = train_steps(pop, initial_loop_state(pop))
    assert ls.agent_steps.tolist() == [60, 60]
    assert len(seen_act) == len(seen_learn) == 30
    for k in range(30):  # act k is taken at agent step k*E; learn k chooses (Sarsa) the action of step (k+1)*E
        want_act = [oracle(1.0, 0.05, 40, k * e), oracle(0.5, 0.2, 7, k * e)]
        want_learn = [oracle(1.0, 0.05, 40, (k + 1) * e), oracle(0.5, 0.2, 7, (k + 1) * e)]
        assert seen_act[k] == pytest.approx(want_act, abs=1e-7), k
        assert seen_learn[k] == pytest.approx(want_learn, abs=1e-7), k
    assert seen_act[0] == [1.0, 0.5] and seen_act[-1][1] == pytest.approx(0.2)


def test_a_schedule_that_stays_put_is_the_constant_epsilon_run():
    cfg = load_config(GRID, [*TINY, "agent.learner=qlearning", "agent.epsilon=0.3", "episodes=6"])
    _, const = _rows(solo_configs(cfg))
    _, flat = _rows(solo_configs(_with(cfg, epsilon_final=0.3, epsilon_decay_steps=50)))
    _, decayed = _rows(solo_configs(_with(cfg, epsilon=1.0, epsilon_final=0.3, epsilon_decay_steps=500)))
    assert flat == const
    assert decayed != const  # the schedule does change the run


def _bad(tmp_path, capsys, *sets):
    argv = ["--config", GRID, "--logdir", str(tmp_path), "--quiet"]
    for s in [*TINY, *sets]:
        argv += ["--set", s]
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("somtd-train: error: "), err
    return err[0]


@pytest.mark.parametrize(
    ("sets", "key"),
    [
        (("agent.epsilon_final=1.5", "agent.epsilon_decay_steps=10"), "agent.epsilon_final"),
        (("agent.epsilon_final=-0.1", "agent.epsilon_decay_steps=10"), "agent.epsilon_final"),
        (("agent.epsilon_final=0.05", "agent.epsilon_decay_steps=-3"), "agent.epsilon_decay_steps"),
        (("agent.epsilon_final=0.05",), "agent.epsilon_final"),
        (("agent.epsilon_decay_steps=100",), "agent.epsilon_decay_steps"),
        (("agent.epsilon_final=0.05", "agent.epsilon_decay_steps=2.5"), "agent.epsilon_decay_steps"),
        (("agent.learner=random", "agent.epsilon_final=0.05", "agent.epsilon_decay_steps=10"), "agent.epsilon_final"),
    ],
)
def test_bad_schedules_are_one_line_errors_naming_the_key(tmp_path, capsys, sets, key):
    line = _bad(tmp_path, capsys, *sets)
    assert f"{key}:" in line, line
    assert not any(tmp_path.iterdir())  # nothing left behind


@pytest.mark.parametrize("learner", ["qlearning", "sarsa"])
def test_resume_with_a_schedule_equals_the_uninterrupted_run(tmp_path, learner):
    sets = ["agent.epsilon=1.0", "agent.epsilon_final=0.05", "agent.epsilon_decay_steps=3000", "episodes=10"]
    cfg = load_config(GRID, [*TINY, f"agent.learner={learner}", "agents=2", "env.num_envs=2", *sets])
    full = run_training(cfg, tmp_path / "full", progress=False)
    part = run_training(cfg, tmp_path / "part", progress=False, stop_after_episodes=3)
    assert 3 <= len(part.rows) < len(full.rows)
    assert full.rows[-1] != part.rows[-1]
    restored = torch.load(tmp_path / "part" / "checkpoint.pt", weights_only=True)["loop"]["agent_steps"]  # [A]
    pop = build_population(solo_configs(cfg))
    seen, act = [], pop.learner.act
    pop.learner.act = lambda *a, **kw: seen.append(pop.learner.epsilon.tolist()) or act(*a, **kw)
    run_training(cfg, tmp_path / "part", progress=False, resume=True, pop=pop)
    assert seen[0] == pytest.approx([oracle(1.0, 0.05, 3000, int(t)) for t in restored], abs=1e-7)
    assert 0.05 < min(seen[0]) < 1.0  # resumed mid-schedule
    assert (tmp_path / "part" / "episodes.csv").read_text() == (tmp_path / "full" / "episodes.csv").read_text()
    assert (tmp_path / "part" / "summary.json").read_text() == (tmp_path / "full" / "summary.json").read_text()


@pytest.mark.parametrize("learner", ["qlearning", "sarsa"])
def test_agents_with_their_own_schedules_equal_their_solo_runs(learner):
    cfg = load_config(GRID, [*TINY, f"agent.learner={learner}", "agents=3", "seed=5", "episodes=6"])
    solos = solo_configs(cfg)
    cfgs = [
        _with(solos[0], epsilon=1.0, epsilon_final=0.05, epsilon_decay_steps=300),
        _with(solos[1], epsilon=0.5, epsilon_final=0.01, epsilon_decay_steps=80),
        _with(solos[2], epsilon=0.1),  # no schedule: its constant epsilon
    ]
    assert len({group_key(c) for c in cfgs}) == 1  # per-agent keys: one population
    pop, rows = _rows(cfgs)
    for k in range(3):
        solo, solo_rows = _rows([cfgs[k]])
        assert [r._replace(agent=0) for r in rows if r.agent == k] == solo_rows, k
        assert torch.equal(pop.value.v[k], solo.value.v[0]), k
