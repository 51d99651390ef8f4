"""Reproduce the paper's Khepera experiment (figures 5 and 6): SOM TD(0) against a table and a random policy.

Each method runs its seeds as one batched population (``agents``) through the same code path as
``somtd-train``. Seeds start at 1000 (``--seed0``): the defaults were tuned on seeds below 1000, so the
reported seeds are held out. ``configs/khepera.yaml`` pre-classifies with the batch map (``pretrain.mode:
batch``); the ``som_online_pretrain`` row uses the paper's sequential rule instead. Writes into
``docs/results/``:

- ``khepera_raw.json``: per method its overrides, wall time, per-seed collisions over the first and last 10
  episodes, metres per episode, the ``failed`` flag of every agent, plus a ``meta`` block (command, seeds);
- ``khepera_table.md``: generated from the raw JSON by ``results_tables.khepera_table``;
- ``khepera.png``: collisions per episode, mean and IQR band per method (like figure 6);
- ``khepera_variants.png``: collisions per episode of the SOM variants (model reward, forward reward, online
  pre-classification);
- ``khepera_prototypes.png``: the trained 30x30 map of the first seed, each prototype drawn as a small robot
  with its 8 sensor activations, coloured by its learned value (like figure 5).

``khepera.md`` is the written discussion around the table.

The driving robot's methods, training and evaluation are in ``_khepera_driving.py``; every generated part of
``khepera.md`` and the driving pictures in ``_khepera_docs.py`` (from the raw JSON alone); this file runs the parts.

``--part diagnosis`` (``khepera_diagnosis.py``) logs the look-ahead's terms of robots whose V takes part;
``--part reversal`` (``khepera_reversal.py``) tunes the turn-reversal cost on seeds below 1000;
``--part contact`` (``khepera_reversal.py``) tunes the contact penalty, without and with sensor noise, on seeds below
1000 in office and cluttered.

Usage: python scripts/reproduce_khepera.py [--seeds 20] [--seed0 1000] [--episodes 100] [--out docs/results]
                                           [--runs DIR] [--methods som,table,...]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

import khepera_diagnosis  # noqa: E402
import khepera_reversal  # noqa: E402
from _khepera_docs import (  # noqa: E402
    DRIVING_END,
    THRESHOLD_END,
    THRESHOLD_START,
    draw,
    driving_section,
    insert_section,
    put_section,
    threshold_section,
)
from _khepera_driving import (  # noqa: E402
    DRIVING_ARENAS,
    DRIVING_METHODS,
    NOISE_STD,
    TUNING_ARENAS,
    mean,
    median,
    train_figures,
    train_method,
    train_population,
)
from results_tables import khepera_table, make_meta  # noqa: E402

from somtd.config import load_config  # noqa: E402
from somtd.population import build_population, solo_configs  # noqa: E402
from somtd.run.plot import plot_runs  # noqa: E402
from somtd.run.rollout import greedy_episodes  # noqa: E402
from somtd.viz import khepera_prototypes_image, save_png  # noqa: E402

METHODS = {
    "som": ["agent.model_reward=false"],
    "table": ["agent.value=table", "agent.model_reward=false"],
    "random": ["agent.learner=random"],
    "som_online_pretrain": ["agent.model_reward=false", "pretrain.mode=online"],
    "som_model_reward": ["agent.model_reward=true"],
    "som_forward": ["agent.model_reward=false", "env.khepera.forward_reward=5.0"],
}
LABELS = {
    "som": "SOM 30x30, V only, batch-map pre-classification (default)",
    "table": "look-up table, 256 binarised states",
    "random": "random policy",
    "som_online_pretrain": "SOM 30x30, V only, the paper's sequential pre-classification",
    "som_model_reward": "SOM 30x30, look-ahead sees r(s, a)",
    "som_forward": "SOM 30x30, forward_reward 5/m",
}


def _names(args: argparse.Namespace, known: dict) -> list[str] | None:
    """The part's ``--methods`` (all of ``known`` when empty), or None after saying which are unknown."""
    names = [m for m in (args.methods or ",".join(known)).split(",") if m]
    unknown = sorted(set(names) - set(known))
    if unknown:
        print(f"error: --methods: unknown {', '.join(unknown)} (known: {', '.join(known)})")
        return None
    return names


