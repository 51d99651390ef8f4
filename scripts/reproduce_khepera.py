"""Reproduce the paper's Khepera experiment (figures 5 and 6): SOM TD(0) against a table and a random policy.

Each method runs its seeds as one batched population (``agents``) through the same code path as
``somtd-train``. Writes into ``docs/results/``:

- ``khepera.png``: collisions per episode, mean and IQR band per method (like figure 6);
- ``khepera_variants.png``: collisions per episode of the SOM variants (model reward, forward reward);
- ``khepera_prototypes.png``: the trained 30x30 map of seed 0, each prototype drawn as a small robot with its
  8 sensor activations, coloured by its learned value (like figure 5);
- ``khepera_table.md`` (and ``khepera_raw.json``, the raw figures): collisions over the first and last 10
  episodes, distance, wall time, Mann-Whitney U tests. (``khepera.md`` is the written discussion around it.)

Usage: python scripts/reproduce_khepera.py [--seeds 20] [--episodes 100] [--out docs/results] [--runs DIR]
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from somtd.config import load_config  # noqa: E402
from somtd.run.plot import plot_runs  # noqa: E402
from somtd.population import build_population, solo_configs  # noqa: E402
from somtd.run.training import run_training  # noqa: E402
from somtd.viz import khepera_prototypes_image, save_png  # noqa: E402

METHODS = {
    "som": ["agent.model_reward=false"],
    "table": ["agent.value=table", "agent.model_reward=false"],
    "random": ["agent.learner=random"],
    "som_model_reward": ["agent.model_reward=true"],
    "som_forward": ["agent.model_reward=false", "env.khepera.forward_reward=5.0"],
}
LABELS = {
    "som": "SOM 30x30, V only (figure 6 setting)",
    "table": "look-up table, 256 binarised states",
    "random": "random policy",
    "som_model_reward": "SOM 30x30, look-ahead sees r(s, a)",
    "som_forward": "SOM 30x30, forward_reward 5/m",
}


def _mean(xs: list[float]) -> float:
    return sum(xs) / len(xs)


def _iqr(xs: list[float]) -> str:
    if len(xs) < 2:
        return f"{xs[0]:.2f}"
    q = statistics.quantiles(xs, n=4, method="inclusive")
    return f"{statistics.median(xs):.2f} [{q[0]:.2f}, {q[2]:.2f}]"


def _mwu(a: list[float], b: list[float]) -> str:
    try:
        from scipy.stats import mannwhitneyu
    except ImportError:
        return "-"
    return f"{mannwhitneyu(a, b, alternative='two-sided').pvalue:.3g}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--out", default=str(ROOT / "docs" / "results"))
    p.add_argument("--runs", default=str(ROOT / "runs" / "reproduce_khepera"))
    p.add_argument("--methods", default=",".join(METHODS), help="comma-separated subset of " + ",".join(METHODS))
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    out, runs = Path(args.out), Path(args.runs)
    out.mkdir(parents=True, exist_ok=True)
    if runs.exists():
        shutil.rmtree(runs)
    runs.mkdir(parents=True)
    methods = [m for m in args.methods.split(",") if m]
    results = {}
    for name in methods:
        cfg = load_config("khepera.yaml", [*METHODS[name], f"agents={args.seeds}", f"episodes={args.episodes}"])
        t0 = time.perf_counter()
        pop = build_population(solo_configs(cfg))
        res = run_training(cfg, runs / name, progress=False, pop=pop)
        secs = time.perf_counter() - t0
        rows = res.rows
        per_agent = {k: [r for r in rows if r.agent == k] for k in range(args.seeds)}
        results[name] = {
            "seconds": secs,
            "steps": args.seeds * args.episodes * cfg.env.max_steps,
            "first10": [_mean([r.collisions for r in per_agent[k][:10]]) for k in range(args.seeds)],
            "last10": [_mean([r.collisions for r in per_agent[k][-10:]]) for k in range(args.seeds)],
            "dist10": [_mean([r.distance for r in per_agent[k][-10:]]) for k in range(args.seeds)],
            "params": pop.value.num_parameters() if pop.value is not None else 0,
        }
        if name == "som":
            img = khepera_prototypes_image(
                pop.value.w[0].cpu().numpy(),
                pop.value.v[0].cpu().numpy(),
                pop.value.rows,
                pop.value.cols,
                title="30x30 map of seed 0 after training: prototypes coloured by learned value",
            )
            save_png(img, out / "khepera_prototypes.png", max_bytes=None)
        r = results[name]
        print(
            f"{name:>17}: {secs:6.1f}s, collisions first10 {_mean(r['first10']):.2f} last10 "
            f"{_mean(r['last10']):.2f}, distance last10 {_mean(r['dist10']):.3f} m",
            flush=True,
        )

    for fname, metric, names in (
        ("khepera.png", "collisions", [m for m in ("som", "table", "random") if m in results]),
        ("khepera_variants.png", "collisions", [m for m in ("som", "som_model_reward", "som_forward") if m in results]),
    ):
        if names:
            fig = plot_runs(
                [runs / n for n in names],
                metric=metric,
                labels=[LABELS[n] for n in names],
                smooth_window=5,
                title=f"Khepera, office arena: collisions per episode (mean of last 5, IQR band, {args.seeds} seeds)",
            )
            save_png(fig, out / fname, max_bytes=None)

    lines = [
        "# Khepera obstacle avoidance: SOM TD(0) against a look-up table and a random policy",
        "",
        f"Command: `python scripts/reproduce_khepera.py --seeds {args.seeds} --episodes {args.episodes}` "
        f"({time.strftime('%Y-%m-%d')}, torch {torch.__version__}, 1 thread, config `configs/khepera.yaml`).",
        "",
        "Collisions are steps that end in contact (reward -1 each) in a 50-step episode. Columns give the mean "
        "over seeds, then median [IQR] over seeds of each seed's mean per episode; p compares last-10 collisions "
        "with the random policy (Mann-Whitney U, two-sided).",
        "",
        "| method | params | collisions, first 10 | collisions, last 10 | median [IQR], last 10 | p vs random "
        "| metres per episode, last 10 | robot-steps/s |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name in methods:
        r = results[name]
        pv = _mwu(r["last10"], results["random"]["last10"]) if "random" in results and name != "random" else "-"
        lines.append(
            f"| {LABELS[name]} | {r['params']} | {_mean(r['first10']):.2f} | {_mean(r['last10']):.2f} "
            f"| {_iqr(r['last10'])} | {pv} | {_mean(r['dist10']):.3f} | {r['steps'] / r['seconds']:,.0f} |"
        )
    lines += [
        "",
        "![collisions](khepera.png)",
        "",
        "![variants](khepera_variants.png)",
        "",
        "![prototypes](khepera_prototypes.png)",
        "",
    ]
    (out / "khepera_table.md").write_text("\n".join(lines))
    (out / "khepera_raw.json").write_text(json.dumps(results, indent=1))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
