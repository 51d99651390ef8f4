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

Usage: python scripts/reproduce_khepera.py [--seeds 20] [--seed0 1000] [--episodes 100] [--out docs/results]
                                           [--runs DIR] [--methods som,table,...]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from results_tables import khepera_table, make_meta  # noqa: E402

from somtd.config import load_config  # noqa: E402
from somtd.population import build_population, solo_configs  # noqa: E402
from somtd.run.plot import plot_runs  # noqa: E402
from somtd.run.training import run_training  # noqa: E402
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


def _mean(xs: list[float]) -> float:
    return sum(xs) / len(xs)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--seed0", type=int, default=1000, help="first seed (held out: tuning used seeds < 1000)")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--out", default=str(ROOT / "docs" / "results"))
    p.add_argument("--runs", default=str(ROOT / "runs" / "reproduce_khepera"))
    p.add_argument("--methods", default=",".join(METHODS), help="comma-separated subset of " + ",".join(METHODS))
    argv = sys.argv[1:] if argv is None else argv
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    out, runs = Path(args.out), Path(args.runs)
    out.mkdir(parents=True, exist_ok=True)
    if runs.exists():
        shutil.rmtree(runs)
    runs.mkdir(parents=True)
    t_all = time.perf_counter()
    meta = make_meta("reproduce_khepera.py", "khepera_raw.json", argv, args.seed0, args.seeds, episodes=args.episodes)
    methods = [m for m in args.methods.split(",") if m]
    results = {}
    for name in methods:
        overrides = [*METHODS[name], f"seed={args.seed0}", f"agents={args.seeds}", f"episodes={args.episodes}"]
        cfg = load_config("khepera.yaml", overrides)
        t0 = time.perf_counter()
        pop = build_population(solo_configs(cfg))
        res = run_training(cfg, runs / name, progress=False, pop=pop)
        secs = time.perf_counter() - t0
        rows = res.rows
        per_agent = {k: [r for r in rows if r.agent == k] for k in range(args.seeds)}
        results[name] = {
            "label": LABELS[name],
            "overrides": overrides,
            "seconds": secs,
            "steps": args.seeds * args.episodes * cfg.env.max_steps,
            "seeds": [a["seed"] for a in res.summary["agents"]],
            "first10": [_mean([r.collisions for r in per_agent[k][:10]]) for k in range(args.seeds)],
            "last10": [_mean([r.collisions for r in per_agent[k][-10:]]) for k in range(args.seeds)],
            "dist10": [_mean([r.distance for r in per_agent[k][-10:]]) for k in range(args.seeds)],
            "failed": [bool(a["failed"]) for a in res.summary["agents"]],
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
            f"{name:>19}: {secs:6.1f}s, collisions first10 {_mean(r['first10']):.2f} last10 "
            f"{_mean(r['last10']):.2f}, distance last10 {_mean(r['dist10']):.3f} m, {sum(r['failed'])} failed",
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


if __name__ == "__main__":
    sys.exit(main())
