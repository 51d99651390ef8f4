"""Tile coding (Sutton & Barto 2018, section 9.5.4; Sutton's ``tiles3``), batched over agents.

Observations are in [0, 1]^D (the envs scale them; values outside are clipped). Each of the T ``tilings``
cuts every dimension into ``per_dim`` tiles; tiling t is displaced from the first by t times the asymmetric
vector (1, 3, 5, ..., 2D - 1) in units of tile width / T. This is exactly ``tiles3.tiles(iht, T, floats)``
with ``floats = per_dim * obs``: with q_i = floor(floats_i * T), the coordinates of tiling t are

    (t, (q_0 + t * 1) // T, (q_1 + t * 3) // T, ..., (q_{D-1} + t * (2D - 1)) // T).

Indices. The full grid has G = T * prod_i R_i tiles (R_i the coordinate values of dimension i, the offsets
included). When G <= ``size`` every tile gets its own weight (dense index t * prod R + coordinates in row-major
order; tiles3's index hash table never collides then, so only the numbering differs). When G > ``size`` the
coordinate tuple is hashed as tiles3 does once its table is full: ``hash(tuple(coords)) % size`` with
Python's own tuple hash, reproduced here in int64 tensor arithmetic. tiles3's dictionary stage (numbers
handed out in order of first visit) is skipped: in a batch that order depends on the other agents, and agent
k must equal its solo run.

Values, with the book's step size ``alpha`` (each tiling steps alpha / T, so one update moves V(s) by
alpha * error when no other visited state shares a tile):

- ``TileValue`` (state values, for model-based learners): w [A, F], V(s) = sum of the T active weights;
- ``TileQ`` (action values, for model-free learners): w [A, F, K], Q(s, .) = sum of the T active rows.

Updates toward targets y_m of several envs at once use the project's normalised rule per weight (as the
look-up table): w_j += alpha / T * sum_m [j active in m] (y_m - V(x_m)) / max(1, visits of j), which is the
book's semi-gradient step with one env. Sarsa(lambda)'s traces (``somtd.learners.sarsa``) read the active
tiles through ``trace_features``.
"""

from __future__ import annotations

import torch

_M64 = (1 << 64) - 1
_XXPRIME_1 = 11400714785074694791
_XXPRIME_2 = 14029467366897019727
_XXPRIME_5 = 2870177450012600261


def _signed(x: int) -> int:
    """A 64-bit pattern as the int64 value torch stores."""
    x &= _M64
    return x - (1 << 64) if x >= 1 << 63 else x


def _rotl31(x: torch.Tensor) -> torch.Tensor:
    """Rotate int64 bit patterns left by 31 (the right shift made logical)."""
    return (x << 31) | ((x >> 33) & ((1 << 31) - 1))  # [...]


def tuple_hash(coords: torch.Tensor) -> torch.Tensor:
    """Python's ``hash(tuple(row))`` of every row of non-negative int64 ``coords`` [..., L] -> [...] int64.

    CPython 3.8+'s xxHash-based tuple hash; ``hash(n) == n`` for ints 0 <= n < 2**61 - 1.
    """
    acc = torch.full(coords.shape[:-1], _signed(_XXPRIME_5), dtype=torch.int64, device=coords.device)  # [...]
    for i in range(coords.shape[-1]):
        acc = acc + coords[..., i] * _signed(_XXPRIME_2)  # [...]
        acc = _rotl31(acc)  # [...]
        acc = acc * _signed(_XXPRIME_1)  # [...]
    acc = acc + _signed(coords.shape[-1] ^ (_XXPRIME_5 ^ 3527539))  # [...]
    return torch.where(acc == -1, torch.full_like(acc, 1546275796), acc)  # [...]


