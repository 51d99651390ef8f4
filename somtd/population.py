"""Building a population: A agents that share tensor shapes, with per-agent hyperparameters as [A] tensors.

``somtd-train`` builds one population from one config (agent k: seed + k); sweeps build one population per
group of configs whose shapes and schedule names agree (``group_key``). Only wiring lives here: which env,
which value function, which learner, the phase-1 pre-classification and the value sweeps after it
(``agent.planning.sweeps``).
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import math
import sys
from dataclasses import dataclass
from typing import Any

import torch

from somtd.config import Config, ConfigError, config_to_dict, flatten, uses_som
from somtd.config.schema import AUTO, MAX_NEURONS
from somtd.envs.base import EnvBase, EnvProtocolError, check_env
from somtd.learners.consolidation import with_consolidation
from somtd.learners.registry import LEARNERS, LearnerContext
from somtd.learners.sweeps import sweep_values
from somtd.som import grid_coords, grid_sq_dists, sample_init, train_offline, uniform_init
from somtd.values.registry import VALUES, ValueContext

# Hyperparameters that may differ between the agents of one population (each becomes an [A] tensor).
PER_AGENT_KEYS = (
    "seed",
    "agents",
    "episodes",
    "steps",
    "agent.gamma",
    "agent.epsilon",
    "agent.epsilon_final",
    "agent.epsilon_decay_steps",
    "agent.value_init",
    "agent.som.soft_width",
    "agent.table.alpha",
    "agent.tiles.alpha",
    "agent.sarsa.trace_decay",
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
    "logging.eval_episodes",
    "logging.tensorboard",
)


USER_ENV_MAX_STEPS = 1000
"""``env.max_steps`` of a ``module:Class`` env when neither the config nor the class's ``max_steps`` default
sets it."""


def group_key(cfg: Config) -> tuple[tuple[str, Any], ...]:
    """Configs with equal keys can share one population (same shapes, schedule names and env)."""
    flat = flatten(config_to_dict(cfg))
    hashable = {k: tuple(v) if isinstance(v, list) else v for k, v in flat.items()}  # list-valued keys
    return tuple(sorted((k, v) for k, v in hashable.items() if k not in PER_AGENT_KEYS))


def _per_agent(cfgs: list[Config], path: str, device: torch.device) -> torch.Tensor:
    """The hyperparameter at key ``path`` of every config, as an [A] float32 tensor."""
    vals = []
    for c in cfgs:
        obj: Any = c
        for part in path.split("."):
            obj = getattr(obj, part)
        vals.append(float(obj))
    return torch.tensor(vals, dtype=torch.float32, device=device)  # [A]


def _own_max_steps(cls: Any) -> int:
    """A user env class's own default of its ``max_steps`` argument, else ``USER_ENV_MAX_STEPS``."""
    try:
        default = inspect.signature(cls).parameters["max_steps"].default
    except (KeyError, TypeError, ValueError):
        return USER_ENV_MAX_STEPS
    ok = isinstance(default, int) and not isinstance(default, bool) and default >= 1
    return default if ok else USER_ENV_MAX_STEPS


