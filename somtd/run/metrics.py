"""What a run's ``summary.json`` says per agent, and the SOM quality measures logged during training."""

from __future__ import annotations

from typing import Any

import torch

from somtd.population import Population
from somtd.run.loop import EpisodeRow
from somtd.run.rollout import GreedyEpisodes
from somtd.som import quantization_error, topographic_error

SUMMARY_METRICS = (
    "episodes_to_optimal",
    "greedy_length",
    "return_last10",
    "collisions_last10",
    "return_last100",
    "eval_return100",
    "solved_step",
    "total_steps",
)
"""The summary fields shown as HPARAMS metrics (every numeric field is a sweep objective, ``OBJECTIVES``)."""

SOLVED_WINDOW = 100
"""Training episodes whose mean return is compared with the env's ``reward_threshold`` (``solved_step``)."""


def first_optimal(returns: list[float], optimum: float) -> int | None:
    """1-based index of the first return equal to ``optimum``; None if none is."""
    for i, r in enumerate(returns, start=1):
        if r == optimum:
            return i
    return None


def mean(xs: list[float]) -> float | None:
    """Mean of ``xs``; None for an empty list."""
    return sum(xs) / len(xs) if xs else None


def solved_step(rets: list[float], steps: list[int], threshold: float | None) -> int | None:
    """Env steps at the end of the first window of ``SOLVED_WINDOW`` episodes whose mean return >= ``threshold``.

    ``rets`` and ``steps`` are one agent's episodes in completion order (episodes.csv) and the agent's env steps
    when each finished. None when no window reaches it, or ``threshold`` is None.
    """
    w = SOLVED_WINDOW
    if threshold is None or len(rets) < w or len(steps) != len(rets):
        return None
    total = sum(rets[:w])
    for i in range(w, len(rets) + 1):
        if i > w:
            total += rets[i - 1] - rets[i - 1 - w]
        if total / w >= threshold - 1e-9 * max(1.0, abs(threshold)):
            return int(steps[i - 1])
    return None


def summarise(
    pop: Population,
    rows: list[EpisodeRow],
    greedy: GreedyEpisodes | None,
    failed: torch.Tensor | None = None,
    *,
    row_steps: list[int] | None = None,
    total_steps: list[int] | None = None,
    evaluation: GreedyEpisodes | None = None,
) -> dict[str, Any]:
    """The contents of ``summary.json``: per-agent results and the shortest path.

    Per agent: ``episodes_to_optimal``, greedy length/return/collisions (env 0 of ``greedy``), returns and
    collisions of the first and last 10 episodes, ``return_last100``, ``failed`` (its values became NaN/inf:
    it stopped learning there); ``total_steps`` (its env steps, from ``total_steps`` [A]), ``solved_step``
    (``solved_step`` over the rows and ``row_steps``, the env steps when each row finished, against the env's
    ``reward_threshold``); and the evaluation protocol's means over ``evaluation``'s episodes:
    ``eval_return100`` (mean return, whatever the count), ``eval_episodes``, and for Khepera
    ``eval_collisions``, ``eval_distance`` and ``eval_displacement`` (mean straight-line metres from an
    episode's start to its end; None elsewhere).
    """
    shortest = pop.env.shortest_path_length
    threshold = getattr(pop.env, "reward_threshold", None)
    khepera = pop.env.kind == "khepera"
    steps_of: dict[int, list[int]] = {}
    if row_steps is not None and len(row_steps) == len(rows):
        for r, st in zip(rows, row_steps, strict=True):
            steps_of.setdefault(r.agent, []).append(st)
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
            "return_last100": mean(rets[-100:]),
            "total_steps": int(total_steps[k]) if total_steps is not None else None,
            "solved_step": solved_step(rets, steps_of.get(k, []), threshold) if row_steps is not None else None,
            "reward_threshold": threshold,
            "eval_episodes": int(evaluation.ret.shape[1]) if evaluation is not None else 0,
            "eval_return100": float(evaluation.ret[k].mean()) if evaluation is not None else None,
            "eval_collisions": float(evaluation.collisions[k].mean()) if evaluation is not None and khepera else None,
            "eval_distance": (
                float(evaluation.distance[k].mean())
                if evaluation is not None and khepera and evaluation.distance is not None
                else None
            ),
            "eval_displacement": (
                float(evaluation.displacement()[k].mean())
                if evaluation is not None and khepera and evaluation.poses is not None
                else None
            ),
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


__all__ = ["SOLVED_WINDOW", "SUMMARY_METRICS", "first_optimal", "map_quality", "mean", "solved_step", "summarise"]
