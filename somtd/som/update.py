"""SOM training rules, batched over A independent maps: Kohonen's online rule (eq. 3) and the batch map.

Online rule, one sample x at a time (paper, eqs. 1-3)::

    c = argmin_i ||x - w_i||^2          (winner, eq. 1)
    h_i = h(|n_c - n_i|^2; sigma)       (neighbourhood, eq. 2)
    w_i += eta * h_i * (x - w_i)        (update, eq. 3)

Batch map (Kohonen): with the winners c(m) of all samples under the current weights,
``w_i = sum_m h_{c(m) i} x_m / sum_m h_{c(m) i}``; neurons with no positive total weight keep their weights.

Per-map / per-sample hyperparameters: ``sigma`` and ``eta`` are floats, [A] tensors (one value per map) or, in
the epoch functions, [A, M] tensors (one value per sample). ``mask`` marks valid samples; a masked sample
changes nothing (masked inputs must still be finite). All functions return new weights and leave their inputs
untouched.

Implementation notes (speed): the online loop is inherently sequential over samples. On CPU it runs in the fused
numba kernel ``somtd.som.kernels.online_rule`` (one pass per sample, maps outermost so each codebook stays in
cache, only the neurons with a nonzero step touched, parallel over maps); it equals the torch loop up to the
rounding order of the distance sums. The torch loop (``_online_loop_torch``, used on CUDA) makes each step a
handful of preallocated, in-place torch ops on [A, N] / [A, D, N] buffers (6-7 kernel calls per sample, batched
over A). Both use the direct form sum_k (x_k - w_ik)^2 (eq. 1 exactly) because ``x - w`` is needed for the
update anyway. When sigma and eta are constant over an epoch and the epoch is long, the per-map rows
``eta * h(grid_d2)`` are tabulated once ([A, N, N]) and each step only looks a row up; the result equals the
per-step computation up to float rounding of h (~1 ulp). The batch map sums inputs per winner (``index_add_``)
and then smooths those sums with the [N, N] neighbourhood table, O(M D + N^2 D) instead of O(M N D); with
per-sample sigma it falls back to the direct [A, M, N] weights, in chunks. On CUDA the per-winner sums use a
one-hot matmul, which is deterministic (``index_add_`` there uses float atomics).
"""

from __future__ import annotations

import math

import torch

from somtd import rng
from somtd.som import kernels
from somtd.som.distance import argmin_scores, row_argmin, w_operand, x_operand
from somtd.som.neighbourhood import get_neighbourhood
from somtd.som.schedules import decay

PerMap = float | torch.Tensor

# Online epochs at least this long (in samples) tabulate eta * h once per epoch (table cost ~ N^2 per map).
_TABLE_MIN_M = 128
# ... as long as the [A, N, N] table stays below this many elements (64 MiB of float32).
_TABLE_MAX_ELEMS = 1 << 24
# Online loops run maps in groups with [g, D, N] buffers of at most this many elements (512 KiB of float32):
# a step is a few passes over these buffers, ~1.3x faster for 64 maps of 30x30x8 when they stay in cache.
_GROUP_ELEMS = 1 << 17
# Elements of an [A, chunk, N] block in the batch map's per-sample-sigma and one-hot paths.
_BLOCK = 1 << 22
# Elements of a [g, N, N] neighbourhood table block in the batch map (4 MiB: built and used while in cache).
_H_BLOCK = 1 << 20
# Step weights eta * h below this are set to exactly 0. Far-away neurons otherwise get subnormal float32
# weights (exp(-d2 / (2 sigma^2)) < 1.2e-38), and subnormal arithmetic is ~50x slower on x86 CPUs; a weight
# < 1e-30 cannot move any float32 prototype of magnitude > 1e-23, so results are unchanged in practice.
_H_TINY = 1e-30
_LOG_H_TINY = math.log(_H_TINY)


def _per_sample(v: PerMap, a: int, m: int, ref: torch.Tensor) -> torch.Tensor:
    """A float, [] , [A] or [A, M] value as an [A, M] tensor on ref's device and dtype."""
    t = torch.as_tensor(v, dtype=ref.dtype, device=ref.device)  # [], [A] or [A, M]
    if t.dim() == 1:
        t = t.unsqueeze(-1)  # [A, 1]
    if t.dim() > 2:
        raise ValueError(f"per-map value must be a float, [A] or [A, M]; got shape {tuple(t.shape)}")
    return t.expand(a, m)  # [A, M]