def build_env(cfg: Config, num_agents: int, seeds: torch.Tensor, device: torch.device) -> EnvBase:
    """Construct and check (``check_env``) the batched env named by ``env.name``.

    Bad maps/arenas raise ConfigError naming the key; a ``module:Class`` env that cannot be loaded, raises in its
    constructor or lacks a required member of the protocol raises ConfigError naming ``env.name`` (one line).
    """
    e = cfg.env
    if e.name == "gridworld":
        from somtd.envs.gridworld import GridWorld, MapError, load_map

        try:
            grid_map = load_map(e.gridworld.map)
        except MapError as exc:
            raise ConfigError(f"env.gridworld.map: {exc}") from None
        return check_env(GridWorld(grid_map, num_agents, e.num_envs, e.max_steps, seeds, device=device), e.name)
    if e.name == "khepera":
        from somtd.envs.khepera.arena import ArenaError, load_arena
        from somtd.envs.khepera.env import KheperaEnv

        try:
            arena = load_arena(e.khepera.arena, e.khepera.random)
        except ArenaError as exc:
            raise ConfigError(f"env.khepera.arena: {exc}") from None
        env = KheperaEnv(arena, e.khepera.params(), num_agents, e.num_envs, e.max_steps, seeds, device=device)
        return check_env(env, e.name)
    from somtd.envs import registry

    if registry.is_known(e.name):
        options: dict[str, Any] = {}
        if e.name.startswith(registry.GYM_PREFIX):
            options = {"kwargs": dict(e.gym.kwargs)}  # a SyncVectorEnv of E copies per agent
        try:
            env = registry.build(
                e.name,
                num_agents=num_agents,
                num_envs=e.num_envs,
                max_steps=e.max_steps,
                seeds=seeds,
                device=device,
                options=options,
            )
        except Exception as exc:  # gymnasium raises its own errors for bad ids and kwargs: one line each
            msg = " ".join(str(exc).split()) or type(exc).__name__
            raise ConfigError(f"env.name: {msg}") from None
        return env
    if ":" in e.name:
        mod_name, _, cls_name = e.name.partition(":")
        try:
            cls = getattr(importlib.import_module(mod_name), cls_name)
        except (ImportError, AttributeError) as exc:
            raise ConfigError(f"env.name: cannot load {e.name!r}: {exc}") from None
        max_steps = e.max_steps if e.max_steps is not None else _own_max_steps(cls)
        try:
            env = cls(num_agents=num_agents, num_envs=e.num_envs, max_steps=max_steps, seeds=seeds, device=device)
        except Exception as exc:  # a user's constructor: any failure is a bad env.name, reported in one line
            msg = " ".join(str(exc).split()) or type(exc).__name__
            raise ConfigError(f"env.name: {e.name} failed to construct: {type(exc).__name__}: {msg}") from None
        try:
            return check_env(env, e.name)
        except EnvProtocolError as exc:
            raise ConfigError(f"env.name: {exc}") from None
    raise ConfigError(
        f"env.name: unknown env {e.name!r}; expected gridworld, khepera, mountaincar, cartpole, acrobot, gym:<ID> "
        "or module:Class"
    )


PAPER_MAP_SIZE = (10, 10)
"""``agent.som.rows/cols: auto`` on a built-in gridworld map or Khepera arena: the paper's (and 0.1's) 10 x 10."""
SIZING_SEED = 0
"""Seed of the representative states that size an ``auto`` map: the size depends on the env config only, not
on an agent's seed, so every agent of a population (and its solo run) gets the same shape."""
NEURONS_PER_SQRT_SAMPLE = 5.0
"""N ~ 5 sqrt(M) neurons for M sampled states (the SOM Toolbox's ``som_topol_struct`` heuristic)."""


