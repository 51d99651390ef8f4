"""The baselines of issue 15: tile coding and Sarsa(lambda) side by side with the SOM; raw JSON -> baselines.md.

``--protocol book``: Sutton & Barto (2018) figure 12.10's MountainCar protocol for tiles + Sarsa(lambda) with
replacing traces (configs/mountaincar_tiles.yaml): no 200-step cap (env.max_steps 100000), mean steps per
episode over the first 50 episodes, averaged over 100 runs = 100 agents of one population (seeds 1000-1099).
The book's figure reads about 184 at alpha x 8 = 1.2 between its lambda = .92 (~181) and .84 (~194) curves.

``--protocol grid``: the table's cells, value function (table, tiles, som) x learner (td0_model, qlearning,
sarsa) x task (MountainCar, CartPole, Acrobot, the gridworld), each cell one population of 20 agents on the
held-out seeds 1000-1019 trained by ``run_training``: the control tasks measure the greedy evaluation return
(``eval_return100``, median [IQR], solved counts), the gridworld the paper's episodes to the optimal return and
greedy paths (docs/results/gridworld.md). Base configs: ``cell_spec``. Each finished cell is merged into
docs/results/baselines_raw_grid.json at once (the others kept), so ``--tasks/--values/--learners`` rerun a row.

Every run writes docs/results/baselines_raw_<protocol>.json (a meta block, per-agent numbers, memory in floats
per agent, wall time); ``--tables-only`` regenerates docs/results/baselines.md from the committed raw JSON.
Tiles settings (configs/*_tiles.yaml) were tuned on seeds below 1000 only.

    .venv/bin/python scripts/reproduce_baselines.py --protocol book
    .venv/bin/python scripts/reproduce_baselines.py --protocol grid
    .venv/bin/python scripts/reproduce_baselines.py --protocol grid --tasks cartpole --values som
    .venv/bin/python scripts/reproduce_baselines.py --tables-only
"""

from __future__ import annotations

import argparse
import fcntl
import json
import math
import platform
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
BOOK_FIGURE = 184.0
"""Figure 12.10 at alpha x 8 = 1.2: lambda .92 reads ~181, lambda .84 ~194; lambda 0.9 interpolates to ~184."""
BOOK_TOLERANCE = 0.10
VALUES = ("table", "tiles", "som")
LEARNERS = ("td0_model", "qlearning", "sarsa")
TASKS = ("mountaincar", "cartpole", "acrobot", "gridworld")
SEED0 = 1000


def _meta(overrides: list[str]) -> dict:
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    return {
        "commit": commit,
        "torch": torch.__version__,
        "python": platform.python_version(),
        "threads": torch.get_num_threads(),
        "overrides": overrides,
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }


def _train(config: str, overrides: list[str]):
    from somtd.config import load_config
    from somtd.population import build_population, solo_configs
    from somtd.run.loop import initial_loop_state, train_steps

    cfg = load_config(config, [*overrides, "logging.tensorboard=false"])
    t0 = time.perf_counter()
    pop = build_population(solo_configs(cfg))
    ls = train_steps(pop, initial_loop_state(pop))
    return pop, ls, time.perf_counter() - t0


def run_book(agents: int) -> dict:
    """Figure 12.10's protocol: mean steps of the first 50 episodes per agent, over ``agents`` runs."""
    overrides = ["episodes=50", f"agents={agents}", f"seed={SEED0}", "env.max_steps=100000"]
    pop, ls, wall = _train(str(ROOT / "configs" / "mountaincar_tiles.yaml"), overrides)
    per_agent = [statistics.mean(r.length for r in ls.rows if r.agent == k) for k in range(agents)]
    mean = statistics.mean(per_agent)
    sem = statistics.stdev(per_agent) / math.sqrt(agents) if agents > 1 else 0.0
    return {
        "meta": _meta(overrides),
        "config": "configs/mountaincar_tiles.yaml",
        "measure": "mean steps per episode over the first 50 episodes",
        "book_figure_12_10": BOOK_FIGURE,
        "mean": mean,
        "sem": sem,
        "relative_error": (mean - BOOK_FIGURE) / BOOK_FIGURE,
        "within_10_percent": abs(mean - BOOK_FIGURE) <= BOOK_TOLERANCE * BOOK_FIGURE,
        "per_agent": per_agent,
        "failed": [bool(f) for f in (ls.failed.tolist() if ls.failed is not None else [False] * agents)],
        "floats_per_agent": pop.value.num_parameters(),
        "wall_s": wall,
    }


