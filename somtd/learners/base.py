"""What a learner is to the training loop: pick actions, learn from a transition."""

from __future__ import annotations

from typing import Any, Protocol

import torch

from somtd.envs.base import BatchedEnv, StepResult


class Learner(Protocol):
    def act(self, env: BatchedEnv, state: Any, obs: torch.Tensor, step: int, greedy: bool = False) -> torch.Tensor:
        """Actions [A, E] long for the current ``state``/``obs`` [A, E, D]. ``step`` is the global step
        counter (keys the random streams). ``greedy``: epsilon 0 and ties broken by the lowest action index, for
        reproducible evaluation."""
        ...

    def learn(self, obs: torch.Tensor, result: StepResult, active: torch.Tensor) -> torch.Tensor:
        """Learn from the transition obs -> result for agents where ``active`` [A] is True; returns the TD
        error [A, E] (zeros for learners that do not learn)."""
        ...
