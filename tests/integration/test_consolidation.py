"""Dynamic neurons and offline consolidation (tracker issue 7, paper section 6)."""

from __future__ import annotations

from pathlib import Path

import torch

from somtd.config import load_config
from somtd.learners.consolidation import ConsolidationLearner
from somtd.population import build_population, solo_configs
from somtd.run.loop import initial_loop_state, train_steps
from somtd.values.consolidation import ConsolidatingValue

CONFIGS = Path(__file__).resolve().parents[2] / "configs"  # not the working directory's


def _trained(readout: str, buffer: int = 32, threshold: float = 0.3, episodes: int = 8):
    cfg = load_config(
        CONFIGS / "gridworld.yaml",
        [
            "agents=2",
            f"episodes={episodes}",
            f"agent.som.readout={readout}",
            "logging.tensorboard=false",
            "pretrain.epochs=30",
        ],
    )
    pop = build_population(solo_configs(cfg))
    cv = ConsolidatingValue(pop.value, threshold=threshold, buffer=buffer, seeds=pop.seeds)
    pop.value = cv
    pop.learner.value = cv
    ls = train_steps(pop, initial_loop_state(pop))
    return pop, cv, ls


def _visited(pop, ls) -> torch.Tensor:
    return pop.env.representative_states(0)  # [A, M, D] every free cell (each was reachable, most visited)


def test_buffer_never_grows_past_its_bound():
    pop, cv, _ = _trained("soft", buffer=5, threshold=0.05)
    assert cv.dyn_x.shape[1] == 5
    assert bool((cv.dyn_n <= 5).all()) and bool((cv.dyn_n == 5).any())


def test_dynamic_neurons_answer_value_queries():
    pop, cv, _ = _trained("soft", buffer=8, threshold=0.05, episodes=2)
    k = int(cv.dyn_n[0])
    assert k > 0
    x = cv.dyn_x[:, :k]  # [A, k, D]
    torch.testing.assert_close(cv.value(x)[0], cv.dyn_y[0, :k])


def test_consolidation_keeps_values_and_empties_the_buffer():
    """Tolerance: on every free cell, |V_after - V_before| has mean <= 0.5 and 90th percentile <= 1.0 (one move
    costs 1; measured: soft readout mean 0.08, p90 0.19; winner mean 0.35, p90 0.68)."""
    for readout in ("soft", "winner"):
        pop, cv, ls = _trained(readout)
        x = _visited(pop, ls)  # [A, M, D]
        before = cv.value(x)  # [A, M]
        w0 = cv.w.clone()  # [A, N, D]
        cv.consolidate()
        after = cv.value(x)  # [A, M]
        diff = (after - before).abs()  # [A, M]
        assert float(diff.mean()) <= 0.5, (readout, float(diff.mean()))
        assert float(diff.quantile(0.9)) <= 1.0, (readout, float(diff.quantile(0.9)))
        assert bool((cv.dyn_n == 0).all())
        assert not torch.equal(cv.w, w0)  # the map was retrained


def test_learner_consolidates_every_n_episodes_and_is_deterministic():
    def run():
        cfg = load_config(
            CONFIGS / "gridworld.yaml", ["agents=2", "episodes=6", "logging.tensorboard=false", "pretrain.epochs=30"]
        )
        pop = build_population(solo_configs(cfg))
        cv = ConsolidatingValue(pop.value, threshold=0.3, buffer=16, seeds=pop.seeds)
        pop.value = cv
        pop.learner.value = cv
        pop.learner = ConsolidationLearner(pop.learner, every=3)
        ls = train_steps(pop, initial_loop_state(pop))
        return cv, ls

    cv1, ls1 = run()
    cv2, _ = run()
    assert cv1.consolidations.tolist() == [2, 2]
    assert torch.equal(cv1.v, cv2.v) and torch.equal(cv1.w, cv2.w)
    assert len(ls1.rows) == 12


def test_config_wiring():
    import pytest

    from somtd.config import ConfigError

    cfg = load_config(
        CONFIGS / "gridworld.yaml",
        [
            "agents=1",
            "episodes=4",
            "logging.tensorboard=false",
            "consolidation.enabled=true",
            "consolidation.every=2",
            "consolidation.buffer=4",
            "pretrain.epochs=10",
        ],
    )
    pop = build_population(solo_configs(cfg))
    assert isinstance(pop.value, ConsolidatingValue) and isinstance(pop.learner, ConsolidationLearner)
    train_steps(pop, initial_loop_state(pop))
    assert pop.value.consolidations.tolist() == [2]
    with pytest.raises(ConfigError, match="consolidation"):
        load_config(CONFIGS / "gridworld.yaml", ["consolidation.enabled=true", "agent.learner=qlearning"])
    with pytest.raises(ConfigError, match="consolidation.buffer"):
        load_config(CONFIGS / "gridworld.yaml", ["consolidation.buffer=0"])


def test_planning_over_consolidation_never_takes_the_static_feature_path():
    # the map alone without refinement has static features; wrapped in consolidation it must not (the prototypes
    # are retrained and dynamic neurons answer queries), or planning would back up through stale map features
    cfg = load_config(
        CONFIGS / "gridworld.yaml",
        ["agents=1", "episodes=1", "agent.planning.steps=2", "online.refine=false", "logging.tensorboard=false"],
    )
    pop = build_population(solo_configs(cfg))
    assert pop.learner._static()  # the map alone
    cv = ConsolidatingValue(pop.value, threshold=0.3, buffer=8, seeds=pop.seeds)
    pop.value = cv
    pop.learner.value = cv
    assert not cv.static_features()
    assert not pop.learner._static()
