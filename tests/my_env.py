"""A user-defined env for somtd: a 1-D corridor (the worked example of docs/envs.md).

Cells 0..L-1 in a row (default L = 10); the agent starts in cell ``start`` (default 3) and must reach the
goal in the last cell; the cells left of the start are a dead end that optimistic values make it explore.
Actions: 0 left, 1 right (a move off either end is not allowed). Every move costs -1; the goal is terminal, so
the optimal return is -(L - 1 - start). Observation: the position scaled to [0, 1], D = 1.

Train it from the repository root with
``PYTHONPATH=. somtd-train --config configs/gridworld.yaml --set env.name=tests.my_env:Corridor`` (the module
must be importable; console scripts do not put the current directory on ``sys.path``).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from somtd.envs.base import ModelPrediction, StepResult


@dataclass
class CorridorState:
    """Batched state: a dataclass of tensors is checkpointed field by field by the training loop."""

    pos: torch.Tensor  # [A, E] long: current cell
    t: torch.Tensor  # [A, E] long: moves in the current episode


class Corridor:
    """Batched corridor env (``somtd.envs.base.BatchedEnv``)."""

    num_actions = 2  # K: 0 left, 1 right
    obs_dim = 1  # D
    action_names = ("left", "right")
    obs_meaning = "position along the corridor / (length - 1)"

    def __init__(
        self,
        num_agents: int,
        num_envs: int,
        max_steps: int,
        seeds: torch.Tensor,
        device: str | torch.device = "cpu",
        length: int = 10,
        start: int = 3,
    ) -> None:
        """Build it; the arguments are described in the class docstring."""
        self.num_agents, self.num_envs, self.max_steps = num_agents, num_envs, max_steps
        self.seeds = torch.as_tensor(seeds, dtype=torch.int64)  # [A] (deterministic env: unused)
        self.device = torch.device(device)
        self.length, self.start = length, start
        self.num_states = length  # S: one look-up-table entry per cell
        self.goal = length - 1
        self.shortest_path_length = self.goal - start  # optional: summary.json reports episodes_to_optimal
        self._moves = torch.tensor([-1, 1], device=self.device)  # [K]

    def _obs(self, pos: torch.Tensor) -> torch.Tensor:
        return (pos.to(torch.float32) / (self.length - 1)).unsqueeze(-1)  # [..., 1]

    def reset(self) -> tuple[CorridorState, torch.Tensor]:
        """Reset; see the class docstring."""
        pos = torch.full((self.num_agents, self.num_envs), self.start, dtype=torch.int64, device=self.device)
        state = CorridorState(pos=pos, t=torch.zeros_like(pos))  # [A, E], [A, E]
        return state, self._obs(pos)  # [A, E, 1]

    def _next(self, pos: torch.Tensor) -> torch.Tensor:
        """Cell after each action [..., K] (blocked moves stay put)."""
        nxt = pos.unsqueeze(-1) + self._moves  # [..., K]
        return nxt.clamp(0, self.length - 1)  # [..., K]

    def valid_actions(self, state: CorridorState) -> torch.Tensor:
        """[A, E, K] bool mask of the actions allowed in ``state``."""
        nxt = state.pos.unsqueeze(-1) + self._moves  # [A, E, K]
        return (nxt >= 0) & (nxt <= self.length - 1)  # [A, E, K]

    def model(self, state: CorridorState) -> ModelPrediction:
        """One-step look-ahead of every action, without changing ``state``."""
        nxt = self._next(state.pos)  # [A, E, K]
        return ModelPrediction(
            next_obs=self._obs(nxt),  # [A, E, K, 1]
            reward=torch.full(nxt.shape, -1.0, device=self.device),  # [A, E, K]
            terminated=nxt == self.goal,  # [A, E, K]
            valid=self.valid_actions(state),  # [A, E, K]
        )

    def step(self, state: CorridorState, actions: torch.Tensor) -> StepResult:
        """Step; see the class docstring."""
        nxt = torch.gather(self._next(state.pos), -1, actions.unsqueeze(-1)).squeeze(-1)  # [A, E]
        t = state.t + 1  # [A, E]
        terminated = nxt == self.goal  # [A, E]
        truncated = (t >= self.max_steps) & ~terminated  # [A, E]
        done = terminated | truncated  # [A, E]
        pos = torch.where(done, torch.full_like(nxt, self.start), nxt)  # [A, E] auto-reset
        return StepResult(
            state=CorridorState(pos=pos, t=torch.where(done, torch.zeros_like(t), t)),
            obs=self._obs(pos),  # [A, E, 1]
            next_obs=self._obs(nxt),  # [A, E, 1]
            reward=torch.full(nxt.shape, -1.0, device=self.device),  # [A, E]
            terminated=terminated,
            truncated=truncated,
        )

    def state_index(self, obs: torch.Tensor) -> torch.Tensor:
        """Discretise observations [..., D] to state indices [...] long."""
        return torch.round(obs[..., 0] * (self.length - 1)).long().clamp(0, self.length - 1)  # [...]

    def representative_states(self, count: int) -> torch.Tensor:
        """[A, M, D] observations for the pre-classification."""
        cells = torch.arange(self.length, device=self.device)  # [M]
        return self._obs(cells).unsqueeze(0).expand(self.num_agents, -1, -1).clone()  # [A, M, 1]


class NoStepCorridor(Corridor):
    """A corridor that lacks ``step``: ``check_env`` refuses it (tests/unit/test_env_protocol.py)."""

    step = None  # not a method: the protocol's required step(state, actions) is missing


class BrokenCorridor(Corridor):
    """A corridor whose constructor fails: ``build_env`` reports it as a one-line ConfigError."""

    def __init__(self, **kwargs: object) -> None:
        """Fail with a two-line message (the ConfigError must still be one line)."""
        raise ValueError("corridor length must be >= 2\nsee docs/envs.md")
