"""Winner search in explicit 512-bit vectors (AVX-512), samples across the vector lanes.

Why: LLVM's default for Skylake-AVX512 is 256-bit vectors (``prefer-vector-width`` 256), so the
auto-vectorised kernels of ``_winner_kernels.py`` run ymm code while MKL's sgemm runs zmm. Here the inner
loop is written as LLVM vector IR (``<16 x float>`` / ``<8 x double>``) by numba intrinsics, and only the
functions that contain it carry the LLVM attributes ``"min-legal-vector-width"="512"`` and
``"prefer-vector-width"="512"``, so every other numba kernel keeps its code and its numerics.

Layout: one vector holds L samples (L = 16 float32, 8 float64); V vectors (V x L samples) are in flight with
their DP (padded dimension) coordinates kept in V x DP registers, gathered once per block from x [M, D] in
place and multiplied by -2 (exact; +0 for padded coordinates, as the unrolled kernels). The neurons
are visited in order, each prototype coordinate broadcast from the [N, DP] codebook row, and the score of
every lane is the same fused multiply-add chain as the unrolled kernels (``||w||^2``, then
``+ (-2 x_k) w_k`` for k in order, padded coordinates included), so the values are bit-identical. Each lane
keeps its running best score and index, replaced only when a score is strictly lower: the winner is the
lowest index holding the minimum, and the value returned is the score of that neuron (neuron 0's score,
whatever it is, starts the run, so an index is always in range; a NaN score never replaces the best, as
finite inputs are the supported case). The [M, N] score matrix is never formed, nor any row of it.

``available()`` says whether this path is used: the host must have AVX-512F and numba must compile for the
host CPU (no ``NUMBA_CPU_NAME`` / ``NUMBA_CPU_FEATURES`` override); elsewhere ``distance.winners`` keeps the
unrolled kernels. It serves every call, even of 1-4 samples per map, where the kernel alone is slower than the
unrolled ones (they keep 4 samples in flight, this one fills a vector of 16): the whole call is still faster,
as it reads the codebook in place instead of building the transposed copy the unrolled kernels need
(``scripts/bench_som.py``'s crossover rows).
"""

from __future__ import annotations

import numba
import numpy as np
import torch
from llvmlite import binding as llvm_binding
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from somtd.som import kernels

# Vector width in bytes.
_BYTES = 64


def available() -> bool:
    """Whether the 512-bit path runs here: AVX-512F on the host, numba compiling for the host CPU."""
    cpu = numba.config.CPU_NAME
    if (cpu not in (None, "host")) or numba.config.CPU_FEATURES is not None:
        return False
    return bool(llvm_binding.get_host_cpu_features().get("avx512f", False))


AVAILABLE = available()


def _wide(builder) -> None:
    """Mark the function being built so LLVM keeps 512-bit vector types legal (and prefers them) there."""
    attrs = builder.function.attributes
    # llvmlite's attribute set only accepts its known keywords; string attributes print as written.
    set.add(attrs, '"min-legal-vector-width"="512"')
    set.add(attrs, '"prefer-vector-width"="512"')


def _splat(builder, value, vt):
    """A vector of type vt with every lane equal to the scalar value."""
    one = builder.insert_element(ir.Constant(ir.VectorType(vt.element, 1), ir.Undefined), value, ir.IntType(32)(0))
    return builder.shuffle_vector(one, one, ir.Constant(ir.VectorType(ir.IntType(32), vt.count), [0] * vt.count))


def _vec_ptr(builder, base, offset, vt):
    """Pointer to a vector of type vt starting at element ``offset`` of the scalar pointer ``base``."""
    return builder.bitcast(builder.gep(base, [offset]), vt.as_pointer())


