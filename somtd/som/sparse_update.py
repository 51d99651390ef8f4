"""Sparse neighbourhood-weighted update: the per-step prototype refinement over only the neurons it moves.

``somtd.values.base.normalised_update`` with kernel rows h[a, m] = table[row(a, m)] * mask[a, m] (the winner's
neighbourhood row, cut to exact zeros below ``_H_TINY``) computes densely over [A, M, N]: num = bmm(h^T, x) (MKL's
sgemm: per neuron a sequential fma chain over the samples, at the sizes the probe accepts), den = h.sum(1)
(torch's cascade sum: ``multi_row_sum`` over the columns of whole 4-vector groups, ``row_sum``'s four
interleaved lanes over the rest) and step * (num - den * w) / max(den, 1). Zero weights change none of these
sums (adding +-0 to a running sum that starts at +0 leaves it as it is), so the kernels here visit only the
nonzero table entries of each sample's row and replay the same additions in the same order: the same floats.
A neuron no sample reaches still gets the dense update's + 0 (which turns a -0.0 coordinate into +0.0). With
sigma 0.1 on a 30x30 grid a sample moves 5 of 900 neurons.

Because the order of the dense sums belongs to torch and MKL (and to the CPU's vector width), ``sparse_refine``
checks the kernel against the dense update bit for bit on a random half-sparse probe once per process and size
and falls back to the dense update where they differ (e.g. M > 256 samples, where MKL blocks the sgemm's inner
dimension, and grids whose column count leaves two or more vectors after the 4-vector groups).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np
import torch
from numba import njit


@njit(cache=True, nogil=True, inline="always")
def _ceil_log2(x):
    """Smallest r with 2^r >= x (c10's CeilLog2 for x >= 1)."""
    r = 0
    while (1 << r) < x:
        r += 1
    return r


@njit(cache=True, nogil=True, inline="always")
def _fold(acc, flag, lst, cnt, ln, lvl):
    """acc[ln, lvl, j] += acc[ln, lvl - 1, j]; acc[ln, lvl - 1, j] = 0 for the columns listed at level lvl - 1.

    ``flag``/``lst``/``cnt`` [lane, level, ...]: whether a column is listed, the list and its length (folding a
    zero level is a no-op, so only the listed columns are visited).
    """
    for t in range(cnt[ln, lvl - 1]):
        j = lst[ln, lvl - 1, t]
        acc[ln, lvl, j] += acc[ln, lvl - 1, j]
        acc[ln, lvl - 1, j] = 0.0
        flag[ln, lvl - 1, j] = False
        if not flag[ln, lvl, j]:
            flag[ln, lvl, j] = True
            lst[ln, lvl, cnt[ln, lvl]] = j
            cnt[ln, lvl] += 1
    cnt[ln, lvl - 1] = 0


@njit(cache=True, nogil=True, inline="always")
def _chunk_end(acc, flag, lst, cnt, ln, b, lp):
    """The folds torch's ``multi_row_sum`` makes after its first b rows (b a multiple of 2^lp in the full chunks)."""
    _fold(acc, flag, lst, cnt, ln, 1)
    for lvl in range(2, 4):
        if (b & ((1 << (lvl * lp)) - 1)) != 0:
            break
        _fold(acc, flag, lst, cnt, ln, lvl)


@njit(cache=True, nogil=True, fastmath={"contract"})
def _sparse_sums(ptr, idx, val, rows, keep, x, n, full_cols, num, den, touched):  # noqa: PLR0913, PLR0912, C901
    """Per map a: num[a, j] (sequential fma over samples) and den[a, j] (torch's column sum) of the kernel rows.

    ``ptr``/``idx``/``val``: CSR of the table rows; ``rows`` [A, M] each sample's row, ``keep`` [A, M];
    x [A, M, C]; outputs num [A, N, C], den [A, N], touched [A, N] bool (a nonzero weight from a kept sample).
    One pass over the samples in order. Columns j < full_cols are summed as torch's ``multi_row_sum`` over M rows
    (lane 4 here: four levels, level L - 1 folds into L after every 2^(L lp) rows of the full chunks); the others
    as its ``row_sum``: the column read as [M // 4, 4], one such cascade per lane 0-3 over M // 4 rows, the last
    M % 4 rows added to lane 0's result, then the lanes summed in order.
    """
    n_maps, m, ch = x.shape
    q = m >> 2
    lp = max(4, _ceil_log2(m) >> 2)
    full = (m >> lp) << lp
    lpq = max(4, _ceil_log2(max(q, 1)) >> 2)
    fullq = (q >> lpq) << lpq
    acc = np.zeros((5, 4, n), dtype=val.dtype)  # [lane, level, N]
    flag = np.zeros((5, 4, n), dtype=np.bool_)  # [lane, level, N]
    lst = np.empty((5, 4, n), dtype=np.int64)  # [lane, level, N]
    cnt = np.zeros((5, 4), dtype=np.int64)  # [lane, level]
    for a in range(n_maps):
        acc[:] = 0.0
        flag[:] = False
        cnt[:] = 0
        for j in range(n):
            touched[a, j] = False
        for i in range(m):
            if keep[a, i]:
                r = rows[a, i]
                ln = 4 if i >= 4 * q else i & 3  # a tail column's lane (4: one of the last m % 4 rows, added later)
                for e in range(ptr[r], ptr[r + 1]):
                    j = idx[e]
                    h = val[e]
                    if not touched[a, j]:
                        touched[a, j] = True
                        for k in range(ch):
                            num[a, j, k] = 0.0
                    for k in range(ch):
                        num[a, j, k] = num[a, j, k] + h * x[a, i, k]  # one fma per channel in sample order (sgemm)
                    lj = 4 if j < full_cols else ln
                    if lj == 4 and j >= full_cols:
                        continue
                    acc[lj, 0, j] += h
                    if not flag[lj, 0, j]:
                        flag[lj, 0, j] = True
                        lst[lj, 0, cnt[lj, 0]] = j
                        cnt[lj, 0] += 1
            b = i + 1
            if b <= full and (b & ((1 << lp) - 1)) == 0:
                _chunk_end(acc, flag, lst, cnt, 4, b, lp)
            if i < 4 * q:
                bq = (i >> 2) + 1
                if bq <= fullq and (bq & ((1 << lpq) - 1)) == 0:
                    _chunk_end(acc, flag, lst, cnt, i & 3, bq, lpq)
        for j in range(n):
            if not touched[a, j]:
                continue
            if j < full_cols:
                s = acc[4, 0, j]
                for lvl in range(1, 4):
                    s += acc[4, lvl, j]
                den[a, j] = s
            else:
                for ln in range(4):
                    s = acc[ln, 0, j]
                    for lvl in range(1, 4):
                        s += acc[ln, lvl, j]
                    acc[ln, 0, j] = s  # the lane's result
        for i in range(4 * q, m):
            if keep[a, i]:
                r = rows[a, i]
                for e in range(ptr[r], ptr[r + 1]):
                    j = idx[e]
                    if j >= full_cols:
                        acc[0, 0, j] += val[e]
        for j in range(full_cols, n):
            if touched[a, j]:
                s = acc[0, 0, j]
                for ln in range(1, 4):
                    s += acc[ln, 0, j]
                den[a, j] = s


@njit(cache=True, nogil=True)
def _sparse_apply(w, num, den, touched, step, one):
    """w[a, j] += step[a] * (num - den * w) / max(den, 1) where touched, + 0 elsewhere (torch's ops, unfused)."""
    n_maps, n, ch = w.shape
    for a in range(n_maps):
        st = step[a]
        for j in range(n):
            if touched[a, j]:
                dn = den[a, j]
                cl = dn if dn >= one else one
                if dn != dn:
                    cl = dn
                for k in range(ch):
                    cur = w[a, j, k]
                    w[a, j, k] = cur + st * (num[a, j, k] - dn * cur) / cl
            else:
                for k in range(ch):
                    w[a, j, k] = w[a, j, k] + 0.0 * one


def table_csr(table: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CSR (row pointers [R+1], column indices [nnz], values [nnz]) of the nonzero entries of table [R, N]."""
    nz = table != 0  # [R, N]
    ptr = np.zeros(table.shape[0] + 1, dtype=np.int64)  # [R+1]
    np.cumsum(nz.sum(axis=1), out=ptr[1:])
    rr, cc = np.nonzero(nz)  # [nnz], [nnz] in row-major order
    return ptr, cc.astype(np.int64), table[rr, cc]


def sparse_normalised_update(  # noqa: PLR0913
    w: np.ndarray,
    x: np.ndarray,
    csr: tuple[np.ndarray, np.ndarray, np.ndarray],
    rows: np.ndarray,
    keep: np.ndarray,
    step: np.ndarray,
    full_cols: int,
) -> None:
    """``w += normalised_update(h, x, w, step)`` in place, touching only the nonzero table entries.

    Kernel rows h[a, m] = table[rows[a, m]] (0 where not ``keep``): w [A, N, C], x [A, M, C], rows [A, M] int64,
    keep [A, M] bool, step [A], all float arrays of one dtype; ``full_cols`` the columns torch's column sum
    reduces in its multi-row cascade (see ``sparse_refine``).
    """
    ptr, idx, val = csr
    _sparse_update(ptr, idx, val, rows, keep, x, w, step, full_cols, w.dtype.type(1.0))


@njit(cache=True, nogil=True)
def _sparse_update(ptr, idx, val, rows, keep, x, w, step, full_cols, one):  # noqa: ANN001, PLR0913
    """``_sparse_sums`` then ``_sparse_apply`` in one call (their scratch arrays allocated here)."""
    a, n, ch = w.shape
    num = np.empty((a, n, ch), dtype=w.dtype)  # [A, N, C]
    den = np.empty((a, n), dtype=w.dtype)  # [A, N]
    touched = np.empty((a, n), dtype=np.bool_)  # [A, N]
    _sparse_sums(ptr, idx, val, rows, keep, x, n, full_cols, num, den, touched)
    _sparse_apply(w, num, den, touched, step, one)


Dense = Callable[[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]

# Tables whose nonzero share is at most this go through the sparse kernel.
_SPARSE_MAX_DENSITY = 0.25
# (table, its version, CSR) of the last few tables seen, compared by identity.
_SPARSE_CSR: list[tuple[torch.Tensor, int, tuple]] = []
# (A, M, N, C, threads) -> whether the sparse kernel reproduced the dense update bit for bit on a random probe.
_SPARSE_PROBE: dict[tuple[int, int, int, int, int], bool] = {}


@functools.cache
def _full_cols(n: int) -> int:
    """Columns of an [*, M, N] float32 column sum that torch reduces in its 4-vector multi-row cascade."""
    group = 4 * (16 if torch.backends.cpu.get_cpu_capability() == "AVX512" else 8)
    return (n // group) * group


def _table_csr(table: torch.Tensor) -> tuple:
    """CSR of the nonzero entries of ``table`` [U, R, N] as [U*R, N] rows (cached while the table is unchanged)."""
    for ref, ver, csr in _SPARSE_CSR:
        if ref is table and ver == table._version:
            return csr
    csr = table_csr(table.reshape(-1, table.shape[-1]).numpy())
    _SPARSE_CSR.insert(0, (table, table._version, csr))
    del _SPARSE_CSR[4:]
    return csr


def _sparse_probe(a: int, m: int, n: int, ch: int, dense: Dense) -> bool:
    """Whether the sparse kernel equals ``dense`` bit for bit at these sizes on this machine.

    Random half-sparse weights exercise every fold, lane and fma chain of the dense sums; cached per size and
    thread count.
    """
    key = (min(a, 3), m, n, ch, torch.get_num_threads())
    if key not in _SPARSE_PROBE:
        g = torch.Generator().manual_seed(17)
        a2 = key[0]
        table = torch.rand(m, n, generator=g) * (torch.rand(m, n, generator=g) < 0.5)  # [M, N]  one row per sample
        x = torch.randn(a2, m, ch, generator=g) * 3  # [A', M, C]
        w = torch.randn(a2, n, ch, generator=g)  # [A', N, C]
        step = torch.rand(a2, generator=g)  # [A']
        keep = torch.rand(a2, m, generator=g) < 0.9  # [A', M]
        h = table.expand(a2, m, n) * keep.to(torch.float32).unsqueeze(-1)  # [A', M, N]
        want = w + dense(h, x, w, step)  # [A', N, C]
        got = w.clone()  # [A', N, C]
        rows = torch.arange(m).expand(a2, m).contiguous()  # [A', M]
        sparse_normalised_update(
            got.numpy(), x.numpy(), table_csr(table.numpy()), rows.numpy(), keep.numpy(), step.numpy(),
            _full_cols(n),
        )  # fmt: skip
        _SPARSE_PROBE[key] = torch.equal(got.view(torch.int32), want.view(torch.int32))
    return _SPARSE_PROBE[key]


def sparse_refine(  # noqa: PLR0913
    w: torch.Tensor,
    x: torch.Tensor,
    table: torch.Tensor,
    table_idx: torch.Tensor,
    c: torch.Tensor,
    mask: torch.Tensor,
    step: torch.Tensor,
    dense: Dense,
    max_density: float = _SPARSE_MAX_DENSITY,
) -> bool:
    """``w += dense(h, x, w, step)`` in place, visiting only the nonzero entries of each sample's kernel row.

    h[a, m] = table[table_idx[a], c[a, m]] * mask[a, m]: the winner and its neighbours above the ``_H_TINY`` cut.

    w [A, N, C], x [A, M, C], table [U, N, N], table_idx [A], winners c [A, M], mask [A, M] bool, step [A];
    ``dense`` is ``somtd.values.base.normalised_update``. The same floats as the dense update: the kernel replays
    its sums in their order (``sparse_normalised_update``), which a probe at these sizes checks bit for
    bit once per process; prototype coordinates must be finite. Returns False, leaving w alone, where the sparse
    path does not apply (not CPU float32, a table with more than ``max_density`` nonzero entries, where the dense
    update is faster, or the probe failed): the caller runs the dense update.
    """
    a, n, ch = w.shape
    m = x.shape[1]
    f32 = torch.float32
    if w.dtype != f32 or x.dtype != f32 or table.dtype != f32 or step.dtype != f32 or m == 0:
        return False
    if w.device.type != "cpu" or x.device.type != "cpu" or not w.is_contiguous():
        return False
    csr = _table_csr(table)
    if csr[1].shape[0] > max_density * table.numel() or not _sparse_probe(a, m, n, ch, dense):
        return False
    rows = c if table.shape[0] == 1 else c + table_idx.view(-1, 1) * n  # [A, M]
    if rows.dtype != torch.int64 or not rows.is_contiguous():
        rows = rows.to(torch.int64).contiguous()  # [A, M]
    keep = mask if mask.dtype == torch.bool else mask.to(torch.bool)  # [A, M]
    sparse_normalised_update(
        w.numpy(),
        x.contiguous().numpy(),
        csr,
        rows.numpy(),
        keep.contiguous().numpy(),
        step.contiguous().numpy(),
        _full_cols(n),
    )
    return True
