"""Rectangular neuron grids: coordinates, squared grid distances, 8-neighbour adjacency.

Neuron ``n`` sits at row ``n // cols``, column ``n % cols`` (row-major), so a weight tensor [A, N, D] reshapes
to [A, rows, cols, D] without copying.
"""

from __future__ import annotations

import torch


def grid_coords(rows: int, cols: int, device: torch.device | str | None = None) -> torch.Tensor:
    """(row, col) of every neuron, float32 [N, 2] with N = rows * cols and n = r * cols + c."""
    if rows <= 0 or cols <= 0:
        raise ValueError(f"grid needs rows, cols >= 1, got {rows}x{cols}")
    r = torch.arange(rows, dtype=torch.float32, device=device)  # [R]
    c = torch.arange(cols, dtype=torch.float32, device=device)  # [C]
    rr, cc = torch.meshgrid(r, c, indexing="ij")  # [R, C], [R, C]
    return torch.stack((rr.reshape(-1), cc.reshape(-1)), dim=-1)  # [N, 2]


def grid_sq_dists(coords: torch.Tensor) -> torch.Tensor:
    """Squared Euclidean grid distances |n_c - n_i|^2 between all neurons (eq. 2's numerator), [N, N].

    Computed from coordinate differences (not the matmul form), so integer grids give exact integers.
    """
    diff = coords.unsqueeze(1) - coords.unsqueeze(0)  # [N, N, 2]
    return (diff * diff).sum(-1)  # [N, N]


def grid_adjacent(coords: torch.Tensor) -> torch.Tensor:
    """8-neighbourhood adjacency: True where the Chebyshev grid distance is exactly 1, [N, N] bool."""
    cheb = (coords.unsqueeze(1) - coords.unsqueeze(0)).abs().amax(-1)  # [N, N]
    return cheb == 1  # [N, N]


def grid_adjacent4(coords: torch.Tensor) -> torch.Tensor:
    """4-neighbourhood adjacency: True where the Manhattan grid distance is exactly 1, [N, N] bool."""
    manh = (coords.unsqueeze(1) - coords.unsqueeze(0)).abs().sum(-1)  # [N, N]
    return manh == 1  # [N, N]
