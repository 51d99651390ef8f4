"""The run directory on disk: atomic writes, ``meta.json``, ``episodes.csv`` and the one checkpoint
writer/reader.

Run directory ``<logdir>/<run-name>/``: ``config.yaml`` (resolved config), ``meta.json`` (versions, threads,
device, times), ``agent_XXX/`` TensorBoard runs, ``episodes.csv``, ``summary.json``, ``checkpoint.pt``.
Every file is written atomically (temp file + fsync + rename), so a reader never sees half a file.
"""

from __future__ import annotations

import csv
import io
import os
import platform
import subprocess
from pathlib import Path
from typing import Any

import torch

import somtd
from somtd.run.loop import EPISODE_COLUMNS, EpisodeRow

CHECKPOINT_VERSION = 1
"""Version of the checkpoint payload; readers refuse any other."""


class CheckpointError(ValueError):
    """A checkpoint that cannot be loaded (missing, corrupt, from another config or version): one line."""


def atomic_write(path: Path, data: bytes | str) -> None:
    """Write ``data`` to ``path`` through a temp file, fsync and rename: readers see the old or the new file."""
    tmp = path.with_name(path.name + ".tmp")
    mode = "wb" if isinstance(data, bytes) else "w"
    with open(tmp, mode) as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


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
    import gymnasium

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
    if payload.get("config") != config:
        raise CheckpointError(f"{path}: checkpoint was written for a different config")
    if not isinstance(payload.get("value"), dict):
        raise CheckpointError(f"{path}: checkpoint has no value function")
    return payload


__all__ = [
    "CHECKPOINT_VERSION",
    "CheckpointError",
    "atomic_write",
    "episodes_csv",
    "git_commit",
    "read_checkpoint",
    "save_checkpoint",
    "versions",
]
