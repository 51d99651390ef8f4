"""Counter-based random numbers: random bits are a hash of (seed, stream, counter, index), computed in torch.

Why not ``torch.Generator``: a population of A agents must behave, agent for agent, exactly like A solo runs
(``seed + k``), without a Python loop over agents per step. A stateful generator per agent would need that loop;
one shared generator would couple the agents. A counter-based stream gives agent ``a`` the same numbers whatever
else is in the batch, costs a few integer tensor ops, and needs no state to checkpoint beyond the counters.

The hash is SplitMix64 (the seeding generator of Java's SplittableRandom and xoshiro) in wrapping int64
arithmetic, checked bit for bit against a pure-Python reference in the tests, so it is identical on CPU and
CUDA. Streams are small integers that name the consumer (exploration, tie-breaking, resets, ...); ``counter`` is
usually the global step, which is the same for every agent of a population.
"""

from __future__ import annotations

import numpy as np
import torch
from numba import njit, uint64

_M64 = (1 << 64) - 1
_GOLDEN = 0x9E3779B97F4A7C15
_C1 = 0xBF58476D1CE4E5B9
_C2 = 0x94D049BB133111EB

# Named streams, so two consumers never share random numbers by accident. The ids are part of the recorded
# behaviour (they key every draw): never renumber one; a new consumer takes a new id.
STREAM_EXPLORE = 1
"""Epsilon-greedy draws: tie-breaking, the exploration coin and the random action (``learners.td0``)."""
STREAM_EXPLORE_ACTION = 2
"""The random policy's uniform valid action (``learners.td0.RandomPolicy``)."""
STREAM_RESET = 4
"""Khepera start poses."""
STREAM_NOISE = 5
"""Khepera sensor noise."""
STREAM_SOM_INIT = 6
"""Initial SOM prototypes (``som.init``)."""
STREAM_SOM_ORDER = 7
"""Sample order of the online SOM rule (``som.update``)."""
STREAM_SAMPLE = 8
"""Khepera representative states."""
STREAM_PLANNING = 101
"""Which remembered look-aheads a Dyna backup replays (``learners.planning``)."""
STREAM_EVAL_TIES = 102
"""Greedy evaluation's tie-break among equally good actions with ``logging.eval_ties: random``
(``learners.td0.epsilon_greedy``; counter: the evaluation step)."""

STREAMS: dict[str, int] = {
    "explore": STREAM_EXPLORE,
    "explore_action": STREAM_EXPLORE_ACTION,
    "reset": STREAM_RESET,
    "noise": STREAM_NOISE,
    "som_init": STREAM_SOM_INIT,
    "som_order": STREAM_SOM_ORDER,
    "sample": STREAM_SAMPLE,
    "planning": STREAM_PLANNING,
    "eval_ties": STREAM_EVAL_TIES,
}
"""The stream registry: consumer name -> stream id (ids are distinct)."""
assert len(set(STREAMS.values())) == len(STREAMS), "two consumers share a random stream"


def _signed(x: int) -> int:
    """A 64-bit pattern as the int64 value torch stores."""
    x &= _M64
    return x - (1 << 64) if x >= 1 << 63 else x


def splitmix64(x: int) -> int:
    """SplitMix64 (Steele, Lea, Flood 2014) on Python ints: the reference the tensor version must equal."""
    x = (x + _GOLDEN) & _M64
    x = ((x ^ (x >> 30)) * _C1) & _M64
    x = ((x ^ (x >> 27)) * _C2) & _M64
    return x ^ (x >> 31)


def _mix64(z: torch.Tensor) -> torch.Tensor:
    """SplitMix64's finaliser on int64 tensors: multiplies wrap mod 2**64, right shifts are made logical."""
    z = z ^ ((z >> 30) & ((1 << 34) - 1))
    z = z * _signed(_C1)
    z = z ^ ((z >> 27) & ((1 << 37) - 1))
    z = z * _signed(_C2)
    return z ^ ((z >> 31) & ((1 << 33) - 1))


def random_bits(seeds: torch.Tensor, stream: int, counter: int | torch.Tensor, shape: tuple[int, ...]) -> torch.Tensor:
    """Uniform 32-bit integers (int64 in [0, 2**32)) of shape ``[A, *shape]``.

    ``seeds`` is [A] int64; ``counter`` an int or an int tensor broadcastable to ``[A, *shape]``.
    Element ``[a, i...]`` depends only on (seeds[a], stream, counter, flat index i): it is the top half of
    SplitMix64 at position i of the sequence whose state is mix(seed * golden + mix(mix(stream) ^ counter)).
    An int counter is mixed in Python, so a call costs about a dozen tensor ops whatever A is.
    """
    seeds = seeds.to(torch.int64)  # [A]
    a = seeds.shape[0]
    lead = seeds.view(a, *([1] * len(shape)))  # [A, 1, ...]
    if isinstance(counter, torch.Tensor):
        key = _mix64((counter.to(torch.int64) ^ _signed(splitmix64(stream))) + _signed(_GOLDEN))  # [A, ...]
        h = _mix64(lead * _signed(_GOLDEN) + key)  # [A, ...]
    else:
        key = _signed(splitmix64(splitmix64(stream) ^ (counter & _M64)))
        h = _mix64(lead * _signed(_GOLDEN) + key)  # [A, 1, ...]
    numel = 1
    for d in shape:
        numel *= d
    idx = torch.arange(1, numel + 1, dtype=torch.int64, device=seeds.device).view(shape)  # [*shape]
    z = _mix64(h + idx * _signed(_GOLDEN))  # [A, *shape]
    return (z >> 32) & 0xFFFFFFFF  # [A, *shape]


def draw_key(stream: int, counter: int) -> int:
    """The key an int-counter draw mixes into each agent's state: ``random_bits``' ``key`` as a uint64 pattern."""
    return splitmix64(splitmix64(stream) ^ (counter & _M64))


@njit(cache=True, nogil=True, inline="always")
def mix64_u64(z):
    """``_mix64`` in numba on uint64 (wrapping multiplies, logical shifts): the same bits (integer ops are exact)."""
    z = z ^ (z >> uint64(30))
    z = z * uint64(_C1)
    z = z ^ (z >> uint64(27))
    z = z * uint64(_C2)
    return z ^ (z >> uint64(31))


@njit(cache=True, nogil=True, inline="always")
def agent_state_u64(seed, key):
    """An agent's draw state ``h`` (``random_bits``) from its int64 ``seed`` and a ``draw_key`` (uint64)."""
    return mix64_u64(uint64(seed) * uint64(_GOLDEN) + key)


@njit(cache=True, nogil=True, inline="always")
def uniform_u64(h, i):
    """Element of flat index ``i`` (from 0) of a ``uniform`` draw with agent state ``h``: the same float32."""
    z = mix64_u64(h + uint64(i + 1) * uint64(_GOLDEN))
    return np.float32(np.int64((z >> uint64(32)) >> uint64(8))) * np.float32(1.0 / (1 << 24))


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


def choose_masked(seeds: torch.Tensor, stream: int, counter: int | torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Pick one True position uniformly along the last dim of ``mask`` [A, ..., K]; returns [A, ...] long.

    Rows without any True position return 0.
    """
    u = uniform(seeds, stream, counter, tuple(mask.shape[1:]))  # [A, ..., K]
    score = torch.where(mask, u, torch.full_like(u, -1.0))  # [A, ..., K]
    return score.argmax(dim=-1)  # [A, ...]
