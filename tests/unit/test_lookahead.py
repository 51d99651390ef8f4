"""The multi-step model look-ahead (``agent.lookahead_depth``, ``somtd.learners.lookahead``) and ``model_states``.

The batched tree against a plain recursive loop over actions (terminal successors included), ``model_states``
against ``model``, depth 1 against the existing act, population == solo at depth 2, the one-step TD target at
every depth, and the one-line config errors through somtd-train.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import pytest
import torch

from somtd.cli.train import main
from somtd.config import load_config
from somtd.envs.base import EnvProtocolError
from somtd.envs.classic import Acrobot, CartPole, MountainCar
from somtd.envs.classic.common import ClassicControlEnv
from somtd.learners import lookahead
from somtd.learners.td0 import epsilon_greedy
from somtd.population import build_population, group_key, solo_configs
from somtd.run.loop import initial_loop_state, train_steps

ROOT = Path(__file__).resolve().parents[2]
CARTPOLE = str(ROOT / "configs" / "cartpole_td0.yaml")  # the one-step settings (cartpole.yaml: depth 4)
MOUNTAINCAR = str(ROOT / "configs" / "mountaincar.yaml")
ACROBOT = str(ROOT / "configs" / "acrobot_td0.yaml")
GRID = str(ROOT / "configs" / "gridworld.yaml")
SMALL = ["pretrain.sample=300", "pretrain.epochs=3", "logging.tensorboard=false", "logging.eval_episodes=0"]
SMALL += ["logging.eval_every=0", "logging.image_every=0", "env.num_envs=4"]
SMALL += ["agent.som.rows=6", "agent.som.cols=6"]  # a fixed map: no sizing pass over the representative states
TINY_GRID = ["env.gridworld.map=tiny5", "agent.som.rows=4", "agent.som.cols=4", "pretrain.epochs=5"]
TINY_GRID += ["logging.tensorboard=false", "logging.image_every=0", "logging.eval_every=0"]


def _population(config: str, *sets: str):
    cfg = load_config(config, [*SMALL, *sets])
    pop = build_population(solo_configs(cfg))
    g = torch.Generator().manual_seed(7)
    # output weights with structure, so that the look-ahead's choices depend on V
    pop.value.v.copy_(torch.randn(pop.value.v.shape, generator=g) * 5.0)  # [A, N]
    return pop


@functools.cache
def _scorer(config: str):
    """One population per config for the tree-against-oracle tests (3 agents, gamma 0.9, structured V).

    ``tree_scores`` takes the depth and the hold as arguments, and nothing here changes the population, so every
    depth and hold of a config scores on the same one instead of building (and pre-classifying) its own.
    """
    return _population(config, "agents=3", "agent.gamma=0.9")


def _oracle(env, learner, s: torch.Tensor, depth: int) -> torch.Tensor:
    """Q_depth [A, K] of the physical states ``s`` [A, n] (one env per agent) by a plain recursion over actions."""
    state = env.state_at(s.unsqueeze(1))  # [A, 1]
    pred = env.model(state)
    out = []
    for k in range(env.num_actions):
        if depth == 1:
            cont = learner.value.value(pred.next_obs[:, :, k].contiguous())[:, 0]  # [A]
        else:
            succ = env.successor(s, torch.full(s.shape[:1], k, dtype=torch.int64))  # [A, n]
            child = _oracle(env, learner, succ, depth - 1)  # [A, K']
            child_valid = env.model(env.state_at(succ.unsqueeze(1))).valid[:, 0]  # [A, K']
            cont = torch.where(child_valid, child, torch.tensor(-torch.inf)).amax(dim=-1)  # [A]
        cont = torch.where(pred.terminated[:, 0, k], torch.zeros_like(cont), cont)  # [A]
        out.append(learner.gamma * cont + pred.reward[:, 0, k])  # [A]
    return torch.stack(out, dim=-1)  # [A, K]


def _edge_states(kind: str) -> torch.Tensor:
    """[A=3, E=3, n] states near termination, so that the trees hold terminal successors."""
    if kind == "cartpole":
        rows = [[0.0, 0.0, 0.0, 0.0], [2.35, 1.5, 0.05, 0.3], [0.1, -0.2, -0.19, -1.2]]
        rows += [[-2.3, -2.0, 0.0, 0.5], [0.0, 0.3, 0.2, 0.9], [1.0, 0.0, 0.01, -0.1]]
        rows += [[0.5, 0.5, 0.18, 0.1], [-0.5, -1.0, -0.1, 0.0], [2.39, 0.1, 0.0, 0.0]]
    else:  # mountaincar
        rows = [[-0.5, 0.0], [0.47, 0.02], [0.49, 0.001], [-1.2, -0.01], [0.3, 0.06], [0.45, 0.035]]
        rows += [[-0.9, 0.05], [0.499, -0.0005], [0.0, 0.0]]
    return torch.tensor(rows, dtype=torch.float64).view(3, 3, -1)  # [A, E, n]


@pytest.mark.parametrize(("config", "kind"), [(CARTPOLE, "cartpole"), (MOUNTAINCAR, "mountaincar")])
@pytest.mark.parametrize("depth", [2, 3, 4])
def test_the_batched_tree_is_the_recursive_look_ahead(config, kind, depth):
    pop = _scorer(config)
    env, learner = pop.env, pop.learner
    s = _edge_states(kind)  # [A, E, n]
    q, valid = lookahead.tree_scores(learner, env, env.state_at(s), depth)  # [A, E, K] each
    assert q.shape == (3, 3, env.num_actions) and bool(valid.all())
    for e in range(3):
        want = _oracle(env, learner, s[:, e], depth)  # [A, K]
        torch.testing.assert_close(q[:, e], want, rtol=1e-5, atol=1e-4)
    # the cases do reach terminal successors inside the trees (the cut is exercised), and the cut matters
    levels = lookahead.expand(env, env.state_at(s), depth)
    assert any(bool(p.terminated.any()) for p in levels[1:]) or bool(levels[0].terminated.any())
    v_ref = learner.score(levels[0].next_obs, levels[0].reward, levels[0].terminated)  # [A, E, K]
    assert not torch.allclose(q, v_ref)  # deeper is not the one-step score here


def test_a_terminal_successor_cuts_its_subtree():
    # a pole past 12 degrees after either push: both actions terminate, Q_d = r for every d
    pop = _population(CARTPOLE, "agents=1", "agent.lookahead_depth=3")
    env = pop.env
    state = env.state_at(torch.tensor([[[0.0, 0.0, 0.2, 2.0]]], dtype=torch.float64))  # [A, E, n]
    assert bool(env.model(state).terminated.all())
    for depth in (1, 2, 3):
        q, _ = lookahead.tree_scores(pop.learner, env, state, depth)  # [A, E, K]
        assert q.tolist() == [[[1.0, 1.0]]], depth


@pytest.mark.parametrize("cls", [CartPole, MountainCar, Acrobot])
def test_model_states_are_the_models_successors(cls):
    env = cls(3, 5, None, torch.arange(3))
    state, _ = env.reset()
    k = env.num_actions
    for t in range(25):
        before = state.s.clone()  # [A, E, n]
        level = state
        for _ in range(3):  # the successors of successors, as the tree feeds them back
            pred = env.model(level)
            succ = env.model_states(level)
            a, m, _, d = pred.next_obs.shape  # A, M, K, D
            assert succ.s.shape == (a, m * k, env.state_dim)
            assert torch.equal(env.observe(succ), pred.next_obs.reshape(a, m * k, d))  # the same floats
            assert torch.equal(env._terminal(succ.s.unbind(-1)), pred.terminated.reshape(a, m * k))
            assert torch.equal(succ.t, level.t.repeat_interleave(k, dim=1))  # clock kept, no reset
            assert torch.equal(succ.episode, level.episode.repeat_interleave(k, dim=1))
            for j in range(k):  # row e*K + j is the step under action j (before any reset)
                step = env.step(level, torch.full(level.t.shape, j, dtype=torch.int64))
                assert torch.equal(env.observe(succ)[:, j::k], step.next_obs)
            level = succ
        assert torch.equal(state.s, before)  # the state itself is untouched
        state = env.step(state, torch.randint(0, k, (3, 5), generator=torch.Generator().manual_seed(t))).state


def test_cartpole_fused_model_agrees_with_model_states_on_wide_states():
    env = CartPole(2, 3, None, torch.arange(2))
    g = torch.Generator().manual_seed(3)
    s = (torch.rand((2, 3, 4), generator=g, dtype=torch.float64) - 0.5) * torch.tensor([5.0, 6.0, 0.45, 7.0])
    level = env.state_at(s)
    for _ in range(4):
        pred = env.model(level)  # the fused numba pass
        succ = env.model_states(level)  # the torch integrator
        a, m, k, d = pred.next_obs.shape
        assert torch.equal(env.observe(succ), pred.next_obs.reshape(a, m * k, d))
        assert torch.equal(env._terminal(succ.s.unbind(-1)), pred.terminated.reshape(a, m * k))
        level = succ


def test_gridworld_model_states():
    cfg = load_config(GRID, [*TINY_GRID, "agents=2", "env.num_envs=3"])
    env = build_population(solo_configs(cfg)).env
    state = env.state_at(torch.tensor([[0, 1, 6], [5, 7, 12]]))
    pred = env.model(state)
    succ = env.model_states(state)
    assert torch.equal(env.observe(succ), pred.next_obs.reshape(2, 3 * 4, 2))
    assert succ.cell.shape == (2, 12) and torch.equal(succ.t, torch.zeros(2, 12, dtype=torch.int64))
    assert env.supports("model_states")


def _train(cfgs, patch=None):
    pop = build_population(cfgs)
    if patch is not None:
        patch(pop)
    ls = train_steps(pop, initial_loop_state(pop))
    return pop, ls.rows


def test_depth_one_is_the_existing_act():
    cfg = load_config(CARTPOLE, [*SMALL, "agents=2", "steps=600", "agent.epsilon=0.1"])
    pop, rows = _train(solo_configs(cfg))
    assert pop.learner.lookahead_depth == 1 and rows  # finished episodes to compare

    def tree_act(pop):  # every act through the tree at depth 1 (no feature reuse, no fused act)
        learner = pop.learner

        def act(env, state, obs, step, greedy=False):
            learner._succ = None
            q, valid = lookahead.tree_scores(learner, env, state, 1)  # [A, E, K] each
            return epsilon_greedy(q, valid, learner.epsilon, learner.seeds, step, greedy, learner.eval_ties)

        learner.act = act

    pop_tree, rows_tree = _train(solo_configs(cfg), tree_act)
    assert rows_tree == rows
    assert torch.equal(pop_tree.value.v, pop.value.v)


def test_the_td_target_stays_one_step():
    # epsilon 1: every action is the random one, whatever Q says, so every depth sees the same transitions and
    # must learn the same values (the target is r + gamma V(s') of the real step at every depth)
    runs = []
    for depth in (1, 2, 3):
        sets = ["agents=2", "steps=400", "agent.epsilon=1", f"agent.lookahead_depth={depth}"]
        cfg = load_config(CARTPOLE, [*SMALL, *sets])
        runs.append(_train(solo_configs(cfg)))
    assert runs[0][1]  # finished episodes to compare
    for pop, rows in runs[1:]:
        assert rows == runs[0][1]
        assert torch.equal(pop.value.v, runs[0][0].value.v)
    # and with epsilon 0.05 the depth changes what is learned
    cfg = load_config(CARTPOLE, [*SMALL, "agents=2", "steps=800", "agent.epsilon=0.05"])
    base = _train(solo_configs(cfg))[0].value.v
    deep = _train(solo_configs(dataclasses.replace(cfg, agent=dataclasses.replace(cfg.agent, lookahead_depth=3))))
    assert not torch.equal(deep[0].value.v, base)


# mountaincar.yaml (round 6: a 30x30 map, value sweeps) exposes a defect of the learner's value path: its batched
# products (torch.bmm in somtd/values/som_value.py) pick their kernel by the batch size A, so an agent of a
# population differs from its solo run by an ulp that training amplifies (per-agent products make it pass)
BMM_DEFECT = pytest.mark.xfail(strict=True, reason="batched value products differ between A = 3 and A = 1")


@pytest.mark.parametrize("config", [CARTPOLE, pytest.param(MOUNTAINCAR, marks=BMM_DEFECT)])
def test_population_equals_solo_at_depth_two(config):
    cfg = load_config(config, [*SMALL, "agents=3", "seed=4", "steps=600", "agent.lookahead_depth=2"])
    solos = solo_configs(cfg)
    cfgs = [solos[0], dataclasses.replace(solos[1], agent=dataclasses.replace(solos[1].agent, epsilon=0.2)), solos[2]]
    pop, rows = _train(cfgs)
    for k in range(3):
        solo, solo_rows = _train([cfgs[k]])
        assert [r._replace(agent=0) for r in rows if r.agent == k] == solo_rows, k
        assert torch.equal(pop.value.v[k], solo.value.v[0]), k


def test_the_depth_is_structural():
    cfg = load_config(CARTPOLE, [*SMALL])
    deeper = dataclasses.replace(cfg, agent=dataclasses.replace(cfg.agent, lookahead_depth=2))
    assert group_key(cfg) != group_key(deeper)  # a sweep over it trains one population per depth
    with pytest.raises(ValueError, match="agree"):
        build_population([cfg, dataclasses.replace(deeper, seed=1)])


def _bad(tmp_path, capsys, config, *sets):
    argv = ["--config", config, "--logdir", str(tmp_path), "--quiet"]
    for s in sets:
        argv += ["--set", s]
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("somtd-train: error: agent.lookahead_depth: "), err
    assert not any(tmp_path.iterdir())  # nothing left behind
    return err[0]


@pytest.mark.parametrize(
    ("sets", "words"),
    [
        (("agent.lookahead_depth=0",), "1..6"),
        (("agent.lookahead_depth=7",), "1..6"),
        (("agent.lookahead_depth=-2",), "1..6"),
        (("agent.lookahead_depth=2", "agent.learner=qlearning"), "td0_model"),
        (("agent.lookahead_depth=2", "agent.planning.steps=1"), "planning"),
    ],
)
def test_bad_depths_are_one_line_errors(tmp_path, capsys, sets, words):
    assert words in _bad(tmp_path, capsys, CARTPOLE, *sets)


def test_a_non_integer_depth_is_a_one_line_error(tmp_path, capsys):
    argv = ["--config", CARTPOLE, "--logdir", str(tmp_path), "--quiet", "--set", "agent.lookahead_depth=2.5"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "agent.lookahead_depth" in err[0], err


def test_an_env_without_model_states_is_refused_at_build(tmp_path, capsys):
    khepera = str(ROOT / "configs" / "khepera.yaml")
    tiny = ["agent.som.rows=4", "agent.som.cols=4", "pretrain.sample=200", "pretrain.epochs=2", "episodes=1"]
    line = _bad(tmp_path, capsys, khepera, "agent.lookahead_depth=2", *tiny)
    assert "needs an env with model_states" in line and "KheperaEnv" in line
    env = build_population(solo_configs(load_config(khepera, tiny))).env
    assert not env.supports("model_states")
    with pytest.raises(EnvProtocolError, match="model_states"):
        env.model_states(None)
    lookahead.check_env(env, 1)  # depth 1 needs nothing more


def _oracle_held(env, learner, s: torch.Tensor, depth: int, hold: int) -> torch.Tensor:
    """Q [A, K] of states ``s`` [A, n] with every edge holding its action ``hold`` steps, by plain loops."""
    gamma = learner.gamma  # [A]
    out = []
    for k in range(env.num_actions):
        act = torch.full(s.shape[:1], k, dtype=torch.int64)  # [A]
        g, alive, disc, cur = torch.zeros(s.shape[0]), torch.ones(s.shape[0], dtype=torch.bool), 1.0, s
        for _ in range(hold):
            pred = env.model(env.state_at(cur.unsqueeze(1)))
            g = g + torch.where(alive, disc * pred.reward[:, 0, k], torch.zeros(()))  # [A]
            alive = alive & ~pred.terminated[:, 0, k]  # [A]
            disc = disc * gamma  # [A]
            last_obs = pred.next_obs[:, :, k].contiguous()  # [A, 1, D]
            cur = env.successor(cur, act)  # [A, n]
        if depth == 1:
            cont = learner.value.value(last_obs)[:, 0]  # [A]
        else:
            child = _oracle_held(env, learner, cur, depth - 1, hold)  # [A, K']
            child_valid = env.model(env.state_at(cur.unsqueeze(1))).valid[:, 0]  # [A, K']
            cont = torch.where(child_valid, child, torch.tensor(-torch.inf)).amax(dim=-1)  # [A]
        out.append(g + torch.where(alive, disc * cont, torch.zeros(())))  # [A]
    return torch.stack(out, dim=-1)  # [A, K]


@pytest.mark.parametrize(("config", "kind"), [(CARTPOLE, "cartpole"), (MOUNTAINCAR, "mountaincar")])
@pytest.mark.parametrize(("depth", "hold"), [(1, 3), (2, 2), (2, 4)])
def test_held_actions_are_the_recursive_look_ahead(config, kind, depth, hold):
    pop = _scorer(config)
    env, learner = pop.env, pop.learner
    s = _edge_states(kind)  # [A, E, n]
    q, _ = lookahead.tree_scores(learner, env, env.state_at(s), depth, hold)  # [A, E, K]
    for e in range(3):
        torch.testing.assert_close(q[:, e], _oracle_held(env, learner, s[:, e], depth, hold), rtol=1e-5, atol=1e-4)
    if depth == 1:  # a hold of h is not the h-level tree
        deep, _ = lookahead.tree_scores(learner, env, env.state_at(s), hold)  # [A, E, K]
        assert not torch.allclose(q, deep)


def test_a_hold_of_one_is_the_plain_tree():
    pop = _population(CARTPOLE, "agents=2", "agent.lookahead_depth=3")
    s = _edge_states("cartpole")[:2]  # [A, E, n]
    plain, _ = lookahead.tree_scores(pop.learner, pop.env, pop.env.state_at(s), 3)
    assert torch.equal(lookahead.tree_scores(pop.learner, pop.env, pop.env.state_at(s), 3, 1)[0], plain)


def test_greedy_only_trains_the_one_step_learner():
    # training acts keep the one-step act (feature reuse included): the same episodes and values as depth 1;
    # the greedy acts use the tree
    base = ["agents=2", "steps=600", "agent.epsilon=0.1"]
    cfg = load_config(CARTPOLE, [*SMALL, *base])
    pop1, rows1 = _train(solo_configs(cfg))
    assert rows1  # finished episodes to compare
    sets = ["agent.lookahead_depth=2", "agent.lookahead_repeat=3", "agent.lookahead_greedy_only=true"]
    cfg_g = load_config(CARTPOLE, [*SMALL, *base, *sets])
    pop_g, rows_g = _train(solo_configs(cfg_g))
    assert rows_g == rows1 and torch.equal(pop_g.value.v, pop1.value.v)
    state = pop_g.env.state_at(_edge_states("cartpole")[:2])  # [A, E] with the trained values
    q, valid = lookahead.tree_scores(pop_g.learner, pop_g.env, state, 2, 3)  # [A, E, K]
    want = epsilon_greedy(q, valid, pop_g.learner.epsilon, pop_g.learner.seeds, 0, True)  # [A, E]
    assert torch.equal(pop_g.learner.act(pop_g.env, state, None, 0, greedy=True), want)


@pytest.mark.parametrize(
    ("sets", "key"),
    [
        (("agent.lookahead_repeat=0",), "agent.lookahead_repeat"),
        (("agent.lookahead_repeat=17",), "agent.lookahead_repeat"),
        (("agent.lookahead_repeat=2", "agent.learner=qlearning"), "agent.lookahead_repeat"),
        (("agent.lookahead_greedy_only=true",), "agent.lookahead_greedy_only"),
    ],
)
def test_bad_holds_are_one_line_errors(tmp_path, capsys, sets, key):
    argv = ["--config", CARTPOLE, "--logdir", str(tmp_path), "--quiet"]
    for x in sets:
        argv += ["--set", x]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"somtd-train: error: {key}: "), err


def _acrobot_edge_states() -> torch.Tensor:
    """[A=3, E=3, 4] Acrobot states swinging up to its goal line (-cos t1 - cos(t1 + t2) > 1): some holds end there."""
    g = torch.Generator().manual_seed(5)
    base = torch.tensor([[1.9, 0.1, 1.5, 1.5], [1.2, 0.3, 2.0, 2.5], [0.0, 0.0, 0.0, 0.0]], dtype=torch.float64)
    noise = (torch.rand((3, 3, 4), generator=g, dtype=torch.float64) - 0.5) * 0.4  # [A, E, n]
    return base.view(1, 3, 4) + noise  # [A, E, n]


@pytest.mark.parametrize(("cls", "edge"), [(CartPole, "cartpole"), (MountainCar, "mountaincar"), (Acrobot, None)])
def test_model_step_is_the_models_column_and_model_states_row(cls, edge):
    env = cls(3, 3, None, torch.arange(3))
    assert env.supports("model_step")
    s = _edge_states(edge) if edge else _acrobot_edge_states()  # [A, E, n]
    level = env.state_at(s, torch.full((3, 3), 7))
    g = torch.Generator().manual_seed(11)
    ends = []
    for _ in range(4):
        acts = torch.randint(0, env.num_actions, (3, level.t.shape[1]), generator=g)  # [A, M]
        before = level.s.clone()  # [A, M, n]
        pred, succ = env.model_step(level, acts)
        full, states = env.model(level), env.model_states(level)
        col = acts.unsqueeze(-1)  # [A, M, 1]
        assert torch.equal(pred.next_obs, full.next_obs.gather(2, col.unsqueeze(-1).expand(-1, -1, 1, env.obs_dim)))
        assert torch.equal(pred.reward, full.reward.gather(2, col))
        assert torch.equal(pred.terminated, full.terminated.gather(2, col))
        assert torch.equal(pred.valid, full.valid.gather(2, col))
        rows = torch.arange(acts.shape[1]) * env.num_actions + acts  # [A, M]: row m*K + a of model_states
        assert torch.equal(succ.s, states.s.gather(1, rows.unsqueeze(-1).expand(-1, -1, env.state_dim)))
        assert torch.equal(succ.t, level.t) and torch.equal(succ.episode, level.episode)  # clock kept, no reset
        assert torch.equal(level.s, before)  # the state itself is untouched
        ends.append(pred.terminated.reshape(-1))  # [A*M]
        level = env.model_states(level)  # wider levels, as the tree feeds them back
    ends = torch.cat(ends)  # [sum A*M]
    assert ends.any() and not ends.all()  # the edge states reach terminal successors, and not only those


def test_gridworld_model_step():
    cfg = load_config(GRID, ["agents=2", "env.num_envs=3", *TINY_GRID[:1]])
    pop = build_population(solo_configs(cfg))
    env = pop.env
    state, _ = env.reset()
    for _ in range(3):
        acts = torch.arange(3).view(1, 3).expand(2, 3) % env.num_actions  # [A, E]
        pred, succ = env.model_step(state, acts)
        full = env.model(state)
        col = acts.unsqueeze(-1)  # [A, E, 1]
        assert torch.equal(pred.next_obs, full.next_obs.gather(2, col.unsqueeze(-1).expand(-1, -1, 1, env.obs_dim)))
        assert torch.equal(pred.terminated, full.terminated.gather(2, col))
        assert torch.equal(pred.valid, full.valid.gather(2, col))
        rows = torch.arange(3) * env.num_actions + acts  # [A, E]
        assert torch.equal(succ.cell, env.model_states(state).cell.gather(1, rows))
        state = succ


@pytest.mark.parametrize(("config", "edge"), [(CARTPOLE, "cartpole"), (MOUNTAINCAR, "mountaincar"), (ACROBOT, None)])
@pytest.mark.parametrize(("depth", "hold"), [(1, 4), (2, 3), (4, 4)])
def test_held_tree_with_model_step_equals_the_k_successor_path(monkeypatch, config, edge, depth, hold):
    pop = _scorer(config)
    env, learner = pop.env, pop.learner
    s = _edge_states(edge) if edge else _acrobot_edge_states()  # [A, E, n]
    state = env.state_at(s)
    calls = []
    real = type(env).model_step
    monkeypatch.setattr(type(env), "model_step", lambda self, *a: calls.append(1) or real(self, *a))
    q, valid = lookahead.tree_scores(learner, env, state, depth, hold)  # [A, E, K]
    assert calls  # the tree took the one-successor path
    monkeypatch.setattr(type(env), "_capabilities", env._capabilities - {"model_step"})
    assert not env.supports("model_step")
    calls.clear()
    q_old, valid_old = lookahead.tree_scores(learner, env, state, depth, hold)  # [A, E, K]
    assert not calls
    assert torch.equal(q, q_old) and torch.equal(valid, valid_old)  # bit for bit
    edge_pred, _, _ = lookahead.held(env, state, hold, learner.gamma, learner.model_reward)
    assert edge_pred.terminated.any() and not edge_pred.terminated.all()  # holds cut by terminal successors


def test_cartpole_fused_model_step_is_the_torch_path_on_wide_states():
    env = CartPole(2, 6, None, torch.arange(2))
    g = torch.Generator().manual_seed(4)
    s = (torch.rand((2, 6, 4), generator=g, dtype=torch.float64) - 0.5) * torch.tensor([5.0, 6.0, 0.45, 7.0])
    level = env.state_at(s)
    for _ in range(4):
        acts = torch.randint(0, 2, level.t.shape, generator=g)  # [A, M]
        fused, succ = env.model_step(level, acts)  # the numba pass
        torch_pred, torch_succ = ClassicControlEnv.model_step(env, level, acts)  # the torch integrator
        for f in ("next_obs", "reward", "terminated", "valid"):
            assert torch.equal(getattr(fused, f), getattr(torch_pred, f)), f
        assert torch.equal(succ.s, torch_succ.s)
        assert fused.terminated.any() and not fused.terminated.all()
        level = env.model_states(level)
