"""``run_training``: a population trained into a run directory (wiring only: loop, board, files, Ctrl-C)."""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from somtd.config import Config, config_to_dict, dump_config, flatten
from somtd.population import Population, build_population, solo_configs
from somtd.run.interrupt import Interrupt
from somtd.run.loop import EpisodeRow, LoopState, initial_loop_state, train_steps
from somtd.run.metrics import SUMMARY_METRICS, summarise
from somtd.run.rollout import greedy_rollout
from somtd.run.rundir import (
    CheckpointError,
    atomic_write,
    episodes_csv,
    git_commit,
    read_checkpoint,
    save_checkpoint,
    versions,
)
from somtd.run.tblog import AgentBoard


def checkpoint_payload(pop: Population, ls: LoopState, elapsed: float) -> dict[str, Any]:
    """What ``checkpoint.pt`` holds: config, seeds, value function, learner and loop state."""
    return {
        "config": config_to_dict(pop.cfgs[0]),
        "seeds": pop.seeds.cpu(),
        "value": pop.value.state_dict() if pop.value is not None else {},
        "learner": pop.learner.state_dict() if hasattr(pop.learner, "state_dict") else {},
        "loop": {
            "step": ls.step,
            "env_state": pop.env.get_state(ls.env_state),
            "obs": ls.obs,
            "ep_return": ls.ep_return,
            "ep_length": ls.ep_length,
            "ep_collisions": ls.ep_collisions,
            "ep_distance": ls.ep_distance,
            "episodes_done": ls.episodes_done,
            "rows": [list(r) for r in ls.rows],
            "td_abs_sum": ls.td_abs_sum,
            "failed": ls.failed,
            "elapsed": elapsed,
        },
    }


def restore(path: Path, pop: Population, template: LoopState) -> LoopState:
    """Restore value function, learner and loop state from checkpoint ``path``; ``CheckpointError`` (one
    line) when it cannot."""
    payload = read_checkpoint(path, config_to_dict(pop.cfgs[0]), map_location=pop.seeds.device)
    if not torch.equal(payload["seeds"].cpu(), pop.seeds.cpu()):
        raise CheckpointError(f"{path}: checkpoint seeds do not match the config")
    try:
        if pop.value is not None:
            pop.value.load_state_dict(payload["value"])
        if hasattr(pop.learner, "load_state_dict"):
            pop.learner.load_state_dict(payload["learner"])
        lp = payload["loop"]
        return LoopState(
            step=int(lp["step"]),
            env_state=pop.env.set_state(lp["env_state"], template.env_state),
            obs=lp["obs"],
            ep_return=lp["ep_return"],
            ep_length=lp["ep_length"],
            ep_collisions=lp["ep_collisions"],
            ep_distance=lp["ep_distance"],
            episodes_done=lp["episodes_done"],
            rows=[EpisodeRow(*r) for r in lp["rows"]],
            td_abs_sum=lp["td_abs_sum"],
            failed=lp.get("failed"),
            elapsed=float(lp["elapsed"]),
        )
    except (KeyError, ValueError, TypeError, AttributeError, RuntimeError) as exc:
        raise CheckpointError(f"{path}: checkpoint does not match this config ({exc})") from None


@dataclass
class RunResult:
    """What ``run_training`` returns."""

    run_dir: Path
    """The run directory."""
    summary: dict[str, Any]
    """summary.json's content ({} when the run was interrupted)."""
    rows: list[EpisodeRow]
    """Every finished episode."""
    interrupted: bool = False
    """Stopped by Ctrl-C (or ``stop_after_episodes``) before the budget was done."""


def hparams_of(cfg: Config) -> dict[str, Any]:
    """The flat hyperparameters of one agent's config, for TensorBoard's HPARAMS tab."""
    return flatten(config_to_dict(cfg))


def summary_metrics(entry: dict[str, Any]) -> dict[str, float]:
    """The ``summary/*`` metrics of one agent's summary entry (those that are not None)."""
    return {f"summary/{m}": float(entry[m]) for m in SUMMARY_METRICS if entry.get(m) is not None}


