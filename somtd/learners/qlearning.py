"""Q-learning with a Q-SOM (paper section 6) or a [S, K] table: model-free, batched over agents and envs.

act: Q(s, .) from the map, epsilon-greedy over the valid actions of s (``env.valid_actions``; the shared
``epsilon_greedy``, so tie-breaking and exploration use the same random streams as ``TD0Model``).

learn: y = r + gamma * max over the valid a' of Q(s', a') (y = r when s' is terminal; on truncation it
bootstraps unless ``bootstrap_truncated`` is off), and Q(s, a) moves toward y on the taken action's column only.
``env.model()`` is never called.

Valid actions of the successor s'. ``StepResult`` has ``next_obs`` only, and after an auto-reset ``result.state``
is the start state, not s'. So the mask of s' comes from a function of ``next_obs`` [A, E, D] -> [A, E, K] bool,
the env's ``valid_actions_obs`` (``somtd.envs.base.EnvBase``): the gridworld's is
``cell_valid(state_index(next_obs))``; the default takes every action to be valid (Khepera: all 3 actions always
are). Invalid actions get -inf in the max, so their never-updated (optimistic) values cannot leak into the
target.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch

from somtd.envs.base import EnvBase, StepResult
from somtd.learners.base import LearnerBase
from somtd.learners.td0 import epsilon_greedy
from somtd.values.base import ActionValueFunction

ValidFn = Callable[[torch.Tensor], torch.Tensor]
"""obs [A, E, D] -> valid-action mask [A, E, K] bool of the state each observation shows."""


class QLearning(LearnerBase):
    """Model-free Q-learning on an ``ActionValueFunction`` (the Q-SOM); hyperparameters are [A] tensors."""

    def __init__(
        self,
        value: ActionValueFunction,
        *,
        gamma: torch.Tensor,
        epsilon: torch.Tensor,
        seeds: torch.Tensor,
        next_valid: ValidFn,
        bootstrap_truncated: bool = True,
    ) -> None:
        """Learner of ``value`` with per-agent ``gamma``, ``epsilon``, ``seeds`` [A].

        ``next_valid`` gives the successor's valid actions (the env's ``valid_actions_obs``).
        """
        self.value = value
        self.gamma = gamma  # [A]
        self.epsilon = epsilon  # [A]
        self.seeds = seeds  # [A]
        self.next_valid = next_valid
        self.bootstrap_truncated = bootstrap_truncated
        self._actions: torch.Tensor | None = None  # [A, E] the actions of the last training step

    def act(self, env: EnvBase, state: Any, obs: torch.Tensor, step: int, greedy: bool = False) -> torch.Tensor:
        """Epsilon-greedy actions [A, E] over Q(obs, .); ``obs`` None: the env observes ``state``."""
        if obs is None:
            obs = env.observe(state)  # [A, E, D]
        q = self.value.q_values(obs)  # [A, E, K]
        valid = env.valid_actions(state)  # [A, E, K]
        actions = epsilon_greedy(q, valid, self.epsilon, self.seeds, step, greedy, self.eval_ties)  # [A, E]
        if not greedy:
            self._actions = actions  # [A, E]
        return actions

    def targets(self, result: StepResult) -> torch.Tensor:
        """Y = r + gamma * max_{a' valid in s'} Q(s', a'); no bootstrap at terminal (and truncated) s'."""
        q_next = self.value.q_values(result.next_obs)  # [A, E, K]
        valid = self.next_valid(result.next_obs)  # [A, E, K]
        q_next = torch.where(valid, q_next, torch.full_like(q_next, -torch.inf))  # [A, E, K]
        best = q_next.amax(dim=-1)  # [A, E]
        boot = ~result.terminated & valid.any(dim=-1)  # [A, E]
        if not self.bootstrap_truncated:
            boot = boot & ~result.truncated  # [A, E]
        best = torch.where(boot, best, torch.zeros_like(best))  # [A, E]
        return result.reward + self.gamma.view(-1, 1) * best  # [A, E]

    def learn(self, obs: torch.Tensor, result: StepResult, active: torch.Tensor) -> torch.Tensor:
        """Move Q(obs, a) of the taken actions toward the targets for active agents; returns the TD error [A, E]."""
        if self._actions is None:
            raise RuntimeError("QLearning.learn needs the actions of a preceding act(greedy=False)")
        y = self.targets(result)  # [A, E]
        mask = active.view(-1, 1).expand_as(y)  # [A, E]
        return self.value.update_q(obs, self._actions, y, mask)  # [A, E]
