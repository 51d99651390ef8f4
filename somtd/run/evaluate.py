"""Evaluation of a trained run (what ``somtd-eval`` runs): greedy episodes on fresh seeds, a table, renderings.

    somtd-eval RUN_DIR [--episodes N] [--render png|gif|mp4] [--out PATH] [--set K=V ...] [--seed S]

The run's ``config.yaml`` and ``checkpoint.pt`` are loaded safely (``torch.load(..., weights_only=True)``),
the population is rebuilt with N envs per agent and the trained value function restored; each env then runs
one greedy episode (epsilon 0, ``act(..., greedy=True)``: ties by ``logging.eval_ties``), no learning.
Env seeds are ``S + k`` for agent k (default ``S`` = the run's seed + ``EVAL_SEED_OFFSET``, so the Khepera's
start poses and sensor noise are not the training ones; the gridworld is deterministic).

``--set`` evaluates on another map or arena (``--set env.map=open17``, ``--set env.arena=cluttered``,
``--set env.max_steps=200``); keys that fix the checkpoint's tensors (``api.STRUCTURAL_KEYS``: SOM size, value
kind, learner, number of agents, env name) are refused.

Rendering (``--render``, default png) of each agent's first episode, to ``--out`` (default
``RUN_DIR/eval/<overrides>_seed<S>/eval.<ext>``, so evaluations on other settings never overwrite each other;
with several agents, one file per agent: ``eval_agent000.png``, ...):

- gridworld ``png``: the value heatmap with the greedy path (``viz.gridworld_value_image``); ``gif`` (or
  ``mp4``): the agent walking the path over the heatmap;
- Khepera ``png``: the top-down trajectory with collisions marked; ``gif``/``mp4``: frames of the episode
  (mp4 needs ``imageio-ffmpeg``; without it ``--render mp4`` is an error, use gif).

Every error is one line ``somtd-eval: error: ...`` and exit status 2.
"""

from __future__ import annotations

import hashlib
import importlib.util
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from somtd import viz
from somtd.config import Config
from somtd.run.agents import LoadedRun, load_population, read_run_config
from somtd.run.rollout import EpisodeRecord, greedy_episodes
from somtd.run.rundir import lock_holder

EVAL_SEED_OFFSET = 1_000_000
"""Default evaluation seed = the run's seed + this (fresh env randomness, far from any training seed)."""


class EvalError(Exception):
    """Bad input to somtd-eval: one line, exit 2."""


def setting(cfg: Config) -> str:
    """Where a run's env is, in words: ``map paper17`` (gridworld), ``arena office`` (Khepera), else ``""``."""
    if cfg.env.name == "gridworld":
        return f"map {cfg.env.gridworld.map}"
    if cfg.env.name == "khepera":
        return f"arena {cfg.env.khepera.arena}"
    return ""


def eval_name(overrides: list[str] | tuple[str, ...], seed: int) -> str:
    """The directory name of one evaluation under ``RUN_DIR/eval/``: its ``--set`` overrides and seed.

    ``["env.gridworld.map=open17"]`` with seed 1000000 -> ``env.gridworld.map-open17_seed1000000``; characters
    other than letters, digits, ``.``, ``_`` and ``-`` become ``-``; long names are cut and end in a hash.
    """
    parts = [re.sub(r"[^A-Za-z0-9._-]+", "-", o.strip()) for o in overrides] + [f"seed{seed}"]
    name = "_".join(p for p in parts if p)
    if len(name) > 120:
        name = name[:100] + "-" + hashlib.sha1(name.encode()).hexdigest()[:12]
    return name


def default_out(run_dir: Path, overrides: list[str] | tuple[str, ...], seed: int, kind: str) -> Path:
    """Where an evaluation writes by default: ``RUN_DIR/eval/<eval_name>/eval.<kind>`` (one per setting)."""
    return run_dir / "eval" / eval_name(overrides, seed) / f"eval.{kind}"


@dataclass
class EvalResult:
    """What ``evaluate`` returns: the loaded run, its greedy episode records [A][E] and the rendered files."""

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
                    "truncated": sum(not r.terminated for r in recs),
                }
            )
        return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    """The rows of ``EvalResult.table`` as a text table: a header line, then one line per agent.

    Every column is 11 characters wide, right-aligned; floats are shown with two decimals.
    """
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
        "truncated",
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