BUDGET_KEYS = ("steps", "episodes", "env.num_envs", "env.max_steps", "logging.eval_episodes")
"""Keys a tiles cell copies from the task's SOM config, so both rows train and evaluate on the same budget."""


def _budget(cfg) -> list[str]:
    """The ``BUDGET_KEYS`` of a loaded config as overrides."""
    out = []
    for key in BUDGET_KEYS:
        obj = cfg
        for part in key.split("."):
            obj = getattr(obj, part)
        out.append(f"{key}={obj}")
    return out


def cell_spec(task: str, value: str) -> tuple[Path, list[str]] | str:
    """(config, overrides) of the (task, value) row's base, or why the value function does not fit the task.

    The SOM rows read the task's own config (configs/<task>.yaml); the tiles rows of a control task read
    configs/<task>_tiles.yaml with the SOM config's budget (``BUDGET_KEYS``); the gridworld's tiles row is
    configs/gridworld.yaml with ``agent.value=tiles``; the table fits the gridworld only.
    """
    from somtd.config import load_config

    base = ROOT / "configs" / f"{task}.yaml"
    if value == "som":
        return base, []
    if task == "gridworld":
        if value == "table":
            return ROOT / "configs" / "gridworld_table.yaml", []
        return base, ["agent.value=tiles", *GRID_TILES]
    if value == "table":
        return "n/a: a look-up table needs discrete states (the env has continuous observations)"
    return ROOT / "configs" / f"{task}_tiles.yaml", [*_budget(load_config(str(base), [])), *TILES_GRID.get(task, ())]


TILES_GRID = {"mountaincar": ("agent.tiles.alpha=0.6",)}
"""Tiles overrides of the grid: mountaincar_tiles.yaml is the book's setting (E = 1, alpha 1.2); with the SOM
config's E = 8 envs the eight envs' trace steps add up and alpha 1.2 diverges to the 200-step cap, so the grid
uses alpha 0.6, the best of {0.3, 0.6, 1.2} on seeds 0-1 at E = 8 and 40k steps."""
GRID_TILES = ("agent.tiles.per_dim=17",)
"""The gridworld's tiles: 8 tilings of 17 x 17 tiles over the 17 x 17 maze (a tile a cell wide; the
offsets make neighbouring cells share tiles), alpha 0.5 (the default); no separate config."""


def _per_agent_summary(a: dict) -> dict:
    keys = ("seed", "episodes", "total_steps", "eval_return100", "solved_step", "failed")
    keys += ("episodes_to_optimal", "greedy_length", "shortest_path")
    return {k: a.get(k) for k in keys}


def run_cell(task: str, value: str, learner: str, seeds: int, num_envs: int | None) -> dict:
    """One (task, value, learner) cell: ``seeds`` agents from seed 1000 as one population, via run_training."""
    from somtd.config import ConfigError, load_config
    from somtd.population import build_population, solo_configs
    from somtd.run.training import run_training

    cell: dict = {"task": task, "value": value, "learner": learner}
    spec = cell_spec(task, value)
    if isinstance(spec, str):
        return {**cell, "status": spec}
    config, extra = spec
    ov = [*extra, f"agent.learner={learner}", f"agents={seeds}", f"seed={SEED0}"]
    if num_envs is not None:
        ov.append(f"env.num_envs={num_envs}")
    blob = subprocess.run(["git", "hash-object", str(config)], cwd=ROOT, capture_output=True, text=True).stdout
    cell.update(config=str(config.relative_to(ROOT)), config_blob=blob.strip(), overrides=ov)
    try:
        cfg = load_config(str(config), [*ov, "logging.tensorboard=false", "logging.image_every=0"])
        t0 = time.perf_counter()
        pop = build_population(solo_configs(cfg))
        with tempfile.TemporaryDirectory() as tmp:
            res = run_training(cfg, Path(tmp) / "run", progress=False, pop=pop)
        wall = time.perf_counter() - t0
    except (ConfigError, ValueError) as exc:
        return {**cell, "status": f"n/a: {exc}"}
    agents = [_per_agent_summary(a) for a in res.summary["agents"]]
    cell.update(
        status="ok",
        meta=_meta(ov),
        reward_threshold=getattr(pop.env, "reward_threshold", None),
        num_envs=int(cfg.env.num_envs),
        floats_per_agent=pop.value.num_parameters(),
        wall_s=wall,
        agents=agents,
    )
    return cell


