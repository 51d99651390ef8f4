"""Codebook initialisation from per-agent seeds (``somtd.rng``): map a's codebook depends only on seeds[a]."""

from __future__ import annotations

import torch

from somtd import rng


def uniform_init(seeds: torch.Tensor, n: int, low: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    """Prototypes uniform in the box [low, high) per input dim, [A, N, D].

    ``seeds`` [A] int64; ``low``/``high`` [D] (shared box) or [A, D] (one box per map). Uses stream
    ``rng.STREAM_SOM_INIT`` with counter 0, so map a's codebook depends only on seeds[a] (and n, D).
    """
    low = torch.as_tensor(low, dtype=torch.float32, device=seeds.device)  # [D] or [A, D]
    high = torch.as_tensor(high, dtype=torch.float32, device=seeds.device)  # [D] or [A, D]
    d = low.shape[-1]
    u = rng.uniform(seeds, rng.STREAM_SOM_INIT, 0, (n, d))  # [A, N, D]
    return low.unsqueeze(-2) + (high - low).unsqueeze(-2) * u  # [A, N, D]


def sample_indices(seeds: torch.Tensor, m: int, n: int, mask: torch.Tensor | None = None) -> torch.Tensor:
    """N sample indices in [0, M) per map, without replacement while n <= (valid) M, [A, N] long.

    A random permutation of the (valid) samples, from ``rng.STREAM_SOM_INIT`` counter 1; if n exceeds the
    number of valid samples the permutation is reused cyclically. ``mask`` [A, M] bool restricts the choice to
    True samples (a map without any valid sample gets index order[0], i.e. an arbitrary sample).
    """
    bits = rng.random_bits(seeds, rng.STREAM_SOM_INIT, 1, (m,))  # [A, M] in [0, 2**32)
    if mask is not None:
        bits = torch.where(mask, bits, torch.full_like(bits, 1 << 33))  # [A, M]; invalid sort last
        count = mask.sum(-1).clamp_min(1)  # [A]
    else:
        count = torch.full((seeds.shape[0],), m, dtype=torch.long, device=seeds.device)  # [A]
    order = torch.sort(bits, dim=-1, stable=True).indices  # [A, M]
    pos = torch.arange(n, device=seeds.device).unsqueeze(0) % count.unsqueeze(-1)  # [A, N]
    return order.gather(1, pos)  # [A, N]


def sample_init(seeds: torch.Tensor, x: torch.Tensor, n: int, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Prototypes copied from the data: n distinct samples of x [A, M, D] per map (see ``sample_indices``)."""
    a, m, d = x.shape
    idx = sample_indices(seeds.to(x.device), m, n, mask)  # [A, N]
    return x.gather(1, idx.unsqueeze(-1).expand(a, n, d))  # [A, N, D]
