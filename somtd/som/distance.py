"""Squared distances between inputs and prototypes (eq. 1) and best-matching units, batched over A maps.

All distances use the matmul form ``||x||^2 - 2 x.w + ||w||^2`` as one batched matmul (``torch.baddbmm``),
which is what makes winner search fast on CPU and GPU. The form loses absolute precision when ``||x||`` and
``||w||`` are large compared with ``||x - w||`` (cancellation), so results are clamped at 0; for inputs of
order 1 in float32 the error is ~1e-6, far below typical winner margins. (The sequential online rule in
``update.py`` needs ``x - w`` anyway and uses the direct difference form instead.)

Winner search works through M in chunks so each map's [chunk, N] score block stays cache-sized on CPU (and the
[A, chunk, N] block bounded in memory on GPU); ``chunk=None`` picks a size per device.
"""

from __future__ import annotations

import torch

# Elements of the [A, chunk, N] score block per chunk: ~1 MiB of float32 keeps it in a CPU core's L2 cache;
# on GPU larger blocks are faster and memory is the only limit.
_CPU_BLOCK = 1 << 18
_GPU_BLOCK = 1 << 26


def _pad_k1(x: torch.Tensor, w: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """For D = 1, append a zero input dim to both operands (the products are unchanged): a K = 1 matmul is
    an outer product whose CPU kernel gives results that depend on the batch size A, which would break the
    rule that a population member equals its solo run bit for bit."""
    if x.shape[-1] != 1:
        return x, w
    return torch.nn.functional.pad(x, (0, 1)), torch.nn.functional.pad(w, (0, 1))  # [A, M, 2], [A, N, 2]


def sq_norms(w: torch.Tensor) -> torch.Tensor:
    """Squared norms of the prototypes, [A, N, D] -> [A, N]."""
    return (w * w).sum(-1)  # [A, N]


def sq_distances(x: torch.Tensor, w: torch.Tensor, w_sq: torch.Tensor | None = None) -> torch.Tensor:
    """Squared distances d[a, m, n] = ||x[a, m] - w[a, n]||^2 (eq. 1), [A, M, D] x [A, N, D] -> [A, M, N].

    ``w_sq`` [A, N] may pass precomputed ``||w||^2``. One ``baddbmm``; clamped at 0 against cancellation.
    """
    if w_sq is None:
        w_sq = sq_norms(w)  # [A, N]
    x_sq = (x * x).sum(-1, keepdim=True)  # [A, M, 1]
    x, w = _pad_k1(x, w)  # [A, M, D'], [A, N, D']
    d = torch.baddbmm(w_sq.unsqueeze(1), x, w.transpose(1, 2), alpha=-2.0)  # [A, M, N]
    return d.add_(x_sq).clamp_(min=0.0)  # [A, M, N]


def _chunk_rows(x: torch.Tensor, n: int, chunk: int | None) -> int:
    """Rows of M per chunk.

    CPU: a [chunk, N] block per map near the cache budget, independent of A, so every map sees the same matmul
    shapes whatever the batch (a population member equals its solo run bit for bit). GPU: the whole
    [A, chunk, N] block within the memory budget.
    """
    if chunk is not None:
        return max(1, int(chunk))
    if x.device.type == "cuda":
        return max(1, _GPU_BLOCK // max(1, x.shape[0] * n))
    return max(1, _CPU_BLOCK // max(1, n))


def winners(
    x: torch.Tensor, w: torch.Tensor, w_sq: torch.Tensor | None = None, chunk: int | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Best-matching unit of every input: (index [A, M] long, squared distance [A, M]).

    Ties go to the lowest neuron index. ``||x||^2`` is constant along N, so the search ranks
    ``||w||^2 - 2 x.w`` and adds ``||x||^2`` only to the winning value.
    """
    a, m, _ = x.shape
    n = w.shape[1]
    if w_sq is None:
        w_sq = sq_norms(w)  # [A, N]
    w_sq1 = w_sq.unsqueeze(1)  # [A, 1, N]
    x_sq = (x * x).sum(-1)  # [A, M]
    x, w = _pad_k1(x, w)  # [A, M, D'], [A, N, D']
    w_t = w.transpose(1, 2)  # [A, D', N]
    step = _chunk_rows(x, n, chunk)
    if step >= m:
        score = torch.baddbmm(w_sq1, x, w_t, alpha=-2.0)  # [A, M, N]
        val, idx = score.min(dim=-1)  # [A, M], [A, M]
    else:
        idx = torch.empty((a, m), dtype=torch.long, device=x.device)  # [A, M]
        val = torch.empty((a, m), dtype=x.dtype, device=x.device)  # [A, M]
        for s in range(0, m, step):
            score = torch.baddbmm(w_sq1, x[:, s : s + step], w_t, alpha=-2.0)  # [A, m, N]
            torch.min(score, dim=-1, out=(val[:, s : s + step], idx[:, s : s + step]))  # [A, m]
    return idx, (val + x_sq).clamp_(min=0.0)  # [A, M], [A, M]


def two_winners(
    x: torch.Tensor, w: torch.Tensor, w_sq: torch.Tensor | None = None, chunk: int | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Best and second-best matching units: (index [A, M, 2] long, squared distance [A, M, 2]), best first.

    Needs N >= 2. Exact ties between the two are returned in unspecified order (``topk``).
    """
    a, m, _ = x.shape
    n = w.shape[1]
    if n < 2:
        raise ValueError(f"two_winners needs at least 2 neurons, got N={n}")
    if w_sq is None:
        w_sq = sq_norms(w)  # [A, N]
    w_sq1 = w_sq.unsqueeze(1)  # [A, 1, N]
    x_sq = (x * x).sum(-1)  # [A, M]
    x, w = _pad_k1(x, w)  # [A, M, D'], [A, N, D']
    w_t = w.transpose(1, 2)  # [A, D', N]
    step = _chunk_rows(x, n, chunk)
    vals, idxs = [], []
    for s in range(0, max(m, 1), step):
        score = torch.baddbmm(w_sq1, x[:, s : s + step], w_t, alpha=-2.0)  # [A, m, N]
        v, i = score.topk(2, dim=-1, largest=False, sorted=True)  # [A, m, 2], [A, m, 2]
        vals.append(v)
        idxs.append(i)
    val = torch.cat(vals, dim=1) if len(vals) > 1 else vals[0]  # [A, M, 2]
    idx = torch.cat(idxs, dim=1) if len(idxs) > 1 else idxs[0]  # [A, M, 2]
    return idx, (val + x_sq.unsqueeze(-1)).clamp_(min=0.0)  # [A, M, 2], [A, M, 2]
