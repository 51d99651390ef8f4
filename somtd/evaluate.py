"""``somtd-eval``: run the greedy policy of a trained run on fresh seeds, print a table, write a rendering.

    somtd-eval RUN_DIR [--episodes N] [--render png|gif|mp4] [--out PATH] [--set K=V ...] [--seed S]

The run's ``config.yaml`` and ``checkpoint.pt`` are loaded safely (``torch.load(..., weights_only=True)``),
the population is rebuilt with N envs per agent and the trained value function restored; each env then runs
one greedy episode (epsilon 0, ``act(..., greedy=True)``: ties go to the lowest action index), no learning.
Env seeds are ``S + k`` for agent k (default ``S`` = the run's seed + ``EVAL_SEED_OFFSET``, so the Khepera's
start poses and sensor noise are not the training ones; the gridworld is deterministic).

``--set`` evaluates on another map or arena (``--set env.map=open17``, ``--set env.arena=cluttered``,
``--set env.max_steps=200``); keys that fix the checkpoint's tensors (``api.STRUCTURAL_KEYS``: SOM size, value
kind, learner, number of agents, env name) are refused.

Rendering (``--render``, default png) of each agent's first episode, to ``--out`` (default
``RUN_DIR/eval.<ext>``; with several agents, one file per agent: ``eval_agent000.png``, ...):

- gridworld ``png``: the value heatmap with the greedy path (``viz.gridworld_value_image``); ``gif`` (or
  ``mp4``): the agent walking the path over the heatmap;
- Khepera ``png``: the top-down trajectory with collisions marked; ``gif``/``mp4``: frames of the episode
  (mp4 needs ``imageio-ffmpeg``; without it ``--render mp4`` is an error, use gif).

Every error is one line ``somtd-eval: error: ...`` and exit status 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from somtd import viz
from somtd.api import LoadedRun, RunLoadError, load_population, read_run_config
from somtd.cliargs import OneLineParser, add_set_flag

EVAL_SEED_OFFSET = 1_000_000
"""Default evaluation seed = the run's seed + this (fresh env randomness, far from any training seed)."""


class EvalError(Exception):
    """Bad input to somtd-eval: one line, exit 2."""


@dataclass
class EpisodeRecord:
    """One greedy episode of one agent."""

    agent: int
    env: int
    seed: int
    ret: float = 0.0
    length: int = 0
    collisions: float = 0.0
    terminated: bool = False
    obs: list[list[float]] = field(default_factory=list)  # observations along the episode, start included
    poses: list[list[float]] = field(default_factory=list)  # [T+1, 3] where the env has poses (Khepera)
    collided: list[bool] = field(default_factory=list)  # [T+1] collision at each pose (start: False)


def _poses(state: Any) -> np.ndarray | None:
    pose = getattr(state, "pose", None)
    return pose.detach().cpu().numpy().astype(np.float64) if isinstance(pose, torch.Tensor) else None  # [A, E, 3]


def fresh_env(pop: Any, num_envs: int = 1, seed: int | None = None) -> Any:
    """A new env like ``pop``'s (same config) with ``num_envs`` envs per agent and env seeds ``seed + k``
    (default: the population's seeds), so an evaluation does not touch the training env."""
    from somtd.population import build_env

    c0 = pop.cfgs[0]
    cfg = dataclasses.replace(c0, env=dataclasses.replace(c0.env, num_envs=num_envs))
    seeds = pop.seeds if seed is None else seed + torch.arange(pop.num_agents, device=pop.seeds.device)  # [A]
    return build_env(cfg, pop.num_agents, seeds, pop.seeds.device)


