"""Reproduce the paper's gridworld figure (figure 3): look-up table vs 8x8 and 10x10 SOM value maps.

Each method runs its 20 seeds as one batched population (agents: 20) through the same code path as
``somtd-train``. Writes into ``docs/results/``:

- ``gridworld.png``: return per episode, median line and IQR band per method (somtd-plot's figure);
- ``gridworld_winner.png``: the same with the paper's winner readout;
- ``gridworld_table.md`` (and ``gridworld_raw.json``, the raw figures): episodes to the optimal return (median, IQR, how many seeds got there), greedy path
  lengths, a Mann-Whitney U p-value between each SOM and the table, and the memory of each value function.

Usage: python scripts/reproduce_gridworld.py [--seeds 20] [--episodes 100] [--out docs/results] [--runs DIR]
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
from somtd.viz import save_png  # noqa: E402

METHODS = {
    "table": ("configs/gridworld_table.yaml", []),
    "som8": ("configs/gridworld_som8.yaml", []),
    "som10": ("configs/gridworld.yaml", []),
    "som8_winner": ("configs/gridworld_som8.yaml", ["agent.som.readout=winner", "online.sigma=0.1"]),
    "som10_winner": ("configs/gridworld.yaml", ["agent.som.readout=winner", "online.sigma=0.1"]),
}
LABELS = {
    "table": "look-up table (289)",
    "som8": "SOM 8x8, soft readout",
    "som10": "SOM 10x10, soft readout",
    "som8_winner": "SOM 8x8, winner readout (online sigma 0.1)",
    "som10_winner": "SOM 10x10, winner readout (online sigma 0.1)",
}


def _quartiles(xs: list[float]) -> tuple[float, float, float]:
    if len(xs) == 1:
        return xs[0], xs[0], xs[0]
    q = statistics.quantiles(xs, n=4, method="inclusive")
    return q[0], statistics.median(xs), q[2]


def _mwu(a: list[float], b: list[float]) -> float | None:
    try:
        from scipy.stats import mannwhitneyu
    except ImportError:
        return None
    if not a or not b:
        return None
    return float(mannwhitneyu(a, b, alternative="two-sided").pvalue)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--out", default=str(ROOT / "docs" / "results"))
    p.add_argument("--runs", default=str(ROOT / "runs" / "reproduce_gridworld"))
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    out, runs = Path(args.out), Path(args.runs)
    out.mkdir(parents=True, exist_ok=True)
    if runs.exists():
        shutil.rmtree(runs)
    runs.mkdir(parents=True)
    results = {}
    for name, (cfg_path, extra) in METHODS.items():
        cfg = load_config(ROOT / cfg_path, [*extra, f"agents={args.seeds}", f"episodes={args.episodes}"])
        t0 = time.perf_counter()
        pop = build_population(solo_configs(cfg))
        res = run_training(cfg, runs / name, progress=False, pop=pop)
        secs = time.perf_counter() - t0
        results[name] = {"summary": res.summary, "seconds": secs, "params": pop.value.num_parameters()}
        agents = res.summary["agents"]
        n_opt = sum(a["episodes_to_optimal"] is not None for a in agents)
        print(f"{name:>13}: {secs:6.1f}s, optimal reached by {n_opt}/{len(agents)} seeds", flush=True)

    for fname, names in (
        ("gridworld.png", ["table", "som8", "som10"]),
        ("gridworld_winner.png", ["table", "som8_winner", "som10_winner"]),
    ):
        fig = plot_runs(
            [runs / n for n in names],
            metric="return",
            labels=[LABELS[n] for n in names],
            title=f"paper17: return per episode (mean line, IQR band over {args.seeds} seeds)",
        )
        ax = fig.axes[0]
        ax.set_ylim(-400, -40)
        save_png(fig, out / fname, max_bytes=None)

    shortest = results["table"]["summary"]["shortest_path"]
    never = args.episodes + 1
    lines = [
        "# Gridworld (paper17): SOM value maps against the look-up table",
        "",
        f"Command: `python scripts/reproduce_gridworld.py --seeds {args.seeds} --episodes {args.episodes}` "
        f"({time.strftime('%Y-%m-%d')}, torch {torch.__version__}, 1 thread).",
        "",
        f"Shortest path: {shortest} moves (53 cells, start included: the paper's '53 steps'); optimal return "
        f"-{shortest}. *Episodes to optimal* is the first training episode whose return is -{shortest}; seeds "
        f"that never got there count as {never} in the median/IQR and the test. *Greedy optimal* counts seeds "
        "whose greedy path after training (no exploration, no learning, ties to the lowest action) has "
        f"{shortest} moves; *within 10%* counts paths of at most {int(shortest * 1.1)} moves.",
        "",
        "| method | params | episodes to optimal: median [IQR] | reached | greedy optimal | greedy within 10% "
        "| p (MWU vs table) | wall time |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    eto = {}
    for name in METHODS:
        agents = results[name]["summary"]["agents"]
        e = [a["episodes_to_optimal"] if a["episodes_to_optimal"] is not None else never for a in agents]
        eto[name] = e
    for name in METHODS:
        agents = results[name]["summary"]["agents"]
        q1, med, q3 = _quartiles([float(x) for x in eto[name]])
        reached = sum(a["episodes_to_optimal"] is not None for a in agents)
        gl = [a["greedy_length"] for a in agents]
        g_opt = sum(g == shortest for g in gl)
        g_10 = sum(g is not None and g <= shortest * 1.1 for g in gl)
        pval = _mwu(eto[name], eto["table"]) if name != "table" else None
        lines.append(
            f"| {LABELS[name]} | {results[name]['params']} | {med:g} [{q1:g}, {q3:g}] | {reached}/{len(agents)} "
            f"| {g_opt}/{len(agents)} | {g_10}/{len(agents)} | {'-' if pval is None else f'{pval:.3g}'} "
            f"| {results[name]['seconds']:.0f} s |"
        )
    lines += [
        "",
        "Parameters per agent: the table holds one value per cell (289 = 17x17, walls included, as in the "
        "paper); a SOM holds N prototypes of D = 2 inputs plus N output weights (N * 3).",
        "",
        "![returns](gridworld.png)",
        "",
        "![returns, winner readout](gridworld_winner.png)",
        "",
    ]
    (out / "gridworld_table.md").write_text("\n".join(lines))
    (out / "gridworld_raw.json").write_text(
        json.dumps(
            {
                k: {"seconds": v["seconds"], "params": v["params"], "agents": v["summary"]["agents"]}
                for k, v in results.items()
            },
            indent=1,
        )
    )
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
