"""Building a population: A agents that share tensor shapes, with per-agent hyperparameters as [A] tensors.

``somtd-train`` builds one population from one config (agent k: seed + k); sweeps build one population per
group of configs whose shapes and schedule names agree (``group_key``). Only wiring lives here: which env,
which value function, which learner, and the phase-1 pre-classification.
"""

from __future__ import annotations

import dataclasses
import importlib
from dataclasses import dataclass
from typing import Any

import torch

from somtd.config import Config, ConfigError, config_to_dict, flatten
from somtd.envs.base import BatchedEnv
from somtd.learners import RandomPolicy, TD0Model
from somtd.learners.planning import PlanningTD0
from somtd.learners.qlearning import QLearning, successor_valid_fn
from somtd.som import grid_coords, grid_sq_dists, sample_init, train_offline, uniform_init
from somtd.values.som_value import SomValueMap
from somtd.values.table import TableValue

# Hyperparameters that may differ between the agents of one population (each becomes an [A] tensor).
PER_AGENT_KEYS = (
    "seed",
    "agents",
    "episodes",
    "agent.gamma",
    "agent.epsilon",
    "agent.value_init",
    "agent.soft_width",
    "agent.table_alpha",
    "pretrain.sigma_start",
    "pretrain.sigma_end",
    "pretrain.eta_start",
    "pretrain.eta_end",
    "online.sigma",
    "online.eta",
    "online.eta2",
    "logging.checkpoint_every",
    "logging.image_every",
    "logging.eval_every",
    "logging.tensorboard",
)


def group_key(cfg: Config) -> tuple[tuple[str, Any], ...]:
    """Configs with equal keys can share one population (same shapes, schedule names and env)."""
    flat = flatten(config_to_dict(cfg))
    hashable = {k: tuple(v) if isinstance(v, list) else v for k, v in flat.items()}  # list-valued keys
    return tuple(sorted((k, v) for k, v in hashable.items() if k not in PER_AGENT_KEYS))


def _per_agent(cfgs: list[Config], path: str, device: torch.device) -> torch.Tensor:
    vals = []
    for c in cfgs:
        obj: Any = c
        for part in path.split("."):
            obj = getattr(obj, part)
        vals.append(float(obj))
    return torch.tensor(vals, dtype=torch.float32, device=device)  # [A]


def build_env(cfg: Config, num_agents: int, seeds: torch.Tensor, device: torch.device) -> BatchedEnv:
    """Construct the batched env named by ``env.name``; bad maps/arenas raise ConfigError naming the key."""
    e = cfg.env
    if e.name == "gridworld":
        from somtd.envs.gridworld import GridWorld, MapError, load_map

        try:
            grid_map = load_map(e.map)
        except MapError as exc:
            raise ConfigError(f"env.map: {exc}") from None
        return GridWorld(grid_map, num_agents, e.num_envs, e.max_steps, seeds, device=device)
    if e.name == "khepera":
        from somtd.envs.khepera import ArenaError, KheperaEnv, load_arena

        try:
            arena = load_arena(e.arena)
        except ArenaError as exc:
            raise ConfigError(f"env.arena: {exc}") from None
        params = dataclasses.replace(
            e.khepera, forward_reward=e.forward_reward, collision_ends_episode=e.collision_ends_episode
        )
        return KheperaEnv(arena, params, num_agents, e.num_envs, e.max_steps, seeds, device=device)
    if ":" in e.name:
        mod_name, _, cls_name = e.name.partition(":")
        try:
            cls = getattr(importlib.import_module(mod_name), cls_name)
        except (ImportError, AttributeError) as exc:
            raise ConfigError(f"env.name: cannot load {e.name!r}: {exc}") from None
        return cls(num_agents=num_agents, num_envs=e.num_envs, max_steps=e.max_steps, seeds=seeds, device=device)
    raise ConfigError(f"env.name: unknown env {e.name!r}; expected gridworld, khepera or module:Class")


def pretrain_som(cfgs: list[Config], env: BatchedEnv, seeds: torch.Tensor, samples: torch.Tensor) -> torch.Tensor:
    """Phase 1 (section 4): pre-classify a map per agent on ``samples`` [A, M, D], the env's representative
    states. Returns the prototypes [A, N, D]."""
    c0 = cfgs[0]
    som, pre = c0.agent.som, c0.pretrain
    dev = samples.device
    n = som.rows * som.cols
    if som.init == "sample":
        w = sample_init(seeds, samples, n)  # [A, N, D]
    else:
        w = uniform_init(seeds, n, samples.amin(dim=1), samples.amax(dim=1))  # [A, N, D]
    if pre.epochs == 0:
        return w
    grid_d2 = grid_sq_dists(grid_coords(som.rows, som.cols, device=dev))  # [N, N]
    return train_offline(
        w,
        samples,
        grid_d2,
        epochs=pre.epochs,
        sigma_start=_per_agent(cfgs, "pretrain.sigma_start", dev),
        sigma_end=_per_agent(cfgs, "pretrain.sigma_end", dev),
        eta_start=_per_agent(cfgs, "pretrain.eta_start", dev),
        eta_end=_per_agent(cfgs, "pretrain.eta_end", dev),
        schedule=pre.schedule,
        mode=pre.mode,
        per=pre.per,
        neighbourhood=som.neighbourhood,
        seeds=seeds,
    )  # [A, N, D]


