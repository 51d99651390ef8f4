"""The control suite (issue 14): CartPole, MountainCar, Acrobot by SOM value functions against published DQN.

Every task x method runs its 20 seeds (from 1000, held out: the configs were tuned on seeds below 1000) as one
batched population with the method's ``steps`` budget, then the evaluation protocol of summary.json (100
greedy episodes per agent on fresh seeds, ``eval_return100``). Methods:

- ``som``: the task's shipped SOM config, ``configs/<task>.yaml``, where it ships another learner than TD(0)
  (Acrobot: Sarsa(lambda)); elsewhere the ``som_td0`` row is the shipped config and this one is not run;
- ``som_td0``: SOM TD(0) with the env's exact model (the paper's learner), ``configs/<task>_td0.yaml`` where that
  exists, else ``configs/<task>.yaml``;
- ``qsom``: model-free Q-learning on a Q-SOM, ``configs/gym_qsom.yaml``, 100,000 steps, on the native env
  (``env.name: <task>``, Gymnasium's dynamics, parity-tested; it never calls the model) or with ``--qsom-env gym``
  on Gymnasium's own env (``gym:<ID>``, one Python vector env per agent: several times the CPU per step);
- ``table``: a look-up table needs discrete states; the three tasks' observations are continuous, so it does
  not fit (reported as such, not run);
- ``random``: the uniform random policy on the native env, the SOM TD(0) budget.

Writes into ``docs/results/`` (``--out``):

- ``control_raw.json``: a ``meta`` block, the published anchors, and per task and method the config, overrides,
  wall times (training, evaluation) and every agent's summary plus its learning curve binned by env steps;
- ``control.md``: generated from the raw JSON (``--tables-only`` regenerates it without training): the goals of
  issue 14 with the published anchors, ours and met / not met, then the per-method table;
- ``control_<task>.png``: return against env steps, median line and IQR band over the seeds, with the
  published DQN figures as reference lines.

``--quick`` (CI's ``make bench-quick``): 2 seeds, tiny budgets (200 env steps), into a temporary directory,
checking only that everything runs. It takes about a minute, not seconds: 45 s CPU, 66 s wall at a load of 3
(round 6, with acrobot.yaml's value sweeps), mostly MountainCar's value sweeps at the prototypes
(``agent.planning.sweeps``), CartPole's and Acrobot's greedy episodes on the held look-ahead and the other
Acrobot rows' 500-step episodes, which the tiny budgets do not shorten.

    .venv/bin/python scripts/reproduce_control.py                  # the real run, ~10 minutes on 2 cores
    .venv/bin/python scripts/reproduce_control.py --tasks cartpole --methods som_td0
    .venv/bin/python scripts/reproduce_control.py --tables-only
    .venv/bin/python scripts/reproduce_control.py --tasks cartpole --methods som --steps 20000 --out /tmp/x
    .venv/bin/python scripts/reproduce_control.py --merge docs/results /tmp/mine --note "..."   # notes kept
    .venv/bin/python scripts/reproduce_control.py --quick
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from _control_records import TUNING, collect_tuning, merge_raw, tuning_tables  # noqa: E402
from results_tables import held_out_line, make_meta, quartiles  # noqa: E402

RAW = "control_raw.json"
BINS = 40
"""Learning-curve bins per budget: each agent's mean return of the episodes that finish in each bin of env
steps (the last bin's value is carried into empty bins)."""

TASKS: dict[str, dict[str, Any]] = {
    "cartpole": {
        "gym": "CartPole-v1",
        "goal": 475.0,
        "goal_seeds": 16,
        "steps": 50_000,
        "zoo": (500.0, 50_000),
        "cleanrl": 488.7,
    },
    "mountaincar": {
        "gym": "MountainCar-v0",
        "goal": -110.0,
        "goal_seeds": 16,
        "steps": 40_000,
        "zoo": (-100.85, 120_000),
        "cleanrl": -194.95,
    },
    "acrobot": {
        "gym": "Acrobot-v1",
        "goal": -90.0,
        "goal_seeds": 16,
        "steps": 50_000,
        "zoo": (-76.6, 100_000),
        "cleanrl": -91.5,
    },
}
"""Issue 14's goals table. ``zoo``: RL Baselines3 Zoo's DQN (final evaluation, its step budget); ``cleanrl``:
CleanRL's DQN after 500,000 steps (``dqn.py``'s benchmark, mean over its seeds). The anchors are the figures
the issue quotes (published final evaluations); ``goal``: eval_return100 on at least ``goal_seeds`` of 20."""
QSOM_STEPS = 100_000
CLEANRL_STEPS = 500_000
WALL_GOAL_S = 120.0
METHODS = ("som", "som_td0", "qsom", "table", "random")
LABELS = {
    "som": "SOM, the shipped learner",
    "som_td0": "SOM TD(0) with the model",
    "qsom": "Q-SOM (model-free)",
    "table": "look-up table",
    "random": "random policy",
}
TABLE_NA = "not applicable: continuous observations (agent.value: table needs discrete states)"
LEARNER_NAMES = {"td0_model": "TD(0) with the model", "sarsa": "Sarsa(lambda)", "qlearning": "Q-learning"}


def td0_config(task: str) -> str:
    """The SOM TD(0) row's config: ``<task>_td0.yaml`` where the task's own config ships another learner."""
    return f"{task}_td0.yaml" if (ROOT / "configs" / f"{task}_td0.yaml").exists() else f"{task}.yaml"


def shipped_som(res: dict[str, Any], task: str) -> dict[str, Any] | None:
    """The block of the task's shipped SOM config (``configs/<task>.yaml``): ``som`` if it ran, else ``som_td0``
    when that row ran the same file (the task ships TD(0) with the model)."""
    block = res.get(task, {}).get("som")
    if block and block.get("status") == "ok":
        return block
    td0 = res.get(task, {}).get("som_td0")
    return td0 if td0 and td0.get("config") == f"configs/{task}.yaml" else None


def method_config(
    task: str,
    method: str,
    seeds: int,
    seed0: int,
    quick: bool,
    qsom_env: str = "native",
    steps: int | None = None,
) -> tuple[str, list[str]]:
    """The config file and overrides of one population (``qsom_env``: the Q-SOM's env, native or gym; ``steps``:
    the budget of every method but the Q-SOM's instead of the task's)."""
    spec = TASKS[task]
    common = [f"seed={seed0}", f"agents={seeds}", "logging.tensorboard=false", "logging.checkpoint_every=0"]
    if quick:
        common += ["pretrain.sample=200", "pretrain.epochs=2", "logging.eval_episodes=1"]
    if method == "qsom":
        steps = 200 if quick else QSOM_STEPS
        env = f"gym:{spec['gym']}" if qsom_env == "gym" else task
        return "gym_qsom.yaml", [f"env.name={env}", f"steps={steps}", *common]
    steps = 200 if quick else spec["steps"] if steps is None else steps
    extra = ["agent.learner=random"] if method == "random" else []
    # the random policy runs the one-step config: a shipped look-ahead (agent.lookahead_*) needs td0_model
    one_step = method in ("som_td0", "random")
    return td0_config(task) if one_step else f"{task}.yaml", [*extra, f"steps={steps}", *common]


def binned_curve(rets: list[float], ends: list[int], budget: int) -> list[float | None]:
    """Mean return of the episodes finishing in each of ``BINS`` bins of env steps up to ``budget``."""
    sums, counts = [0.0] * BINS, [0] * BINS
    for r, s in zip(rets, ends, strict=True):
        b = min(BINS - 1, max(0, (s - 1) * BINS // budget))
        sums[b] += r
        counts[b] += 1
    out: list[float | None] = []
    last: float | None = None
    for s, c in zip(sums, counts, strict=True):
        last = s / c if c else last
        out.append(last)
    return out


def run_method(
    task: str,
    method: str,
    seeds: int,
    seed0: int,
    quick: bool,
    qsom_env: str = "native",
    steps: int | None = None,
) -> dict[str, Any]:
    """Train one population, evaluate it, and return its raw block."""
    if method == "table":
        return {"label": LABELS[method], "status": TABLE_NA}
    if method == "som" and td0_config(task) == f"{task}.yaml":
        return {"label": LABELS[method], "status": f"the SOM TD(0) row: configs/{task}.yaml ships TD(0)"}
    from somtd.config import load_config
    from somtd.population import build_population, solo_configs
    from somtd.run.loop import initial_loop_state, train_steps
    from somtd.run.metrics import summarise
    from somtd.run.rollout import evaluation_episodes

    config, overrides = method_config(task, method, seeds, seed0, quick, qsom_env, steps)
    cfg = load_config(config, overrides)
    t0, c0 = time.perf_counter(), time.process_time()
    pop = build_population(solo_configs(cfg))
    ls = train_steps(pop, initial_loop_state(pop))
    t_train, c_train = time.perf_counter() - t0, time.process_time() - c0
    evaluation = evaluation_episodes(pop)
    t_eval, c_eval = time.perf_counter() - t0 - t_train, time.process_time() - c0 - c_train
    summary = summarise(
        pop,
        ls.rows,
        None,
        ls.failed,
        row_steps=ls.row_steps,
        total_steps=ls.agent_steps.tolist(),
        evaluation=evaluation,
    )
    close = getattr(pop.env, "close", None)
    if callable(close):
        close()
    budget = cfg.steps
    agents = []
    for entry in summary["agents"]:
        k = entry["agent"]
        mine = [(r.ret, s) for r, s in zip(ls.rows, ls.row_steps, strict=True) if r.agent == k]
        keep = ("seed", "episodes", "total_steps", "return_last100", "eval_return100", "solved_step", "failed")
        agents.append(
            {
                **{key: entry[key] for key in keep},
                "curve": binned_curve([r for r, _ in mine], [s for _, s in mine], budget),
            }
        )
    som = pop.cfgs[0].agent.som
    print(
        f"{task:>11} {method:>8}: train {t_train:6.1f} s, eval {t_eval:5.1f} s, eval_return100 median "
        f"{statistics.median(a['eval_return100'] for a in agents):8.2f}",
        flush=True,
    )
    learner = pop.cfgs[0].agent.learner
    return {
        "label": f"SOM {LEARNER_NAMES.get(learner, learner)} (shipped)" if method == "som" else LABELS[method],
        "status": "ok",
        "learner": learner,
        "run": {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "load_end": _load()},
        "config": f"configs/{config}",
        "overrides": overrides,
        "steps": budget,
        "map": [som.rows, som.cols] if pop.cfgs[0].agent.value == "som" and method != "random" else None,
        "params": pop.value.num_parameters() if pop.value is not None and method != "random" else 0,
        "train_s": t_train,
        "eval_s": t_eval,
        "train_cpu_s": c_train,
        "eval_cpu_s": c_eval,
        "agents": agents,
    }


# ------------------------------------------------------------------------------------------------------ tables


def _evals(block: dict[str, Any]) -> list[float]:
    return [float(a["eval_return100"]) for a in block["agents"]]


def _q(xs: list[float]) -> str:
    lo, med, hi = quartiles(xs)
    return f"{med:.1f} [{lo:.1f}, {hi:.1f}]"


def _learner(block: dict[str, Any] | None) -> str:
    """The learner of a SOM block (blocks from before it was recorded ran TD(0) with the model)."""
    return LEARNER_NAMES.get((block or {}).get("learner", "td0_model"), "?").replace(" with the model", "")


def _yes(ok: bool) -> str:
    return "**met**" if ok else "**not met**"


def tables(raw: dict[str, Any], tuning: dict[str, Any] | None = None) -> str:
    """control.md from the raw JSON (and the tuning sweeps, when given)."""
    meta = raw["meta"]
    n = int(meta["seeds"])
    parts = len(meta.get("parts", []))
    spent = f"of wall time summed over {parts} processes, some run side by side" if parts else "in all"
    lines = [
        "# The control suite: SOM value functions against published DQN (issue 14)",
        "",
        f"Generated from `{meta['raw']}` by `{meta['script']}` (`--tables-only` regenerates it). Command: "
        f"`{meta['command']}` ({meta['date']}, torch {meta['torch']}, {meta['threads']} thread, "
        f"{meta['seconds']:.0f} s {spent}). {held_out_line(meta)}",
        "",
        "Measure: `eval_return100`, the mean return of 100 greedy episodes per agent on fresh seeds after "
        "training (the agent's seed + 1,000,000; summary.json's evaluation protocol). Anchors: RL Baselines3 "
        "Zoo's DQN and CleanRL's DQN (`dqn.py`, 500,000 steps), the published final evaluations the issue "
        "quotes; they are other people's runs, not rerun here.",
        "",
        "## Goals",
        "",
        "| goal | published anchor | ours | |",
        "| --- | --- | --- | --- |",
    ]
    res = raw["results"]
    for task, spec in TASKS.items():
        shipped = shipped_som(res, task)
        td0 = res.get(task, {}).get("som_td0")
        rows = [(shipped, f"SOM {_learner(shipped)} (`{task}.yaml`)")] if shipped else []
        if td0 is not shipped or not shipped:
            rows.append((td0, f"SOM TD(0) (`{td0_config(task)}`)"))
        zoo, zoo_steps = spec["zoo"]
        need = math.ceil(spec["goal_seeds"] * n / 20)
        anchor = f"RL Zoo DQN {zoo:g} after {zoo_steps:,}; CleanRL DQN {spec['cleanrl']:g} after 500k"
        for block, name in rows:
            budget = (block or {}).get("steps", spec["steps"])  # the task's, or --steps (a stretch goal)
            goal = f"{spec['gym']}: {name} eval >= {spec['goal']:g} on >= {need}/{n} seeds after {budget:,} steps"
            if not block or block.get("status") != "ok":
                lines.append(f"| {goal} | {anchor} | not run | **not measured** |")
                continue
            ev = _evals(block)
            hit = sum(e >= spec["goal"] for e in ev)
            lines.append(
                f"| {goal} | {anchor} | {hit}/{len(ev)} seeds; median {_q(ev)}; mean {statistics.mean(ev):.1f} | "
                f"{_yes(hit >= need)} |"
            )
    for task, spec in TASKS.items():
        block = res.get(task, {}).get("qsom")
        goal = f"{spec['gym']}: Q-SOM mean eval > CleanRL DQN after {QSOM_STEPS:,} steps"
        anchor = f"CleanRL DQN {spec['cleanrl']:g} after 500k"
        if not block or block.get("status") != "ok":
            lines.append(f"| {goal} | {anchor} | not run | **not measured** |")
            continue
        ev = _evals(block)
        m = statistics.mean(ev)
        lines.append(f"| {goal} | {anchor} | mean {m:.1f}; median {_q(ev)} | {_yes(m > spec['cleanrl'])} |")
    for task, spec in TASKS.items():
        block = shipped_som(res, task)
        goal = f"{spec['gym']}: all {n} seeds of SOM {_learner(block)} as one population in < {WALL_GOAL_S:.0f} s"
        if not block or block.get("status") != "ok":
            lines.append(f"| {goal} | one DQN seed takes minutes | not run | **not measured** |")
            continue
        wall = block["train_s"] + block["eval_s"]
        cpu = block.get("train_cpu_s", 0.0) + block.get("eval_cpu_s", 0.0) if "train_cpu_s" in block else None
        if wall < WALL_GOAL_S or cpu is not None:
            verdict = _yes(wall < WALL_GOAL_S or (cpu is not None and cpu < WALL_GOAL_S))
        else:
            verdict = "**not measured** (wall time under load only)"
        ours = f"wall {wall:.0f} s (training {block['train_s']:.0f} s, evaluation {block['eval_s']:.0f} s)"
        if cpu is not None:
            ours = f"CPU {cpu:.0f} s on one thread; {ours}"
        lines.append(f"| {goal} | one DQN seed takes minutes | {ours} | {verdict} |")
    loads = [m.get("load") for m in meta.get("parts", [meta])]
    lines += [
        "",
        "Wall times are one process, one torch thread, on the shared 2-core machine while other engineers' jobs "
        f"ran on it (load averages at the end of each run: {loads}); a wall time at a load of L on 2 cores is "
        "about L/2 times the unloaded one. The CPU time of the one thread (where recorded) is the better measure "
        "of the unloaded wall time.",
        "",
        "## Every method",
        "",
        "Median [IQR] over the seeds; `solved` counts agents whose training reached the spec's "
        "`reward_threshold` over 100 consecutive episodes (summary.json's `solved_step`, median steps).",
        "",
        "| task | method | budget | map | eval_return100 | mean | return_last100 | solved | floats | train + eval |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for task, spec in TASKS.items():
        for method in METHODS:
            block = res.get(task, {}).get(method)
            if block is None or (method == "som" and block.get("status") != "ok"):
                continue
            if block.get("status") != "ok":
                lines.append(f"| {spec['gym']} | {LABELS[method]} | - | - | {block['status']} | | | | | |")
                continue
            ev = _evals(block)
            last = [float(a["return_last100"]) for a in block["agents"] if a["return_last100"] is not None]
            solved = [a["solved_step"] for a in block["agents"] if a["solved_step"] is not None]
            sol = f"{len(solved)}/{len(ev)}" + (f" ({statistics.median(solved):,.0f})" if solved else "")
            size = f"{block['map'][0]}x{block['map'][1]}" if block.get("map") else "-"
            lines.append(
                f"| {spec['gym']} | {block['label']} | {block['steps']:,} | {size} | {_q(ev)} | "
                f"{statistics.mean(ev):.1f} | {_q(last) if last else '-'} | {sol} | {block['params']} | "
                f"{block['train_s']:.0f} + {block['eval_s']:.0f} s |"
            )
    lines += [
        "",
        "Learning curves: `control_<task>.png` (return against env steps, median and IQR over the seeds, "
        "the DQN anchors as dashed lines; the x axis of the Q-SOM runs goes to its 100,000 steps).",
        "",
    ]
    if raw.get("notes"):
        lines += ["## Notes", "", *[f"- {x}" for x in raw["notes"]], ""]
    if tuning:
        lines += tuning_tables(tuning)
    return "\n".join(lines)


def plot(raw: dict[str, Any], task: str, path: Path) -> None:
    """control_<task>.png: median and IQR of the binned curves, the DQN anchors as reference lines."""
    import numpy as np

    from somtd.viz import new_figure, save_png

    spec = TASKS[task]
    fig = new_figure(6.0, 3.6, dpi=100)
    ax = fig.add_subplot(1, 1, 1)
    colours = {"som": "tab:purple", "som_td0": "tab:blue", "qsom": "tab:orange", "random": "tab:grey"}
    for method, colour in colours.items():
        block = raw["results"].get(task, {}).get(method)
        if not block or block.get("status") != "ok":
            continue
        curves = np.array(
            [[np.nan if v is None else v for v in a["curve"]] for a in block["agents"]], dtype=float
        )  # [A, T]
        x = (np.arange(BINS) + 1) * block["steps"] / BINS
        with warnings.catch_warnings():  # bins before an agent's first finished episode are empty (NaN)
            warnings.simplefilter("ignore", RuntimeWarning)
            lo, med, hi = np.nanpercentile(curves, [25, 50, 75], axis=0)
        n = curves.shape[0]
        ax.plot(x, med, color=colour, lw=1.4, label=f"{block['label']} ({n} seeds)")
        ax.fill_between(x, lo, hi, color=colour, alpha=0.2, lw=0)
    zoo, zoo_steps = spec["zoo"]
    ax.axhline(zoo, color="tab:green", ls="--", lw=1, label=f"RL Zoo DQN {zoo:g} ({zoo_steps // 1000}k steps)")
    ax.axhline(spec["cleanrl"], color="tab:red", ls="--", lw=1, label=f"CleanRL DQN {spec['cleanrl']:g} (500k)")
    ax.axhline(spec["goal"], color="black", ls=":", lw=1, label=f"goal {spec['goal']:g}")
    ax.set_xlabel("env steps per agent")
    ax.set_ylabel("training episode return")
    ax.set_title(f"{spec['gym']}: median and IQR over seeds", fontsize=9)
    ax.legend(fontsize=6, loc="best")
    fig.subplots_adjust(bottom=0.14)
    save_png(fig, path, max_bytes=None)


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, run, write the raw JSON, the table and the figures."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--seed0", type=int, default=1000, help="first seed (held out: tuning used seeds < 1000)")
    p.add_argument("--tasks", default=",".join(TASKS), help="comma-separated subset of " + ",".join(TASKS))
    p.add_argument("--methods", default=",".join(METHODS), help="comma-separated subset of " + ",".join(METHODS))
    p.add_argument("--out", default=str(ROOT / "docs" / "results"))
    p.add_argument("--tables-only", action="store_true", help="only regenerate control.md and the PNGs")
    p.add_argument(
        "--quick", action="store_true", help="2 seeds, tiny budgets, into a temporary directory (about a minute)"
    )
    p.add_argument(
        "--steps",
        type=int,
        help="env steps per agent for every method but the Q-SOM, instead of each task's budget (e.g. CartPole's "
        "stretch goal, 20,000; use another --out than docs/results)",
    )
    p.add_argument(
        "--qsom-env",
        choices=("native", "gym"),
        default="native",
        help="the Q-SOM's env: the native batched env (default) or Gymnasium's own through gym:<ID> (one "
        "Python vector env per agent, several times the CPU per step)",
    )
    p.add_argument(
        "--note",
        action="append",
        default=[],
        help="with --merge: a note appended to control.md's notes (after the merged raw JSON's own notes, which "
        "--merge keeps; a note already there is not repeated); to reword a kept note, --drop-note it",
    )
    p.add_argument(
        "--drop-note",
        action="append",
        default=[],
        metavar="PREFIX",
        help="with --merge: drop the kept notes that begin with PREFIX (then --note adds the new wording)",
    )
    p.add_argument(
        "--collect-tuning",
        nargs="+",
        metavar="DIR",
        help=f"write {TUNING} from somtd-sweep directories (the tuning record), then the tables",
    )
    p.add_argument(
        "--add-tuning",
        nargs="+",
        metavar="DIR",
        help=f"append somtd-sweep directories to {TUNING} (a sweep of the same name is replaced), then the tables",
    )
    p.add_argument(
        "--merge",
        nargs="+",
        metavar="DIR",
        help="combine the raw JSON of runs written to other --out directories (tasks run as separate processes)",
    )
    argv = sys.argv[1:] if argv is None else argv
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    out = Path(tempfile.mkdtemp(prefix="control_quick_")) if args.quick else Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tasks = [t for t in args.tasks.split(",") if t]
    methods = [m for m in args.methods.split(",") if m]
    bad = [t for t in tasks if t not in TASKS] + [m for m in methods if m not in METHODS]
    if bad:
        print(f"error: --tasks/--methods: unknown {', '.join(bad)}", file=sys.stderr)
        return 2
    if args.steps is not None and args.steps < 1:
        print(f"error: --steps: must be a positive number of env steps, got {args.steps}", file=sys.stderr)
        return 2
    if (args.note or args.drop_note) and not args.merge:
        print("error: --note/--drop-note: only with --merge", file=sys.stderr)
        return 2
    if args.seeds < 1 or args.seed0 < 0:
        print(
            f"error: --seeds/--seed0: need --seeds >= 1 and --seed0 >= 0, got {args.seeds}, {args.seed0}",
            file=sys.stderr,
        )
        return 2
    reads_out = args.tables_only and not (args.merge or args.collect_tuning or args.add_tuning)
    needed = [("--merge", Path(d) / RAW) for d in args.merge or ()] + [("--tables-only", out / RAW)] * reads_out
    needed += [("--add-tuning", out / TUNING)] if args.add_tuning else []
    for flag, dirs in (("--collect-tuning", args.collect_tuning), ("--add-tuning", args.add_tuning)):
        needed += [(flag, Path(d) / name) for d in dirs or () for name in ("meta.json", "sweep.csv")]
    missing = [(flag, path) for flag, path in needed if not path.is_file()]
    if missing:
        print(f"error: {missing[0][0]}: no file {missing[0][1]}", file=sys.stderr)
        return 2
    if args.collect_tuning:
        (out / TUNING).write_text(json.dumps(collect_tuning(args.collect_tuning), indent=1) + "\n")
    if args.add_tuning:
        record = json.loads((out / TUNING).read_text())
        added = collect_tuning(args.add_tuning)["sweeps"]
        names = {sw["name"] for sw in added}
        record["sweeps"] = [sw for sw in record["sweeps"] if sw["name"] not in names] + added
        (out / TUNING).write_text(json.dumps(record, indent=1) + "\n")
    if (args.collect_tuning or args.add_tuning) and not args.merge:
        raw = json.loads((out / RAW).read_text()) if (out / RAW).exists() else {"meta": None, "results": {}}
    elif args.merge:
        parts = [json.loads((Path(d) / RAW).read_text()) for d in args.merge]
        raw = merge_raw(parts, args.note, args.drop_note)
        (out / RAW).write_text(json.dumps(raw, indent=1) + "\n")
    elif args.tables_only:
        raw = json.loads((out / RAW).read_text())
    else:
        seeds = 2 if args.quick else args.seeds
        t0 = time.perf_counter()
        meta = make_meta("reproduce_control.py", RAW, argv, args.seed0, seeds)
        meta["load_before"] = _load()
        old = out / RAW
        raw = json.loads(old.read_text()) if old.exists() and not args.quick else {"results": {}}
        raw["meta"] = meta
        raw["anchors"] = {t: {"zoo": s["zoo"], "cleanrl": s["cleanrl"], "goal": s["goal"]} for t, s in TASKS.items()}
        for task in tasks:
            for method in methods:
                block = run_method(task, method, seeds, args.seed0, args.quick, args.qsom_env, args.steps)
                raw["results"].setdefault(task, {})[method] = block
        meta["seconds"] = time.perf_counter() - t0
        meta["load"] = _load()
        (out / RAW).write_text(json.dumps(raw, indent=1) + "\n")
    tuning = json.loads((out / TUNING).read_text()) if (out / TUNING).exists() and not args.quick else None
    if raw["meta"] is None:
        print(f"wrote {out / TUNING}")
        return 0
    (out / "control.md").write_text(tables(raw, tuning))
    for task in TASKS:
        if task in raw["results"]:
            plot(raw, task, out / f"control_{task}.png")
    print((out / "control.md").read_text())
    if args.quick:
        shutil.rmtree(out)
    else:
        print(f"wrote {out}")
    return 0


def _load() -> list[float]:
    """The machine's 1/5/15-minute load averages (the runs share 2 cores with other work)."""
    try:
        import os

        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []


if __name__ == "__main__":
    sys.exit(main())