def _key(c: dict) -> tuple[str, str, str]:
    return c["task"], c["value"], c["learner"]


def run_grid(tasks: list[str], values: list[str], learners: list[str], seeds: int, num_envs: int | None) -> None:
    """Run the cells and merge each into baselines_raw_grid.json as it finishes (other cells are kept)."""
    path = RESULTS / "baselines_raw_grid.json"
    for task in tasks:
        for value in values:
            for learner in learners:
                cell = run_cell(task, value, learner, seeds, num_envs)
                with open(Path(tempfile.gettempdir()) / "somtd_baselines_grid.lock", "w") as lock:  # rows in parallel
                    fcntl.flock(lock, fcntl.LOCK_EX)
                    raw = json.loads(path.read_text()) if path.exists() else {"seeds": [], "cells": []}
                    raw["seeds"] = list(range(SEED0, SEED0 + seeds))
                    raw["cells"] = sorted([c for c in raw["cells"] if _key(c) != _key(cell)] + [cell], key=_order)
                    tmp = path.with_suffix(".tmp")
                    tmp.write_text(json.dumps(raw, indent=1) + "\n")
                    tmp.replace(path)
                wall = f"{cell['wall_s']:.0f} s" if "wall_s" in cell else ""
                print(f"{task} {value} {learner}: {cell['status'][:60]} {wall}", flush=True)


def _order(c: dict) -> tuple[int, int, int]:
    return TASKS.index(c["task"]), VALUES.index(c["value"]), LEARNERS.index(c["learner"])


def quartiles(xs: list[float]) -> tuple[float, float, float]:
    """Lower quartile, median, upper quartile (inclusive method, as scripts/results_tables.py)."""
    if len(xs) == 1:
        return xs[0], xs[0], xs[0]
    q = statistics.quantiles(xs, n=4, method="inclusive")
    return q[0], statistics.median(xs), q[2]


def cell_figures(c: dict) -> dict:
    """The figures of one ran cell: control tasks eval_return100 quartiles and solved counts; the gridworld
    episodes to the optimal return (never: episodes + 1) and greedy paths that are shortest."""
    agents = c["agents"]
    out = {"n": len(agents), "failed": sum(bool(a["failed"]) for a in agents)}
    if c["task"] == "gridworld":
        never = max(a["episodes"] for a in agents) + 1
        eto = [float(a["episodes_to_optimal"] or never) for a in agents]
        out["q1"], out["median"], out["q3"] = quartiles(eto)
        out["reached"] = sum(a["episodes_to_optimal"] is not None for a in agents)
        out["greedy_optimal"] = sum(a["greedy_length"] == a["shortest_path"] for a in agents)
        return out
    ev = [a["eval_return100"] for a in agents]
    out["q1"], out["median"], out["q3"] = quartiles(ev)
    out["solved"] = sum(e >= c["reward_threshold"] for e in ev)
    out["solved_training"] = sum(a["solved_step"] is not None for a in agents)
    return out


def _cell_text(c: dict | None) -> str:
    if c is None:
        return "not run"
    if c["status"] != "ok":
        return "n/a" if c["status"].startswith("n/a") else c["status"]
    f = cell_figures(c)
    n = f["n"]
    fails = f", {f['failed']} failed" if f["failed"] else ""
    if c["task"] == "gridworld":
        core = (
            f"{f['median']:g} [{f['q1']:g}-{f['q3']:g}] episodes, reached {f['reached']}/{n}, "
            f"greedy optimal {f['greedy_optimal']}/{n}"
        )
    else:
        core = f"{f['median']:.1f} [{f['q1']:.1f}, {f['q3']:.1f}], solved {f['solved']}/{n}"
    stale = " (stale config)" if _stale(c) else ""
    return f"{core}{fails}<br>{c['floats_per_agent']} floats, {c['wall_s']:.0f} s{stale}"


def _blob(config: str) -> str:
    """The git blob hash of a config file as it is now."""
    return subprocess.run(["git", "hash-object", config], cwd=ROOT, capture_output=True, text=True).stdout.strip()


def _settings(text: str) -> dict:
    """The loaded settings of a config file's text (comments and layout do not count)."""
    from somtd.config import config_to_dict, load_config

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "config.yaml"
        path.write_text(text)
        return config_to_dict(load_config(str(path), []))


