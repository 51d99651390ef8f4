"""The driving robot of ``reproduce_khepera.py --part driving`` (issue 16): its methods, their training in office
and their greedy evaluation per arena (per-agent collisions, distance, displacement, turn reversals, forward share
and the drawn episodes of the first seed). ``_khepera_docs.py`` makes the doc section and pictures of the result.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from somtd.config import load_config
from somtd.config.schema import BraitenbergConfig
from somtd.population import build_env, build_population, solo_configs
from somtd.run.rollout import EVAL_SEED_OFFSET, greedy_episodes
from somtd.run.training import run_training

BRAITENBERG = BraitenbergConfig().threshold
"""The Braitenberg avoider's threshold: the default, tuned with ``--part threshold`` on seeds below 1000."""
NOISE_STD = 30.0
"""Sensor noise of the noise check, raw units (about 3% of the 1023 range; the real robot's few percent)."""


def mean(xs: list[float]) -> float:
    return sum(xs) / len(xs)


def median(xs: list[float]) -> float:
    return float(np.median(np.asarray(xs, dtype=np.float64)))


DRIVING_ARENAS = ("office", "cluttered", "corridor", "random")
"""Evaluation arenas: office and cluttered were used for tuning (seeds < 1000); corridor and random never were."""
TUNING_ARENAS = ("office", "cluttered")
DRIVING_METHODS = {
    "random": ("khepera.yaml", ["agent.learner=random"], "random policy"),
    "braitenberg": (
        "khepera.yaml",
        ["agent.learner=braitenberg", f"agent.braitenberg.threshold={BRAITENBERG}"],
        f"Braitenberg avoider (threshold {BRAITENBERG:g})",
    ),
    "khepera_paper": ("khepera_paper.yaml", [], "khepera_paper.yaml (the paper as written)"),
    "khepera_fig6": ("khepera_fig6.yaml", [], "khepera_fig6.yaml (look-ahead over V only)"),
    "som": (
        "khepera.yaml",
        [],
        "driving SOM, khepera.yaml (gamma 0.7: V in the look-ahead, forward reward 50/m, turn-reversal cost 0.3, "
        "contact -2)",
    ),
    "som_gamma0": ("khepera.yaml", ["agent.gamma=0.0"], "ablation: khepera.yaml at gamma 0 (V out of the score)"),
    "som_no_reversal_cost": (
        "khepera.yaml",
        ["env.khepera.turn_reversal_cost=0.0"],
        "khepera.yaml without the turn-reversal cost (the previous V row)",
    ),
    "som_contact": (
        "khepera.yaml",
        ["env.khepera.model_contact=false"],
        "khepera.yaml, contact learned by V (the model predicts the progress and the reversal cost only)",
    ),
    "table": ("khepera.yaml", ["agent.value=table"], "look-up table, 256 states, khepera.yaml's setting"),
    "braitenberg_noise": (
        "khepera.yaml",
        [
            "agent.learner=braitenberg",
            f"agent.braitenberg.threshold={BRAITENBERG}",
            f"env.khepera.noise_std={NOISE_STD}",
        ],
        f"Braitenberg avoider, sensor noise std {NOISE_STD:g} of 1023",
    ),
    "som_noise": (
        "khepera.yaml",
        [f"env.khepera.noise_std={NOISE_STD}"],
        f"driving SOM, khepera.yaml, sensor noise std {NOISE_STD:g}",
    ),
    "som_gamma0_noise": (
        "khepera.yaml",
        ["agent.gamma=0.0", f"env.khepera.noise_std={NOISE_STD}"],
        f"ablation at gamma 0, sensor noise std {NOISE_STD:g}",
    ),
    "som_contact1": (
        "khepera.yaml",
        ["env.khepera.collision_reward=-1.0"],
        "khepera.yaml with the contact penalty -1 (the previous driving SOM)",
    ),
    "som_contact1_noise": (
        "khepera.yaml",
        ["env.khepera.collision_reward=-1.0", f"env.khepera.noise_std={NOISE_STD}"],
        f"khepera.yaml with the contact penalty -1, sensor noise std {NOISE_STD:g}",
    ),
}
"""name -> (config, overrides, label). Every method trains in the config's arena (office) for --episodes."""
DRAWN = ("som", "braitenberg")
"""Methods whose first evaluation episodes (seed0) are drawn side by side per arena."""


class ActionLog:
    """A learner wrapper for ``greedy_episodes``: acts like ``learner`` and keeps every step's actions."""

    def __init__(self, learner) -> None:
        self.learner = learner
        self.actions: list[torch.Tensor] = []  # T x [A, E]

    def act(self, env, state, obs: torch.Tensor, step: int, greedy: bool = False) -> torch.Tensor:
        actions = self.learner.act(env, state, obs, step, greedy)  # [A, E]
        self.actions.append(actions.clone())
        return actions


