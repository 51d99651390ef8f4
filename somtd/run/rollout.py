"""The one greedy rollout: every env of a population runs one greedy episode with the learned values.

There is no learning. Used by the end-of-training summary, the ``eval/*`` TensorBoard curves, the pictures and
somtd-eval. ``evaluation_episodes`` is the evaluation protocol of summary.json: ``logging.eval_episodes`` greedy
episodes per agent on fresh seeds (agent seed + ``EVAL_SEED_OFFSET``, as somtd-eval), one env per episode; a
deterministic env (the gridworld) runs one, since every episode would be the same.

Greedy means epsilon 0 and ties broken by the lowest action index (``learner.act(..., greedy=True)``), or at
random with ``logging.eval_ties: random`` from the evaluation's own stream (``STREAM_EVAL_TIES``), so a rollout
never disturbs a training run's random streams.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from somtd.envs.base import BatchedEnv
from somtd.population import Population, build_env

EVAL_SEED_OFFSET = 1_000_000
"""Evaluation env seed = the agent's seed + this (fresh env randomness; ``somtd.run.evaluate`` uses the same)."""


@dataclass
class EpisodeRecord:
    """One greedy episode of one env of one agent, as plain Python values."""

    agent: int
    """Agent index."""
    env: int
    """Env index."""
    seed: int
    """The agent's env seed."""
    ret: float = 0.0
    """Return."""
    length: int = 0
    """Steps taken (up to the cap)."""
    collisions: float = 0.0
    """Steps that ended in contact (Khepera)."""
    terminated: bool = False
    """The episode reached a terminal state (not truncated)."""
    obs: list[list[float]] = field(default_factory=list)
    """Observations along the episode, start included: [length + 1, D]."""
    poses: list[list[float]] = field(default_factory=list)
    """Poses (x, y, heading) along the episode, start included, where the env has poses (Khepera)."""
    collided: list[bool] = field(default_factory=list)
    """Contact on arrival at each pose (the start: False), where the env has poses."""


@dataclass
class GreedyEpisodes:
    """Greedy episodes of every env of every agent, as arrays ``[A, E, ...]``."""

    seeds: list[int]
    """Env seed of each agent."""
    ret: np.ndarray  # [A, E] float64
    """Returns."""
    length: np.ndarray  # [A, E] int64
    """Steps taken while running."""
    collisions: np.ndarray  # [A, E] float64
    """Steps that ended in contact."""
    terminated: np.ndarray  # [A, E] bool
    """Episodes that reached a terminal state."""
    obs: np.ndarray  # [A, E, T+1, D] float32
    """Observations, start included; entries past ``length + 1`` repeat nothing meaningful."""
    poses: np.ndarray | None  # [A, E, T+1, 3] float64
    """Poses where the env has them (Khepera), else None."""
    collided: np.ndarray | None  # [A, E, T+1] bool
    """Contact on arrival at each pose, where the env has poses."""
    distance: np.ndarray | None = None  # [A, E] float64
    """Metres driven, where the env reports ``info["distance"]`` (Khepera), else None."""

    @property
    def num_agents(self) -> int:
        """A."""
        return int(self.ret.shape[0])

    def displacement(self) -> np.ndarray | None:
        """Straight-line metres from each episode's start to its end pose [A, E]; None without poses."""
        if self.poses is None:
            return None
        a_n, e_n = self.length.shape  # A, E
        end = self.poses[np.arange(a_n)[:, None], np.arange(e_n)[None, :], self.length]  # [A, E, 3]
        return np.hypot(*(end[..., :2] - self.poses[:, :, 0, :2]).transpose(2, 0, 1))  # [A, E]

    def greedy_length(self, a: int, e: int = 0) -> int | None:
        """Steps to the terminal state of agent ``a``'s env ``e``; None if it did not terminate."""
        return int(self.length[a, e]) if bool(self.terminated[a, e]) else None

    def greedy_lengths(self, e: int = 0) -> list[int | None]:
        """``greedy_length`` of every agent's env ``e``: [A]."""
        return [self.greedy_length(a, e) for a in range(self.num_agents)]

    def path(self, a: int, e: int = 0) -> list[list[float]]:
        """Observations of the episode, start included: [length + 1, D]."""
        return self.obs[a, e, : int(self.length[a, e]) + 1].tolist()

    def pose_path(self, a: int, e: int = 0) -> list[list[float]]:
        """Poses of the episode, start included (empty where the env has no poses)."""
        return [] if self.poses is None else self.poses[a, e, : int(self.length[a, e]) + 1].tolist()

    def collided_path(self, a: int, e: int = 0) -> list[bool]:
        """Contact on arrival at each pose (empty where the env has no poses)."""
        return [] if self.collided is None else self.collided[a, e, : int(self.length[a, e]) + 1].tolist()

    def record(self, a: int, e: int = 0) -> EpisodeRecord:
        """Agent ``a``'s env ``e`` as an ``EpisodeRecord``."""
        return EpisodeRecord(
            agent=a,
            env=e,
            seed=self.seeds[a],
            ret=float(self.ret[a, e]),
            length=int(self.length[a, e]),
            collisions=float(self.collisions[a, e]),
            terminated=bool(self.terminated[a, e]),
            obs=self.path(a, e),
            poses=self.pose_path(a, e),
            collided=self.collided_path(a, e),
        )

    def records(self) -> list[list[EpisodeRecord]]:
        """Every episode as records [A][E]."""
        a_n, e_n = self.ret.shape
        return [[self.record(a, e) for e in range(e_n)] for a in range(a_n)]


