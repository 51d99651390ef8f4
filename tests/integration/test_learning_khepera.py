"""Khepera learning outcomes: fewer collisions than the random policy; bounded values with gamma = 1."""

import pytest

from somtd.config import load_config
from somtd.population import build_population, solo_configs
from somtd.run.loop import initial_loop_state, train_steps

SMALL = ["agent.som.rows=4", "agent.som.cols=4", "pretrain.sample=300", "pretrain.epochs=10", "env.arena=cluttered"]


def _run(overrides):
    cfg = load_config("khepera.yaml", overrides)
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
def test_learned_som_policy_halves_collisions_of_the_random_policy():
    # the paper's setting (30x30 map, look-ahead on V only) in the default office arena, last 10 of 100 episodes
    base = ["agents=3", "episodes=100", "pretrain.sample=2000"]
    _, ls_som = _run(base)
    _, ls_rand = _run([*base, "agent.learner=random"])

    def last10(ls):
        per = [[r.collisions for r in ls.rows if r.agent == k][-10:] for k in range(3)]
        return sum(sum(p) / len(p) for p in per) / 3

    assert last10(ls_som) <= 0.5 * last10(ls_rand), (last10(ls_som), last10(ls_rand))
