"""``run_training``: a population trained into a run directory (wiring only: loop, board, files, Ctrl-C)."""

from __future__ import annotations

import json
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from somtd.config import Config, config_to_dict, dump_config, flatten
from somtd.population import Population, build_population, resolve_map_size, solo_configs
from somtd.run.interrupt import Interrupt
from somtd.run.loop import EpisodeRow, LoopState, agents_done, initial_loop_state, train_steps
from somtd.run.metrics import SUMMARY_METRICS, summarise
from somtd.run.progress import Progress
from somtd.run.rollout import evaluation_episodes, greedy_rollout
from somtd.run.rundir import (
    CheckpointError,
    RunLock,
    atomic_write,
    episodes_csv,
    git_commit,
    read_checkpoint,
    save_checkpoint,
    versions,
)
from somtd.run.tblog import AgentBoard, truncate_events

REPLAY_KINDS = frozenset({"khepera"})
"""Env kinds resumed by replaying the action log from a fresh reset instead of ``set_state``.

The Khepera's pymunk Spaces keep state that ``get_state`` does not capture and pymunk offers no way to save or
set: the drive PivotJoints' accumulated impulses (warm start), the cached contact arbiters with their
accumulated normal and tangent impulses (``collision_persistence`` 1 keeps the latest substep's), the
bounding-box tree of the spatial index (its shape fixes the order of collision pairs and so of the solver),
which robots are joined or parked since the last step, and the pending position correction ``v_bias``
(flushed for robots that end a step overlapping). Replaying the same ``step`` calls in a fresh env rebuilds
all of it exactly; the replayed state is checked bit for bit against the checkpointed one.
"""


def needs_replay(env: Any) -> bool:
    """Whether ``env``'s runs are resumed by replaying their actions (``REPLAY_KINDS``)."""
    return getattr(env, "kind", None) in REPLAY_KINDS


def checkpoint_payload(
    pop: Population, ls: LoopState, elapsed: float, board: dict[str, dict[str, int]] | None = None
) -> dict[str, Any]:
    """What ``checkpoint.pt`` holds: config, seeds, value function, learner and loop state, at one instant.

    ``board``: the TensorBoard event file sizes flushed just before (``AgentBoard.flush``).
    """
    return {
        "config": config_to_dict(pop.cfgs[0]),
        "seeds": pop.seeds.cpu(),
        "value": pop.value.state_dict() if pop.value is not None else {},
        "learner": pop.learner.state_dict(),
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
            "agent_steps": ls.agent_steps,
            "row_steps": list(ls.row_steps),
            "elapsed": elapsed,
            "actions": ls.actions(),
            "board": board,
        },
    }


