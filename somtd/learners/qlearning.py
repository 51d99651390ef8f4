"""Q-learning with a Q-SOM (paper section 6): model-free, batched over agents and envs.

act: Q(s, .) from the map, epsilon-greedy over the valid actions of s (``env.valid_actions``; the shared
``epsilon_greedy``, so tie-breaking and exploration use the same random streams as ``TD0Model``).

learn: y = r + gamma * max over the valid a' of Q(s', a') (y = r when s' is terminal; on truncation it
bootstraps unless ``bootstrap_truncated`` is off), and Q(s, a) moves toward y on the taken action's column only.
``env.model()`` is never called.

Valid actions of the successor s'. ``StepResult`` has ``next_obs`` only, and after an auto-reset ``result.state``
is the start state, not s'. So the mask of s' comes from a function of ``next_obs`` [A, E, D] -> [A, E, K] bool,
``successor_valid_fn(env)``: for envs with discrete cells (``cell_valid`` and ``state_index``, the gridworld)
it is ``cell_valid(state_index(next_obs))``; an env may instead provide ``valid_actions_obs(obs)``; otherwise
every action is taken to be valid (Khepera: all 3 actions always are). Invalid actions get -inf in the max, so
their never-updated (optimistic) values cannot leak into the target.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch

from somtd.envs.base import BatchedEnv, StepResult
from somtd.learners.td0 import epsilon_greedy
from somtd.values.qsom import QSomMap

ValidFn = Callable[[torch.Tensor], torch.Tensor]


def successor_valid_fn(env: BatchedEnv) -> ValidFn:
    """obs [A, E, D] -> valid-action mask [A, E, K] bool for the state each observation shows (see module doc)."""
    if hasattr(env, "valid_actions_obs"):
        return env.valid_actions_obs
    if hasattr(env, "cell_valid") and hasattr(env, "state_index"):
        return lambda obs: env.cell_valid(env.state_index(obs))  # [A, E, K]
    k = env.num_actions

    def all_valid(obs: torch.Tensor) -> torch.Tensor:
        return torch.ones(*obs.shape[:-1], k, dtype=torch.bool, device=obs.device)  # [A, E, K]

    return all_valid


def observe(env: BatchedEnv, state: Any) -> torch.Tensor:
    """Observation [A, E, D] of a batched ``state`` for callers that pass ``obs=None`` (``api.act_state``)."""
    if hasattr(env, "observe"):
        return env.observe(state)  # [A, E, D]
    if hasattr(env, "cell_obs"):
        return env.cell_obs(state.cell)  # [A, E, D]
    raise ValueError("Q-learning needs the observation: this env cannot make one from its state")


class QLearning:
    """Model-free Q-learning on a ``QSomMap``; hyperparameters are [A] tensors."""

    def __init__(
        self,
        value: QSomMap,
        *,
        gamma: torch.Tensor,
        epsilon: torch.Tensor,
        seeds: torch.Tensor,
        next_valid: ValidFn,
        bootstrap_truncated: bool = True,
    ) -> None:
        self.value = value
        self.gamma = gamma  # [A]
        self.epsilon = epsilon  # [A]
        self.seeds = seeds  # [A]
        self.next_valid = next_valid
        self.bootstrap_truncated = bootstrap_truncated
        self._actions: torch.Tensor | None = None  # [A, E] the actions of the last training step

    def act(self, env: BatchedEnv, state: Any, obs: torch.Tensor, step: int, greedy: bool = False) -> torch.Tensor:
        if obs is None:
            obs = observe(env, state)  # [A, E, D]
        q = self.value.q_values(obs)  # [A, E, K]
        valid = env.valid_actions(state)  # [A, E, K]
        actions = epsilon_greedy(q, valid, self.epsilon, self.seeds, step, greedy)  # [A, E]
        if not greedy:
            self._actions = actions  # [A, E]
        return actions

    def targets(self, result: StepResult) -> torch.Tensor:
        """y = r + gamma * max_{a' valid in s'} Q(s', a'); no bootstrap at terminal (and truncated) s'."""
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
        if self._actions is None:
            raise RuntimeError("QLearning.learn needs the actions of a preceding act(greedy=False)")
        y = self.targets(result)  # [A, E]
        mask = active.view(-1, 1).expand_as(y)  # [A, E]
        return self.value.update_q(obs, self._actions, y, mask)  # [A, E]
