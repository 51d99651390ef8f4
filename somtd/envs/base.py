"""The small protocol through which learners see environments.

Envs are batched gymnax-style: an explicit state object plus a pure ``step``. One env object serves A agents
with E envs each; every tensor carries the leading ``[A, E]`` dimensions. Finished envs are reset by mask inside
``step`` (auto-reset), and ``StepResult`` carries both the observation of the successor state *before* the reset
(``next_obs``, for the TD target) and the observation the agent acts on next (``obs``, after the reset).

Randomness comes from counter-based streams (``somtd.rng``): an env's random draws for agent ``a`` depend only on
``seeds[a]``, the stream id and counters, never on the other agents, so agent ``k`` of a population behaves
exactly like a solo run with seed ``seed + k``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import torch


@dataclass
class StepResult:
    """What ``BatchedEnv.step`` returns. All tensors lead with ``[A, E]``."""

    state: Any
    """Env state after the step and after auto-reset of finished envs."""
    obs: torch.Tensor
    """[A, E, D] float observation of ``state`` (post-reset): what the agent acts on next."""
    next_obs: torch.Tensor
    """[A, E, D] float observation of the successor state before any reset: what the TD target evaluates."""
    reward: torch.Tensor
    """[A, E] float reward of the transition."""
    terminated: torch.Tensor
    """[A, E] bool: the successor state is terminal (its value is 0, no bootstrap)."""
    truncated: torch.Tensor
    """[A, E] bool: the episode hit its step cap (``max_steps``) without terminating."""
    info: dict[str, torch.Tensor] = field(default_factory=dict)
    """Extra per-transition tensors, e.g. ``collision`` [A, E] bool, ``distance`` [A, E] float."""


@dataclass
class ModelPrediction:
    """What ``BatchedEnv.model`` returns: a one-step look-ahead for every action, without advancing the env."""

    next_obs: torch.Tensor
    """[A, E, K, D] predicted observation after each action."""
    reward: torch.Tensor
    """[A, E, K] predicted reward of each action."""
    terminated: torch.Tensor
    """[A, E, K] bool: the predicted successor is terminal."""
    valid: torch.Tensor
    """[A, E, K] bool: which actions are allowed in the current state (A(s) in the paper)."""


@runtime_checkable
class BatchedEnv(Protocol):
    """Batched environment protocol used by all learners."""

    num_agents: int  # A
    num_envs: int  # E
    num_actions: int  # K
    obs_dim: int  # D
    num_states: int | None  # S, for look-up tables; None when the env has no discretisation
    max_steps: int  # episode cap (truncation)

    def reset(self) -> tuple[Any, torch.Tensor]:
        """Reset every env; returns (state, obs [A, E, D])."""
        ...

    def step(self, state: Any, actions: torch.Tensor) -> StepResult:
        """Apply ``actions`` [A, E] long, auto-reset finished envs, return a ``StepResult``."""
        ...

    def valid_actions(self, state: Any) -> torch.Tensor:
        """[A, E, K] bool mask of the actions allowed in ``state``."""
        ...

    def model(self, state: Any) -> ModelPrediction:
        """One-step prediction for every action of every env, without changing ``state``."""
        ...

    def state_index(self, obs: torch.Tensor) -> torch.Tensor:
        """Discretise observations [..., D] to state indices [...] long in [0, S), for look-up tables."""
        ...

    def representative_states(self, count: int) -> torch.Tensor:
        """[A, M, D] sample of observations for the SOM's pre-classification (section 4, first step).

        Agent ``a``'s sample depends only on its own seed. ``count`` may be ignored by envs whose representative
        set is fixed (the gridworld returns all free cells).
        """
        ...