def run_training(
    cfg: Config,
    run_dir: Path,
    *,
    device: str = "cpu",
    threads: int = 1,
    resume: bool = False,
    progress: bool = True,
    stop_after_episodes: int | None = None,
    pop: Population | None = None,
) -> RunResult:
    """Train ``cfg`` into ``run_dir`` (which must not exist unless ``resume``).

    ``stop_after_episodes`` stops (checkpoint written, no summary) once every agent has that many episodes: it
    simulates an interrupted run for the resume test. Ctrl-C does the same at the current step.
    """
    started = time.time()
    if pop is None:
        pop = build_population(solo_configs(cfg), device=device)
    ls = initial_loop_state(pop)
    if resume:
        ls = restore(run_dir / "checkpoint.pt", pop, ls)
    else:
        run_dir.mkdir(parents=True, exist_ok=False)
        atomic_write(run_dir / "config.yaml", dump_config(cfg))
    meta = {
        **versions(),
        "git_commit": git_commit(),
        "threads": threads,
        "device": device,
        "start_time": time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(started)),
        "end_time": None,
        "argv": sys.argv,
        "resumed": resume,
    }
    atomic_write(run_dir / "meta.json", json.dumps(meta, indent=2))

    board = AgentBoard.for_agents(run_dir, pop.num_agents, ls.episodes_done.tolist()) if cfg.logging.tensorboard else None
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=int(pop.episodes.sum()),
            initial=len(ls.rows),
            unit="ep",
            desc=run_dir.name,
            file=sys.stderr,
            dynamic_ncols=True,
        )
    e = pop.env.num_envs
    t0 = time.perf_counter()
    step0 = ls.step
    every = cfg.logging.checkpoint_every
    last_ckpt = [int(ls.episodes_done.min())]
    last_eval = [int(ls.episodes_done.min())]
    if board is not None and not resume and pop.value is not None and cfg.logging.eval_every:
        board.evaluation(pop, [0] * pop.num_agents, images=bool(cfg.logging.image_every))

    def checkpoint() -> None:
        save_checkpoint(run_dir / "checkpoint.pt", checkpoint_payload(pop, ls, ls.elapsed + time.perf_counter() - t0))
        atomic_write(run_dir / "episodes.csv", episodes_csv(ls.rows))

    def on_episodes(new_rows: list[EpisodeRow]) -> None:
        secs = time.perf_counter() - t0
        sps = (ls.step - step0) * e / secs if secs > 0 else 0.0
        td_sum = ls.td_abs_sum.tolist()
        for row in new_rows:
            td = td_sum[row.agent] / max(1, row.length * e)
            if board is not None:
                board.episode(row.agent, row, sps, td)
            ls.td_abs_sum[row.agent] = 0.0
        if bar is not None:
            bar.update(len(new_rows))
            bar.set_postfix(episode=int(ls.episodes_done.min()), ret=f"{new_rows[-1].ret:.1f}", sps=f"{sps:,.0f}")
        done_min = int(ls.episodes_done.min())
        if every and done_min // every > last_ckpt[0] // every:
            last_ckpt[0] = done_min
            checkpoint()
        if board is not None and done_min > last_eval[0]:
            eval_k, image_k = cfg.logging.eval_every, cfg.logging.image_every
            do_eval = eval_k and done_min // eval_k > last_eval[0] // eval_k
            do_images = image_k and done_min // image_k > last_eval[0] // image_k
            last_eval[0] = done_min
            if do_eval or do_images:
                board.evaluation(pop, ls.episodes_done.tolist(), images=bool(do_images))

    with Interrupt() as sigint:

        def should_stop(s: LoopState) -> bool:
            if sigint.hit:
                return True
            return stop_after_episodes is not None and bool((s.episodes_done >= stop_after_episodes).all())

        train_steps(pop, ls, on_episodes, should_stop)
    interrupted = sigint.hit
    finished = not interrupted and not bool((ls.episodes_done < pop.episodes).any())
    checkpoint()
    if bar is not None:
        bar.close()
    summary: dict[str, Any] = {}
    if finished:
        greedy = greedy_rollout(pop) if pop.value is not None else None
        summary = summarise(pop, ls.rows, greedy, ls.failed)
        atomic_write(run_dir / "summary.json", json.dumps(summary, indent=2))
        if board is not None:
            for k in range(pop.num_agents):
                board.hparams(k, hparams_of(pop.cfgs[k]), summary_metrics(summary["agents"][k]))
    if board is not None:
        board.close()
    meta["end_time"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    meta["finished"] = finished
    atomic_write(run_dir / "meta.json", json.dumps(meta, indent=2))
    return RunResult(run_dir=run_dir, summary=summary, rows=ls.rows, interrupted=interrupted)


__all__ = ["RunResult", "checkpoint_payload", "restore", "run_training"]
