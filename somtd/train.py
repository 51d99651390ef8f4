"""The training loop (CleanRL-style: one readable loop) and the run directory it writes.

Run directory ``<logdir>/<run-name>/``: ``config.yaml`` (resolved config), ``meta.json`` (versions, threads,
device, times), ``agent_XXX/`` TensorBoard runs, ``episodes.csv``, ``summary.json``, ``checkpoint.pt``.
Checkpoints are written atomically (temp file + rename) with ``episodes.csv``, so a resumed run continues from a
consistent state and reproduces the uninterrupted run bit for bit.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
import platform
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

import somtd
from somtd.config import Config, config_to_dict, dump_config, flatten
from somtd.population import Population, build_population, solo_configs

EPISODE_COLUMNS = ("agent", "env", "episode", "return", "length", "collisions", "distance")
CHECKPOINT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that cannot be loaded (corrupt, from another config, or another version)."""


@dataclass
class LoopState:
    """Everything the loop needs to continue, besides the value function and the env."""

    step: int
    env_state: Any
    obs: torch.Tensor  # [A, E, D]
    ep_return: torch.Tensor  # [A, E]
    ep_length: torch.Tensor  # [A, E]
    ep_collisions: torch.Tensor  # [A, E]
    ep_distance: torch.Tensor  # [A, E]
    episodes_done: torch.Tensor  # [A] long
    rows: list[list[Any]] = field(default_factory=list)  # episodes.csv rows in completion order
    td_abs_sum: torch.Tensor | None = None  # [A] sum of |TD error| in the current episode window
    elapsed: float = 0.0  # seconds of training before this process (resume)
    failed: torch.Tensor | None = None  # [A] bool: agents whose values became NaN/inf, masked out (sweeps)


def _env_state_to_dict(env: Any, state: Any) -> dict[str, Any]:
    if hasattr(env, "get_state"):  # envs whose state lives partly outside tensors (pymunk spaces)
        return env.get_state(state)
    return {f.name: getattr(state, f.name) for f in dataclasses.fields(state)}


def _env_state_from_dict(env: Any, template: Any, d: dict[str, Any]) -> Any:
    if hasattr(env, "set_state"):
        return env.set_state(d)
    return type(template)(**d)


def initial_loop_state(pop: Population) -> LoopState:
    env_state, obs = pop.env.reset()
    a, e = obs.shape[0], obs.shape[1]  # A, E
    z = torch.zeros(a, e, dtype=torch.float32, device=obs.device)  # [A, E]
    return LoopState(
        step=0,
        env_state=env_state,
        obs=obs,
        ep_return=z.clone(),
        ep_length=torch.zeros(a, e, dtype=torch.int64, device=obs.device),
        ep_collisions=z.clone(),
        ep_distance=z.clone(),
        episodes_done=torch.zeros(a, dtype=torch.int64),
        td_abs_sum=torch.zeros(a, dtype=torch.float32, device=obs.device),
    )