def _stale(c: dict) -> bool:
    """Whether a cell ran on a config whose settings have changed since (comment edits do not count; cells
    from before blobs were recorded: no). A blob git no longer has counts as changed unless it is the same."""
    blob = c.get("config_blob")
    if not blob or blob == _blob(c["config"]):
        return False
    old = subprocess.run(["git", "cat-file", "blob", blob], cwd=ROOT, capture_output=True, text=True)
    if old.returncode != 0:
        return True
    return _settings(old.stdout) != _settings((ROOT / c["config"]).read_text())


TASK_HEAD = {
    "mountaincar": "MountainCar (40k steps)",
    "cartpole": "CartPole (50k steps)",
    "acrobot": "Acrobot (50k steps)",
    "gridworld": "gridworld paper17 (100 episodes)",
}
LEARNER_NAME = {"td0_model": "TD(0) with a model", "qlearning": "Q-learning", "sarsa": "Sarsa(lambda)"}


def _mwu(a: list[float], b: list[float]) -> float | None:
    """Two-sided Mann-Whitney U p-value; None without scipy."""
    try:
        from scipy.stats import mannwhitneyu
    except ImportError:
        return None
    if a == b or len(set(a + b)) == 1:
        return 1.0
    return float(mannwhitneyu(a, b, alternative="two-sided").pvalue)


def _samples(c: dict) -> list[float]:
    """Per-agent figure of a cell, oriented so that larger is better (returns; minus episodes to optimal)."""
    if c["task"] == "gridworld":
        never = max(a["episodes"] for a in c["agents"]) + 1
        return [-float(a["episodes_to_optimal"] or never) for a in c["agents"]]
    return [float(a["eval_return100"]) for a in c["agents"]]


def som_vs_tiles(cells: list[dict]) -> list[dict]:
    """Per (learner, task) with both a SOM and a tiles cell: which is better (median, Mann-Whitney p < 0.05).

    Cells on a stale config (``_stale``) are left out: they no longer say what the shipped config does.
    """
    ok = {_key(c): c for c in cells if c.get("status") == "ok" and not _stale(c)}
    out = []
    for le in LEARNERS:
        for t in TASKS:
            som, tiles = ok.get((t, "som", le)), ok.get((t, "tiles", le))
            if som is None or tiles is None:
                continue
            a, b = _samples(som), _samples(tiles)
            p = _mwu(a, b)
            diff = statistics.median(a) - statistics.median(b)
            winner = "som" if diff > 0 else "tiles" if diff < 0 else "tie"
            significant = p is not None and p < 0.05 and winner != "tie"
            out.append(
                {
                    "learner": le,
                    "task": t,
                    "winner": winner if significant else "no clear winner",
                    "p": p,
                    "som_floats": som["floats_per_agent"],
                    "tiles_floats": tiles["floats_per_agent"],
                }
            )
    return out


def best_lines(cells: list[dict]) -> list[str]:
    """Per task the best SOM cell against the best tiles cell, each over its learners (median figure)."""
    ok = [c for c in cells if c.get("status") == "ok" and not _stale(c)]
    out = []
    for t in TASKS:
        best = {}
        for v in ("som", "tiles"):
            mine = [c for c in ok if c["task"] == t and c["value"] == v]
            if mine:
                best[v] = max(mine, key=lambda c: statistics.median(_samples(c)))
        if len(best) < 2:
            continue
        som, tiles = best["som"], best["tiles"]
        a, b = _samples(som), _samples(tiles)
        p = _mwu(a, b)
        diff = statistics.median(a) - statistics.median(b)
        who = "the SOM" if diff > 0 else "tiles" if diff < 0 else "neither"
        clear = p is not None and p < 0.05 and diff != 0
        verdict = f"{who} is better" if clear else f"{who} has the better median, not significantly"
        sig = "" if p is None else f" (Mann-Whitney p = {p:.2g})"

        def fig(x: list[float], task: str = t) -> str:
            m = statistics.median(x)
            return f"{-m:g} episodes" if task == "gridworld" else f"{m:.1f}"

        out.append(
            f"- {t}: SOM + {LEARNER_NAME[som['learner']]} ({fig(a)}) against tiles + "
            f"{LEARNER_NAME[tiles['learner']]} ({fig(b)}): {verdict}{sig}; {som['floats_per_agent']} against "
            f"{tiles['floats_per_agent']} floats."
        )
    if out:
        out = [
            "Each value function with its own best learner (the tiles settings were tuned for Sarsa(lambda), "
            "the SOM configs for TD(0) with a model; medians as in the table, the gridworld's in episodes):",
            "",
            *out,
            "",
        ]
    return out