def driving(args: argparse.Namespace, argv: list[str]) -> int:
    """``--part driving``: train every method in office, evaluate it greedily in every arena, write the doc."""
    out, runs = Path(args.out), Path(args.runs)
    raw_path = out / "khepera_driving_raw.json"
    if args.doc_only:
        raw = json.loads(raw_path.read_text())
    elif args.merge_from:  # partial runs (--methods subsets run side by side) -> one raw JSON
        parts = [json.loads((Path(d) / "khepera_driving_raw.json").read_text()) for d in args.merge_from.split(",")]
        meta = dict(parts[0]["meta"])
        meta["command"] = " && ".join(
            [*(q["meta"]["command"] for q in parts), f"python scripts/{Path(__file__).name} {' '.join(argv)}"]
        )
        meta["seconds"] = sum(q["meta"]["seconds"] for q in parts)
        meta["wall_note"] = "the partial runs ran side by side; seconds is the sum of their wall times"
        for q in parts[1:]:
            for key in ("seed0", "seeds", "episodes", "eval_episodes", "arenas", "noise_std"):
                if q["meta"][key] != meta[key]:
                    print(f"error: --merge-from: {key} differs between the partial runs")
                    return 2
        methods = {}
        for q in parts:
            methods.update(q["methods"])
        raw = {"meta": meta, "methods": {m: methods[m] for m in DRIVING_METHODS if m in methods}}
        out.mkdir(parents=True, exist_ok=True)
        raw["meta"]["pictures"] = draw(raw, out)
        raw_path.write_text(json.dumps(raw, indent=1))
    else:
        out.mkdir(parents=True, exist_ok=True)
        runs.mkdir(parents=True, exist_ok=True)
        t_all = time.perf_counter()
        arenas = [a for a in args.arenas.split(",") if a]
        names = _names(args, DRIVING_METHODS)
        if names is None:
            return 2
        old = json.loads(raw_path.read_text()) if args.merge and raw_path.is_file() else None
        meta = make_meta(
            "reproduce_khepera.py",
            "khepera_driving_raw.json",
            argv,
            args.seed0,
            args.seeds,
            episodes=args.episodes,
            eval_episodes=args.eval_episodes,
            arenas=arenas,
            noise_std=NOISE_STD,
        )
        k = load_config("khepera.yaml").env
        meta["free_space_distance"] = k.khepera.forward_speed * k.khepera.step_duration * k.max_steps
        methods = dict(old["methods"]) if old else {}
        for name in names:
            methods[name] = train_method(name, args, runs, arenas)
        meta["seconds"] = time.perf_counter() - t_all + (old["meta"]["seconds"] if old else 0.0)
        if old:
            meta["command"] = old["meta"]["command"] + " && " + meta["command"]
            if "wall_note" in old["meta"]:  # the kept methods' seconds were summed over side-by-side runs
                meta["wall_note"] = old["meta"]["wall_note"]
        order = [m for m in DRIVING_METHODS if m in methods]
        raw = {"meta": meta, "methods": {m: methods[m] for m in order}}
        raw["meta"]["pictures"] = draw(raw, out)
        raw_path.write_text(json.dumps(raw, indent=1))
    insert_section(out / "khepera.md", driving_section(raw))
    print(driving_section(raw))
    return 0


THRESHOLDS = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
"""``--part threshold``: the Braitenberg thresholds tried on the tuning arenas."""


def _thresholds(seed0: int, seeds: int, eval_episodes: int) -> list[dict]:
    """Every threshold of ``THRESHOLDS`` on each tuning arena: per seed its greedy collisions and distance."""
    rows = []
    for thr in THRESHOLDS:
        row = {"threshold": thr}
        for arena in TUNING_ARENAS:
            over = [
                "agent.learner=braitenberg",
                f"agent.braitenberg.threshold={thr}",
                f"seed={seed0}",
                f"agents={seeds}",
                f"env.khepera.arena={arena}",
                f"env.num_envs={eval_episodes}",
            ]
            cfg = load_config("khepera.yaml", over)
            pop = build_population(solo_configs(cfg))
            ev = greedy_episodes(pop.learner, pop.env, pop.seeds)
            row[arena] = {"collisions": ev.collisions.mean(1).tolist(), "distance": ev.distance.mean(1).tolist()}
        rows.append(row)
        print(f"threshold {thr:g}: " + ", ".join(f"{a} {median(row[a]['distance']):.3f} m" for a in TUNING_ARENAS))
    return rows


def threshold(args: argparse.Namespace, argv: list[str]) -> int:
    """``--part threshold``: Braitenberg thresholds on the tuning arenas, seeds below 1000 (no training)."""
    return _tuning_part(
        args,
        argv,
        "khepera_threshold_raw.json",
        "rows",
        lambda seed0, seeds: _thresholds(seed0, seeds, args.eval_episodes),
        threshold_section,
        (THRESHOLD_START, THRESHOLD_END),
        DRIVING_END,
        eval_episodes=args.eval_episodes,
        arenas=list(TUNING_ARENAS),
    )


