"""The small protocol through which learners see environments.

Envs are batched gymnax-style: an explicit state object plus a pure ``step``. One env object serves A agents
with E envs each; every tensor carries the leading ``[A, E]`` dimensions. Finished envs are reset by mask inside
``step`` (auto-reset), and ``StepResult`` carries both the observation of the successor state *before* the reset
(``next_obs``, for the TD target) and the observation the agent acts on next (``obs``, after the reset).

Randomness comes from counter-based streams (``somtd.rng``): an env's random draws for agent ``a`` depend only on
``seeds[a]``, the stream id and counters, never on the other agents, so agent ``k`` of a population behaves
exactly like a solo run with seed ``seed + k``.

The protocol is ``EnvBase``: required members (``num_agents``, ``num_envs``, ``num_actions``, ``obs_dim``,
``max_steps``, ``reset``, ``step``, ``representative_states``) and optional capabilities with defaults
(``valid_actions``, ``valid_actions_obs``, ``observe``, ``state_from_obs``, ``states_from_obs``,
``get_state``/``set_state``, ``model``, ``model_states``, ``state_index``/``num_states``), of which
``supports(name)`` tells the really provided ones.
``check_env`` runs once when an env is built: it checks an ``EnvBase`` subclass, and wraps any other object
(a user's ``module:Class`` env written against the protocol without subclassing) in an adapter, so every
consumer sees an ``EnvBase`` and never probes the env with ``hasattr``.
"""

from __future__ import annotations

import abc
import dataclasses
import numbers
from dataclasses import dataclass, field
from typing import Any, ClassVar

import torch


@dataclass
class StepResult:
    """What ``EnvBase.step`` returns. All tensors lead with ``[A, E]``."""

    state: Any
    """Env state after the step and after auto-reset of finished envs."""
    obs: torch.Tensor
    """[A, E, D] float observation of ``state`` (post-reset): what the agent acts on next."""
    next_obs: torch.Tensor
    """[A, E, D] float observation of the successor state before any reset: what the TD target evaluates."""
    reward: torch.Tensor
    """[A, E] float reward of the transition."""
    terminated: torch.Tensor
    """[A, E] bool: the successor state is terminal (its value is 0, no bootstrap)."""
    truncated: torch.Tensor
    """[A, E] bool: the episode hit its step cap (``max_steps``) without terminating."""
    info: dict[str, torch.Tensor] = field(default_factory=dict)
    """Extra per-transition tensors, e.g. ``collision`` [A, E] bool, ``distance`` [A, E] float."""


@dataclass
class ModelPrediction:
    """What ``EnvBase.model`` returns: a one-step look-ahead for every action, without advancing the env."""

    next_obs: torch.Tensor
    """[A, E, K, D] predicted observation after each action."""
    reward: torch.Tensor
    """[A, E, K] predicted reward of each action."""
    terminated: torch.Tensor
    """[A, E, K] bool: the predicted successor is terminal."""
    valid: torch.Tensor
    """[A, E, K] bool: which actions are allowed in the current state (A(s) in the paper)."""


KINDS: tuple[str, ...] = ("gridworld", "khepera", "mountaincar", "cartpole", "acrobot", "gym", "custom")
"""Values of ``EnvBase.kind``: what the pictures and evaluations dispatch on."""

REQUIRED_ATTRIBUTES: tuple[str, ...] = ("num_agents", "num_envs", "num_actions", "obs_dim", "max_steps")
"""Integer attributes every env has (A, E, K, D and the episode cap), each >= 1."""

REQUIRED_METHODS: dict[str, str] = {
    "reset": "reset()",
    "step": "step(state, actions)",
    "representative_states": "representative_states(count)",
}
"""Methods every env has, by name, with the signature that error messages show."""

CAPABILITIES: tuple[str, ...] = (
    "valid_actions",
    "valid_actions_obs",
    "observe",
    "state_from_obs",
    "states_from_obs",
    "get_state",
    "set_state",
    "model",
    "model_states",
    "model_step",
    "state_index",
)
"""Optional capabilities: ``EnvBase`` has a default for each; ``supports(name)`` tells whether an env provides
its own."""


class EnvProtocolError(ValueError):
    """An env does not implement the protocol, or lacks an optional capability a caller needs (one line)."""


