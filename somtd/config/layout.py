"""Which sections a run reads, the filtered dict/YAML view of a config, and reading any config dict.

``config_to_dict``/``dump_config`` emit only what the run reads (rules in ``somtd.config``'s docstring);
``config_from_dict`` resets the sections a run does not read to their defaults, so the view round-trips:
``config_from_dict(config_to_dict(cfg)) == cfg``. ``normalise_config_dict`` turns any config dict (0.1 or 0.2
layout, filtered or full) into the 0.2 filtered dict.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import yaml

from somtd.config.loading import apply_override, build_config, read_yaml, rename_aliases, resolve_config_path
from somtd.config.schema import (
    AUTO,
    CLASSIC_ENV_NAMES,
    BraitenbergConfig,
    Config,
    ConsolidationConfig,
    GridworldConfig,
    GymConfig,
    KheperaConfig,
    OnlineConfig,
    PlanningConfig,
    PretrainConfig,
    SarsaConfig,
    SomConfig,
    TableConfig,
    TilesConfig,
)

_KHEPERA_FIRST = ("arena", "forward_reward", "collision_ends_episode")


def uses_value(cfg: Config) -> bool:
    """Whether the learner builds a value function at all (``random`` does not)."""
    from somtd.learners.registry import LEARNERS

    entry = LEARNERS.get(cfg.agent.learner)
    return entry is None or entry.needs_value


def uses_som(cfg: Config) -> bool:
    """Whether the run builds a SOM (and so reads ``agent.som``, ``pretrain`` and ``online``)."""
    return cfg.agent.value == "som" and uses_value(cfg)


def env_kind(name: str) -> str:
    """``gridworld``, ``khepera``, ``classic`` (mountaincar, cartpole, acrobot), ``gym`` (``gym:<ID>``) or ``user``."""
    if name in ("gridworld", "khepera"):
        return name
    if name in CLASSIC_ENV_NAMES:
        return "classic"
    return "gym" if name.startswith("gym:") else "user"


def sections_read(cfg: Config) -> set[str]:
    """The optional sections the run reads, as key paths (``env.gridworld``, ``agent.som``, ``pretrain``, ...)."""
    out = set()
    kind = env_kind(cfg.env.name)
    if kind in ("gridworld", "khepera", "gym"):
        out.add(f"env.{kind}")
    if uses_value(cfg) and cfg.agent.value in ("som", "table", "tiles"):
        out.add(f"agent.{cfg.agent.value}")
    if uses_som(cfg):
        out |= {"pretrain", "online"}
    if cfg.agent.planning.steps > 0 or cfg.agent.planning.sweeps > 0:
        out.add("agent.planning")
    if cfg.agent.learner == "sarsa":
        out.add("agent.sarsa")
    if cfg.agent.learner == "braitenberg":
        out.add("agent.braitenberg")
    if cfg.consolidation.enabled:
        out.add("consolidation")
    return out


def canonical(cfg: Config) -> Config:
    """``cfg`` with every section it does not read reset to its defaults."""
    read = sections_read(cfg)
    e, a = cfg.env, cfg.agent

    def keep(path: str, value: Any, default: Any) -> Any:
        return value if path in read else default

    env = dataclasses.replace(
        e,
        gridworld=keep("env.gridworld", e.gridworld, GridworldConfig()),
        khepera=keep("env.khepera", e.khepera, KheperaConfig()),
        gym=keep("env.gym", e.gym, GymConfig()),
    )
    agent = dataclasses.replace(
        a,
        som=keep("agent.som", a.som, SomConfig()),
        table=keep("agent.table", a.table, TableConfig()),
        tiles=keep("agent.tiles", a.tiles, TilesConfig()),
        planning=keep("agent.planning", a.planning, PlanningConfig()),
        sarsa=keep("agent.sarsa", a.sarsa, SarsaConfig()),
        braitenberg=keep("agent.braitenberg", a.braitenberg, BraitenbergConfig()),
    )
    return dataclasses.replace(
        cfg,
        env=env,
        agent=agent,
        pretrain=keep("pretrain", cfg.pretrain, PretrainConfig()),
        online=keep("online", cfg.online, OnlineConfig()),
        consolidation=keep("consolidation", cfg.consolidation, ConsolidationConfig()),
    )


def _plain(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [_plain(v) for v in obj]
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    return obj


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """The plain nested dict of a config in the 0.2 layout, holding only the sections the run reads.

    What config.yaml, ``--print-config``, checkpoints and TensorBoard's HPARAMS are made of. Any other
    dataclass (a section) gives its full plain dict.
    """
    if not isinstance(cfg, Config):
        return _plain(cfg)
    read = sections_read(cfg)
    out = _plain(cfg)
    for path in ("env.gridworld", "env.khepera", "env.gym", "agent.som", "agent.table", "agent.tiles"):
        sec, name = path.split(".")
        if path not in read:
            del out[sec][name]
    if "agent.planning" not in read:
        del out["agent"]["planning"]
    if "agent.sarsa" not in read:
        del out["agent"]["sarsa"]
    if "agent.braitenberg" not in read:
        del out["agent"]["braitenberg"]
    for sec in ("pretrain", "online", "consolidation"):
        if sec not in read:
            del out[sec]
    som = out["agent"].get("som")
    if som is not None:  # the int sentinel reads back as the word
        for name in ("rows", "cols"):
            if som[name] == AUTO:
                som[name] = "auto"
    if "khepera" in out["env"]:
        k = out["env"]["khepera"]
        out["env"]["khepera"] = {n: k[n] for n in _KHEPERA_FIRST} | {
            n: v for n, v in k.items() if n not in _KHEPERA_FIRST
        }
    return out


def config_from_dict(data: dict[str, Any] | None) -> Config:
    """Build and validate a ``Config`` from a nested dict (parsed YAML, either layout); ``data`` is not modified.

    0.1 keys are accepted with a one-line deprecation warning each; the sections the run does not read are
    reset to their defaults (``canonical``).
    """
    return canonical(build_config(data))


def normalise_config_dict(d: dict[str, Any]) -> dict[str, Any]:
    """Any config dict -> the 0.2 filtered dict of the config it describes: ``config_to_dict(cfg)``.

    ``d`` may be a 0.1 run directory's config.yaml or ``checkpoint["config"]`` (old layout, every section),
    a 0.2 dict (filtered or full), or a mix; missing keys take their defaults. A full 0.1 dump is read with
    0.1's meaning (``env.forward_reward`` wins over ``env.khepera.forward_reward``). No deprecation warning
    is printed; ``d`` is not modified. The result is idempotent (``normalise(normalise(d)) ==
    normalise(d)``), and two dicts normalise to equal dicts exactly when they describe equal configs.

    Raises:
        ConfigError: ``d`` is not a valid config (one line naming the key).
    """
    return config_to_dict(canonical(build_config(d, warn=False)))


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """{"agent": {"gamma": 1}} -> {"agent.gamma": 1}."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def dump_config(cfg: Config) -> str:
    """The config as YAML text (config.yaml, ``--print-config``): the 0.2 layout, only the sections read."""
    return yaml.safe_dump(config_to_dict(cfg), sort_keys=False)