def train_steps(
    pop: Population,
    ls: LoopState,
    on_episodes: Callable[[list[list[Any]]], None] | None = None,
    should_stop: Callable[[LoopState], bool] | None = None,
) -> LoopState:
    """Run the online phase until every agent has completed its episode budget (or ``should_stop``).

    Each step: act (model look-ahead, epsilon-greedy), step all envs, TD(0) update for agents still training,
    bookkeeping of finished episodes. Agents that reached their budget are masked out of learning; their envs
    keep stepping so the batch keeps its shape.
    """
    env, learner = pop.env, pop.learner
    if ls.failed is None:
        ls.failed = torch.zeros(pop.num_agents, dtype=torch.bool)  # [A]
    # a failed agent's budget shrinks to the episodes it completed: it stops learning and logging
    budget = torch.where(ls.failed, ls.episodes_done, pop.episodes)  # [A]
    while bool((ls.episodes_done < budget).any()):
        if should_stop is not None and should_stop(ls):
            break
        active = (ls.episodes_done < budget).to(ls.obs.device)  # [A]
        actions = learner.act(env, ls.env_state, ls.obs, ls.step)  # [A, E]
        res = env.step(ls.env_state, actions)
        td = learner.learn(ls.obs, res, active)  # [A, E]
        bad = nonfinite_agents(pop.value, td).cpu()  # [A]
        if bool(bad.any()):
            ls.failed |= bad  # [A]
            budget = torch.where(ls.failed, torch.minimum(ls.episodes_done, budget), budget)  # [A]
        ls.td_abs_sum += td.abs().sum(dim=1)  # [A]
        ls.ep_return += res.reward  # [A, E]
        ls.ep_length += 1  # [A, E]
        if "collision" in res.info:
            ls.ep_collisions += res.info["collision"].to(ls.ep_collisions.dtype)  # [A, E]
        if "distance" in res.info:
            ls.ep_distance += res.info["distance"].to(ls.ep_distance.dtype)  # [A, E]
        done = res.terminated | res.truncated  # [A, E]
        ls.step += 1
        if bool(done.any()):
            new_rows = _finish_episodes(ls, done, budget)
            if new_rows and on_episodes is not None:
                on_episodes(new_rows)
        ls.env_state, ls.obs = res.state, res.obs
    return ls


def nonfinite_agents(value: Any, td: torch.Tensor) -> torch.Tensor:
    """[A] bool: agents whose TD errors ``td`` [A, E] or value parameters (``v``, ``w``) hold NaN or inf."""
    # One pass per tensor: a row sum is NaN/inf iff the row holds a NaN or inf (or overflows float32, which a
    # value function that large has in effect already done); isfinite(..).all() costs three passes + a copy.
    bad = ~torch.isfinite(td.sum(dim=1))  # [A]
    names = ("v", "w") if getattr(value, "refine", True) else ("v",)  # w only moves when refined
    for name in names:
        t = getattr(value, name, None)
        if isinstance(t, torch.Tensor):
            bad = bad | ~torch.isfinite(t.reshape(t.shape[0], -1).sum(dim=1))  # [A]
    return bad


def _finish_episodes(ls: LoopState, done: torch.Tensor, budget: torch.Tensor) -> list[list[Any]]:
    """Record finished episodes (completion order: by agent, then env index) and reset their accumulators."""
    idx = done.nonzero().tolist()  # [[a, e], ...] row-major
    ret = ls.ep_return.tolist()
    length = ls.ep_length.tolist()
    col = ls.ep_collisions.tolist()
    dist = ls.ep_distance.tolist()
    new_rows = []
    for a, e in idx:
        if int(ls.episodes_done[a]) >= int(budget[a]):
            continue
        ls.episodes_done[a] += 1
        row = [a, e, int(ls.episodes_done[a]), ret[a][e], length[a][e], col[a][e], round(dist[a][e], 6)]
        new_rows.append(row)
    ls.rows.extend(new_rows)
    ls.ep_return[done] = 0.0
    ls.ep_length[done] = 0
    ls.ep_collisions[done] = 0.0
    ls.ep_distance[done] = 0.0
    return new_rows


# -- greedy evaluation --------------------------------------------------------------------------------------