def auto_map_size(points: torch.Tensor, *, discrete: bool, rows: int = AUTO, cols: int = AUTO) -> tuple[int, int]:
    """Rows and columns of a map for the representative states ``points`` [M, D].

    The neuron count is N = M for an env whose representative states are all its states (``discrete``: the
    gridworld's free cells; a SOM cannot resolve more), else N = 5 sqrt(M) (the SOM Toolbox's heuristic). The
    aspect ratio cols / rows is the ratio of the standard deviations along the two largest principal
    components of ``points`` (as ``som_topol_struct``), so a 12 x 20 maze gets a wide map, not a square one.
    A given ``rows`` or ``cols`` (not ``AUTO``) is kept and the other is N divided by it.
    """
    m = int(points.shape[0])
    n = float(m) if discrete else NEURONS_PER_SQRT_SAMPLE * math.sqrt(m)
    n = min(max(n, 4.0), float(MAX_NEURONS))
    if rows != AUTO:
        return rows, max(1, min(MAX_NEURONS // rows, round(n / rows)), 2 if rows == 1 else 1)
    if cols != AUTO:
        return max(1, min(MAX_NEURONS // cols, round(n / cols)), 2 if cols == 1 else 1), cols
    x = points.double() - points.double().mean(dim=0)  # [M, D]
    ratio = 1.0
    if x.shape[1] >= 2 and m >= 2:
        eig = torch.linalg.eigvalsh(x.T @ x / (m - 1)).flip(0).clamp_min(0.0)  # [D] descending
        ratio = math.sqrt(float(eig[0]) / float(eig[1])) if float(eig[1]) > 0 else n
    elif x.shape[1] == 1:
        ratio = n  # one feature: a line of neurons
    ratio = min(max(ratio, 1.0), n / 2.0)
    r = max(1, round(math.sqrt(n / ratio)))
    c = max(2, round(n / r))
    return r, c


def _sizing_points(env: EnvBase, samples: torch.Tensor) -> torch.Tensor:
    """[M, D] points where an ``auto`` map measures the spread of the representative states ``samples``.

    The gridworld's cells in cell units (its observations scale each axis to [0, 1], which would make every
    maze square); any other env's observations as they are.
    """
    if env.kind == "gridworld":
        scale = torch.tensor([max(env.height - 1, 1), max(env.width - 1, 1)], dtype=samples.dtype)  # [2]
        return samples * scale.to(samples.device)  # [M, 2]
    return samples  # [M, D]


def _builtin_setting(cfg: Config) -> bool:
    """Whether the run's env is a built-in gridworld map or Khepera arena (the paper's settings)."""
    if cfg.env.name == "gridworld":
        from somtd.envs.gridworld import BUILTIN_MAPS

        return cfg.env.gridworld.map in BUILTIN_MAPS
    if cfg.env.name == "khepera":
        from somtd.envs.khepera.arena import builtin_arenas

        return cfg.env.khepera.arena in builtin_arenas()
    return False


def resolve_map_size(cfg: Config, device: torch.device | str = "cpu") -> Config:
    """``cfg`` with ``agent.som.rows/cols: auto`` replaced by the sizes ``auto_map_size`` chooses.

    Unchanged when the run builds no SOM or both sizes are set. A built-in gridworld map or Khepera arena gets
    ``PAPER_MAP_SIZE``; anything else (user maps and arenas, classic-control and Gymnasium envs, user envs) is
    sized from ``pretrain.sample`` representative states of a one-agent, one-env copy seeded ``SIZING_SEED``.
    ``somtd-train`` resolves before it writes config.yaml, so resume, somtd-eval and export rebuild the shapes.
    """
    som = cfg.agent.som
    if not uses_som(cfg) or (som.rows != AUTO and som.cols != AUTO):
        return cfg
    if _builtin_setting(cfg):
        rows = som.rows if som.rows != AUTO else PAPER_MAP_SIZE[0]
        cols = som.cols if som.cols != AUTO else PAPER_MAP_SIZE[1]
    else:
        one = dataclasses.replace(cfg, agents=1, env=dataclasses.replace(cfg.env, num_envs=1))
        seeds = torch.tensor([SIZING_SEED], dtype=torch.int64, device=torch.device(device))  # [1]
        env = build_env(one, 1, seeds, torch.device(device))
        try:
            if cfg.pretrain.arenas:
                samples = _samples_from_arenas(env, one)[0]  # [M, D]
            else:
                samples = env.representative_states(cfg.pretrain.sample)[0]  # [M, D]
        finally:
            close = getattr(env, "close", None)
            if callable(close):
                close()
        discrete = env.num_states is not None and env.kind == "gridworld"
        rows, cols = auto_map_size(_sizing_points(env, samples), discrete=discrete, rows=som.rows, cols=som.cols)
    sized = dataclasses.replace(som, rows=rows, cols=cols)
    return dataclasses.replace(cfg, agent=dataclasses.replace(cfg.agent, som=sized))


def pretrain_som(cfgs: list[Config], env: EnvBase, seeds: torch.Tensor, samples: torch.Tensor) -> torch.Tensor:
    """Phase 1 (section 4): pre-classify a map per agent on ``samples`` [A, M, D].

    ``samples`` are the env's representative states. Returns the prototypes [A, N, D].
    """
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


def _samples_from_arenas(env: EnvBase, cfg: Config) -> torch.Tensor:
    """[A, M, D] pre-classification sample drawn in ``pretrain.arenas`` (Khepera only)."""
    if env.kind != "khepera":
        raise ConfigError(f"pretrain.arenas: only the khepera env has arenas, not {cfg.env.name!r}")
    from somtd.envs.khepera.arena import ArenaError

    try:
        return env.representative_states(cfg.pretrain.sample, arenas=list(cfg.pretrain.arenas))  # [A, M, D]
    except ArenaError as exc:
        raise ConfigError(f"pretrain.arenas: {exc}") from None


def _build_value(
    cfgs: list[Config], env: EnvBase, seeds: torch.Tensor, per_agent: Any, *, action_values: bool
) -> tuple[Any, torch.Tensor | None]:
    """The value function named by ``agent.value`` (``VALUES``) and the pre-classification sample.

    The sample is [A, M, D], None unless the value is built from pre-classified prototypes.
    """
    c0 = cfgs[0]
    entry = VALUES[c0.agent.value]
    if entry.discrete_states and (env.num_states is None or not env.supports("state_index")):
        raise ConfigError(f"agent.value: env {c0.env.name!r} has no discrete states for a look-up table")
    samples = w = None
    if entry.prototypes:
        if c0.pretrain.arenas:  # pre-classify on other arenas' situations (Khepera)
            samples = _samples_from_arenas(env, c0)  # [A, M, D]
        else:
            samples = env.representative_states(c0.pretrain.sample)  # [A, M, D]
        w = pretrain_som(cfgs, env, seeds, samples)  # [A, N, D]
    ctx = ValueContext(
        agent=c0.agent,
        online=c0.online,
        per_agent=per_agent,
        num_actions=env.num_actions,
        num_states=env.num_states,
        state_index=env.state_index,
        prototypes=w,
        action_values=action_values,
        obs_dim=env.obs_dim,
    )
    return entry.build(ctx), samples


@dataclass
class Population:
    """A agents trained together: the env they share, their value function and learner."""

    cfgs: list[Config]
    seeds: torch.Tensor  # [A] int64
    env: EnvBase
    value: Any  # ValueFunction | ActionValueFunction | None (random policy)
    learner: Any  # LearnerBase
    episodes: torch.Tensor  # [A] long: episode budget per agent (0: no episode limit)
    samples: torch.Tensor | None = None  # [A, M, D] the pre-classification sample (SOM value maps)
    steps: torch.Tensor | None = None  # [A] long: env-step budget per agent, its E envs together (0: off)

    @property
    def num_agents(self) -> int:
        """A, the agents of the population."""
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
    if uses_som(cfgs[0]) and AUTO in (cfgs[0].agent.som.rows, cfgs[0].agent.som.cols):
        sized = resolve_map_size(cfgs[0], device).agent.som  # one size for all: it depends on the env config only
        shape = {"rows": sized.rows, "cols": sized.cols}
        cfgs = [
            dataclasses.replace(c, agent=dataclasses.replace(c.agent, som=dataclasses.replace(c.agent.som, **shape)))
            for c in cfgs
        ]
    c0 = cfgs[0]
    a = len(cfgs)
    seeds = torch.tensor([c.seed for c in cfgs], dtype=torch.int64, device=device)  # [A]
    env = build_env(c0, a, seeds, device)

    def per_agent(path: str) -> torch.Tensor:
        return _per_agent(cfgs, path, device)  # [A]

    learner_entry = LEARNERS[c0.agent.learner]
    if learner_entry.needs_model and not env.supports("model"):
        raise ConfigError(f"agent.learner: {c0.agent.learner} needs an env model; {env.describe()} has no model(state)")
    value: Any = None
    samples = None
    if learner_entry.needs_value:
        value, samples = _build_value(cfgs, env, seeds, per_agent, action_values=learner_entry.action_values)

    def build_learner(v: Any) -> Any:
        built = learner_entry.build(LearnerContext(agent=c0.agent, per_agent=per_agent, seeds=seeds, env=env, value=v))
        built.eval_ties = c0.logging.eval_ties  # how its greedy acts break ties
        return built

    if c0.consolidation.enabled:
        value, learner = with_consolidation(c0.consolidation, seeds, value, build_learner)
    else:
        learner = build_learner(value)
    if c0.agent.planning.sweeps > 0:  # phase 1b: value sweeps at the prototypes, before the first env step
        plan = c0.agent.planning

        def report(done: int, change: float) -> None:  # a silent hour is worse than a line every 10 s
            line = f"value sweeps: {done} of at most {plan.sweeps}, max |dv| {change:.3g} (tol {plan.sweep_tol:g})"
            print(line, file=sys.stderr, flush=True)

        sweep_values(learner, env, plan.sweeps, plan.sweep_tol, progress=report)
    episodes = torch.tensor([c.episodes for c in cfgs], dtype=torch.int64)  # [A]
    steps = torch.tensor([c.steps for c in cfgs], dtype=torch.int64)  # [A]
    return Population(
        cfgs=cfgs, seeds=seeds, env=env, value=value, learner=learner, episodes=episodes, samples=samples, steps=steps
    )


def solo_configs(cfg: Config) -> list[Config]:
    """The A configs of ``somtd-train``: agent k is the same config with seed + k."""
    return [dataclasses.replace(cfg, seed=cfg.seed + k, agents=1) for k in range(cfg.agents)]


__all__ = [
    "PER_AGENT_KEYS",
    "Population",
    "auto_map_size",
    "build_population",
    "group_key",
    "resolve_map_size",
    "solo_configs",
]
