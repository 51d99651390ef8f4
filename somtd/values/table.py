"""Look-up table baselines: one value per discrete state, or one action value per state and action.

``TableValue`` is the paper's 289-entry table for the 17x17 grid; ``TableQValue`` holds Q [A, S, K] for
``agent.learner: qlearning`` with ``agent.value: table``.
"""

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


class TableQValue:
    """Q [A, S, K] with update Q(s, a) += alpha * (y - Q(s, a)) on the taken action only (tabular Q-learning).

    An ``somtd.values.base.ActionValueFunction``. Several envs of an agent hitting the same (s, a) in one step
    move it toward the mean of their targets, as ``TableValue`` does. ``v`` [A, S] is kept equal to
    max_k Q(s, k) (the pictures and the NaN guard read it).
    """

    def __init__(
        self,
        num_states: int,
        index_fn: Callable[[torch.Tensor], torch.Tensor],
        value_init: torch.Tensor,
        alpha: torch.Tensor,
        num_actions: int,
    ) -> None:
        """A table of ``num_states`` x ``num_actions`` per agent; ``index_fn`` maps obs [..., D] to states [...]."""
        if num_actions < 1:
            raise ValueError(f"num_actions must be >= 1, got {num_actions}")
        self.num_agents = value_init.shape[0]  # A
        self.num_states = num_states  # S
        self.num_actions = num_actions  # K
        self.index_fn = index_fn
        init = value_init.to(torch.float32).view(-1, 1, 1)  # [A, 1, 1]
        self.q = init.repeat(1, num_states, num_actions)  # [A, S, K]
        self.v = self.q.amax(dim=-1)  # [A, S]
        self.alpha = alpha.to(self.q)  # [A]

    def q_values(self, obs: torch.Tensor) -> torch.Tensor:
        """Q(obs, .) for obs [A, M, D]; returns [A, M, K]."""
        idx = self.index_fn(obs)  # [A, M]
        return torch.gather(self.q, 1, idx.unsqueeze(-1).expand(-1, -1, self.num_actions))  # [A, M, K]

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """max_k Q(obs, k) [A, M] for obs [A, M, D]."""
        return self.q_values(obs).amax(dim=-1)  # [A, M]

    def update_q(
        self, obs: torch.Tensor, action: torch.Tensor, target: torch.Tensor, mask: torch.Tensor
    ) -> torch.Tensor:
        """Move Q(obs, action) toward ``target`` [A, M] where ``mask`` [A, M]; returns the TD error before [A, M]."""
        k = self.num_actions
        flat = self.index_fn(obs) * k + action  # [A, M] index into S * K
        q = self.q.view(self.num_agents, -1)  # [A, S*K] (a view: updates land in self.q)
        before = torch.gather(q, 1, flat)  # [A, M]
        m = mask.to(q.dtype)  # [A, M]
        num = torch.zeros_like(q).scatter_add_(1, flat, target * m)  # [A, S*K]
        cnt = torch.zeros_like(q).scatter_add_(1, flat, m)  # [A, S*K]
        q += self.alpha.view(-1, 1) * (num - cnt * q) / cnt.clamp_min(1.0)  # [A, S*K]
        self.v = self.q.amax(dim=-1)  # [A, S]
        return torch.where(mask, target - before, torch.zeros_like(before))  # [A, M]

    def num_parameters(self) -> int:
        """Parameters of one agent's table: S x K."""
        return self.num_states * self.num_actions

    def state_dict(self) -> dict[str, torch.Tensor]:
        """The learned tensors, for checkpoints."""
        return {"q": self.q.clone()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        """Restore what ``state_dict`` returned (shapes must match)."""
        if state["q"].shape != self.q.shape:
            raise ValueError(f"Q table shape {tuple(state['q'].shape)} does not match {tuple(self.q.shape)}")
        self.q.copy_(state["q"])
        self.v = self.q.amax(dim=-1)  # [A, S]