def grid_section(g: dict) -> list[str]:
    """The value x learner table, its reading and the cells that did not run, from the raw grid JSON."""
    cells = g["cells"]
    by = {_key(c): c for c in cells}
    seeds = g["seeds"]
    lines = [
        f"Every cell is one population of {len(seeds)} agents, seeds {seeds[0]}-{seeds[-1]} (held out: the SOM "
        "configs and the tiles settings were tuned on seeds below 1000; agent k uses seed 1000 + k), trained by "
        "`run_training` as `somtd-train` does. Control tasks: the greedy evaluation return "
        "(`eval_return100`, 100 greedy episodes on fresh seeds after training) as median [IQR] over the agents, "
        "and *solved* = agents whose `eval_return100` reaches the env's `reward_threshold` (MountainCar -110, "
        "CartPole 475, Acrobot -100), within the SOM config's step budget (E = 8 envs per agent). Gridworld: "
        "the paper's measure as in [gridworld.md](gridworld.md), episodes to the first optimal return, median "
        "[IQR] (never = 101), how many reached it, and how many greedy paths after training are shortest. "
        "Under each cell: the value function's floats per agent and the cell's wall time (20 agents together, "
        "one thread, this 2-core machine shared with other jobs).",
        "",
        "| value | learner | " + " | ".join(TASK_HEAD[t] for t in TASKS) + " |",
        "| --- | --- |" + " --- |" * len(TASKS),
    ]
    for v in VALUES:
        for le in LEARNERS:
            row = ["n/a" if v == "table" and t != "gridworld" else _cell_text(by.get((t, v, le))) for t in TASKS]
            lines.append(f"| {v} | {LEARNER_NAME[le]} | " + " | ".join(row) + " |")
    lines += ["", "### SOM against tiles under the same learner", ""]
    lines += ["Cells on a stale config are not compared.", ""]
    cmp = som_vs_tiles(cells)
    if cmp:
        lines += ["| learner | task | better (median, Mann-Whitney p < 0.05) | p | SOM floats | tiles floats |"]
        lines += ["| --- | --- | --- | --- | --- | --- |"]
        for r in cmp:
            p = "-" if r["p"] is None else f"{r['p']:.2g}"
            lines.append(
                f"| {LEARNER_NAME[r['learner']]} | {r['task']} | {r['winner']} | {p} | {r['som_floats']} "
                f"| {r['tiles_floats']} |"
            )
        lines.append("")
        for le in LEARNERS:
            mine = [r for r in cmp if r["learner"] == le]
            if not mine:
                continue
            wins = [r["task"] for r in mine if r["winner"] == "som"]
            losses = [r["task"] for r in mine if r["winner"] == "tiles"]
            smaller = [r["task"] for r in mine if r["winner"] == "som" and r["som_floats"] < r["tiles_floats"]]
            verdict = "yes" if len(wins) >= 2 and len(smaller) == len(wins) else "no"
            lines.append(
                f"- {LEARNER_NAME[le]}: the SOM beats tiles on {len(wins)} of {len(mine)} tasks "
                f"({', '.join(wins) or 'none'}), with fewer floats on {len(smaller)} of them; tiles beat the SOM "
                f"on {', '.join(losses) or 'none'}. Goal (beats tiles on at least two tasks with less memory): "
                f"**{verdict}**."
            )
        lines.append("")
        lines += best_lines(cells)
    else:
        lines += ["No task has both a SOM and a tiles cell on current configs yet.", ""]
    missing = [c for c in cells if c.get("status") != "ok" and not c["status"].startswith("n/a: a look-up")]
    notes = [f"- {c['task']} {c['value']} {c['learner']}: {c['status']}" for c in missing]
    fits = [(t, v, le) for t in TASKS for v in VALUES for le in LEARNERS if v != "table" or t == "gridworld"]
    notrun = [" ".join(k) for k in fits if k not in by]
    if notrun:
        notes.append(f"- not run yet: {', '.join(notrun)}")
    if notes:
        lines += ["Cells that did not run:", "", *notes, ""]
    lines += [
        "*n/a*: a look-up table needs discrete states, which the control tasks do not have. Base configs: "
        "SOM rows `configs/<task>.yaml` (MountainCar, CartPole, Acrobot, gridworld), tiles rows "
        "`configs/<task>_tiles.yaml` with the SOM config's budget (`steps`, `episodes`, `env.num_envs`, "
        "`env.max_steps`, `logging.eval_episodes`), the gridworld's tiles row `configs/gridworld.yaml` with "
        "`agent.value=tiles agent.tiles.per_dim=17`, the table row `configs/gridworld_table.yaml`; each cell "
        "sets only `agent.learner`. Every cell's config, overrides and commit are in "
        "[`baselines_raw_grid.json`](baselines_raw_grid.json). The tiles settings (tilings, tiles per "
        "dimension, hash size, alpha) were chosen for Sarsa(lambda) on seeds below 1000 (alpha: the best of "
        "three values on two seeds) and are used unchanged under TD(0) and Q-learning; the SOM rows use the "
        "SOM configs as they were when the cell ran (`config_blob` in the JSON; *stale config* marks a "
        "cell whose config's settings have changed since). Wall times were measured "
        "with several cells and other engineers' jobs sharing the 2 cores: compare them within a column only "
        "roughly.",
        "",
    ]
    return lines


