"""Fault injection for the reliability tests: ``SOMTD_FAULT=NAME[@N]`` SIGKILLs at a named point.

The process is killed the N-th time (default 1st) the code passes the named point.

Points: ``step`` (the end of a training step, after the state update; N = the step number), and for every
atomic write of a run file ``FILE:opened`` (temp file created, nothing written), ``FILE:written`` (data written,
not fsynced), ``FILE:fsynced`` (before the rename) and ``FILE:renamed`` (the new file is in place), with FILE
the file name (``checkpoint.pt``, ``episodes.csv``, ``summary.json``, ``meta.json``, ...). Unset (the normal
case) every point is one dictionary lookup.
"""

from __future__ import annotations

import os
import signal

FAULT_ENV = "SOMTD_FAULT"
"""The environment variable naming the fault point (``NAME`` or ``NAME@N``)."""

_counts: dict[str, int] = {}


def _target() -> tuple[str, int] | None:
    spec = os.environ.get(FAULT_ENV)
    if not spec:
        return None
    name, _, n = spec.partition("@")
    return name, int(n) if n else 1


def fault_point(name: str) -> None:
    """SIGKILL this process if ``SOMTD_FAULT`` names ``name`` and this is its N-th pass."""
    target = _target()
    if target is None or target[0] != name:
        return
    _counts[name] = _counts.get(name, 0) + 1
    if _counts[name] == target[1]:
        os.kill(os.getpid(), signal.SIGKILL)


def write_points(filename: str) -> list[str]:
    """The fault points of one atomic write of ``filename``, in the order they are passed."""
    return [f"{filename}:{stage}" for stage in ("opened", "written", "fsynced", "renamed")]


def reset_counts() -> None:
    """Forget how often each fault point was passed (a forked child starts counting afresh)."""
    _counts.clear()
