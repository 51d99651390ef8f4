"""Learning outcomes on the paper's gridworld against the known optimum (52 moves on paper17)."""

from pathlib import Path

import pytest
import torch

from somtd.config import load_config
from somtd.population import build_population, solo_configs
from somtd.run.loop import initial_loop_state, train_steps
from somtd.run.metrics import summarise
from somtd.run.rollout import greedy_rollout

ROOT = Path(__file__).resolve().parents[2]


def _train(config: str, *overrides: str) -> list[dict]:
    cfg = load_config(ROOT / "configs" / config, list(overrides))
    pop = build_population(solo_configs(cfg))
    ls = initial_loop_state(pop)
    train_steps(pop, ls)
    return summarise(pop, ls.rows, greedy_rollout(pop))["agents"]


def test_table_is_exact_value_iteration_on_a_tiny_map():
    # With alpha = 1 and gamma = 1, once the greedy table agent's path is optimal every value on it is
    # exactly minus the distance to the goal (eq. 5 applied along the path).
    cfg = load_config(ROOT / "configs" / "gridworld_table.yaml", ["env.map=tiny5", "episodes=30"])
    pop = build_population(solo_configs(cfg))
    ls = initial_loop_state(pop)
    train_steps(pop, ls)
    greedy = greedy_rollout(pop)
    assert greedy["length"][0] == 14
    opt = pop.env.optimal_values()  # [S]
    path = torch.tensor(greedy["path"][0][:-1])  # [T, 2], terminal goal excluded
    idx = pop.env.state_index(path.unsqueeze(0))[0]  # [T]
    assert torch.equal(pop.value.v[0, idx], opt[idx].to(torch.float32))


@pytest.mark.slow
def test_table_reaches_optimum_within_100_episodes_for_every_seed():
    agents = _train("gridworld_table.yaml", "agents=5", "episodes=100")
    for a in agents:
        assert a["episodes_to_optimal"] is not None and a["episodes_to_optimal"] <= 100, a
        assert a["greedy_length"] == 52, a


@pytest.mark.slow
def test_som10_greedy_path_within_10_percent_of_optimal_for_most_seeds():
    agents = _train("gridworld.yaml", "agents=5", "episodes=60")
    ok = [a["greedy_length"] is not None and a["greedy_length"] <= 52 * 1.1 for a in agents]
    assert sum(ok) >= 4, agents
    assert sum(a["episodes_to_optimal"] is not None for a in agents) >= 4, agents
