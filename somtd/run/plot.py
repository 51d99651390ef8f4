"""``somtd-plot``: learning curves of runs overlaid, in the style of the paper's figures 3 and 6.

    somtd-plot RUN_DIR... [--metric return|collisions|length] [--out PNG] [--smooth W] [--label NAME ...]
                          [--band iqr|minmax|none]

Each run's ``episodes.csv`` gives one value per agent and episode; a run is drawn as the mean over its agents
(one line, labelled by the run directory's name or ``--label``) with a band for the spread over agents: the
interquartile range (default) or min-max. ``--smooth W`` applies a trailing moving average of W episodes to
every agent's curve before aggregating. For ``return`` on a gridworld run, the optimum (``-shortest_path``
from ``summary.json``) is drawn dashed, as the paper's figure 3 marks -53; ``collisions`` is the paper's
figure 6.

Errors are one line ``somtd-plot: error: ...``, exit 2.
"""

from __future__ import annotations

import csv
import json
import warnings
from pathlib import Path

import numpy as np
import yaml
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from somtd import viz

METRICS = {"return": "return", "collisions": "collisions", "length": "length", "distance": "distance"}
"""``--metric`` name -> ``episodes.csv`` column."""
YLABELS = {
    "return": "Reward per episode",
    "collisions": "Collisions per episode",
    "length": "Steps per episode",
    "distance": "Distance driven per episode (m)",
}
COUNT_METRICS = ("collisions", "length")
"""Metrics that count things: their y axis gets integer ticks."""
COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f")


class PlotError(Exception):
    """Bad input to somtd-plot: one line, exit 2."""


def read_curves(run_dir: str | Path, metric: str) -> np.ndarray:
    """[A, T] values of ``metric`` per agent and episode (NaN after an agent's last episode)."""
    path = Path(run_dir) / "episodes.csv"
    if not path.is_file():
        raise PlotError(f"{run_dir}: no episodes.csv (not a run directory, or no episode finished yet)")
    col = METRICS[metric]
    per_agent: dict[int, dict[int, float]] = {}
    try:
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            if reader.fieldnames is None or col not in reader.fieldnames or "agent" not in reader.fieldnames:
                raise PlotError(f"{path}: no '{col}' column")
            for row in reader:
                per_agent.setdefault(int(row["agent"]), {})[int(row["episode"])] = float(row[col])
    except (ValueError, KeyError, csv.Error) as exc:
        raise PlotError(f"{path}: malformed episodes.csv ({exc.__class__.__name__}: {exc})") from None
    if not per_agent:
        raise PlotError(f"{path}: no episodes recorded")
    t = max(max(eps) for eps in per_agent.values())
    out = np.full((max(per_agent) + 1, t), np.nan)  # [A, T]
    for a, eps in per_agent.items():
        for ep, v in eps.items():
            out[a, ep - 1] = v
    return out[[a for a in sorted(per_agent)]]  # [A, T]


