"""Sweep members and training them as batched populations.

A member is one configuration (a point of the space) with one seed (``seed_j = seed + j``). Members whose
shapes and schedule names agree (``somtd.population.group_key``) train together as one population, one member
per agent; randomness is counter-based per agent, so member k of a population is bit for bit the solo run of
its config. An ``Objective`` scores each finished member.
"""

from __future__ import annotations

import importlib
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from somtd.config import Config
from somtd.population import USER_ENV_MAX_STEPS, _own_max_steps, build_population, group_key
from somtd.run.loop import EpisodeRow, agents_done, initial_loop_state, train_steps
from somtd.run.metrics import SUMMARY_METRICS, summarise
from somtd.run.rollout import evaluation_episodes, greedy_rollout
from somtd.run.tblog import AgentBoard
from somtd.sweep.space import member_config


def env_cap(cfg: Config) -> int:
    """The step cap of the member's env: ``env.max_steps``, or where unset the env's own cap.

    ``env.max_steps`` is None only for a ``module:Class`` env (the built-in envs fill in their cap): its class's
    own ``max_steps`` default, as ``somtd.population.build_env`` uses it, else ``USER_ENV_MAX_STEPS``.
    """
    if cfg.env.max_steps is not None:
        return cfg.env.max_steps
    from somtd.envs import registry

    if registry.is_known(cfg.env.name):
        try:
            return registry.default_max_steps(cfg.env.name) or USER_ENV_MAX_STEPS
        except Exception:  # an unknown gym id: the member fails to build anyway
            return USER_ENV_MAX_STEPS
    mod_name, _, cls_name = cfg.env.name.partition(":")
    try:
        cls = getattr(importlib.import_module(mod_name), cls_name)
    except (ImportError, AttributeError, ValueError):
        return USER_ENV_MAX_STEPS
    return _own_max_steps(cls)


@dataclass(frozen=True)
class Objective:
    """A summary metric to optimise, its direction, and the score of a member without a value."""

    name: str
    """The ``summary.json`` field."""
    direction: str  # "minimize" | "maximize"
    """``minimize`` or ``maximize``."""
    worst: Callable[[Config], float]
    """Score of a member whose metric is null (e.g. never optimal) or that failed: worse than any real one."""


OBJECTIVES: dict[str, Objective] = {
    o.name: o
    for o in (
        # never optimal within the budget: one episode more than the budget
        Objective("episodes_to_optimal", "minimize", lambda c: float(c.episodes + 1)),
        # the greedy episode did not terminate within the cap: one step more than the cap
        Objective("greedy_length", "minimize", lambda c: float(env_cap(c) + 1)),
        Objective("return_last10", "maximize", lambda c: -math.inf),
        Objective("greedy_return", "maximize", lambda c: -math.inf),
        Objective("collisions_last10", "minimize", lambda c: math.inf),
        Objective("distance_last10", "maximize", lambda c: -math.inf),
        Objective("return_first10", "maximize", lambda c: -math.inf),
        Objective("return_last100", "maximize", lambda c: -math.inf),
        Objective("collisions_first10", "minimize", lambda c: math.inf),
        Objective("greedy_collisions", "minimize", lambda c: math.inf),
        Objective("eval_return100", "maximize", lambda c: -math.inf),
        Objective("eval_collisions", "minimize", lambda c: math.inf),
        Objective("eval_distance", "maximize", lambda c: -math.inf),
        # never solved within the budget: one step more than the step budget (or than any run could take)
        Objective("solved_step", "minimize", lambda c: float(c.steps + 1) if c.steps else math.inf),
        Objective("total_steps", "minimize", lambda c: math.inf),
    )
}
"""The objectives ``--objective`` offers, by name: every numeric result field of summary.json with its
direction (maximise returns and distance; minimise collisions, steps, episodes_to_optimal, greedy_length and
solved_step). ``episodes``, ``seed``, ``agent``, ``shortest_path``, ``reward_threshold`` and ``eval_episodes``
describe the run, not its result, and are not offered."""
STATUSES = ("ok", "failed", "interrupted")
"""The status of a member: completed its budget, its values became NaN/inf, or stopped by Ctrl-C."""


@dataclass(frozen=True)
class Member:
    """One configuration with one seed: one agent of a population."""

    index: int
    """Member number in this sweep (process)."""
    trial: int
    """Grid configuration index, or Optuna trial number."""
    seed_index: int
    """j: seed = base seed + j."""
    params: dict[str, Any]
    """The swept keys and their values."""
    cfg: Config
    """The member's one-agent config."""


@dataclass
class MemberResult:
    """What one member's training gave."""

    member: Member
    """The member."""
    status: str
    """``ok``, ``failed`` or ``interrupted`` (``STATUSES``)."""
    rows: list[EpisodeRow] = field(default_factory=list)
    """This member's episodes, agent column 0."""
    summary: dict[str, Any] | None = None
    """Its entry of ``summarise(...)``; None if interrupted."""
    objective: float | None = None
    """Scored objective (worst value when null or failed); None if interrupted."""


def make_members(
    configs: list[dict[str, Any]],
    base: dict[str, Any],
    seeds: int,
    trials: list[int] | None = None,
    start: int = 0,
) -> list[Member]:
    """Members for each configuration (params dict) times ``seeds``.

    Args:
        configs: the points of the space (key -> value).
        base: the base raw config dict.
        seeds: K seeds per configuration.
        trials: the trial number of each configuration (default: its index).
        start: the index of the first member.

    Raises:
        ConfigError: naming a bad value.
    """
    out = []
    for c, params in enumerate(configs):
        for j in range(seeds):
            t = trials[c] if trials is not None else c
            out.append(Member(start + len(out), t, j, params, member_config(base, params, j)))
    return out


