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
LEARN = ("logging.tensorboard=false", "logging.checkpoint_every=0", "seed=0")


def _train(config: str, *sets: str, base: tuple[str, ...] = tuple(QUICK)):
    cfg = load_config(config, [*base, *sets])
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


def _eval_means(pop) -> list[float]:
    """Mean evaluation return per agent (the evaluation protocol, ``logging.eval_episodes`` episodes each)."""
    ev = evaluation_episodes(pop)
    return [float(x) for x in ev.ret.mean(axis=-1)]


# The learning tests run the shipped configs at a fraction of their budget on seeds 0-2 (tuning seeds; the
# reported ones are 1000-1019) and check each against the figure measured with that exact setting (written in
# each docstring), with a margin for platform rounding. Full-budget results: docs/results/control.md
# (scripts/reproduce_control.py).


@pytest.mark.slow
def test_cartpole_som_td0_balances():
    """configs/cartpole.yaml (held-action look-ahead), 5,000 steps (a tenth of its budget), 3 agents, 5 episodes.

    Measured (2026-12-15, this test's setting, depth 4 x repeat 4): greedy means 500.0, 500.0, 500.0 (15 s). The
    one-step learner (cartpole_td0.yaml) in the same setting: 500.0, 296.4, 175.0, which this test rejects.
    Held out after 50,000 steps (seeds 1000-1019): 20/20 at >= 475, median 499.8 (docs/results/control_raw.json).
    """
    pop, _ = _train("cartpole.yaml", "steps=5000", "agents=3", "logging.eval_episodes=5", base=LEARN)
    means = _eval_means(pop)
    assert min(means) >= 499


@pytest.mark.slow
def test_cartpole_one_step_som_td0_balances():
    """configs/cartpole_td0.yaml (the paper's one-step look-ahead), 20,000 steps (40 %), 3 agents, 10 episodes.

    Measured (2026-12-15, this test's setting, eta2 0.6): greedy means 439.9, 452.2, 420.6 (mean 437.6; 4 s
    CPU); round 1's eta2 0.3 gives 435.4, 394.0, 382.0 (mean 403.8), which this test rejects. Random policy:
    about 22. Held out after 50,000 steps: median 484.7, 12/20 at >= 475 (docs/results/control_raw.json).
    """
    pop, _ = _train("cartpole_td0.yaml", "steps=20000", "agents=3", "logging.eval_episodes=10", base=LEARN)
    means = _eval_means(pop)
    assert sum(means) / 3 > 415 and min(means) > 390


@pytest.mark.slow
def test_mountaincar_som_lookahead_climbs():
    """configs/mountaincar.yaml (value sweeps, hold 8), 24,000 steps (60 % of its budget), 3 agents, 10 greedy eps.

    Measured (2026-12-15, this test's setting, round 6's config): greedy means -117.2, -96.4, -110.3 (mean
    -108.0); round 5's two-step look-ahead (no sweeps) -143.6, -124.7, -117.5 (mean -128.6) and the one-step
    mountaincar_td0.yaml -137.0, -149.4, -143.9 (mean -143.4) in the same setting, which this test rejects.
    After the full 40,000 steps the held-out seeds reach a median of -100.4 (docs/results/control_raw.json).
    """
    pop, _ = _train("mountaincar.yaml", "steps=24000", "agents=3", "logging.eval_episodes=10", base=LEARN)
    means = _eval_means(pop)
    assert sum(means) / 3 > -113 and max(means) > -100


@pytest.mark.slow
def test_mountaincar_som_td0_climbs():
    """configs/mountaincar_td0.yaml (one-step look-ahead), 24,000 steps (60 % of its budget), 3 agents, 10 greedy eps.

    Measured (2026-12-15, this test's setting): greedy means -137.0, -149.4, -143.9 (mean -143.4). A random
    policy never reaches the goal in 200 steps (-200); after the full 40,000 steps the held-out seeds reach a
    median of -114.8 (docs/results/control_raw.json).
    """
    pop, _ = _train("mountaincar_td0.yaml", "steps=24000", "agents=3", "logging.eval_episodes=10", base=LEARN)
    means = _eval_means(pop)
    assert sum(means) / 3 > -155 and min(means) > -170


@pytest.mark.slow
def test_acrobot_som_td0_swings_up():
    """configs/acrobot_td0.yaml, 10,000 steps (a fifth of its budget), 3 agents, 10 greedy episodes each.

    Measured (2026-12-15, this test's setting): greedy means -300.9, -262.5, -448.7 (mean -337.4). A random
    policy scores about -480 (Gymnasium's figure; most of its episodes hit the 500-step cap).
    """
    pop, _ = _train("acrobot_td0.yaml", "steps=10000", "agents=3", "logging.eval_episodes=10", base=LEARN)
    means = _eval_means(pop)
    assert sum(means) / 3 > -380 and max(means) > -300