def smooth(curves: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over the last ``window`` episodes [A, T] -> [A, T] (shorter at the start)."""
    if window <= 1:
        return curves
    out = np.full_like(curves, np.nan)  # [A, T]
    for a in range(curves.shape[0]):
        x = curves[a]
        ok = ~np.isnan(x)
        c = np.concatenate(([0.0], np.cumsum(np.where(ok, x, 0.0))))  # [T+1]
        n = np.concatenate(([0], np.cumsum(ok)))  # [T+1]
        idx = np.arange(1, x.size + 1)
        lo = np.maximum(idx - window, 0)
        cnt = n[idx] - n[lo]
        with np.errstate(invalid="ignore", divide="ignore"):
            out[a] = np.where(ok & (cnt > 0), (c[idx] - c[lo]) / np.maximum(cnt, 1), np.nan)
    return out


def aggregate(curves: np.ndarray, band: str) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Mean [T] over agents and the band (lower [T], upper [T]) or None."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN episodes (agents with shorter runs)
        mean = np.nanmean(curves, axis=0)  # [T]
        if band == "none" or curves.shape[0] < 2:
            return mean, None, None
        if band == "iqr":
            return mean, np.nanpercentile(curves, 25, axis=0), np.nanpercentile(curves, 75, axis=0)
        return mean, np.nanmin(curves, axis=0), np.nanmax(curves, axis=0)


def env_name(run_dir: Path) -> str | None:
    """``env.name`` of a run (from its ``config.yaml``); None when it cannot be read."""
    try:
        data = yaml.safe_load((run_dir / "config.yaml").read_text())
    except (OSError, yaml.YAMLError, UnicodeDecodeError):
        return None
    env = data.get("env") if isinstance(data, dict) else None
    name = env.get("name", "gridworld") if isinstance(env, dict) else None
    return str(name) if name is not None else None


def _optimum(run_dir: Path) -> float | None:
    try:
        sp = json.loads((run_dir / "summary.json").read_text()).get("shortest_path")
    except (OSError, ValueError):
        return None
    return -float(sp) if isinstance(sp, int | float) else None


def plot_runs(
    run_dirs: list[str | Path],
    metric: str = "return",
    labels: list[str] | None = None,
    smooth_window: int = 1,
    band: str = "iqr",
    title: str | None = None,
    dpi: int = 100,
) -> Figure:
    """The overlay figure (one mean line + band per run, legend with the labels)."""
    if metric not in METRICS:
        raise PlotError(f"--metric: unknown {metric!r}; expected one of {', '.join(METRICS)}")
    if labels is not None and len(labels) != len(run_dirs):
        raise PlotError(f"--label: {len(labels)} labels for {len(run_dirs)} runs (give one per run, in order)")
    if smooth_window < 1:
        raise PlotError(f"--smooth: must be >= 1, got {smooth_window}")
    if band not in ("iqr", "minmax", "none"):
        raise PlotError(f"--band: expected iqr, minmax or none, got {band!r}")
    envs = {n for n in (env_name(Path(r)) for r in run_dirs) if n is not None}
    if len(envs) > 1:
        raise PlotError(
            f"the runs are of different envs ({', '.join(sorted(envs))}): their curves do not compare; "
            "plot each env's runs separately"
        )
    fig = viz.new_figure(6.0, 3.6, dpi=dpi)
    ax = fig.add_subplot(1, 1, 1)
    optima = set()
    for i, run in enumerate(run_dirs):
        run = Path(run)
        curves = smooth(read_curves(run, metric), smooth_window)  # [A, T]
        mean, lo, hi = aggregate(curves, band)  # [T]
        x = np.arange(1, mean.size + 1)
        colour = COLOURS[i % len(COLOURS)]
        name = labels[i] if labels else run.resolve().name
        n_agents = curves.shape[0]
        label = f"{name} ({n_agents} agents)" if n_agents > 1 else name
        ax.plot(x, mean, color=colour, lw=1.4, label=label)
        if lo is not None:
            ax.fill_between(x, lo, hi, color=colour, alpha=0.2, lw=0)
        if metric == "return":
            opt = _optimum(run)
            if opt is not None:
                optima.add(opt)
    for opt in sorted(optima):
        ax.axhline(opt, color="black", ls="--", lw=0.8)
        ax.annotate(f"optimum {opt:g}", (1, opt), xytext=(2, 3), textcoords="offset points", fontsize=7)
    ax.set_xlabel("Episode")
    ylabel = YLABELS[metric]
    if smooth_window > 1:
        ylabel += f" (mean of last {smooth_window})"
    ax.set_ylabel(ylabel)
    ax.grid(True, color="#dddddd", lw=0.6)
    ax.set_xlim(left=1)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    if metric in COUNT_METRICS:
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    spread = {"iqr": "IQR over agents", "minmax": "min-max over agents", "none": ""}[band]
    ax.set_title(title or (f"{metric} per episode" + (f", band: {spread}" if spread else "")), fontsize=9)
    ax.legend(fontsize=8, frameon=False)
    fig.tight_layout()
    return fig
