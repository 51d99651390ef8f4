"""The interfaces of value functions, each batched over agents and updated toward targets under a mask.

``ValueFunction``: state values (SOM value map, table); ``ActionValueFunction``: action values (the Q-SOM).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import torch


@runtime_checkable
class ValueFunction(Protocol):
    """State-value function for A independent agents.

    All methods are batched over agents: ``obs`` is [A, M, D] (M states per agent, e.g. E envs or E*K
    look-ahead successors), targets and masks are [A, M].
    """

    num_agents: int  # A

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """V(s) for obs [A, M, D]; returns [A, M]."""
        ...

    def update(self, obs: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Move V(obs) toward ``target`` [A, M] where ``mask`` [A, M] is True.

        Returns the TD error ``target - V(obs)`` before the update [A, M] (0 where masked out).
        """
        ...

    def num_parameters(self) -> int:
        """Parameters of one agent's value function (the paper's memory comparison)."""
        ...

    def state_dict(self) -> dict[str, torch.Tensor]:
        """The learned tensors, for checkpoints."""
        ...

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        """Restore what ``state_dict`` returned (shapes must match)."""
        ...


@runtime_checkable
class ActionValueFunction(Protocol):
    """Action-value function Q(s, a) for A agents and K actions (model-free learners, e.g. Q-learning).

    Batched like ``ValueFunction``: ``obs`` [A, M, D], actions, targets and masks [A, M].
    """

    num_agents: int  # A
    num_actions: int  # K

    def q_values(self, obs: torch.Tensor) -> torch.Tensor:
        """Q(obs, .) for obs [A, M, D]; returns [A, M, K]."""
        ...

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """max_a Q(obs, a) [A, M] (the greedy state value, for pictures and exports)."""
        ...

    def update_q(
        self, obs: torch.Tensor, action: torch.Tensor, target: torch.Tensor, mask: torch.Tensor
    ) -> torch.Tensor:
        """Move Q(obs, action) toward ``target`` [A, M] where ``mask`` [A, M].

        Returns the TD error before the update [A, M] (0 where masked out).
        """
        ...

    def num_parameters(self) -> int:
        """Parameters of one agent's action-value function."""
        ...

    def state_dict(self) -> dict[str, torch.Tensor]:
        """The learned tensors, for checkpoints."""
        ...

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        """Restore what ``state_dict`` returned (shapes must match)."""
        ...


def normalised_update(
    kernel: torch.Tensor, targets: torch.Tensor, current: torch.Tensor, step: torch.Tensor
) -> torch.Tensor:
    """Increment for parameters ``current`` [A, N, C] pulled toward ``targets`` [A, M, C].

    Weights ``kernel`` [A, M, N], step size ``step`` [A]:

        delta_i = step * sum_m k_mi (t_m - c_i) / max(1, sum_m k_mi)

    With one sample (M = 1) and k <= 1 this is exactly the paper's rule (eq. 3 for prototypes, eq. 7 for output
    weights, eq. 5 for a table with a one-hot kernel and step 1). With many envs per agent updating at once it is
    the kernel-weighted mean pull, which never overshoots however many envs visit the same neuron; a plain sum
    would multiply the step by the visit count. Deterministic (no scatter races).
    """
    num = torch.bmm(kernel.transpose(1, 2), targets)  # [A, N, C]
    den = kernel.sum(dim=1).unsqueeze(-1)  # [A, N, 1]
    return step.view(-1, 1, 1) * (num - den * current) / den.clamp_min(1.0)  # [A, N, C]
