"""``keep_freed_memory``: freed temporaries stay mapped, so a loop step stops page-faulting them in again.

Each case runs in a fresh interpreter (the ``mallopt`` call is once per process and cannot be undone). The
measure is the minor page faults of 40 rounds that each allocate and touch four 4 MiB tensors and free them (a
loop step's temporaries): with glibc's default thresholds the freed blocks are handed back to the OS (unmapped,
or trimmed from the heap top once its dynamic threshold has grown), so later rounds fault their pages in again;
the default case pins glibc's default mmap threshold, so its count does not depend on that growth. With the
thresholds raised the blocks stay mapped and only the first rounds fault.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

_PROBE = """
import ctypes, resource, sys, torch
from somtd.run.loop import keep_freed_memory
if sys.argv[1] == "keep":
    ok = keep_freed_memory()
else:  # glibc's default mmap threshold, set explicitly: that also stops its dynamic growth, whose state depends
    ok = None  # on what the interpreter allocated before (numba compiling or not), which made the count flaky
    ctypes.CDLL("libc.so.6").mallopt(-3, 128 * 1024)  # M_MMAP_THRESHOLD
def step():
    xs = [torch.ones(1 << 20) for _ in range(4)]  # 4 x [M] 4 MiB each, touched
    del xs
step()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(40):
    step()
faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
print(ok, faults)
"""


def _faults(mode: str) -> tuple[str, int]:
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, mode], capture_output=True, text=True, check=True, timeout=120
    ).stdout.split()
    return out[0], int(out[1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="mallopt is glibc's")
def test_keep_freed_memory_stops_refaulting_freed_blocks():
    ok, kept = _faults("keep")
    _, default = _faults("default")
    assert ok == "True"
    # measured here: default ~460 faults per round (~18k for 40 rounds); kept ~1k in all, none per round
    assert default > 40 * 200
    assert kept < default / 4


def test_keep_freed_memory_is_idempotent():
    from somtd.run import loop

    first = loop.keep_freed_memory()
    assert loop.keep_freed_memory() is first
