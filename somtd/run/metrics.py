"""What a run's ``summary.json`` says per agent, and the SOM quality measures logged during training."""

from __future__ import annotations

from typing import Any

import torch

from somtd.population import Population
from somtd.run.loop import EpisodeRow
from somtd.run.rollout import GreedyEpisodes
from somtd.som import quantization_error, topographic_error

SUMMARY_METRICS = ("episodes_to_optimal", "greedy_length", "return_last10", "collisions_last10")
"""The summary fields shown as HPARAMS metrics and offered as sweep objectives."""


def first_optimal(returns: list[float], optimum: float) -> int | None:
    """1-based index of the first return equal to ``optimum``; None if none is."""
    for i, r in enumerate(returns, start=1):
        if r == optimum:
            return i
    return None


def mean(xs: list[float]) -> float | None:
    """Mean of ``xs``; None for an empty list."""
    return sum(xs) / len(xs) if xs else None


def summarise(
    pop: Population,
    rows: list[EpisodeRow],
    greedy: GreedyEpisodes | None,
    failed: torch.Tensor | None = None,
) -> dict[str, Any]:
    """The contents of ``summary.json``: per-agent results and the shortest path.

    Per agent: ``episodes_to_optimal``, greedy length/return/collisions (env 0 of ``greedy``), returns and
    collisions of the first and last 10 episodes, and ``failed`` (its values became NaN/inf: it stopped learning
    there).
    """
    shortest = pop.env.shortest_path_length
    agents = []
    for k in range(pop.num_agents):
        mine = [r for r in rows if r.agent == k]
        rets = [r.ret for r in mine]
        cols = [r.collisions for r in mine]
        dist = [r.distance for r in mine]
        entry: dict[str, Any] = {
            "agent": k,
            "seed": int(pop.seeds[k]),
            "episodes": len(mine),
            "episodes_to_optimal": first_optimal(rets, -float(shortest)) if shortest is not None else None,
            "greedy_length": greedy.greedy_length(k) if greedy else None,
            "greedy_return": float(greedy.ret[k, 0]) if greedy else None,
            "greedy_collisions": float(greedy.collisions[k, 0]) if greedy else None,
            "shortest_path": shortest,
            "return_first10": mean(rets[:10]),
            "return_last10": mean(rets[-10:]),
            "collisions_first10": mean(cols[:10]),
            "collisions_last10": mean(cols[-10:]),
            "distance_last10": mean(dist[-10:]),
            "failed": bool(failed[k]) if failed is not None else False,
        }
        agents.append(entry)
    return {"shortest_path": shortest, "agents": agents}


def map_quality(pop: Population) -> dict[str, list[float]]:
    """Quantization and topographic error [A] of each agent's SOM on its pre-classification sample.

    Returns {} when the population has no SOM.
    """
    value = pop.value
    if pop.samples is None or value is None or getattr(value, "w", None) is None:
        return {}
    return {
        "quantization_error": quantization_error(pop.samples, value.w).tolist(),
        "topographic_error": topographic_error(pop.samples, value.w, value.coords).tolist(),
    }


__all__ = ["SUMMARY_METRICS", "first_optimal", "map_quality", "mean", "summarise"]
