"""The config sections: one frozen dataclass per YAML section, every field documented, each with ``validate``.

The layout (somtd 0.2): ``env`` holds the keys every env reads plus one section per env kind
(``env.gridworld``, ``env.khepera``, ``env.gym``); ``agent`` holds the common keys flat plus one section per
value kind (``agent.som``, ``agent.table``, ``agent.tiles``) and per learner option (``agent.planning``).
``somtd.config.layout`` decides which sections a run reads; the others keep their defaults.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from somtd.envs.khepera.params import KheperaParams, RandomArenaParams


class ConfigError(ValueError):
    """Bad configuration; the message is one line naming the key path."""


def _check(cond: bool, path: str, msg: str) -> None:
    if not cond:
        raise ConfigError(f"{path}: {msg}")


BUILTIN_MAX_STEPS: dict[str, int] = {
    "gridworld": 1000,
    "khepera": 50,
    "mountaincar": 200,
    "cartpole": 500,
    "acrobot": 500,
}
"""``env.max_steps`` when the config does not set it, per built-in env kind (user envs: their own or 1000; a
``gym:<ID>`` env: its spec's ``max_episode_steps``, resolved when the env is built). The classic envs' caps are
Gymnasium's (``somtd.envs.registry.default_max_steps``; a test checks they agree)."""

CLASSIC_ENV_NAMES: tuple[str, ...] = ("mountaincar", "cartpole", "acrobot")
"""The native classic-control envs (``somtd.envs.registry.CLASSIC_NAMES``)."""

AUTO = 0
"""``agent.som.rows`` / ``cols`` value meaning ``auto`` (sized from the representative states); YAML ``auto``."""
AUTO_KEYS: frozenset[str] = frozenset({"agent.som.rows", "agent.som.cols"})
"""Int keys that also take the string ``auto`` (stored as ``AUTO``, written back as ``auto``)."""

MAX_AGENTS = 65536
"""Hard ceiling of ``agents`` (checked before any per-agent object is built)."""
MAX_NUM_ENVS = 1 << 20
"""Hard ceiling of ``env.num_envs``."""
MAX_AGENT_ENVS = 1 << 24
"""Hard ceiling of ``agents * env.num_envs``."""
MAX_NEURONS = 1 << 20
"""Hard ceiling of ``agent.som.rows * agent.som.cols``."""
MAX_BUFFER = 1 << 24
"""Hard ceiling of sample and buffer sizes (``pretrain.sample``, ``agent.planning.buffer``, ...)."""


NO_EPSILON_LEARNERS = ("random", "braitenberg")
"""Learners without an epsilon (``agent.epsilon_final`` is refused for them)."""


def _at_most(value: int, limit: int, path: str) -> None:
    _check(value <= limit, path, f"must be <= {limit}, got {value}")


@dataclass(frozen=True)
class GridworldConfig:
    """``env.gridworld``: read when ``env.name`` is ``gridworld``."""

    map: str = "paper17"
    """A built-in map name (``paper17``, ``open17``, ``rooms17``, ``tiny5``) or a path to an ASCII map."""

    def validate(self, path: str) -> None:
        """Check the section; errors raise ``ConfigError`` naming the key under ``path``."""
        _check(bool(self.map), f"{path}.map", "must not be empty")


@dataclass(frozen=True)
class KheperaConfig(KheperaParams):
    """``env.khepera``: read when ``env.name`` is ``khepera``.

    The arena plus every field of ``somtd.envs.khepera.params.KheperaParams`` (physics, sensors and reward,
    each documented there), ``forward_reward`` and ``collision_ends_episode`` included: one key each.
    """

    arena: str = "office"
    """A built-in arena name (``empty``, ``office``, ``cluttered``, ``corridor``, ``random``) or a path to an
    arena YAML file."""
    random: RandomArenaParams = field(default_factory=RandomArenaParams)
    """``arena: random``: the generated layouts (``somtd.envs.khepera.params.RandomArenaParams``)."""

    def params(self) -> KheperaParams:
        """The env's parameters: this section without ``arena``."""
        return KheperaParams(**{f.name: getattr(self, f.name) for f in dataclasses.fields(KheperaParams)})

    def validate(self, path: str) -> None:
        """Check the section (the physics are checked by ``KheperaParams`` itself)."""
        _check(bool(self.arena), f"{path}.arena", "must not be empty")
        try:
            self.random.check()
        except ValueError as exc:
            raise ConfigError(f"{path}.random.{exc}") from None
        _at_most(self.physics_substeps, 1 << 12, f"{path}.physics_substeps")
        _at_most(self.sensor_rays, 1 << 10, f"{path}.sensor_rays")
        _at_most(self.heading_bins, 1 << 12, f"{path}.heading_bins")


@dataclass(frozen=True)
class GymConfig:
    """``env.gym``: read when ``env.name`` is ``gym:<ID>`` (a Gymnasium env through ``somtd.envs.gym_adapter``)."""

    kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments passed to ``gymnasium.make(ID, **kwargs)``."""

    def validate(self, path: str) -> None:
        """Check the section; errors raise ``ConfigError`` naming the key under ``path``."""
        for k in self.kwargs:
            _check(isinstance(k, str) and k.isidentifier(), f"{path}.kwargs", f"bad keyword {k!r}")


@dataclass(frozen=True)
class EnvConfig:
    """Which environment, how many copies per agent, its episode cap, and one section per env kind."""

    name: str = "gridworld"
    """``gridworld``, ``khepera``, ``mountaincar``, ``cartpole``, ``acrobot`` (native classic control,
    docs/control.md), ``gym:<ID>`` (any Gymnasium env with Discrete actions, e.g. ``gym:CartPole-v1``) or
    ``module:Class`` for your own env (docs/envs.md)."""
    num_envs: int = 1
    """E: parallel environments per agent."""
    max_steps: int | None = None
    """Episode cap in steps (an episode that reaches it is truncated). Unset (null): the env kind's own cap,
    filled in when the config is built: gridworld 1000, khepera 50, mountaincar 200, cartpole 500, acrobot
    500; a ``gym:<ID>`` env's spec ``max_episode_steps`` and a ``module:Class`` env's own default of its
    ``max_steps`` argument, else 1000 (both resolved when the env is built)."""
    gridworld: GridworldConfig = field(default_factory=GridworldConfig)
    """The gridworld's settings."""
    khepera: KheperaConfig = field(default_factory=KheperaConfig)
    """The Khepera simulation's arena, reward, physics and sensors."""
    gym: GymConfig = field(default_factory=GymConfig)
    """A Gymnasium env's settings."""

    def __post_init__(self) -> None:
        """Fill in the built-in env kind's own ``max_steps`` when it is unset."""
        if self.max_steps is None and self.name in BUILTIN_MAX_STEPS:
            object.__setattr__(self, "max_steps", BUILTIN_MAX_STEPS[self.name])

    def validate(self, path: str) -> None:
        """Check the section; errors raise ``ConfigError`` naming the key under ``path``."""
        _check(bool(self.name), f"{path}.name", "must not be empty")
        _check(
            not self.name.startswith("gym:") or len(self.name) > 4,
            f"{path}.name",
            "expected gym:<ID>, e.g. gym:CartPole-v1",
        )
        _check(
            ":" in self.name or self.name in BUILTIN_MAX_STEPS,
            f"{path}.name",
            f"unknown env {self.name!r}; expected gridworld, khepera, {', '.join(CLASSIC_ENV_NAMES)}, gym:<ID> "
            "or module:Class",
        )
        _check(self.num_envs >= 1, f"{path}.num_envs", f"must be >= 1, got {self.num_envs}")
        _at_most(self.num_envs, MAX_NUM_ENVS, f"{path}.num_envs")
        if self.max_steps is not None:
            _check(self.max_steps >= 1, f"{path}.max_steps", f"must be >= 1, got {self.max_steps}")
            _at_most(self.max_steps, 1 << 40, f"{path}.max_steps")


@dataclass(frozen=True)
class SomConfig:
    """``agent.som``: the Kohonen map and its readout (read when ``agent.value`` is ``som``)."""

    rows: int = AUTO
    """Neuron rows, or ``auto`` (stored as 0): sized from the representative states when the population is
    built (``somtd.population.auto_map_size``; the built-in gridworld maps and Khepera arenas get the paper's
    10 x 10), and the resolved size is what config.yaml and checkpoints record."""
    cols: int = AUTO
    """Neuron columns (N = rows * cols), or ``auto``."""
    neighbourhood: str = "gaussian"
    """Neighbourhood function: ``gaussian`` (eq. 2), ``bubble`` or ``mexican_hat``."""
    init: str = "uniform"
    """Initial prototypes: ``uniform`` in the sample's bounding box, or ``sample`` (drawn from the sample)."""
    readout: str = "soft"
    """``winner`` (the paper) or ``soft`` (normalised Gaussian over prototype distances)."""
    soft_width: float = 0.6
    """Width of the soft readout, in units of the mean spacing of grid-adjacent prototypes."""

    def validate(self, path: str) -> None:
        """Check the section; errors raise ``ConfigError`` naming the key under ``path``."""
        from somtd.som import NEIGHBOURHOODS

        _check(self.rows >= 0, f"{path}.rows", f"must be >= 1 or auto, got {self.rows}")
        _check(self.cols >= 0, f"{path}.cols", f"must be >= 1 or auto, got {self.cols}")
        _at_most(self.rows, MAX_NEURONS, f"{path}.rows")
        _at_most(self.cols, MAX_NEURONS, f"{path}.cols")
        sized = AUTO not in (self.rows, self.cols)
        _check(not sized or self.rows * self.cols >= 2, f"{path}", "a map needs at least 2 neurons")
        _check(self.rows * self.cols <= MAX_NEURONS, f"{path}", f"rows * cols must be <= {MAX_NEURONS}")
        _check(
            self.neighbourhood in NEIGHBOURHOODS,
            f"{path}.neighbourhood",
            f"unknown {self.neighbourhood!r}; expected one of {', '.join(NEIGHBOURHOODS)}",
        )
        _check(self.init in ("uniform", "sample"), f"{path}.init", f"expected uniform or sample, got {self.init!r}")
        _check(self.readout in ("winner", "soft"), f"{path}.readout", f"expected winner or soft, got {self.readout!r}")
        _check(self.soft_width > 0, f"{path}.soft_width", f"must be > 0, got {self.soft_width}")


@dataclass(frozen=True)
class TableConfig:
    """``agent.table``: the look-up table (read when ``agent.value`` is ``table``)."""

    alpha: float = 1.0
    """Step size (1 reproduces the paper's eq. 5)."""

    def validate(self, path: str) -> None:
        """Check the section; errors raise ``ConfigError`` naming the key under ``path``."""
        _check(0.0 < self.alpha <= 1.0, f"{path}.alpha", f"must be in (0, 1], got {self.alpha}")


@dataclass(frozen=True)
class TilesConfig:
    """``agent.tiles``: Sutton's tile coding (``somtd.values.tiles``), read when ``agent.value`` is ``tiles``."""

    tilings: int = 8
    """Offset tilings (T), displaced by (1, 3, 5, ...) tile widths / T (Sutton & Barto 2018, 9.5.4)."""
    per_dim: int = 8
    """Tiles per observation dimension in each tiling (over the env's [0, 1] scaled observations)."""
    size: int = 4096
    """Weights (per action) available: when the full grid has more tiles it is hashed into them as tiles3
    does; otherwise every tile has its own weight."""
    alpha: float = 0.5
    """The book's step size alpha: each of the tilings steps alpha / tilings (at most 1 per tiling)."""

    def validate(self, path: str) -> None:
        """Check the section; errors raise ``ConfigError`` naming the key under ``path``."""
        for name in ("tilings", "per_dim", "size"):
            _check(getattr(self, name) >= 1, f"{path}.{name}", f"must be >= 1, got {getattr(self, name)}")
        _at_most(self.size, MAX_BUFFER, f"{path}.size")
        _at_most(self.tilings, 1 << 10, f"{path}.tilings")
        _check(
            0.0 < self.alpha <= self.tilings,
            f"{path}.alpha",
            f"must be in (0, tilings = {self.tilings}], got {self.alpha}",
        )


@dataclass(frozen=True)
class SarsaConfig:
    """``agent.sarsa``: Sarsa(lambda) (``somtd.learners.sarsa``), read when ``agent.learner`` is ``sarsa``."""

    trace_decay: float = 0.9
    """The book's lambda (``lambda`` is a Python keyword): traces decay by gamma * trace_decay per step."""
    traces: str = "replacing"
    """``replacing`` (a visited feature's trace is set to its activation, at least) or ``accumulating``
    (activations add up)."""

    def validate(self, path: str) -> None:
        """Check the section; errors raise ``ConfigError`` naming the key under ``path``."""
        _check(0.0 <= self.trace_decay <= 1.0, f"{path}.trace_decay", f"must be in [0, 1], got {self.trace_decay}")
        _check(
            self.traces in ("replacing", "accumulating"),
            f"{path}.traces",
            f"expected replacing or accumulating, got {self.traces!r}",
        )


@dataclass(frozen=True)
class BraitenbergConfig:
    """``agent.braitenberg``: the reference obstacle avoider, read when ``agent.learner`` is ``braitenberg``.

    ``somtd.learners.braitenberg`` (Khepera only; it learns nothing).
    """

    threshold: float = 0.4
    """Drive forward while every front and side sensor (0-5) reads at most this fraction of its range, else
    turn away from the side that reads more. 0.4 was tuned on the training arenas (office, cluttered; seeds
    below 1000): the most distance without collisions (docs/results/khepera.md, ``--part threshold``)."""

    def validate(self, path: str) -> None:
        """Check the section; errors raise ``ConfigError`` naming the key under ``path``."""
        _check(0.0 <= self.threshold < 1.0, f"{path}.threshold", f"must be in [0, 1), got {self.threshold}")


@dataclass(frozen=True)
class PlanningConfig:
    """``agent.planning`` of ``td0_model``: Dyna (``learners.planning``) and value sweeps (``learners.sweeps``)."""

    steps: int = 0
    """Planning backups per real step (over remembered look-aheads); 0 turns planning off (the paper)."""
    batch: int = 16
    """States backed up together in each planning backup."""
    buffer: int = 2048
    """Remembered look-aheads per agent (a ring buffer of the most recent visited states)."""
    lower_only: bool = True
    """Planning backups only lower V (sound with an optimistic value_init; see ``somtd.learners.planning``)."""
    sweeps: int = 0
    """Most value sweeps before the first env step (0: off): each sets every neuron's weight to its prototype's
    best look-ahead score, actions held ``agent.lookahead_repeat`` steps (an env with ``states_from_obs``)."""
    sweep_tol: float = 1e-3
    """The sweeps stop once a sweep changes no output weight by this much (max |dv|, per agent)."""

    def validate(self, path: str) -> None:
        """Check the section; errors raise ``ConfigError`` naming the key under ``path``."""
        from somtd.learners.sweeps import MAX_SWEEPS

        _check(0 <= self.sweeps <= MAX_SWEEPS, f"{path}.sweeps", f"must be in 0..{MAX_SWEEPS}, got {self.sweeps}")
        _check(0.0 < self.sweep_tol < float("inf"), f"{path}.sweep_tol", f"must be > 0, got {self.sweep_tol}")
        _check(self.steps >= 0, f"{path}.steps", f"must be >= 0, got {self.steps}")
        _at_most(self.steps, 1 << 16, f"{path}.steps")
        _check(self.batch >= 1, f"{path}.batch", f"must be >= 1, got {self.batch}")
        _at_most(self.batch, MAX_BUFFER, f"{path}.batch")
        _check(self.buffer >= 1, f"{path}.buffer", f"must be >= 1, got {self.buffer}")
        _at_most(self.buffer, MAX_BUFFER, f"{path}.buffer")


@dataclass(frozen=True)
class AgentConfig:
    """The learner and its value function: common keys flat, one section per value kind and learner option."""

    learner: str = "td0_model"
    """``td0_model`` (the paper: TD(0) value iteration with a model), ``qlearning`` (model-free Q-learning on a
    Q-SOM or, with ``value: table``, a table of [S, K] action values; ``somtd.learners.qlearning``) or
    ``random`` (baseline policy)."""
    value: str = "som"
    """``som`` (the paper's SOM value map, ``agent.som``) or ``table`` (a look-up table over the env's discrete
    states, ``agent.table``)."""
    gamma: float = 1.0
    """Discount factor."""
    epsilon: float = 0.0
    """Probability of a uniformly random valid action (while training; greedy acts use 0)."""
    epsilon_final: float | None = None
    """With ``epsilon_decay_steps``: the training epsilon falls linearly from ``epsilon`` to this over the
    agent's first ``epsilon_decay_steps`` env steps, then stays (CleanRL's DQN schedule); None: constant."""
    epsilon_decay_steps: int = 0
    """Env steps of the schedule (the unit of ``steps``: the agent's E envs together); 0: no schedule."""
    value_init: float = 0.0
    """Initial value of every neuron / table entry (0 with costs of -1 is optimistic: systematic exploration)."""
    model_reward: bool = True
    """Whether the look-ahead adds the model's predicted reward r(s, a) (eq. 6) or sees only V(next state)."""
    bootstrap_truncated: bool = True
    """Bootstrap from V(s') when an episode is truncated; false makes the time limit the end of the return."""
    lookahead_depth: int = 1
    """Levels of the model look-ahead actions are chosen by (``td0_model``, no planning, 1-6): 1 is the paper's
    r + gamma V(s'); d > 1 backs up r + gamma max Q over every d-step action sequence through the env's
    ``model_states`` (K^d leaves; ``somtd.learners.lookahead``). The TD(0) target stays one step."""
    lookahead_repeat: int = 1
    """Model steps each look-ahead edge holds its action (1-16): depth d sees d * repeat steps."""
    lookahead_greedy_only: bool = False
    """The look-ahead serves greedy acts only (evaluation); training acts keep the one-step one."""
    som: SomConfig = field(default_factory=SomConfig)
    """The map (``value: som``)."""
    table: TableConfig = field(default_factory=TableConfig)
    """The look-up table (``value: table``)."""
    tiles: TilesConfig = field(default_factory=TilesConfig)
    """Tile coding (``value: tiles``)."""
    sarsa: SarsaConfig = field(default_factory=SarsaConfig)
    """Sarsa(lambda)'s traces (``learner: sarsa``)."""
    planning: PlanningConfig = field(default_factory=PlanningConfig)
    """Dyna planning (``learner: td0_model``)."""
    braitenberg: BraitenbergConfig = field(default_factory=BraitenbergConfig)
    """The reference obstacle avoider (``learner: braitenberg``)."""

    def validate(self, path: str) -> None:
        """Check the section; errors raise ``ConfigError`` naming the key under ``path``."""
        from somtd.learners.lookahead import MAX_DEPTH, MAX_REPEAT
        from somtd.learners.registry import LEARNERS
        from somtd.values.registry import VALUES

        _check(
            self.learner in LEARNERS,
            f"{path}.learner",
            f"unknown {self.learner!r}; expected one of {', '.join(LEARNERS)}",
        )
        _check(self.value in VALUES, f"{path}.value", f"unknown {self.value!r}; expected one of {', '.join(VALUES)}")
        _check(
            self.learner != "qlearning" or self.value in ("som", "table", "tiles"),
            f"{path}.value",
            f"qlearning needs value: som (a Q-SOM), table or tiles, got {self.value!r}",
        )
        _check(
            self.planning.steps == 0 or self.learner == "td0_model",
            f"{path}.planning.steps",
            f"planning needs learner: td0_model, got {self.learner!r}",
        )
        needs = ((self.learner == "td0_model", "learner: td0_model"), (self.value == "som", "value: som"))
        for ok, need in (*needs, (self.model_reward, "model_reward: true")):
            _check(self.planning.sweeps == 0 or ok, f"{path}.planning.sweeps", f"sweeps need agent.{need}")
        depth, rep, key = self.lookahead_depth, self.lookahead_repeat, f"{path}.lookahead_"
        _check(1 <= depth <= MAX_DEPTH, key + "depth", f"must be in 1..{MAX_DEPTH}, got {depth}")
        _check(1 <= rep <= MAX_REPEAT, key + "repeat", f"must be in 1..{MAX_REPEAT}, got {rep}")
        for name, n in (("depth", depth), ("repeat", rep)):
            _check(n == 1 or self.learner == "td0_model", key + name, f"{n} needs learner: td0_model")
            _check(n == 1 or self.planning.steps == 0, key + name, f"{n} does not combine with planning; use 1")
        _check(not self.lookahead_greedy_only or depth * rep > 1, key + "greedy_only", "needs depth or repeat > 1")
        _check(0.0 <= self.gamma <= 1.0, f"{path}.gamma", f"must be in [0, 1], got {self.gamma}")
        _check(0.0 <= self.epsilon <= 1.0, f"{path}.epsilon", f"must be in [0, 1], got {self.epsilon}")
        final, decay = self.epsilon_final, self.epsilon_decay_steps
        _check(final is None or 0.0 <= final <= 1.0, f"{path}.epsilon_final", f"must be in [0, 1], got {final}")
        _check(decay >= 0, f"{path}.epsilon_decay_steps", f"must be >= 0, got {decay}")
        _at_most(decay, 1 << 50, f"{path}.epsilon_decay_steps")
        _check(final is not None or decay == 0, f"{path}.epsilon_decay_steps", "needs agent.epsilon_final")
        _check(final is None or decay > 0, f"{path}.epsilon_final", "needs agent.epsilon_decay_steps > 0")
        _check(
            final is None or self.learner not in NO_EPSILON_LEARNERS,
            f"{path}.epsilon_final",
            f"learner {self.learner} does not explore (no epsilon to schedule)",
        )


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
        _at_most(self.sample, MAX_BUFFER, f"{path}.sample")
        _check(self.epochs >= 0, f"{path}.epochs", f"must be >= 0, got {self.epochs}")
        _at_most(self.epochs, 1 << 24, f"{path}.epochs")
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
        _at_most(self.buffer, MAX_BUFFER, f"{path}.buffer")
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
    eval_episodes: int = 100
    """Greedy episodes after training, on fresh seeds (the agent's seed + 1,000,000, as somtd-eval), summarised
    in summary.json (``eval_return100``, ...); a deterministic env (the gridworld) runs one; 0 turns it off."""
    eval_ties: str = "first"
    """How greedy evaluation (the protocol after training, ``eval_every``, somtd-eval) breaks exact ties among
    the best valid actions: ``first`` (the lowest action index) or ``random`` (uniformly among the tied ones,
    seeded by the agent's seed and the evaluation step, so still reproducible; untied choices are unchanged)."""

    def validate(self, path: str) -> None:
        """Check the section; errors raise ``ConfigError`` naming the key under ``path``."""
        _check(
            self.eval_ties in ("first", "random"),
            f"{path}.eval_ties",
            f"expected first or random, got {self.eval_ties!r}",
        )
        _at_most(self.eval_episodes, MAX_NUM_ENVS, f"{path}.eval_episodes")
        for name in ("checkpoint_every", "image_every", "eval_every", "eval_episodes"):
            _check(getattr(self, name) >= 0, f"{path}.{name}", f"must be >= 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class Config:
    """A whole run."""

    seed: int = 0
    """Seed of agent 0; agent k uses seed + k."""
    episodes: int = 100
    """Training episodes per agent; 0: no episode limit (then ``steps`` must be > 0)."""
    steps: int = 0
    """Env steps per agent (its E envs together, CleanRL's ``total_timesteps``); 0 turns the limit off.
    Training ends at whichever of ``episodes`` and ``steps`` comes first. E envs step together, so an agent
    stops at the first multiple of E that is >= ``steps`` (exactly ``steps`` when E divides it)."""
    agents: int = 1
    """A: independent learners trained together as one batch, each with its own seed."""
    env: EnvConfig = field(default_factory=EnvConfig)
    """The environment."""
    agent: AgentConfig = field(default_factory=AgentConfig)
    """The learner and value function."""
    pretrain: PretrainConfig = field(default_factory=PretrainConfig)
    """Phase 1: pre-classification (SOM only)."""
    online: OnlineConfig = field(default_factory=OnlineConfig)
    """Phase 2: online learning (SOM only)."""
    logging: LoggingConfig = field(default_factory=LoggingConfig)
    """Outputs."""
    consolidation: ConsolidationConfig = field(default_factory=ConsolidationConfig)
    """Dynamic neurons and offline consolidation (off by default)."""

    def validate(self, path: str = "") -> None:
        """Check the whole config; errors raise ``ConfigError`` naming the key.

        The hard ceilings (``MAX_AGENTS``, ``MAX_AGENT_ENVS``) are checked here, before any per-agent object.
        """
        if self.consolidation.enabled:
            _check(self.agent.value == "som", "consolidation.enabled", "needs agent.value: som")
            _check(self.agent.learner == "td0_model", "consolidation.enabled", "needs agent.learner: td0_model")
        _check(self.seed >= 0, "seed", f"must be >= 0, got {self.seed}")
        _at_most(self.seed, (1 << 62) - MAX_AGENTS, "seed")
        _check(self.episodes >= 0, "episodes", f"must be >= 0, got {self.episodes}")
        _at_most(self.episodes, 1 << 40, "episodes")
        _check(self.steps >= 0, "steps", f"must be >= 0, got {self.steps}")
        _at_most(self.steps, 1 << 50, "steps")
        _check(
            self.episodes > 0 or self.steps > 0,
            "episodes",
            f"must be >= 1 without a step budget, got {self.episodes} (0 means no episode limit: set steps > 0)",
        )
        _check(self.agents >= 1, "agents", f"must be >= 1, got {self.agents}")
        _at_most(self.agents, MAX_AGENTS, "agents")
        _check(
            self.agents * self.env.num_envs <= MAX_AGENT_ENVS,
            "env.num_envs",
            f"agents * env.num_envs must be <= {MAX_AGENT_ENVS}, got {self.agents * self.env.num_envs}",
        )