def greedy_episodes(pop: Any, max_steps: int | None = None, env: Any = None) -> list[list[EpisodeRecord]]:
    """One greedy episode in every env of ``env`` (default ``pop.env``) with ``pop``'s value function, no
    learning; returns records [A][E].

    Env e of agent a runs until its first episode ends (terminal or truncated at ``max_steps``, default the
    env's cap); the batch keeps stepping until all have ended. During training pass ``env=fresh_env(pop)``.
    """
    env = pop.env if env is None else env
    learner = pop.learner
    cap = max_steps or env.max_steps
    state, obs = env.reset()
    a_n, e_n = obs.shape[0], obs.shape[1]  # A, E
    seeds = pop.seeds.tolist()
    recs = [[EpisodeRecord(agent=a, env=e, seed=int(seeds[a])) for e in range(e_n)] for a in range(a_n)]
    o0 = obs.tolist()
    p0 = _poses(state)
    for a in range(a_n):
        for e in range(e_n):
            recs[a][e].obs.append(o0[a][e])
            if p0 is not None:
                recs[a][e].poses.append(p0[a, e].tolist())
                recs[a][e].collided.append(False)
    running = np.ones((a_n, e_n), dtype=bool)  # [A, E]
    with torch.no_grad():
        for t in range(cap):
            actions = learner.act(env, state, obs, t, greedy=True)  # [A, E]
            res = env.step(state, actions)
            rew = res.reward.cpu().numpy()  # [A, E]
            term = res.terminated.cpu().numpy()  # [A, E]
            done = (res.terminated | res.truncated).cpu().numpy()  # [A, E]
            col = res.info["collision"].cpu().numpy() if "collision" in res.info else np.zeros((a_n, e_n))
            nxt = res.next_obs.tolist()
            pose = res.info.get("pose")
            pose = pose.cpu().numpy() if isinstance(pose, torch.Tensor) else _poses(res.state)  # [A, E, 3]
            for a, e in zip(*np.nonzero(running), strict=True):
                r = recs[a][e]
                r.ret += float(rew[a, e])
                r.length += 1
                r.collisions += float(col[a, e])
                r.obs.append(nxt[a][e])
                if pose is not None:
                    r.poses.append(pose[a, e].tolist())
                    r.collided.append(bool(col[a, e]))
                if done[a, e] or t + 1 >= cap:
                    r.terminated = bool(term[a, e])
                    running[a, e] = False
            if not running.any():
                break
            state, obs = res.state, res.obs
    return recs


def agent_images(pop: Any, env: Any = None, max_steps: int | None = None) -> list[dict[str, np.ndarray]]:
    """TensorBoard pictures of every agent of ``pop``, from one greedy episode on ``env`` (default: a fresh
    one-world env, ``fresh_env(pop)``): per agent a dict tag -> [H, W, 3] uint8 image.

    Gridworld: ``value`` (heatmap + greedy path), ``neurons`` (SOM in grid space). Khepera: ``prototypes``
    (figure 5, SOM maps), ``trajectory`` (the greedy episode). Other envs: an empty dict. Runs no learning and
    draws no random numbers (greedy ties go to the lowest index), so training stays reproducible.
    """
    if pop.value is None:
        return [{} for _ in range(pop.num_agents)]
    env = fresh_env(pop) if env is None else env
    if not (_is_gridworld(env) or _is_khepera(env)):
        return [{} for _ in range(pop.num_agents)]
    recs = greedy_episodes(pop, max_steps, env=env)  # [A][E]
    out = []
    for k in range(pop.num_agents):
        r = recs[k][0]
        if _is_gridworld(env):
            out.append(viz.gridworld_images(env, pop.value, k, path_obs=r.obs))
        else:
            out.append(viz.khepera_images(env, pop.value, k, poses=r.poses, collisions=r.collided))
    return out


@dataclass
class EvalResult:
    run: LoadedRun
    records: list[list[EpisodeRecord]]  # [A][E]
    outputs: list[Path]

    def table(self) -> list[dict[str, Any]]:
        """Per-agent means (and return range) over the evaluated episodes."""
        rows = []
        for recs in self.records:
            ret = [r.ret for r in recs]
            rows.append(
                {
                    "agent": recs[0].agent,
                    "seed": recs[0].seed,
                    "episodes": len(recs),
                    "return": float(np.mean(ret)),
                    "return_min": float(np.min(ret)),
                    "return_max": float(np.max(ret)),
                    "length": float(np.mean([r.length for r in recs])),
                    "collisions": float(np.mean([r.collisions for r in recs])),
                    "terminated": sum(r.terminated for r in recs),
                }
            )
        return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    cols = (
        "agent",
        "seed",
        "episodes",
        "return",
        "return_min",
        "return_max",
        "length",
        "collisions",
        "terminated",
    )
    lines = ["  ".join(f"{c:>11}" for c in cols)]
    for row in rows:
        cells = []
        for c in cols:
            v = row[c]
            cells.append(f"{v:>11.2f}" if isinstance(v, float) else f"{v:>11}")
        lines.append("  ".join(cells))
    return "\n".join(lines)


