"""Dynamic neurons and offline consolidation (the paper's section 6, the "REM phase").

Online phase: a visited state whose input-space distance to its winner prototype exceeds ``threshold`` (in units
of the map's mean neighbour spacing) is a *critical pattern*. It is kept, with its value target, in a bounded
buffer of dynamic neurons [A, B, D] / [A, B]. A critical state within the threshold of a stored pattern updates
that pattern's target instead (y += eta2 * (target - y)); once the buffer is full new patterns are dropped (it
never grows past B). Dynamic neurons answer value queries: a query nearer to a dynamic neuron than to its winner
prototype reads the dynamic neuron's stored value.

Offline phase (``consolidate``, every ``every`` episodes of an agent, triggered by
``somtd.learners.consolidation.ConsolidationLearner``):

1. the composite value V_old (map + dynamic neurons) is recorded at the sample set: the current prototypes
   (value V_old(w_i)) and the stored patterns (their stored targets);
2. the map is retrained on that sample set with the standard SOM rule (``somtd.som.train_offline``, online
   mode, a short sigma/eta schedule starting from the current prototypes);
3. the values are carried over: the output weights v' minimise sum_m (V'(x_m) - t_m)^2 + ridge * sum_i
   (v'_i - V_old(w'_i))^2 over the sample set (a batched linear solve; V' is linear in v' for both readouts),
   so the new map reproduces what was learned, and a neuron no sample reaches keeps the old value at its new
   position;
4. the buffer is emptied.

Only the soft and winner readouts of ``SomValueMap`` (state values) are supported, not the Q-SOM.
"""

from __future__ import annotations

from typing import Any

import torch

from somtd.som import sq_distances, train_offline
from somtd.som.quality import mean_neighbour_spacing
from somtd.values.som_value import SomValueMap


