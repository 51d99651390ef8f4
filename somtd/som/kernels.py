"""Fused CPU kernels (numba) for the two SOM hot spots: the sequential online rule and small-D winner search.

Why numba: it ships its own LLVM (``pip install numba`` needs no C/C++ compiler on the user's machine, unlike
``torch.compile``'s CPU backend), compiles once per dtype and caches the machine code on disk (``cache=True``),
and gives explicit loops: the map-outermost order that keeps one codebook in cache cannot be written as torch
ops. It is a hard dependency of somtd and these kernels are what every CPU call of ``online_epoch``,
``online_step`` and ``winners`` runs (``winners`` on AVX-512F hosts: ``_winner_wide``), so results never
depend on what happens to be installed. On CUDA the callers keep their torch implementation
(the batched ops are what a GPU is good at).

- ``online_rule``: Kohonen's rule (eq. 1-3) one sample after another, maps outermost (each map's [D, N]
  codebook, 29 KB at 30x30x8, stays in L1/L2 for all its samples), parallel over maps with ``prange``; the
  update only touches the index range of neurons whose step weight is nonzero (the ``_H_TINY`` cut, so far
  neurons cost nothing). The update is ``fma(eta h, x - w, w)`` (torch's vectorised ``lerp``), the winner the
  direct distance sum_k (x_k - w_k)^2 with ties to the lowest index; distances are summed in a different
  order from torch's ``bmm``, so results equal the torch loop to float rounding (~1e-7 relative per step), not
  bit for bit.
- ``winner_search``: best-matching units for D <= ``SMALL_D`` on hosts without AVX-512F (or with a
  ``NUMBA_CPU_NAME`` / ``NUMBA_CPU_FEATURES`` override); on AVX-512F hosts every CPU ``winners`` call runs
  ``_winner_wide.py``'s explicit 512-bit kernel instead, whose indices and values equal these bit for bit
  (``tests/unit/test_winner_wide.py``). These are the generated kernels of ``_winner_kernels.py``
  (see ``_winner_gen.py``): 4 samples in flight (2 at D > 8), each sample's D (padded to 2, 4, 8 or 16)
  coordinates held as scalars, so every prototype coordinate loaded feeds 4 fused multiply-adds; per block of
  64-128 neurons the scores ``||w||^2 - 2 x.w`` go to a cache-resident row and their minimum is reduced in
  the same vectorised loop; the winner is the first index of the first block holding the lowest score (ties to
  the lowest index). The [M, N] score matrix is never written. Scores are the same fma chain as a plain loop
  over k (bit-identical values). NaN inputs are not supported (finite inputs only; the scan is bounded, so a
  NaN cannot read out of range).

Thread count: the online kernel runs on ``torch.get_num_threads()`` threads (capped by numba's pool), so
``--threads`` governs both; each map is computed by one thread, so results do not depend on the count. The
winner search runs on one thread.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import torch
from numba import njit, prange

from somtd.som._winner_kernels import KERNELS

# Largest input dimension served by the fused winner search (the RL case); larger D goes to the matmul path.
SMALL_D = 16

# Neighbourhood codes understood by the online kernel (others use the torch loop).
NB_CODES = {"gaussian": 0, "bubble": 1, "mexican_hat": 2}
# The table mode's code: step rows looked up in a precomputed [A, N, N] table of eta * h.
TABLE = -1


def _threads() -> int:
    """Threads for a parallel kernel: torch's setting, capped by numba's pool."""
    return max(1, min(torch.get_num_threads(), numba.config.NUMBA_NUM_THREADS))


@njit(cache=True, nogil=True, inline="always")
def _argmin_row(v):
    """First index of the minimum of v [N] (float32: one vectorised pass over packed keys)."""
    n = v.shape[0]
    if v.itemsize == 4:
        # Keys (orderable bits << 32 | index): their integer min is the minimum with the lowest index, and an
        # integer min reduction vectorises where a float argmin does not (~8x faster at N = 900).
        bits = v.view(np.int32)  # [N]
        best = np.int64(0x7FFFFFFFFFFFFFFF)
        for j in range(n):
            b = np.int64(bits[j])
            b = b ^ ((b >> 31) & 0x7FFFFFFF)  # IEEE order as signed integers (negatives flipped)
            best = min(best, (b << 32) | j)
        return best & 0xFFFFFFFF
    c = 0
    lowest = v[0]
    for j in range(1, n):
        if v[j] < lowest:
            lowest = v[j]
            c = j
    return c


@njit(cache=True, nogil=True, fastmath={"contract"}, inline="always")
def _lerp_rows(w, xi, rr, j0, k0):
    """w[k, j0 + j] += rr[j] (x_k - w[k, j0 + j]) for coordinates k >= k0: eq. 3 where every |step| < 1/2."""
    for k in range(k0, w.shape[0]):
        xk = xi[k]
        wk = w[k, j0 : j0 + rr.shape[0]]  # [J]
        for j in range(rr.shape[0]):
            wv = wk[j]
            wk[j] = wv + rr[j] * (xk - wv)


@njit(cache=True, nogil=True, fastmath={"contract"}, inline="always")
def _lerp_rows_select(w, xi, rr, j0, half, one):
    """``_lerp_rows`` from coordinate 0 for any steps: eq. 3 as torch's lerp, second branch where |step| >= 1/2."""
    for k in range(w.shape[0]):
        xk = xi[k]
        wk = w[k, j0 : j0 + rr.shape[0]]  # [J]
        for j in range(rr.shape[0]):
            st = rr[j]
            wv = wk[j]
            diff = xk - wv
            wk[j] = wv + st * diff if abs(st) < half else xk + (st - one) * diff


