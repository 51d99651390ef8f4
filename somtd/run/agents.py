"""Use a trained run from Python: ``agents = somtd.load("runs/gridworld_...")``.

``load`` reads the run's ``config.yaml`` and ``checkpoint.pt`` (``torch.load(..., weights_only=True)``: no
pickled code runs), rebuilds the population's value function and env and returns ``TrainedAgents``, a sequence
of ``TrainedAgent`` (one per agent of the run)::

    agents = somtd.load(run_dir)
    agent = agents[0]
    agent.value(obs)            # V(s): obs [D] or [M, D], numpy or torch -> float or numpy [M]
    agent.act(obs)              # gridworld: greedy action from the env's own model (see ``TrainedAgent.act``)
    agent.act(obs, next_obs=pred_next_obs)   # one-step runs: you give the predicted next observation per action

What ``act`` needs: TD(0) with a model picks argmax_a r(s, a) + gamma * V(f(s, a)), so it needs the one-step
prediction f(s, a) of every action. For the gridworld the observation (the cell) determines the state, and
``act(obs)`` asks the env's model. For the Khepera (and any env whose observation does not determine its
state) pass ``next_obs`` [K, D] (and ``reward`` [K], ``terminated`` [K], ``valid`` [K] if not 0 / False /
all True) from your own model, or use ``agent.act_state(state)`` with a batched env state of ``agents.env``.

A run trained with a multi-step look-ahead (``agent.lookahead_depth`` or ``agent.lookahead_repeat`` > 1, e.g.
``configs/cartpole.yaml``) acts on the model's tree (``somtd.learners.lookahead``), which one level of successors
cannot give: for it ``q`` and ``act(next_obs=...)`` raise ``ValueError`` (they would silently disagree with the
run's greedy policy); ``act(obs)`` and ``act_state(state)`` go through the learner's own act, tree included.

The shared loader ``load_population`` is what ``somtd-eval`` and ``somtd-export`` use; every problem it finds
raises ``RunLoadError`` with a one-line message.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from somtd.config import (
    Config,
    ConfigError,
    apply_override,
    config_from_dict,
    config_to_dict,
    normalise_config_dict,
    read_yaml,
)
from somtd.learners.td0 import TD0Model
from somtd.population import Population, build_population, solo_configs
from somtd.run.rundir import CheckpointError, read_checkpoint

STRUCTURAL_KEYS = (
    "agents",
    "env.name",
    "agent.learner",
    "agent.value",
    "agent.som.rows",
    "agent.som.cols",
)
"""Keys that ``--set`` may not change when loading a trained run: they change what the checkpoint's tensors
mean or their shapes. (Changes that still change shapes, e.g. another gridworld size with a look-up table, are
caught when the value function is restored.)"""


class RunLoadError(ValueError):
    """A run directory that cannot be loaded; the message is one line naming the file and the problem."""


def check_import(run_dir: Path, data: Any, allow_import: bool) -> None:
    """Refuse a run whose ``env.name`` is ``module:Class`` unless ``allow_import``.

    Loading such a run would import that module, and a downloaded run directory must not run code.

    Raises:
        RunLoadError: one line naming the module.
    """
    env = data.get("env") if isinstance(data, dict) else None
    name = env.get("name") if isinstance(env, dict) else None
    if isinstance(name, str) and ":" in name and not allow_import:
        raise RunLoadError(
            f"{run_dir}: its config names the env {name!r}; loading it would import and run the module "
            f"{name.split(':', 1)[0]!r}: pass --allow-import (somtd.load(..., allow_import=True)) if you trust it"
        )


def read_run_config(
    run_dir: str | Path, overrides: list[str] | tuple[str, ...] = (), allow_import: bool = False
) -> tuple[Config, Config]:
    """(trained config, config with ``overrides`` applied) of a run.

    Structural overrides are refused, and so is a ``module:Class`` env unless ``allow_import``
    (``check_import``).
    """
    run_dir = Path(run_dir)
    path = run_dir / "config.yaml"
    if not run_dir.is_dir():
        raise RunLoadError(f"{run_dir}: no such run directory")
    if not path.is_file():
        raise RunLoadError(f"{run_dir}: no config.yaml (not a run directory)")
    try:
        data = read_yaml(path)
        check_import(run_dir, data, allow_import)
        data = normalise_config_dict(data)  # a 0.1 run's config.yaml is in the old layout
        trained = config_from_dict(data)
        for assignment in overrides:
            key = assignment.split("=", 1)[0].strip()
            if key in STRUCTURAL_KEYS or any(key.startswith(k + ".") for k in STRUCTURAL_KEYS):
                raise RunLoadError(
                    f"--set {key}: cannot change {key} of a trained run (it fixes the checkpoint's tensors); "
                    f"keys that may change include env.gridworld.map, env.khepera.arena, env.max_steps"
                )
            apply_override(data, assignment)
        cfg = config_from_dict(data)
    except ConfigError as exc:
        raise RunLoadError(str(exc)) from None
    return trained, cfg


def read_run_checkpoint(run_dir: str | Path, trained: Config) -> dict[str, Any]:
    """The checkpoint payload of a run, checked against its config (``rundir.read_checkpoint``: safe load)."""
    path = Path(run_dir) / "checkpoint.pt"
    try:
        return read_checkpoint(path, config_to_dict(solo_configs(trained)[0]))
    except CheckpointError as exc:
        raise RunLoadError(str(exc)) from None


@dataclass
class LoadedRun:
    """A rebuilt population with the trained value function restored."""

    run_dir: Path
    trained_config: Config
    config: Config  # with the overrides applied (what the env was built from)
    pop: Population
    payload: dict[str, Any]


def load_population(
    run_dir: str | Path,
    overrides: list[str] | tuple[str, ...] = (),
    seed: int | None = None,
    num_envs: int = 1,
    device: str | torch.device = "cpu",
    allow_import: bool = False,
) -> LoadedRun:
    """Rebuild a run's population and restore its value function from ``checkpoint.pt``.

    The population has ``num_envs`` envs per agent, with env seeds ``seed + k`` if given, else the run's. The
    phase-1 pre-classification and the value sweeps (``agent.planning.sweeps``) are skipped: the checkpoint holds
    the trained prototypes and output weights. A ``module:Class`` env needs ``allow_import``.

    Works while a run still trains there: the checkpoint is replaced by an atomic rename, so it is read whole,
    and nothing is written into the run directory.
    """
    trained, cfg = read_run_config(run_dir, overrides, allow_import)
    payload = read_run_checkpoint(run_dir, trained)
    build = dataclasses.replace(
        cfg,
        seed=cfg.seed if seed is None else seed,
        env=dataclasses.replace(cfg.env, num_envs=num_envs),
        pretrain=dataclasses.replace(cfg.pretrain, epochs=0),
        agent=dataclasses.replace(cfg.agent, planning=dataclasses.replace(cfg.agent.planning, sweeps=0)),
    )
    try:
        pop = build_population(solo_configs(build), device=device)
    except ConfigError as exc:
        raise RunLoadError(str(exc)) from None
    if pop.value is not None:
        try:
            pop.value.load_state_dict({k: v.to(pop.seeds.device) for k, v in payload["value"].items()})
        except (KeyError, ValueError, RuntimeError, AttributeError) as exc:
            msg = str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__
            raise RunLoadError(f"{Path(run_dir) / 'checkpoint.pt'}: value function does not fit: {msg}") from None
    return LoadedRun(run_dir=Path(run_dir), trained_config=trained, config=cfg, pop=pop, payload=payload)


# -- user-facing agents ------------------------------------------------------------------------------------


def _as_tensor(x: Any, device: torch.device) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        return x.detach().to(device=device, dtype=torch.float32)
    return torch.as_tensor(np.asarray(x, dtype=np.float32), device=device)


def _lookahead(learner: Any) -> tuple[int, int]:
    """(``agent.lookahead_depth``, ``agent.lookahead_repeat``) the learner acts on; (1, 1) without a look-ahead."""
    return int(getattr(learner, "lookahead_depth", 1)), int(getattr(learner, "lookahead_repeat", 1))


class TrainedAgent:
    """Agent ``index`` of a loaded run: ``value(obs)``, ``act(obs, ...)`` (see the module docstring)."""

    def __init__(self, agents: TrainedAgents, index: int) -> None:
        self._agents = agents
        self.index = index

    @property
    def gamma(self) -> float:
        """This agent's discount factor gamma."""
        return float(self._agents.pop.learner.gamma[self.index])

    @property
    def seed(self) -> int:
        """This agent's seed (its entry in the population's seeds)."""
        return int(self._agents.pop.seeds[self.index])

    def _values(self, obs: torch.Tensor) -> torch.Tensor:
        a = self._agents
        d = obs.shape[-1]
        flat = obs.reshape(1, -1, d)  # [1, M, D]
        full = flat.expand(a.num_agents, -1, -1).contiguous()  # [A, M, D]
        with torch.no_grad():
            return a.value_fn.value(full)[self.index].reshape(obs.shape[:-1])  # [...]

    def value(self, obs: Any) -> Any:
        """V(obs) for obs [..., D] (numpy or torch). Returns a float for one observation, else numpy [...]."""
        o = _as_tensor(obs, self._agents.device)  # [..., D]
        if o.shape[-1] != self._agents.obs_dim:
            raise ValueError(f"observations must have {self._agents.obs_dim} features, got shape {tuple(o.shape)}")
        v = self._values(o).cpu().numpy()  # [...]
        return float(v) if v.ndim == 0 else v

    def _check_one_level(self, what: str) -> None:
        """Raise ``ValueError`` (one line) if the run acts on a multi-step look-ahead tree (not ``what``)."""
        depth, repeat = _lookahead(self._agents.pop.learner)
        if depth > 1 or repeat > 1:
            raise ValueError(
                f"{what} scores one level of successors, but this run acts on the model's look-ahead tree "
                f"(agent.lookahead_depth {depth}, agent.lookahead_repeat {repeat}): use act(obs) or "
                "act_state(state), which plan on that tree"
            )

    def q(
        self,
        next_obs: Any,
        reward: Any = 0.0,
        terminated: Any = False,
    ) -> np.ndarray:
        """Look-ahead scores r + gamma * V(next) [K] of K predicted successors (V = 0 at terminal ones).

        They come from the learner's own scorer (``TD0Model.score``, what a one-step run acts on).

        Raises:
            ValueError: the run's learner has no model look-ahead, or the run acts on a multi-step tree
                (``agent.lookahead_depth`` or ``agent.lookahead_repeat`` > 1), whose scores these are not: use
                ``act(obs)`` or ``act_state(state)`` there.
        """
        a = self._agents
        learner = a.pop.learner
        if not isinstance(learner, TD0Model):
            raise ValueError(f"q() scores model look-aheads; this run's learner is {a.config.agent.learner}")
        self._check_one_level("q()")
        nxt = _as_tensor(next_obs, a.device)  # [K, D]
        k, d = nxt.shape  # K, D
        rew = _as_tensor(np.broadcast_to(np.asarray(reward, dtype=np.float32), (k,)).copy(), a.device)  # [K]
        term = torch.as_tensor(np.broadcast_to(np.asarray(terminated, dtype=bool), (k,)).copy(), device=a.device)
        with torch.no_grad():
            q = learner.score(
                nxt.view(1, 1, k, d).expand(a.num_agents, 1, k, d).contiguous(),  # [A, 1, K, D]
                rew.view(1, 1, k).expand(a.num_agents, 1, k),  # [A, 1, K]
                term.view(1, 1, k).expand(a.num_agents, 1, k),  # [A, 1, K]
            )  # [A, 1, K]
        return q[self.index, 0].cpu().numpy().astype(np.float64)  # [K]

    def act(
        self,
        obs: Any = None,
        next_obs: Any = None,
        reward: Any = None,
        terminated: Any = None,
        valid: Any = None,
    ) -> int | np.ndarray:
        """Greedy action: argmax over valid actions of r + gamma * V(next), ties to the lowest index.

        This is the training loop's greedy choice. One observation ``obs`` [D] gives an int; a batch [M, D]
        gives actions [M] (numpy).

        With ``next_obs`` [K, D] given, it scores those predicted successors (``reward`` [K] default 0,
        ``terminated`` [K] default False, ``valid`` [K] default all): ``q``, so a run that acts on a multi-step
        look-ahead tree (``agent.lookahead_depth`` or ``agent.lookahead_repeat`` > 1) refuses it with a
        ``ValueError`` rather than act otherwise than its greedy policy. Without it, the env must be able to
        rebuild its state from ``obs`` (``state_from_obs``): the gridworld does, from the cell; the Khepera
        does not (its readings do not determine its pose), so pass ``next_obs`` or use ``act_state``.
        """
        if next_obs is None:
            if obs is None:
                raise ValueError("act needs obs (gridworld) or next_obs [K, D] (any env)")
            o = _as_tensor(obs, self._agents.device)  # [D] or [M, D]
            actions = self.act_state(self._agents.state_from_obs(o))  # [M]
            return int(actions[0]) if o.dim() == 1 else actions
        self._check_one_level("act(next_obs=...)")
        q = self.q(next_obs, 0.0 if reward is None else reward, False if terminated is None else terminated)
        ok = np.ones(q.shape, dtype=bool) if valid is None else np.broadcast_to(np.asarray(valid, dtype=bool), q.shape)
        return int(np.argmax(np.where(ok, q, -np.inf)))

    def act_state(self, state: Any) -> np.ndarray:
        """Greedy actions [E] for a batched state of ``agents.env`` (the env's model gives the look-ahead)."""
        a = self._agents
        with torch.no_grad():
            actions = a.pop.learner.act(a.env, state, None, 0, greedy=True)  # [A, E]
        return actions[self.index].cpu().numpy()

    def __repr__(self) -> str:
        return f"TrainedAgent(index={self.index}, seed={self.seed}, run={str(self._agents.run_dir)!r})"


