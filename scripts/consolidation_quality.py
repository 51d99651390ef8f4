"""Map quality with and without consolidation (issue 7): does the REM phase counter the loss of topology that
online refinement causes (the paper's section 6)?

For each arena, with and without consolidation, it trains ``configs/khepera_fig6.yaml`` (online refinement sigma
0.1, eta 0.3) and measures the quantization and topographic error of the final map on the states visited in
the last 10 episodes and on the pre-classification sample, and the collisions per episode over the last 10
episodes. Seeds start at 1000 (``--seed0``): the defaults were tuned on seeds below 1000, so the reported
seeds are held out. Writes into ``docs/results/``:

- ``consolidation_quality_raw.json``: per (arena, setting) the per-seed QE/TE, collisions and the real
  ``failed`` flag of every agent, plus a ``meta`` block (command, seeds, episodes);
- ``consolidation_quality.md``: generated from the raw JSON by ``results_tables.consolidation_table``.

Usage: python scripts/consolidation_quality.py [--seeds 10] [--seed0 1000] [--episodes 60]
                                               [--arenas office,cluttered] [--out docs/results]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from results_tables import consolidation_table, make_meta  # noqa: E402

from somtd.config import load_config  # noqa: E402
from somtd.population import build_population, solo_configs  # noqa: E402
from somtd.run.loop import initial_loop_state, train_steps  # noqa: E402
from somtd.som import quantization_error, topographic_error  # noqa: E402

LAST = 10


def measure(arena: str, consolidation: bool, seeds: int, seed0: int, episodes: int) -> dict:
    """Train one population and measure its final map; per-seed lists."""
    overrides = [
        f"seed={seed0}",
        f"agents={seeds}",
        f"episodes={episodes}",
        f"env.khepera.arena={arena}",
        f"consolidation.enabled={str(consolidation).lower()}",
        "logging.tensorboard=false",
    ]
    cfg = load_config("khepera_fig6.yaml", overrides)
    t0 = time.perf_counter()
    pop = build_population(solo_configs(cfg))
    ls = initial_loop_state(pop)
    seen: list[torch.Tensor] = []
    env_step = pop.env.step

    def recording_step(state, actions):
        res = env_step(state, actions)
        if int(ls.episodes_done.min()) >= episodes - LAST:
            seen.append(res.next_obs)  # [A, E, D]
        return res

    pop.env.step = recording_step
    train_steps(pop, ls)
    visited = torch.cat(seen, dim=1)  # [A, T*E, D]
    som = getattr(pop.value, "base", pop.value)  # the map under the dynamic neurons
    last = [[r.collisions for r in ls.rows if r.agent == k][-LAST:] for k in range(seeds)]
    failed = ls.failed.tolist() if ls.failed is not None else [False] * seeds
    return {
        "arena": arena,
        "consolidation": consolidation,
        "overrides": overrides,
        "seconds": time.perf_counter() - t0,
        "qe_visited": quantization_error(visited, som.w).tolist(),  # [A]
        "te_visited": topographic_error(visited, som.w, som.coords).tolist(),
        "qe_sample": quantization_error(pop.samples, som.w).tolist(),
        "te_sample": topographic_error(pop.samples, som.w, som.coords).tolist(),
        "collisions_last10": [sum(c) / len(c) for c in last],
        "failed": [bool(f) for f in failed],
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--seed0", type=int, default=1000, help="first seed (held out: tuning used seeds < 1000)")
    p.add_argument("--episodes", type=int, default=60)
    p.add_argument("--arenas", default="office,cluttered")
    p.add_argument("--out", default=str(ROOT / "docs" / "results"))
    argv = sys.argv[1:] if argv is None else argv
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    meta = make_meta(
        "consolidation_quality.py",
        "consolidation_quality_raw.json",
        argv,
        args.seed0,
        args.seeds,
        episodes=args.episodes,
        last=LAST,
    )
    rows = []
    for arena in [a for a in args.arenas.split(",") if a]:
        for consolidation in (False, True):
            rows.append(measure(arena, consolidation, args.seeds, args.seed0, args.episodes))
            print(f"{arena} consolidation={consolidation}: {rows[-1]['seconds']:.0f} s", flush=True)
    meta["seconds"] = time.perf_counter() - t_all
    raw = {"meta": meta, "rows": rows}
    (out / "consolidation_quality_raw.json").write_text(json.dumps(raw, indent=1))
    text = consolidation_table(raw)
    (out / "consolidation_quality.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