def _same_state(a: Any, b: Any) -> bool:
    """Bitwise equality of two ``get_state`` dicts (tensors, numbers, nested containers)."""
    if isinstance(a, torch.Tensor) or isinstance(b, torch.Tensor):
        return (
            isinstance(a, torch.Tensor)
            and isinstance(b, torch.Tensor)
            and a.shape == b.shape
            and bool(torch.equal(a.cpu(), b.cpu()))
        )
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same_state(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_same_state(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def replay_env(env: Any, start: Any, actions: torch.Tensor) -> Any:
    """Step ``env`` from ``start`` through ``actions`` [S, A, E]; returns the final state."""
    state = start
    dev = getattr(env, "device", "cpu")
    for t in range(actions.shape[0]):
        state = env.step(state, actions[t].to(device=dev, dtype=torch.int64)).state  # [A, E] actions
    return state


def restore(path: Path, pop: Population, template: LoopState) -> LoopState:
    """Restore value function, learner and loop state from checkpoint ``path``.

    Envs in ``REPLAY_KINDS`` replay the checkpoint's action log from ``template``'s fresh reset (exact),
    checked against the checkpointed env state. Raises ``CheckpointError`` (one line) when it cannot.
    """
    payload = read_checkpoint(path, config_to_dict(pop.cfgs[0]), map_location=pop.seeds.device)
    if not torch.equal(payload["seeds"].cpu(), pop.seeds.cpu()):
        raise CheckpointError(f"{path}: checkpoint seeds do not match the config")
    try:
        if pop.value is not None:
            pop.value.load_state_dict(payload["value"])
        pop.learner.load_state_dict(payload["learner"])
        lp = payload["loop"]
        actions = lp.get("actions")
        if needs_replay(pop.env):
            if not isinstance(actions, torch.Tensor) or actions.shape[0] != int(lp["step"]):
                raise CheckpointError(f"{path}: checkpoint has no action log to replay the {pop.env.kind} physics")
            env_state = replay_env(pop.env, template.env_state, actions)
            if not _same_state(pop.env.get_state(env_state), lp["env_state"]):
                raise CheckpointError(f"{path}: replaying the checkpoint's actions does not reach its env state")
            log: list[torch.Tensor] | None = [actions.cpu()]
        else:
            env_state = pop.env.set_state(lp["env_state"], template.env_state)
            log = None
        return LoopState(
            step=int(lp["step"]),
            env_state=env_state,
            obs=lp["obs"],
            ep_return=lp["ep_return"],
            ep_length=lp["ep_length"],
            ep_collisions=lp["ep_collisions"],
            ep_distance=lp["ep_distance"],
            episodes_done=lp["episodes_done"],
            rows=[EpisodeRow(*r) for r in lp["rows"]],
            td_abs_sum=lp["td_abs_sum"],
            failed=lp.get("failed"),
            agent_steps=lp.get("agent_steps"),
            row_steps=list(lp.get("row_steps") or []),
            elapsed=float(lp["elapsed"]),
            action_log=log,
        )
    except CheckpointError:
        raise
    except (KeyError, ValueError, TypeError, AttributeError, RuntimeError, IndexError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__
        raise CheckpointError(f"{path}: checkpoint does not match this config ({msg})") from None


def board_sizes(path: Path) -> dict[str, dict[str, int]] | None:
    """The TensorBoard event file sizes recorded in checkpoint ``path`` (None: none recorded)."""
    payload = torch.load(path, map_location="cpu", weights_only=True)
    return payload["loop"].get("board")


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
    lock: RunLock | None = None,
) -> RunResult:
    """Train ``cfg`` into ``run_dir`` (which must not exist unless ``resume``).

    A new run claims ``run_dir`` (``mkdir``: the atomic claim of the name) and locks it for the whole run
    (``RunLock``; pass ``lock`` when the caller already holds it). It writes a checkpoint at episode 0 (before
    the first step), every ``logging.checkpoint_every`` episodes at the end of the step that crossed the
    boundary, and at the end; ``episodes.csv`` is rewritten from the checkpoint's rows right after each
    checkpoint (and on resume), so the two never disagree for longer than a kill between them lasts.

    ``stop_after_episodes`` stops (checkpoint written, no summary) once every agent has that many episodes: it
    simulates an interrupted run for the resume test. Ctrl-C does the same at the current step.
    """
    started = time.time()
    own_lock = lock is None
    if lock is None:
        lock = RunLock.acquire(run_dir) if resume else RunLock.claim(run_dir)
    try:
        return _train(cfg, run_dir, device, threads, resume, progress, stop_after_episodes, pop, started)
    except BaseException:
        if not resume and not (run_dir / "checkpoint.pt").exists():
            shutil.rmtree(run_dir, ignore_errors=True)  # failed before training started: nothing half-written
        raise
    finally:
        if own_lock:
            lock.release()


def _train(
    cfg: Config,
    run_dir: Path,
    device: str,
    threads: int,
    resume: bool,
    progress: bool,
    stop_after_episodes: int | None,
    pop: Population | None,
    started: float,
) -> RunResult:
    """``run_training`` once the run directory is claimed and locked."""
    cfg = resolve_map_size(cfg, device)  # agent.som auto -> the sizes config.yaml and the checkpoint record
    if pop is None:
        pop = build_population(solo_configs(cfg), device=device)
    ls = initial_loop_state(pop)
    if needs_replay(pop.env):
        ls.action_log = []
    ckpt_path = run_dir / "checkpoint.pt"
    from_checkpoint = resume and ckpt_path.is_file()  # a resumed run killed before episode 0 starts afresh
    sizes: dict[str, dict[str, int]] | None = None
    if from_checkpoint:
        ls = restore(ckpt_path, pop, ls)
        sizes = board_sizes(ckpt_path)
    if not resume:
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

    board = None
    if cfg.logging.tensorboard:
        names = [f"agent_{k:03d}" for k in range(pop.num_agents)]
        if resume:  # cut the event files back to the checkpoint (none before episode 0): no step repeats
            truncate_events(run_dir, sizes if sizes is not None else {n: {} for n in names})
        board = AgentBoard.for_agents(run_dir, pop.num_agents, ls.episodes_done.tolist())
    bar = None
    if progress:
        total = int(pop.episodes.sum())
        if not bool((pop.episodes > 0).all()) and pop.steps is not None:  # a step budget only: the most episodes
            total = max(1, int(pop.steps.sum()) // 8)  # it allows (8-step episodes, as the memory estimate)
        bar = Progress(total, len(ls.rows), run_dir.name)
    e = pop.env.num_envs
    t0 = time.perf_counter()
    step0 = ls.step
    every = cfg.logging.checkpoint_every
    last_ckpt = [int(ls.episodes_done.min())]
    last_eval = [int(ls.episodes_done.min())]
    pending = [False]

    def checkpoint() -> None:
        flushed = board.flush() if board is not None else None
        payload = checkpoint_payload(pop, ls, ls.elapsed + time.perf_counter() - t0, flushed)
        save_checkpoint(ckpt_path, payload)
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
            bar.update(
                len(new_rows), episode=int(ls.episodes_done.min()), ret=f"{new_rows[-1].ret:.1f}", sps=f"{sps:,.0f}"
            )
        done_min = int(ls.episodes_done.min())
        if every and done_min // every > last_ckpt[0] // every:
            last_ckpt[0] = done_min
            pending[0] = True  # taken at the end of this step, once the env state has moved on (on_step_end)
        if board is not None and done_min > last_eval[0]:
            eval_k, image_k = cfg.logging.eval_every, cfg.logging.image_every
            do_eval = eval_k and done_min // eval_k > last_eval[0] // eval_k
            do_images = image_k and done_min // image_k > last_eval[0] // image_k
            last_eval[0] = done_min
            if do_eval or do_images:
                board.evaluation(pop, ls.episodes_done.tolist(), images=bool(do_images))

    def on_step_end(s: LoopState) -> None:
        if pending[0]:
            pending[0] = False
            checkpoint()

    with Interrupt() as sigint:
        if not from_checkpoint:
            if board is not None and pop.value is not None and cfg.logging.eval_every:
                board.evaluation(pop, [0] * pop.num_agents, images=bool(cfg.logging.image_every))
            checkpoint()  # episode 0: a run killed before its first periodic checkpoint resumes from here
        else:
            atomic_write(run_dir / "episodes.csv", episodes_csv(ls.rows))  # the rows of the checkpoint

        def should_stop(s: LoopState) -> bool:
            if sigint.hit:
                return True
            return stop_after_episodes is not None and bool((s.episodes_done >= stop_after_episodes).all())

        train_steps(pop, ls, on_episodes, should_stop, on_step_end)
        interrupted = sigint.hit
        finished = not interrupted and bool(agents_done(pop, ls).all())
        checkpoint()
        if bar is not None:
            bar.close()
        summary: dict[str, Any] = {}
        if finished:
            greedy = greedy_rollout(pop) if pop.value is not None else None
            summary = summarise(
                pop,
                ls.rows,
                greedy,
                ls.failed,
                row_steps=ls.row_steps,
                total_steps=ls.agent_steps.tolist() if ls.agent_steps is not None else None,
                evaluation=evaluation_episodes(pop),
            )
            atomic_write(run_dir / "summary.json", json.dumps(summary, indent=2))
            if board is not None:
                for k in range(pop.num_agents):
                    board.hparams(k, hparams_of(pop.cfgs[k]), summary_metrics(summary["agents"][k]))
        if board is not None:
            board.close()
        meta["end_time"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        meta["finished"] = finished
        atomic_write(run_dir / "meta.json", json.dumps(meta, indent=2))
        interrupted = interrupted or sigint.hit
    return RunResult(run_dir=run_dir, summary=summary, rows=ls.rows, interrupted=interrupted)


__all__ = [
    "REPLAY_KINDS",
    "RunResult",
    "board_sizes",
    "checkpoint_payload",
    "needs_replay",
    "replay_env",
    "restore",
    "run_training",
]
