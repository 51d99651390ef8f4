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


def serve() -> None:
    """A fork server for fault tests (torch is imported once, children are forked).

    Reads JSON lines ``{"argv": [...], "fault": "NAME@N" | null}`` on stdin, runs ``somtd-train`` with them in
    a forked child and prints each child's exit status (negative: killed by that signal) on stdout.
    """
    import json
    import sys

    from somtd.cli import train

    for line in sys.stdin:
        job = json.loads(line)
        pid = os.fork()
        if pid == 0:  # child
            if job.get("fault"):
                os.environ[FAULT_ENV] = job["fault"]
            else:
                os.environ.pop(FAULT_ENV, None)
            _counts.clear()
            rc = 1
            try:
                rc = train.main(job["argv"])
            finally:
                sys.stdout.flush()
                sys.stderr.flush()
                os._exit(rc)
        _, status = os.waitpid(pid, 0)
        rc = -os.WTERMSIG(status) if os.WIFSIGNALED(status) else os.WEXITSTATUS(status)
        print(rc, flush=True)


class ForkServer:
    """The parent side of ``serve``: ``run(argv, fault)`` -> the child's exit status (-9: SIGKILLed)."""

    def __init__(self, python: str | None = None) -> None:
        """Start ``python -m somtd.run.faults`` (this interpreter by default)."""
        import subprocess
        import sys

        env = {k: v for k, v in os.environ.items() if k != FAULT_ENV}
        self.proc = subprocess.Popen(
            [python or sys.executable, "-m", "somtd.run.faults"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
        )

    def run(self, argv: list[str], fault: str | None = None) -> int:
        """Run ``somtd-train argv`` in a fresh child, SIGKILLed at ``fault``; its exit status."""
        import json

        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(json.dumps({"argv": argv, "fault": fault}) + "\n")
        self.proc.stdin.flush()
        return int(self.proc.stdout.readline())

    def close(self) -> None:
        """Stop the server."""
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        self.proc.wait(timeout=30)


__all__ = ["FAULT_ENV", "ForkServer", "fault_point", "serve", "write_points"]


if __name__ == "__main__":  # pragma: no cover
    serve()