def figure6(args: argparse.Namespace, argv: list[str]) -> int:
    """``--part figure6``: the learning curves of figure 6 (``khepera_fig6.yaml`` and its variants)."""
    methods = _names(args, METHODS)
    if methods is None:
        return 2
    out, runs = Path(args.out), Path(args.runs)
    out.mkdir(parents=True, exist_ok=True)
    if runs.exists():
        shutil.rmtree(runs)
    runs.mkdir(parents=True)
    t_all = time.perf_counter()
    meta = make_meta("reproduce_khepera.py", "khepera_raw.json", argv, args.seed0, args.seeds, episodes=args.episodes)
    results = {}
    for name in methods:
        overrides = [*METHODS[name], f"seed={args.seed0}", f"agents={args.seeds}", f"episodes={args.episodes}"]
        cfg = load_config("khepera_fig6.yaml", overrides)
        pop, res, secs = train_population(cfg, runs / name)
        f = train_figures(res, args.seeds)
        results[name] = {
            "label": LABELS[name],
            "overrides": overrides,
            "seconds": secs,
            "steps": args.seeds * args.episodes * cfg.env.max_steps,
            "seeds": f["seeds"],
            "first10": f["first10"],
            "last10": f["last10"],
            "dist10": f["dist10"],
            "failed": f["failed"],
            "params": pop.value.num_parameters() if pop.value is not None else 0,
        }
        if name == "som":
            img = khepera_prototypes_image(
                pop.value.w[0].cpu().numpy(),
                pop.value.v[0].cpu().numpy(),
                pop.value.rows,
                pop.value.cols,
                title=f"30x30 map of seed {args.seed0} after training: prototypes coloured by learned value",
            )
            save_png(img, out / "khepera_prototypes.png", max_bytes=None)
        r = results[name]
        print(
            f"{name:>19}: {secs:6.1f}s, collisions first10 {mean(r['first10']):.2f} last10 "
            f"{mean(r['last10']):.2f}, distance last10 {mean(r['dist10']):.3f} m, {sum(r['failed'])} failed",
            flush=True,
        )

    variants = ("som", "som_online_pretrain", "som_model_reward", "som_forward")
    for fname, metric, names in (
        ("khepera.png", "collisions", [m for m in ("som", "table", "random") if m in results]),
        ("khepera_variants.png", "collisions", [m for m in variants if m in results]),
    ):
        if names:
            fig = plot_runs(
                [runs / n for n in names],
                metric=metric,
                labels=[LABELS[n] for n in names],
                smooth_window=5,
                title=f"Khepera, office arena: collisions per episode (mean of last 5, IQR band, seeds "
                f"{args.seed0}-{args.seed0 + args.seeds - 1})",
            )
            save_png(fig, out / fname, max_bytes=None)

    meta["seconds"] = time.perf_counter() - t_all
    raw = {"meta": meta, "methods": results}
    (out / "khepera_raw.json").write_text(json.dumps(raw, indent=1))
    text = khepera_table(raw)
    (out / "khepera_table.md").write_text(text)
    print(text)
    return 0


def _tuning_part(
    args: argparse.Namespace,
    argv: list[str],
    raw_name: str,
    key: str,
    run: Callable[[int, int], Any],
    section: Callable[[dict], str],
    markers: tuple[str, str],
    after: str,
    **extra: Any,
) -> int:
    """The frame of the parts that tune on seeds below 1000 (threshold, diagnosis, reversal, contact).

    ``--seed0`` is kept below 1000 (0 when it is not) and ``--seeds`` cut to fit; ``run(seed0, seeds)`` trains and
    evaluates the part's settings, printing each as it finishes; its result goes under ``key`` beside the meta block
    (``extra`` added to it) into ``raw_name`` in ``--out``, and ``section`` of that raw JSON replaces the part's
    ``markers`` in khepera.md (or goes in after the marker ``after``).
    """
    out = Path(args.out)
    seed0 = args.seed0 if args.seed0 < 1000 else 0
    seeds = min(args.seeds, 1000 - seed0)
    t0 = time.perf_counter()
    meta = make_meta("reproduce_khepera.py", raw_name, argv, seed0, seeds, **extra)
    result = run(seed0, seeds)
    meta["seconds"] = time.perf_counter() - t0
    raw = {"meta": meta, key: result}
    (out / raw_name).write_text(json.dumps(raw, indent=1))
    text = section(raw)
    put_section(out / "khepera.md", text, *markers, after=after)
    print(text)
    return 0


def _trained(args: argparse.Namespace) -> dict[str, int]:
    """The meta entries of a tuning part that trains: its training and greedy episodes."""
    return {"episodes": args.episodes, "eval_episodes": args.eval_episodes}