def greedy_rollout(pop: Population, max_steps: int | None = None) -> dict[str, list[Any]]:
    """One greedy episode per agent on a fresh single-env copy of the env, without learning.

    Ties are broken by the lowest action index (reproducible). Returns per agent: ``length`` (steps to a
    terminal state, None if it did not terminate), ``return``, ``collisions``, ``path`` (observations).
    """
    from somtd.population import build_env

    c0 = pop.cfgs[0]
    cfg1 = dataclasses.replace(c0, env=dataclasses.replace(c0.env, num_envs=1))
    env = build_env(cfg1, pop.num_agents, pop.seeds, pop.seeds.device)
    cap = max_steps or c0.env.max_steps
    state, obs = env.reset()
    a = pop.num_agents
    has_pose = hasattr(state, "pose")
    running = torch.ones(a, dtype=torch.bool, device=obs.device)  # [A]
    ret = torch.zeros(a, dtype=torch.float64, device=obs.device)  # [A]
    col = torch.zeros(a, dtype=torch.float64, device=obs.device)  # [A]
    length = torch.full((a,), -1, dtype=torch.int64, device=obs.device)  # [A], -1: did not terminate
    steps = torch.zeros(a, dtype=torch.int64, device=obs.device)  # [A] moves while running
    path = [obs[:, 0]]  # T+1 x [A, D]
    poses = [state.pose[:, 0]] if has_pose else []  # T+1 x [A, 3]: start pose, then the pose after each step
    hits = [torch.zeros(a, dtype=torch.bool)] if has_pose else []  # T+1 x [A]: contact on arrival
    for t in range(cap):
        actions = pop.learner.act(env, state, obs, t, greedy=True)  # [A, 1]
        res = env.step(state, actions)
        c = res.info["collision"][:, 0] if "collision" in res.info else torch.zeros_like(running)  # [A]
        ret += torch.where(running, res.reward[:, 0].double(), 0.0)  # [A]
        col += (running & c.bool()).double()  # [A]
        steps += running.long()  # [A]
        path.append(res.next_obs[:, 0])  # [A, D]
        if has_pose:
            poses.append(res.info["pose"][:, 0])  # [A, 3]
            hits.append(c.bool().cpu())  # [A]
        ended = running & res.terminated[:, 0]  # [A]
        length = torch.where(ended, t + 1, length)  # [A]
        running = running & ~(res.terminated[:, 0] | res.truncated[:, 0])  # [A]
        if not bool(running.any()):
            break
        state, obs = res.state, res.obs
    n = steps.tolist()
    path_t = torch.stack(path, dim=1).tolist()  # [A, T+1, D]
    pose_t = torch.stack(poses, dim=1).tolist() if has_pose else None  # [A, T+1, 3]
    hit_t = torch.stack(hits, dim=1).tolist() if has_pose else None  # [A, T+1]
    return {
        "length": [None if x < 0 else x for x in length.tolist()],
        "return": ret.tolist(),
        "collisions": col.tolist(),
        "path": [path_t[k][: n[k] + 1] for k in range(a)],
        "poses": [pose_t[k][: n[k] + 1] for k in range(a)] if has_pose else [[] for _ in range(a)],
        "collision_steps": [hit_t[k][: n[k] + 1] for k in range(a)] if has_pose else [[] for _ in range(a)],
    }


