"""Squared distances between inputs and prototypes (eq. 1) and best-matching units, batched over A maps.

All distances use the matmul form ``||x||^2 - 2 x.w + ||w||^2`` as one batched matmul (the norms are folded
into augmented operands, see ``_augmented``), which is what makes winner search fast on CPU and GPU. The form
loses absolute precision when ``||x||`` and ``||w||`` are large compared with ``||x - w||`` (cancellation), so
results are clamped at 0; for inputs of order 1 in float32 the error is ~1e-6, far below typical winner
margins. (The sequential online rule in ``update.py`` needs ``x - w`` anyway and uses the direct difference
form instead; ``quality.quantization_error`` recomputes the winner's distance directly.)

Winner search works through blocks of maps and samples so each score block stays cache-sized on CPU (and
bounded in memory on GPU); ``chunk=None`` picks the rows per block per device.
"""

from __future__ import annotations

import numpy as np
import torch

from somtd.som import _winner_wide, kernels

# Elements of the [A, chunk, N] score block per chunk: ~1 MiB of float32 keeps it in a CPU core's L2 cache;
# on GPU larger blocks are faster and memory is the only limit.
_CPU_BLOCK = 1 << 18
_GPU_BLOCK = 1 << 26


def sq_norms(w: torch.Tensor) -> torch.Tensor:
    """Squared norms of the prototypes, [A, N, D] -> [A, N]."""
    return (w * w).sum(-1)  # [A, N]


def sq_distances(x: torch.Tensor, w: torch.Tensor, w_sq: torch.Tensor | None = None) -> torch.Tensor:
    """Squared distances d[a, m, n] = ||x[a, m] - w[a, n]||^2 (eq. 1), [A, M, D] x [A, N, D] -> [A, M, N].

    ``w_sq`` [A, N] may pass precomputed ``||w||^2``. One ``bmm``; clamped at 0 against cancellation.
    """
    if w_sq is None:
        w_sq = sq_norms(w)  # [A, N]
    xa = torch.cat((x_operand(x), (x * x).sum(-1, keepdim=True)), dim=-1)  # [A, M, D+2]  [x, 1, ||x||^2]
    wa = torch.cat((-2.0 * w, w_sq.unsqueeze(-1).to(w.dtype), w.new_ones((*w.shape[:-1], 1))), dim=-1)  # [A, N, D+2]
    return torch.bmm(xa, wa.transpose(1, 2)).clamp_(min=0.0)  # [A, M, N]


