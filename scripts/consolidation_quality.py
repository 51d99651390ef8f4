"""Map quality with and without consolidation (issue 7): does the REM phase counter the loss of topology that
online refinement causes (the paper's section 6)?

Usage: python scripts/consolidation_quality.py [ARENA ...]     (default: office cluttered; 10 seeds, 60 episodes)

For each setting it trains configs/khepera.yaml (online refinement sigma 0.1, eta 0.3) and prints the
quantization and topographic error of the final map on the states visited in the last 10 episodes and on the
pre-classification sample, and the collisions per episode over the last 10 episodes.
"""

from __future__ import annotations

import sys

import torch

from somtd.config import load_config
from somtd.population import build_population, solo_configs
from somtd.som import quantization_error, topographic_error
from somtd.run.loop import initial_loop_state, train_steps

SEEDS, EPISODES, LAST = 10, 60, 10


def measure(arena: str, consolidation: bool) -> str:
    overrides = [f"agents={SEEDS}", f"episodes={EPISODES}", f"env.khepera.arena={arena}"]
    cfg = load_config("khepera.yaml", [*overrides, f"consolidation.enabled={str(consolidation).lower()}"])
    pop = build_population(solo_configs(cfg))
    ls = initial_loop_state(pop)
    seen: list[torch.Tensor] = []
    env_step = pop.env.step

    def recording_step(state, actions):
        res = env_step(state, actions)
        if int(ls.episodes_done.min()) >= EPISODES - LAST:
            seen.append(res.next_obs)  # [A, E, D]
        return res

    pop.env.step = recording_step
    train_steps(pop, ls)
    visited = torch.cat(seen, dim=1)  # [A, T*E, D]
    som = getattr(pop.value, "base", pop.value)  # the map under the dynamic neurons
    qe, te = quantization_error(visited, som.w), topographic_error(visited, som.w, som.coords)  # [A], [A]
    qs, ts = quantization_error(pop.samples, som.w), topographic_error(pop.samples, som.w, som.coords)  # [A]
    last = [[r.collisions for r in ls.rows if r.agent == k][-LAST:] for k in range(SEEDS)]
    col = sum(sum(c) / len(c) for c in last) / SEEDS
    return (
        f"| {arena} | {'with' if consolidation else 'without'} | {qe.mean():.4f} | {te.mean():.4f} "
        f"| {qs.mean():.4f} | {ts.mean():.4f} | {col:.2f} |"
    )


def main() -> int:
    torch.set_num_threads(1)
    print("| arena | consolidation | QE visited | TE visited | QE pre-class. sample | TE sample | collisions |")
    print("|---|---|---|---|---|---|---|")
    for arena in sys.argv[1:] or ["office", "cluttered"]:
        for consolidation in (False, True):
            print(measure(arena, consolidation), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