# -- run directory ---------------------------------------------------------------------------------------------


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _atomic_write(path: Path, data: bytes | str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    mode = "wb" if isinstance(data, bytes) else "w"
    with open(tmp, mode) as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def _versions() -> dict[str, Any]:
    import gymnasium

    return {
        "somtd": somtd.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "python": platform.python_version(),
    }


def episodes_csv(rows: list[list[Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(EPISODE_COLUMNS)
    w.writerows(rows)
    return buf.getvalue()


def _first_optimal(returns: list[float], optimum: float) -> int | None:
    for i, r in enumerate(returns, start=1):
        if r == optimum:
            return i
    return None


def _mean(xs: list[float]) -> float | None:
    return sum(xs) / len(xs) if xs else None


def summarise(
    pop: Population,
    rows: list[list[Any]],
    greedy: dict[str, list[Any]] | None,
    failed: torch.Tensor | None = None,
) -> dict[str, Any]:
    """summary.json: per agent episodes_to_optimal, greedy_length, returns and collisions of first/last 10,
    and ``failed`` (its values became NaN/inf: it stopped learning there)."""
    env = pop.env
    shortest = getattr(env, "shortest_path_length", None)
    agents = []
    for k in range(pop.num_agents):
        mine = [r for r in rows if r[0] == k]
        rets = [r[3] for r in mine]
        cols = [r[5] for r in mine]
        dist = [r[6] for r in mine]
        entry: dict[str, Any] = {
            "agent": k,
            "seed": int(pop.seeds[k]),
            "episodes": len(mine),
            "episodes_to_optimal": _first_optimal(rets, -float(shortest)) if shortest is not None else None,
            "greedy_length": greedy["length"][k] if greedy else None,
            "greedy_return": greedy["return"][k] if greedy else None,
            "greedy_collisions": greedy["collisions"][k] if greedy else None,
            "shortest_path": shortest,
            "return_first10": _mean(rets[:10]),
            "return_last10": _mean(rets[-10:]),
            "collisions_first10": _mean(cols[:10]),
            "collisions_last10": _mean(cols[-10:]),
            "distance_last10": _mean(dist[-10:]),
            "failed": bool(failed[k]) if failed is not None else False,
        }
        agents.append(entry)
    return {"shortest_path": shortest, "agents": agents}


def map_quality(pop: Population) -> dict[str, list[float]]:
    """Quantization and topographic error [A] of each agent's SOM on its pre-classification sample."""
    value = pop.value
    if pop.samples is None or not hasattr(value, "w"):
        return {}
    from somtd.som import quantization_error, topographic_error

    return {
        "quantization_error": quantization_error(pop.samples, value.w).tolist(),
        "topographic_error": topographic_error(pop.samples, value.w, value.coords).tolist(),
    }


def _pictures(pop: Population, k: int, greedy: dict[str, list[Any]]) -> dict[str, Any]:
    from somtd import viz

    env, title = pop.env, f"agent {k}"
    if hasattr(env, "grid_map"):
        return viz.gridworld_images(env, pop.value, agent=k, path_obs=greedy["path"][k], title=title)
    if hasattr(env, "arena"):
        poses = greedy["poses"][k] or None
        cols = greedy["collision_steps"][k] or None
        return viz.khepera_images(env, pop.value, agent=k, poses=poses, collisions=cols, title=title)
    return {}


class TensorBoardLog:
    """One TensorBoard run per agent (``agent_XXX/``), tags grouped CleanRL-style.

    Pictures (``images/...``) go to the first ``max_image_agents`` agents only: rendering costs ~0.1 s each.
    """

    max_image_agents = 4

    def __init__(self, run_dir: Path, num_agents: int, purge_steps: list[int] | None = None) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self.writers = [
            SummaryWriter(
                str(run_dir / f"agent_{k:03d}"),
                purge_step=(purge_steps[k] + 1) if purge_steps and purge_steps[k] > 0 else None,
            )
            for k in range(num_agents)
        ]

    def episode(self, row: list[Any], sps: float, td_error: float | None) -> None:
        a, _, ep, ret, length, col, dist = row
        w = self.writers[a]
        w.add_scalar("charts/episodic_return", ret, ep)
        w.add_scalar("charts/episodic_length", length, ep)
        w.add_scalar("charts/collisions", col, ep)
        w.add_scalar("charts/distance", dist, ep)
        w.add_scalar("charts/SPS", sps, ep)
        if td_error is not None:
            w.add_scalar("losses/td_error", td_error, ep)

    def evaluation(self, pop: Population, steps: list[int], images: bool) -> None:
        """Greedy evaluation (``eval/greedy_return``, ``eval/collisions``), map quality (``som/...``) and, with
        ``images``, pictures of what was learned, for every agent at its current episode count."""
        if pop.value is None:
            return
        greedy = greedy_rollout(pop)
        quality = map_quality(pop)
        for k, w in enumerate(self.writers):
            w.add_scalar("eval/greedy_return", greedy["return"][k], steps[k])
            w.add_scalar("eval/collisions", greedy["collisions"][k], steps[k])
            if greedy["length"][k] is not None:
                w.add_scalar("eval/greedy_length", greedy["length"][k], steps[k])
            for name, vals in quality.items():
                w.add_scalar(f"som/{name}", vals[k], steps[k])
        if images:
            for k, w in enumerate(self.writers[: self.max_image_agents]):
                for tag, img in _pictures(pop, k, greedy).items():
                    w.add_image(f"images/{tag}", img, steps[k], dataformats="HWC")

    def hparams(self, cfgs: list[Config], summary: dict[str, Any]) -> None:
        from torch.utils.tensorboard.summary import hparams

        for k, w in enumerate(self.writers):
            flat = flatten(config_to_dict(cfgs[k]))
            hp = {key: (v if isinstance(v, int | float | str | bool) else str(v)) for key, v in flat.items()}
            text = "|param|value|\n|-|-|\n" + "\n".join(f"|{key}|{v}|" for key, v in hp.items())
            w.add_text("hyperparameters", text)
            metrics = {
                f"summary/{m}": float(summary["agents"][k][m])
                for m in ("episodes_to_optimal", "greedy_length", "return_last10", "collisions_last10")
                if summary["agents"][k].get(m) is not None
            }
            exp, ssi, sei = hparams(hp, metrics)
            w.file_writer.add_summary(exp)
            w.file_writer.add_summary(ssi)
            w.file_writer.add_summary(sei)
            for m, v in metrics.items():
                w.add_scalar(m, v, 0)

    def close(self) -> None:
        for w in self.writers:
            w.flush()
            w.close()


def save_checkpoint(path: Path, pop: Population, ls: LoopState, elapsed: float) -> None:
    payload = {
        "version": CHECKPOINT_VERSION,
        "somtd": somtd.__version__,
        "config": config_to_dict(pop.cfgs[0]),
        "seeds": pop.seeds.cpu(),
        "value": pop.value.state_dict() if pop.value is not None else {},
        "learner": pop.learner.state_dict() if hasattr(pop.learner, "state_dict") else {},
        "loop": {
            "step": ls.step,
            "env_state": _env_state_to_dict(pop.env, ls.env_state),
            "obs": ls.obs,
            "ep_return": ls.ep_return,
            "ep_length": ls.ep_length,
            "ep_collisions": ls.ep_collisions,
            "ep_distance": ls.ep_distance,
            "episodes_done": ls.episodes_done,
            "rows": ls.rows,
            "td_abs_sum": ls.td_abs_sum,
            "failed": ls.failed,
            "elapsed": elapsed,
        },
    }
    buf = io.BytesIO()
    torch.save(payload, buf)
    _atomic_write(path, buf.getvalue())


def load_checkpoint(path: Path, pop: Population, template: LoopState) -> LoopState:
    """Restore value function and loop state; raises CheckpointError with one clear line."""
    try:
        payload = torch.load(path, map_location=pop.seeds.device, weights_only=True)
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no checkpoint to resume from") from None
    except Exception as exc:  # corrupt file: pickle, zip and unpickler errors all land here
        raise CheckpointError(f"{path}: cannot read checkpoint ({exc.__class__.__name__})") from None
    if not isinstance(payload, dict) or payload.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(f"{path}: not a somtd checkpoint of version {CHECKPOINT_VERSION}")
    if payload["config"] != config_to_dict(pop.cfgs[0]):
        raise CheckpointError(f"{path}: checkpoint was written for a different config")
    if not torch.equal(payload["seeds"], pop.seeds.cpu()):
        raise CheckpointError(f"{path}: checkpoint seeds do not match the config")
    try:
        if pop.value is not None:
            pop.value.load_state_dict(payload["value"])
        if hasattr(pop.learner, "load_state_dict"):
            pop.learner.load_state_dict(payload["learner"])
        lp = payload["loop"]
        return LoopState(
            step=int(lp["step"]),
            env_state=_env_state_from_dict(pop.env, template.env_state, lp["env_state"]),
            obs=lp["obs"],
            ep_return=lp["ep_return"],
            ep_length=lp["ep_length"],
            ep_collisions=lp["ep_collisions"],
            ep_distance=lp["ep_distance"],
            episodes_done=lp["episodes_done"],
            rows=[list(r) for r in lp["rows"]],
            td_abs_sum=lp["td_abs_sum"],
            failed=lp.get("failed"),
            elapsed=float(lp["elapsed"]),
        )
    except (KeyError, ValueError, TypeError) as exc:
        raise CheckpointError(f"{path}: checkpoint does not match this config ({exc})") from None


@dataclass
class RunResult:
    run_dir: Path
    summary: dict[str, Any]
    rows: list[list[Any]]
    interrupted: bool = False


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
        ls = load_checkpoint(run_dir / "checkpoint.pt", pop, ls)
    else:
        run_dir.mkdir(parents=True, exist_ok=False)
        _atomic_write(run_dir / "config.yaml", dump_config(cfg))
    meta = {
        **_versions(),
        "git_commit": _git_commit(),
        "threads": threads,
        "device": device,
        "start_time": time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(started)),
        "end_time": None,
        "argv": sys.argv,
        "resumed": resume,
    }
    _atomic_write(run_dir / "meta.json", json.dumps(meta, indent=2))

    tb = TensorBoardLog(run_dir, pop.num_agents, ls.episodes_done.tolist()) if cfg.logging.tensorboard else None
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
    if tb is not None and not resume and pop.value is not None and cfg.logging.eval_every:
        tb.evaluation(pop, [0] * pop.num_agents, images=bool(cfg.logging.image_every))

    def on_episodes(new_rows: list[list[Any]]) -> None:
        secs = time.perf_counter() - t0
        sps = (ls.step - step0) * e / secs if secs > 0 else 0.0
        td_sum = ls.td_abs_sum.tolist()
        for row in new_rows:
            a = row[0]
            td = td_sum[a] / max(1, row[4] * e)
            if tb is not None:
                tb.episode(row, sps, td)
            ls.td_abs_sum[a] = 0.0
        if bar is not None:
            bar.update(len(new_rows))
            bar.set_postfix(episode=int(ls.episodes_done.min()), ret=f"{new_rows[-1][3]:.1f}", sps=f"{sps:,.0f}")
        done_min = int(ls.episodes_done.min())
        if every and done_min // every > last_ckpt[0] // every:
            last_ckpt[0] = done_min
            _checkpoint()
        if tb is not None and done_min > last_eval[0]:
            eval_k, image_k = cfg.logging.eval_every, cfg.logging.image_every
            do_eval = eval_k and done_min // eval_k > last_eval[0] // eval_k
            do_images = image_k and done_min // image_k > last_eval[0] // image_k
            last_eval[0] = done_min
            if do_eval or do_images:
                tb.evaluation(pop, ls.episodes_done.tolist(), images=bool(do_images))

    def _checkpoint() -> None:
        save_checkpoint(run_dir / "checkpoint.pt", pop, ls, ls.elapsed + time.perf_counter() - t0)
        _atomic_write(run_dir / "episodes.csv", episodes_csv(ls.rows))

    # Ctrl-C only raises a flag; the loop stops at the next step boundary, so the checkpoint is consistent.
    sigint = {"hit": False}

    def on_sigint(signum: int, frame: Any) -> None:
        sigint["hit"] = True

    def should_stop(s: LoopState) -> bool:
        if sigint["hit"]:
            return True
        return stop_after_episodes is not None and bool((s.episodes_done >= stop_after_episodes).all())

    previous = signal.signal(signal.SIGINT, on_sigint) if _main_thread() else None
    try:
        train_steps(pop, ls, on_episodes, should_stop)
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    interrupted = sigint["hit"]
    finished = not interrupted and not bool((ls.episodes_done < pop.episodes).any())
    _checkpoint()
    if bar is not None:
        bar.close()
    summary: dict[str, Any] = {}
    if finished:
        greedy = greedy_rollout(pop) if pop.value is not None else None
        summary = summarise(pop, ls.rows, greedy, ls.failed)
        _atomic_write(run_dir / "summary.json", json.dumps(summary, indent=2))
        if tb is not None:
            tb.hparams(pop.cfgs, summary)
    if tb is not None:
        tb.close()
    meta["end_time"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    meta["finished"] = finished
    _atomic_write(run_dir / "meta.json", json.dumps(meta, indent=2))
    return RunResult(run_dir=run_dir, summary=summary, rows=ls.rows, interrupted=interrupted)