def _is_per_map(v: PerMap) -> bool:
    """True for a float, [] or [A] value (constant over the samples of an epoch)."""
    return not isinstance(v, torch.Tensor) or v.dim() <= 1


def _per_map(v: PerMap, a: int, ref: torch.Tensor) -> torch.Tensor:
    """A float, [] or [A] value as an [A, 1, 1] tensor on ref's device and dtype."""
    return torch.as_tensor(v, dtype=ref.dtype, device=ref.device).expand(a).reshape(a, 1, 1)  # [A, 1, 1]


def _flush_tiny(h: torch.Tensor) -> torch.Tensor:
    """H with entries of magnitude below _H_TINY set to 0 (keeps the loops free of subnormals)."""
    return h.masked_fill(h.abs() < _H_TINY, 0.0)  # [*]


def _h_table(neighbourhood: str, grid_d2: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    """Weights of every neuron for every winner, per map: [N, N] d2, [g, 1, 1] sigma -> [g, N, N].

    Gaussian: exp(d2 * (-1 / (2 sigma^2))) with arguments below log(_H_TINY) sent to -inf, so exp never
    produces (slow) subnormals and no separate flush pass is needed; other functions are flushed afterwards.
    """
    if neighbourhood == "gaussian":
        z = grid_d2.unsqueeze(0) * (-0.5 / (sigma * sigma))  # [g, N, N]
        return torch.nn.functional.threshold_(z, _LOG_H_TINY, -math.inf).exp_()  # [g, N, N]
    return _flush_tiny(get_neighbourhood(neighbourhood)(grid_d2.unsqueeze(0), sigma))  # [g, N, N]


def _online_group(n: int, d: int) -> int:
    """Maps per group in the online loop.

    [g, D, N] buffers of at most _GROUP_ELEMS elements and a [g, N, N] table of at most _TABLE_MAX_ELEMS (at
    least one map).
    """
    return max(1, min(_GROUP_ELEMS // max(1, d * n), _TABLE_MAX_ELEMS // max(1, n * n)))


def _rows(v: PerMap, sl: slice) -> PerMap:
    """The maps ``sl`` of a per-map value (float and [] pass through; [A] and [A, M] are sliced)."""
    return v[sl] if isinstance(v, torch.Tensor) and v.dim() >= 1 and v.shape[0] > 1 else v


def _online_loop_torch(
    w: torch.Tensor,
    x: torch.Tensor,
    grid_d2: torch.Tensor,
    sigma: PerMap,
    eta: PerMap,
    neighbourhood: str,
    mask: torch.Tensor | None,
    allow_table: bool,
) -> torch.Tensor:
    """The sequential rule in torch ops (the CUDA path, and the reference the CPU kernel is tested against).

    x [A, M, D], starting from w [A, N, D]; returns new weights [A, N, D]. Works on a transposed copy
    [A, D, N]: with N innermost, ``x - w`` and the update broadcast along contiguous rows and the squared
    distance is a tiny matmul (ones [A, 1, D] @ (x - w)^2), ~1-2 us each. The update is ``lerp_`` (reads and
    writes w once, no x - w buffer), so a step makes 7 passes over [A, D, N] memory, which is what bounds large
    populations.
    """
    fn = get_neighbourhood(neighbourhood)
    a, m, d = x.shape
    n = w.shape[1]
    if m == 0:
        return w.clone()  # [A, N, D]
    group = _online_group(n, d)
    if a > group:
        # Independent maps, so groups run one after another: their buffers stay cache-sized, and every map
        # takes the same code path (table or not) whatever A is, so a population member equals its solo run.
        parts = []
        for a0 in range(0, a, group):
            sl = slice(a0, a0 + group)
            parts.append(
                _online_loop_torch(
                    w[sl],
                    x[sl],
                    grid_d2,
                    _rows(sigma, sl),
                    _rows(eta, sl),
                    neighbourhood,
                    None if mask is None else mask[sl],
                    allow_table,
                )  # fmt: skip
            )  # [g, N, D]
        return torch.cat(parts)  # [A, N, D]
    wt = w.transpose(1, 2).contiguous()  # [A, D, N]  working copy
    x = x.to(device=w.device, dtype=w.dtype)  # [A, M, D]
    grid_d2 = grid_d2.to(device=w.device, dtype=w.dtype)  # [N, N]
    sq = torch.empty_like(wt)  # [A, D, N]  (x - w)^2
    ones = wt.new_ones((a, 1, d))  # [A, 1, D]
    dist = wt.new_empty((a, 1, n))  # [A, 1, N]  squared distances, eq. 1
    dist2 = dist.view(a, n)  # [A, N]
    step = wt.new_empty((a, 1, n))  # [A, 1, N]  eta * h, one row per map
    step2 = step.view(a, n)  # [A, N]
    row = wt.new_empty((a, n))  # [A, N]  |n_c - n_i|^2
    xs = x.unsqueeze(-1).unbind(1)  # M x [A, D, 1]
    if dist2.device.type == "cpu" and dist2.dtype in (torch.float32, torch.float64):
        # numpy's argmin on a zero-copy view of the distance buffer (see distance.row_argmin): 0.7 us vs 5 us.
        dist_np = dist2.numpy()  # [A, N], shares memory with dist

        def argmin(_: torch.Tensor) -> torch.Tensor:
            return torch.from_numpy(dist_np.argmin(-1))  # [A]

    else:
        argmin = row_argmin

    # Group sizes keep a * n * n <= _TABLE_MAX_ELEMS whenever one map fits, so this depends on n, m only.
    use_table = _use_table(sigma, eta, m, n, allow_table)
    if use_table:
        # Row c of map a holds eta_a * h(|n_c - n_i|^2; sigma_a), so a step only looks one row up.
        table = _h_table(neighbourhood, grid_d2, _per_map(sigma, a, w))  # [A, N, N]
        table = _flush_tiny(table.mul_(_per_map(eta, a, w)))  # [A, N, N]
        table = table.reshape(a * n, n)  # [A*N, N]
        offs = torch.arange(a, device=w.device) * n  # [A]
        mk = None
        if mask is not None:
            mk = mask.to(device=w.device, dtype=w.dtype).t().unsqueeze(-1).unbind(0)  # M x [A, 1]
        for i in range(m):
            torch.sub(xs[i], wt, out=sq).square_()  # [A, D, N]  (x - w)^2
            torch.bmm(ones, sq, out=dist)  # [A, 1, N]
            c = argmin(dist2)  # [A]  winner (lowest index on ties)
            if a > 1:
                c = c + offs  # [A]  row in the stacked table
            torch.index_select(table, 0, c, out=step2)  # [A, N]
            if mk is not None:
                step2.mul_(mk[i])  # [A, N]
            wt.lerp_(xs[i], step)  # [A, D, N]  eq. 3: w + eta h (x - w)
        return wt.transpose(1, 2).contiguous()  # [A, N, D]

    sig = _per_sample(sigma, a, m, w)  # [A, M]
    et = _per_sample(eta, a, m, w)  # [A, M]
    if mask is not None:
        et = et * mask.to(device=w.device, dtype=w.dtype)  # [A, M]
    if neighbourhood == "gaussian":
        # eta * exp(-d2 / (2 sigma^2)) = exp(log(eta) + d2 * coef): two fused ops per step (needs eta >= 0).
        coef = (-0.5 / (sig * sig)).t().unsqueeze(-1).unbind(0)  # M x [A, 1]
        log_eta = torch.log(et).t().unsqueeze(-1).unbind(0)  # M x [A, 1]
        for i in range(m):
            torch.sub(xs[i], wt, out=sq).square_()  # [A, D, N]  (x - w)^2
            torch.bmm(ones, sq, out=dist)  # [A, 1, N]
            c = argmin(dist2)  # [A]
            torch.index_select(grid_d2, 0, c, out=row)  # [A, N]
            torch.addcmul(log_eta[i], row, coef[i], out=step2)  # [A, N]  log(eta * h)
            torch.nn.functional.threshold_(step2, _LOG_H_TINY, -math.inf).exp_()  # [A, N]  eta * h, eq. 2
            wt.lerp_(xs[i], step)  # [A, D, N]  eq. 3: w + eta h (x - w)
        return wt.transpose(1, 2).contiguous()  # [A, N, D]
    sigs = sig.t().unsqueeze(-1).unbind(0)  # M x [A, 1]
    etas = et.t().unsqueeze(-1).unbind(0)  # M x [A, 1]
    for i in range(m):
        torch.sub(xs[i], wt, out=sq).square_()  # [A, D, N]  (x - w)^2
        torch.bmm(ones, sq, out=dist)  # [A, 1, N]
        c = argmin(dist2)  # [A]
        torch.index_select(grid_d2, 0, c, out=row)  # [A, N]
        torch.mul(fn(row, sigs[i]), etas[i], out=step2)  # [A, N]  eta * h
        step2.masked_fill_(step2.abs() < _H_TINY, 0.0)  # [A, N]
        wt.lerp_(xs[i], step)  # [A, D, N]  eq. 3: w + eta h (x - w)
    return wt.transpose(1, 2).contiguous()  # [A, N, D]


def _use_table(sigma: PerMap, eta: PerMap, m: int, n: int, allow_table: bool) -> bool:
    """Whether an epoch tabulates eta * h once (constant sigma and eta, long enough, table small enough)."""
    return allow_table and _is_per_map(sigma) and _is_per_map(eta) and m >= _TABLE_MIN_M and n * n <= _TABLE_MAX_ELEMS


_GRID_CODES: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = []


def _grid_codes(gd: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The distinct values of a grid-distance matrix and each entry's index among them: ([N, N] long, [U]).

    Integer-valued distances (every rectangular grid) index themselves (U = max + 1, values 0..max); any other
    grid goes through ``torch.unique``, whose result is cached for the last few grids (compared by value).
    """
    if gd.numel() and bool((gd >= 0).all()) and float(gd.max()) < 1 << 20 and torch.equal(gd, gd.round()):
        return gd.to(torch.int64), torch.arange(int(gd.max()) + 1, dtype=gd.dtype)  # [N, N], [U]
    for ref, code, uvals in _GRID_CODES:
        if ref.shape == gd.shape and ref.dtype == gd.dtype and torch.equal(ref, gd):
            return code, uvals
    uvals, code = torch.unique(gd, return_inverse=True)  # [U], [N, N]
    _GRID_CODES.insert(0, (gd.clone(), code, uvals))
    del _GRID_CODES[4:]
    return code, uvals


def _online_loop(
    w: torch.Tensor,
    x: torch.Tensor,
    grid_d2: torch.Tensor,
    sigma: PerMap,
    eta: PerMap,
    neighbourhood: str,
    mask: torch.Tensor | None,
    allow_table: bool,
) -> torch.Tensor:
    """The sequential rule over x [A, M, D] from w [A, N, D]: the fused CPU kernel, else the torch loop.

    CPU (float32/float64): ``kernels.online_rule``, maps outermost. Its step weights are the torch loop's table
    evaluated at the distinct grid distances (or, per sample, the same neighbourhood), so the two differ only
    by the order in which the distance sums are rounded. CUDA, other dtypes and neighbourhoods
    the kernel does not know in the per-sample mode: ``_online_loop_torch``.
    """
    a, m, d = x.shape
    n = w.shape[1]
    table_mode = _use_table(sigma, eta, m, n, allow_table)
    if (
        w.device.type != "cpu"
        or w.dtype not in (torch.float32, torch.float64)
        or (not table_mode and neighbourhood not in kernels.NB_CODES)
    ):
        return _online_loop_torch(w, x, grid_d2, sigma, eta, neighbourhood, mask, allow_table)
    get_neighbourhood(neighbourhood)
    if m == 0:
        return w.clone()  # [A, N, D]
    wt = w.transpose(1, 2).contiguous()  # [A, D, N]  working copy, updated in place by the kernel
    xn = x.to(dtype=w.dtype).contiguous()  # [A, M, D]
    keep = (
        torch.ones((a, m), dtype=torch.bool) if mask is None else mask.to(torch.bool).expand(a, m).contiguous()
    )  # [A, M]
    gd = grid_d2.to(dtype=w.dtype).contiguous()  # [N, N]
    if table_mode:
        # The torch loop's table, evaluated only at the U distinct grid distances (the same floats through the
        # same ops, so the same step weights): [A, U] instead of [A, N, N].
        gcode, uvals = _grid_codes(gd)  # [N, N], [U]
        lut = _h_table(neighbourhood, uvals.view(1, -1), _per_map(sigma, a, w))  # [A, 1, U]
        lut = _flush_tiny(lut.mul_(_per_map(eta, a, w))).reshape(a, -1)  # [A, U]
        kernels.online_rule(
            wt.numpy(), xn.numpy(), keep.numpy(), gd.numpy(), lut=lut.contiguous().numpy(), gcode=gcode.numpy()
        )
        return wt.transpose(1, 2).contiguous()  # [A, N, D]
    sig = _per_sample(sigma, a, m, w).contiguous()  # [A, M]
    et = _per_sample(eta, a, m, w).contiguous()  # [A, M]
    kernels.online_rule(
        wt.numpy(),
        xn.numpy(),
        keep.numpy(),
        gd.numpy(),
        sig=sig.numpy(),
        eta=et.numpy(),
        code=kernels.NB_CODES[neighbourhood],
        tiny=_H_TINY,
    )
    return wt.transpose(1, 2).contiguous()  # [A, N, D]


def online_step(
    w: torch.Tensor,
    x: torch.Tensor,
    grid_d2: torch.Tensor,
    sigma: PerMap,
    eta: PerMap,
    neighbourhood: str = "gaussian",
    mask: torch.Tensor | None = None,
) -> torch.Tensor:
    """One sample per map through eq. 3: w [A, N, D], x [A, D] -> new w [A, N, D].

    ``sigma``/``eta`` float or [A]; ``mask`` [A] bool: False maps are returned unchanged. Equals one iteration
    of ``online_epoch`` bit for bit (same code path).
    """
    mask2 = None if mask is None else mask.unsqueeze(-1)  # [A, 1]
    new = _online_loop(w, x.unsqueeze(1), grid_d2, sigma, eta, neighbourhood, mask2, allow_table=False)  # [A, N, D]
    if mask is None:
        return new
    return torch.where(mask.view(-1, 1, 1), new, w)  # [A, N, D]


def online_epoch(
    w: torch.Tensor,
    x: torch.Tensor,
    grid_d2: torch.Tensor,
    sigma: PerMap,
    eta: PerMap,
    neighbourhood: str = "gaussian",
    mask: torch.Tensor | None = None,
) -> torch.Tensor:
    """The paper's sequential rule over x [A, M, D] in the given order (sample 0 first), batched over A maps.

    ``sigma``/``eta``: float, [A] or [A, M] (per-sample values, e.g. from a per-sample schedule);
    ``mask`` [A, M] bool skips samples. Returns new w [A, N, D].
    """
    return _online_loop(w, x, grid_d2, sigma, eta, neighbourhood, mask, allow_table=True)


def _winner_sums(xa: torch.Tensor, win: torch.Tensor, n: int, onehot: bool | None = None) -> torch.Tensor:
    """Per-neuron sums of the rows of xa [A, M, K] over the samples each neuron wins, [A, N, K].

    ``onehot`` picks the one-hot matmul (deterministic on CUDA) over ``index_add_``; None: on CUDA only.
    """
    a, m, k = xa.shape
    if onehot is None:
        onehot = xa.device.type == "cuda"
    if onehot:
        s = xa.new_zeros((a, n, k))  # [A, N, K]
        step = max(1, _BLOCK // max(1, a * n))
        for s0 in range(0, m, step):
            oh = torch.nn.functional.one_hot(win[:, s0 : s0 + step], n).to(xa.dtype)  # [A, m, N]
            s.baddbmm_(oh.transpose(1, 2), xa[:, s0 : s0 + step])  # [A, N, K]
        return s  # [A, N, K]
    flat = (
        win.reshape(-1) if a == 1 else (win + torch.arange(a, device=xa.device).unsqueeze(-1) * n).reshape(-1)
    )  # [A*M]
    s = xa.new_zeros((a * n, k)).index_add_(0, flat, xa.reshape(a * m, k))  # [A*N, K]
    return s.view(a, n, k)  # [A, N, K]


def _batch_inputs(x: torch.Tensor, w: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """[q x, q] with sample weights q (1, or the mask), [A, M, D] -> [A, M, D+1].

    The one operand of the batch map: a valid row is [x, 1], the winner-search operand (``x_operand``); a
    dropped row is all zeros, so whichever neuron it "wins" gains nothing. Summed per winner, its last column
    gives the denominator with the same matmul as the numerator (which therefore never degenerates into a
    matrix-vector product, whose result can depend on the batch size A).
    """
    x = x.to(device=w.device, dtype=w.dtype)  # [A, M, D]
    if mask is None:
        return x_operand(x)  # [A, M, D+1]
    q = mask.to(device=w.device, dtype=w.dtype).unsqueeze(-1)  # [A, M, 1]
    return torch.cat((x * q, q), dim=-1)  # [A, M, D+1]


def _batch_map(
    w: torch.Tensor, xa: torch.Tensor, grid_d2: torch.Tensor, sigma: PerMap, neighbourhood: str
) -> torch.Tensor:
    """One batch-map epoch on prepared inputs xa [A, M, D+1] (``_batch_inputs``) and grid_d2 on w's device."""
    a, m, k = xa.shape
    n, d = w.shape[1], k - 1
    win, _ = argmin_scores(xa, w_operand(w), values=False)  # [A, M]
    if _is_per_map(sigma):
        # A float sigma goes through the same [A, 1, 1] tensor as a per-map one (bit-identical results).
        sig = _per_map(sigma, a, w)  # [A, 1, 1]
        s = _winner_sums(xa, win, n)  # [A, N, D+1]
        nd = torch.empty_like(s)  # [A, N, D+1]
        group = max(1, _H_BLOCK // (n * n))  # maps per [g, N, N] table, kept cache-sized
        for a0 in range(0, a, group):
            h = _h_table(neighbourhood, grid_d2, sig[a0 : a0 + group])  # [g, N, N]  h[g, c, i]
            torch.bmm(h.transpose(1, 2), s[a0 : a0 + group], out=nd[a0 : a0 + group])  # [g, N, D+1]
    else:
        fn = get_neighbourhood(neighbourhood)
        sig = _per_sample(sigma, a, m, w)  # [A, M]
        nd = w.new_zeros((a, n, k))  # [A, N, D+1]
        step = max(1, _BLOCK // max(1, a * n))
        for s0 in range(0, m, step):
            hh = fn(grid_d2[win[:, s0 : s0 + step]], sig[:, s0 : s0 + step].unsqueeze(-1))  # [A, m, N]
            hh = _flush_tiny(hh)  # [A, m, N]
            nd.baddbmm_(hh.transpose(1, 2), xa[:, s0 : s0 + step])  # [A, N, D+1]
    num, den = nd[..., :d], nd[..., d:]  # [A, N, D], [A, N, 1]
    # Neurons without positive total weight keep their weights (their 0/0 quotients are discarded).
    return torch.where(den > 0, num / den, w)  # [A, N, D]


def batch_map_epoch(
    w: torch.Tensor,
    x: torch.Tensor,
    grid_d2: torch.Tensor,
    sigma: PerMap,
    neighbourhood: str = "gaussian",
    mask: torch.Tensor | None = None,
) -> torch.Tensor:
    """One epoch of Kohonen's batch map: w [A, N, D], x [A, M, D] -> new w [A, N, D].

    ``sigma``: float, [A] or [A, M] (per-sample width); ``mask`` [A, M] bool drops samples. Neurons whose
    total neighbourhood weight is not positive keep their weights. The result does not depend on the order of
    the samples (up to float rounding of the sums).
    """
    get_neighbourhood(neighbourhood)
    grid_d2 = grid_d2.to(device=w.device, dtype=w.dtype)  # [N, N]
    return _batch_map(w, _batch_inputs(x, w, mask), grid_d2, sigma, neighbourhood)  # [A, N, D]


def _unsqueeze_per_map(v: PerMap) -> PerMap:
    """[A] -> [A, 1] so a per-agent value broadcasts against per-sample steps [1, M]."""
    return v.unsqueeze(-1) if isinstance(v, torch.Tensor) and v.dim() == 1 else v


def epoch_order(seeds: torch.Tensor, epoch: int, m: int) -> torch.Tensor:
    """Random visiting order of M samples for one epoch, per map: a permutation [A, M] long.

    Stream ``rng.STREAM_SOM_ORDER`` with counter = epoch, so map a's order depends only on (seeds[a], epoch).
    """
    bits = rng.random_bits(seeds, rng.STREAM_SOM_ORDER, epoch, (m,))  # [A, M]
    return torch.sort(bits, dim=-1, stable=True).indices  # [A, M]


def train_offline(
    w: torch.Tensor,
    x: torch.Tensor,
    grid_d2: torch.Tensor,
    *,
    epochs: int,
    sigma_start: PerMap,
    sigma_end: PerMap,
    eta_start: PerMap | None = None,
    eta_end: PerMap | None = None,
    schedule: str = "linear",
    mode: str = "online",
    per: str = "epoch",
    neighbourhood: str = "gaussian",
    seeds: torch.Tensor | None = None,
    mask: torch.Tensor | None = None,
) -> torch.Tensor:
    """Offline SOM training on a fixed data set x [A, M, D] for ``epochs`` passes; returns new w [A, N, D].

    - ``mode="online"``: the sequential rule (eq. 3), one sample after another; ``"batch"``: Kohonen's batch
      map (one update per epoch; ignores eta).
    - ``per="epoch"``: sigma/eta follow ``schedule`` over epochs, t = epoch, T = epochs - 1 (so the last epoch
      uses the end values; a single epoch uses the start values). ``per="sample"``: over all samples,
      t = epoch * M + m, T = epochs * M - 1.
    - sigma/eta start/end: floats or [A] tensors (per-map hyperparameters).
    - ``seeds`` [A] int64: online mode shuffles the order every epoch (``epoch_order``, stream
      STREAM_SOM_ORDER, counter = epoch); None keeps the given order. The batch map does not depend on the
      order, so batch mode never shuffles. ``mask`` [A, M] bool drops samples.
    """
    if mode not in ("online", "batch"):
        raise ValueError(f"unknown mode {mode!r}; valid: ['batch', 'online']")
    if per not in ("epoch", "sample"):
        raise ValueError(f"unknown per {per!r}; valid: ['epoch', 'sample']")
    get_neighbourhood(neighbourhood)
    decay(schedule, 1.0, 1.0, 0, 1)  # validates the schedule name before any work
    if mode == "online" and (eta_start is None or eta_end is None):
        raise ValueError("online mode needs eta_start and eta_end")
    a, m, d = x.shape
    w = w.clone()  # [A, N, D]
    # Hyperparameters as tensors of w's dtype, so a float and the same value in an [A] tensor give identical
    # schedules (solo run == population member, bit for bit).
    sigma_start, sigma_end = (torch.as_tensor(v, dtype=w.dtype, device=w.device) for v in (sigma_start, sigma_end))
    if eta_start is not None and eta_end is not None:
        eta_start, eta_end = (torch.as_tensor(v, dtype=w.dtype, device=w.device) for v in (eta_start, eta_end))
    grid_d2 = grid_d2.to(device=w.device, dtype=w.dtype)  # [N, N]
    if per == "epoch":
        # All epochs' values at once: t = epoch, T = epochs - 1.
        t_e = torch.arange(epochs, device=w.device).unsqueeze(0)  # [1, E]
        s0, s1 = _unsqueeze_per_map(sigma_start), _unsqueeze_per_map(sigma_end)  # [A, 1] or []
        sig_e = decay(schedule, s0, s1, t_e, epochs - 1)  # [A or 1, E]
        eta_e = None
        if mode == "online":
            e0, e1 = _unsqueeze_per_map(eta_start), _unsqueeze_per_map(eta_end)  # [A, 1] or []
            eta_e = decay(schedule, e0, e1, t_e, epochs - 1)  # [A or 1, E]
    steps = torch.arange(m, device=w.device, dtype=torch.float64).unsqueeze(0)  # [1, M]
    xa = _batch_inputs(x, w, mask) if mode == "batch" else None  # [A, M, D+1]; order-free, never shuffled
    for e in range(epochs):
        if per == "epoch":
            sig = sig_e[:, e]  # [A] or [1]
            eta = None if eta_e is None else eta_e[:, e]  # [A] or [1]
        else:
            t = steps + e * m  # [1, M]
            T = epochs * m - 1
            s0, s1 = _unsqueeze_per_map(sigma_start), _unsqueeze_per_map(sigma_end)  # [A, 1] or []
            sig = decay(schedule, s0, s1, t, T).to(w.dtype).expand(a, m)  # [A, M]
            eta = None
            if mode == "online":
                e0, e1 = _unsqueeze_per_map(eta_start), _unsqueeze_per_map(eta_end)  # [A, 1] or []
                eta = decay(schedule, e0, e1, t, T).to(w.dtype).expand(a, m)  # [A, M]
        if mode == "batch":
            w = _batch_map(w, xa, grid_d2, sig, neighbourhood)  # [A, N, D]
            continue
        if seeds is not None:
            order = epoch_order(seeds.to(x.device), e, m)  # [A, M]
            xe = x.gather(1, order.unsqueeze(-1).expand(a, m, d))  # [A, M, D]
            me = None if mask is None else mask.gather(1, order)  # [A, M]
        else:
            xe, me = x, mask  # [A, M, D], [A, M]
        w = online_epoch(w, xe, grid_d2, sig, eta, neighbourhood, me)  # [A, N, D]
    return w