class EnvBase(abc.ABC):
    """Base class of the batched envs: A agents x E envs, explicit state, auto-reset inside ``step``.

    Subclasses set the required attributes (class or instance attributes) and implement ``reset``, ``step``
    and ``representative_states``; every optional capability has a default here, and ``supports(name)`` says
    which ones a subclass overrides (decided once per class, in ``__init_subclass__``).
    """

    kind: ClassVar[str] = "custom"
    """``gridworld``, ``khepera``, a classic-control name, ``gym`` or ``custom``: which pictures and evaluation
    extras apply (``KINDS``)."""
    num_agents: int
    """A: independent agents."""
    num_envs: int
    """E: envs per agent."""
    num_actions: int
    """K: discrete actions."""
    obs_dim: int
    """D: observation features."""
    max_steps: int
    """Episode cap (truncation)."""
    num_states: int | None = None
    """S, the discrete states of a look-up table (with ``state_index``); None when the env has none."""
    shortest_path_length: int | None = None
    """Moves of an optimal episode where known (summary.json reports ``episodes_to_optimal``), else None."""
    action_names: tuple[str, ...] = ()
    """Names of the K actions by index (exports and tables show them); empty when unnamed."""
    obs_meaning: str | None = None
    """What the D observation features are, in words (``somtd-export`` writes it)."""
    deterministic: bool = False
    """Resets and steps draw no randomness (every greedy episode from the start is the same one)."""
    device: torch.device = torch.device("cpu")
    """Where the env's tensors live."""

    _capabilities: ClassVar[frozenset[str]] = frozenset()

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Record once which optional capabilities the subclass overrides (what ``supports`` answers)."""
        super().__init_subclass__(**kwargs)
        cls._capabilities = frozenset(n for n in CAPABILITIES if getattr(cls, n) is not getattr(EnvBase, n))

    def supports(self, name: str) -> bool:
        """Whether the env really provides the optional capability ``name`` (one of ``CAPABILITIES``)."""
        if name not in CAPABILITIES:
            raise ValueError(f"unknown env capability {name!r}; expected one of {', '.join(CAPABILITIES)}")
        return name in self._capabilities

    def describe(self) -> str:
        """The env's name in messages: its class name."""
        return type(self).__name__

    # -- required ------------------------------------------------------------------------------------------
    @abc.abstractmethod
    def reset(self) -> tuple[Any, torch.Tensor]:
        """Reset every env; returns (state, obs [A, E, D])."""

    @abc.abstractmethod
    def step(self, state: Any, actions: torch.Tensor) -> StepResult:
        """Apply ``actions`` [A, E] long, auto-reset finished envs, return a ``StepResult``."""

    @abc.abstractmethod
    def representative_states(self, count: int) -> torch.Tensor:
        """[A, M, D] sample of observations for the SOM's pre-classification (section 4, first step).

        Agent ``a``'s sample depends only on its own seed. ``count`` may be ignored by envs whose representative
        set is fixed (the gridworld returns all free cells).
        """

    # -- optional, with defaults ---------------------------------------------------------------------------
    def valid_actions(self, state: Any) -> torch.Tensor:
        """[A, E, K] bool mask of the actions allowed in ``state``; default: every action."""
        shape = (self.num_agents, self.num_envs, self.num_actions)
        return torch.ones(shape, dtype=torch.bool, device=self.device)  # [A, E, K]

    def valid_actions_obs(self, obs: torch.Tensor) -> torch.Tensor:
        """[..., K] bool mask of the actions allowed in the state each observation [..., D] shows.

        Default: every action (what Q-learning's max over successor actions uses).
        """
        return torch.ones(*obs.shape[:-1], self.num_actions, dtype=torch.bool, device=obs.device)  # [..., K]

    def observe(self, state: Any) -> torch.Tensor:
        """Observation [A, E, D] of a batched ``state``; the default raises ``EnvProtocolError``."""
        raise EnvProtocolError(f"{self.describe()} cannot make an observation from its state (no observe(state))")

    def state_from_obs(self, obs: torch.Tensor) -> Any:
        """A batched state [A, 1] (every agent in the same state) at observation ``obs`` [D].

        The default raises ``EnvProtocolError`` (a ``ValueError``): the observation does not determine the state.
        """
        raise EnvProtocolError(
            f"{self.describe()}: an observation does not determine the state; pass next_obs [K, D] "
            "(the predicted next observation of each action) to act, or use act_state(state)"
        )

    def states_from_obs(self, obs: torch.Tensor) -> Any:
        """A batched state [A, M] whose row ``[a, m]`` is the state at observation ``obs[a, m]`` ([A, M, D]).

        What the value sweeps (``agent.planning.sweeps``) feed the model: the SOM's prototypes [A, N, D] taken as
        states. Clocks and episode numbers are 0. The default raises ``EnvProtocolError`` (an observation does
        not determine the state).
        """
        raise EnvProtocolError(
            f"{self.describe()} has no states_from_obs(obs): an observation does not determine the state"
        )

    def get_state(self, state: Any) -> dict[str, Any]:
        """A checkpointable dict of ``state``; default: the fields of a dataclass state."""
        return {f.name: getattr(state, f.name) for f in dataclasses.fields(state)}

    def set_state(self, d: dict[str, Any], like: Any = None) -> Any:
        """Inverse of ``get_state``; default: ``type(like)(**d)``, so ``like`` (a state of this env) is needed."""
        if like is None:
            raise TypeError(f"{self.describe()}.set_state needs like=, a state of this env to rebuild")
        return type(like)(**d)

    def model(self, state: Any) -> ModelPrediction:
        """One-step prediction for every action of every env, without changing ``state``.

        The default raises ``EnvProtocolError`` (the env has no model).
        """
        raise EnvProtocolError(f"{self.describe()} has no model(state)")

    def model_states(self, state: Any) -> Any:
        """The K successor states of every env as one batched state of the env's own type, E*K envs per agent.

        Row ``e * K + k`` is env ``e``'s successor under action ``k``: the state whose observation is
        ``model(state).next_obs[:, e, k]`` (the same floats), with no reset (a terminal successor stays where it
        is) and the env's clock and episode number kept from ``e``. Feeding it back to ``model`` and
        ``model_states`` gives a multi-step look-ahead (``agent.lookahead_depth``). The default raises
        ``EnvProtocolError`` (the env cannot hand out its predicted states).
        """
        raise EnvProtocolError(f"{self.describe()} has no model_states(state)")

    def model_step(self, state: Any, actions: torch.Tensor) -> tuple[ModelPrediction, Any]:
        """The successor of each env under its own action ``actions`` [A, M] long, without changing ``state``.

        Returns (prediction, successor state): the prediction has K = 1 ([A, M, 1(, D)]: ``next_obs``,
        ``reward``, ``terminated`` of that action, ``valid`` the action's validity), the state is [A, M] of the
        env's own type (no reset, each env's clock ``t`` kept). The same floats as ``model``'s column and
        ``model_states``' row for that action, at the cost of one successor per env instead of K (what a held
        look-ahead, ``agent.lookahead_repeat``, needs). The default raises ``EnvProtocolError``.
        """
        raise EnvProtocolError(f"{self.describe()} has no model_step(state, actions)")

    def state_index(self, obs: torch.Tensor) -> torch.Tensor:
        """Discretise observations [..., D] to state indices [...] long in [0, S).

        The default raises ``EnvProtocolError`` (no discrete states).
        """
        raise EnvProtocolError(f"{self.describe()} has no state_index(obs): no discrete states")


