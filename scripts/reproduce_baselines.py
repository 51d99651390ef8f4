"""The baselines of issue 15: tile coding and Sarsa(lambda) side by side with the SOM; raw JSON -> baselines.md.

``--protocol book``: Sutton & Barto (2018) figure 12.10's MountainCar protocol for tiles + Sarsa(lambda) with
replacing traces (configs/mountaincar_tiles.yaml): no 200-step cap (env.max_steps 100000), mean steps per
episode over the first 50 episodes, averaged over 100 runs = 100 agents of one population (seeds 1000-1099).
The book's figure reads about 184 at alpha x 8 = 1.2 between its lambda = .92 (~181) and .84 (~194) curves.

``--protocol grid``: the table's cells, value function (table, tiles, som) x learner (td0_model, qlearning,
sarsa) x task (MountainCar, CartPole, Acrobot, the gridworld), each cell one population of 20 agents on the
held-out seeds 1000-1019 trained and summarised as ``run_training`` does: the control tasks measure the greedy
evaluation return (``eval_return100``, median [IQR], solved counts), the gridworld the paper's episodes to the
optimal return and greedy paths (docs/results/gridworld.md). Base configs: ``cell_spec``. Each finished cell is
merged into docs/results/baselines_raw_grid.json at once (the others kept), so ``--tasks/--values/--learners``
rerun a row.

Every grid cell evaluates with ``logging.eval_ties: random`` (greedy ties broken at random, seeded; the lowest
index would push tiles, tables and a winner-readout SOM to action 0) and also records what the lowest-index rule
gives on the same trained agents (``first_ties``).

``--protocol tune``: the tiles settings per (task, learner) (``TUNE_GRID``), each setting on seeds 0-3 at the
grid's budget, into docs/results/baselines_tuning.json; the chosen ones are ``TILES_GRID``.

Every run writes docs/results/baselines_raw_<protocol>.json (a meta block, per-agent numbers, memory in floats
per agent, wall time); ``--tables-only`` regenerates docs/results/baselines.md from the committed raw JSON.
Tiles settings were tuned on seeds below 1000 only.

    .venv/bin/python scripts/reproduce_baselines.py --protocol book
    .venv/bin/python scripts/reproduce_baselines.py --protocol grid
    .venv/bin/python scripts/reproduce_baselines.py --protocol grid --tasks cartpole --values som
    .venv/bin/python scripts/reproduce_baselines.py --protocol tune --tasks acrobot --learners sarsa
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


SOM_CONFIGS = {"acrobot": "acrobot_td0.yaml"}
"""SOM rows that read another config than configs/<task>.yaml: acrobot.yaml ships Sarsa(lambda) since issue 14's
round 3; acrobot_td0.yaml keeps the TD(0) settings the Acrobot SOM cells ran with (the same settings)."""


def cell_spec(task: str, value: str) -> tuple[Path, list[str]] | str:
    """(config, overrides) of the (task, value) row's base, or why the value function does not fit the task.

    The SOM rows read the task's own config (configs/<task>.yaml, or ``SOM_CONFIGS``); the tiles rows of a
    control task read configs/<task>_tiles.yaml with the SOM config's budget (``BUDGET_KEYS``); the gridworld's
    tiles row is configs/gridworld.yaml with ``agent.value=tiles``; the table fits the gridworld only.
    """
    from somtd.config import load_config

    base = ROOT / "configs" / f"{task}.yaml"
    if value == "som":
        return ROOT / "configs" / SOM_CONFIGS.get(task, f"{task}.yaml"), []
    if task == "gridworld":
        if value == "table":
            return ROOT / "configs" / "gridworld_table.yaml", []
        return base, ["agent.value=tiles", *GRID_TILES]
    if value == "table":
        return "n/a: a look-up table needs discrete states (the env has continuous observations)"
    return ROOT / "configs" / f"{task}_tiles.yaml", [*_budget(load_config(str(base), []))]


TILES_GRID: dict[tuple[str, str], tuple[str, ...]] = {
    ("mountaincar", "td0_model"): ("agent.tiles.alpha=0.3",),
    ("mountaincar", "qlearning"): ("agent.tiles.alpha=1.2",),
    ("mountaincar", "sarsa"): ("agent.tiles.alpha=0.6",),
    ("cartpole", "td0_model"): ("agent.tiles.alpha=1.0",),
    ("cartpole", "qlearning"): ("agent.tiles.alpha=1.0",),
    ("acrobot", "td0_model"): ("agent.tiles.alpha=0.125",),
    ("acrobot", "qlearning"): ("agent.tiles.alpha=0.5",),
    ("gridworld", "td0_model"): ("agent.tiles.alpha=1.0",),
    ("gridworld", "qlearning"): ("agent.tiles.alpha=1.0",),
    ("gridworld", "sarsa"): ("agent.tiles.alpha=1.0", "agent.sarsa.trace_decay=0.9"),
}
"""Tiles overrides of the grid per (task, learner), chosen by ``--protocol tune`` on seeds below 1000
(docs/results/baselines_tuning.json; ``TUNE_GRID`` lists what was tried). mountaincar_tiles.yaml is the book's
setting (E = 1, alpha 1.2); with the SOM config's E = 8 envs the eight envs' trace steps add up and alpha 1.2
diverges to the 200-step cap, so Sarsa(lambda) uses alpha 0.6, the best of {0.3, 0.6, 1.2} on seeds 0-1."""
TILES_FROM: dict[tuple[str, str], str] = {
    ("mountaincar", "sarsa"): "an earlier round: best alpha of {0.3, 0.6, 1.2} on seeds 0-1 at E = 8 (no raw output)",
    ("cartpole", "sarsa"): "an earlier round: best alpha of {0.25, 0.5, 1.0} on seeds 0-1 (cartpole_tiles.yaml)",
}
"""How the tiles settings of a (task, learner) without a sweep in baselines_tuning.json were chosen."""
GRID_TILES = ("agent.tiles.per_dim=17",)
"""The gridworld's tiles: 8 tilings of 17 x 17 tiles over the 17 x 17 maze (a tile a cell wide; the
offsets make neighbouring cells share tiles), alpha 0.5 (the default); no separate config."""


def _per_agent_summary(a: dict) -> dict:
    keys = ("seed", "episodes", "total_steps", "eval_return100", "solved_step", "failed")
    keys += ("episodes_to_optimal", "greedy_length", "shortest_path")
    return {k: a.get(k) for k in keys}


EVAL_TIES = "logging.eval_ties=random"
"""Every grid cell (and tuning member) evaluates greedily with ties broken at random: a piecewise-constant value
(tiles, a table, the SOM's winner readout) ties often, and the lowest index (action 0) would bias it."""


def _train_summary(pop) -> dict:
    """Train ``pop`` and summarise it as ``run_training`` does (the same loop, greedy rollout, evaluation and
    ``summarise``), without files; unlike ``run_training`` it also summarises when an agent failed (its values
    became NaN/inf: ``failed`` true), which stops that agent early under a step budget."""
    from somtd.run.loop import initial_loop_state, train_steps
    from somtd.run.metrics import summarise
    from somtd.run.rollout import evaluation_episodes, greedy_rollout

    ls = train_steps(pop, initial_loop_state(pop))
    return summarise(
        pop,
        ls.rows,
        greedy_rollout(pop),
        ls.failed,
        row_steps=ls.row_steps,
        total_steps=ls.agent_steps.tolist() if ls.agent_steps is not None else None,
        evaluation=evaluation_episodes(pop),
    )


def _first_ties(pop, task: str) -> list[dict]:
    """Per agent, what the lowest-index tie rule gives on the trained ``pop`` (``logging.eval_ties: first``)."""
    from somtd.run.rollout import evaluation_episodes, greedy_rollout

    pop.learner.eval_ties = "first"
    try:
        if task == "gridworld":
            g = greedy_rollout(pop)
            return [{"greedy_length": g.greedy_length(k)} for k in range(pop.num_agents)]
        ev = evaluation_episodes(pop)
        return [{"eval_return100": float(ev.ret[k].mean())} for k in range(pop.num_agents)]
    finally:
        pop.learner.eval_ties = pop.cfgs[0].logging.eval_ties


def _cell_overrides(task: str, value: str, learner: str, seeds: int, seed0: int) -> tuple[Path, list[str]] | str:
    """The config and overrides of one cell (or why it does not fit): ``cell_spec`` plus the learner's tuned
    tiles settings, the learner, random evaluation ties, agents and the first seed."""
    spec = cell_spec(task, value)
    if isinstance(spec, str):
        return spec
    config, extra = spec
    tuned = TILES_GRID.get((task, learner), ()) if value == "tiles" else ()
    return config, [*extra, *tuned, f"agent.learner={learner}", EVAL_TIES, f"agents={seeds}", f"seed={seed0}"]


def run_cell(task: str, value: str, learner: str, seeds: int, num_envs: int | None) -> dict:
    """One (task, value, learner) cell: ``seeds`` agents from seed 1000 as one population, trained as
    run_training does; each agent is also evaluated with the lowest-index tie rule (``first_ties``)."""
    from somtd.config import ConfigError, load_config
    from somtd.population import build_population, solo_configs

    cell: dict = {"task": task, "value": value, "learner": learner}
    spec = _cell_overrides(task, value, learner, seeds, SEED0)
    if isinstance(spec, str):
        return {**cell, "status": spec}
    config, ov = spec
    if num_envs is not None:
        ov.append(f"env.num_envs={num_envs}")
    blob = subprocess.run(["git", "hash-object", str(config)], cwd=ROOT, capture_output=True, text=True).stdout
    cell.update(config=str(config.relative_to(ROOT)), config_blob=blob.strip(), overrides=ov)
    try:
        cfg = load_config(str(config), [*ov, "logging.tensorboard=false", "logging.image_every=0"])
        t0 = time.perf_counter()
        pop = build_population(solo_configs(cfg))
        summary = _train_summary(pop)
        wall = time.perf_counter() - t0
        first = _first_ties(pop, task)
    except (ConfigError, ValueError) as exc:
        return {**cell, "status": f"n/a: {exc}"}
    agents = [_per_agent_summary(a) for a in summary["agents"]]
    cell.update(
        status="ok",
        meta=_meta(ov),
        reward_threshold=getattr(pop.env, "reward_threshold", None),
        num_envs=int(cfg.env.num_envs),
        floats_per_agent=pop.value.num_parameters(),
        wall_s=wall,
        agents=agents,
        first_ties=first,
    )
    return cell


TUNE_SEEDS = 4
"""Tuning seeds per setting: 0-3, below the held-out 1000-1019."""
TUNE_GRID: dict[tuple[str, str], dict[str, list]] = {
    ("mountaincar", "td0_model"): {"agent.tiles.alpha": [0.15, 0.3, 0.6, 1.2]},
    ("mountaincar", "qlearning"): {"agent.tiles.alpha": [0.15, 0.3, 0.6, 1.2, 2.4]},
    ("mountaincar", "sarsa"): {"agent.tiles.alpha": [0.3, 0.6, 1.2]},
    ("cartpole", "td0_model"): {"agent.tiles.alpha": [0.25, 0.5, 1.0, 2.0]},
    ("cartpole", "qlearning"): {"agent.tiles.alpha": [0.25, 0.5, 1.0, 2.0]},
    ("cartpole", "sarsa"): {"agent.tiles.alpha": [0.5, 1.0, 2.0]},
    ("acrobot", "sarsa"): {"agent.tiles.per_dim": [4, 6], "agent.tiles.alpha": [0.25, 0.5, 1.0]},
    ("acrobot", "td0_model"): {"agent.tiles.alpha": [0.125, 0.25, 0.5]},  # per_dim 4: the Sarsa sweep's
    ("acrobot", "qlearning"): {"agent.tiles.alpha": [0.125, 0.25, 0.5]},
    ("gridworld", "td0_model"): {"agent.tiles.alpha": [0.25, 0.5, 1.0]},
    ("gridworld", "qlearning"): {"agent.tiles.alpha": [0.5, 1.0]},
    ("gridworld", "sarsa"): {"agent.tiles.alpha": [0.25, 0.5, 1.0], "agent.sarsa.trace_decay": [0.5, 0.9]},
}
"""What ``--protocol tune`` tries per (task, learner) for the tiles rows, each setting on ``TUNE_SEEDS`` seeds
at the grid's budget with random evaluation ties; the best mean objective goes into ``TILES_GRID``."""


def _objective(task: str, a: dict) -> float:
    """Larger is better: the evaluation return, or minus the episodes to the optimal return (never = E + 1)."""
    if task == "gridworld":
        return -float(a["episodes_to_optimal"] or a["episodes"] + 1)
    return float(a["eval_return100"])


def _mean_text(m: dict) -> str:
    """A tuning setting's mean objective, or how many of its seeds diverged."""
    return f"{m['mean']:.1f}" if m["mean"] is not None else f"{m['failed']} seeds diverged"


def run_tune(tasks: list[str], learners: list[str], seeds: int) -> None:
    """Each (task, learner) of ``TUNE_GRID`` as populations of its settings x seeds 0..seeds-1, merged into
    baselines_tuning.json (the other sweeps kept)."""
    import itertools

    from somtd.config import load_config
    from somtd.population import build_population, group_key

    path = RESULTS / "baselines_tuning.json"
    for task in tasks:
        for learner in learners:
            grid = TUNE_GRID.get((task, learner))
            if grid is None:
                continue
            config, ov = _cell_overrides(task, "tiles", learner, 1, 0)
            settings = [dict(zip(grid, vals, strict=True)) for vals in itertools.product(*grid.values())]
            members = [(st, sd) for st in settings for sd in range(seeds)]
            quiet = ["logging.tensorboard=false", "logging.image_every=0", "logging.checkpoint_every=0"]
            cfgs = [
                load_config(str(config), [*ov, *quiet, *(f"{k}={v}" for k, v in st.items()), f"seed={sd}"])
                for st, sd in members
            ]
            groups: dict = {}
            for i, c in enumerate(cfgs):
                groups.setdefault(group_key(c), []).append(i)
            results: list = [None] * len(cfgs)
            t0 = time.perf_counter()
            for idx in groups.values():
                pop = build_population([cfgs[i] for i in idx])
                for i, a in zip(idx, _train_summary(pop)["agents"], strict=True):
                    results[i] = _per_agent_summary(a)
            rows = [{"setting": st, **r} for (st, _), r in zip(members, results, strict=True)]
            means = []
            for st in settings:
                mine = [r for r in rows if r["setting"] == st]
                failed = sum(bool(r["failed"]) for r in mine)  # diverged: the setting is out
                mean = None if failed else statistics.mean(_objective(task, r) for r in mine)
                means.append({"setting": st, "mean": mean, "failed": failed})
            best = max((m for m in means if m["mean"] is not None), key=lambda m: m["mean"])
            sweep = {
                "task": task,
                "learner": learner,
                "config": str(config.relative_to(ROOT)),
                "overrides": ov,
                "grid": grid,
                "objective": "episodes_to_optimal (never = episodes + 1), lower is better"
                if task == "gridworld"
                else "eval_return100, higher is better",
                "seeds": list(range(seeds)),
                "means": means,
                "best": best,
                "wall_s": time.perf_counter() - t0,
                "meta": _meta(ov),
                "members": rows,
            }
            raw = json.loads(path.read_text()) if path.exists() else {"sweeps": []}
            keep = [w for w in raw["sweeps"] if (w["task"], w["learner"]) != (task, learner)]
            raw["sweeps"] = sorted([*keep, sweep], key=lambda w: (TASKS.index(w["task"]), LEARNERS.index(w["learner"])))
            path.write_text(json.dumps(raw, indent=1) + "\n")
            line = ", ".join(f"{m['setting']}: {_mean_text(m)}" for m in means)
            print(f"tune {task} {learner} ({sweep['wall_s']:.0f} s): {line}; best {best['setting']}", flush=True)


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
    stale += "" if _fair(c) else " (lowest-index ties)"
    stale += " (other tiles settings)" if _fair(c) and not _current(c) else ""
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
    """Whether a cell ran on settings other than those of the config its row reads now (``cell_spec``; comment
    edits do not count; cells from before blobs were recorded: no). A blob git no longer has counts as changed."""
    blob = c.get("config_blob")
    spec = cell_spec(c["task"], c["value"])
    now = str(spec[0].relative_to(ROOT)) if isinstance(spec, tuple) else c["config"]
    if not blob or blob == _blob(now):
        return False
    old = subprocess.run(["git", "cat-file", "blob", blob], cwd=ROOT, capture_output=True, text=True)
    if old.returncode != 0:
        return True
    return _settings(old.stdout) != _settings((ROOT / now).read_text())


def _fair(c: dict) -> bool:
    """Whether the cell evaluated with random ties (``EVAL_TIES``; earlier cells took the lowest index)."""
    return EVAL_TIES in c.get("overrides", [])


def _current(c: dict) -> bool:
    """Whether the cell ran with the overrides the grid gives it now (the tuned tiles settings)."""
    spec = _cell_overrides(c["task"], c["value"], c["learner"], len(c["agents"]), SEED0)
    ran = c.get("overrides", [])
    return isinstance(spec, tuple) and ran[: len(spec[1])] == spec[1]  # (--num-envs appends one more)


def _comparable(c: dict) -> bool:
    """A ran cell on the current config and settings, evaluated with random ties: the verdict reads these only."""
    return c.get("status") == "ok" and not _stale(c) and _fair(c) and _current(c)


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
    ok = {_key(c): c for c in cells if _comparable(c)}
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
    ok = [c for c in cells if _comparable(c)]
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
            "Each value function with its own best learner (the tiles settings were tuned per learner, see "
            "*Tiles settings per cell*; the SOM configs for TD(0) with a model; medians as in the table, the "
            "gridworld's in episodes):",
            "",
            *out,
            "",
        ]
    return out


