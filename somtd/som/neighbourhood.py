"""Neighbourhood functions h(|n_c - n_i|^2; sigma) on the grid (eq. 2) and their registry.

Each function takes squared grid distances ``grid_d2`` (any shape) and a width ``sigma`` broadcastable to it,
and returns weights of the same shape; the winner (d2 = 0) always gets 1.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

Sigma = float | torch.Tensor


def gaussian(grid_d2: torch.Tensor, sigma: Sigma) -> torch.Tensor:
    """exp(-d2 / (2 sigma^2)), eq. 2."""
    return torch.exp(-grid_d2 / (2.0 * sigma * sigma))  # [*]


def bubble(grid_d2: torch.Tensor, sigma: Sigma) -> torch.Tensor:
    """1 where the grid distance is <= sigma (d2 <= sigma^2), else 0."""
    return (grid_d2 <= sigma * sigma).to(grid_d2.dtype)  # [*]


def mexican_hat(grid_d2: torch.Tensor, sigma: Sigma) -> torch.Tensor:
    """Ricker wavelet ("sombrero"): (1 - d2 / sigma^2) * exp(-d2 / (2 sigma^2)); negative beyond sigma."""
    s2 = sigma * sigma
    return (1.0 - grid_d2 / s2) * torch.exp(-grid_d2 / (2.0 * s2))  # [*]


NEIGHBOURHOODS: dict[str, Callable[[torch.Tensor, Sigma], torch.Tensor]] = {
    "gaussian": gaussian,
    "bubble": bubble,
    "mexican_hat": mexican_hat,
}


def get_neighbourhood(name: str) -> Callable[[torch.Tensor, Sigma], torch.Tensor]:
    """The registered neighbourhood function ``name``; ValueError listing the valid names otherwise."""
    try:
        return NEIGHBOURHOODS[name]
    except KeyError:
        raise ValueError(f"unknown neighbourhood {name!r}; valid: {sorted(NEIGHBOURHOODS)}") from None


def expand_per_map(v: Sigma, ref: torch.Tensor) -> Sigma:
    """Lift a per-map value (float, [A] or [A, M]) so it broadcasts against ``ref`` [A, M, ...] from the left.

    A float stays a float; a tensor of shape [A] or [A, M] gets trailing singleton dims up to ``ref.dim()``.
    """
    if not isinstance(v, torch.Tensor):
        return float(v)
    if v.dim() == 0:
        return v.to(ref.device)  # []
    if v.dim() > ref.dim() or tuple(v.shape) != tuple(ref.shape[: v.dim()]):
        raise ValueError(f"per-map value of shape {tuple(v.shape)} does not lead shape {tuple(ref.shape)}")
    return v.to(ref.device).reshape(*v.shape, *([1] * (ref.dim() - v.dim())))  # [A, (M,) 1, ...]


def neighbourhood(name: str, grid_d2: torch.Tensor, winners: torch.Tensor, sigma: Sigma) -> torch.Tensor:
    """Weights of every neuron for every winner: h[a, m, i] = fn(|n_winner[a, m] - n_i|^2, sigma).

    ``grid_d2`` [N, N], ``winners`` [A, M] long, ``sigma`` a float, [A] (one width per map) or [A, M] (one per
    sample). Returns [A, M, N].
    """
    fn = get_neighbourhood(name)
    d2 = grid_d2[winners]  # [A, M, N]
    return fn(d2, expand_per_map(sigma, d2))  # [A, M, N]