BatchedEnv = EnvBase
"""The protocol's former name (a ``typing.Protocol``); now the base class itself."""


def _check_attributes(env: Any, label: str) -> dict[str, int]:
    """The required integer attributes of ``env``; a missing or bad one raises ``EnvProtocolError``."""
    out = {}
    for attr in REQUIRED_ATTRIBUTES:
        try:
            v = getattr(env, attr)
        except AttributeError:
            raise EnvProtocolError(f"env {label} lacks required attribute {attr}") from None
        if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < 1:
            raise EnvProtocolError(f"env {label}: {attr} must be an int >= 1, got {v!r}")
        out[attr] = int(v)
    return out


class _EnvAdapter(EnvBase):
    """An ``EnvBase`` around an object that implements the protocol without subclassing it.

    What the object provides is decided once, here: required members and the optional capabilities it has are
    bound as instance attributes (no forwarding call per step), the rest keep ``EnvBase``'s defaults. Other
    attributes (``action_names``, ``obs_meaning``, ...) are read from the object.
    """

    def __init__(self, env: Any, label: str) -> None:
        """Wrap ``env``; ``label`` names it in errors (``module:Class``)."""
        self.__dict__["_env"] = env
        self._label = label
        for attr, v in _check_attributes(env, label).items():
            setattr(self, attr, v)
        for meth, signature in REQUIRED_METHODS.items():
            fn = getattr(env, meth, None)
            if not callable(fn):
                raise EnvProtocolError(f"env {label} lacks required method {signature}")
            setattr(self, meth, fn)
        caps = set()
        for cap in CAPABILITIES:
            fn = getattr(env, cap, None)
            if callable(fn):
                caps.add(cap)
                setattr(self, cap, self._set_state_dict_only if cap == "set_state" else fn)
        # envs with discrete cells (the gridworld's cell_valid / cell_obs) keep what they had before the protocol
        if "valid_actions_obs" not in caps and "state_index" in caps and callable(getattr(env, "cell_valid", None)):
            caps.add("valid_actions_obs")
            self.valid_actions_obs = self._cell_valid_actions_obs
        if "observe" not in caps and callable(getattr(env, "cell_obs", None)):
            caps.add("observe")
            self.observe = self._cell_observe
        self._capabilities = frozenset(caps)
        self.num_states = getattr(env, "num_states", None)
        self.shortest_path_length = getattr(env, "shortest_path_length", None)
        self.action_names = tuple(getattr(env, "action_names", ()))
        self.obs_meaning = getattr(env, "obs_meaning", None)
        self.deterministic = bool(getattr(env, "deterministic", False))
        self.device = torch.device(getattr(env, "device", "cpu"))

    def __getattr__(self, name: str) -> Any:
        """Attributes the protocol does not define come from the wrapped object."""
        try:
            env = self.__dict__["_env"]
        except KeyError:
            raise AttributeError(name) from None
        return getattr(env, name)

    def __repr__(self) -> str:
        """The wrapped object's repr, marked as adapted."""
        return f"EnvAdapter({self.__dict__['_env']!r})"

    def describe(self) -> str:
        """The wrapped object's class name."""
        return type(self.__dict__["_env"]).__name__

    @property
    def wrapped(self) -> Any:
        """The user's env object."""
        return self.__dict__["_env"]

    def reset(self) -> tuple[Any, torch.Tensor]:
        """The wrapped ``reset`` (bound per instance in ``__init__``)."""
        return self.wrapped.reset()

    def step(self, state: Any, actions: torch.Tensor) -> StepResult:
        """The wrapped ``step`` (bound per instance in ``__init__``)."""
        return self.wrapped.step(state, actions)

    def representative_states(self, count: int) -> torch.Tensor:
        """The wrapped ``representative_states`` (bound per instance in ``__init__``)."""
        return self.wrapped.representative_states(count)

    def _set_state_dict_only(self, d: dict[str, Any], like: Any = None) -> Any:
        """A user env's ``set_state(dict)`` takes the dict only (docs/envs.md)."""
        return self.wrapped.set_state(d)

    def _cell_valid_actions_obs(self, obs: torch.Tensor) -> torch.Tensor:
        """``cell_valid(state_index(obs))``: [..., K] bool."""
        return self.wrapped.cell_valid(self.wrapped.state_index(obs))  # [..., K]

    def _cell_observe(self, state: Any) -> torch.Tensor:
        """``cell_obs(state.cell)``: [A, E, D]."""
        return self.wrapped.cell_obs(state.cell)  # [A, E, D]


def env_label(env: Any) -> str:
    """``module:Class`` of an env object, for messages."""
    return f"{type(env).__module__}:{type(env).__qualname__}"


def check_env(env: Any, name: str | None = None) -> EnvBase:
    """Check an env once, when it is built, and return it as an ``EnvBase``.

    An ``EnvBase`` instance is returned as it is after its required attributes are checked (its required
    methods are abstract, so it cannot exist without them); any other object is wrapped in an adapter that
    binds its required members and the optional capabilities it has. ``name`` labels the env in errors
    (default ``module:Class``). A missing or bad required member raises ``EnvProtocolError`` with one line, e.g.
    ``env tests.my_env:Corridor lacks required method step(state, actions)``.
    """
    label = name or env_label(env)
    if isinstance(env, EnvBase):
        _check_attributes(env, label)
        return env
    return _EnvAdapter(env, label)
