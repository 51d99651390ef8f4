"""Small timing helpers shared by the benchmark scripts (no somtd imports, no speed assertions).

Timings on a shared machine drift with the load, so candidates and baselines are run *interleaved*: each
repeat times every candidate once, in turn, and ratios are taken per repeat (paired) before the median. A
drift that slows one repeat slows both sides of its ratio.
"""

from __future__ import annotations

import os
import platform
import statistics
import time
from collections.abc import Callable
from typing import Any

import torch


def clock(fn: Callable[[], Any], number: int = 1) -> float:
    """Seconds per call of ``fn`` over ``number`` back-to-back calls."""
    t0 = time.perf_counter()
    for _ in range(number):
        fn()
    return (time.perf_counter() - t0) / number


def interleaved(
    fns: dict[str, Callable[[], Any]], warmup: int, repeats: int, number: int | dict[str, int] = 1
) -> dict[str, list[float]]:
    """Per candidate, ``repeats`` timings (seconds per call), the candidates alternating within each repeat.

    ``number`` calls per timing (an int for all, or per name). ``warmup`` untimed rounds first.
    """
    num = number if isinstance(number, dict) else {k: number for k in fns}
    for _ in range(warmup):
        for fn in fns.values():
            fn()
    out: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            out[k].append(clock(fn, num[k]))
    return out


def median(xs: list[float]) -> float:
    return statistics.median(xs)


def spread(xs: list[float]) -> float:
    """Relative spread (max - min) / median of a list of timings, as a noise indicator."""
    m = statistics.median(xs)
    return (max(xs) - min(xs)) / m if m > 0 else float("nan")


def paired_ratio(slow: list[float], fast: list[float]) -> float:
    """Median over repeats of slow[i] / fast[i] (the speed-up of ``fast``), paired by repeat."""
    return statistics.median(s / f for s, f in zip(slow, fast, strict=True))


def sgemm_gflops(n: int, warmup: int, repeats: int) -> float:
    """GFLOP/s of an [n, n] x [n, n] float32 matmul (2 n^3 FLOPs), median of ``repeats``; this machine's
    practical fp32 matmul bound at the current torch thread count."""
    g = torch.Generator().manual_seed(0)
    a = torch.rand(n, n, generator=g)  # [n, n]
    b = torch.rand(n, n, generator=g)  # [n, n]
    c = torch.empty(n, n)  # [n, n]
    t = interleaved({"mm": lambda: torch.mm(a, b, out=c)}, warmup, repeats)["mm"]
    return 2.0 * n**3 / median(t) / 1e9


def machine_info() -> dict[str, Any]:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        load = "n/a"
    return {
        "date": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "torch": torch.__version__,
        "nproc": os.cpu_count(),
        "cpu": cpu,
        "python": platform.python_version(),
        "loadavg": load,
    }


def fmt_rate(x: float) -> str:
    """1234567 -> '1.23M'."""
    for div, suffix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(x) >= div:
            return f"{x / div:.3g}{suffix}"
    return f"{x:.3g}"


def markdown_table(header: list[str], rows: list[list[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)
