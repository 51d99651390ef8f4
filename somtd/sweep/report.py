"""A sweep's outputs: ``sweep.csv``, the members' ``episodes.csv``, the ranking and table, ``best.yaml``.

``sweep.csv`` has one row per member; ``ConfigStats`` is the objective of one configuration over its seeds.

Every file is written atomically (``somtd.run.rundir.atomic_write``). A resumed ``--search`` keeps the earlier
lines of its csv files (``prior``) ahead of this process's.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import statistics
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from somtd.config import dump_config
from somtd.run.loop import EPISODE_COLUMNS
from somtd.run.metrics import SUMMARY_METRICS
from somtd.run.rundir import atomic_write, episodes_csv
from somtd.sweep.members import MemberResult, Objective
from somtd.sweep.space import member_config


def _fmt(v: Any) -> Any:
    return "" if v is None else v


def sweep_csv(results: list[MemberResult], keys: list[str]) -> str:
    """``sweep.csv`` text, one row per member.

    Columns: member, trial, seed, the swept keys, objective, status, the summary metrics, episodes.
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["member", "trial", "seed", *keys, "objective", "status", *SUMMARY_METRICS, "episodes"])
    for r in results:
        m, s = r.member, r.summary or {}
        w.writerow(
            [m.index, m.trial, m.cfg.seed, *(m.params.get(k) for k in keys), _fmt(r.objective), r.status]
            + [_fmt(s.get(x)) for x in SUMMARY_METRICS]
            + [len(r.rows)]
        )
    return buf.getvalue()


def member_episodes_csv(results: list[MemberResult]) -> str:
    """The sweep's ``episodes.csv`` text: every member's episodes, the member number in the first column."""
    rows = [row._replace(agent=r.member.index) for r in results for row in r.rows]
    _, body = episodes_csv(rows).split("\n", 1)
    return ",".join(["member", *EPISODE_COLUMNS[1:]]) + "\n" + body


def write_outputs(sweep_dir: Path, results: list[MemberResult], keys: list[str], prior: dict[str, list[str]]) -> None:
    """Write ``sweep.csv`` and ``episodes.csv``: the ``prior`` lines, then ``results``.

    ``prior`` maps a file name to its csv lines without the header, from an earlier run into this directory.
    """
    for fname, text in (("sweep.csv", sweep_csv(results, keys)), ("episodes.csv", member_episodes_csv(results))):
        head, *rows = text.splitlines()
        atomic_write(sweep_dir / fname, "\n".join([head, *prior.get(fname, []), *rows]) + "\n")


@dataclass
class ConfigStats:
    """The objective of one configuration over its seeds."""

    trial: int
    """Grid configuration index, or Optuna trial number."""
    params: dict[str, Any]
    """The swept keys and their values."""
    values: list[float]
    """Scored objectives of the finished seeds."""
    failed: int = 0
    """Seeds that failed."""
    interrupted: int = 0
    """Seeds stopped by Ctrl-C (not in ``values``)."""

    @property
    def mean(self) -> float | None:
        """Mean over the finished seeds; None without any."""
        return sum(self.values) / len(self.values) if self.values else None

    @property
    def std(self) -> float | None:
        """Sample standard deviation over the finished seeds (0 for one, NaN with an infinite value)."""
        if len(self.values) < 2:
            return 0.0 if self.values else None
        if not all(math.isfinite(v) for v in self.values):
            return math.nan
        return statistics.stdev(self.values)


def config_stats(results: list[MemberResult]) -> list[ConfigStats]:
    """The statistics of each configuration (trial) of ``results``, in first-seen order."""
    by_trial: dict[int, ConfigStats] = {}
    for r in results:
        m = r.member
        st = by_trial.setdefault(m.trial, ConfigStats(m.trial, m.params, []))
        if r.status == "interrupted":
            st.interrupted += 1
            continue
        st.failed += r.status == "failed"
        st.values.append(float(r.objective))
    return list(by_trial.values())


def rank(stats: list[ConfigStats], objective: Objective) -> list[ConfigStats]:
    """Best first by the mean objective; configurations with no finished seed last (ties: trial order)."""
    sign = 1.0 if objective.direction == "minimize" else -1.0
    return sorted(stats, key=lambda s: (s.mean is None or s.interrupted > 0, sign * (s.mean or 0.0), s.trial))


def _short(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def format_table(ranked: list[ConfigStats], keys: list[str], objective: Objective, top: int = 20) -> str:
    """The printed table of the ``top`` configurations of ``ranked``.

    Columns: rank, trial, the swept keys, seeds, failed, the objective's mean and std.
    """
    head = ["rank", "trial", *keys, "seeds", "failed", f"{objective.name} mean", "std"]
    lines = []
    for i, s in enumerate(ranked[:top], start=1):
        mean = "-" if s.mean is None else f"{s.mean:.3f}"
        std = "-" if s.std is None else f"{s.std:.3f}"
        n = f"{len(s.values)}" + (f"+{s.interrupted}i" if s.interrupted else "")
        vals = [_short(s.params.get(k)) for k in keys]
        lines.append([str(i), str(s.trial), *vals, n, str(s.failed), mean, std])
    widths = [max(len(h), *(len(row[c]) for row in lines)) if lines else len(h) for c, h in enumerate(head)]
    out = ["  ".join(h.rjust(w) for h, w in zip(head, widths, strict=True))]
    out += ["  ".join(v.rjust(w) for v, w in zip(row, widths, strict=True)) for row in lines]
    if len(ranked) > top:
        out.append(f"({len(ranked) - top} more configurations in sweep.csv)")
    return "\n".join(out)


def best_yaml(base: dict[str, Any], best: ConfigStats, seeds: int, objective: Objective, command: str) -> str:
    """``best.yaml``: the best configuration as a ``somtd-train`` config with ``agents`` = the sweep's seeds.

    Comments at the top name its mean, std, trial and the sweep command.
    """
    cfg = member_config(base, best.params)
    cfg = dataclasses.replace(cfg, seed=cfg.seed, agents=seeds)
    params = ", ".join(f"{k}={v}" for k, v in best.params.items())
    head = (
        f"# Best configuration of a somtd-sweep by mean {objective.name} ({objective.direction}) over "
        f"{seeds} seed(s):\n#   {params}\n#   mean {best.mean:.6g}, std {best.std:.6g}, trial {best.trial}\n"
        f"# Sweep: {command}\n# Run: somtd-train --config best.yaml  (agents = the sweep's seeds)\n"
    )
    return head + dump_config(cfg)


def write_best(
    sweep_dir: Path, base: dict[str, Any], best: ConfigStats, seeds: int, objective: Objective, command: str
) -> None:
    """Write ``best.yaml`` (``best_yaml``) into the sweep directory."""
    atomic_write(sweep_dir / "best.yaml", best_yaml(base, best, seeds, objective, command))


__all__ = [
    "ConfigStats",
    "best_yaml",
    "config_stats",
    "format_table",
    "member_episodes_csv",
    "rank",
    "sweep_csv",
    "write_best",
    "write_outputs",
]
