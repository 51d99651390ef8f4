"""Khepera learning outcomes: the documented collision figure (docs/results/khepera_raw.json,
scripts/reproduce_khepera.py, seeds from 1000) and bounded values with gamma = 1."""

import json
from pathlib import Path

import pytest

from somtd.config import load_config
from somtd.population import build_population, solo_configs
from somtd.run.loop import initial_loop_state, train_steps

ROOT = Path(__file__).resolve().parents[2]
RAW = ROOT / "docs" / "results" / "khepera_raw.json"
CONFIG = "khepera_fig6.yaml"
"""The base config of khepera_raw.json's rows (``reproduce_khepera.py --part figure6``): figure 6's setting,
the default khepera.yaml before issue 16 made it the driving robot."""
SMALL = [
    "agent.som.rows=4",
    "agent.som.cols=4",
    "pretrain.sample=300",
    "pretrain.epochs=10",
    "env.khepera.arena=cluttered",
]
SEEDS = 8
"""The first 8 of the documented seeds: enough that one bad seed (a handful of collisions) cannot fail the
test alone, few enough to train in about 20 s on one core."""


def _run(overrides):
    cfg = load_config(ROOT / "configs" / CONFIG, [*overrides, "logging.tensorboard=false"])
    pop = build_population(solo_configs(cfg))
    ls = initial_loop_state(pop)
    train_steps(pop, ls)
    return pop, ls


@pytest.mark.slow
def test_values_stay_bounded_when_the_time_limit_ends_the_return():
    # gamma = 1 and epsilon = 1 (random behaviour, still learning V): without bootstrapping at the 50-step limit
    # a return is at most 50 collisions, so V >= -50; bootstrapping through the limit lets V drift down forever.
    over = [*SMALL, "agent.epsilon=1.0", "episodes=40", "online.eta2=0.5"]
    pop, _ = _run([*over, "agent.bootstrap_truncated=false"])
    assert pop.value.v.min().item() >= -50.0 - 1e-4 and pop.value.v.max().item() <= 1e-6
    pop_b, _ = _run([*over, "agent.bootstrap_truncated=true"])
    assert pop_b.value.v.min().item() < pop.value.v.min().item() - 10.0


@pytest.mark.slow
def test_learned_som_policy_collides_as_documented():
    # the figure-6 row (30x30 map, look-ahead on V only, office arena), last 10 of 100 episodes, on the first
    # SEEDS documented seeds; fails when collisions rise to 3x the documented 20-seed mean (or 10% of random)
    raw = json.loads(RAW.read_text())
    meta, doc, rand = raw["meta"], raw["methods"]["som"], raw["methods"]["random"]
    documented = sum(doc["last10"]) / len(doc["last10"])
    random_level = sum(rand["last10"]) / len(rand["last10"])
    overrides = [o for o in doc["overrides"] if not o.startswith(("agents=", "episodes=", "seed="))]
    _, ls = _run([*overrides, f"seed={meta['seed0']}", f"agents={SEEDS}", f"episodes={meta['episodes']}"])
    per = [[r.collisions for r in ls.rows if r.agent == k][-10:] for k in range(SEEDS)]
    got = sum(sum(p) / len(p) for p in per) / SEEDS
    assert got <= max(3 * documented, 0.1 * random_level), (got, documented, random_level)
    assert not bool(ls.failed.any())