def _median_of(c: dict, rule: str) -> float | None:
    """A cell's median figure under the ``rule`` tie rule (``random``: the cell's own; ``first``: first_ties)."""
    if rule == "first":
        if "first_ties" not in c:
            return None
        agents = [{**a, **f} for a, f in zip(c["agents"], c["first_ties"], strict=True)]
    else:
        agents = c["agents"]
    if c["task"] == "gridworld":
        return float(sum(a["greedy_length"] == a["shortest_path"] for a in agents))
    return statistics.median(float(a["eval_return100"]) for a in agents)


def ties_section(cells: list[dict]) -> list[str]:
    """The same trained agents evaluated with both tie rules: random (the table) against the lowest index."""
    have = [c for c in cells if c.get("status") == "ok" and _fair(c) and "first_ties" in c]
    if not have:
        return []
    by = {_key(c): c for c in have}
    lines = [
        "### What the lowest-index tie rule gives",
        "",
        "The same trained agents of each cell evaluated twice: with random ties (the table above) and with "
        "`logging.eval_ties: first` (the lowest action index, the default and every earlier figure). Control "
        "tasks: median `eval_return100`; gridworld: greedy paths that are shortest (of 20). Training is the same "
        "under both (the rule acts on greedy evaluation only).",
        "",
        "| value | learner | " + " | ".join(TASK_HEAD[t].split(" (")[0] for t in TASKS) + " |",
        "| --- | --- |" + " --- |" * len(TASKS),
    ]
    for v in VALUES:
        for le in LEARNERS:
            row = []
            for t in TASKS:
                c = by.get((t, v, le))
                if c is None:
                    row.append("-")
                    continue
                r, f = _median_of(c, "random"), _median_of(c, "first")
                fmt = "{:g}" if t == "gridworld" else "{:.1f}"
                row.append(f"{fmt.format(r)} random, {fmt.format(f)} lowest index")
            if any(x != "-" for x in row):
                lines.append(f"| {v} | {LEARNER_NAME[le]} | " + " | ".join(row) + " |")
    return [*lines, ""]


