"""Agent k of a population is its solo run (seed + k), for every learner and value kind: the property that
makes sweeps and seeds cost little more than one run. One parametrized test instead of a copy per kind."""

from __future__ import annotations

import pytest
import torch

from somtd.config import load_config
from somtd.population import build_population, solo_configs
from somtd.run.loop import initial_loop_state, train_steps

GRID = (
    "env.gridworld.map=tiny5",
    "agent.som.rows=4",
    "agent.som.cols=4",
    "pretrain.epochs=5",
    "episodes=4",
    "env.num_envs=2",
)
KHEPERA = ("episodes=2", "env.max_steps=25", "agent.som.rows=4", "agent.som.cols=4", "pretrain.sample=200")

KINDS = {
    "som_soft": ("gridworld.yaml", (*GRID, "agent.epsilon=0.1")),
    "som_winner_refine": (
        "gridworld.yaml",
        (*GRID, "agent.som.readout=winner", "online.refine=true", "online.eta=0.1"),
    ),
    "table": ("gridworld_table.yaml", ("env.gridworld.map=tiny5", "episodes=4", "env.num_envs=2", "agent.epsilon=0.1")),
    "qsom": ("gridworld.yaml", (*GRID, "agent.learner=qlearning", "agent.epsilon=0.1")),
    "planning": ("gridworld.yaml", (*GRID, "agent.planning.steps=2", "agent.planning.batch=4")),
    "consolidation": ("gridworld.yaml", (*GRID, "consolidation.enabled=true", "consolidation.every=2")),
    "khepera_som": ("khepera.yaml", KHEPERA),
    "tiles_td0": ("gridworld.yaml", (*GRID, "agent.value=tiles", "agent.epsilon=0.1")),
    "tiles_sarsa": ("gridworld.yaml", (*GRID, "agent.value=tiles", "agent.learner=sarsa", "agent.epsilon=0.1")),
    "som_sarsa": ("gridworld.yaml", (*GRID, "agent.learner=sarsa", "env.max_steps=40")),
    "table_sarsa": (
        "gridworld_table.yaml",
        ("env.gridworld.map=tiny5", "episodes=4", "env.num_envs=2", "agent.learner=sarsa", "agent.epsilon=0.1"),
    ),
    "khepera_random": ("khepera.yaml", (*KHEPERA, "agent.learner=random")),
}
"""name -> (shipped config, overrides) of each learner / value kind."""

EXACT_VALUES = {
    "som_soft",
    "som_winner_refine",
    "table",
    "qsom",
    "khepera_som",
    "tiles_td0",
    "tiles_sarsa",
    "table_sarsa",
}
"""Kinds whose parameters match bit for bit. Planning's backups and consolidation's offline retraining are
batched matrix products whose float sums may block differently for A = 3 and A = 1: equal to rounding there
(every decision, i.e. every episode row, is still equal)."""


def _train(config: str, overrides: tuple[str, ...], seed: int, agents: int):
    cfg = load_config(config, [*overrides, f"seed={seed}", f"agents={agents}", "logging.tensorboard=false"])
    pop = build_population(solo_configs(cfg))
    ls = train_steps(pop, initial_loop_state(pop))
    return pop, ls


def _params(pop, k: int) -> dict[str, torch.Tensor]:
    if pop.value is None:
        return {}
    return {name: t[k] for name, t in pop.value.state_dict().items() if isinstance(t, torch.Tensor) and t.dim() > 0}


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_agent_k_of_a_population_equals_its_solo_run(kind: str) -> None:
    config, overrides = KINDS[kind]
    pop, ls = _train(config, overrides, seed=5, agents=3)
    solo, ls_solo = _train(config, overrides, seed=7, agents=1)
    mine = [r._replace(agent=0) for r in ls.rows if r.agent == 2]
    assert mine == ls_solo.rows and len(mine) == solo.episodes.item()
    got, want = _params(pop, 2), _params(solo, 0)
    assert got.keys() == want.keys()
    for name in want:
        if kind in EXACT_VALUES:
            assert torch.equal(got[name], want[name]), name
        else:
            torch.testing.assert_close(got[name], want[name], rtol=1e-5, atol=1e-4)
