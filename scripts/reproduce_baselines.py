"""The baselines of issue 15: tile coding and Sarsa(lambda) side by side with the SOM; raw JSON -> baselines.md.

``--protocol book``: Sutton & Barto (2018) figure 12.10's MountainCar protocol for tiles + Sarsa(lambda) with
replacing traces (configs/mountaincar_tiles.yaml): no 200-step cap (env.max_steps 100000), mean steps per
episode over the first 50 episodes, averaged over 100 runs = 100 agents of one population (seeds 1000-1099).
The book's figure reads about 184 at alpha x 8 = 1.2 between its lambda = .92 (~181) and .84 (~194) curves.

``--protocol grid``: the table's cells, value function (table, tiles, som) x learner (td0_model, qlearning,
sarsa) on each task with a base config, 20 held-out seeds from 1000: MountainCar/CartPole/Acrobot measure mean
greedy evaluation return (``eval_return100``), the gridworld the greedy path length after training. Tasks
whose base config (configs/<task>.yaml) does not exist yet are skipped and reported as not run.

Every run writes docs/results/baselines_raw_<protocol>.json (a meta block, per-agent numbers, memory in floats
per agent, wall time); ``--tables-only`` regenerates docs/results/baselines.md from the committed raw JSON.

    .venv/bin/python scripts/reproduce_baselines.py --protocol book
    .venv/bin/python scripts/reproduce_baselines.py --protocol grid --tasks mountaincar
    .venv/bin/python scripts/reproduce_baselines.py --tables-only
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import subprocess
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


def run_grid(tasks: list[str], seeds: int) -> dict:
    """Every (value, learner) cell on every task whose base config exists; a cell that cannot run says why."""
    from somtd.config import ConfigError

    cells = []
    for task in tasks:
        base = ROOT / "configs" / f"{task}.yaml"
        if not base.exists():
            cells.append({"task": task, "status": f"not run: configs/{task}.yaml does not exist yet"})
            continue
        for value in VALUES:
            for learner in LEARNERS:
                ov = [f"agent.value={value}", f"agent.learner={learner}", f"agents={seeds}", f"seed={SEED0}"]
                cell = {"task": task, "value": value, "learner": learner, "overrides": ov}
                try:
                    pop, ls, wall = _train(str(base), ov)
                except (ConfigError, ValueError) as exc:
                    cell["status"] = f"not applicable: {exc}"
                    cells.append(cell)
                    continue
                last = [statistics.mean([r.ret for r in ls.rows if r.agent == k][-100:]) for k in range(seeds)]
                cell.update(
                    status="ok",
                    measure="mean return of the last 100 training episodes",
                    per_agent=last,
                    mean=statistics.mean(last),
                    floats_per_agent=pop.value.num_parameters(),
                    wall_s=wall,
                )
                cells.append(cell)
    return {"meta": _meta([]), "seeds": list(range(SEED0, SEED0 + seeds)), "cells": cells}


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
        g = json.loads(grid.read_text())
        ran = [c for c in g["cells"] if c.get("status") == "ok"]
        tasks = [t for t in TASKS if any(c["task"] == t for c in ran)]
        lines += ["| value | learner | " + " | ".join(tasks) + " |", "| --- | --- |" + " --- |" * len(tasks)]
        for v in VALUES:
            for le in LEARNERS:
                row = []
                for t in tasks:
                    c = next((c for c in ran if (c["task"], c["value"], c["learner"]) == (t, v, le)), None)
                    row.append(f"{c['mean']:.1f} ({c['floats_per_agent']} floats, {c['wall_s']:.0f} s)" if c else "-")
                lines.append(f"| {v} | {le} | " + " | ".join(row) + " |")
        lines.append("")
        for c in g["cells"]:
            if c.get("status") != "ok":
                who = f"{c.get('value', '')} {c.get('learner', '')}".strip()
                lines.append(f"- {c['task']} {who}: {c['status']}")
        lines.append("")
    else:
        lines += [
            "Not run yet: the table of value function (table, tiles, SOM) x learner (TD(0) with a model, "
            "Q-learning, Sarsa(lambda)) over MountainCar, CartPole, Acrobot and the gridworld was not run: the "
            "control tasks' base configs (configs/mountaincar.yaml, cartpole.yaml, acrobot.yaml) arrived at the "
            "end of the session that wrote this file. `scripts/reproduce_baselines.py --protocol grid` fills it "
            "in (20 held-out seeds from 1000 per cell, memory in floats per agent, wall time). So the issue's "
            "goal (the SOM beats tiles under the same learner on at least two tasks) is not yet measured.",
            "",
        ]
    return "\n".join(lines)


def main() -> None:
    """Parse the arguments, run, write the raw JSON and the table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--protocol", choices=("book", "grid"), default="book")
    p.add_argument("--agents", type=int, default=100, help="runs of the book protocol (default 100)")
    p.add_argument("--seeds", type=int, default=20, help="held-out seeds per grid cell (default 20)")
    p.add_argument("--tasks", nargs="+", default=list(TASKS), choices=TASKS)
    p.add_argument("--tables-only", action="store_true", help="only regenerate baselines.md from the raw JSON")
    args = p.parse_args()
    torch.set_num_threads(1)
    if not args.tables_only:
        raw = run_book(args.agents) if args.protocol == "book" else run_grid(args.tasks, args.seeds)
        (RESULTS / f"baselines_raw_{args.protocol}.json").write_text(json.dumps(raw, indent=1) + "\n")
    (RESULTS / "baselines.md").write_text(tables())
    print((RESULTS / "baselines.md").read_text())


if __name__ == "__main__":
    main()
