"""Numba kernels of ``SomValueMap``'s CPU paths, each the floats of the torch ops it replaces.

- Feature reuse: which rows of a batch are known, and plain copies of features (soft weights [.., N] or winners
  [.., 1]) and values between batches, keyed by the observations' bits (the same floats as ``index_select``).
- ``_eq7_kernel``: the winner readout's eq. 7 increment and update of the output weights from the products and
  column sums of the neighbourhood rows, in torch's operation order (``normalised_update``).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _miss_rows_kernel(obs: np.ndarray, known: np.ndarray, miss: np.ndarray) -> int:
    """``miss`` [A, M] = the rows of ``obs`` [A, M, D] (int32 bits) that differ from ``known``'s; returns how many."""
    n = 0
    for a in range(obs.shape[0]):
        for m in range(obs.shape[1]):
            differ = False
            for d in range(obs.shape[2]):
                differ |= obs[a, m, d] != known[a, m, d]
            miss[a, m] = differ
            n += differ
    return n


@njit(cache=True, nogil=True)
def _take_rows_kernel(obs, chosen, src_feat, src_v, act, k, out_feat, out_v, miss):  # noqa: ANN001, ANN202
    """Take the chosen successors' rows of a look-ahead's features and values where the observation matches.

    Row (a, m) of ``out_feat`` [A, M, N] / ``out_v`` [A, M] is row m*K + act[a, m] of ``src_feat`` [A, M*K, N] /
    ``src_v`` [A, M*K] where ``obs`` [A, M, D] equals ``chosen`` bit for bit (int32 views), else ``miss``; returns
    the number of misses (their rows are left unset). Plain copies: the same floats as ``index_select``.
    """
    n = _miss_rows_kernel(obs, chosen, miss)
    for a in range(obs.shape[0]):
        for m in range(obs.shape[1]):
            if miss[a, m]:
                continue
            r = m * k + act[a, m]
            for i in range(out_feat.shape[2]):
                out_feat[a, m, i] = src_feat[a, r, i]
            out_v[a, m] = src_v[a, r]
    return n


@njit(cache=True, nogil=True)
def _pad_rows_kernel(miss: np.ndarray, rows: np.ndarray) -> None:
    """``rows`` [A, P] (zeros in): each agent's missing rows (``miss`` [A, M]) in order, padded with row 0."""
    for a in range(miss.shape[0]):
        j = 0
        for m in range(miss.shape[1]):
            if miss[a, m]:
                rows[a, j] = m
                j += 1


@njit(cache=True, nogil=True)
def _put_rows_kernel(sub: np.ndarray, rows: np.ndarray, miss: np.ndarray, feat: np.ndarray) -> None:
    """``feat[a, rows[a, j]] = sub[a, j]`` for each agent's missing rows (``miss`` [A, M]), ``_pad_rows_kernel``'s."""
    for a in range(miss.shape[0]):
        j = 0
        for m in range(miss.shape[1]):
            if miss[a, m]:
                for i in range(feat.shape[2]):
                    feat[a, m, i] = sub[a, j, i]
                j += 1


@njit(cache=True, nogil=True)
def _eq7_kernel(v: np.ndarray, num: np.ndarray, den: np.ndarray, touched: np.ndarray, eta2: np.ndarray) -> None:
    """Eq. 7 in place: v [A, N] += eta2 * (num - den v) / max(den, 1), ``normalised_update``'s float32 ops.

    ``num`` [A, N, 1] is bmm(h^T, y), ``den`` [A, N] the column sums of h where ``touched`` (+0 elsewhere, as the
    dense sum of zero columns); each step is one torch op's rounding (den * v, num - that, eta2 * that, / the
    clamp at 1, which keeps NaN), then v's own += (no contraction: numba without fastmath).
    """
    zero = np.float32(0.0)
    one = np.float32(1.0)
    for a in range(v.shape[0]):
        e2 = eta2[a]
        for j in range(v.shape[1]):
            d = den[a, j] if touched[a, j] else zero
            cl = d if d >= one else one
            if d != d:
                cl = d
            cur = v[a, j]
            v[a, j] = cur + (e2 * (num[a, j, 0] - d * cur)) / cl