def tables() -> str:
    """docs/results/baselines.md from the raw JSON files present."""
    lines = ["# Baselines: tile coding and Sarsa(lambda) beside the SOM (issue 15)", ""]
    lines.append("Generated by `scripts/reproduce_baselines.py --tables-only` from the raw JSON next to this file.")
    lines.append("")
    book = RESULTS / "baselines_raw_book.json"
    if book.exists():
        b = json.loads(book.read_text())
        lines += [
            "## MountainCar, the book's protocol (Sutton & Barto 2018, figure 12.10)",
            "",
            "Tiles (8 tilings of 8x8) + Sarsa(lambda = 0.9, replacing traces), alpha x 8 = 1.2, zero initial "
            "values, epsilon 0, no 200-step cap; mean steps per episode over the first 50 episodes, "
            f"{len(b['per_agent'])} runs (seeds {SEED0}-{SEED0 + len(b['per_agent']) - 1}, one population).",
            "",
            "| measure | somtd | book (fig. 12.10) | difference | floats per agent | wall time |",
            "| --- | --- | --- | --- | --- | --- |",
            f"| steps per episode, first 50 | {b['mean']:.1f} +- {b['sem']:.1f} | ~{b['book_figure_12_10']:.0f} | "
            f"{100 * b['relative_error']:+.1f}% | {b['floats_per_agent']} | {b['wall_s']:.0f} s |",
            "",
            "The book's value is read off figure 12.10: at alpha x 8 = 1.2 the lambda = .92 curve is at about "
            "181 and the lambda = .84 curve at about 194; lambda = 0.9 interpolates to about 184. "
            f"Within 10%: {'yes' if b['within_10_percent'] else 'NO'}.",
            "",
        ]
    grid = RESULTS / "baselines_raw_grid.json"
    lines += ["## Value function x learner", ""]
    if grid.exists():
        lines += grid_section(json.loads(grid.read_text()))
    else:
        lines += ["Not run yet: `scripts/reproduce_baselines.py --protocol grid` fills this section in.", ""]
    return "\n".join(lines)


def main() -> None:
    """Parse the arguments, run, write the raw JSON and the table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--protocol", choices=("book", "grid"), default="book")
    p.add_argument("--agents", type=int, default=100, help="runs of the book protocol (default 100)")
    p.add_argument("--seeds", type=int, default=20, help="held-out seeds per grid cell (default 20)")
    p.add_argument("--tasks", nargs="+", default=list(TASKS), choices=TASKS)
    p.add_argument("--values", nargs="+", default=list(VALUES), choices=VALUES, help="grid rows to (re)run")
    p.add_argument("--learners", nargs="+", default=list(LEARNERS), choices=LEARNERS, help="grid rows to (re)run")
    p.add_argument("--num-envs", type=int, default=None, help="override env.num_envs of every grid cell")
    p.add_argument("--tables-only", action="store_true", help="only regenerate baselines.md from the raw JSON")
    args = p.parse_args()
    torch.set_num_threads(1)
    if not args.tables_only and args.protocol == "book":
        raw = run_book(args.agents)
        (RESULTS / "baselines_raw_book.json").write_text(json.dumps(raw, indent=1) + "\n")
    elif not args.tables_only:
        run_grid(args.tasks, args.values, args.learners, args.seeds, args.num_envs)
    (RESULTS / "baselines.md").write_text(tables())
    print((RESULTS / "baselines.md").read_text())


if __name__ == "__main__":
    main()
