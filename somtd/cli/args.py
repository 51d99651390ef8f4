"""Flags, parser and error boundary shared by the somtd command-line tools (wiring only)."""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import traceback
from collections.abc import Callable
from pathlib import Path

from somtd.config import ConfigError, parse_memory_limit
from somtd.envs.base import EnvProtocolError
from somtd.envs.gridworld import MapError
from somtd.envs.khepera.arena import ArenaError
from somtd.run.agents import RunLoadError
from somtd.run.rundir import CheckpointError, RunDirError


class UsageError(Exception):
    """Bad command-line input: each tool prints it as one ``<prog>: error: ...`` line and exits 2."""


class OneLineParser(argparse.ArgumentParser):
    """argparse whose own errors raise ``error_class`` instead of printing usage and exiting.

    That way every bad input (flag, config, file) reaches the same one-line handler.
    """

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


def add_allow_import_flag(p: argparse.ArgumentParser) -> None:
    """``--allow-import``: load a run whose env is ``module:Class`` (somtd-eval, somtd-export)."""
    p.add_argument(
        "--allow-import",
        action="store_true",
        help="load a run whose env is module:Class (imports that module: only for run directories you trust)",
    )


def add_run_flags(p: argparse.ArgumentParser, what: str, default_name: str) -> None:
    """The flags ``somtd-train`` and ``somtd-sweep`` share: --set, --logdir, --run-name, --device, --threads."""
    add_set_flag(p, "override a config key, e.g. --set agent.epsilon=0.05 (repeatable)")
    p.add_argument("--logdir", default="runs", help=f"parent directory of {what} directories (default: runs)")
    p.add_argument("--run-name", help=f"{what} directory name (default: {default_name})")
    p.add_argument("--device", default="cpu", choices=("cpu", "cuda"), help="torch device (default: cpu)")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: 1 on CPU)")
    p.add_argument(
        "--max-memory",
        type=memory_limit,
        default=None,
        metavar="SIZE",
        help="refuse a config whose estimated memory is above SIZE (8G, 512M, 50%%; 0 = no check; "
        "default: half the machine's memory)",
    )


def memory_limit(text: str) -> int:
    """``--max-memory`` as bytes (``somtd.config.parse_memory_limit``); a bad size is an argparse error."""
    try:
        return parse_memory_limit(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def anticipated_errors() -> tuple[type[BaseException], ...]:
    """Every error class a command reports as one line and exit 2: bad input, files, the OS, memory.

    The package's own one-line errors (config, map, arena, env protocol, checkpoint, run directory, run
    loading), and the OS-level ones a bad path or file gives (``OSError``: a ``--logdir`` that is a file or
    read-only, a name too long; ``UnicodeDecodeError``: a binary or latin-1 config; ``OverflowError``;
    ``MemoryError``).
    """
    classes: list[type[BaseException]] = [
        UsageError,
        ConfigError,
        MapError,
        EnvProtocolError,
        CheckpointError,
        RunDirError,
        RunLoadError,
        OSError,
        UnicodeError,
        OverflowError,
        MemoryError,
        ArenaError,
    ]
    return tuple(classes)


def one_line(exc: BaseException) -> str:
    """The message of ``exc`` as one line (OS errors: the reason and the path)."""
    if isinstance(exc, UnicodeDecodeError):
        return f"a file is not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start}); expected YAML"
    if isinstance(exc, OSError) and exc.strerror:
        where = f": {exc.filename}" if exc.filename else ""
        return f"{exc.strerror}{where}"
    if isinstance(exc, MemoryError):
        return f"out of memory{': ' + str(exc) if str(exc) else ''} (use a smaller config)"
    text = str(exc).strip()
    first = text.splitlines()[0] if text else exc.__class__.__name__
    builtin = type(exc).__module__ == "builtins" and not isinstance(exc, ValueError)
    return f"{exc.__class__.__name__}: {first}" if builtin else first  # somtd's own errors read as they are


def write_traceback(where: Path | None) -> Path:
    """Write the current exception's full traceback to a file and return its path.

    ``<where>/error.log`` when ``where`` is an existing run directory, else a fresh file in the system temp
    directory.
    """
    text = traceback.format_exc()
    if where is not None and Path(where).is_dir():
        path = Path(where) / "error.log"
        try:
            path.write_text(text)
            return path
        except OSError:
            pass
    fd, name = tempfile.mkstemp(prefix="somtd-error-", suffix=".log")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    return Path(name)


def error_boundary(
    prog: str,
    body: Callable[[], int],
    expected: tuple[type[BaseException], ...] = (),
    where: Callable[[], Path | None] | None = None,
) -> int:
    """Run a command's ``body`` inside the one error boundary of every somtd command.

    - an ``expected`` or anticipated error (``anticipated_errors``): one line ``<prog>: error: ...``, exit 2;
    - Ctrl-C (``KeyboardInterrupt``) anywhere: one line, exit 130;
    - ``--help`` and argparse exits: their own status;
    - anything else: one line naming the exception and the file holding its full traceback
      (``<run dir>/error.log``, the run dir from ``where()``, or the system temp directory), exit 1.
    """
    try:
        return body()
    except SystemExit as exc:  # --help, --version
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (`| head`, `| grep -q`): not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except (*expected, *anticipated_errors()) as exc:
        print(f"{prog}: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:
        path = write_traceback(where() if where is not None else None)
        print(f"{prog}: error: unexpected {one_line(exc)} (full traceback in {path})", file=sys.stderr)
        return 1


def one_line_errors(prog: str, body: Callable[[], int], expected: tuple[type[BaseException], ...]) -> int:
    """``error_boundary`` under its former name (``expected`` adds a command's own error classes)."""
    return error_boundary(prog, body, expected)