def load_config(
    path: str | Path | None,
    overrides: list[str] | tuple[str, ...] = (),
    *,
    max_memory: int | None = None,
) -> Config:
    """Read a YAML file (or start from the defaults), apply ``--set`` overrides, validate.

    The up-front memory estimate is checked against ``max_memory`` bytes (``default_memory_limit()`` when
    None; 0 skips the check): a config that needs more raises ``ConfigError`` before anything is built.
    """
    from somtd.config.memory import check_memory, default_memory_limit

    where = str(path) if path is not None else "config"
    data = read_yaml(resolve_config_path(path)) if path is not None else {}
    rename_aliases(data, where)
    for assignment in overrides:
        apply_override(data, assignment)
    cfg = config_from_dict(data)
    limit = default_memory_limit() if max_memory is None else max_memory
    if limit > 0:
        check_memory(cfg, limit)
    return cfg


def config_warnings(cfg: Config) -> list[str]:
    """Settings that make a swept key do nothing, one line each.

    somtd-sweep prints them when it sweeps that key; nothing is changed.
    """
    out = []
    if uses_som(cfg) and cfg.agent.som.readout == "soft" and not cfg.online.refine:
        out.append(
            "online.sigma has no effect: the soft readout weights its update by input-space distance, and "
            "online.refine is false (sweeping it changes nothing)"
        )
    return out