def score(objective: Objective, status: str, summary: dict[str, Any] | None, cfg: Config) -> float | None:
    """The objective of a member.

    Returns:
        Its metric; the objective's worst value when the metric is null or the member failed; None if
        interrupted.
    """
    if status == "interrupted" or summary is None:
        return None
    v = summary.get(objective.name)
    if status == "failed" or v is None or not math.isfinite(float(v)):
        return objective.worst(cfg)
    return float(v)


def group_members(members: list[Member], max_population: int | None = None) -> list[list[Member]]:
    """Split members into populations by ``group_key`` (first-seen order), each at most ``max_population``."""
    groups: dict[Any, list[Member]] = {}
    for m in members:
        groups.setdefault(group_key(m.cfg), []).append(m)
    out = []
    for g in groups.values():
        size = max_population or len(g)
        out.extend(g[i : i + size] for i in range(0, len(g), size))
    return out


def _hparams(res: MemberResult, objective: Objective) -> tuple[dict[str, Any], dict[str, float]]:
    """A member's HPARAMS entry: its trial, seed, status and swept keys, and its summary metrics."""
    m = res.member
    hp: dict[str, Any] = {"trial": m.trial, "seed": m.cfg.seed, "status": res.status, **m.params}
    metrics: dict[str, float] = {}
    for name in SUMMARY_METRICS:
        v = (res.summary or {}).get(name)
        if v is not None:
            metrics[f"summary/{name}"] = float(v)
    if res.objective is not None:
        metrics[f"summary/objective_{objective.name}"] = float(res.objective)
    return hp, metrics


def run_members(
    members: list[Member],
    objective: Objective,
    *,
    device: str = "cpu",
    sweep_dir: Path | None = None,
    tensorboard: bool = False,
    should_stop: Callable[[], bool] | None = None,
    max_population: int | None = None,
    progress: bool = False,
    inject: Callable[[Any, list[Member]], None] | None = None,
    heartbeat: Callable[[], None] | None = None,
) -> list[MemberResult]:
    """Train the members as batched populations (one per ``group_key`` group); results in member order.

    ``should_stop`` (checked every step) ends training early: members that completed their budget keep their
    results, the others are ``interrupted``, and populations not yet started are not built. ``inject(pop,
    members)`` runs after building each population (tests use it to poison one member's values).

    Args:
        members: the members to train.
        objective: scores each finished member.
        device: torch device.
        sweep_dir: the sweep directory (TensorBoard runs ``member_XXXX/``).
        tensorboard: write one TensorBoard run per member under ``sweep_dir``.
        should_stop: asked before every step.
        max_population: the most members per population (default: a whole group).
        progress: a progress bar per population on stderr.
        inject: called with each built population and its members.
        heartbeat: called at most every 10 s while training (Optuna trial heartbeats).
    """
    results: dict[int, MemberResult] = {}
    stop = should_stop or (lambda: False)
    for group in group_members(members, max_population):
        if stop():
            break
        pop = build_population([m.cfg for m in group], device=device)
        if inject is not None:
            inject(pop, group)
        ls = initial_loop_state(pop)
        board = None
        if tensorboard and sweep_dir is not None:
            board = AgentBoard(sweep_dir, [f"member_{m.index:04d}" for m in group])
        bar = None
        if progress:
            bar = tqdm(
                total=int(pop.episodes.sum()) if bool((pop.episodes > 0).all()) else None,
                unit="ep",
                file=sys.stderr,
                dynamic_ncols=True,
                desc=f"population of {len(group)}",
            )
        last_beat = [time.monotonic()]

        def on_episodes(
            new_rows: list[EpisodeRow], board: Any = board, bar: Any = bar, last_beat: list[float] = last_beat
        ) -> None:
            if board is not None:
                for row in new_rows:
                    board.episode(row.agent, row)
            if bar is not None:
                bar.update(len(new_rows))
            if heartbeat is not None and time.monotonic() - last_beat[0] > 10.0:
                last_beat[0] = time.monotonic()
                heartbeat()

        train_steps(pop, ls, on_episodes, lambda _ls: stop())
        if bar is not None:
            bar.total = bar.n  # failed members stop early
            bar.close()
        failed = ls.failed.tolist() if ls.failed is not None else [False] * len(group)
        done = agents_done(pop, ls).tolist()  # [A]
        greedy = greedy_rollout(pop) if pop.value is not None else None
        total = ls.agent_steps.tolist() if ls.agent_steps is not None else None
        summ = summarise(
            pop, ls.rows, greedy, row_steps=ls.row_steps, total_steps=total, evaluation=evaluation_episodes(pop)
        )["agents"]
        for k, m in enumerate(group):
            status = "failed" if failed[k] else ("ok" if done[k] else "interrupted")
            rows = [r._replace(agent=0) for r in ls.rows if r.agent == k]
            entry = summ[k] if status != "interrupted" else None
            res = MemberResult(m, status, rows, entry, score(objective, status, entry, m.cfg))
            results[m.index] = res
            if board is not None and status != "interrupted":
                board.hparams(k, *_hparams(res, objective), text=False)
        if board is not None:
            board.close()
    return [results.get(m.index) or MemberResult(m, "interrupted") for m in members]


__all__ = [
    "OBJECTIVES",
    "STATUSES",
    "Member",
    "MemberResult",
    "Objective",
    "group_members",
    "make_members",
    "run_members",
    "score",
]
