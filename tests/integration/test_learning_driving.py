"""The driving robot (issue 16): in a short run the default config's greedy robot drives farther than the random
policy and collides at most as often as the Braitenberg reference policy (same evaluation seeds)."""

from pathlib import Path

import pytest

from somtd.config import load_config
from somtd.population import build_population, solo_configs
from somtd.run.loop import initial_loop_state, train_steps
from somtd.run.rollout import evaluation_episodes

ROOT = Path(__file__).resolve().parents[2]
SHORT = ["seed=1000", "agents=3", "episodes=15", "logging.tensorboard=false", "logging.eval_episodes=6"]
"""Three of the documented seeds (1000 on), 15 training episodes, 6 greedy evaluation episodes each."""


def _evaluate(overrides: list[str]) -> tuple[float, float]:
    """Mean eval collisions and metres per episode of configs/khepera.yaml with ``overrides`` (trained first)."""
    cfg = load_config(ROOT / "configs" / "khepera.yaml", [*SHORT, *overrides])
    pop = build_population(solo_configs(cfg))
    if pop.value is not None:
        train_steps(pop, initial_loop_state(pop))
    ev = evaluation_episodes(pop)
    assert ev is not None and ev.distance is not None
    return float(ev.collisions.mean()), float(ev.distance.mean())


@pytest.mark.slow
def test_default_robot_drives_farther_than_random_and_collides_no_more_than_braitenberg():
    k = load_config(ROOT / "configs" / "khepera.yaml").env.khepera
    if k.forward_reward == 0.0:
        pytest.skip("configs/khepera.yaml is not the driving robot yet (issue 16: no forward reward)")
    som_col, som_dist = _evaluate(["agent.som.rows=10", "agent.som.cols=10", "pretrain.sample=1000"])
    rnd_col, rnd_dist = _evaluate(["agent.learner=random"])
    br_col, br_dist = _evaluate(["agent.learner=braitenberg"])
    assert som_dist > rnd_dist, (som_dist, rnd_dist)
    assert som_col <= br_col + 1e-9, (som_col, br_col, br_dist)
