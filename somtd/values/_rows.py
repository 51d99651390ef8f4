"""Row kernels of ``SomValueMap``'s feature reuse (numba): which rows of a batch are known, and their copies.

Plain copies of features (soft weights [.., N] or winners [.., 1]) and values between batches, keyed by the
observations' bits: the same floats as ``index_select`` / ``gather``.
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