class TrainedAgents:
    """All agents of a run: ``len``, indexing (``TrainedAgent``), iteration; ``value`` batched over agents.

    Attributes: ``config`` (resolved, with overrides), ``env`` (the batched env, one world per agent),
    ``value_fn`` (the restored ``SomValueMap`` / ``TableValue``), ``pop`` (the whole population).
    """

    def __init__(self, loaded: LoadedRun) -> None:
        self.run_dir = loaded.run_dir
        self.config = loaded.config
        self.pop = loaded.pop
        self.env = loaded.pop.env
        self.value_fn = loaded.pop.value
        if self.value_fn is None:
            raise RunLoadError(f"{loaded.run_dir}: the run used the random policy and learned no value function")
        self.device = loaded.pop.seeds.device
        self.obs_dim = int(self.env.obs_dim)
        self.num_agents = loaded.pop.num_agents

    def __len__(self) -> int:
        return self.num_agents

    def __getitem__(self, k: int) -> TrainedAgent:
        if not -self.num_agents <= k < self.num_agents:
            raise IndexError(f"agent {k} out of range (the run has {self.num_agents})")
        return TrainedAgent(self, k % self.num_agents)

    def __iter__(self) -> Iterator[TrainedAgent]:
        return (self[k] for k in range(self.num_agents))

    def value(self, obs: Any) -> np.ndarray:
        """V for obs [A, M, D] (agent a's observations in row a): numpy [A, M]."""
        o = _as_tensor(obs, self.device)  # [A, M, D]
        with torch.no_grad():
            return self.value_fn.value(o).cpu().numpy()  # [A, M]

    def state_from_obs(self, obs: Any) -> Any:
        """A batched env state [A, M] at observations ``obs`` [M, D] (or [D]; every agent in the same states)."""
        o = _as_tensor(obs, self.device).reshape(-1, self.obs_dim)  # [M, D]
        if o.shape[0] > 1 and self.env.supports("states_from_obs"):  # the classic envs' state_from_obs takes one
            return self.env.states_from_obs(o.expand(self.num_agents, -1, -1))  # [A, M] from [A, M, D]
        if self.env.supports("state_from_obs"):  # one observation goes as [D], as envs written for 0.1 expect
            return self.env.state_from_obs(o[0] if o.shape[0] == 1 else o)
        if max(_lookahead(self.pop.learner)) > 1:  # act(next_obs=) refuses such a run
            raise ValueError(
                f"{type(self.env).__name__}: an observation does not determine the state; this run acts on the "
                "model's look-ahead tree, so pass a batched state of agents.env to act_state(state)"
            )
        raise ValueError(
            f"{type(self.env).__name__}: an observation does not determine the state; pass next_obs [K, D] "
            "(the predicted next observation of each action) to act, or use act_state(state)"
        )

    def __repr__(self) -> str:
        return f"TrainedAgents({self.num_agents} agents, run={str(self.run_dir)!r})"


def load(
    run_dir: str | Path,
    overrides: list[str] | tuple[str, ...] = (),
    device: str | torch.device = "cpu",
    allow_import: bool = False,
) -> TrainedAgents:
    """Load the trained agents of ``run_dir``.

    ``overrides`` are ``key=value`` strings as for ``--set``, e.g. ``["env.map=open17"]`` to act on another map.

    Raises:
        RunLoadError: with a one-line message.
    """
    return TrainedAgents(load_population(run_dir, overrides, num_envs=1, device=device, allow_import=allow_import))


__all__ = [
    "STRUCTURAL_KEYS",
    "check_import",
    "LoadedRun",
    "RunLoadError",
    "TrainedAgent",
    "TrainedAgents",
    "load",
    "load_population",
    "read_run_checkpoint",
    "read_run_config",
]