def _online_body(wt, x, keep, grid_d2, lut, gcode, sig, eta, code, tiny, log_tiny, one):  # noqa: PLR0913
    """Kernel body (compiled twice: serial and ``parallel=True``); see ``online_rule`` for the arguments.

    ``one`` is 1 in wt's dtype, so the float32 arithmetic never promotes to float64.
    """
    half = one / (one + one)
    two = one + one
    n_maps, d, n = wt.shape
    m = x.shape[1]
    for a in prange(n_maps):
        dist = np.empty(n, dtype=wt.dtype)  # [N]
        step = np.empty(n, dtype=wt.dtype)  # [N]
        lo = np.full(n, -1, dtype=np.int64)  # [N]  table mode: nonzero range of each winner's row, found lazily
        hi = np.zeros(n, dtype=np.int64)  # [N]
        w = wt[a]  # [D, N]
        lut_small = True  # table mode: every step weight of this map below 1/2 in magnitude
        if code == TABLE:
            for u in range(lut.shape[1]):
                if not abs(lut[a, u]) < half:
                    lut_small = False
        for i in range(m):
            if not keep[a, i]:
                continue
            xi = x[a, i]  # [D]
            # eq. 1, direct form: sum_k (x_k - w_k)^2 (non-negative, so its bits order like the floats)
            xk = xi[0]
            wk = w[0]
            for j in range(n):
                t = xk - wk[j]
                dist[j] = t * t
            for k in range(1, d):
                xk = xi[k]
                wk = w[k]
                for j in range(n):
                    t = xk - wk[j]
                    dist[j] += t * t
            c = _argmin_row(dist)
            # eq. 2: the step weights eta * h of this winner, and the index range where they are nonzero
            if code == TABLE:
                lu = lut[a]  # [U]
                gc = gcode[c]  # [N]
                if lo[c] < 0:
                    j0 = 0
                    while j0 < n and lu[gc[j0]] == 0.0:
                        j0 += 1
                    j1 = n
                    while j1 > j0 and lu[gc[j1 - 1]] == 0.0:
                        j1 -= 1
                    lo[c] = j0
                    hi[c] = j1
                j0 = lo[c]
                j1 = hi[c]
            else:
                s = sig[a, i]
                e = eta[a, i]
                g2 = grid_d2[c]  # [N]
                if code == 0:
                    # exp(log(eta) + d2 * (-1 / (2 sigma^2))), arguments below log(_H_TINY) give exact zeros
                    coef = -half / (s * s)
                    le = math.log(e) if e > 0 else -math.inf
                    for j in range(n):
                        z = le + g2[j] * coef
                        step[j] = math.exp(z) if z > log_tiny else 0.0
                else:
                    s2 = s * s
                    for j in range(n):
                        if code == 1:
                            h = one if g2[j] <= s2 else one - one
                        else:
                            h = (one - g2[j] / s2) * math.exp(-g2[j] / (two * s2))
                        v = h * e
                        step[j] = v if abs(v) >= tiny else 0.0
                j0 = n
                j1 = 0
                for j in range(n):
                    if step[j] != 0.0:
                        j0 = min(j0, j)
                        j1 = j + 1
            if j1 <= j0:
                continue
            # eq. 3: w + eta h (x - w) as torch's vectorised lerp (one fma either way); zero weights are exact
            rr = step[j0:j1]  # [J]
            # When every |step| < 1/2 (table: checked per map; per sample: |h| <= 1 and |eta| < 1/4, so exp's
            # rounding cannot reach 1/2) the lerp takes its first branch everywhere: one fma per coordinate, no
            # select, the same floats.
            if code == TABLE and lut_small:
                # the first coordinate's pass gathers the step weights as it goes (kept for the other passes; ~9%
                # faster than a separate gather loop)
                lu = lut[a]  # [U]
                gc = gcode[c, j0:j1]  # [J]
                xk = xi[0]
                wk = w[0, j0:j1]  # [J]
                for j in range(j1 - j0):
                    st = lu[gc[j]]
                    rr[j] = st
                    wv = wk[j]
                    wk[j] = wv + st * (xk - wv)
                _lerp_rows(w, xi, rr, j0, 1)
            elif code == TABLE:
                lu = lut[a]  # [U]
                gc = gcode[c]  # [N]
                for j in range(j0, j1):
                    step[j] = lu[gc[j]]
                _lerp_rows_select(w, xi, rr, j0, half, one)
            elif abs(eta[a, i]) < half * half:
                _lerp_rows(w, xi, rr, j0, 0)
            else:
                _lerp_rows_select(w, xi, rr, j0, half, one)


