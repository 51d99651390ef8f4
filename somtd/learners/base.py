"""What a learner is to the training loop: pick actions, learn from a transition, checkpoint its own state."""

from __future__ import annotations

from typing import Any

import torch

from somtd.envs.base import EnvBase, StepResult


class LearnerBase:
    """Base of the learners.

    ``act`` and ``learn`` to implement, ``state_dict``/``load_state_dict`` for checkpoints (default: no state of its
    own; the value function is checkpointed separately).
    """

    eval_ties: str = "first"
    """How greedy acts (``act(..., greedy=True)``) break exact ties: ``first`` (lowest action index) or
    ``random`` (``STREAM_EVAL_TIES``); the population sets it from ``logging.eval_ties``. Learners that do not
    tie-break (random, Braitenberg) ignore it."""

    def act(self, env: EnvBase, state: Any, obs: torch.Tensor, step: int, greedy: bool = False) -> torch.Tensor:
        """Actions [A, E] long for the current ``state``/``obs`` [A, E, D].

        ``step`` is the global step counter (keys the random streams). ``greedy``: epsilon 0 and ties broken by
        ``eval_ties`` (the lowest action index by default; ``random``: seeded by the agent and ``step``), for
        reproducible evaluation.
        """
        raise NotImplementedError

    def learn(self, obs: torch.Tensor, result: StepResult, active: torch.Tensor) -> torch.Tensor:
        """Learn from the transition obs -> result for agents where ``active`` [A] is True.

        Returns the TD error [A, E] (zeros for learners that do not learn).
        """
        raise NotImplementedError

    def state_dict(self) -> dict[str, Any]:
        """The learner's own state for checkpoints (default: none)."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` returned (default: nothing to restore)."""


Learner = LearnerBase
"""The learner interface's former name (a ``typing.Protocol``); now the base class."""
