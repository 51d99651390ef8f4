"""Beyond the paper (tracker issue 7): Q-SOM (model-free), SOM TD(0) with planning and with consolidation against
the paper's SOM TD(0) and the look-up table, on three gridworld maps and two Khepera arenas.

Each (task, method) runs its seeds as one batched population through ``train_steps`` (the loop of
``somtd-train``, no run directory). Seeds start at 1000 (``--seed0``): the defaults were tuned on seeds below
1000, so the reported seeds are held out. Writes into ``docs/results/`` (``<tag>`` is ``--tag``, else the
part: ``grid``, ``khepera``, or no suffix for ``all``):

- ``beyond_raw_<tag>.json``: per (map or arena, method) the per-seed figures and the real ``failed`` flag of
  every agent (the loop's NaN/inf guard), plus a ``meta`` block (command, seeds, episodes);
- ``beyond_table_<tag>.md``: generated from the raw JSON by ``results_tables.beyond_table``.

Gridworld: episodes to the first optimal training return, greedy path length after training, the range of the
output weights after training, wall time. Khepera: collisions and metres per episode over the first and last
10 episodes, wall time.

Usage: python scripts/reproduce_beyond.py [--seeds 20] [--seed0 1000] [--grid-episodes 100]
                                          [--khepera-episodes 60] [--part grid|khepera|all]
                                          [--maps paper17,...] [--grid-methods table,...]
                                          [--arenas office,...] [--khepera-methods random,...]
                                          [--tag TAG] [--out docs/results]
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
sys.path.insert(0, str(ROOT / "scripts"))

from results_tables import beyond_table, make_meta  # noqa: E402

from somtd.config import load_config  # noqa: E402
from somtd.population import build_population, solo_configs  # noqa: E402
from somtd.run.loop import initial_loop_state, train_steps  # noqa: E402
from somtd.run.rollout import greedy_rollout  # noqa: E402

MAPS = ("paper17", "rooms17", "open17")
ARENAS = ("office", "cluttered")
GRID_METHODS = {
    "table": ("gridworld_table.yaml", []),
    "som": ("gridworld.yaml", []),
    "qsom": ("gridworld.yaml", ["agent.learner=qlearning"]),
    "som_plan": ("gridworld.yaml", ["agent.planning.steps=4", "agent.planning.batch=16"]),
    "table_plan": ("gridworld_table.yaml", ["agent.planning.steps=4", "agent.planning.batch=16"]),
    "som_consol": ("gridworld.yaml", ["consolidation.enabled=true"]),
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
    "som": "SOM 10x10 TD(0), soft readout (model)",
    "qsom": "Q-SOM 10x10 (no model)",
    "som_plan": "SOM 10x10 TD(0) + planning 4x16",
    "table_plan": "table TD(0) + planning 4x16",
    "som_consol": "SOM 10x10 TD(0) + consolidation every 10 episodes",
    "random": "random policy",
}
KHEPERA_LABELS = {
    "random": "random policy",
    "table": "table TD(0), 256 binarised states (model)",
    "som": "SOM 30x30 TD(0), winner readout, batch pre-classification (model)",
    "qsom": "Q-SOM 30x30 (no model)",
    "som_consol": "SOM 30x30 TD(0) + consolidation every 10 episodes",
    "som_plan": "SOM 30x30 TD(0) + planning 4x16",
}


def _run(cfg_name: str, overrides: list[str]) -> tuple[object, object, float]:
    cfg = load_config(cfg_name, [*overrides, "logging.tensorboard=false"])
    t0 = time.perf_counter()
    pop = build_population(solo_configs(cfg))
    ls = train_steps(pop, initial_loop_state(pop))
    return pop, ls, time.perf_counter() - t0


def _failed(ls: object, n: int) -> list[bool]:
    failed = getattr(ls, "failed", None)
    return [False] * n if failed is None else [bool(f) for f in failed.tolist()]


def grid_part(seeds: int, seed0: int, episodes: int, methods: list[str], maps: list[str]) -> dict:
    out: dict = {}
    for m in maps:
        for name in methods:
            path, extra = GRID_METHODS[name]
            overrides = [*extra, f"env.gridworld.map={m}", f"seed={seed0}", f"agents={seeds}", f"episodes={episodes}"]
            pop, ls, secs = _run(path, overrides)
            sp = pop.env.shortest_path_length
            greedy = greedy_rollout(pop).greedy_lengths()
            eto = []
            for k in range(pop.num_agents):
                rets = [r.ret for r in ls.rows if r.agent == k]
                eto.append(next((i + 1 for i, r in enumerate(rets) if r == -sp), None))
            v = pop.value.v.reshape(pop.num_agents, -1)  # [A, N] output weights (or table entries)
            out[f"{m}/{name}"] = {
                "map": m,
                "method": name,
                "label": LABELS[name],
                "config": path,
                "overrides": overrides,
                "shortest": sp,
                "eto": eto,
                "greedy": greedy,
                "v_min": v.min(dim=1).values.tolist(),
                "v_max": v.max(dim=1).values.tolist(),
                "seconds": secs,
                "failed": _failed(ls, pop.num_agents),
            }
            n_opt = sum(e is not None for e in eto)
            print(f"{m:>8} {name:>10}: {secs:6.1f}s optimal reached {n_opt}/{seeds}", flush=True)
    return out


def khepera_part(seeds: int, seed0: int, episodes: int, methods: list[str], arenas: list[str]) -> dict:
    out: dict = {}
    for arena in arenas:
        for name in methods:
            overrides = [
                *KHEPERA_METHODS[name],
                f"env.khepera.arena={arena}",
                f"seed={seed0}",
                f"agents={seeds}",
                f"episodes={episodes}",
            ]
            pop, ls, secs = _run("khepera_fig6.yaml", overrides)
            col, dist, col_first = [], [], []
            for k in range(pop.num_agents):
                mine = [r for r in ls.rows if r.agent == k]
                last = mine[-10:]
                col.append(sum(r.collisions for r in last) / len(last))
                dist.append(sum(r.distance for r in last) / len(last))
                col_first.append(sum(r.collisions for r in mine[:10]) / len(mine[:10]))
            out[f"{arena}/{name}"] = {
                "arena": arena,
                "method": name,
                "label": KHEPERA_LABELS[name],
                "overrides": overrides,
                "collisions_last10": col,
                "distance_last10": dist,
                "collisions_first10": col_first,
                "seconds": secs,
                "failed": _failed(ls, pop.num_agents),
            }
            print(f"{arena:>9} {name:>10}: {secs:6.1f}s collisions last 10 {statistics.mean(col):.2f}", flush=True)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--seed0", type=int, default=1000, help="first seed (held out: tuning used seeds < 1000)")
    p.add_argument("--grid-episodes", type=int, default=100)
    p.add_argument("--khepera-episodes", type=int, default=60)
    p.add_argument("--part", choices=("grid", "khepera", "all"), default="all")
    p.add_argument("--grid-methods", default=",".join(GRID_METHODS))
    p.add_argument("--maps", default=",".join(MAPS))
    p.add_argument("--khepera-methods", default=",".join(KHEPERA_METHODS))
    p.add_argument("--arenas", default=",".join(ARENAS))
    p.add_argument("--tag", default="", help="suffix of the output files (default: the part, or none for all)")
    p.add_argument("--out", default=str(ROOT / "docs" / "results"))
    argv = sys.argv[1:] if argv is None else argv
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    suffix = f"_{args.tag}" if args.tag else ("" if args.part == "all" else f"_{args.part}")
    t_all = time.perf_counter()
    meta = make_meta(
        "reproduce_beyond.py",
        f"beyond_raw{suffix}.json",
        argv,
        args.seed0,
        args.seeds,
        grid_episodes=args.grid_episodes,
        khepera_episodes=args.khepera_episodes,
    )
    raw: dict = {"meta": meta}
    if args.part in ("grid", "all"):
        raw["grid"] = grid_part(
            args.seeds,
            args.seed0,
            args.grid_episodes,
            [m for m in args.grid_methods.split(",") if m],
            [m for m in args.maps.split(",") if m],
        )
    if args.part in ("khepera", "all"):
        raw["khepera"] = khepera_part(
            args.seeds,
            args.seed0,
            args.khepera_episodes,
            [m for m in args.khepera_methods.split(",") if m],
            [a for a in args.arenas.split(",") if a],
        )
    meta["seconds"] = time.perf_counter() - t_all
    (out / f"beyond_raw{suffix}.json").write_text(json.dumps(raw, indent=1))
    text = beyond_table(raw)
    (out / f"beyond_table{suffix}.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
