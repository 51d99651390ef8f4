"""Flags, parser and error boundary shared by the somtd command-line tools (wiring only)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable


class UsageError(Exception):
    """Bad command-line input: each tool prints it as one ``<prog>: error: ...`` line and exits 2."""


class OneLineParser(argparse.ArgumentParser):
    """argparse whose own errors raise ``error_class`` instead of printing usage and exiting, so every bad
    input (flag, config, file) reaches the same one-line handler."""

    def __init__(self, *args, error_class: type[Exception] = UsageError, **kwargs) -> None:
        """An ``ArgumentParser`` whose errors raise ``error_class``."""
        super().__init__(*args, **kwargs)
        self.error_class = error_class

    def error(self, message: str) -> None:  # type: ignore[override]
        """Raise ``error_class(message)`` instead of printing usage and exiting."""
        raise self.error_class(message)


def add_set_flag(p: argparse.ArgumentParser, help: str) -> None:
    """``--set KEY=VALUE`` (repeatable) into ``args.overrides``."""
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help=help)


def add_run_flags(p: argparse.ArgumentParser, what: str, default_name: str) -> None:
    """The flags ``somtd-train`` and ``somtd-sweep`` share: --set, --logdir, --run-name, --device, --threads."""
    add_set_flag(p, "override a config key, e.g. --set agent.epsilon=0.05 (repeatable)")
    p.add_argument("--logdir", default="runs", help=f"parent directory of {what} directories (default: runs)")
    p.add_argument("--run-name", help=f"{what} directory name (default: {default_name})")
    p.add_argument("--device", default="cpu", choices=("cpu", "cuda"), help="torch device (default: cpu)")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: 1 on CPU)")


def one_line_errors(prog: str, body: Callable[[], int], expected: tuple[type[BaseException], ...]) -> int:
    """Run a command's ``body``; an ``expected`` error becomes one line ``<prog>: error: ...`` and exit 2."""
    try:
        return body()
    except expected as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