def _samples_from_arenas(env: BatchedEnv, cfg: Config) -> torch.Tensor:
    """[A, M, D] pre-classification sample drawn in ``pretrain.arenas`` (Khepera only)."""
    if cfg.env.name != "khepera":
        raise ConfigError(f"pretrain.arenas: only the khepera env has arenas, not {cfg.env.name!r}")
    from somtd.envs.khepera import ArenaError

    try:
        return env.representative_states(cfg.pretrain.sample, arenas=list(cfg.pretrain.arenas))  # [A, M, D]
    except ArenaError as exc:
        raise ConfigError(f"pretrain.arenas: {exc}") from None


@dataclass
class Population:
    """A agents trained together: the env they share, their value function and learner."""

    cfgs: list[Config]
    seeds: torch.Tensor  # [A] int64
    env: BatchedEnv
    value: Any  # ValueFunction | None (random policy)
    learner: Any  # Learner
    episodes: torch.Tensor  # [A] long: episode budget per agent
    samples: torch.Tensor | None = None  # [A, M, D] the pre-classification sample (SOM value maps)

    @property
    def num_agents(self) -> int:
        return int(self.seeds.shape[0])


def build_population(cfgs: list[Config], device: torch.device | str = "cpu") -> Population:
    """One population from configs that share ``group_key``; agent k uses ``cfgs[k].seed``."""
    if not cfgs:
        raise ValueError("empty population")
    key = group_key(cfgs[0])
    for c in cfgs[1:]:
        if group_key(c) != key:
            raise ValueError("configs of one population must agree on every key but the per-agent ones")
    device = torch.device(device)
    c0 = cfgs[0]
    a = len(cfgs)
    seeds = torch.tensor([c.seed for c in cfgs], dtype=torch.int64, device=device)  # [A]
    env = build_env(c0, a, seeds, device)
    value: Any = None
    samples = None
    if c0.agent.learner != "random":
        if c0.agent.value == "table":
            if env.num_states is None:
                raise ConfigError(f"agent.value: env {c0.env.name!r} has no discrete states for a look-up table")
            value = TableValue(
                env.num_states,
                env.state_index,
                value_init=_per_agent(cfgs, "agent.value_init", device),
                alpha=_per_agent(cfgs, "agent.table_alpha", device),
            )
        else:
            if c0.pretrain.arenas:  # pre-classify on other arenas' situations (Khepera)
                samples = _samples_from_arenas(env, c0)  # [A, M, D]
            else:
                samples = env.representative_states(c0.pretrain.sample)  # [A, M, D]
            w = pretrain_som(cfgs, env, seeds, samples)  # [A, N, D]
            som_cls: Any = SomValueMap
            extra: dict[str, Any] = {}
            if c0.agent.learner == "qlearning":
                from somtd.values.qsom import QSomMap

                som_cls, extra = QSomMap, {"num_actions": env.num_actions}
            value = som_cls(
                w,
                c0.agent.som.rows,
                c0.agent.som.cols,
                value_init=_per_agent(cfgs, "agent.value_init", device),
                sigma=_per_agent(cfgs, "online.sigma", device),
                eta=_per_agent(cfgs, "online.eta", device),
                eta2=_per_agent(cfgs, "online.eta2", device),
                refine=c0.online.refine,
                readout=c0.agent.readout,
                soft_width=_per_agent(cfgs, "agent.soft_width", device),
                neighbourhood_name=c0.agent.som.neighbourhood,
                **extra,
            )
    if c0.agent.learner == "random":
        learner: Any = RandomPolicy(seeds)
    elif c0.agent.learner == "qlearning":
        learner = QLearning(
            value,
            gamma=_per_agent(cfgs, "agent.gamma", device),
            epsilon=_per_agent(cfgs, "agent.epsilon", device),
            seeds=seeds,
            next_valid=successor_valid_fn(env),
            bootstrap_truncated=c0.agent.bootstrap_truncated,
        )
    else:
        td0_kwargs: dict[str, Any] = {}
        td0_cls: Any = TD0Model
        if c0.agent.planning_steps > 0:
            td0_cls = PlanningTD0
            td0_kwargs = {
                "planning_steps": c0.agent.planning_steps,
                "planning_batch": c0.agent.planning_batch,
                "planning_buffer": c0.agent.planning_buffer,
                "lower_only": c0.agent.planning_lower_only,
            }
        learner = td0_cls(
            value,
            gamma=_per_agent(cfgs, "agent.gamma", device),
            epsilon=_per_agent(cfgs, "agent.epsilon", device),
            seeds=seeds,
            model_reward=c0.agent.model_reward,
            bootstrap_truncated=c0.agent.bootstrap_truncated,
            **td0_kwargs,
        )
    if c0.consolidation.enabled:
        from somtd.values.consolidation import ConsolidatingValue, ConsolidationLearner

        cc = c0.consolidation
        value = ConsolidatingValue(
            value,
            threshold=cc.threshold,
            buffer=cc.buffer,
            epochs=cc.epochs,
            sigma_start=cc.sigma_start,
            sigma_end=cc.sigma_end,
            eta_start=cc.eta_start,
            eta_end=cc.eta_end,
            ridge=cc.ridge,
            seeds=seeds,
        )
        learner.value = value
        learner = ConsolidationLearner(learner, every=cc.every)
    episodes = torch.tensor([c.episodes for c in cfgs], dtype=torch.int64)  # [A]
    return Population(cfgs=cfgs, seeds=seeds, env=env, value=value, learner=learner, episodes=episodes, samples=samples)


def solo_configs(cfg: Config) -> list[Config]:
    """The A configs of ``somtd-train``: agent k is the same config with seed + k."""
    return [dataclasses.replace(cfg, seed=cfg.seed + k, agents=1) for k in range(cfg.agents)]


__all__ = ["PER_AGENT_KEYS", "Population", "build_population", "group_key", "solo_configs"]