def tiles_settings_section() -> list[str]:
    """Which tiles settings each (task, learner) cell uses, and how they were chosen (baselines_tuning.json)."""
    from somtd.config import load_config

    path = RESULTS / "baselines_tuning.json"
    sweeps = {(w["task"], w["learner"]): w for w in json.loads(path.read_text())["sweeps"]} if path.exists() else {}
    lines = [
        "### Tiles settings per cell",
        "",
        "Each tiles cell's settings (its base config with the cell's overrides), and how they were chosen: "
        "`--protocol tune` trains "
        "every setting of a small grid on seeds 0-3 (below the held-out seeds) at the cell's budget, with random "
        "evaluation ties, and keeps the best mean (control: `eval_return100`; gridworld: episodes to the "
        "optimal return). Raw output: [`baselines_tuning.json`](baselines_tuning.json).",
        "",
        "| task | learner | settings | chosen by |",
        "| --- | --- | --- | --- |",
    ]
    for t in TASKS:
        for le in LEARNERS:
            spec = cell_spec(t, "tiles")
            if isinstance(spec, str):
                continue
            t_cfg = load_config(str(spec[0]), _cell_overrides(t, "tiles", le, 1, 0)[1]).agent
            tl = t_cfg.tiles
            settings = f"tilings {tl.tilings}, per_dim {tl.per_dim}, size {tl.size}, alpha {tl.alpha:g}"
            if le == "sarsa":
                settings += f", lambda {t_cfg.sarsa.trace_decay:g} ({t_cfg.sarsa.traces})"
            settings += f", epsilon {t_cfg.epsilon:g}"
            w = sweeps.get((t, le))
            if w is not None:
                tried = ", ".join(
                    " ".join(f"{k.split('.')[-1]} {v}" for k, v in m["setting"].items()) + f": {_mean_text(m)}"
                    for m in w["means"]
                )
                how = f"best mean of {len(w['means'])} settings x {len(w['seeds'])} seeds ({tried})"
                if t == "acrobot" and "agent.tiles.per_dim" not in w["grid"]:
                    how += "; per_dim 4 from the Sarsa(lambda) sweep (acrobot_tiles.yaml)"
            else:
                how = TILES_FROM.get((t, le), "not tuned: the base config's settings")
            lines.append(f"| {t} | {LEARNER_NAME[le]} | {settings} | {how} |")
    return [*lines, ""]


