"""The run directory on disk: atomic writes, ``meta.json``, ``episodes.csv`` and the checkpoint writer/reader.

There is exactly one checkpoint writer/reader, and it lives here.

Run directory ``<logdir>/<run-name>/``: ``config.yaml`` (resolved config), ``meta.json`` (versions, threads,
device, times), ``agent_XXX/`` TensorBoard runs, ``episodes.csv``, ``summary.json``, ``checkpoint.pt``.
Every file is written atomically (temp file + fsync + rename), so a reader never sees half a file.
"""

from __future__ import annotations

import csv
import errno
import fcntl
import io
import os
import platform
import subprocess
import time
from pathlib import Path
from typing import Any

import gymnasium
import torch

import somtd
from somtd.config import ConfigError, normalise_config_dict
from somtd.run.faults import fault_point
from somtd.run.loop import EPISODE_COLUMNS, EpisodeRow

CHECKPOINT_VERSION = 1
"""Version of the checkpoint payload; readers refuse any other."""
CHECKPOINT_KEYS = ("config", "seeds", "value", "learner", "loop")
"""Top-level keys every checkpoint has."""
LOOP_KEYS = (
    "step",
    "env_state",
    "obs",
    "ep_return",
    "ep_length",
    "ep_collisions",
    "ep_distance",
    "episodes_done",
    "rows",
    "td_abs_sum",
    "elapsed",
)
"""Keys of a checkpoint's ``loop`` section that a resume needs."""
LOCK_FILE = ".lock"
"""The lock file of a run (or sweep) directory: holds the pid of the process that has it locked."""


class CheckpointError(ValueError):
    """A checkpoint that cannot be loaded (missing, corrupt, from another config or version): one line."""


class RunDirError(ValueError):
    """A run directory that cannot be claimed or locked (exists, in use): one line."""


def atomic_write(path: Path, data: bytes | str) -> None:
    """Write ``data`` to ``path`` through a temp file, fsync and rename: readers see the old or the new file.

    Passes the fault points ``<name>:opened|written|fsynced|renamed`` (``somtd.run.faults``).
    """
    tmp = path.with_name(path.name + ".tmp")
    mode = "wb" if isinstance(data, bytes) else "w"
    name = path.name
    with open(tmp, mode) as f:
        fault_point(f"{name}:opened")
        f.write(data)
        f.flush()
        fault_point(f"{name}:written")
        os.fsync(f.fileno())
    fault_point(f"{name}:fsynced")
    os.replace(tmp, path)
    fault_point(f"{name}:renamed")


def lock_holder(run_dir: Path) -> int | None:
    """The pid holding ``run_dir``'s lock (0 when the pid is unknown), or None when nobody holds it.

    Probes with a shared lock released at once, so a reader never blocks a run for more than that instant.
    """
    path = Path(run_dir) / LOCK_FILE
    try:
        f = open(path)  # noqa: SIM115 - closed below
    except OSError:
        return None
    with f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            text = f.read().strip()
            return int(text) if text.isdigit() else 0
        fcntl.flock(f.fileno(), fcntl.LOCK_UN)
    return None


class RunLock:
    """An exclusive ``fcntl.flock`` on ``<run dir>/.lock`` (with the holder's pid in it), held for a whole run.

    The OS drops it when the process dies (SIGKILL included), so a stale lock file never blocks a resume.
    """

    def __init__(self, run_dir: Path, file) -> None:  # noqa: ANN001 - an open file object
        """Wrap the locked open ``file`` of ``run_dir`` (use ``claim`` or ``acquire``)."""
        self.run_dir = run_dir
        self._file = file

    @classmethod
    def claim(cls, run_dir: Path) -> RunLock:
        """Create ``run_dir`` (the atomic claim of its name: ``mkdir`` fails if it exists) and lock it.

        Raises:
            RunDirError: the directory exists (another run has the name), one line.
        """
        run_dir = Path(run_dir)
        run_dir.parent.mkdir(parents=True, exist_ok=True)
        try:
            run_dir.mkdir()
        except FileExistsError:
            raise RunDirError(
                f"run directory {run_dir} already exists (pick another --run-name, or --resume it)"
            ) from None
        return cls.acquire(run_dir)

    @classmethod
    def acquire(cls, run_dir: Path, what: str = "run directory") -> RunLock:
        """Lock the existing ``run_dir`` and write this pid into its lock file.

        Raises:
            RunDirError: another process holds the lock (named by its pid), one line.
        """
        run_dir = Path(run_dir)
        f = open(run_dir / LOCK_FILE, "a+")  # noqa: SIM115 - held for the run
        for attempt in range(20):  # a reader's probe holds a shared lock for an instant: retry briefly
            try:
                fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except OSError as exc:
                if exc.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK) or attempt == 19:
                    f.seek(0)
                    text = f.read().strip()
                    f.close()
                    pid = text if text.isdigit() else "unknown"
                    raise RunDirError(f"{what} {run_dir} is in use by another process (pid {pid})") from None
                time.sleep(0.01)
        f.seek(0)
        f.truncate()
        f.write(str(os.getpid()))
        f.flush()
        return cls(run_dir, f)

    def release(self) -> None:
        """Drop the lock (the lock file stays, empty)."""
        if self._file is None:
            return
        try:
            self._file.truncate(0)
            fcntl.flock(self._file.fileno(), fcntl.LOCK_UN)
        finally:
            self._file.close()
            self._file = None


