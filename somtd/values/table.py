"""Look-up table baseline: one value per discrete state (the paper's 289-entry table for the 17x17 grid)."""

from __future__ import annotations

from collections.abc import Callable

import torch


class TableValue:
    """V [A, S] with update V(s) += alpha * (y - V(s)); alpha = 1 reproduces the paper's eq. 5 exactly.

    ``index_fn`` maps observations [..., D] to state indices [...] (the env's ``state_index``).
    """

    def __init__(
        self,
        num_states: int,
        index_fn: Callable[[torch.Tensor], torch.Tensor],
        value_init: torch.Tensor,
        alpha: torch.Tensor,
    ) -> None:
        """Build it; the arguments are described in the class docstring."""
        self.num_agents = value_init.shape[0]  # A
        self.num_states = num_states  # S
        self.index_fn = index_fn
        self.v = value_init.to(torch.float32).view(-1, 1).repeat(1, num_states)  # [A, S]
        self.alpha = alpha.to(self.v)  # [A]

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """V(s) for obs [A, M, D]; returns [A, M]."""
        idx = self.index_fn(obs)  # [A, M]
        return torch.gather(self.v, 1, idx)  # [A, M]

    def update(self, obs: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Move V(obs) toward ``target`` [A, M] where ``mask`` [A, M]; returns the TD error before the update [A, M]."""
        idx = self.index_fn(obs)  # [A, M]
        before = torch.gather(self.v, 1, idx)  # [A, M]
        m = mask.to(self.v.dtype)  # [A, M]
        # Same rule as values.base.normalised_update with a one-hot kernel, as two scatter-adds (no [A, M, S]
        # kernel): V(s) += alpha * (sum of targets at s - count(s) * V(s)) / max(1, count(s)).
        num = torch.zeros_like(self.v).scatter_add_(1, idx, target * m)  # [A, S]
        cnt = torch.zeros_like(self.v).scatter_add_(1, idx, m)  # [A, S]
        self.v += self.alpha.view(-1, 1) * (num - cnt * self.v) / cnt.clamp_min(1.0)  # [A, S]
        return torch.where(mask, target - before, torch.zeros_like(before))  # [A, M]

    def num_parameters(self) -> int:
        """Parameters of one agent's value function."""
        return self.num_states

    def state_dict(self) -> dict[str, torch.Tensor]:
        """The learned tensors, for checkpoints."""
        return {"v": self.v.clone()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        """Restore what ``state_dict`` returned (shapes must match)."""
        if state["v"].shape != self.v.shape:
            raise ValueError(f"table shape {tuple(state['v'].shape)} does not match {tuple(self.v.shape)}")
        self.v.copy_(state["v"])
