"""Issue 13 wiring: auto map sizes, the step budget, Q-learning on a table, config names and summary fields."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from somtd.config import ConfigError, config_from_dict, config_to_dict, load_config
from somtd.config.schema import BUILTIN_MAX_STEPS, CLASSIC_ENV_NAMES
from somtd.envs import registry
from somtd.population import auto_map_size, build_population, resolve_map_size, solo_configs
from somtd.run.loop import initial_loop_state, train_steps
from somtd.run.metrics import solved_step
from somtd.sweep.members import OBJECTIVES
from somtd.values.table import TableQValue

MAZE_12X20 = """\
S.......#...........
.######.#.########..
.#......#........#..
.#.######.######.#..
.#...........#...#..
.#####.#####.#.###..
.......#.....#......
.#######.#####.####.
.#.......#.......#..
.#.#######.#####.#..
...#...........#....
.###.#########.#..G.
"""


def test_classic_caps_match_the_registry():
    for name in CLASSIC_ENV_NAMES:
        assert BUILTIN_MAX_STEPS[name] == registry.default_max_steps(name)
        assert config_from_dict({"env": {"name": name}}).env.max_steps == BUILTIN_MAX_STEPS[name]
    assert config_from_dict({"env": {"name": "gym:CartPole-v1"}}).env.max_steps is None


def test_env_names_are_checked_in_the_config():
    with pytest.raises(ConfigError, match="env.name: unknown env 'pendulum'"):
        config_from_dict({"env": {"name": "pendulum"}})


def test_auto_round_trips_and_resolves_to_ints():
    cfg = config_from_dict({"env": {"name": "cartpole"}, "agent": {"som": {"rows": "auto", "cols": "auto"}}})
    assert config_to_dict(cfg)["agent"]["som"]["rows"] == "auto"
    assert config_from_dict(config_to_dict(cfg)) == cfg
    sized = resolve_map_size(cfg)
    r, c = sized.agent.som.rows, sized.agent.som.cols
    assert r >= 2 and c >= 2 and 0.5 * 5 * 2000**0.5 / 2 < r * c < 2 * 5 * 1000**0.5
    assert resolve_map_size(sized) == sized  # idempotent
    paper = resolve_map_size(config_from_dict({}))  # the built-in gridworld keeps the paper's size
    assert (paper.agent.som.rows, paper.agent.som.cols) == (10, 10)


def test_auto_map_of_a_wide_user_maze_is_wide(tmp_path):
    maze = tmp_path / "maze12x20.txt"
    maze.write_text(MAZE_12X20)
    cfg = config_from_dict({"env": {"gridworld": {"map": str(maze)}}})
    sized = resolve_map_size(cfg)
    r, c = sized.agent.som.rows, sized.agent.som.cols
    free = sum(ch != "#" for ch in MAZE_12X20 if ch != "\n")
    assert abs(r * c - free) <= max(r, c) and 1.3 < c / r < 2.2, (r, c, free)
    pop = build_population(solo_configs(cfg))
    assert pop.value.w.shape[1] == r * c and pop.cfgs[0].agent.som.rows == r


def test_auto_map_size_rules():
    x = torch.rand(1000, 2, generator=torch.Generator().manual_seed(0)) * torch.tensor([1.0, 3.0])  # [M, 2]
    r, c = auto_map_size(x, discrete=False)
    assert abs(r * c - 5 * 1000**0.5) < max(r, c) and 2.2 < c / r < 4.0
    assert auto_map_size(x, discrete=False, rows=4)[0] == 4


def test_step_budget_ends_training_at_exactly_n_steps():
    cfg = load_config(None, ["env.name=cartpole", "episodes=0", "steps=96", "env.num_envs=4", "agents=3"])
    cfg = dataclasses.replace(cfg, agent=dataclasses.replace(cfg.agent, learner="random"))
    cfgs = solo_configs(cfg)
    cfgs[1] = dataclasses.replace(cfgs[1], steps=48)
    pop = build_population(cfgs)
    ls = train_steps(pop, initial_loop_state(pop))
    assert ls.agent_steps.tolist() == [96, 48, 96]
    assert all(s <= 96 for s in ls.row_steps)
    assert all(s <= 48 for r, s in zip(ls.rows, ls.row_steps, strict=True) if r.agent == 1)
    with pytest.raises(ConfigError, match="episodes"):
        config_from_dict({"episodes": 0})


def test_episode_budget_wins_when_it_comes_first():
    cfg = load_config(None, ["env.name=cartpole", "episodes=3", "steps=100000", "agent.learner=random"])
    pop = build_population(solo_configs(cfg))
    ls = train_steps(pop, initial_loop_state(pop))
    assert int(ls.episodes_done[0]) == 3 and int(ls.agent_steps[0]) == sum(r.length for r in ls.rows)


def test_qlearning_on_a_table_learns_the_tiny_maze():
    cfg = load_config(
        None,
        ["env.gridworld.map=tiny5", "agent.learner=qlearning", "agent.value=table", "episodes=60", "agent.epsilon=0.1"],
    )
    pop = build_population(solo_configs(cfg))
    assert isinstance(pop.value, TableQValue) and pop.value.q.shape == (1, 25, 4)
    train_steps(pop, initial_loop_state(pop))
    from somtd.run.rollout import greedy_rollout

    assert greedy_rollout(pop).greedy_length(0) == 14


def test_table_q_update_moves_the_taken_action_only():
    q = TableQValue(3, lambda o: o[..., 0].long(), torch.zeros(1), torch.tensor([0.5]), num_actions=2)
    obs = torch.tensor([[[1.0], [1.0]]])  # [1, 2, 1]: both envs in state 1
    td = q.update_q(obs, torch.tensor([[0, 0]]), torch.tensor([[2.0, 4.0]]), torch.tensor([[True, True]]))
    assert td.tolist() == [[2.0, 4.0]] and q.q[0, 1].tolist() == [1.5, 0.0] and q.v[0].tolist() == [0, 1.5, 0]


def test_solved_step_and_objectives():
    rets = [0.0] * 100 + [500.0] * 100
    steps = list(range(1, 201))
    assert solved_step(rets, steps, 475.0) == 195  # the first window with mean >= 475 ends at episode 195
    assert solved_step(rets, steps, None) is None and solved_step(rets[:50], steps[:50], 0.0) is None
    for name, d in {"eval_return100": "maximize", "solved_step": "minimize", "total_steps": "minimize"}.items():
        assert OBJECTIVES[name].direction == d
    assert OBJECTIVES["eval_distance"].direction == "maximize" and OBJECTIVES["eval_collisions"].direction == "minimize"