def fresh_env(pop: Population, num_envs: int = 1, seed: int | torch.Tensor | None = None) -> BatchedEnv:
    """A new env like ``pop``'s (same config) with ``num_envs`` envs per agent.

    Agent ``k``'s env seeds are ``seed + k`` for an int ``seed``, ``seed[k]`` for an [A] tensor (default: the
    population's seeds), so an evaluation never touches the training env.
    """
    c0 = pop.cfgs[0]
    cfg = dataclasses.replace(c0, env=dataclasses.replace(c0.env, num_envs=num_envs))
    if isinstance(seed, torch.Tensor):
        seeds = seed.to(device=pop.seeds.device, dtype=torch.int64)  # [A]
    else:
        seeds = pop.seeds if seed is None else seed + torch.arange(pop.num_agents, device=pop.seeds.device)  # [A]
    return build_env(cfg, pop.num_agents, seeds, pop.seeds.device)


def greedy_episodes(learner: Any, env: BatchedEnv, seeds: Any, max_steps: int | None = None) -> GreedyEpisodes:
    """One greedy episode in every env of ``env`` with ``learner``'s values, no learning.

    Env e of agent a runs until its first episode ends (terminal, or truncated at ``max_steps``, default the
    env's cap); the batch steps until all have ended. ``seeds`` [A] label the records.
    """
    cap = max_steps or env.max_steps
    state, obs = env.reset()
    a, e = obs.shape[0], obs.shape[1]  # A, E
    dev = obs.device
    has_pose = env.kind == "khepera"
    running = torch.ones(a, e, dtype=torch.bool, device=dev)  # [A, E]
    ret = torch.zeros(a, e, dtype=torch.float64, device=dev)  # [A, E]
    col = torch.zeros(a, e, dtype=torch.float64, device=dev)  # [A, E]
    dist = torch.zeros(a, e, dtype=torch.float64, device=dev)  # [A, E]
    has_dist = False
    steps = torch.zeros(a, e, dtype=torch.int64, device=dev)  # [A, E] moves while running
    term = torch.zeros(a, e, dtype=torch.bool, device=dev)  # [A, E] ended in a terminal state
    path = [obs]  # T+1 x [A, E, D]
    poses = [state.pose.double()] if has_pose else []  # T+1 x [A, E, 3]: start pose, then after each step
    hits = [torch.zeros(a, e, dtype=torch.bool, device=dev)] if has_pose else []  # T+1 x [A, E]
    with torch.no_grad():
        for t in range(cap):
            actions = learner.act(env, state, obs, t, greedy=True)  # [A, E]
            res = env.step(state, actions)
            c = res.info["collision"].bool() if "collision" in res.info else torch.zeros_like(running)  # [A, E]
            ret += torch.where(running, res.reward.double(), 0.0)  # [A, E]
            col += (running & c).double()  # [A, E]
            if "distance" in res.info:
                has_dist = True
                dist += torch.where(running, res.info["distance"].double(), 0.0)  # [A, E]
            steps += running.long()  # [A, E]
            path.append(res.next_obs)  # [A, E, D]
            if has_pose:
                poses.append(res.info["pose"].double())  # [A, E, 3]
                hits.append(c)  # [A, E]
            term |= running & res.terminated  # [A, E]
            running = running & ~(res.terminated | res.truncated)  # [A, E]
            if not bool(running.any()):
                break
            state, obs = res.state, res.obs
    return GreedyEpisodes(
        seeds=[int(s) for s in torch.as_tensor(seeds).tolist()],
        ret=ret.cpu().numpy(),
        length=steps.cpu().numpy(),
        collisions=col.cpu().numpy(),
        terminated=term.cpu().numpy(),
        obs=torch.stack(path, dim=2).cpu().numpy(),  # [A, E, T+1, D]
        poses=torch.stack(poses, dim=2).cpu().numpy() if has_pose else None,  # [A, E, T+1, 3]
        collided=torch.stack(hits, dim=2).cpu().numpy() if has_pose else None,  # [A, E, T+1]
        distance=dist.cpu().numpy() if has_dist else None,  # [A, E]
    )


def greedy_rollout(pop: Population, max_steps: int | None = None) -> GreedyEpisodes:
    """One greedy episode per agent on a fresh one-env copy of the population's env (the training seeds)."""
    return greedy_episodes(pop.learner, fresh_env(pop), pop.seeds, max_steps)


def evaluation_episodes(pop: Population, episodes: int | None = None) -> GreedyEpisodes | None:
    """The evaluation protocol: ``episodes`` (default ``logging.eval_episodes``) greedy episodes per agent.

    One fresh env per episode, agent k's seeded ``pop.seeds[k] + EVAL_SEED_OFFSET`` (somtd-eval's default); a
    deterministic env runs one episode. The random policy is evaluated too (its own random actions). None when
    ``episodes`` is 0.
    """
    n = pop.cfgs[0].logging.eval_episodes if episodes is None else episodes
    if n <= 0:
        return None
    env = fresh_env(pop, 1 if pop.env.deterministic else n, pop.seeds + EVAL_SEED_OFFSET)
    try:
        return greedy_episodes(pop.learner, env, pop.seeds + EVAL_SEED_OFFSET)
    finally:
        close = getattr(env, "close", None)
        if callable(close):
            close()


__all__ = [
    "EVAL_SEED_OFFSET",
    "EpisodeRecord",
    "GreedyEpisodes",
    "evaluation_episodes",
    "fresh_env",
    "greedy_episodes",
    "greedy_rollout",
]
