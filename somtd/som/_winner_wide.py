"""Winner search in explicit 512-bit vectors (AVX-512), samples across the vector lanes.

Why: LLVM's default for Skylake-AVX512 is 256-bit vectors (``prefer-vector-width`` 256), so the
auto-vectorised kernels of ``_winner_kernels.py`` run ymm code while MKL's sgemm runs zmm. Here the inner
loop is written as LLVM vector IR (``<16 x float>`` / ``<8 x double>``) by numba intrinsics, and only the
functions that contain it carry the LLVM attributes ``"min-legal-vector-width"="512"`` and
``"prefer-vector-width"="512"``, so every other numba kernel keeps its code and its numerics.

Layout: one vector holds L samples (L = 16 float32, 8 float64); V vectors (V x L samples) are in flight with
their DP (padded dimension) coordinates kept in V x DP registers, multiplied by -2 once (exact). The neurons
are visited in order, each prototype coordinate broadcast from the [N, DP] codebook row, and the score of
every lane is the same fused multiply-add chain as the unrolled kernels (``||w||^2``, then
``+ (-2 x_k) w_k`` for k in order, padded coordinates included), so the values are bit-identical. Each lane
keeps its running best score and index, replaced only when a score is strictly lower: the winner is the
lowest index holding the minimum, and the value returned is the score of that neuron (neuron 0's score,
whatever it is, starts the run, so an index is always in range; a NaN score never replaces the best, as
finite inputs are the supported case). The [M, N] score matrix is never formed, nor any row of it.

``available()`` says whether this path is used: the host must have AVX-512F and numba must compile for the
host CPU (no ``NUMBA_CPU_NAME`` / ``NUMBA_CPU_FEATURES`` override); elsewhere ``distance.winners`` keeps the
unrolled kernels.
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
_NP_DTYPES = {torch.float32: np.float32, torch.float64: np.float64}
# Fewest samples per map for which ``distance.winners`` takes this path: up to 4 samples the unrolled kernels
# (4 in flight) were faster, from 5 on this one (32 maps, every DP, float32/float64; see BENCHMARKS.md).
MIN_SAMPLES = 5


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


def _load(builder, base, mp, k, v0, vt):
    """The vector of coordinate k of samples v0 ... v0 + L - 1 from a [DP, MP] block starting at ``base``."""
    return builder.load(
        _vec_ptr(builder, base, builder.add(builder.mul(mp, ir.IntType(64)(k)), ir.IntType(64)(v0)), vt), align=4
    )


@intrinsic
def _block(typingctx, xt, w, wsq, idx, val, a, i0, dp, nv):
    """Search one block of ``nv`` sample vectors of map a (samples i0 ... i0 + nv L - 1), DP = ``dp``.

    Arguments (xt [A, DP, MP], w [A, N, DP], wsq [A, N], idx [A, MP] int64, val [A, MP], a, i0, dp, nv), the
    arrays C-contiguous, MP a multiple of L, dp and nv integer constants (they size the unrolled code). Writes
    idx and val of the block's samples.
    """
    if not (isinstance(dp, types.IntegerLiteral) and isinstance(nv, types.IntegerLiteral)):
        return None
    if any(t.layout != "C" for t in (xt, w, wsq, idx, val)):
        return None  # the offsets below assume C-contiguous arrays
    sig = types.void(xt, w, wsq, idx, val, a, i0, dp, nv)
    dp, nv = dp.literal_value, nv.literal_value
    dtype = xt.dtype

    def codegen(context, builder, signature, args):
        _wide(builder)
        ft = context.get_value_type(dtype)  # float or double
        lanes = _BYTES // (dtype.bitwidth // 8)
        vt, it, i64 = ir.VectorType(ft, lanes), ir.IntType(32), ir.IntType(64)
        ivt = ir.VectorType(it, lanes)
        xs, ws, qs, ids, vs = (
            context.make_array(t)(context, builder, v) for t, v in zip(signature.args[:5], args[:5], strict=True)
        )
        am, im = (context.cast(builder, v, t, types.intp) for v, t in zip(args[5:7], signature.args[5:7], strict=True))
        mp = cgutils.unpack_tuple(builder, xs.shape, 3)[2]  # samples per map, padded
        n = cgutils.unpack_tuple(builder, ws.shape, 3)[1]  # neurons
        fma = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(vt, [vt] * 3), f"llvm.fma.v{lanes}f{dtype.bitwidth}"
        )
        minus2 = _splat(builder, ft(-2.0), vt)
        # this block's coordinates times -2 (exact), [V][DP] vectors
        xbase = builder.gep(xs.data, [builder.add(builder.mul(am, builder.mul(mp, i64(dp))), im)])
        xv = [[builder.fmul(minus2, _load(builder, xbase, mp, k, v * lanes, vt)) for k in range(dp)] for v in range(nv)]
        wbase = builder.gep(ws.data, [builder.mul(am, builder.mul(n, i64(dp)))])
        qbase = builder.gep(qs.data, [builder.mul(am, n)])

        def scores(j):
            """The V score vectors of neuron j: ||w||^2, then + (-2 x_k) w_k for k in order (one fma each)."""
            row = builder.gep(wbase, [builder.mul(j, i64(dp))])
            wk = [_splat(builder, builder.load(builder.gep(row, [i64(k)])), vt) for k in range(dp)]
            s = _splat(builder, builder.load(builder.gep(qbase, [j])), vt)
            out = []
            for v in range(nv):
                sv = s
                for k in range(dp):
                    sv = builder.call(fma, [xv[v][k], wk[k], sv])
                out.append(sv)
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
        obase = builder.add(builder.mul(am, mp), im)
        for v in range(nv):
            off = builder.add(obase, i64(v * lanes))
            builder.store(builder.load(best[v]), _vec_ptr(builder, vs.data, off, vt), align=4)
            wide_idx = builder.sext(builder.load(bidx[v]), ir.VectorType(i64, lanes))
            builder.store(wide_idx, _vec_ptr(builder, ids.data, off, ir.VectorType(i64, lanes)), align=8)
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True, nogil=True)
def _search(xt, w, wsq, idx, val, lanes):
    """All maps: blocks of V sample vectors, then single vectors for the remaining samples.

    V = 4 at DP <= 4, 2 at DP = 8, 1 at DP = 16: the V x DP coordinate registers stay at 16 of the 32 zmm.
    """
    n_maps, dp, mp = xt.shape
    nv = 4 if dp <= 4 else (2 if dp == 8 else 1)
    full = mp - mp % (nv * lanes)
    for a in range(n_maps):
        for i0 in range(0, full, nv * lanes):
            if dp == 2:
                _block(xt, w, wsq, idx, val, a, i0, 2, 4)
            elif dp == 4:
                _block(xt, w, wsq, idx, val, a, i0, 4, 4)
            elif dp == 8:
                _block(xt, w, wsq, idx, val, a, i0, 8, 2)
            else:
                _block(xt, w, wsq, idx, val, a, i0, 16, 1)
        for i0 in range(full, mp, lanes):
            if dp == 2:
                _block(xt, w, wsq, idx, val, a, i0, 2, 1)
            elif dp == 4:
                _block(xt, w, wsq, idx, val, a, i0, 4, 1)
            elif dp == 8:
                _block(xt, w, wsq, idx, val, a, i0, 8, 1)
            else:
                _block(xt, w, wsq, idx, val, a, i0, 16, 1)


def lanes(dtype: np.dtype) -> int:
    """Samples per vector for this dtype (16 float32, 8 float64)."""
    return _BYTES // np.dtype(dtype).itemsize


def winner_search(xt: np.ndarray, w: np.ndarray, wsq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Winners of the samples ``xt`` [A, DP, MP] among the prototypes ``w`` [A, N, DP], ``wsq`` [A, N] = ||w||^2.

    ``xt`` is transposed and padded (MP a multiple of ``lanes``), ``w`` has padded coordinates; all C-contiguous,
    one dtype. Returns (index [A, MP] int64, ||w||^2 - 2 x.w at the winner [A, MP]); ties to the lowest index.
    """
    a, dp, mp = xt.shape
    idx = np.empty((a, mp), dtype=np.int64)  # [A, MP]
    val = np.empty((a, mp), dtype=xt.dtype)  # [A, MP]
    _search(xt, w, wsq, idx, val, lanes(xt.dtype))
    return idx, val