def diagnosis(args: argparse.Namespace, argv: list[str]) -> int:
    """``--part diagnosis``: the look-ahead terms of V-using robots (``khepera_diagnosis.py``), seeds < 1000."""
    names = _names(args, khepera_diagnosis.SETTINGS)
    if names is None:
        return 2

    def run(seed0: int, seeds: int) -> dict:
        settings = {}
        for name in names:
            settings[name] = khepera_diagnosis.run_setting(name, seed0, seeds, args.episodes, args.eval_episodes)
            print(f"{name}: {settings[name]['seconds']:.0f} s", flush=True)
        return settings

    markers = (khepera_diagnosis.DIAGNOSIS_START, khepera_diagnosis.DIAGNOSIS_END)
    return _tuning_part(
        args,
        argv,
        "khepera_diagnosis_raw.json",
        "settings",
        run,
        khepera_diagnosis.diagnosis_section,
        markers,
        THRESHOLD_END,
        **_trained(args),
    )


def reversal(args: argparse.Namespace, argv: list[str]) -> int:
    """``--part reversal``: the turn-reversal cost x gamma on khepera.yaml (``khepera_reversal.py``), seeds < 1000."""

    def run(seed0: int, seeds: int) -> list[dict]:
        costs = []
        for cost in khepera_reversal.COSTS:
            costs.append(khepera_reversal.run_cost(cost, seed0, seeds, args.episodes, args.eval_episodes))
            print(f"cost {cost:g}: {costs[-1]['seconds']:.0f} s", flush=True)
        return costs

    markers = (khepera_reversal.REVERSAL_START, khepera_reversal.REVERSAL_END)
    return _tuning_part(
        args,
        argv,
        "khepera_reversal_raw.json",
        "costs",
        run,
        khepera_reversal.reversal_section,
        markers,
        khepera_diagnosis.DIAGNOSIS_END,
        **_trained(args),
    )


def contact(args: argparse.Namespace, argv: list[str]) -> int:
    """``--part contact``: contact penalty x sensor noise on khepera.yaml (``khepera_reversal.py``), seeds < 1000."""

    def run(seed0: int, seeds: int) -> list[dict]:
        settings = []
        for noise in khepera_reversal.CONTACT_NOISE:
            for reward in khepera_reversal.CONTACT_REWARDS:
                s = khepera_reversal.run_contact(reward, noise, seed0, seeds, args.episodes, args.eval_episodes)
                settings.append(s)
                figs = ", ".join(
                    f"{a} {np.mean(e['collisions']):.2f} coll ({sum(c > 0 for c in e['collisions'])} seeds), "
                    f"{np.mean(e['distance']):.3f} m"
                    for a, e in s["eval"].items()
                )
                print(f"reward {reward:g} noise {noise:g}: {figs} ({s['seconds']:.0f} s)", flush=True)
        return settings

    markers = (khepera_reversal.CONTACT_START, khepera_reversal.CONTACT_END)
    return _tuning_part(
        args,
        argv,
        "khepera_contact_tuning_raw.json",
        "settings",
        run,
        khepera_reversal.contact_section,
        markers,
        khepera_reversal.REVERSAL_END,
        **_trained(args),
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--part", choices=("driving", "figure6", "threshold", "diagnosis", "reversal", "contact"), default="driving"
    )
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--seed0", type=int, default=1000, help="first seed (held out: tuning used seeds < 1000)")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--eval-episodes", type=int, default=20, help="driving: greedy episodes per agent and arena")
    p.add_argument("--arenas", default=",".join(DRIVING_ARENAS), help="driving: evaluation arenas")
    p.add_argument("--out", default=str(ROOT / "docs" / "results"))
    p.add_argument("--runs", default=str(ROOT / "runs" / "reproduce_khepera"))
    p.add_argument("--methods", default="", help="comma-separated subset (default all of the part)")
    p.add_argument("--merge", action="store_true", help="driving: keep the other methods of the existing raw JSON")
    p.add_argument(
        "--merge-from", default="", help="driving: comma-separated --out dirs of partial runs to combine (no training)"
    )
    p.add_argument("--doc-only", action="store_true", help="driving: regenerate the doc section from the raw JSON")
    argv = sys.argv[1:] if argv is None else argv
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    if args.part == "figure6":
        return figure6(args, argv)
    if args.part == "threshold":
        return threshold(args, argv)
    if args.part == "diagnosis":
        return diagnosis(args, argv)
    if args.part == "reversal":
        return reversal(args, argv)
    if args.part == "contact":
        return contact(args, argv)
    return driving(args, argv)


if __name__ == "__main__":
    sys.exit(main())
