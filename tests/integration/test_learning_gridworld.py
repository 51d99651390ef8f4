"""Learning outcomes on the paper's gridworld against the known optimum (52 moves on paper17) and against the
figures documented in docs/results/gridworld_raw.json (scripts/reproduce_gridworld.py, seeds 1000-1019).

The slow tests rerun a documented row on its own held-out seeds and fail when it falls well below the
documented figure: a median of episodes to the optimal return more than twice the documented one, or fewer than
80% of the documented greedy-optimal seeds.
"""

import json
import statistics
from pathlib import Path

import pytest
import torch

from somtd.config import load_config
from somtd.population import build_population, solo_configs
from somtd.run.loop import initial_loop_state, train_steps
from somtd.run.metrics import summarise
from somtd.run.rollout import greedy_rollout

ROOT = Path(__file__).resolve().parents[2]
RAW = ROOT / "docs" / "results" / "gridworld_raw.json"


def _train(config: str, *overrides: str) -> list[dict]:
    cfg = load_config(ROOT / "configs" / config, list(overrides))
    pop = build_population(solo_configs(cfg))
    ls = initial_loop_state(pop)
    train_steps(pop, ls)
    return summarise(pop, ls.rows, greedy_rollout(pop), ls.failed)["agents"]


def _median_eto(agents: list[dict], never: int) -> float:
    return statistics.median(a["episodes_to_optimal"] or never for a in agents)


def _greedy_optimal(agents: list[dict]) -> int:
    return sum(a["greedy_length"] == a["shortest_path"] for a in agents)


def _check_against_documented(method: str) -> None:
    raw = json.loads(RAW.read_text())
    meta, doc = raw["meta"], raw["methods"][method]
    never = meta["episodes"] + 1
    agents = _train(
        doc["config"],
        *[o for o in doc["overrides"] if not o.startswith(("agents=", "episodes=", "seed="))],
        f"seed={meta['seed0']}",
        f"agents={meta['seeds']}",
        f"episodes={meta['episodes']}",
        "logging.tensorboard=false",
    )
    got, documented = _median_eto(agents, never), _median_eto(doc["agents"], never)
    assert got <= 2 * documented, (method, got, documented)
    assert _greedy_optimal(agents) >= 0.8 * _greedy_optimal(doc["agents"]), (method, agents)
    assert not any(a["failed"] for a in agents), agents


def test_table_is_exact_value_iteration_on_a_tiny_map():
    # With alpha = 1 and gamma = 1, once the greedy table agent's path is optimal every value on it is
    # exactly minus the distance to the goal (eq. 5 applied along the path).
    cfg = load_config(ROOT / "configs" / "gridworld_table.yaml", ["env.gridworld.map=tiny5", "episodes=30"])
    pop = build_population(solo_configs(cfg))
    ls = initial_loop_state(pop)
    train_steps(pop, ls)
    greedy = greedy_rollout(pop)
    assert greedy.greedy_length(0) == 14
    opt = pop.env.optimal_values()  # [S]
    path = torch.tensor(greedy.path(0)[:-1])  # [T, 2], terminal goal excluded
    idx = pop.env.state_index(path.unsqueeze(0))[0]  # [T]
    assert torch.equal(pop.value.v[0, idx], opt[idx].to(torch.float32))


@pytest.mark.slow
def test_table_learns_as_documented():
    _check_against_documented("table")


@pytest.mark.slow
def test_som10_soft_readout_learns_as_documented():
    _check_against_documented("som10")
