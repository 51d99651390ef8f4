"""Reproduce the paper's gridworld figure (figure 3): look-up table vs 8x8 and 10x10 SOM value maps.

Each method runs its seeds as one batched population (agents: --seeds) through the same code path as
``somtd-train``. Seeds start at 1000 (``--seed0``): the defaults were tuned on seeds below 1000, so the
reported seeds are held out. Writes into ``docs/results/``:

- ``gridworld_raw.json``: per method its config, overrides, wall time and every agent's summary (seed,
  episodes to optimal, greedy length, ``failed``, ...), plus a ``meta`` block (command, date, seeds);
- ``gridworld_table.md``: generated from the raw JSON by ``results_tables.gridworld_table`` (episodes to the
  optimal return, greedy path lengths, Mann-Whitney U p vs the table, failed agents, memory);
- ``gridworld.png``: return per episode, mean line and IQR band per method (somtd-plot's figure);
- ``gridworld_winner.png``: the same with the paper's winner readout.

Usage: python scripts/reproduce_gridworld.py [--seeds 20] [--seed0 1000] [--episodes 100] [--out docs/results]
                                             [--runs DIR] [--methods table,som10,...]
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

from results_tables import gridworld_table, make_meta  # noqa: E402

from somtd.config import load_config  # noqa: E402
from somtd.population import build_population, solo_configs  # noqa: E402
from somtd.run.plot import plot_runs  # noqa: E402
from somtd.run.training import run_training  # noqa: E402
from somtd.viz import save_png  # noqa: E402

WINNER = ["agent.som.readout=winner"]
METHODS = {
    "table": ("gridworld_table.yaml", []),
    "som8": ("gridworld_som8.yaml", []),
    "som10": ("gridworld.yaml", []),
    "som8_winner": ("gridworld_som8.yaml", [*WINNER, "online.sigma=0.1"]),
    "som10_winner": ("gridworld.yaml", [*WINNER, "online.sigma=0.1"]),
    "som8_winner_s05": ("gridworld_som8.yaml", [*WINNER, "online.sigma=0.5"]),
    "som10_winner_s05": ("gridworld.yaml", [*WINNER, "online.sigma=0.5"]),
}
LABELS = {
    "table": "look-up table (289)",
    "som8": "SOM 8x8, soft readout",
    "som10": "SOM 10x10, soft readout",
    "som8_winner": "SOM 8x8, winner readout (the paper's; online sigma 0.1)",
    "som10_winner": "SOM 10x10, winner readout (the paper's; online sigma 0.1)",
    "som8_winner_s05": "SOM 8x8, winner readout, online sigma 0.5",
    "som10_winner_s05": "SOM 10x10, winner readout, online sigma 0.5",
}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--seed0", type=int, default=1000, help="first seed (held out: tuning used seeds < 1000)")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--out", default=str(ROOT / "docs" / "results"))
    p.add_argument("--runs", default=str(ROOT / "runs" / "reproduce_gridworld"))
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
    meta = make_meta(
        "reproduce_gridworld.py", "gridworld_raw.json", argv, args.seed0, args.seeds, episodes=args.episodes
    )
    methods: dict = {}
    for name in [m for m in args.methods.split(",") if m]:
        cfg_name, extra = METHODS[name]
        overrides = [*extra, f"seed={args.seed0}", f"agents={args.seeds}", f"episodes={args.episodes}"]
        cfg = load_config(cfg_name, overrides)
        t0 = time.perf_counter()
        pop = build_population(solo_configs(cfg))
        res = run_training(cfg, runs / name, progress=False, pop=pop)
        secs = time.perf_counter() - t0
        agents = res.summary["agents"]
        methods[name] = {
            "label": LABELS[name],
            "config": cfg_name,
            "overrides": overrides,
            "seconds": secs,
            "params": pop.value.num_parameters(),
            "agents": agents,
        }
        n_opt = sum(a["episodes_to_optimal"] is not None for a in agents)
        n_failed = sum(bool(a["failed"]) for a in agents)
        print(f"{name:>16}: {secs:6.1f}s, optimal reached by {n_opt}/{len(agents)}, {n_failed} failed", flush=True)

    for fname, names in (
        ("gridworld.png", ["table", "som8", "som10"]),
        ("gridworld_winner.png", ["table", "som8_winner", "som10_winner"]),
    ):
        if not all(n in methods for n in names):
            continue
        fig = plot_runs(
            [runs / n for n in names],
            metric="return",
            labels=[LABELS[n] for n in names],
            title=f"paper17: return per episode (mean line, IQR band over seeds {args.seed0}-"
            f"{args.seed0 + args.seeds - 1})",
        )
        ax = fig.axes[0]
        ax.set_ylim(-400, -40)
        save_png(fig, out / fname, max_bytes=None)

    meta["seconds"] = time.perf_counter() - t_all
    raw = {"meta": meta, "methods": methods}
    (out / "gridworld_raw.json").write_text(json.dumps(raw, indent=1))
    text = gridworld_table(raw)
    (out / "gridworld_table.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
