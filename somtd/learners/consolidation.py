"""Scheduling the offline consolidation of a ``ConsolidatingValue`` (paper section 6, the "REM phase").

``somtd.values.consolidation.ConsolidatingValue`` holds the dynamic neurons and the offline pass;
``ConsolidationLearner`` wraps the learner that trains it and triggers the pass every ``every`` finished
episodes of an agent. ``with_consolidation`` is the one place where the two are built (for
``consolidation.enabled``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import torch

from somtd.envs.base import EnvBase, StepResult
from somtd.learners.base import LearnerBase
from somtd.values.consolidation import ConsolidatingValue

if TYPE_CHECKING:
    from somtd.config import ConsolidationConfig


class ConsolidationLearner(LearnerBase):
    """Wraps a learner whose value is a ``ConsolidatingValue``.

    After every ``every`` finished episodes of an agent (counted while it learns), that agent's map is consolidated.
    """

    def __init__(self, inner: LearnerBase, every: int) -> None:
        """Wrap ``inner``; consolidate each agent's map after every ``every`` of its episodes."""
        if every < 1:
            raise ValueError(f"every must be >= 1, got {every}")
        self.inner = inner
        self.every = every
        self.episodes: torch.Tensor | None = None  # [A] long

    def __getattr__(self, name: str) -> Any:  # gamma, epsilon, value, seeds ... of the inner learner
        """Attributes of the inner learner (``gamma``, ``epsilon``, ``value``, ``seeds``, ...)."""
        try:
            inner = self.__dict__["inner"]
        except KeyError:
            raise AttributeError(name) from None
        return getattr(inner, name)

    def act(self, env: EnvBase, state: Any, obs: torch.Tensor, step: int, greedy: bool = False) -> torch.Tensor:
        """The inner learner's actions [A, E]."""
        return self.inner.act(env, state, obs, step, greedy)  # [A, E]

    def state_dict(self) -> dict[str, Any]:
        """The episode counters that schedule consolidation (and the inner learner's state), for checkpoints."""
        return {
            "episodes": self.episodes.clone() if self.episodes is not None else None,
            "inner": self.inner.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore the counters and the inner learner's state."""
        self.episodes = state["episodes"].clone() if state["episodes"] is not None else None
        self.inner.load_state_dict(state["inner"])

    def learn(self, obs: torch.Tensor, result: StepResult, active: torch.Tensor) -> torch.Tensor:
        """The inner learner's update.

        Then the offline pass for agents whose episode count crossed a multiple of ``every``; returns the TD error [A,
        E].
        """
        td = self.inner.learn(obs, result, active)  # [A, E]
        done = ((result.terminated | result.truncated) & active.view(-1, 1)).long().sum(dim=1)  # [A]
        if self.episodes is None:
            self.episodes = torch.zeros_like(done)  # [A]
        before = self.episodes // self.every  # [A]
        self.episodes = self.episodes + done  # [A]
        due = (self.episodes // self.every) > before  # [A]
        if bool(due.any()):
            self.inner.value.consolidate(due)
        return td


def with_consolidation(
    cc: ConsolidationConfig,
    seeds: torch.Tensor,
    value: Any,
    build_learner: Callable[[Any], LearnerBase],
) -> tuple[ConsolidatingValue, ConsolidationLearner]:
    """The consolidating value around ``value`` and the consolidating learner built on it.

    ``value`` is a ``SomValueMap``; the learner is ``build_learner(consolidating value)``, wrapped to consolidate
    every ``cc.every`` episodes. ``seeds`` [A] key the offline passes' sample order.
    """
    cv = ConsolidatingValue(
        value,
        threshold=cc.threshold,
        buffer=cc.buffer,
        epochs=cc.epochs,
        sigma_start=cc.sigma_start,
        sigma_end=cc.sigma_end,
        eta_start=cc.eta_start,
        eta_end=cc.eta_end,
        ridge=cc.ridge,
        seeds=seeds,
    )
    return cv, ConsolidationLearner(build_learner(cv), every=cc.every)
