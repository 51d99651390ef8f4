"""The winner-search section of ``scripts/bench_som.py`` (issue 17): somtd's ``winners`` against the fair
baseline, the unrolled kernels and an sgemm timed in every repeat, and both kernels at 1-16 samples per map.
Imported by bench_som.py after it has fixed the thread counts.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from somtd import som as S
from somtd.som import _winner_wide, kernels


def _best_time(f, reps: int) -> float:
    f()
    best = float("inf")
    for _ in range(reps):
        t = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t)
    return best


def matmul_gflops() -> float:
    """This machine's fp32 matmul rate (GFLOP/s) with the configured threads: best of 2048^3 products."""
    a, b = torch.rand(2048, 2048), torch.rand(2048, 2048)
    sec = _best_time(lambda: torch.mm(a, b), 5)
    return 2 * 2048**3 / sec / 1e9


def _paired(base: list[float], cand: list[float]) -> float:
    """Median over repeats of base time / candidate time."""
    return float(np.median([b / c for b, c in zip(base, cand, strict=True)]))


def _unrolled_winners(x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """``S.winners`` through the unrolled (256-bit) kernels, the 512-bit path switched off for the call."""
    prev = _winner_wide.AVAILABLE
    _winner_wide.AVAILABLE = False
    try:
        return S.winners(x, w)[0]  # [A, M]
    finally:
        _winner_wide.AVAILABLE = prev


def winner_search(peak: float, quick: bool) -> list[tuple[str, float, float, float, float, dict]]:
    """``S.winners`` against the fair baseline (addmm of ||w||^2 - 2 x.w + numpy argmin), interleaved repeats.

    Returns (name, somtd seconds, fair-baseline seconds, FLOPs, paired ratio, extras) per shape; cdist + argmin
    (the old baseline, whose torch argmin is the slow part) and the unrolled 256-bit kernels (the search before
    the 512-bit one) are extra columns. Each repeat also times one 2048^3 sgemm, so the share of the matmul rate
    is given twice: against the best-of-5 bound measured at the start, and paired (the median over repeats of
    the search's rate over that repeat's sgemm rate; the load of a shared machine then hits both alike).
    """
    out = []
    g = torch.Generator().manual_seed(0)
    ma, mb = torch.rand(2048, 2048, generator=g), torch.rand(2048, 2048, generator=g)  # [2048, 2048] x2
    for name, a, m in (("900x8 codebook, batch 4096", 1, 4096), ("batched A=64, M=48, N=900, D=8", 64, 48)):
        x = torch.rand(a, m, 8, generator=g)  # [A, M, D]
        w = torch.rand(a, 900, 8, generator=g)  # [A, N, D]
        w_sq = (w * w).sum(-1, keepdim=True).transpose(1, 2)  # [A, 1, N]
        score = torch.empty(a, m, 900)  # [A, M, N]

        def fair(x=x, w=w, w_sq=w_sq, score=score) -> np.ndarray:
            torch.baddbmm(w_sq, x, w.transpose(1, 2), alpha=-2.0, out=score)  # [A, M, N]  ||w||^2 - 2 x.w
            return np.argmin(score.numpy(), axis=-1)  # [A, M]

        xn, wn, qn = x.numpy(), w.numpy(), S.sq_norms(w).numpy()  # [A, M, D], [A, N, D], [A, N]
        fns = {
            "somtd": lambda x=x, w=w: S.winners(x, w),
            "kernel": lambda xn=xn, wn=wn, qn=qn: _winner_wide.winner_search(xn, wn, qn),
            "sq_norms": lambda w=w: S.sq_norms(w),
            "unrolled": lambda x=x, w=w: _unrolled_winners(x, w),
            "fair": fair,
            "cdist": lambda x=x, w=w: torch.cdist(x, w).argmin(-1),
        }
        assert np.array_equal(S.winners(x, w)[0].numpy(), fair()), "winner mismatch"
        assert torch.equal(S.winners(x, w)[0], _unrolled_winners(x, w)), "winner mismatch (unrolled kernels)"
        for f in fns.values():
            f()
        times: dict[str, list[float]] = {k: [] for k in (*fns, "sgemm", "somtd cpu", "sgemm cpu")}
        for _ in range(7 if quick else 25):
            for k, f in fns.items():
                t, c = time.perf_counter(), time.thread_time()
                for _ in range(5):
                    f()
                times[k].append((time.perf_counter() - t) / 5)
                if k == "somtd":
                    times["somtd cpu"].append((time.thread_time() - c) / 5)
            t, c = time.perf_counter(), time.thread_time()
            torch.mm(ma, mb)
            times["sgemm"].append(time.perf_counter() - t)
            times["sgemm cpu"].append(time.thread_time() - c)
        t_s, t_f, t_c, t_u = (float(np.median(times[k])) for k in ("somtd", "fair", "cdist", "unrolled"))

        ratio, ratio_c, ratio_u = (_paired(times[k], times["somtd"]) for k in ("fair", "cdist", "unrolled"))
        flops = 2 * a * m * 900 * 8
        # share of the sgemm rate timed in the same repeat: (flops / t_somtd) / (2 * 2048^3 / t_sgemm), by wall
        # time and by this thread's CPU time (which leaves out the time other processes held the core)
        frac_p, frac_cpu = (
            flops / (2 * 2048**3) * _paired(times[f"sgemm{c}"], times[f"somtd{c}"]) for c in ("", " cpu")
        )
        extra = {
            "kernel_s": float(np.median(times["kernel"])),
            "kernel_gflops": flops / float(np.median(times["kernel"])) / 1e9,
            "sq_norms_s": float(np.median(times["sq_norms"])),
            "unrolled_s": t_u,
            "ratio_vs_unrolled": ratio_u,
            "frac_of_matmul_paired": frac_p,
            "frac_of_matmul_cpu_time": frac_cpu,
            "sgemm_paired_gflops": 2 * 2048**3 / float(np.median(times["sgemm"])) / 1e9,
            "sgemm_cpu_time_gflops": 2 * 2048**3 / float(np.median(times["sgemm cpu"])) / 1e9,
            "somtd_cpu_time_gflops": flops / float(np.median(times["somtd cpu"])) / 1e9,
        }
        out.append((name, t_s, t_f, flops, ratio, extra))
        print(
            f"\n{name}: somtd winners {t_s * 1e3:.3f} ms ({flops / t_s / 1e9:.2f} GFLOP/s = "
            f"{flops / t_s / 1e9 / peak:.1%} of the matmul bound; paired with an sgemm per repeat {frac_p:.1%}, "
            f"by CPU time {frac_cpu:.1%}: {extra['somtd_cpu_time_gflops']:.1f} of "
            f"{extra['sgemm_cpu_time_gflops']:.1f} GFLOP/s) | "
            f"fair baseline addmm + numpy argmin {t_f * 1e3:.3f} ms ({flops / t_f / 1e9 / peak:.1%}) -> {ratio:.2f}x | "
            f"unrolled 256-bit kernels {t_u * 1e3:.3f} ms -> {ratio_u:.2f}x | within somtd: the 512-bit kernel alone "
            f"{extra['kernel_s'] * 1e3:.3f} ms ({extra['kernel_gflops']:.1f} GFLOP/s), sq_norms "
            f"{extra['sq_norms_s'] * 1e3:.3f} ms | old baseline cdist + torch argmin "
            f"{t_c * 1e3:.3f} ms -> {ratio_c:.2f}x (paired medians of interleaved repeats)"
        )
    return out


def winner_crossover(quick: bool) -> list[dict[str, float]]:
    """Few samples per map: 32 maps x 900x8, M = 1 ... 16, the 512-bit kernel (one vector of 16 samples, the rest
    padding lanes) against the unrolled one (4 samples in flight), paired, twice: the kernels alone (prepared
    operands) and the whole ``S.winners`` call (the unrolled path also builds its transposed codebook copy).
    Timed by this thread's CPU time (``time.thread_time``): on a shared machine the wall time of such short
    calls mostly measures the scheduler.
    """
    rows = []
    rng = np.random.default_rng(1)
    w = rng.random((32, 900, 8), dtype=np.float32)  # [A, N, D]
    wt = np.ascontiguousarray(w.transpose(0, 2, 1))  # [A, D, N]
    wsq = (w * w).sum(-1)  # [A, N]
    wtorch = torch.from_numpy(w)  # [A, N, D]
    for m in (1, 2, 3, 4, 5, 6, 8, 16):
        x = rng.random((32, m, 8), dtype=np.float32)  # [A, M, D]
        xtorch = torch.from_numpy(x)  # [A, M, D]
        fns = {
            "wide": lambda x=x: _winner_wide.winner_search(x, w, wsq),
            "unrolled": lambda x=x: kernels.winner_search(x, wt, wsq),
            "call_wide": lambda x=xtorch: S.winners(x, wtorch),
            "call_unrolled": lambda x=xtorch: _unrolled_winners(x, wtorch),
        }
        assert np.array_equal(fns["wide"]()[0], fns["unrolled"]()[0]), "winner mismatch"
        times: dict[str, list[float]] = {k: [] for k in fns}
        for _ in range(5 if quick else 15):
            for k, f in fns.items():
                t = time.thread_time()
                for _ in range(20):
                    f()
                times[k].append((time.thread_time() - t) / 20)
        row: dict[str, float] = {"m": m}
        for k in fns:
            row[f"{k}_s"] = float(np.median(times[k]))
        row["ratio"] = _paired(times["unrolled"], times["wide"])
        row["call_ratio"] = _paired(times["call_unrolled"], times["call_wide"])
        rows.append(row)
    print("\nfew samples per map, 32 maps x 900x8 (thread CPU time, paired medians; unrolled / 512-bit):")
    print(
        "| samples per map | kernels alone: 512-bit (us) | unrolled (us) | ratio | whole winners call: 512-bit (us) "
        "| unrolled (us) | ratio |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['m']} | {r['wide_s'] * 1e6:.1f} | {r['unrolled_s'] * 1e6:.1f} | {r['ratio']:.2f}x | "
            f"{r['call_wide_s'] * 1e6:.1f} | {r['call_unrolled_s'] * 1e6:.1f} | {r['call_ratio']:.2f}x |"
        )
    return rows