def _out_paths(out: Path, num_agents: int) -> list[Path]:
    if num_agents == 1:
        return [out]
    return [out.with_name(f"{out.stem}_agent{k:03d}{out.suffix}") for k in range(num_agents)]


def _is_gridworld(env: Any) -> bool:
    return hasattr(env, "grid_map")


def _is_khepera(env: Any) -> bool:
    return hasattr(env, "arena") and hasattr(env, "geometry")


def _write_mp4(frames: list[np.ndarray], path: Path, fps: float) -> None:
    import imageio_ffmpeg

    # yuv420p (what players expect) needs even sides: pad by one row / column where odd
    frames = [np.pad(f, ((0, f.shape[0] % 2), (0, f.shape[1] % 2), (0, 0)), mode="edge") for f in frames]
    h, w = frames[0].shape[:2]
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = imageio_ffmpeg.write_frames(str(path), (w, h), fps=fps, macro_block_size=1)
    writer.send(None)
    for f in frames:
        writer.send(np.ascontiguousarray(f))
    writer.close()


def khepera_frames(env: Any, rec: EpisodeRecord, agent: int) -> list[np.ndarray]:
    """Frames [H, W, 3] uint8 of a Khepera episode, one per pose: the env's own top-down rgb_array renderer
    (``somtd.envs.khepera.gym_env.render_world``, robot with its sensor rays) with the path so far drawn in,
    or, without it, ``viz.khepera_trajectory_image`` of the path so far."""
    try:
        from somtd.envs.khepera.gym_env import render_world
    except ImportError:
        render_world = None
    poses = np.asarray(rec.poses, dtype=np.float64)  # [T+1, 3]
    radius = getattr(getattr(env, "params", None), "body_radius", 0.0275)
    frames = []
    for t in range(len(poses)):
        if render_world is not None:
            px_per_m = 400.0
            img = np.array(render_world(env, poses[t], px_per_m=px_per_m))  # [H, W, 3]
            _draw_trail(img, poses[: t + 1, :2], np.asarray(rec.collided[: t + 1]), px_per_m, env.arena.size[1])
            frames.append(img)
        else:
            frames.append(
                viz.khepera_trajectory_image(
                    env.arena,
                    poses[: t + 1],
                    rec.collided[: t + 1],
                    radius,
                    title=f"agent {agent}, step {t}",
                    dpi=60,
                )
            )
    return frames


def _draw_trail(img: np.ndarray, xy: np.ndarray, collided: np.ndarray, px_per_m: float, height_m: float) -> None:
    """Mark the path so far (blue dots, red where a step ended in contact) into ``img`` in place, in
    ``render_world``'s pixel frame (10 px padding, y up)."""
    pad = 10
    h_px = int(round(height_m * px_per_m)) + 2 * pad
    cols = np.rint(pad + xy[:, 0] * px_per_m).astype(int)  # [T]
    rows = np.rint(h_px - pad - xy[:, 1] * px_per_m).astype(int)  # [T]
    for r, c, hit in zip(rows, cols, collided, strict=True):
        r0, r1, c0, c1 = max(r - 1, 0), min(r + 2, img.shape[0]), max(c - 1, 0), min(c + 2, img.shape[1])
        img[r0:r1, c0:c1] = (220, 30, 30) if hit else (40, 90, 200)