@pytest.mark.slow
def test_acrobot_shipped_sweeps_swing_up():
    """configs/acrobot.yaml (SOM TD(0), value sweeps, hold 4), 20,000 steps (40 % of its budget), seeds 0-2, 10 eps.

    Measured (2026-12-15, this test's setting, round 6's config): greedy means -90.4, -97.0, -90.4 (mean -92.6;
    22 s); round 3-5's Sarsa(lambda) (acrobot_sarsa.yaml) reached a mean of -212.1 at this budget (seeds 2-4,
    below) and acrobot_td0.yaml -324.7, which this test rejects. After the full 50,000 steps the held-out seeds
    reach a median of -99.0 (docs/results/control_raw.json).
    """
    pop, _ = _train("acrobot.yaml", "steps=20000", "agents=3", "logging.eval_episodes=10", base=LEARN)
    means = _eval_means(pop)
    assert sum(means) / 3 > -100 and max(means) > -95


@pytest.mark.slow
def test_acrobot_som_sarsa_swings_up():
    """configs/acrobot_sarsa.yaml (SOM Sarsa(lambda), acrobot.yaml until round 6), 20,000 steps, seeds 2-4, 10 eps.

    Measured (2026-12-15, this test's setting, accumulating traces, eta2 0.5): greedy means -172.2, -317.2,
    -146.8 (median -172.2, mean -212.1); acrobot_td0.yaml (SOM TD(0)) in the same setting: -315.9, -450.3,
    -207.8 (median -315.9, mean -324.7), which this test rejects. Seeds 2-4 rather than 0-2: seed 1 is one of
    the seeds Sarsa(lambda) with replacing traces failed on (-500 after 40,000 steps). After the full 50,000
    steps the held-out seeds reach a median of -118.5 (docs/results/control_raw.json).
    """
    pop, _ = _train("acrobot_sarsa.yaml", "steps=20000", "agents=3", "seed=2", "logging.eval_episodes=10", base=LEARN)
    means = sorted(_eval_means(pop))
    assert means[1] > -200 and sum(means) / 3 > -260


@pytest.mark.slow
def test_gym_cartpole_qsom_improves():
    """configs/gym_qsom.yaml (gym:CartPole-v1), 20,000 steps, 2 agents: training returns, first vs last 100.

    Measured (2026-12-15, this test's setting, eta2 1.0): first 100 episodes 10.14 and 9.85, last 100 129.2
    and 104.8 (mean 117.0); round 1's eta2 0.3 reached 77.6 and 28.0 (mean 52.8), which this test rejects. The
    test checks the training returns (they carry the config's epsilon of 0.1); the greedy evaluation of the
    full 100,000 steps on the native env is in docs/results/control_raw.json (mean 289.6 over 20 held-out seeds).
    """
    _, ls = _train("gym_qsom.yaml", "steps=20000", "agents=2", "logging.eval_episodes=0", base=LEARN)
    first, last = [], []
    for k in range(2):
        rets = [r.ret for r in ls.rows if r.agent == k]
        first.append(sum(rets[:100]) / 100)
        last.append(sum(rets[-100:]) / 100)
    assert all(b > 5 * a for a, b in zip(first, last, strict=True)) and sum(last) / 2 > 90


def test_step_budget_with_a_partial_last_step():
    """E does not divide steps: an agent stops at the first multiple of E that is >= steps."""
    cfg = load_config("cartpole.yaml", [*QUICK, "steps=10", "env.num_envs=4"])
    cfg = dataclasses.replace(cfg, agent=dataclasses.replace(cfg.agent, learner="random"))
    pop = build_population(solo_configs(cfg))
    ls = train_steps(pop, initial_loop_state(pop))
    assert ls.agent_steps.tolist() == [12]


def test_control_md_is_generated_from_the_committed_raw_json():
    """docs/results/control.md is what scripts/reproduce_control.py makes of the committed raw JSON."""
    import importlib.util
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    spec = importlib.util.spec_from_file_location("reproduce_control", root / "scripts" / "reproduce_control.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    results = root / "docs" / "results"
    raw = json.loads((results / "control_raw.json").read_text())
    tuning = json.loads((results / "control_tuning.json").read_text())
    assert mod.tables(raw, tuning) == (results / "control.md").read_text()
