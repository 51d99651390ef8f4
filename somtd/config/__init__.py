"""Run configuration (the 0.2 layout): frozen dataclasses, strict loading, a filtered view, a memory check.

Layout. ``seed``, ``episodes``, ``agents``; ``env``: ``name``, ``num_envs``, ``max_steps`` (unset: the env
kind's own cap, gridworld 1000, khepera 50, a ``module:Class`` env its own default or 1000) and one section per
env kind: ``env.gridworld.map``; ``env.khepera.arena``, ``env.khepera.forward_reward``,
``env.khepera.collision_ends_episode`` and the physics (every field of ``KheperaParams``); ``env.gym.kwargs``
for ``gym:<ID>`` names (reserved). ``agent``: ``learner``, ``value``, ``gamma``, ``epsilon``, ``epsilon_final``,
``epsilon_decay_steps``, ``value_init``, ``model_reward``, ``bootstrap_truncated`` flat; ``agent.som.*`` (rows,
cols, neighbourhood, init, readout, soft_width), ``agent.table.alpha``, ``agent.tiles.*`` (reserved),
``agent.planning.*`` (steps, batch, buffer, lower_only, sweeps, sweep_tol). Then ``pretrain``, ``online``, ``logging``,
``consolidation``.

What a run reads (and so what ``config_to_dict``/``dump_config`` emit: config.yaml, ``--print-config``,
checkpoints, HPARAMS): the top-level keys, ``env``'s and ``agent``'s flat keys and ``logging`` always;
``env.gridworld`` / ``env.khepera`` / ``env.gym`` only for that ``env.name`` (a ``module:Class`` env reads
none); ``agent.som`` / ``agent.table`` / ``agent.tiles`` only for that ``agent.value`` and a learner that has
a value function (not ``random``); ``pretrain`` and ``online`` only when a SOM is built; ``agent.planning``
only when ``agent.planning.steps`` or ``agent.planning.sweeps`` > 0; ``consolidation`` only when
``consolidation.enabled``. Setting keys of a section the run does not read is allowed (a base config can be
overridden with ``--set agent.value=table``); building the config resets such sections to their defaults, so
``config_from_dict(config_to_dict(cfg)) == cfg``.

Loading is strict: unknown keys, wrong types, non-finite floats and out-of-range values raise ``ConfigError``
naming the key path (``agent.som.rows: expected int, got 'ten'``); duplicate YAML keys are an error naming the
key and line; numbers take every notation of Python's ``float()`` (``1e-3``, ``.5``); int keys also take
integral floats (``1e3``). ``--set key.path=value`` overrides are applied to the raw YAML before validation.
The 0.1 keys (``ALIASES``: ``env.map``, ``agent.readout``, ``agent.planning_steps``, ...) still load, in
files and in ``--set``, with a one-line deprecation warning per key; an old key and its new key set to
different values is an error naming both. ``normalise_config_dict`` reads any 0.1 or 0.2 dict.
``Config.validate`` has hard ceilings (``agents`` <= 65536, ...), and ``load_config`` checks the memory
estimate (``estimate_memory_bytes``) against ``default_memory_limit()`` before anything is built.
"""

from __future__ import annotations

from somtd.config.layout import (
    canonical,
    config_from_dict,
    config_to_dict,
    config_warnings,
    dump_config,
    env_kind,
    flatten,
    load_config,
    normalise_config_dict,
    sections_read,
    uses_som,
    uses_value,
)
from somtd.config.loading import (
    ALIASES,
    NONFINITE_OK,
    StrictLoader,
    apply_override,
    builtin_configs,
    describe_config,
    parse_yaml,
    read_yaml,
    rename_aliases,
    resolve_config_path,
)
from somtd.config.memory import (
    DEFAULT_MEMORY_FRACTION,
    check_memory,
    default_memory_limit,
    estimate_memory_bytes,
    machine_memory_bytes,
    memory_terms,
    parse_memory_limit,
)
from somtd.config.schema import (
    BUILTIN_MAX_STEPS,
    MAX_AGENT_ENVS,
    MAX_AGENTS,
    MAX_NUM_ENVS,
    AgentConfig,
    Config,
    ConfigError,
    ConsolidationConfig,
    EnvConfig,
    GridworldConfig,
    GymConfig,
    KheperaConfig,
    LoggingConfig,
    OnlineConfig,
    PlanningConfig,
    PretrainConfig,
    SomConfig,
    TableConfig,
    TilesConfig,
)

__all__ = [
    "ALIASES",
    "BUILTIN_MAX_STEPS",
    "DEFAULT_MEMORY_FRACTION",
    "MAX_AGENTS",
    "MAX_AGENT_ENVS",
    "MAX_NUM_ENVS",
    "NONFINITE_OK",
    "AgentConfig",
    "Config",
    "ConfigError",
    "ConsolidationConfig",
    "EnvConfig",
    "GridworldConfig",
    "GymConfig",
    "KheperaConfig",
    "LoggingConfig",
    "OnlineConfig",
    "PlanningConfig",
    "PretrainConfig",
    "SomConfig",
    "StrictLoader",
    "TableConfig",
    "TilesConfig",
    "apply_override",
    "builtin_configs",
    "canonical",
    "check_memory",
    "config_from_dict",
    "config_to_dict",
    "config_warnings",
    "default_memory_limit",
    "describe_config",
    "dump_config",
    "env_kind",
    "estimate_memory_bytes",
    "flatten",
    "load_config",
    "machine_memory_bytes",
    "memory_terms",
    "normalise_config_dict",
    "parse_memory_limit",
    "parse_yaml",
    "read_yaml",
    "rename_aliases",
    "resolve_config_path",
    "sections_read",
    "uses_som",
    "uses_value",
]