def _write_animation(kind: str, frames: list[np.ndarray], path: Path, fps: float) -> Path:
    """Write ``frames`` [H, W, 3] uint8 as a GIF or an MP4 (``kind``); returns the path."""
    if kind == "gif":
        return viz.save_gif(frames, path, fps=fps)
    _write_mp4(frames, path, fps=fps)
    return path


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
    """Frames [H, W, 3] uint8 of a Khepera episode, one per pose.

    Each frame is the env's own top-down rgb_array renderer (``somtd.envs.khepera.gym_env.render_world``, robot
    with its sensor rays) with the path so far drawn in, or, without it, ``viz.khepera_trajectory_image`` of the
    path so far.
    """
    try:
        from somtd.envs.khepera.gym_env import render_world
    except ImportError:
        render_world = None
    poses = np.asarray(rec.poses, dtype=np.float64)  # [T+1, 3]
    radius = env.params.body_radius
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
    """Mark the path so far into ``img`` in place: blue dots, red where a step ended in contact.

    Positions are in ``render_world``'s pixel frame (10 px padding, y up).
    """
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
    if env.kind == "gridworld":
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
                written.append(_write_animation(kind, frames, paths[k], fps=8))
        return written
    if env.kind == "khepera":
        radius = env.params.body_radius
        for k, recs in enumerate(records):
            rec = recs[0]
            if kind == "png":
                title = f"{loaded.run_dir.name} agent {k} on {env.arena.name}"
                img = viz.khepera_trajectory_image(env.arena, rec.poses, rec.collided, radius, title)
                written.append(viz.save_png(img, paths[k]))
                continue
            written.append(_write_animation(kind, khepera_frames(env, rec, k), paths[k], fps=10))
        return written
    raise EvalError(f"--render: no renderer for env {type(env).__name__} (use --render none)")


def refuse_locked_output(run_dir: Path, out: Path) -> None:
    """Raise ``EvalError`` when ``out`` lies in ``run_dir`` while a run holds that directory's lock."""
    holder = lock_holder(run_dir)
    if holder is None:
        return
    try:
        inside = out.resolve().is_relative_to(run_dir.resolve())
    except OSError:
        inside = True
    if inside:
        raise EvalError(
            f"{run_dir} is in use by a training run (pid {holder or 'unknown'}): nothing is written into it; "
            "pass --out PATH outside the run directory"
        )


def evaluate(
    run_dir: str | Path,
    episodes: int = 1,
    overrides: list[str] | tuple[str, ...] = (),
    seed: int | None = None,
    render_kind: str | None = None,
    out: str | Path | None = None,
    device: str = "cpu",
    allow_import: bool = False,
) -> EvalResult:
    """Python entry of somtd-eval; raises ``RunLoadError`` / ``EvalError`` with one-line messages.

    While a run trains in ``run_dir`` (its lock is held) the greedy evaluation reads its latest checkpoint, but
    nothing is written there: an output inside the run directory (the default ``eval.<ext>``) is refused.
    """
    if episodes < 1:
        raise EvalError(f"--episodes: must be >= 1, got {episodes}")
    trained, _ = read_run_config(run_dir, overrides, allow_import)
    eval_seed = trained.seed + EVAL_SEED_OFFSET if seed is None else seed
    if eval_seed < 0:
        raise EvalError(f"--seed: must be >= 0, got {eval_seed}")
    out_path = Path(out) if out else default_out(Path(run_dir), overrides, eval_seed, str(render_kind))
    if render_kind and render_kind != "none":
        refuse_locked_output(Path(run_dir), out_path)
    loaded = load_population(
        run_dir, overrides, seed=eval_seed, num_envs=episodes, device=device, allow_import=allow_import
    )
    if loaded.pop.value is None:
        raise EvalError(f"{run_dir}: the run used the random policy; there is no learned value function")
    records = greedy_episodes(loaded.pop.learner, loaded.pop.env, loaded.pop.seeds).records()
    outputs: list[Path] = []
    if render_kind and render_kind != "none":
        outputs = render(loaded, records, render_kind, out_path)
    return EvalResult(run=loaded, records=records, outputs=outputs)
