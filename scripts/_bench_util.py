"""Small timing helpers shared by the benchmark scripts (no somtd imports, no speed assertions).

Timings on a shared machine drift with the load, so candidates and baselines are run *interleaved*: each
repeat times every candidate once, in turn, and ratios are taken per repeat (paired) before the median. A
drift that slows one repeat slows both sides of its ratio.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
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


def cpu_name(default: str) -> str:
    """The CPU's model name from /proc/cpuinfo, else ``default``."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return default


def machine_info() -> dict[str, Any]:
    cpu = cpu_name(platform.processor() or platform.machine())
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


# -- raw output (issue 18): every figure a benchmark prints, as JSON next to the docs that quote it ----------

BENCH_DIR = Path(__file__).resolve().parent.parent / "docs" / "benchmarks"


def add_json_arg(ap: argparse.ArgumentParser, script: str) -> None:
    """``--json PATH``: where the raw output goes (default docs/benchmarks/<script>.json in full mode; the quick
    mode writes nothing unless asked)."""
    ap.add_argument(
        "--json",
        default=None,
        metavar="PATH",
        help=f"write the raw output (every printed figure, machine info, load average) here "
        f"(default: docs/benchmarks/{script}.json in full mode; --quick writes nothing unless given)",
    )


class _Tee(io.TextIOBase):
    """Writes to the real stdout and keeps a copy (so the JSON holds every line the script printed)."""

    def __init__(self, out: Any) -> None:
        self.out, self.buf = out, io.StringIO()

    def write(self, s: str) -> int:
        self.buf.write(s)
        return self.out.write(s)

    def flush(self) -> None:
        self.out.flush()


class Recorder:
    """Collects a benchmark's figures (``add``) and its printed lines, and writes them as one JSON file.

    ``path`` None records nothing to disk (quick mode without ``--json``). The file holds: script, command,
    quick flag, machine info and load average at start and at the end, the structured ``results`` (the
    figures the docs' tables are generated from) and ``stdout`` (every printed line, so no printed figure is
    lost).
    """

    def __init__(self, script: str, path: str | None, quick: bool) -> None:
        self.script = script
        self.path = Path(path) if path else (None if quick else BENCH_DIR / f"{script}.json")
        self.quick = quick
        self.start = machine_info()
        self.results: dict[str, Any] = {}
        self._tee = _Tee(sys.stdout)
        sys.stdout = self._tee

    def add(self, key: str, value: Any) -> None:
        """Record one figure (or a dict / list of them) under ``key``."""
        self.results[key] = value

    def write(self) -> Path | None:
        """Write the JSON (if a path is set) and restore stdout; returns the path written."""
        sys.stdout = self._tee.out
        if self.path is None:
            return None
        doc = {
            "script": f"scripts/{self.script}.py",
            "command": " ".join([".venv/bin/python", f"scripts/{self.script}.py", *sys.argv[1:]]),
            "quick": self.quick,
            "machine": {**self.start, **_versions(), "threads_default": torch.get_num_threads()},
            "loadavg_start": self.start["loadavg"],
            "loadavg_end": machine_info()["loadavg"],
            "date_end": machine_info()["date"],
            "results": _plain(self.results),
            "stdout": self._tee.buf.getvalue().splitlines(),
        }
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.path.write_text(json.dumps(doc, indent=1, allow_nan=True) + "\n")
        print(f"raw output: {self.path}")
        return self.path


def _versions() -> dict[str, str]:
    """numpy's and (when installed) numba's versions, for the raw output."""
    out = {"numpy": np.__version__}
    try:
        import numba

        out["numba"] = numba.__version__
    except ImportError:
        pass
    return out


def _plain(x: Any) -> Any:
    """JSON-able copy: tensors / numpy scalars to floats or lists, tuple keys to strings."""
    if isinstance(x, dict):
        return {(k if isinstance(k, str) else str(k)): _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    if isinstance(x, torch.Tensor):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, float | int | str | bool) or x is None:
        return x
    return str(x)
