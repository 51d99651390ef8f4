"""Beyond the paper (tracker issue 7): Q-SOM (model-free), SOM TD(0) with planning and with consolidation against
the paper's SOM TD(0) and the look-up table, on three gridworld maps and two Khepera arenas.

Each (task, method) runs its seeds as one batched population through ``train_steps`` (the loop of
``somtd-train``, no run directory). Writes ``docs/results/beyond_table.md`` and ``beyond_raw.json``.

Gridworld: episodes to the first optimal training return, greedy path length after training, wall time.
Khepera: collisions and metres per episode over the last 10 episodes, wall time.

Usage: python scripts/reproduce_beyond.py [--seeds 20] [--grid-episodes 100] [--khepera-episodes 60]
                                          [--part grid|khepera|all] [--out docs/results]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from somtd.config import load_config  # noqa: E402
from somtd.population import build_population, solo_configs  # noqa: E402
from somtd.run.loop import initial_loop_state, train_steps
from somtd.run.rollout import greedy_rollout  # noqa: E402

MAPS = ("paper17", "rooms17", "open17")
ARENAS = ("office", "cluttered")
GRID_METHODS = {
    "table": ("configs/gridworld_table.yaml", []),
    "som": ("configs/gridworld.yaml", []),
    "qsom": ("configs/gridworld.yaml", ["agent.learner=qlearning"]),
    "som_plan": ("configs/gridworld.yaml", ["agent.planning.steps=4", "agent.planning.batch=16"]),
    "table_plan": ("configs/gridworld_table.yaml", ["agent.planning.steps=4", "agent.planning.batch=16"]),
    "som_consol": ("configs/gridworld.yaml", ["consolidation.enabled=true"]),
}
KHEPERA_METHODS = {
    "random": ["agent.learner=random"],
    "table": ["agent.value=table"],
    "som": [],
    "qsom": ["agent.learner=qlearning"],
    "som_consol": ["consolidation.enabled=true"],
    "som_plan": ["agent.planning.steps=4", "agent.planning.batch=16"],
}
LABELS = {
    "table": "table TD(0) (model)",
    "som": "SOM 10x10 TD(0) (model, the paper + soft readout)",
    "qsom": "Q-SOM 10x10 (no model)",
    "som_plan": "SOM 10x10 TD(0) + planning 4x16",
    "table_plan": "table TD(0) + planning 4x16",
    "som_consol": "SOM 10x10 TD(0) + consolidation every 10 episodes",
    "random": "random policy",
}
KHEPERA_LABELS = {
    "random": "random policy",
    "table": "table TD(0), 256 binarised states (model)",
    "som": "SOM 30x30 TD(0) (model, the paper)",
    "qsom": "Q-SOM 30x30 (no model)",
    "som_consol": "SOM 30x30 TD(0) + consolidation every 10 episodes",
    "som_plan": "SOM 30x30 TD(0) + planning 4x16",
}


def _q(xs: list[float]) -> tuple[float, float, float]:
    if len(xs) == 1:
        return xs[0], xs[0], xs[0]
    q = statistics.quantiles(xs, n=4, method="inclusive")
    return q[0], statistics.median(xs), q[2]


def _run(cfg_path: str, overrides: list[str]) -> tuple[object, list[list], float]:
    cfg = load_config(ROOT / cfg_path, [*overrides, "logging.tensorboard=false"])
    t0 = time.perf_counter()
    pop = build_population(solo_configs(cfg))
    ls = train_steps(pop, initial_loop_state(pop))
    return pop, ls.rows, time.perf_counter() - t0


def grid_part(seeds: int, episodes: int, methods: list[str], maps: list[str]) -> dict:
    out: dict = {}
    for m in maps:
        for name in methods:
            path, extra = GRID_METHODS[name]
            pop, rows, secs = _run(path, [*extra, f"env.gridworld.map={m}", f"agents={seeds}", f"episodes={episodes}"])
            sp = pop.env.shortest_path_length
            greedy = greedy_rollout(pop).greedy_lengths()
            eto = []
            for k in range(pop.num_agents):
                rets = [r.ret for r in rows if r.agent == k]
                eto.append(next((i + 1 for i, r in enumerate(rets) if r == -sp), None))
            failed = 0
            out[f"{m}/{name}"] = {
                "map": m,
                "method": name,
                "shortest": sp,
                "eto": eto,
                "greedy": greedy,
                "seconds": secs,
                "failed": failed,
            }
            n_opt = sum(e is not None for e in eto)
            print(f"{m:>8} {name:>10}: {secs:6.1f}s optimal reached {n_opt}/{seeds}", flush=True)
    return out


def khepera_part(seeds: int, episodes: int, methods: list[str]) -> dict:
    out: dict = {}
    for arena in ARENAS:
        for name in methods:
            pop, rows, secs = _run(
                "configs/khepera.yaml",
                [*KHEPERA_METHODS[name], f"env.khepera.arena={arena}", f"agents={seeds}", f"episodes={episodes}"],
            )
            col, dist, col_first = [], [], []
            for k in range(pop.num_agents):
                mine = [r for r in rows if r.agent == k]
                last = mine[-10:]
                col.append(sum(r.collisions for r in last) / len(last))
                dist.append(sum(r.distance for r in last) / len(last))
                col_first.append(sum(r.collisions for r in mine[:10]) / len(mine[:10]))
            out[f"{arena}/{name}"] = {
                "arena": arena,
                "method": name,
                "collisions_last10": col,
                "distance_last10": dist,
                "collisions_first10": col_first,
                "seconds": secs,
            }
            print(f"{arena:>9} {name:>7}: {secs:6.1f}s collisions last 10 {statistics.mean(col):.2f}", flush=True)
    return out


def grid_table(res: dict, seeds: int, episodes: int) -> list[str]:
    never = episodes + 1
    lines = [
        f"### Gridworld ({seeds} seeds, {episodes} episodes, epsilon 0, value init 0)",
        "",
        "*Episodes to optimal*: first training episode with the optimal return (seeds that never got there count "
        f"as {never}). *Greedy*: the path after training (no exploration, ties to the lowest action).",
        "",
        "| map | method | episodes to optimal: median [IQR] | reached | greedy optimal | greedy within 10% "
        "| greedy length median | wall time |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in res.values():
        e = [float(x) if x is not None else float(never) for x in r["eto"]]
        q1, med, q3 = _q(e)
        n = len(e)
        reached = sum(x is not None for x in r["eto"])
        g = r["greedy"]
        g_opt = sum(x == r["shortest"] for x in g)
        g10 = sum(x is not None and x <= r["shortest"] * 1.1 for x in g)
        gl = [x for x in g if x is not None]
        gmed = f"{statistics.median(gl):g}" if gl else "-"
        lines.append(
            f"| {r['map']} ({r['shortest']}) | {LABELS[r['method']]} | {med:g} [{q1:g}, {q3:g}] | {reached}/{n} "
            f"| {g_opt}/{n} | {g10}/{n} | {gmed} ({n - len(gl)} never arrive) | {r['seconds']:.0f} s |"
        )
    return lines


def khepera_table(res: dict, seeds: int, episodes: int) -> list[str]:
    lines = [
        f"### Khepera ({seeds} seeds, {episodes} episodes of 50 steps, configs/khepera.yaml)",
        "",
        "| arena | method | collisions/episode, first 10 | last 10 (mean, median) | metres/episode, last 10 "
        "| wall time |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for r in res.values():
        c = r["collisions_last10"]
        lines.append(
            f"| {r['arena']} | {KHEPERA_LABELS[r['method']]} | {statistics.mean(r['collisions_first10']):.2f} "
            f"| {statistics.mean(c):.2f}, {statistics.median(c):.2f} | {statistics.mean(r['distance_last10']):.3f} "
            f"| {r['seconds']:.0f} s |"
        )
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--grid-episodes", type=int, default=100)
    p.add_argument("--khepera-episodes", type=int, default=60)
    p.add_argument("--part", choices=("grid", "khepera", "all"), default="all")
    p.add_argument("--grid-methods", default=",".join(GRID_METHODS))
    p.add_argument("--maps", default=",".join(MAPS))
    p.add_argument("--tag", default="", help="suffix of the output files (default: the part, or none for all)")
    p.add_argument("--khepera-methods", default=",".join(KHEPERA_METHODS))
    p.add_argument("--out", default=str(ROOT / "docs" / "results"))
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    raw: dict = {}
    lines = [
        "# Beyond the paper: generated tables",
        "",
        f"Command: `python scripts/reproduce_beyond.py {' '.join(argv if argv is not None else sys.argv[1:])}` "
        f"({time.strftime('%Y-%m-%d')}, torch {torch.__version__}, 1 thread).",
        "",
    ]
    if args.part in ("grid", "all"):
        g = grid_part(
            args.seeds,
            args.grid_episodes,
            [m for m in args.grid_methods.split(",") if m],
            [m for m in args.maps.split(",") if m],
        )
        raw["grid"] = g
        lines += [*grid_table(g, args.seeds, args.grid_episodes), ""]
    if args.part in ("khepera", "all"):
        k = khepera_part(args.seeds, args.khepera_episodes, [m for m in args.khepera_methods.split(",") if m])
        raw["khepera"] = k
        lines += [*khepera_table(k, args.seeds, args.khepera_episodes), ""]
    suffix = f"_{args.tag}" if args.tag else ("" if args.part == "all" else f"_{args.part}")
    (out / f"beyond_table{suffix}.md").write_text("\n".join(lines))
    (out / f"beyond_raw{suffix}.json").write_text(json.dumps(raw, indent=1))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