def grid_section(g: dict) -> list[str]:
    """The value x learner table, its reading and the cells that did not run, from the raw grid JSON."""
    cells = g["cells"]
    by = {_key(c): c for c in cells}
    seeds = g["seeds"]
    lines = [
        f"Every cell is one population of {len(seeds)} agents, seeds {seeds[0]}-{seeds[-1]} (held out: the SOM "
        "configs and the tiles settings were tuned on seeds below 1000; agent k uses seed 1000 + k), trained and "
        "summarised as `somtd-train` does (the same loop, greedy rollout, evaluation protocol and `summarise`). "
        "Control tasks: the greedy evaluation return "
        "(`eval_return100`, 100 greedy episodes on fresh seeds after training) as median [IQR] over the agents, "
        "and *solved* = agents whose `eval_return100` reaches the env's `reward_threshold` (MountainCar -110, "
        "CartPole 475, Acrobot -100), within the SOM config's step budget (E = 8 envs per agent). Gridworld: "
        "the paper's measure as in [gridworld.md](gridworld.md), episodes to the first optimal return, median "
        "[IQR] (never = 101), how many reached it, and how many greedy paths after training are shortest. "
        "Under each cell: the value function's floats per agent and the cell's wall time (20 agents together, "
        "one thread, this 2-core machine shared with other jobs). Every cell evaluates with "
        "`logging.eval_ties: random`: exact ties between equally valued actions are broken at random "
        "(seeded by the agent and the evaluation step), not by the lowest action index, which pushes a "
        "piecewise-constant value (tiles, the table, the SOM's winner readout) to action 0; the section after "
        "the comparison shows what the lowest-index rule gives.",
        "",
        "| value | learner | " + " | ".join(TASK_HEAD[t] for t in TASKS) + " |",
        "| --- | --- |" + " --- |" * len(TASKS),
    ]
    for v in VALUES:
        for le in LEARNERS:
            row = ["n/a" if v == "table" and t != "gridworld" else _cell_text(by.get((t, v, le))) for t in TASKS]
            lines.append(f"| {v} | {LEARNER_NAME[le]} | " + " | ".join(row) + " |")
    lines += ["", "### SOM against tiles under the same learner", ""]
    lines += [
        "Only cells on the current config and tiles settings, evaluated with random ties, are compared "
        "(*stale config*, *other tiles settings* and *lowest-index ties* mark the others).",
        "",
    ]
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
            unclear = [r["task"] for r in mine if r["winner"] not in ("som", "tiles")]
            verdict = "yes" if len(wins) >= 2 and len(smaller) == len(wins) else "no"
            memory = "; ".join(f"{r['task']} {r['som_floats']} against {r['tiles_floats']}" for r in mine)
            lines.append(
                f"- {LEARNER_NAME[le]}: the SOM beats tiles on {len(wins)} of {len(mine)} tasks "
                f"({', '.join(wins) or 'none'}), with fewer floats on {len(smaller)} of them; tiles beat the SOM "
                f"on {', '.join(losses) or 'none'}; no clear winner on {', '.join(unclear) or 'none'}. Floats per "
                f"agent, SOM against tiles: {memory}. Goal (beats tiles on at least two tasks with less memory): "
                f"**{verdict}**."
            )
        lines.append("")
        lines += best_lines(cells)
    else:
        lines += ["No task has both a SOM and a tiles cell on current configs yet.", ""]
    lines += ties_section(cells)
    lines += tiles_settings_section()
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
        "SOM rows `configs/<task>.yaml` (MountainCar, CartPole, gridworld; Acrobot `configs/acrobot_td0.yaml`, "
        "the TD(0) settings acrobot.yaml had when these cells ran: acrobot.yaml ships Sarsa(lambda) since, "
        "[control.md](control.md)), tiles rows "
        "`configs/<task>_tiles.yaml` with the SOM config's budget (`steps`, `episodes`, `env.num_envs`, "
        "`env.max_steps`, `logging.eval_episodes`), the gridworld's tiles row `configs/gridworld.yaml` with "
        "`agent.value=tiles agent.tiles.per_dim=17` (its cells come out equal to the table's: at 17 tiles per "
        "dimension every cell of the 17x17 grid gets tiles of its own in every tiling, so this coder "
        "generalises nothing), the table row `configs/gridworld_table.yaml`; each cell "
        "sets `agent.learner`, `logging.eval_ties=random` and the tiles settings of the table above. Every "
        "cell's config, overrides and commit are in "
        "[`baselines_raw_grid.json`](baselines_raw_grid.json). The tiles settings of each (task, learner) are "
        "in the table above (tuned on seeds below 1000); the SOM rows use the SOM configs as they were when "
        "the cell ran (`config_blob` in the JSON; *stale config* marks a cell whose config's settings have "
        "changed since). Wall times were measured "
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
    p.add_argument("--protocol", choices=("book", "grid", "tune"), default="book")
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
    elif not args.tables_only and args.protocol == "tune":
        run_tune(args.tasks, args.learners, TUNE_SEEDS)
        return
    elif not args.tables_only:
        run_grid(args.tasks, args.values, args.learners, args.seeds, args.num_envs)
    (RESULTS / "baselines.md").write_text(tables())
    print((RESULTS / "baselines.md").read_text())


if __name__ == "__main__":
    main()