def _blocks(x: torch.Tensor, n: int, chunk: int | None) -> list[tuple[slice, slice]]:
    """(agent slice, sample slice) blocks covering [A, M] for the winner search.

    CPU: at most ``_CPU_BLOCK`` scores per block (cache-sized), made of whole [rows, N] slabs of up to
    ``_CPU_BLOCK // N`` rows for a group of maps; the rows per map do not depend on A, so every map sees the
    same matmul shapes whatever the batch (a population member equals its solo run bit for bit). GPU: all maps
    at once, rows limited by the ``_GPU_BLOCK`` memory budget. ``chunk`` fixes the rows per block.
    """
    a, m = x.shape[0], x.shape[1]
    if x.device.type == "cuda":
        rows = chunk or max(1, _GPU_BLOCK // max(1, a * n))
        group = a
    else:
        rows = chunk or max(1, _CPU_BLOCK // max(1, n))
        group = max(1, _CPU_BLOCK // max(1, min(rows, max(m, 1)) * n))
    rows = max(1, int(rows))
    return [
        (slice(a0, a0 + group), slice(s0, s0 + rows)) for a0 in range(0, a, group) for s0 in range(0, max(m, 1), rows)
    ]


def x_operand(x: torch.Tensor) -> torch.Tensor:
    """[x, 1], the input side of the winner matmul, [A, M, D] -> [A, M, D+1].

    [x, 1] . [-2 w, ||w||^2] = ||w||^2 - 2 x.w: folding the norm into the matmul avoids ``baddbmm``'s copy of
    a broadcast bias into the [A, M, N] output (a full extra pass), and K = D + 1 >= 2 avoids the K = 1
    outer-product kernel, whose CPU result depends on the batch size (a population member must equal its solo
    run bit for bit).
    """
    return torch.cat((x, x.new_ones((*x.shape[:-1], 1))), dim=-1)  # [A, M, D+1]


def w_operand(w: torch.Tensor, w_sq: torch.Tensor | None = None) -> torch.Tensor:
    """[-2 w, ||w||^2] transposed, the prototype side of the winner matmul, [A, N, D] -> [A, D+1, N]."""
    a, n, d = w.shape
    wa = w.new_empty((a, n, d + 1))  # [A, N, D+1]
    torch.mul(w, -2.0, out=wa[..., :d])  # [A, N, D]
    if w_sq is None:
        torch.linalg.vecdot(w, w, out=wa[..., d])  # [A, N]
    else:
        wa[..., d] = w_sq  # [A, N]
    return wa.transpose(1, 2)  # [A, D+1, N]


def row_argmin(score: torch.Tensor) -> torch.Tensor:
    """Index of the minimum along the last dim (first one on ties), [..., N] -> [...] long.

    On CPU this calls numpy's argmin on a zero-copy view: torch's CPU min / argmin reductions (2.13) are
    5-30x slower than numpy's SIMD argmin on these shapes (e.g. 188 us vs 6 us for [64, 900]), and the winner
    search is the hot spot of every SOM rule. Same semantics (first index of the minimum; NaN counts as the
    minimum). Elsewhere (CUDA) it is ``torch.argmin``.
    """
    if score.device.type == "cpu" and score.dtype in (torch.float32, torch.float64):
        return torch.from_numpy(np.argmin(score.detach().numpy(), axis=-1))  # [...]
    return score.argmin(-1)  # [...]


def argmin_scores(
    xa: torch.Tensor, wa_t: torch.Tensor, chunk: int | None = None, values: bool = True
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Winners from augmented operands: (index [A, M] long, ||w||^2 - 2 x.w at the winner [A, M] or None).

    ``xa`` [A, M, D+1] from ``x_operand`` (a row of zeros is allowed: a dropped sample), ``wa_t`` [A, D+1, N]
    from ``w_operand``. Ties go to the lowest index. ``values=False`` skips gathering the winning scores.
    """
    a, m, _ = xa.shape
    n = wa_t.shape[-1]
    blocks = _blocks(xa, n, chunk)
    if len(blocks) == 1:
        score = torch.bmm(xa, wa_t)  # [A, M, N]  ||w||^2 - 2 x.w
        idx = row_argmin(score)  # [A, M]
        return idx, (score.gather(-1, idx.unsqueeze(-1)).squeeze(-1) if values else None)  # [A, M]
    idx = torch.empty((a, m), dtype=torch.long, device=xa.device)  # [A, M]
    val = torch.empty((a, m), dtype=xa.dtype, device=xa.device) if values else None  # [A, M]
    for ab, sb in blocks:
        score = torch.bmm(xa[ab, sb], wa_t[ab])  # [a, m, N]  ||w||^2 - 2 x.w
        i = row_argmin(score)  # [a, m]
        idx[ab, sb] = i
        if val is not None:
            val[ab, sb] = score.gather(-1, i.unsqueeze(-1)).squeeze(-1)  # [a, m]
    return idx, val


def winners(
    x: torch.Tensor, w: torch.Tensor, w_sq: torch.Tensor | None = None, chunk: int | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Best-matching unit of every input: (index [A, M] long, squared distance [A, M]).

    Ties go to the lowest neuron index. ``||x||^2`` is constant along N, so the search ranks
    ``||w||^2 - 2 x.w`` and adds ``||x||^2`` only to the winning value. On CPU with D <= ``kernels.SMALL_D``
    (float32/float64) this is the fused kernel ``kernels.winner_search``, or on AVX-512 hosts its 512-bit form
    ``_winner_wide`` (same indices and values bit for bit; the score matrix is never written; ``chunk`` does
    not apply); otherwise the blocked matmul search (``argmin_scores``), which CUDA always uses.
    """
    if x.device.type == "cpu" and _kernel_ok(x, w):
        if w_sq is None:
            w_sq = sq_norms(w)  # [A, N]
        if _winner_wide.AVAILABLE:
            idx, val = _winner_wide.winners_torch(x.to(w.dtype), w, w_sq)  # [A, M], [A, M]  same bits, AVX-512
        else:
            a, n, d = w.shape
            wt = w.new_zeros((a, kernels.padded_dim(d), n))  # [A, DP, N]  zero rows beyond D
            wt[:, :d] = w.transpose(1, 2)  # [A, D, N]
            xn = x.to(w.dtype).contiguous()  # [A, M, D]
            i, v = kernels.winner_search(xn.numpy(), wt.numpy(), w_sq.to(w.dtype).contiguous().numpy())  # [A, M] x2
            idx, val = torch.from_numpy(i), torch.from_numpy(v)  # [A, M], [A, M]
    else:
        idx, val = argmin_scores(x_operand(x), w_operand(w, w_sq), chunk)  # [A, M], [A, M]
    return idx, (val + (x * x).sum(-1)).clamp_(min=0.0)  # [A, M], [A, M]


def _kernel_ok(x: torch.Tensor, w: torch.Tensor) -> bool:
    """Whether the fused CPU winner kernel serves this search (small D, float32/float64, no autograd)."""
    return (
        w.device.type == "cpu"
        and w.dtype in (torch.float32, torch.float64)
        and 1 <= w.shape[-1] <= kernels.SMALL_D
        and w.shape[1] >= 1
        and not (x.requires_grad or w.requires_grad)
    )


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
    xa, wa_t = x_operand(x), w_operand(w, w_sq)  # [A, M, D+1], [A, D+1, N]
    idx = torch.empty((a, m, 2), dtype=torch.long, device=x.device)  # [A, M, 2]
    val = torch.empty((a, m, 2), dtype=x.dtype, device=x.device)  # [A, M, 2]
    for ab, sb in _blocks(x, n, chunk):
        score = torch.bmm(xa[ab, sb], wa_t[ab])  # [a, m, N]
        v, i = score.topk(2, dim=-1, largest=False, sorted=True)  # [a, m, 2], [a, m, 2]
        val[ab, sb] = v
        idx[ab, sb] = i
    return idx, (val + (x * x).sum(-1, keepdim=True)).clamp_(min=0.0)  # [A, M, 2], [A, M, 2]
