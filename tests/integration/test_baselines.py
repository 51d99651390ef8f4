"""Issue 15's kinds end to end: Sarsa(lambda) resumes exactly, and tiles + Sarsa(lambda) learns MountainCar."""

from __future__ import annotations

import statistics
from pathlib import Path

import pytest

from somtd.config import load_config
from somtd.run.training import run_training

ROOT = Path(__file__).resolve().parents[2]
GRID = str(ROOT / "configs" / "gridworld.yaml")
TINY = [
    "env.gridworld.map=tiny5",
    "agent.som.rows=4",
    "agent.som.cols=4",
    "pretrain.epochs=5",
    "logging.tensorboard=false",
    "logging.image_every=0",
    "logging.eval_every=0",
    "logging.eval_episodes=0",
    "agent.epsilon=0.2",
    "episodes=8",
    "agents=2",
    "env.num_envs=2",
]
KINDS = {
    "tiles_sarsa": ["agent.value=tiles", "agent.learner=sarsa"],
    "som_sarsa_accumulating": ["agent.learner=sarsa", "agent.sarsa.traces=accumulating", "online.eta2=0.3"],
}


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_resume_equals_uninterrupted(tmp_path: Path, kind: str) -> None:
    cfg = load_config(GRID, [*TINY, *KINDS[kind]])
    full = run_training(cfg, tmp_path / "full", progress=False)
    part = run_training(cfg, tmp_path / "part", progress=False, stop_after_episodes=3)
    assert 3 <= len(part.rows) < len(full.rows)
    run_training(cfg, tmp_path / "part", progress=False, resume=True)
    assert (tmp_path / "part" / "episodes.csv").read_text() == (tmp_path / "full" / "episodes.csv").read_text()


@pytest.mark.slow
def test_tiles_sarsa_learns_mountaincar_as_the_book() -> None:
    from somtd.population import build_population, solo_configs
    from somtd.run.loop import initial_loop_state, train_steps

    cfg = load_config(
        ROOT / "configs" / "mountaincar_tiles.yaml",
        ["episodes=20", "agents=4", "seed=1000", "env.max_steps=100000", "logging.tensorboard=false"],
    )
    pop = build_population(solo_configs(cfg))
    ls = train_steps(pop, initial_loop_state(pop))
    first = statistics.mean(r.length for r in ls.rows if r.episode == 1)
    last = statistics.mean(r.length for r in ls.rows if r.episode > 15)
    assert first > 400 and last < 250, (first, last)
