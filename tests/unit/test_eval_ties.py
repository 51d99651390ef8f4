"""``logging.eval_ties``: greedy evaluation breaks exact ties by the lowest action index (``first``, the default)
or uniformly at random from its own seeded stream (``random``); untied choices are the same under both, the draws
are reproducible, and agent k of a population evaluates as its solo run."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from somtd import rng
from somtd.config import ConfigError, load_config
from somtd.learners.td0 import epsilon_greedy
from somtd.population import build_population, solo_configs
from somtd.run.loop import initial_loop_state, train_steps
from somtd.run.rollout import evaluation_episodes

ROOT = Path(__file__).resolve().parents[2]
QUIET = ["logging.tensorboard=false", "logging.eval_every=0", "logging.checkpoint_every=0"]

A, E, K = 2, 4000, 3


def _greedy(q: torch.Tensor, valid: torch.Tensor, step: int, ties: str, seeds: torch.Tensor | None = None):
    seeds = torch.tensor([3, 4]) if seeds is None else seeds  # [A]
    return epsilon_greedy(q, valid, torch.zeros(A), seeds, step, True, ties)  # [A, E]


def test_random_ties_pick_every_tied_valid_action_and_never_an_untied_or_invalid_one() -> None:
    q = torch.zeros(A, E, K)  # [A, E, K] all three tied ...
    q[..., 2] = -1.0  # ... but action 2 is worse
    valid = torch.ones(A, E, K, dtype=torch.bool)  # [A, E, K]
    valid[:, : E // 2, 0] = False  # the first half of the envs cannot take action 0
    first = _greedy(q, valid, 0, "first")  # [A, E]
    rand = _greedy(q, valid, 0, "random")  # [A, E]
    assert torch.equal(first[:, : E // 2], torch.ones(A, E // 2, dtype=torch.long))
    assert torch.equal(first[:, E // 2 :], torch.zeros(A, E // 2, dtype=torch.long))
    assert torch.equal(rand[:, : E // 2], first[:, : E // 2])  # one best valid action: no tie to break
    counts = torch.bincount(rand[:, E // 2 :].flatten(), minlength=K)  # [K]
    assert counts[2] == 0 and abs(counts[0].item() - counts[1].item()) < 0.1 * A * E // 2, counts


def test_random_ties_are_reproducible_and_keyed_by_seed_and_step() -> None:
    q = torch.zeros(A, E, K)  # [A, E, K] all tied
    valid = torch.ones(A, E, K, dtype=torch.bool)  # [A, E, K]
    a = _greedy(q, valid, 7, "random")  # [A, E]
    assert torch.equal(a, _greedy(q, valid, 7, "random"))
    assert not torch.equal(a, _greedy(q, valid, 8, "random"))
    assert not torch.equal(a[0], a[1])  # two agents, two seeds
    # agent 4 of another batch draws what agent 4 drew here
    assert torch.equal(_greedy(q, valid, 7, "random", torch.tensor([9, 4]))[1], a[1])
    # it is its own stream: the training draws of the same key are not the tie-break's
    u = rng.uniform(torch.tensor([3, 4]), rng.STREAM_EXPLORE, 7, (E, K))  # [A, E, K]
    assert not torch.equal(u.argmax(dim=-1), a)


def test_without_ties_both_rules_choose_the_same() -> None:
    g = torch.Generator().manual_seed(0)
    q = torch.randn(A, E, K, generator=g)  # [A, E, K] continuous: no exact ties
    valid = torch.rand(A, E, K, generator=g) < 0.7  # [A, E, K]
    assert torch.equal(_greedy(q, valid, 5, "first"), _greedy(q, valid, 5, "random"))


def test_a_bad_value_is_one_line_naming_the_key() -> None:
    with pytest.raises(ConfigError, match=r"^logging\.eval_ties: expected first or random, got 'lowest'$"):
        load_config(ROOT / "configs" / "mountaincar_tiles.yaml", ["logging.eval_ties=lowest"])


def _mc_tiles(ties: str, extra: list[str] = ()) -> list:
    cfg = load_config(
        ROOT / "configs" / "mountaincar_tiles.yaml",
        [*QUIET, "agent.learner=td0_model", "agents=3", "seed=20", f"logging.eval_ties={ties}", *extra],
    )
    return solo_configs(cfg)


def test_an_untrained_tiles_agent_ties_everywhere_first_pushes_left_random_does_not() -> None:
    # zero tile weights: every successor ties, so `first` always takes action 0 (push left) and never escapes
    first = evaluation_episodes(build_population(_mc_tiles("first")), episodes=4)
    rand = evaluation_episodes(build_population(_mc_tiles("random")), episodes=4)
    assert (first.ret == -200.0).all()
    assert not (rand.obs == first.obs).all()


@pytest.mark.parametrize("learner", ["td0_model", "qlearning", "sarsa"])
def test_population_equals_solo_with_random_ties(learner: str) -> None:
    cfgs = _mc_tiles("random", [f"agent.learner={learner}", "episodes=2", "steps=200"])
    pop = build_population(cfgs)
    train_steps(pop, initial_loop_state(pop))
    ev = evaluation_episodes(pop, episodes=3)
    for k in (0, 2):
        solo = build_population([cfgs[k]])
        train_steps(solo, initial_loop_state(solo))
        ev_solo = evaluation_episodes(solo, episodes=3)
        assert (ev.obs[k] == ev_solo.obs[0]).all() and (ev.ret[k] == ev_solo.ret[0]).all()


@pytest.mark.parametrize(
    ("config", "extra"),
    [
        ("gridworld_table.yaml", []),
        ("gridworld.yaml", ["agent.value=tiles", "agent.learner=qlearning"]),
        ("gridworld.yaml", ["agent.value=tiles", "agent.learner=sarsa"]),
    ],
)
def test_an_agent_without_ties_evaluates_the_same_under_both_rules(config: str, extra: list[str]) -> None:
    runs = {}
    for ties in ("first", "random"):
        cfg = load_config(ROOT / "configs" / config, [*QUIET, *extra, "agents=3", f"logging.eval_ties={ties}"])
        pop = build_population(solo_configs(cfg))
        w = pop.value.v if hasattr(pop.value, "v") else pop.value.w  # [A, S] table, [A, F, K] tiles of Q
        w.copy_(torch.randn(w.shape, generator=torch.Generator().manual_seed(1)))  # continuous: no exact ties
        runs[ties] = evaluation_episodes(pop)
    assert runs["first"].obs.shape == runs["random"].obs.shape
    assert (runs["first"].obs == runs["random"].obs).all()
    assert (runs["first"].length > 1).all()
