"""The learner registry: ``agent.learner`` name -> constructor (``LEARNERS``).

Each entry builds the learner of a population from a ``LearnerContext`` and declares what it needs: a value
function at all (``random`` does not), action values (``qlearning``: the value registry then builds a Q-SOM, or a
[S, K] table with ``agent.value: table``)
and the env's model (``td0_model``). Planning is an option of ``td0_model`` (``agent.planning.steps > 0``
builds a ``PlanningTD0``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch

from somtd.envs.base import EnvBase
from somtd.learners import lookahead
from somtd.learners.base import LearnerBase
from somtd.learners.braitenberg import Braitenberg
from somtd.learners.planning import PlanningTD0
from somtd.learners.qlearning import QLearning
from somtd.learners.sarsa import Sarsa
from somtd.learners.td0 import RandomPolicy, TD0Model


@dataclass(frozen=True)
class LearnerContext:
    """What a learner constructor may use."""

    agent: Any
    """The population's ``AgentConfig``."""
    per_agent: Callable[[str], torch.Tensor]
    """Key path (``agent.gamma``) -> that hyperparameter of every agent, [A] float32."""
    seeds: torch.Tensor
    """[A] int64 seeds (the random streams)."""
    env: EnvBase
    """The checked env."""
    value: Any = None
    """The value function (None for learners with ``needs_value=False``)."""


@dataclass(frozen=True)
class LearnerEntry:
    """A registered learner: its constructor and what it needs."""

    build: Callable[[LearnerContext], LearnerBase]
    """LearnerContext -> the learner."""
    needs_value: bool = True
    """Learns a value function (``agent.value`` is built)."""
    action_values: bool = False
    """Wants action values Q(s, a) (an ``ActionValueFunction``)."""
    needs_model: bool = False
    """Asks the env's ``model(state)`` for look-aheads."""


def build_td0(ctx: LearnerContext) -> TD0Model:
    """TD(0) with the model's look-ahead; with ``agent.planning.steps > 0`` plus Dyna planning.

    ``agent.lookahead_depth`` > 1 acts on the model's tree (``somtd.learners.lookahead``): an env without
    ``model_states`` is refused here, one line naming the key.
    """
    a = ctx.agent
    lookahead.check_env(ctx.env, a.lookahead_depth, a.lookahead_repeat)
    common: dict[str, Any] = {
        "gamma": ctx.per_agent("agent.gamma"),
        "epsilon": ctx.per_agent("agent.epsilon"),
        "seeds": ctx.seeds,
        "model_reward": a.model_reward,
        "bootstrap_truncated": a.bootstrap_truncated,
    }
    if a.planning.steps > 0:
        return PlanningTD0(
            ctx.value,
            planning_steps=a.planning.steps,
            planning_batch=a.planning.batch,
            planning_buffer=a.planning.buffer,
            lower_only=a.planning.lower_only,
            **common,
        )
    deep = {
        "lookahead_depth": a.lookahead_depth,
        "lookahead_repeat": a.lookahead_repeat,
        "lookahead_greedy_only": a.lookahead_greedy_only,
    }
    return TD0Model(ctx.value, **deep, **common)


def build_qlearning(ctx: LearnerContext) -> QLearning:
    """Model-free Q-learning; the successor's valid actions come from the env's ``valid_actions_obs``."""
    return QLearning(
        ctx.value,
        gamma=ctx.per_agent("agent.gamma"),
        epsilon=ctx.per_agent("agent.epsilon"),
        seeds=ctx.seeds,
        next_valid=ctx.env.valid_actions_obs,
        bootstrap_truncated=ctx.agent.bootstrap_truncated,
    )


def build_sarsa(ctx: LearnerContext) -> Sarsa:
    """Sarsa(lambda) of ``agent.sarsa`` (traces over tiles, a Q-SOM's readout weights or a table of Q)."""
    s = ctx.agent.sarsa
    return Sarsa(
        ctx.value,
        gamma=ctx.per_agent("agent.gamma"),
        epsilon=ctx.per_agent("agent.epsilon"),
        trace_decay=ctx.per_agent("agent.sarsa.trace_decay"),
        seeds=ctx.seeds,
        env=ctx.env,
        traces=s.traces,
        bootstrap_truncated=ctx.agent.bootstrap_truncated,
    )


def build_braitenberg(ctx: LearnerContext) -> Braitenberg:
    """The Braitenberg obstacle avoider of ``agent.braitenberg`` (Khepera only, learns nothing)."""
    return Braitenberg(ctx.per_agent("agent.braitenberg.threshold"))


def build_random(ctx: LearnerContext) -> RandomPolicy:
    """The uniform random policy over valid actions."""
    return RandomPolicy(ctx.seeds)


LEARNERS: dict[str, LearnerEntry] = {
    "td0_model": LearnerEntry(build_td0, needs_model=True),
    "qlearning": LearnerEntry(build_qlearning, action_values=True),
    "sarsa": LearnerEntry(build_sarsa, action_values=True),
    "random": LearnerEntry(build_random, needs_value=False),
    "braitenberg": LearnerEntry(build_braitenberg, needs_value=False, needs_model=False),
}
"""``agent.learner`` name -> entry."""