def render(loaded: LoadedRun, records: list[list[EpisodeRecord]], kind: str, out: Path) -> list[Path]:
    """Write each agent's first episode as ``kind`` (png, gif, mp4); returns the paths written."""
    env, value = loaded.pop.env, loaded.pop.value
    paths = _out_paths(out, len(records))
    written = []
    if kind == "mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        raise EvalError(
            "--render mp4 needs the imageio-ffmpeg package (pip install imageio-ffmpeg); or use --render gif"
        )
    if _is_gridworld(env):
        gm = env.grid_map
        vals = viz.cell_values(env, value)  # [A, H, W]
        for k, recs in enumerate(records):
            rec = recs[0]
            path_rc = viz.obs_to_cells(rec.obs, gm.height, gm.width)  # [L, 2]
            status = f"goal in {rec.length} moves" if rec.terminated else f"no goal after {rec.length} moves"
            title = f"{loaded.run_dir.name} agent {k} on {gm.name}: {status}"
            if kind == "png":
                img = viz.gridworld_value_image(np.asarray(gm.walls), vals[k], path_rc, gm.start, gm.goal, title)
                written.append(viz.save_png(img, paths[k]))
            else:
                frames = viz.gridworld_path_frames(np.asarray(gm.walls), vals[k], path_rc)
                if kind == "gif":
                    written.append(viz.save_gif(frames, paths[k], fps=8))
                else:
                    _write_mp4(frames, paths[k], fps=8)
                    written.append(paths[k])
        return written
    if _is_khepera(env):
        radius = getattr(env.params, "body_radius", 0.0275)
        for k, recs in enumerate(records):
            rec = recs[0]
            if kind == "png":
                title = f"{loaded.run_dir.name} agent {k} on {env.arena.name}"
                img = viz.khepera_trajectory_image(env.arena, rec.poses, rec.collided, radius, title)
                written.append(viz.save_png(img, paths[k]))
                continue
            frames = khepera_frames(env, rec, k)
            if kind == "gif":
                written.append(viz.save_gif(frames, paths[k], fps=10))
            else:
                _write_mp4(frames, paths[k], fps=10)
                written.append(paths[k])
        return written
    raise EvalError(f"--render: no renderer for env {type(env).__name__} (use --render none)")


def evaluate(
    run_dir: str | Path,
    episodes: int = 1,
    overrides: list[str] | tuple[str, ...] = (),
    seed: int | None = None,
    render_kind: str | None = None,
    out: str | Path | None = None,
    device: str = "cpu",
) -> EvalResult:
    """Python entry of somtd-eval; raises ``RunLoadError`` / ``EvalError`` with one-line messages."""
    if episodes < 1:
        raise EvalError(f"--episodes: must be >= 1, got {episodes}")
    trained, _ = read_run_config(run_dir, overrides)
    eval_seed = trained.seed + EVAL_SEED_OFFSET if seed is None else seed
    if eval_seed < 0:
        raise EvalError(f"--seed: must be >= 0, got {eval_seed}")
    loaded = load_population(run_dir, overrides, seed=eval_seed, num_envs=episodes, device=device)
    if loaded.pop.value is None:
        raise EvalError(f"{run_dir}: the run used the random policy; there is no learned value function")
    records = greedy_episodes(loaded.pop)
    outputs: list[Path] = []
    if render_kind and render_kind != "none":
        out_path = Path(out) if out else Path(run_dir) / f"eval.{render_kind}"
        outputs = render(loaded, records, render_kind, out_path)
    return EvalResult(run=loaded, records=records, outputs=outputs)


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(
        error_class=EvalError, prog="somtd-eval", description="Evaluate the greedy policy of a trained somtd run."
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="run directory (config.yaml + checkpoint.pt)")
    p.add_argument("--episodes", type=int, default=1, help="greedy episodes per agent (default 1)")
    p.add_argument(
        "--render",
        choices=("png", "gif", "mp4", "none"),
        default="png",
        help="what to write of each agent's first episode (default png)",
    )
    p.add_argument("--out", help="output file (default RUN_DIR/eval.<ext>; one per agent with several agents)")
    add_set_flag(p, "evaluate on another setting, e.g. --set env.map=open17 (repeatable)")
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        help=f"env seed of agent 0 (agent k: S + k; default the run's seed + {EVAL_SEED_OFFSET})",
    )
    p.add_argument("--device", default="cpu", choices=("cpu", "cuda"))
    return p


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        if args.device == "cuda" and not torch.cuda.is_available():
            raise EvalError("--device cuda: CUDA is not available on this machine")
        result = evaluate(args.run_dir, args.episodes, args.overrides, args.seed, args.render, args.out, args.device)
    except (EvalError, RunLoadError) as exc:
        print(f"somtd-eval: error: {exc}", file=sys.stderr)
        return 2
    cfg = result.run.config
    where = cfg.env.map if cfg.env.name == "gridworld" else cfg.env.arena if cfg.env.name == "khepera" else ""
    print(f"{result.run.run_dir}: greedy policy on {cfg.env.name} {where}".rstrip())
    print(format_table(result.table()))
    for p in result.outputs:
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
