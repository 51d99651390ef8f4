"""Map quality, batched over A maps: quantization error, topographic error, U-matrix, neighbour spacing.

Conventions follow MiniSom: QE is the mean Euclidean (not squared) distance of each sample to its
best-matching unit; TE is the fraction of samples whose best and second-best units are not 8-neighbours on the
grid (MiniSom's rectangular-grid rule "grid distance > 1.42"). Winners are found with the matmul form; the QE
distance itself is then recomputed directly from x - w[winner], so it has no cancellation error.
"""

from __future__ import annotations

import torch

from somtd.som.distance import two_winners, winners
from somtd.som.grid import grid_adjacent, grid_adjacent4


def _masked_mean(v: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """Mean over the last dim of v [A, M], counting only mask [A, M] True entries (0 where none)."""
    if mask is None:
        return v.mean(-1)  # [A]
    wt = mask.to(v.dtype)  # [A, M]
    return (v * wt).sum(-1) / wt.sum(-1).clamp_min(1.0)  # [A]


def quantization_error(x: torch.Tensor, w: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Mean distance ||x_m - w_bmu(m)|| over the samples, x [A, M, D], w [A, N, D] -> [A]."""
    a, m, d = x.shape
    idx, _ = winners(x, w)  # [A, M]
    best = w.gather(1, idx.unsqueeze(-1).expand(a, m, d))  # [A, M, D]
    dist = torch.linalg.vector_norm(x - best, dim=-1)  # [A, M]
    return _masked_mean(dist, mask)  # [A]


def topographic_error(
    x: torch.Tensor, w: torch.Tensor, coords: torch.Tensor, mask: torch.Tensor | None = None
) -> torch.Tensor:
    """Fraction of samples whose two best-matching units are not 8-neighbours, x [A, M, D] -> [A]."""
    idx, _ = two_winners(x, w)  # [A, M, 2]
    adj = grid_adjacent(coords.to(x.device))  # [N, N]
    err = (~adj[idx[..., 0], idx[..., 1]]).to(x.dtype)  # [A, M]
    return _masked_mean(err, mask)  # [A]


# The 8 neighbour offsets (dr, dc) of a grid cell.
_OFFSETS8 = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


def u_matrix(w: torch.Tensor, rows: int, cols: int) -> torch.Tensor:
    """Mean input-space distance of each neuron to its (up to 8) grid neighbours, [A, N, D] -> [A, R, C]."""
    a, n, d = w.shape
    g = w.reshape(a, rows, cols, d)  # [A, R, C, D]
    total = w.new_zeros((a, rows, cols))  # [A, R, C]
    count = w.new_zeros((1, rows, cols))  # [1, R, C]
    for dr, dc in _OFFSETS8:
        r0, r1 = max(0, -dr), rows - max(0, dr)  # rows whose neighbour (r + dr) exists
        c0, c1 = max(0, -dc), cols - max(0, dc)
        if r1 <= r0 or c1 <= c0:
            continue
        here = g[:, r0:r1, c0:c1]  # [A, r, c, D]
        there = g[:, r0 + dr : r1 + dr, c0 + dc : c1 + dc]  # [A, r, c, D]
        total[:, r0:r1, c0:c1] += torch.linalg.vector_norm(here - there, dim=-1)  # [A, r, c]
        count[:, r0:r1, c0:c1] += 1.0  # [1, r, c]
    return total / count.clamp_min(1.0)  # [A, R, C]


def neighbour_pairs(coords: torch.Tensor) -> torch.Tensor:
    """Unordered 4-neighbour pairs (i < j) of the grid, [P, 2] long (synchronises on CUDA: compute once)."""
    adj = torch.triu(grid_adjacent4(coords), diagonal=1)  # [N, N]
    return adj.nonzero()  # [P, 2]


def mean_neighbour_spacing(w: torch.Tensor, coords: torch.Tensor, pairs: torch.Tensor | None = None) -> torch.Tensor:
    """Mean input-space distance between 4-neighbour prototypes, w [A, N, D] -> [A].

    Each unordered pair counts once. ``pairs`` [P, 2] (from ``neighbour_pairs``) may be passed to skip the
    pair search, which synchronises on CUDA; a grid without pairs gives 0.
    """
    if pairs is None:
        pairs = neighbour_pairs(coords.to(w.device))  # [P, 2]
    if pairs.shape[0] == 0:
        return w.new_zeros((w.shape[0],))  # [A]
    pairs = pairs.to(w.device)  # [P, 2]
    diff = w[:, pairs[:, 0]] - w[:, pairs[:, 1]]  # [A, P, D]
    return torch.linalg.vector_norm(diff, dim=-1).mean(-1)  # [A]
