"""Q-SOM (paper section 6, "a combination of Q-Learning with the modified SOM").

A SOM whose neurons carry one output weight per action, ``q`` [A, N, K], so Q(s, a) needs no model of the environment.

Readouts are those of ``SomValueMap`` (``agent.som.readout``):

- ``winner``: Q(s, .) = q_c(.) of the winner neuron c;
- ``soft``: Q(s, .) = sum_i g_i(s) q_i(.) with the same normalised Gaussian g (width ``soft_width`` mean
  prototype spacings).

Update, for visited states x_m [A, M, D], taken actions a_m [A, M] and targets y_m [A, M], on the taken
action's column only (eq. 7 per column):

- winner: q_ik += eta2 * sum_m h_mi [a_m = k] (y_m - q_ik) / max(1, sum_m h_mi [a_m = k]), h the grid
  neighbourhood of the winner (online sigma);
- soft: q_ik += eta2 * sum_m g_mi [a_m = k] (y_m - Q(x_m, a_m)) / max(1, sum_m g_mi [a_m = k]) (the
  semi-gradient form of ``SomValueMap``, sharing the TD error over the readout's weights);
- prototypes: refined at visited states exactly as in ``SomValueMap`` (eq. 3) when ``refine`` is on.

``v`` [A, N] is kept equal to max_k q_ik after every update, so the pictures, exports and the NaN guard that
read a state-value map see the greedy value of each neuron. ``value(obs)`` is max_k Q(obs, k) over all K
actions (it does not know which actions are valid in obs).

``QSomMap`` is an ``somtd.values.base.ActionValueFunction``: it learns through ``update_q`` and has no
state-value ``update``.
"""

from __future__ import annotations

from typing import Any

import torch

from somtd.som import sq_distances
from somtd.values.base import normalised_update
from somtd.values.som_value import SomMapBase


class QSomMap(SomMapBase):
    """A Q-SOM for A agents: prototypes ``w`` [A, N, D], action values ``q`` [A, N, K]."""

    def __init__(self, weights: torch.Tensor, rows: int, cols: int, *, num_actions: int, **kwargs: Any) -> None:
        """A map as ``SomMapBase`` (same keywords) whose neurons carry ``num_actions`` output weights each."""
        super().__init__(weights, rows, cols, **kwargs)
        if num_actions < 1:
            raise ValueError(f"num_actions must be >= 1, got {num_actions}")
        self.num_actions = num_actions  # K
        self.q = self.v.unsqueeze(-1).repeat(1, 1, num_actions)  # [A, N, K]

    # -- readout ---------------------------------------------------------------------------------------------
    def _kernel(self, d2: torch.Tensor) -> torch.Tensor:
        """Readout weights [A, M, N] of the states whose squared prototype distances are ``d2`` [A, M, N]."""
        if self.readout == "winner":
            c = d2.argmin(dim=-1)  # [A, M]
            return torch.nn.functional.one_hot(c, d2.shape[-1]).to(d2.dtype)  # [A, M, N]
        return torch.softmax(self._soft_logits(d2), dim=-1)  # [A, M, N]

    def q_values(self, obs: torch.Tensor) -> torch.Tensor:
        """Q(obs, .) for obs [A, M, D]; returns [A, M, K]."""
        d2 = sq_distances(obs, self.w)  # [A, M, N]
        if self.readout == "winner":
            c = d2.argmin(dim=-1)  # [A, M]
            idx = c.unsqueeze(-1).expand(-1, -1, self.num_actions)  # [A, M, K]
            return torch.gather(self.q, 1, idx)  # [A, M, K]
        return torch.bmm(self._kernel(d2), self.q)  # [A, M, K]

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """max_k Q(obs, k) [A, M] for obs [A, M, D] (over all K actions)."""
        return self.q_values(obs).amax(dim=-1)  # [A, M]

    # -- learning --------------------------------------------------------------------------------------------
    def update_q(
        self, obs: torch.Tensor, action: torch.Tensor, target: torch.Tensor, mask: torch.Tensor
    ) -> torch.Tensor:
        """Move Q(obs, action) toward ``target`` where ``mask``; obs [A, M, D], action/target/mask [A, M].

        Returns the TD error target - Q(obs, action) before the update [A, M] (0 where masked out).
        """
        d2 = sq_distances(obs, self.w)  # [A, M, N]
        m = mask.to(self.w.dtype).unsqueeze(-1)  # [A, M, 1]
        onehot = torch.nn.functional.one_hot(action, self.num_actions).to(self.w.dtype)  # [A, M, K]
        if self.readout == "winner" or self.refine:
            c = d2.argmin(dim=-1)  # [A, M]
            h = self._h_tab[self._h_idx.view(-1, 1), c] * m  # [A, M, N]
        if self.readout == "winner":
            before = torch.gather(self.q, 1, c.unsqueeze(-1).expand(-1, -1, self.num_actions))  # [A, M, K]
            before = (before * onehot).sum(dim=-1)  # [A, M]
            k = h  # [A, M, N]
            pull = target  # [A, M]
        else:
            g = torch.softmax(self._soft_logits(d2), dim=-1)  # [A, M, N]
            before = (torch.bmm(g, self.q) * onehot).sum(dim=-1)  # [A, M]
            k = g * m  # [A, M, N]
            pull = target - before  # [A, M]
        # per (neuron, action): numerator sum_m k_mi [a_m = j] pull_m, weight sum_m k_mi [a_m = j]
        num = torch.bmm(k.transpose(1, 2), onehot * pull.unsqueeze(-1))  # [A, N, K]
        den = torch.bmm(k.transpose(1, 2), onehot)  # [A, N, K]
        if self.readout == "winner":
            dq = (num - den * self.q) / den.clamp_min(1.0)  # [A, N, K]
        else:
            dq = num / den.clamp_min(1.0)  # [A, N, K]
        self.q += self.eta2.view(-1, 1, 1) * dq  # [A, N, K]
        self.v = self.q.amax(dim=-1)  # [A, N]
        if self.refine:
            self.w += normalised_update(h, obs, self.w, self.eta)  # [A, N, D]
        return torch.where(mask, target - before, torch.zeros_like(before))  # [A, M]

    # -- bookkeeping -----------------------------------------------------------------------------------------
    def num_parameters(self) -> int:
        """Prototypes plus K output weights per neuron of one agent's map."""
        n, d = self.w.shape[1], self.w.shape[2]
        return n * d + n * self.num_actions

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Copies of ``w``, ``q`` and ``tau`` for checkpoints."""
        return {"w": self.w.clone(), "q": self.q.clone(), "tau": self.tau.clone()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        """Restore ``w``, ``q`` and ``tau`` in place (``v`` = max_k q); a shape mismatch raises ``ValueError``."""
        for key in ("w", "q", "tau"):
            if state[key].shape != getattr(self, key).shape:
                raise ValueError(
                    f"Q-SOM {key} shape {tuple(state[key].shape)} does not match {tuple(getattr(self, key).shape)}"
                )
        self.w.copy_(state["w"])
        self.q.copy_(state["q"])
        self.tau.copy_(state["tau"])
        self.v = self.q.amax(dim=-1)  # [A, N]