def git_commit() -> str | None:
    """The git commit of the somtd source tree, or None outside a git checkout."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def versions() -> dict[str, Any]:
    """Versions of somtd, torch, gymnasium and Python, for ``meta.json``."""
    return {
        "somtd": somtd.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "python": platform.python_version(),
    }


def episodes_csv(rows: list[EpisodeRow]) -> str:
    """``episodes.csv`` text: the header ``EPISODE_COLUMNS`` and one line per finished episode."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(EPISODE_COLUMNS)
    w.writerows(rows)
    return buf.getvalue()


def save_checkpoint(path: Path, payload: dict[str, Any]) -> None:
    """Write a checkpoint payload (tensors and plain containers) atomically, stamped with its version."""
    buf = io.BytesIO()
    torch.save({"version": CHECKPOINT_VERSION, "somtd": somtd.__version__, **payload}, buf)
    atomic_write(path, buf.getvalue())


EXTENDABLE_KEYS = ("episodes", "steps")
"""Top-level budget keys that ``--resume RUN --set episodes=N`` may raise: a checkpoint matches a config that
differs from its own only there."""


def _without_budget(d: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in d.items() if k not in EXTENDABLE_KEYS}


def read_checkpoint(path: Path, config: dict[str, Any], map_location: Any = "cpu") -> dict[str, Any]:
    """The payload of checkpoint ``path``, checked against the solo ``config`` dict it must have been written for.

    Loads safely (``torch.load(..., weights_only=True)``: tensors and containers, no pickled code). Every
    problem raises ``CheckpointError`` with one line naming the file.
    """
    if not path.is_file():
        raise CheckpointError(f"{path}: no checkpoint (was the run started?)")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:  # corrupt file: zip, pickle and unpickler errors all land here
        raise CheckpointError(f"{path}: cannot read checkpoint ({exc.__class__.__name__})") from None
    if not isinstance(payload, dict) or payload.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(f"{path}: not a somtd checkpoint of version {CHECKPOINT_VERSION}")
    try:  # a 0.1 checkpoint holds its config in the old layout: compare what both configs mean
        written = normalise_config_dict(payload.get("config") or {})
    except ConfigError as exc:
        raise CheckpointError(f"{path}: checkpoint config is not readable ({exc})") from None
    if _without_budget(written) != _without_budget(normalise_config_dict(config)):
        raise CheckpointError(f"{path}: checkpoint was written for a different config")
    if not isinstance(payload.get("value"), dict):
        raise CheckpointError(f"{path}: checkpoint has no value function")
    missing = [k for k in CHECKPOINT_KEYS if k not in payload]
    loop = payload.get("loop")
    if isinstance(loop, dict):
        missing += [f"loop.{k}" for k in LOOP_KEYS if k not in loop]
    elif "loop" not in missing:
        missing.append("loop")
    if missing:
        raise CheckpointError(f"{path}: checkpoint lacks {', '.join(missing)} (truncated or from another tool)")
    return payload


__all__ = [
    "CHECKPOINT_KEYS",
    "CHECKPOINT_VERSION",
    "LOCK_FILE",
    "LOOP_KEYS",
    "CheckpointError",
    "RunDirError",
    "RunLock",
    "atomic_write",
    "episodes_csv",
    "git_commit",
    "lock_holder",
    "read_checkpoint",
    "save_checkpoint",
    "versions",
]