def winners_torch(x: torch.Tensor, w: torch.Tensor, w_sq: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``winner_search`` on CPU tensors x [A, M, D], w [A, N, D] (D <= 16), w_sq [A, N], all in w's dtype.

    Returns (index [A, M] long, ||w||^2 - 2 x.w at the winner [A, M]); the operands are padded here.
    Padded coordinates hold -0.0, so the kernel's -2 x there is +0.0, the unrolled kernels' padding: the fma
    chain, hence every value, stays bit-identical to theirs.
    """
    a, n, d = w.shape
    m = x.shape[1]
    dp = kernels.padded_dim(d)
    mp = -(-m // lanes(_NP_DTYPES[w.dtype])) * lanes(_NP_DTYPES[w.dtype])
    xt = torch.full((a, dp, mp), -0.0, dtype=w.dtype)  # [A, DP, MP]
    xt[:, :d, :m] = x.transpose(1, 2)  # [A, D, M]
    if d == dp:
        wp = w.contiguous()  # [A, N, DP]
    else:
        wp = w.new_zeros((a, n, dp))  # [A, N, DP]
        wp[..., :d] = w  # [A, N, D]
    i, v = winner_search(xt.numpy(), wp.numpy(), w_sq.to(w.dtype).contiguous().numpy())  # [A, MP] x2
    idx, val = torch.from_numpy(i), torch.from_numpy(v)  # [A, MP], [A, MP]
    if mp != m:
        idx, val = idx[:, :m].contiguous(), val[:, :m].contiguous()  # [A, M], [A, M]
    return idx, val
