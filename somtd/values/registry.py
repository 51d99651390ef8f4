"""The value-function registry: ``agent.value`` name -> constructor (``VALUES``).

Each entry builds the value function of a population from a ``ValueContext``: the per-agent hyperparameters and
what the env and the learner need of it. ``som`` is the SOM value map, or the Q-SOM when the learner wants
action values (``ValueContext.action_values``, declared by the learner's registry entry); it is built from
pre-classified prototypes (``ValueEntry.prototypes``: the population runs phase 1 first). ``table`` is the
look-up table over the env's discrete states (``ValueEntry.discrete_states``).

This module imports neither envs nor learners: the context carries plain values and callables.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch

from somtd.values.qsom import QSomMap
from somtd.values.som_value import SomValueMap
from somtd.values.table import TableQValue, TableValue
from somtd.values.tiles import TileCoder, TileQ, TileValue


@dataclass(frozen=True)
class ValueContext:
    """What a value constructor may use."""

    agent: Any
    """The population's ``AgentConfig`` (shapes and names shared by its agents)."""
    online: Any
    """The population's ``OnlineConfig``."""
    per_agent: Callable[[str], torch.Tensor]
    """Key path (``agent.value_init``) -> that hyperparameter of every agent, [A] float32."""
    num_actions: int
    """K, the env's actions."""
    num_states: int | None = None
    """S, the env's discrete states (None: none)."""
    state_index: Callable[[torch.Tensor], torch.Tensor] | None = None
    """The env's obs [..., D] -> state index [...] long."""
    prototypes: torch.Tensor | None = None
    """[A, N, D] pre-classified prototypes (entries with ``prototypes=True``)."""
    action_values: bool = False
    """The learner wants Q(s, a) (an ``ActionValueFunction``) instead of V(s)."""
    obs_dim: int | None = None
    """D, the env's observation features (None: taken from the env that ``state_index`` is bound to)."""


@dataclass(frozen=True)
class ValueEntry:
    """A registered value function: its constructor and what it needs before it is built."""

    build: Callable[[ValueContext], Any]
    """ValueContext -> the value function."""
    prototypes: bool = False
    """Needs pre-classified SOM prototypes (phase 1 on the env's representative states)."""
    discrete_states: bool = False
    """Needs the env's discrete states (``num_states`` and ``state_index``)."""


def build_som(ctx: ValueContext) -> SomValueMap | QSomMap:
    """The SOM value map of ``agent.som`` on ``ctx.prototypes``.

    A Q-SOM with K outputs per neuron when the learner wants action values.
    """
    a, o = ctx.agent, ctx.online
    extra: dict[str, Any] = {"num_actions": ctx.num_actions} if ctx.action_values else {}
    cls: Any = QSomMap if ctx.action_values else SomValueMap
    return cls(
        ctx.prototypes,
        a.som.rows,
        a.som.cols,
        value_init=ctx.per_agent("agent.value_init"),
        sigma=ctx.per_agent("online.sigma"),
        eta=ctx.per_agent("online.eta"),
        eta2=ctx.per_agent("online.eta2"),
        refine=o.refine,
        readout=a.som.readout,
        soft_width=ctx.per_agent("agent.som.soft_width"),
        neighbourhood_name=a.som.neighbourhood,
        **extra,
    )


def build_table(ctx: ValueContext) -> TableValue | TableQValue:
    """The look-up table over the env's ``num_states`` states: V [A, S], or Q [A, S, K] for action values."""
    if ctx.action_values:
        return TableQValue(
            ctx.num_states,
            ctx.state_index,
            value_init=ctx.per_agent("agent.value_init"),
            alpha=ctx.per_agent("agent.table.alpha"),
            num_actions=ctx.num_actions,
        )
    return TableValue(
        ctx.num_states,
        ctx.state_index,
        value_init=ctx.per_agent("agent.value_init"),
        alpha=ctx.per_agent("agent.table.alpha"),
    )


def build_tiles(ctx: ValueContext) -> TileValue | TileQ:
    """Tile coding of ``agent.tiles`` over the env's observations: V for model-based learners, else Q [..., K]."""
    d = ctx.obs_dim
    if d is None:  # the env is the owner of the bound method state_index
        d = getattr(getattr(ctx.state_index, "__self__", None), "obs_dim", None)
    if d is None:
        raise ValueError("tile coding needs the env's obs_dim (ValueContext.obs_dim)")
    t = ctx.agent.tiles
    coder = TileCoder(int(d), t.tilings, t.per_dim, t.size)
    init, alpha = ctx.per_agent("agent.value_init"), ctx.per_agent("agent.tiles.alpha")
    if ctx.action_values:
        return TileQ(coder, ctx.num_actions, init, alpha)
    return TileValue(coder, init, alpha)


VALUES: dict[str, ValueEntry] = {
    "som": ValueEntry(build_som, prototypes=True),
    "table": ValueEntry(build_table, discrete_states=True),
    "tiles": ValueEntry(build_tiles),
}
"""``agent.value`` name -> entry."""
