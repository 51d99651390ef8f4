"""Run configuration: one frozen dataclass per YAML section, every field documented, strictly validated.

Loading is strict: unknown keys, wrong types and out-of-range values raise ``ConfigError`` naming the key path
(``agent.som.rows: expected int, got 'ten'``). ``--set key.path=value`` overrides are applied to the raw YAML
before validation, with values parsed as YAML scalars (``0.1``, ``true``, ``[1, 2]``).
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from somtd.envs.khepera.params import KheperaParams


class ConfigError(ValueError):
    """Bad configuration; the message names the key path."""


def _check(cond: bool, path: str, msg: str) -> None:
    if not cond:
        raise ConfigError(f"{path}: {msg}")


@dataclass(frozen=True)
class EnvConfig:
    """Which environment, how many copies per agent, and its episode cap."""

    name: str = "gridworld"
    """``gridworld``, ``khepera``, or ``module:Class`` for your own env (see docs/envs.md)."""
    map: str = "paper17"
    """Gridworld map: a built-in name (``paper17``, ``open17``, ``rooms17``, ``tiny5``) or a path to an ASCII map."""
    arena: str = "office"
    """Khepera arena: a built-in name (``empty``, ``office``, ``cluttered``) or a path to an arena YAML file."""
    num_envs: int = 1
    """E: parallel environments per agent."""
    max_steps: int = 1000
    """Episode cap in steps; an episode that reaches it is truncated."""
    forward_reward: float = 0.0
    """Khepera: reward per metre driven forward (0 = the paper's reward, collisions only)."""
    collision_ends_episode: bool = False
    """Khepera: end the episode at the first collision (the paper does not)."""
    khepera: KheperaParams = field(default_factory=KheperaParams)
    """Khepera physics, sensors and reward details (``somtd.envs.khepera.KheperaParams``, every field
    documented there). ``forward_reward`` and ``collision_ends_episode`` above override the fields of the same
    name."""

    def validate(self, path: str) -> None:
        """Check the section; errors raise ``ConfigError`` naming the key under ``path``."""
        _check(self.num_envs >= 1, f"{path}.num_envs", f"must be >= 1, got {self.num_envs}")
        _check(self.max_steps >= 1, f"{path}.max_steps", f"must be >= 1, got {self.max_steps}")
        _check(bool(self.name), f"{path}.name", "must not be empty")


@dataclass(frozen=True)
class SomConfig:
    """Shape and kind of the Kohonen map."""

    rows: int = 10
    """Neuron rows."""
    cols: int = 10
    """Neuron columns (N = rows * cols)."""
    neighbourhood: str = "gaussian"
    """Neighbourhood function: ``gaussian`` (eq. 2), ``bubble`` or ``mexican_hat``."""
    init: str = "uniform"
    """Initial prototypes: ``uniform`` in the sample's bounding box, or ``sample`` (drawn from the sample)."""

    def validate(self, path: str) -> None:
        """Check the section; errors raise ``ConfigError`` naming the key under ``path``."""
        from somtd.som import NEIGHBOURHOODS

        _check(self.rows >= 1, f"{path}.rows", f"must be >= 1, got {self.rows}")
        _check(self.cols >= 1, f"{path}.cols", f"must be >= 1, got {self.cols}")
        _check(self.rows * self.cols >= 2, f"{path}", "a map needs at least 2 neurons")
        _check(
            self.neighbourhood in NEIGHBOURHOODS,
            f"{path}.neighbourhood",
            f"unknown {self.neighbourhood!r}; expected one of {', '.join(NEIGHBOURHOODS)}",
        )
        _check(self.init in ("uniform", "sample"), f"{path}.init", f"expected uniform or sample, got {self.init!r}")


@dataclass(frozen=True)
class AgentConfig:
    """The learner and its value function."""

    learner: str = "td0_model"
    """``td0_model`` (the paper: TD(0) value iteration with a model), ``qlearning`` (model-free Q-learning on a
    Q-SOM, ``somtd.learners.qlearning``; needs ``value: som``) or ``random`` (baseline policy)."""
    value: str = "som"
    """``som`` (the paper's SOM value map) or ``table`` (a look-up table over the env's discrete states)."""
    gamma: float = 1.0
    """Discount factor."""
    epsilon: float = 0.0
    """Probability of a uniformly random valid action."""
    value_init: float = 0.0
    """Initial value of every neuron / table entry (0 with costs of -1 is optimistic: systematic exploration)."""
    readout: str = "soft"
    """SOM readout: ``winner`` (the paper) or ``soft`` (normalised Gaussian over prototype distances)."""
    soft_width: float = 0.6
    """Width of the soft readout, in units of the mean spacing of grid-adjacent prototypes."""
    table_alpha: float = 1.0
    """Step size of the look-up table (1 reproduces the paper's eq. 5)."""
    model_reward: bool = True
    """Whether the look-ahead adds the model's predicted reward r(s, a) (eq. 6) or sees only V(next state)."""
    bootstrap_truncated: bool = True
    """Bootstrap from V(s') when an episode is truncated; false makes the time limit the end of the return."""
    planning_steps: int = 0
    """td0_model: planning backups per real step (Dyna over remembered look-aheads, ``somtd.learners.planning``);
    0 turns planning off (the paper)."""
    planning_batch: int = 16
    """States backed up together in each planning backup."""
    planning_buffer: int = 2048
    """Remembered look-aheads per agent (a ring buffer of the most recent visited states)."""
    planning_lower_only: bool = True
    """Planning backups only lower V (sound with an optimistic value_init; see ``somtd.learners.planning``)."""
    som: SomConfig = field(default_factory=SomConfig)
    """The map."""

    def validate(self, path: str) -> None:
        """Check the section; errors raise ``ConfigError`` naming the key under ``path``."""
        from somtd.learners.registry import LEARNERS
        from somtd.values.registry import VALUES

        _check(
            self.learner in LEARNERS,
            f"{path}.learner",
            f"unknown {self.learner!r}; expected one of {', '.join(LEARNERS)}",
        )
        _check(
            self.learner != "qlearning" or self.value == "som",
            f"{path}.value",
            f"qlearning needs value: som (a Q-SOM), got {self.value!r}",
        )
        _check(self.planning_steps >= 0, f"{path}.planning_steps", f"must be >= 0, got {self.planning_steps}")
        _check(
            self.planning_steps == 0 or self.learner == "td0_model",
            f"{path}.planning_steps",
            f"planning needs learner: td0_model, got {self.learner!r}",
        )
        _check(self.planning_batch >= 1, f"{path}.planning_batch", f"must be >= 1, got {self.planning_batch}")
        _check(self.planning_buffer >= 1, f"{path}.planning_buffer", f"must be >= 1, got {self.planning_buffer}")
        _check(self.value in VALUES, f"{path}.value", f"unknown {self.value!r}; expected one of {', '.join(VALUES)}")
        _check(0.0 <= self.gamma <= 1.0, f"{path}.gamma", f"must be in [0, 1], got {self.gamma}")
        _check(0.0 <= self.epsilon <= 1.0, f"{path}.epsilon", f"must be in [0, 1], got {self.epsilon}")
        _check(self.readout in ("winner", "soft"), f"{path}.readout", f"expected winner or soft, got {self.readout!r}")
        _check(self.soft_width > 0, f"{path}.soft_width", f"must be > 0, got {self.soft_width}")
        _check(0.0 < self.table_alpha <= 1.0, f"{path}.table_alpha", f"must be in (0, 1], got {self.table_alpha}")


@dataclass(frozen=True)
class PretrainConfig:
    """Phase 1: offline pre-classification of the map on a representative sample of states (section 4)."""

    sample: int = 1000
    """Representative states to draw (the gridworld ignores it and uses every free cell)."""
    arenas: tuple[str, ...] = ()
    """Khepera: arenas (built-in names or files) whose random poses give the sample; empty = the training
    arena."""
    epochs: int = 100
    """Passes over the sample."""
    mode: str = "online"
    """``online`` (the paper's sequential rule, eq. 3) or ``batch`` (Kohonen's batch map, faster)."""
    schedule: str = "linear"
    """Decay of sigma and eta: ``linear``, ``exponential`` or ``inverse``."""
    per: str = "epoch"
    """Decay step: ``epoch`` or ``sample``."""
    sigma_start: float = 3.0
    """Neighbourhood radius at the start, in grid units."""
    sigma_end: float = 0.5
    """Neighbourhood radius at the end."""
    eta_start: float = 0.5
    """Step size at the start (online mode)."""
    eta_end: float = 0.01
    """Step size at the end (online mode)."""

    def validate(self, path: str) -> None:
        """Check the section; errors raise ``ConfigError`` naming the key under ``path``."""
        from somtd.som import SCHEDULES

        _check(self.sample >= 1, f"{path}.sample", f"must be >= 1, got {self.sample}")
        _check(self.epochs >= 0, f"{path}.epochs", f"must be >= 0, got {self.epochs}")
        _check(self.mode in ("online", "batch"), f"{path}.mode", f"expected online or batch, got {self.mode!r}")
        _check(
            self.schedule in SCHEDULES,
            f"{path}.schedule",
            f"unknown {self.schedule!r}; expected one of {', '.join(SCHEDULES)}",
        )
        _check(self.per in ("epoch", "sample"), f"{path}.per", f"expected epoch or sample, got {self.per!r}")
        for name in ("sigma_start", "sigma_end", "eta_start", "eta_end"):
            _check(getattr(self, name) > 0, f"{path}.{name}", f"must be > 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class OnlineConfig:
    """Phase 2: the map's learning during TD(0) (eq. 7 for values, eq. 3 refinement of prototypes)."""

    sigma: float = 0.1
    """Neighbourhood radius of the online updates (the paper's Khepera value: 0.1)."""
    eta: float = 0.3
    """Step size of the prototype refinement at visited states (the paper: 0.3)."""
    eta2: float = 0.5
    """Step size of the output weights (eq. 7)."""
    refine: bool = True
    """Refine the prototypes at visited states (eq. 3); false keeps the pre-classified map fixed."""

    def validate(self, path: str) -> None:
        """Check the section; errors raise ``ConfigError`` naming the key under ``path``."""
        _check(self.sigma > 0, f"{path}.sigma", f"must be > 0, got {self.sigma}")
        _check(0 <= self.eta <= 1, f"{path}.eta", f"must be in [0, 1], got {self.eta}")
        _check(0 < self.eta2 <= 1, f"{path}.eta2", f"must be in (0, 1], got {self.eta2}")


@dataclass(frozen=True)
class ConsolidationConfig:
    """Dynamic neurons and offline consolidation of the SOM value map (paper section 6, the "REM phase").

    See ``somtd.values.consolidation``. Needs ``agent.value: som`` and ``agent.learner: td0_model``.
    """

    enabled: bool = False
    """Keep critical patterns in dynamic neurons and consolidate the map every ``every`` episodes."""
    threshold: float = 0.3
    """A visited state farther than this from its winner (in mean prototype spacings) is a critical pattern."""
    buffer: int = 64
    """Dynamic neurons per agent (the bound of the buffer)."""
    every: int = 10
    """Episodes between offline passes (per agent)."""
    epochs: int = 10
    """Passes of the offline SOM retraining over prototypes + stored patterns."""
    sigma_start: float = 1.0
    """Neighbourhood radius at the start of the offline pass."""
    sigma_end: float = 0.3
    """Neighbourhood radius at the end of the offline pass."""
    eta_start: float = 0.1
    """Step size at the start of the offline pass."""
    eta_end: float = 0.01
    """Step size at the end of the offline pass."""
    ridge: float = 0.01
    """Weight of the old value at a neuron's new position when the values are carried over."""

    def validate(self, path: str) -> None:
        """Check the section; errors raise ``ConfigError`` naming the key under ``path``."""
        _check(self.threshold > 0, f"{path}.threshold", f"must be > 0, got {self.threshold}")
        for name in ("buffer", "every"):
            _check(getattr(self, name) >= 1, f"{path}.{name}", f"must be >= 1, got {getattr(self, name)}")
        _check(self.epochs >= 0, f"{path}.epochs", f"must be >= 0, got {self.epochs}")
        for name in ("sigma_start", "sigma_end", "eta_start", "eta_end", "ridge"):
            _check(getattr(self, name) > 0, f"{path}.{name}", f"must be > 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class LoggingConfig:
    """What the run writes besides episodes.csv and summary.json."""

    tensorboard: bool = True
    """Write TensorBoard event files (one run per agent)."""
    checkpoint_every: int = 50
    """Write checkpoint.pt every this many episodes (per agent, counted by the slowest agent); 0 = only at the end."""
    image_every: int = 0
    """Log pictures to TensorBoard every this many episodes; 0 turns them off."""
    eval_every: int = 0
    """Run a greedy evaluation episode every this many episodes; 0 turns it off."""

    def validate(self, path: str) -> None:
        """Check the section; errors raise ``ConfigError`` naming the key under ``path``."""
        for name in ("checkpoint_every", "image_every", "eval_every"):
            _check(getattr(self, name) >= 0, f"{path}.{name}", f"must be >= 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class Config:
    """A whole run."""

    seed: int = 0
    """Seed of agent 0; agent k uses seed + k."""
    episodes: int = 100
    """Training episodes per agent."""
    agents: int = 1
    """A: independent learners trained together as one batch, each with its own seed."""
    env: EnvConfig = field(default_factory=EnvConfig)
    """The environment."""
    agent: AgentConfig = field(default_factory=AgentConfig)
    """The learner and value function."""
    pretrain: PretrainConfig = field(default_factory=PretrainConfig)
    """Phase 1: pre-classification."""
    online: OnlineConfig = field(default_factory=OnlineConfig)
    """Phase 2: online learning."""
    logging: LoggingConfig = field(default_factory=LoggingConfig)
    """Outputs."""
    consolidation: ConsolidationConfig = field(default_factory=ConsolidationConfig)
    """Dynamic neurons and offline consolidation (off by default)."""

    def validate(self, path: str = "") -> None:
        """Check the section; errors raise ``ConfigError`` naming the key under ``path``."""
        if self.consolidation.enabled:
            _check(self.agent.value == "som", "consolidation.enabled", "needs agent.value: som")
            _check(self.agent.learner == "td0_model", "consolidation.enabled", "needs agent.learner: td0_model")
        _check(self.seed >= 0, "seed", f"must be >= 0, got {self.seed}")
        _check(self.episodes >= 1, "episodes", f"must be >= 1, got {self.episodes}")
        _check(self.agents >= 1, "agents", f"must be >= 1, got {self.agents}")


def config_warnings(cfg: Config) -> list[str]:
    """Settings that make a swept key do nothing, one line each.

    somtd-sweep prints them when it sweeps that key; nothing is changed.
    """
    out = []
    a = cfg.agent
    if a.learner != "random" and a.value == "som" and a.readout == "soft" and not cfg.online.refine:
        out.append(
            "online.sigma has no effect: the soft readout weights its update by input-space distance, and "
            "online.refine is false (sweeping it changes nothing)"
        )
    return out


# -- generic strict loading -----------------------------------------------------------------------------------


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp: Any, path: str) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{path}: expected a mapping (section), got {type(value).__name__}")
        return _build(tp, value, path)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _coerce(value, inner[0], path)
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{path}: expected a list, got {type(value).__name__}")
        (inner,) = {a for a in typing.get_args(tp) if a is not Ellipsis}
        return tuple(_coerce(v, inner, f"{path}[{i}]") for i, v in enumerate(value))
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected int, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{path}: expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {value!r}")
        return value
    raise ConfigError(f"{path}: unsupported type {_type_name(tp)}")  # pragma: no cover


def _build(cls: type, data: dict[str, Any], path: str) -> Any:
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in data.items():
        sub = f"{path}.{key}" if path else str(key)
        if key not in names:
            raise ConfigError(f"{sub}: unknown key (expected one of {', '.join(sorted(names))})")
        kwargs[key] = _coerce(value, hints[key], sub)
    try:
        obj = cls(**kwargs)
    except (TypeError, ValueError) as exc:  # a section's own __post_init__ checks (e.g. KheperaParams)
        raise ConfigError(f"{path or '<root>'}: {exc}") from None
    if hasattr(obj, "validate"):
        obj.validate(path)
    return obj


def config_from_dict(data: dict[str, Any]) -> Config:
    """Build and validate a ``Config`` from a nested dict (parsed YAML)."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"<root>: expected a mapping of sections, got {type(data).__name__}")
    return _build(Config, data, "")


def apply_override(data: dict[str, Any], assignment: str) -> None:
    """Apply one ``key.path=value`` override to the raw dict in place (value parsed as YAML)."""
    if "=" not in assignment:
        raise ConfigError(f"--set {assignment}: expected KEY=VALUE, e.g. agent.epsilon=0.05")
    key, raw = assignment.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ConfigError(f"--set {assignment}: bad key {key!r}")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as exc:
        raise ConfigError(f"--set {key}: cannot parse value {raw!r}: {exc.__class__.__name__}") from None
    parts = key.split(".")
    node = data
    cls: Any = Config
    for i, part in enumerate(parts):
        names = {f.name: f for f in dataclasses.fields(cls)}
        sub = ".".join(parts[: i + 1])
        if part not in names:
            raise ConfigError(f"{sub}: unknown key (expected one of {', '.join(sorted(names))})")
        tp = typing.get_type_hints(cls)[part]
        if i == len(parts) - 1:
            node[part] = value
        else:
            if not dataclasses.is_dataclass(tp):
                raise ConfigError(f"{sub}: is not a section")
            nxt = node.get(part)
            if nxt is None:
                nxt = node[part] = {}
            if not isinstance(nxt, dict):
                raise ConfigError(f"{sub}: expected a mapping (section)")
            node, cls = nxt, tp


def builtin_configs() -> dict[str, Path]:
    """The configs shipped inside the package (the repository's top-level ``configs/``), by file name."""
    from importlib.resources import files

    root = Path(str(files("somtd") / "configs"))
    return {p.name: p for p in sorted(root.glob("*.yaml"))} if root.is_dir() else {}


def describe_config(path: Path) -> str:
    """First comment line of a config file: its one-line description."""
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            return line.lstrip("# ").strip()
    return ""


def resolve_config_path(name_or_path: str | Path) -> Path:
    """A path that exists wins; otherwise a built-in config by name (``khepera.yaml`` or ``khepera``)."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    shipped = builtin_configs()
    key = p.name if p.name.endswith(".yaml") else p.name + ".yaml"
    if p.parent == Path(".") and key in shipped:  # bare names only: a path with a directory must exist
        return shipped[key]
    names = ", ".join(shipped) or "none"
    raise ConfigError(f"{name_or_path}: config file not found (built-in configs: {names})")


def read_yaml(path: str | Path) -> dict[str, Any]:
    """Parse a YAML config file into a dict; errors name the file and line."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: config file not found")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f":{mark.line + 1}:{mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or exc.__class__.__name__
        raise ConfigError(f"{p}{where}: invalid YAML: {problem}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: expected a mapping of sections at the top level")
    return data


def load_config(path: str | Path | None, overrides: list[str] | tuple[str, ...] = ()) -> Config:
    """Read a YAML file (or start from the defaults), apply ``--set`` overrides, validate."""
    data = read_yaml(resolve_config_path(path)) if path is not None else {}
    for assignment in overrides:
        apply_override(data, assignment)
    return config_from_dict(data)


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """Plain nested dict of a config (tuples as lists), for config.yaml and hparams."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if dataclasses.is_dataclass(v):
            v = config_to_dict(v)
        elif isinstance(v, tuple):
            v = list(v)
        out[f.name] = v
    return out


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
    """The config as YAML text (config.yaml)."""
    return yaml.safe_dump(config_to_dict(cfg), sort_keys=False)