class TileCoder:
    """Active tiles of observations: T tilings of ``per_dim`` tiles per dimension over [0, 1]^D.

    Args:
        obs_dim: D.
        tilings: T.
        per_dim: Tiles per dimension in each tiling.
        size: Weights available; the grid is hashed into them when it has more tiles.
    """

    def __init__(self, obs_dim: int, tilings: int, per_dim: int, size: int) -> None:
        """Build it; the arguments are described in the class docstring."""
        if min(obs_dim, tilings, per_dim, size) < 1:
            raise ValueError("obs_dim, tilings, per_dim and size must all be >= 1")
        self.obs_dim, self.tilings, self.per_dim, self.size = obs_dim, tilings, per_dim, size
        self.displacement = [2 * i + 1 for i in range(obs_dim)]  # (1, 3, 5, ...)
        # coordinate values per dimension: q in [0, per_dim * T], plus offsets up to (T - 1) * (2i + 1)
        self.ranges = [(per_dim * tilings + (tilings - 1) * d) // tilings + 1 for d in self.displacement]
        per_tiling = 1
        for r in self.ranges:
            per_tiling *= r
        self.per_tiling = per_tiling
        self.grid = tilings * per_tiling
        """Tiles of the full grid (G)."""
        self.hashed = self.grid > size
        """Whether indices are hashed (G > size) rather than dense."""
        self.num_features = size if self.hashed else self.grid
        """F: weights per action."""

    def coordinates(self, obs: torch.Tensor) -> torch.Tensor:
        """tiles3's coordinates (tiling, c_0, ..., c_{D-1}) of obs [..., D]: [..., T, D + 1] int64."""
        t = self.tilings
        x = obs.to(torch.float64).clamp(0.0, 1.0)  # [..., D]
        q = torch.floor(x * self.per_dim * t).to(torch.int64)  # [..., D]
        tiling = torch.arange(t, dtype=torch.int64, device=obs.device)  # [T]
        disp = torch.tensor(self.displacement, dtype=torch.int64, device=obs.device)  # [D]
        c = torch.div(q.unsqueeze(-2) + tiling.view(-1, 1) * disp, t, rounding_mode="floor")  # [..., T, D]
        lead = tiling.expand(*c.shape[:-1]).unsqueeze(-1)  # [..., T, 1]
        return torch.cat([lead, c], dim=-1)  # [..., T, D + 1]

    def active(self, obs: torch.Tensor) -> torch.Tensor:
        """Indices in [0, F) of the T active tiles of obs [..., D]: [..., T] int64."""
        coords = self.coordinates(obs)  # [..., T, D + 1]
        if self.hashed:
            return torch.remainder(tuple_hash(coords), self.size)  # [..., T]
        idx = coords[..., 0] * self.per_tiling  # [..., T]
        stride = self.per_tiling
        for i, r in enumerate(self.ranges):
            stride //= r
            idx = idx + coords[..., 1 + i] * stride  # [..., T]
        return idx  # [..., T]


def _normalised_step(
    w: torch.Tensor, pos: torch.Tensor, err: torch.Tensor, mask: torch.Tensor, step: torch.Tensor
) -> None:
    """Add step * the mean error of each position to w [A, P]: pos [A, M, T], err/mask [A, M], step [A]."""
    a = w.shape[0]
    m = mask.to(w.dtype)  # [A, M]
    e = (err * m).unsqueeze(-1).expand_as(pos).reshape(a, -1)  # [A, M*T]
    cnt = m.unsqueeze(-1).expand_as(pos).reshape(a, -1)  # [A, M*T]
    flat = pos.reshape(a, -1)  # [A, M*T]
    num = torch.zeros_like(w).scatter_add_(1, flat, e)  # [A, P]
    den = torch.zeros_like(w).scatter_add_(1, flat, cnt)  # [A, P]
    w += step.view(-1, 1) * num / den.clamp_min(1.0)  # [A, P]


class _TilesBase:
    """What ``TileValue`` and ``TileQ`` share: the coder, the step size alpha / T, checkpointing."""

    w: torch.Tensor

    def __init__(self, coder: TileCoder, alpha: torch.Tensor) -> None:
        self.coder = coder
        self.num_agents = alpha.shape[0]  # A
        self.step = alpha.to(torch.float32) / coder.tilings  # [A] each tiling's step

    def trace_step(self) -> torch.Tensor:
        """Step size of the weights under eligibility traces: alpha / T per agent [A]."""
        return self.step  # [A]

    def trace_features(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Binary features of obs [A, M, D]: active indices [A, M, T] and their weights (ones) [A, M, T]."""
        idx = self.coder.active(obs)  # [A, M, T]
        return idx, torch.ones(idx.shape, dtype=self.w.dtype, device=idx.device)  # [A, M, T], [A, M, T]

    def trace_params(self) -> torch.Tensor:
        """The weights as [A, F, K] (a view: K = 1 for state values), updated in place by traces."""
        return self.w if self.w.dim() == 3 else self.w.unsqueeze(-1)  # [A, F, K]

    def num_parameters(self) -> int:
        """Weights of one agent."""
        return int(self.w[0].numel())

    def state_dict(self) -> dict[str, torch.Tensor]:
        """The learned tensors, for checkpoints."""
        return {"w": self.w.clone()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        """Restore what ``state_dict`` returned (shapes must match)."""
        if state["w"].shape != self.w.shape:
            raise ValueError(f"tile weights shape {tuple(state['w'].shape)} does not match {tuple(self.w.shape)}")
        self.w.copy_(state["w"])


class TileValue(_TilesBase):
    """State values V(s) = sum of the T active weights of w [A, F] (a ``ValueFunction``)."""

    def __init__(self, coder: TileCoder, value_init: torch.Tensor, alpha: torch.Tensor) -> None:
        """Weights start at value_init / T ([A]), so V = value_init everywhere; alpha [A] is the book's alpha."""
        super().__init__(coder, alpha)
        w0 = value_init.to(torch.float32) / coder.tilings  # [A]
        self.w = w0.view(-1, 1).repeat(1, coder.num_features)  # [A, F]

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """V(s) for obs [A, M, D]; returns [A, M]."""
        idx = self.coder.active(obs)  # [A, M, T]
        a, m, t = idx.shape
        return torch.gather(self.w, 1, idx.view(a, m * t)).view(a, m, t).sum(dim=-1)  # [A, M]

    def update(self, obs: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Move V(obs) toward ``target`` [A, M] where ``mask`` [A, M]; returns the TD error before the update [A, M]."""
        idx = self.coder.active(obs)  # [A, M, T]
        a, m, t = idx.shape
        before = torch.gather(self.w, 1, idx.view(a, m * t)).view(a, m, t).sum(dim=-1)  # [A, M]
        err = target - before  # [A, M]
        _normalised_step(self.w, idx, err, mask, self.step)
        return torch.where(mask, err, torch.zeros_like(err))  # [A, M]


class TileQ(_TilesBase):
    """Action values Q(s, .) = sum of the T active rows of w [A, F, K] (an ``ActionValueFunction``)."""

    def __init__(self, coder: TileCoder, num_actions: int, value_init: torch.Tensor, alpha: torch.Tensor) -> None:
        """Weights start at value_init / T ([A]); alpha [A] is the book's alpha; K = ``num_actions``."""
        super().__init__(coder, alpha)
        self.num_actions = num_actions  # K
        w0 = value_init.to(torch.float32) / coder.tilings  # [A]
        self.w = w0.view(-1, 1, 1).repeat(1, coder.num_features, num_actions)  # [A, F, K]

    def _rows(self, idx: torch.Tensor) -> torch.Tensor:
        """Sum of the active rows: idx [A, M, T] -> [A, M, K]."""
        a, m, t = idx.shape
        k = self.num_actions
        g = idx.view(a, m * t, 1).expand(a, m * t, k)  # [A, M*T, K]
        return torch.gather(self.w, 1, g).view(a, m, t, k).sum(dim=2)  # [A, M, K]

    def q_values(self, obs: torch.Tensor) -> torch.Tensor:
        """Q(obs, .) for obs [A, M, D]; returns [A, M, K]."""
        return self._rows(self.coder.active(obs))  # [A, M, K]

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """max_a Q(obs, a) [A, M] (over all K actions)."""
        return self.q_values(obs).amax(dim=-1)  # [A, M]

    def update_q(
        self, obs: torch.Tensor, action: torch.Tensor, target: torch.Tensor, mask: torch.Tensor
    ) -> torch.Tensor:
        """Move Q(obs, action) toward ``target`` [A, M] where ``mask`` [A, M]; returns the TD error before [A, M]."""
        idx = self.coder.active(obs)  # [A, M, T]
        q = self._rows(idx)  # [A, M, K]
        before = torch.gather(q, 2, action.unsqueeze(-1)).squeeze(-1)  # [A, M]
        err = target - before  # [A, M]
        pos = idx * self.num_actions + action.unsqueeze(-1)  # [A, M, T] flat (tile, action) positions
        flat = self.w.view(self.num_agents, -1)  # [A, F*K] (a view: updated in place)
        _normalised_step(flat, pos, err, mask, self.step)
        return torch.where(mask, err, torch.zeros_like(err))  # [A, M]
