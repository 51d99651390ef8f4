"""Dyna-style planning for the model-based TD(0) learner (tracker issue 7)."""

from __future__ import annotations

import pytest
import torch

from somtd import rng
from somtd.config import ConfigError, load_config
from somtd.learners._planning_kernels import draw_slots
from somtd.learners.planning import PlanningTD0
from somtd.learners.td0 import TD0Model
from somtd.population import build_population, solo_configs
from somtd.run.loop import initial_loop_state, train_steps
from somtd.run.rollout import greedy_rollout


def _pop(cfg_path: str, overrides: list[str]):
    cfg = load_config(cfg_path, ["logging.tensorboard=false", *overrides])
    return build_population(solo_configs(cfg))


def test_config_wiring_and_validation():
    assert isinstance(_pop("configs/gridworld_table.yaml", []).learner, TD0Model)
    pop = _pop("configs/gridworld_table.yaml", ["agent.planning.steps=3", "agent.planning.batch=5"])
    assert isinstance(pop.learner, PlanningTD0)
    assert (pop.learner.planning_steps, pop.learner.planning_batch) == (3, 5)
    with pytest.raises(ConfigError, match="agent.planning.steps"):
        load_config("configs/gridworld.yaml", ["agent.planning.steps=-1"])
    with pytest.raises(ConfigError, match="agent.planning.steps"):
        load_config("configs/gridworld.yaml", ["agent.planning.steps=2", "agent.learner=qlearning"])


def test_planning_backup_equals_value_iteration_on_the_table():
    """One planning step on the table, batch covering a remembered state, equals the Bellman backup there."""
    pop = _pop(
        "configs/gridworld_table.yaml",
        ["agents=1", "agent.planning.steps=1", "agent.planning.batch=1", "agent.planning.buffer=1"],
    )
    env, learner, value = pop.env, pop.learner, pop.value
    state, obs = env.reset()
    value.v[0] = -torch.arange(env.num_states, dtype=torch.float32)  # [S] distinct values
    learner.act(env, state, obs, 0)
    learner._remember(obs)
    start = env.start_index
    nxt = env._next[start]  # [K]
    ok = env._valid[start]  # [K]
    expect = max(
        -1.0 + (0.0 if int(n) == env.goal_index else float(value.v[0, n]))
        for n, o in zip(nxt.tolist(), ok.tolist(), strict=True)
        if o
    )
    learner.plan(torch.tensor([True]))
    assert float(value.v[0, start]) == expect


def test_buffer_is_a_bounded_ring():
    pop = _pop(
        "configs/gridworld_table.yaml",
        ["agents=2", "episodes=2", "env.num_envs=3", "agent.planning.steps=1", "agent.planning.buffer=7"],
    )
    train_steps(pop, initial_loop_state(pop))
    assert pop.learner._buf["obs"].shape == (2, 7, 2)
    assert pop.learner._filled == 7


def test_planning_is_deterministic_and_agents_match_solo_runs():
    over = ["episodes=3", "env.max_steps=150", "agent.planning.steps=2", "agent.planning.batch=4", "agent.epsilon=0.1"]

    def run(extra):
        pop = _pop("configs/gridworld.yaml", [*over, *extra])
        ls = train_steps(pop, initial_loop_state(pop))
        return pop.value.v.clone(), [r[:5] for r in ls.rows if r.agent == (1 if "agents=3" in extra else 0)]

    v1, rows1 = run(["agents=3", "seed=4"])
    v2, rows2 = run(["agents=3", "seed=4"])
    assert torch.equal(v1, v2) and rows1 == rows2
    v_solo, rows_solo = run(["agents=1", "seed=5"])
    # batched bmm reductions over the planning batch may block differently for A = 3 and A = 1: equal to float
    # rounding, not bit for bit (the episodes, i.e. every decision, are identical)
    torch.testing.assert_close(v1[1], v_solo[0], rtol=1e-5, atol=1e-4)
    assert [r[2:] for r in rows1] == [r[2:] for r in rows_solo]