_online_serial = njit(cache=True, fastmath={"contract"}, nogil=True)(_online_body)
_online_parallel = njit(cache=True, fastmath={"contract"}, nogil=True, parallel=True)(_online_body)


def online_rule(
    wt: np.ndarray,
    x: np.ndarray,
    keep: np.ndarray,
    grid_d2: np.ndarray,
    *,
    lut: np.ndarray | None = None,
    gcode: np.ndarray | None = None,
    sig: np.ndarray | None = None,
    eta: np.ndarray | None = None,
    code: int = TABLE,
    tiny: float = 1e-30,
) -> None:
    """The online rule in place on transposed codebooks ``wt`` [A, D, N] (C-contiguous, float32 or float64).

    ``x`` [A, M, D] samples in visiting order, ``keep`` [A, M] bool (False skips a sample), ``grid_d2`` [N, N].
    Table mode (``code=TABLE``): the step weight of neuron j for winner c is ``lut[a, gcode[c, j]]``, with
    ``lut`` [A, U] eta * h at the U distinct grid distances (already cut at ``tiny``) and ``gcode`` [N, N] int64
    the index of each grid distance among them, so no [A, N, N] table is built. Otherwise ``sig``/``eta``
    [A, M] per sample and ``code`` a ``NB_CODES`` value. All float arrays share wt's dtype.
    """
    a, _, n = wt.shape
    dt = wt.dtype
    if lut is None or gcode is None:
        lut = np.zeros((1, 1), dtype=dt)  # [1, 1] unused
        gcode = np.zeros((1, 1), dtype=np.int64)  # [1, 1] unused
    if sig is None or eta is None:
        sig = eta = np.zeros((1, 1), dtype=dt)  # [1, 1] unused
    args = (wt, x, keep, grid_d2, lut, gcode, sig, eta, code, tiny, math.log(tiny), dt.type(1.0))
    threads = _threads() if a > 1 else 1
    if threads == 1:
        _online_serial(*args)
        return
    prev = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        _online_parallel(*args)
    finally:
        numba.set_num_threads(prev)


# One kernel per padded dimension DP (2, 4, 8, 16), unrolled over DP and the samples in flight.
_WINNERS = KERNELS


def padded_dim(d: int) -> int:
    """The padded prototype dimension the winner kernel uses for D (2, 4, 8 or 16)."""
    for dp, _ in _WINNERS:
        if d <= dp:
            return dp
    raise ValueError(f"the winner kernel serves D <= {SMALL_D}, got D={d}")


def winner_search(x: np.ndarray, wt: np.ndarray, wsq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Winners of x [A, M, D] among prototypes given as ``wt`` [A, DP, N] and ``wsq`` [A, N] (||w||^2).

    ``wt`` holds the transposed prototypes zero-padded to DP = ``padded_dim(D)`` rows. Returns (index [A, M]
    int64, ||w||^2 - 2 x.w at the winner [A, M]); ties go to the lowest index. One thread (the search is a
    per-step call of the RL loop; its callers batch the maps).
    """
    a, m, _ = x.shape
    idx = np.empty((a, m), dtype=np.int64)  # [A, M]
    val = np.empty((a, m), dtype=wt.dtype)  # [A, M]
    fn = dict(_WINNERS)[wt.shape[1]]
    fn(x, wt, wsq, idx, val, wt.dtype.type(-2.0), wt.dtype.type(np.inf))
    return idx, val
