"""``docs/results/baselines.md`` from the raw JSON alone (``reproduce_baselines.py --tables-only``): the book
protocol's row, the value x learner table with each cell's figures, the SOM against tiles under the same learner
(Mann-Whitney), the lowest-index tie rule beside random ties, and the tiles settings per cell with how they were
chosen (baselines_tuning.json). A cell whose config or overrides are no longer what the grid gives it is marked
and left out of the verdicts. ``results`` is the folder of the raw JSON (docs/results).
"""

from __future__ import annotations

import json
import statistics
import subprocess
import tempfile
from pathlib import Path

from _baselines_cells import (
    EVAL_TIES,
    LEARNERS,
    ROOT,
    SEED0,
    TASKS,
    TILES_FROM,
    VALUES,
    cell_key,
    cell_overrides,
    cell_spec,
    config_blob,
)
from results_tables import quartiles


def mean_text(m: dict) -> str:
    """A tuning setting's mean objective, or how many of its seeds diverged."""
    return f"{m['mean']:.1f}" if m["mean"] is not None else f"{m['failed']} seeds diverged"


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
    if not blob or blob == config_blob(now):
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
    spec = cell_overrides(c["task"], c["value"], c["learner"], len(c["agents"]), SEED0)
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
    ok = {cell_key(c): c for c in cells if _comparable(c)}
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
    by = {cell_key(c): c for c in have}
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


def tiles_settings_section(results: Path) -> list[str]:
    """Which tiles settings each (task, learner) cell uses, and how they were chosen (baselines_tuning.json)."""
    from somtd.config import load_config

    path = results / "baselines_tuning.json"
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
            t_cfg = load_config(str(spec[0]), cell_overrides(t, "tiles", le, 1, 0)[1]).agent
            tl = t_cfg.tiles
            settings = f"tilings {tl.tilings}, per_dim {tl.per_dim}, size {tl.size}, alpha {tl.alpha:g}"
            if le == "sarsa":
                settings += f", lambda {t_cfg.sarsa.trace_decay:g} ({t_cfg.sarsa.traces})"
            settings += f", epsilon {t_cfg.epsilon:g}"
            w = sweeps.get((t, le))
            if w is not None:
                tried = ", ".join(
                    " ".join(f"{k.split('.')[-1]} {v}" for k, v in m["setting"].items()) + f": {mean_text(m)}"
                    for m in w["means"]
                )
                how = f"best mean of {len(w['means'])} settings x {len(w['seeds'])} seeds ({tried})"
                if t == "acrobot" and "agent.tiles.per_dim" not in w["grid"]:
                    how += "; per_dim 4 from the Sarsa(lambda) sweep (acrobot_tiles.yaml)"
            else:
                how = TILES_FROM.get((t, le), "not tuned: the base config's settings")
            lines.append(f"| {t} | {LEARNER_NAME[le]} | {settings} | {how} |")
    return [*lines, ""]


def grid_section(g: dict, results: Path) -> list[str]:
    """The value x learner table, its reading and the cells that did not run, from the raw grid JSON."""
    cells = g["cells"]
    by = {cell_key(c): c for c in cells}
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
    lines += tiles_settings_section(results)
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


def tables(results: Path) -> str:
    """docs/results/baselines.md from the raw JSON files present."""
    lines = ["# Baselines: tile coding and Sarsa(lambda) beside the SOM (issue 15)", ""]
    lines.append("Generated by `scripts/reproduce_baselines.py --tables-only` from the raw JSON next to this file.")
    lines.append("")
    book = results / "baselines_raw_book.json"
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
    grid = results / "baselines_raw_grid.json"
    lines += ["## Value function x learner", ""]
    if grid.exists():
        lines += grid_section(json.loads(grid.read_text()), results)
    else:
        lines += ["Not run yet: `scripts/reproduce_baselines.py --protocol grid` fills this section in.", ""]
    return "\n".join(lines)
