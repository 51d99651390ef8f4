"""Counter-based random numbers: random bits are a hash of (seed, stream, counter, index), computed in torch.

Why not ``torch.Generator``: a population of A agents must behave, agent for agent, exactly like A solo runs
(``seed + k``), without a Python loop over agents per step. A stateful generator per agent would need that loop;
one shared generator would couple the agents. A counter-based stream gives agent ``a`` the same numbers whatever
else is in the batch, costs a few integer tensor ops, and needs no state to checkpoint beyond the counters.

The hash is MurmurHash3's 32-bit finaliser, chained over the key parts (Boost-style hash_combine). All arithmetic
stays below 2**63 in int64 (multiplies are split into 16-bit halves), so it is exact and identical on CPU and
CUDA. Streams are small integers that name the consumer (exploration, tie-breaking, resets, ...); ``counter`` is
usually the global step, which is the same for every agent of a population.
"""

from __future__ import annotations

import torch

_M32 = 0xFFFFFFFF

# Named streams, so two consumers never share random numbers by accident.
STREAM_EXPLORE = 1
STREAM_EXPLORE_ACTION = 2
STREAM_TIEBREAK = 3
STREAM_RESET = 4
STREAM_NOISE = 5
STREAM_SOM_INIT = 6
STREAM_SOM_ORDER = 7
STREAM_SAMPLE = 8
STREAM_ENV = 9


def _mul32(h: torch.Tensor, c: int) -> torch.Tensor:
    """(h * c) mod 2**32 for h in [0, 2**32), without int64 overflow."""
    lo, hi = c & 0xFFFF, (c >> 16) & 0xFFFF
    return (h * lo + (((h * hi) & 0xFFFF) << 16)) & _M32


def _fmix32(h: torch.Tensor) -> torch.Tensor:
    h = h ^ (h >> 16)
    h = _mul32(h, 0x85EBCA6B)
    h = h ^ (h >> 13)
    h = _mul32(h, 0xC2B2AE35)
    return h ^ (h >> 16)


def _combine(h: torch.Tensor, x: torch.Tensor | int) -> torch.Tensor:
    x = (x & _M32) if isinstance(x, torch.Tensor) else torch.as_tensor(x & _M32, dtype=torch.int64, device=h.device)
    return _fmix32(h ^ ((x + 0x9E3779B9 + ((h << 6) & _M32) + (h >> 2)) & _M32))


def random_bits(
    seeds: torch.Tensor, stream: int, counter: int | torch.Tensor, shape: tuple[int, ...]
) -> torch.Tensor:
    """Uniform 32-bit integers (int64 in [0, 2**32)) of shape ``[A, *shape]``.

    ``seeds`` is [A] int64; ``counter`` an int or a tensor broadcastable to ``[A, *shape]``.
    Element ``[a, i...]`` depends only on (seeds[a], stream, counter, flat index i).
    """
    seeds = seeds.to(torch.int64)  # [A]
    a = seeds.shape[0]
    numel = 1
    for s in shape:
        numel *= s
    h = _fmix32((seeds & _M32) ^ ((seeds >> 32) & _M32))  # [A]
    h = _combine(h, stream)  # [A]
    h = h.view(a, *([1] * len(shape)))  # [A, 1, ...]
    h = _combine(h, counter)  # [A, 1.., ] or [A, *shape]
    idx = torch.arange(numel, dtype=torch.int64, device=seeds.device).view(*shape) if shape else torch.zeros(
        (), dtype=torch.int64, device=seeds.device
    )  # [*shape]
    return _combine(h.expand(a, *shape), idx.unsqueeze(0))  # [A, *shape]


def uniform(seeds: torch.Tensor, stream: int, counter: int | torch.Tensor, shape: tuple[int, ...]) -> torch.Tensor:
    """Uniform float32 in [0, 1) of shape ``[A, *shape]`` (24 random bits, exactly representable)."""
    bits = random_bits(seeds, stream, counter, shape)  # [A, *shape]
    return (bits >> 8).to(torch.float32) * (1.0 / (1 << 24))  # [A, *shape]


def randint(
    seeds: torch.Tensor, stream: int, counter: int | torch.Tensor, shape: tuple[int, ...], high: int | torch.Tensor
) -> torch.Tensor:
    """Integers uniform in [0, high) of shape ``[A, *shape]``; ``high`` may be a broadcastable tensor."""
    u = uniform(seeds, stream, counter, shape)  # [A, *shape]
    if isinstance(high, torch.Tensor):
        return torch.minimum((u * high.to(u.dtype)).floor().long(), (high - 1).long())  # [A, *shape]
    return (u * high).floor().long().clamp_max(high - 1)  # [A, *shape]


def normal(seeds: torch.Tensor, stream: int, counter: int | torch.Tensor, shape: tuple[int, ...]) -> torch.Tensor:
    """Standard normal float32 of shape ``[A, *shape]`` by Box-Muller on two independent uniform streams."""
    u1 = uniform(seeds, stream, counter, (2, *shape))  # [A, 2, *shape]
    r = torch.sqrt(-2.0 * torch.log1p(-u1[:, 0]))  # [A, *shape]
    return r * torch.cos(2.0 * torch.pi * u1[:, 1])  # [A, *shape]


def choose_masked(
    seeds: torch.Tensor, stream: int, counter: int | torch.Tensor, mask: torch.Tensor
) -> torch.Tensor:
    """Pick one True position uniformly along the last dim of ``mask`` [A, ..., K]; returns [A, ...] long.

    Rows without any True position return 0.
    """
    u = uniform(seeds, stream, counter, tuple(mask.shape[1:]))  # [A, ..., K]
    score = torch.where(mask, u, torch.full_like(u, -1.0))  # [A, ..., K]
    return score.argmax(dim=-1)  # [A, ...]