def _gather_x(builder, xs, d, m, i0, lanes, dp, ft):
    """-2 x of samples i0 ... i0 + lanes - 1 (each clamped to m - 1) as dp vectors; +0 for coordinates k >= d.

    ``xs`` is the [M, D] array of one map. -2 x is exact; +0 is what the unrolled kernels use as -2 x of a padded
    coordinate (``minus2 - minus2``), so the fma chain below is theirs.
    """
    i64 = ir.IntType(64)
    vt = ir.VectorType(ft, lanes)
    last = builder.sub(m, i64(1))
    rows = []
    for lane in range(lanes):
        p = builder.add(i0, i64(lane))
        p = builder.select(builder.icmp_signed("<", p, last), p, last)
        rows.append(builder.gep(xs.data, [builder.mul(p, d)]))
    out = []
    for k in range(dp):
        kk = builder.select(builder.icmp_signed("<", i64(k), d), i64(k), builder.sub(d, i64(1)))  # in bounds
        vec = ir.Constant(vt, ir.Undefined)
        for lane, row in enumerate(rows):
            vec = builder.insert_element(vec, builder.load(builder.gep(row, [kk])), ir.IntType(32)(lane))
        scaled = builder.fmul(_splat(builder, ft(-2.0), vt), vec)
        out.append(builder.select(builder.icmp_signed("<", i64(k), d), scaled, ir.Constant(vt, [0.0] * lanes)))
    return out


@intrinsic
def _block(typingctx, x, w, wsq, idx, val, i0, o0, dp, nv):
    """Search ``nv`` sample vectors of one map: samples i0 ... i0 + nv L - 1, written at o0 ... of idx / val.

    Arguments: x [M, D] (samples beyond M read as sample M - 1), w [N, DP] (zero-padded coordinates), wsq [N],
    idx (int64) and val 1-D outputs with room for nv L entries from o0, i0 and o0 integers, dp and nv integer
    constants (they size the unrolled code); all arrays C-contiguous.
    """
    if not (isinstance(dp, types.IntegerLiteral) and isinstance(nv, types.IntegerLiteral)):
        return None
    if any(t.layout != "C" for t in (x, w, wsq, idx, val)):
        return None  # the offsets below assume C-contiguous arrays
    sig = types.void(x, w, wsq, idx, val, i0, o0, dp, nv)
    dp, nv = dp.literal_value, nv.literal_value
    dtype = x.dtype

    def codegen(context, builder, signature, args):
        _wide(builder)
        ft = context.get_value_type(dtype)  # float or double
        lanes = _BYTES // (dtype.bitwidth // 8)
        vt, it, i64 = ir.VectorType(ft, lanes), ir.IntType(32), ir.IntType(64)
        ivt = ir.VectorType(it, lanes)
        xs, ws, qs, ids, vs = (
            context.make_array(t)(context, builder, v) for t, v in zip(signature.args[:5], args[:5], strict=True)
        )
        im, om = (context.cast(builder, v, t, types.intp) for v, t in zip(args[5:7], signature.args[5:7], strict=True))
        m, d = cgutils.unpack_tuple(builder, xs.shape, 2)  # samples, dimension of this map
        n = cgutils.unpack_tuple(builder, ws.shape, 2)[0]  # neurons
        fma = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(vt, [vt] * 3), f"llvm.fma.v{lanes}f{dtype.bitwidth}"
        )
        # this block's -2 x, [V][DP] vectors
        xv = [_gather_x(builder, xs, d, m, builder.add(im, i64(v * lanes)), lanes, dp, ft) for v in range(nv)]

        def scores(j):
            """The V score vectors of neuron j: ||w||^2, then + (-2 x_k) w_k for k in order (one fma each)."""
            row = builder.gep(ws.data, [builder.mul(j, i64(dp))])
            wk = [_splat(builder, builder.load(builder.gep(row, [i64(k)])), vt) for k in range(dp)]
            s = _splat(builder, builder.load(builder.gep(qs.data, [j])), vt)
            out = [s] * nv
            for k in range(dp):  # the V chains interleaved (a few % faster than one chain after another)
                for v in range(nv):
                    out[v] = builder.call(fma, [xv[v][k], wk[k], out[v]])
            return out

        best = [cgutils.alloca_once(builder, vt) for _ in range(nv)]
        bidx = [cgutils.alloca_once(builder, ivt) for _ in range(nv)]
        for v, s in enumerate(scores(i64(0))):
            builder.store(s, best[v])
            builder.store(ir.Constant(ivt, [0] * lanes), bidx[v])
        with cgutils.for_range_slice(builder, i64(1), n, i64(1)) as (j, _):
            jv = _splat(builder, builder.trunc(j, it), ivt)
            for v, s in enumerate(scores(j)):
                b = builder.load(best[v])
                lower = builder.fcmp_ordered("<", s, b)  # strictly lower: the first index keeps a tie
                builder.store(builder.select(lower, s, b), best[v])
                builder.store(builder.select(lower, jv, builder.load(bidx[v])), bidx[v])
        for v in range(nv):
            off = builder.add(om, i64(v * lanes))
            builder.store(builder.load(best[v]), _vec_ptr(builder, vs.data, off, vt), align=4)
            wide_idx = builder.sext(builder.load(bidx[v]), ir.VectorType(i64, lanes))
            builder.store(wide_idx, _vec_ptr(builder, ids.data, off, ir.VectorType(i64, lanes)), align=8)
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True, nogil=True)
def _search(x, w, wsq, idx, val, lanes):
    """All maps: blocks of V sample vectors, then single vectors, the last one through a scratch row.

    V = 4 at DP <= 4, 3 at DP = 8, 1 at DP = 16 (the fastest of 1-6 per DP at N = 900, M = 4096 and A = 64,
    M = 48; at DP = 8 the 24 coordinate registers leave 8 of the 32 zmm for scores, bests and indices).
    """
    n_maps, m, _ = x.shape
    dp = w.shape[2]
    nv = 4 if dp <= 4 else (3 if dp == 8 else 1)
    full = m - m % (nv * lanes)
    si = np.empty(lanes, dtype=np.int64)  # [L]  scratch outputs of a partial vector
    sv = np.empty(lanes, dtype=val.dtype)  # [L]
    for a in range(n_maps):
        xa, wa, qa, ia, va = x[a], w[a], wsq[a], idx[a], val[a]  # [M, D], [N, DP], [N], [M], [M]
        for i0 in range(0, full, nv * lanes):
            if dp == 2:
                _block(xa, wa, qa, ia, va, i0, i0, 2, 4)
            elif dp == 4:
                _block(xa, wa, qa, ia, va, i0, i0, 4, 4)
            elif dp == 8:
                _block(xa, wa, qa, ia, va, i0, i0, 8, 3)
            else:
                _block(xa, wa, qa, ia, va, i0, i0, 16, 1)
        for i0 in range(full, m, lanes):
            if dp == 2:
                _block(xa, wa, qa, si, sv, i0, 0, 2, 1)
            elif dp == 4:
                _block(xa, wa, qa, si, sv, i0, 0, 4, 1)
            elif dp == 8:
                _block(xa, wa, qa, si, sv, i0, 0, 8, 1)
            else:
                _block(xa, wa, qa, si, sv, i0, 0, 16, 1)
            for t in range(min(lanes, m - i0)):
                ia[i0 + t] = si[t]
                va[i0 + t] = sv[t]