def test_static_feature_backups_equal_the_per_backup_path_winner_readout():
    """Winner readout (exact features at any batch shape): the batched backups on remembered features give the
    same output weights, bit for bit, as the per-backup path that evaluates every drawn state afresh; and they
    do run (the feature buffer exists and the backups move the values)."""
    over = ["agents=2", "episodes=2", "env.max_steps=60", "pretrain.epochs=5", "agent.som.readout=winner"]
    over += ["agent.planning.steps=3", "agent.planning.batch=5", "agent.epsilon=0.2"]

    def run(static: bool, steps: int):
        pop = _pop("configs/gridworld.yaml", over)
        pop.learner.fused = False  # the torch ops (the fused kernel sums in another order: see the next test)
        if not static:
            pop.value.static_features = lambda: False  # the per-backup path (and no feature buffer)
        ls = initial_loop_state(pop)
        train_steps(pop, ls, should_stop=lambda s: s.step >= steps)
        return pop

    fast, slow = run(True, 80), run(False, 80)
    assert fast.learner._fbuf is not None and slow.learner._fbuf is None
    assert torch.equal(fast.value.v, slow.value.v)
    assert not torch.equal(fast.value.v, run(True, 40).value.v)


@pytest.mark.parametrize("lower_only", [True, False])
@pytest.mark.parametrize("readout", ["soft", "winner"])
def test_fused_backups_equal_the_torch_backups(readout: str, lower_only: bool):
    """The fused CPU kernel (one call per step) gives the output weights of the torch backups within 1e-6
    relative, one step at a time from the same state, at several points of a run (an inactive agent keeps its
    values; the backups do move the others)."""
    over = ["agents=3", "episodes=50", "env.max_steps=60", "pretrain.epochs=5", f"agent.som.readout={readout}"]
    over += ["agent.planning.steps=3", "agent.planning.batch=5", "agent.epsilon=0.2"]
    pop = _pop("configs/gridworld.yaml", [*over, f"agent.planning.lower_only={str(lower_only).lower()}"])
    learner, value = pop.learner, pop.value
    ls = initial_loop_state(pop)
    active = torch.tensor([True, False, True])  # [A]
    for stop in (40, 90, 140):
        train_steps(pop, ls, should_stop=lambda s, stop=stop: s.step >= stop)
        assert learner._fbuf is not None
        v0 = value.v.clone()  # [A, N]
        learner.plan(active)
        fused = value.v.clone()  # [A, N]
        value.v.copy_(v0)
        learner._plan_torch(learner._draw_indices(), active.view(-1, 1).expand(-1, learner.planning_batch))
        rel = ((fused - value.v).abs() / value.v.abs().clamp_min(1e-3)).max()
        assert float(rel) < 1e-6, (stop, float(rel))
        assert torch.equal(fused[1], v0[1]) and not torch.equal(fused, v0)
        value.v.copy_(fused)


def test_fused_draw_equals_the_torch_draw():
    """The kernel's slot draw gives the integers of ``rng.randint`` (``_draw_indices``), at any step and fill."""
    pop = _pop(
        "configs/gridworld.yaml", ["agents=4", "seed=1099511627776", "agent.planning.steps=3", "agent.planning.batch=7"]
    )
    learner = pop.learner
    for step, filled in ((0, 1), (5, 16), (123457, 1999), (10**9, 2048)):
        learner._step, learner._filled = step, filled
        got = draw_slots(learner.seeds, rng.STREAM_PLANNING, step * 3, 3, 7, filled)  # [A, P*M]
        assert torch.equal(got, learner._draw_indices()), step


@pytest.mark.slow
def test_table_planning_reaches_the_optimum_within_10_episodes():
    """Tabular Dyna on paper17: 4 backups of 16 remembered states per step; every seed scores the optimal
    return -52 within 10 episodes (without planning the table needs a median 27.5)."""
    pop = _pop("configs/gridworld_table.yaml", ["agents=4", "episodes=10", "agent.planning.steps=4"])
    ls = train_steps(pop, initial_loop_state(pop))
    for k in range(4):
        assert any(r.ret == -52 for r in ls.rows if r.agent == k), k
    assert greedy_rollout(pop).greedy_lengths() == [52] * 4


@pytest.mark.slow
def test_som_planning_reaches_the_optimum_within_10_episodes():
    """10x10 soft SOM (configs/gridworld.yaml) with 4 one-sided backups of 16 remembered states per real step:
    at least 3 of 4 seeds score the optimal return -52 within 10 episodes and walk the optimal greedy path
    (measured on seeds 0-7: first optimal episode 4-9, greedy path 52 on 8/8; the paper's learner: median 20.5)."""
    pop = _pop("configs/gridworld.yaml", ["agents=4", "episodes=10", "agent.planning.steps=4"])
    ls = train_steps(pop, initial_loop_state(pop))
    hit = [any(r.ret == -52 for r in ls.rows if r.agent == k) for k in range(4)]
    assert sum(hit) >= 3, hit
    assert sum(n == 52 for n in greedy_rollout(pop).greedy_lengths()) >= 3