class ConsolidatingValue:
    """A ``SomValueMap`` plus a bounded buffer of dynamic neurons and an offline consolidation pass."""

    def __init__(
        self,
        base: SomValueMap,
        *,
        threshold: float,
        buffer: int,
        epochs: int = 10,
        sigma_start: float = 1.0,
        sigma_end: float = 0.3,
        eta_start: float = 0.1,
        eta_end: float = 0.01,
        ridge: float = 1e-2,
        seeds: torch.Tensor | None = None,
    ) -> None:
        """Build it; the arguments are described in the class docstring."""
        if buffer < 1 or threshold <= 0 or epochs < 0 or ridge <= 0:
            raise ValueError("need buffer >= 1, threshold > 0, epochs >= 0 and ridge > 0")
        self.base = base
        self.num_agents = base.num_agents  # A
        a, _, d = base.w.shape  # A, N, D
        self.capacity = buffer  # B
        spacing = mean_neighbour_spacing(base.w, base.coords)  # [A]
        self.radius = (threshold * spacing).clamp_min(1e-6)  # [A] input-space distance
        self.dyn_x = base.w.new_zeros(a, buffer, d)  # [A, B, D]
        self.dyn_y = base.w.new_zeros(a, buffer)  # [A, B]
        self.dyn_n = torch.zeros(a, dtype=torch.int64, device=base.w.device)  # [A]
        self.epochs = epochs
        self.sigma = (sigma_start, sigma_end)
        self.eta = (eta_start, eta_end)
        self.ridge = ridge
        self.seeds = seeds
        self.consolidations = torch.zeros(a, dtype=torch.int64)  # [A] passes done, for logs and tests

    def __getattr__(self, name: str) -> Any:
        """Attributes of the map (``w``, ``v``, ``coords``, ``refine``, ``readout``, ...)."""
        return getattr(self.__dict__["base"], name)

    def static_features(self) -> bool:
        """Never: consolidation retrains the prototypes and dynamic neurons answer queries the map's features miss.

        Without this, ``__getattr__`` would answer with the map's own ``static_features`` (True without
        refinement) and planning would back up through the map's cached features, bypassing the dynamic neurons.
        """
        return False

    # -- dynamic neurons -------------------------------------------------------------------------------------
    def _dyn_valid(self) -> torch.Tensor:
        """Attributes of the wrapped object."""
        slots = torch.arange(self.capacity, device=self.dyn_x.device)  # [B]
        return slots.view(1, -1) < self.dyn_n.view(-1, 1)  # [A, B]

    def _nearest_dyn(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Distance [A, M] to and index [A, M] of the nearest stored pattern (inf where none)."""
        d2 = sq_distances(obs, self.dyn_x)  # [A, M, B]
        d2 = torch.where(self._dyn_valid().unsqueeze(1), d2, torch.full_like(d2, torch.inf))  # [A, M, B]
        best, idx = d2.min(dim=-1)  # [A, M], [A, M]
        return best.sqrt(), idx

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """V(s) for obs [A, M, D]; returns [A, M]."""
        v = self.base.value(obs)  # [A, M]
        d_win = sq_distances(obs, self.base.w).amin(dim=-1).sqrt()  # [A, M]
        d_dyn, idx = self._nearest_dyn(obs)  # [A, M], [A, M]
        v_dyn = torch.gather(self.dyn_y, 1, idx)  # [A, M]
        return torch.where(d_dyn < d_win, v_dyn, v)  # [A, M]

    def update(self, obs: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Move V(obs) toward ``target`` [A, M] where ``mask`` [A, M]; returns the TD error before the update [A, M]."""
        before = self.value(obs)  # [A, M]
        d_win = sq_distances(obs, self.base.w).amin(dim=-1).sqrt()  # [A, M]
        critical = mask & (d_win > self.radius.view(-1, 1))  # [A, M]
        d_dyn, idx = self._nearest_dyn(obs)  # [A, M], [A, M]
        known = critical & (d_dyn <= self.radius.view(-1, 1))  # [A, M]
        # stored patterns near a critical state move toward its target (mean pull over the batch, like eq. 7)
        k = torch.nn.functional.one_hot(idx, self.capacity).to(obs.dtype) * known.unsqueeze(-1)  # [A, M, B]
        num = torch.bmm(k.transpose(1, 2), target.unsqueeze(-1)).squeeze(-1)  # [A, B]
        den = k.sum(dim=1)  # [A, B]
        self.dyn_y += self.base.eta2.view(-1, 1) * (num - den * self.dyn_y) / den.clamp_min(1.0)  # [A, B]
        # new patterns take the next free slots; those past the bound are dropped
        new = critical & ~known  # [A, M]
        slot = self.dyn_n.view(-1, 1) + new.long().cumsum(dim=1) - 1  # [A, M]
        keep = new & (slot < self.capacity)  # [A, M]
        ai, mi = keep.nonzero(as_tuple=True)  # [P], [P]
        self.dyn_x[ai, slot[ai, mi]] = obs[ai, mi]  # [P, D]
        self.dyn_y[ai, slot[ai, mi]] = target[ai, mi]  # [P]
        self.dyn_n += keep.long().sum(dim=1)  # [A]
        self.base.update(obs, target, mask)  # [A, M]
        return torch.where(mask, target - before, torch.zeros_like(before))  # [A, M]

    # -- offline consolidation -------------------------------------------------------------------------------
    def _readout_kernel(self, x: torch.Tensor) -> torch.Tensor:
        """Readout weights [A, M, N] of the map at x [A, M, D] (V(x) = kernel @ v)."""
        d2 = sq_distances(x, self.base.w)  # [A, M, N]
        if self.base.readout == "winner":
            return torch.nn.functional.one_hot(d2.argmin(dim=-1), d2.shape[-1]).to(x.dtype)  # [A, M, N]
        return torch.softmax(self.base._soft_logits(d2), dim=-1)  # [A, M, N]

    def consolidate(self, agents: torch.Tensor | None = None) -> None:
        """The offline pass for agents where ``agents`` [A] bool (all when None)."""
        base = self.base
        a, n, _ = base.w.shape  # A, N
        sel = torch.ones(a, dtype=torch.bool, device=base.w.device) if agents is None else agents  # [A]
        x = torch.cat([base.w, self.dyn_x], dim=1)  # [A, N+B, D]
        t = torch.cat([self.value(base.w), self.dyn_y], dim=1)  # [A, N+B]
        m = torch.cat([torch.ones(a, n, dtype=torch.bool, device=x.device), self._dyn_valid()], dim=1)  # [A, N+B]
        w_new = (
            train_offline(
                base.w,
                x,
                base.grid_d2,
                epochs=self.epochs,
                sigma_start=self.sigma[0],
                sigma_end=self.sigma[1],
                eta_start=self.eta[0],
                eta_end=self.eta[1],
                mode="online",
                neighbourhood=base.neighbourhood_name,
                seeds=self.seeds,
                mask=m,
            )
            if self.epochs
            else base.w.clone()
        )  # [A, N, D]
        v0 = self.value(w_new)  # [A, N] the old composite value at the new prototypes
        w_old = base.w.clone()  # [A, N, D]
        base.w.copy_(torch.where(sel.view(-1, 1, 1), w_new, w_old))  # [A, N, D]
        g = self._readout_kernel(x) * m.unsqueeze(-1).to(x.dtype)  # [A, N+B, N]
        lhs = torch.bmm(g.transpose(1, 2), g) + self.ridge * torch.eye(n, device=x.device)  # [A, N, N]
        rhs = torch.bmm(g.transpose(1, 2), t.unsqueeze(-1)).squeeze(-1) + self.ridge * v0  # [A, N]
        v_new = torch.linalg.solve(lhs, rhs.unsqueeze(-1)).squeeze(-1)  # [A, N]
        base.v.copy_(torch.where(sel.view(-1, 1), v_new, base.v))  # [A, N]
        self.dyn_n = torch.where(sel, torch.zeros_like(self.dyn_n), self.dyn_n)  # [A]
        self.consolidations += sel.long().cpu()  # [A]

    # -- bookkeeping -----------------------------------------------------------------------------------------
    def num_parameters(self) -> int:
        """Parameters of one agent's value function."""
        return self.base.num_parameters() + self.capacity * (self.dyn_x.shape[-1] + 1)

    def state_dict(self) -> dict[str, torch.Tensor]:
        """The learned tensors, for checkpoints."""
        return {
            **self.base.state_dict(),
            "dyn_x": self.dyn_x.clone(),
            "dyn_y": self.dyn_y.clone(),
            "dyn_n": self.dyn_n.clone(),
        }

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        """Restore what ``state_dict`` returned (shapes must match)."""
        self.base.load_state_dict({k: state[k] for k in ("w", "v", "tau")})
        for key in ("dyn_x", "dyn_y", "dyn_n"):
            if state[key].shape != getattr(self, key).shape:
                raise ValueError(f"dynamic-neuron {key} shape {tuple(state[key].shape)} does not match")
            getattr(self, key).copy_(state[key])