def lanes(dtype: np.dtype) -> int:
    """Samples per vector for this dtype (16 float32, 8 float64)."""
    return _BYTES // np.dtype(dtype).itemsize


def winner_search(x: np.ndarray, w: np.ndarray, wsq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Winners of the samples x [A, M, D] among the prototypes ``w`` [A, N, DP], ``wsq`` [A, N] = ||w||^2.

    ``w`` holds the prototypes zero-padded to DP = ``kernels.padded_dim(D)`` coordinates; all C-contiguous, one
    dtype. Returns (index [A, M] int64, ||w||^2 - 2 x.w at the winner [A, M]); ties to the lowest index.
    """
    a, m, _ = x.shape
    idx = np.empty((a, m), dtype=np.int64)  # [A, M]
    val = np.empty((a, m), dtype=x.dtype)  # [A, M]
    _search(x, w, wsq, idx, val, _BYTES // x.dtype.itemsize)
    return idx, val


def winners_torch(x: torch.Tensor, w: torch.Tensor, w_sq: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``winner_search`` on CPU tensors x [A, M, D], w [A, N, D] (D <= 16), w_sq [A, N], all in w's dtype.

    Returns (index [A, M] long, ||w||^2 - 2 x.w at the winner [A, M]). The codebook is padded with zero
    coordinates when D is not already 2, 4, 8 or 16 (as for the unrolled kernels); x is read in place.
    """
    a, n, d = w.shape
    dp = kernels.padded_dim(d)
    if d == dp:
        wp = w.contiguous()  # [A, N, DP]
    else:
        wp = w.new_zeros((a, n, dp))  # [A, N, DP]
        wp[..., :d] = w  # [A, N, D]
    xs = x.contiguous().numpy()  # [A, M, D]
    i, v = winner_search(xs, wp.numpy(), w_sq.to(w.dtype).contiguous().numpy())  # [A, M], [A, M]
    return torch.from_numpy(i), torch.from_numpy(v)  # [A, M], [A, M]
