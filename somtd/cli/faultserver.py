"""A fork server for fault tests (test tooling, not a user command).

Torch is imported once, and each ``somtd-train`` run is a forked child that the test may SIGKILL at a named point
(``somtd.run.faults``).
"""

from __future__ import annotations

import os

from somtd.cli import train
from somtd.run.faults import FAULT_ENV, reset_counts


def serve() -> None:
    """A fork server for fault tests (torch is imported once, children are forked).

    Reads JSON lines ``{"argv": [...], "fault": "NAME@N" | null}`` on stdin, runs ``somtd-train`` with them in
    a forked child and prints each child's exit status (negative: killed by that signal) on stdout.
    """
    import json
    import sys

    for line in sys.stdin:
        job = json.loads(line)
        pid = os.fork()
        if pid == 0:  # child
            if job.get("fault"):
                os.environ[FAULT_ENV] = job["fault"]
            else:
                os.environ.pop(FAULT_ENV, None)
            reset_counts()
            # the child's stdout must not reach the server's protocol pipe ("run directory: ..." is printed
            # even with --quiet): send it to /dev/null
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            sys.stdout = open(1, "w", closefd=False)  # noqa: SIM115 - the child exits with os._exit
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
        """Start ``python -m somtd.cli.faultserver`` (this interpreter by default)."""
        import subprocess
        import sys

        env = {k: v for k, v in os.environ.items() if k != FAULT_ENV}
        self.proc = subprocess.Popen(
            [python or sys.executable, "-m", "somtd.cli.faultserver"],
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


__all__ = ["ForkServer", "serve"]


if __name__ == "__main__":  # pragma: no cover
    serve()