def turn_figures(actions: list[torch.Tensor], length: torch.Tensor) -> tuple[list[float], list[float]]:
    """Per agent: the share of turn pairs (two turns in a row) whose second undoes the first (left-right or
    right-left: rocking), and the share of steps driven forward; over the steps before each episode's end."""
    act = torch.stack(actions, 2)  # [A, E, T]
    live = torch.arange(act.shape[2]).view(1, 1, -1) < length.view(*length.shape, 1)  # [A, E, T]
    turn = (act < 2) & live  # [A, E, T]
    pair = turn[..., 1:] & turn[..., :-1]  # [A, E, T-1]
    flip = pair & (act[..., 1:] != act[..., :-1])  # [A, E, T-1]
    rev = (flip.sum((1, 2)).double() / pair.sum((1, 2)).clamp(min=1).double()).tolist()  # [A]
    fwd = (((act == 2) & live).sum((1, 2)).double() / live.sum((1, 2)).clamp(min=1).double()).tolist()  # [A]
    return rev, fwd


def eval_arena(pop, cfg, arena: str, episodes: int) -> dict:
    """Greedy episodes of every agent in ``arena`` on fresh seeds (seed + EVAL_SEED_OFFSET): per-agent means."""
    c = load_config(
        cfg["path"], [*cfg["overrides"], f"env.khepera.arena={arena}", f"env.num_envs={episodes}"]
    )  # the same settings, another arena, one env per episode
    seeds = pop.seeds + EVAL_SEED_OFFSET  # [A]
    env = build_env(c, pop.num_agents, seeds, pop.seeds.device)
    log = ActionLog(pop.learner)
    ev = greedy_episodes(log, env, seeds)
    rev, fwd = turn_figures(log.actions, torch.as_tensor(ev.length))
    out = {
        "collisions": ev.collisions.mean(1).tolist(),  # [A]
        "distance": ev.distance.mean(1).tolist(),  # [A]
        "displacement": ev.displacement().mean(1).tolist(),  # [A]
        "reversals": rev,  # [A]
        "forward_share": fwd,  # [A]
    }
    n = min(3, episodes)
    out["drawn"] = {
        "poses": [ev.poses[0, e, : int(ev.length[0, e]) + 1].round(5).tolist() for e in range(n)],
        "collided": [ev.collided[0, e, : int(ev.length[0, e]) + 1].tolist() for e in range(n)],
    }
    return out


def train_population(cfg, run_dir: Path) -> tuple:
    """Train ``cfg``'s agents as one population through ``run_training`` (as ``somtd-train``): (pop, result,
    seconds)."""
    t0 = time.perf_counter()
    pop = build_population(solo_configs(cfg))
    res = run_training(cfg, run_dir, progress=False, pop=pop)
    return pop, res, time.perf_counter() - t0


def train_figures(res, seeds: int) -> dict[str, list]:
    """Per seed of a ``run_training`` result: its seed, failed flag, collisions per episode over the first and the
    last 10 episodes and metres per episode over the last 10."""
    per_agent = {k: [r for r in res.rows if r.agent == k] for k in range(seeds)}
    return {
        "seeds": [a["seed"] for a in res.summary["agents"]],
        "failed": [bool(a["failed"]) for a in res.summary["agents"]],
        "first10": [mean([r.collisions for r in per_agent[k][:10]]) for k in range(seeds)],
        "last10": [mean([r.collisions for r in per_agent[k][-10:]]) for k in range(seeds)],
        "dist10": [mean([r.distance for r in per_agent[k][-10:]]) for k in range(seeds)],
    }


def train_method(name: str, args: argparse.Namespace, runs: Path, arenas: list[str]) -> dict:
    """Train driving method ``name`` (``DRIVING_METHODS``) in office, then evaluate it greedily in ``arenas``."""
    path, extra, label = DRIVING_METHODS[name]
    overrides = [*extra, f"seed={args.seed0}", f"agents={args.seeds}", f"episodes={args.episodes}"]
    quiet = ["logging.tensorboard=false", "logging.eval_episodes=0"]
    cfg = load_config(path, [*overrides, *quiet])
    pop, res, train_s = train_population(cfg, runs / name)
    f = train_figures(res, args.seeds)
    out = {
        "label": label,
        "config": f"configs/{path}",
        "overrides": overrides,
        "train_seconds": train_s,
        "seeds": f["seeds"],
        "failed": f["failed"],
        "train_first10": f["first10"],
        "train_last10": f["last10"],
        "train_dist10": f["dist10"],
        "eval": {},
    }
    for arena in arenas:
        t1 = time.perf_counter()
        out["eval"][arena] = eval_arena(
            pop, {"path": path, "overrides": [*overrides, *quiet]}, arena, args.eval_episodes
        )
        out["eval"][arena]["seconds"] = time.perf_counter() - t1
        e = out["eval"][arena]
        print(
            f"{name:>18} {arena:>9}: collisions {median(e['collisions']):.2f}, distance "
            f"{median(e['distance']):.3f} m, displacement {median(e['displacement']):.3f} m (medians)",
            flush=True,
        )
    return out
