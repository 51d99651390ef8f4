"""What the native classic-control envs share: batched float64 state, auto-reset by mask, model, scaling.

A subclass (``MountainCar``, ``CartPole``, ``Acrobot``) supplies the physics as broadcasting tensor functions
(``_dynamics``, ``_terminal``, ``_reward``, ``_raw_obs``) plus its bounds; ``ClassicControlEnv`` turns them into
the ``EnvBase`` protocol: ``reset``, ``step`` (auto-reset by mask, ``next_obs`` before the reset), ``model``
(the same ``_dynamics`` applied to every action, so it predicts ``step`` exactly), ``model_states`` (those
successors as a state of E*K envs per agent, row ``e * K + k``: what a multi-step look-ahead,
``agent.lookahead_depth``, feeds back to ``model``), ``observe``, ``state_from_obs``, its batched
``states_from_obs`` and ``representative_states``.

State and observations
----------------------
``ClassicState.s`` is the physical state in float64, in Gymnasium's units and order (``state`` of the
Gymnasium env, e.g. ``(x, x_dot, theta, theta_dot)`` for CartPole). ``raw_obs(state)`` is Gymnasium's own
observation (float32, unscaled); the agent's observation is ``raw_obs`` mapped linearly from the env's fixed
``OBS_LOW``/``OBS_HIGH`` onto [0, 1] and clipped there (computed in float64, stored as float32).

Randomness (``somtd.rng``)
--------------------------
Start states use ``STREAM_RESET``; element ``[a, e, j]`` of the draw for an env's ``n``-th episode has counter
``n * 2**24 + e`` and index ``j``, so it depends only on ``(seeds[a], e, n)``: not on the other agents, and
not on ``E`` (env e of a run with E = 4 is env e of a run with E = 16). Each value takes 53 random bits
(``uniform64``), like Gymnasium's float64 ``np_random.uniform``. ``representative_states`` draws from
``STREAM_SAMPLE`` (uniform states, counter 0; rollout actions, counter ``1 + t``; the subsample, counter
``2**40``) and its rollouts count their episodes from ``ROLLOUT_EPISODE_OFFSET``, so they never reuse a
training start state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import torch

from somtd.envs import sampling
from somtd.envs.base import EnvBase, ModelPrediction, StepResult
from somtd.rng import STREAM_RESET, STREAM_SAMPLE, random_bits

ENV_INDEX_BITS = 24
"""Bits of the env index in a start-state counter: ``counter = episode * 2**24 + e`` (so E < 2**24)."""
ROLLOUT_EPISODE_OFFSET = 1 << 30
"""Episode numbers of the representative-state rollouts start here (training episodes never get this far)."""
DEFAULT_UNIFORM_FRACTION = 0.5
"""Share of ``representative_states`` drawn uniformly over the state bounds (the rest: random-policy rollouts)."""


def uniform64(seeds: torch.Tensor, stream: int, counter: int | torch.Tensor, shape: tuple[int, ...]) -> torch.Tensor:
    """Uniform float64 in [0, 1) of shape ``[A, *shape]`` with 53 random bits (two 32-bit draws per value).

    ``seeds`` [A] int64, ``counter`` an int or an int tensor broadcastable to ``[A, *shape, 2]``; like
    ``somtd.rng.uniform``, element ``[a, i...]`` depends only on ``(seeds[a], stream, counter, i)``.
    """
    if isinstance(counter, torch.Tensor):
        counter = counter.unsqueeze(-1)  # [A, ..., 1]
    bits = random_bits(seeds, stream, counter, (*shape, 2))  # [A, *shape, 2]
    hi = bits[..., 0] >> 5  # [A, *shape]: 27 bits
    lo = bits[..., 1] >> 6  # [A, *shape]: 26 bits
    return (hi * (1 << 26) + lo).to(torch.float64) * (1.0 / (1 << 53))  # [A, *shape]


@dataclass
class ClassicState:
    """Batched state of a classic-control env (a dataclass of tensors: checkpointed field by field)."""

    s: torch.Tensor
    """[A, E, n] float64 physical state in Gymnasium's units and order."""
    t: torch.Tensor
    """[A, E] long: steps taken in the current episode."""
    episode: torch.Tensor
    """[A, E] long: episodes started in this env before the current one (keys its start-state draw)."""


class ClassicControlEnv(EnvBase):
    """Base of the native batched classic-control envs (A agents x E envs, pure torch, float64 state).

    Args:
        num_agents: A, independent agents (one seed each).
        num_envs: E, envs per agent.
        max_steps: Episode cap (truncation); None: Gymnasium's ``max_episode_steps`` (``default_max_steps``).
        seeds: [A] int64, agent a's random draws depend only on ``seeds[a]``.
        device: Where the tensors live.
        uniform_fraction: Share of ``representative_states`` drawn uniformly over ``STATE_LOW``/``STATE_HIGH``;
            the rest are observations of random-policy rollouts.
        episode_offset: First episode number of every env (the rollouts of ``representative_states`` use
            ``ROLLOUT_EPISODE_OFFSET``).
    """

    gym_id: ClassVar[str] = ""
    """The Gymnasium id this env reproduces."""
    default_max_steps: ClassVar[int] = 1
    """Gymnasium's ``max_episode_steps`` for ``gym_id``."""
    reward_threshold: ClassVar[float | None] = None
    """Gymnasium's ``reward_threshold`` for ``gym_id`` (the mean return over 100 episodes that counts as solved)."""
    state_dim: ClassVar[int] = 1
    """n, the length of the physical state."""
    START_LOW: ClassVar[tuple[float, ...]] = ()
    """Start states are uniform between ``START_LOW`` and ``START_HIGH`` (per state component)."""
    START_HIGH: ClassVar[tuple[float, ...]] = ()
    """See ``START_LOW``."""
    STATE_LOW: ClassVar[tuple[float, ...]] = ()
    """Box of the uniform part of ``representative_states`` (per state component)."""
    STATE_HIGH: ClassVar[tuple[float, ...]] = ()
    """See ``STATE_LOW``."""
    OBS_LOW: ClassVar[tuple[float, ...]] = ()
    """Raw observation values mapped to 0 (per feature)."""
    OBS_HIGH: ClassVar[tuple[float, ...]] = ()
    """Raw observation values mapped to 1 (per feature)."""
    START_FLOAT32: ClassVar[bool] = False
    """Round start states to float32 (Gymnasium's Acrobot does)."""

    def __init__(
        self,
        num_agents: int,
        num_envs: int,
        max_steps: int | None,
        seeds: torch.Tensor,
        device: str | torch.device = "cpu",
        uniform_fraction: float = DEFAULT_UNIFORM_FRACTION,
        episode_offset: int = 0,
    ) -> None:
        if max_steps is None:
            max_steps = self.default_max_steps
        if num_agents < 1 or num_envs < 1 or max_steps < 1:
            raise ValueError(f"need num_agents, num_envs, max_steps >= 1, got {num_agents}, {num_envs}, {max_steps}")
        if num_envs >= 1 << ENV_INDEX_BITS:
            raise ValueError(f"num_envs must be < 2**{ENV_INDEX_BITS}, got {num_envs}")
        if not 0.0 <= float(uniform_fraction) <= 1.0:
            raise ValueError(f"uniform_fraction must be in [0, 1], got {uniform_fraction!r}")
        self.device = torch.device(device)
        seeds = torch.as_tensor(seeds, dtype=torch.int64, device=self.device)  # [A]
        if seeds.shape != (num_agents,):
            raise ValueError(f"seeds must have shape [{num_agents}], got {list(seeds.shape)}")
        self.num_agents = int(num_agents)
        self.num_envs = int(num_envs)
        self.max_steps = int(max_steps)
        self.seeds = seeds  # [A]
        self.uniform_fraction = float(uniform_fraction)
        self.episode_offset = int(episode_offset)
        f64 = {"dtype": torch.float64, "device": self.device}
        self._start_low = torch.tensor(self.START_LOW, **f64)  # [n]
        self._start_span = torch.tensor(self.START_HIGH, **f64) - self._start_low  # [n]
        self._state_low = torch.tensor(self.STATE_LOW, **f64)  # [n]
        self._state_span = torch.tensor(self.STATE_HIGH, **f64) - self._state_low  # [n]
        self._obs_low = torch.tensor(self.OBS_LOW, **f64)  # [D]
        self._obs_inv_span = 1.0 / (torch.tensor(self.OBS_HIGH, **f64) - self._obs_low)  # [D]
        self._actions = torch.arange(self.num_actions, device=self.device)  # [K]
        self._env_index = torch.arange(self.num_envs, device=self.device).expand(self.num_agents, -1)  # [A, E]
        self._agent_index = torch.arange(self.num_agents, device=self.device)  # [A]

    # --- physics: what a subclass provides (every function broadcasts over leading dims) -------------------
    # States travel as tuples of n component tensors [...] (contiguous: the state tensor is stored
    # component-major, see ``pack``), observations as tuples of D component tensors.

    def _dynamics(self, s: tuple[torch.Tensor, ...], actions: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """Successor state components (n x [...] float64) of states (n x [...]) under actions [...] long."""
        raise NotImplementedError

    def _terminal(self, s: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """[...] bool: the states (n x [...] float64) are terminal."""
        raise NotImplementedError

    def _reward(self, terminated: torch.Tensor) -> torch.Tensor:
        """[...] float32 reward of a step whose successor is ``terminated`` [...] bool (or not)."""
        raise NotImplementedError

    def _raw_obs(self, s: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, ...]:
        """Gymnasium's observation (D x [...] float64, before its float32 cast) of states (n x [...])."""
        return s

    def _raw_cm(self, s: tuple[torch.Tensor, ...], packed: torch.Tensor) -> torch.Tensor:
        """Raw observations component-major [D, ...] float64 of states ``s`` (n x [...]), ``packed`` [n, ...].

        Default: the observation is the state (``packed`` itself).
        """
        return packed  # [D, ...]

    def _state_from_raw(self, raw: torch.Tensor) -> torch.Tensor:
        """States [..., n] float64 whose raw observation is ``raw`` [..., D] (inverse of ``_raw_obs``)."""
        return raw  # [..., n]

    # --- helpers ------------------------------------------------------------------------------------------

    @staticmethod
    def pack(components: tuple[torch.Tensor, ...] | list[torch.Tensor]) -> torch.Tensor:
        """Stack n component tensors [...] into a state tensor [..., n] stored component-major.

        The result is a permuted view of an [n, ...] tensor, so ``unbind(-1)`` gives contiguous components
        (the elementwise physics runs on contiguous memory); it indexes like any [..., n] tensor.
        """
        stacked = torch.stack(tuple(components), dim=0)  # [n, ...]
        return stacked.movedim(0, -1)  # [..., n]

    def _scaled_cm(self, raw: torch.Tensor, out: torch.Tensor | None = None) -> torch.Tensor:
        """Agent observations float32 in [0, 1] of component-major raw observations ``raw`` [D, ...] float64.

        The arithmetic runs on the component-major layout (the D bounds broadcast over the outer dim, so
        every inner loop is long and contiguous) and one converting copy writes it into ``out``, a
        contiguous float32 [..., D] (allocated when None) or any view of shape [..., D]; returns ``out``.
        """
        lead = raw.shape[1:]
        bshape = (raw.shape[0],) + (1,) * len(lead)  # (D, 1, ...)
        y = torch.sub(raw, self._obs_low.view(bshape)).mul_(self._obs_inv_span.view(bshape)).clamp_(0.0, 1.0)
        if out is None:
            out = torch.empty((*lead, raw.shape[0]), dtype=torch.float32, device=raw.device)  # [..., D]
        out.movedim(-1, 0).copy_(y)  # [D, ...] view of out
        return out  # [..., D]

    def scale(self, raw: torch.Tensor) -> torch.Tensor:
        """Agent observations [..., D] float32 in [0, 1] of raw (Gymnasium) observations [..., D]."""
        return self._scaled_cm(raw.to(torch.float64).movedim(-1, 0))  # [..., D]

    def _observe_s(self, s: torch.Tensor) -> torch.Tensor:
        """Agent observations [..., D] of states [..., n] (any layout)."""
        comps = s.unbind(-1)  # n x [...]
        return self._scaled_cm(self._raw_cm(comps, s.movedim(-1, 0)))  # [..., D]

    def unscale(self, obs: torch.Tensor) -> torch.Tensor:
        """Raw observations [..., D] float64 of agent observations [..., D] (inverse of ``scale`` in bounds)."""
        return obs.to(torch.float64) / self._obs_inv_span + self._obs_low  # [..., D]

    def raw_obs(self, state: ClassicState) -> torch.Tensor:
        """Gymnasium's observation [A, E, D] float32 (unscaled) of a state."""
        comps = state.s.unbind(-1)  # n x [A, E]
        return self._raw_cm(comps, state.s.movedim(-1, 0)).movedim(0, -1).to(torch.float32)  # [A, E, D]

    def successor(self, s: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Successor states [..., n] float64 of states [..., n] under actions [...] (no reset, no clock)."""
        return self.pack(self._dynamics(s.unbind(-1), actions))  # [..., n]

    def start_states(self, agent: torch.Tensor, env: torch.Tensor, episode: torch.Tensor) -> torch.Tensor:
        """Start states [N, n] float64 for (agent [N], env [N], episode number [N]) triples, all long."""
        counter = (episode << ENV_INDEX_BITS) + env  # [N]
        u = uniform64(self.seeds[agent], STREAM_RESET, counter.view(-1, 1), (self.state_dim,))  # [N, n]
        s = self._start_low + self._start_span * u  # [N, n]
        if self.START_FLOAT32:
            s = s.to(torch.float32).to(torch.float64)  # [N, n]
        return s  # [N, n]

    def state_at(self, s: torch.Tensor, t: torch.Tensor | None = None) -> ClassicState:
        """A state at physical states ``s`` [A, E, n] (``t`` [A, E] defaults to 0, episode numbers to 0)."""
        s = torch.as_tensor(s, dtype=torch.float64, device=self.device)  # [A, E, n]
        zeros = torch.zeros(s.shape[:-1], dtype=torch.int64, device=self.device)  # [A, E]
        t = zeros if t is None else torch.as_tensor(t, dtype=torch.int64, device=self.device)  # [A, E]
        return ClassicState(s=self.pack(s.unbind(-1)), t=t, episode=zeros.clone())

    # --- EnvBase ------------------------------------------------------------------------------------------

    def reset(self) -> tuple[ClassicState, torch.Tensor]:
        """Every env at the start of its first episode (number ``episode_offset``): (state, obs [A, E, D])."""
        shape = (self.num_agents, self.num_envs)
        episode = torch.full(shape, self.episode_offset, dtype=torch.int64, device=self.device)  # [A, E]
        agent = self._agent_index.view(-1, 1).expand(shape)  # [A, E]
        s = self.start_states(agent.reshape(-1), self._env_index.reshape(-1), episode.reshape(-1))  # [A*E, n]
        state = ClassicState(
            s=self.pack(s.view(*shape, self.state_dim).unbind(-1)), t=torch.zeros_like(episode), episode=episode
        )
        return state, self.observe(state)  # [A, E, D]

    def step(self, state: ClassicState, actions: torch.Tensor) -> StepResult:
        """Advance every env by ``actions`` [A, E] long (not range-checked: hot path); finished envs restart.

        ``info["t"]`` [A, E] long is the episode's step count after this step and before any reset (the
        episode length for finished envs).
        """
        comps = self._dynamics(state.s.unbind(-1), actions)  # n x [A, E]
        terminated = self._terminal(comps)  # [A, E]
        t = state.t + 1  # [A, E]
        truncated = (t >= self.max_steps) & ~terminated  # [A, E]
        done = terminated | truncated  # [A, E]
        packed = torch.stack(comps, dim=0)  # [n, A, E]
        next_obs = self._scaled_cm(self._raw_cm(comps, packed))  # [A, E, D]
        reward = self._reward(terminated)  # [A, E]
        flat = done.view(-1).nonzero().squeeze(1)  # [N] indices a * E + e of the finished envs
        if flat.numel() == 0:
            new = ClassicState(s=packed.movedim(0, -1), t=t, episode=state.episode)
            return StepResult(new, next_obs.clone(), next_obs, reward, terminated, truncated, {"t": t})
        episode = state.episode + done  # [A, E]
        s_start = self.start_states(flat // self.num_envs, flat % self.num_envs, episode.view(-1)[flat])  # [N, n]
        packed.view(self.state_dim, -1).index_copy_(1, flat, s_start.t())  # [n, A*E]
        obs = next_obs.clone()  # [A, E, D]
        obs.view(-1, self.obs_dim).index_copy_(0, flat, self._observe_s(s_start))  # [A*E, D]
        new = ClassicState(s=packed.movedim(0, -1), t=t.masked_fill(done, 0), episode=episode)
        return StepResult(new, obs, next_obs, reward, terminated, truncated, {"t": t})

    def model(self, state: ClassicState) -> ModelPrediction:
        """The successor of every action from the env's own integrator: what ``step`` would do (bit for bit).

        Computed action-major ([K, A, E]: the K copies of a state component broadcast over the outer dim),
        then written into contiguous [A, E, K(, D)] tensors.
        """
        a_n, e_n = state.s.shape[:-1]
        k_n = self.num_actions
        comps = tuple(c.unsqueeze(0).expand(k_n, a_n, e_n) for c in state.s.unbind(-1))  # n x [K, A, E]
        nxt = self._dynamics(comps, self._actions.view(k_n, 1, 1))  # n x [K, A, E]
        terminated = self._terminal(nxt)  # [K, A, E]
        next_obs = torch.empty((a_n, e_n, k_n, self.obs_dim), dtype=torch.float32, device=self.device)
        self._scaled_cm(self._raw_cm(nxt, torch.stack(nxt, dim=0)), out=next_obs.permute(2, 0, 1, 3))
        term = torch.empty((a_n, e_n, k_n), dtype=torch.bool, device=self.device)  # [A, E, K]
        term.permute(2, 0, 1).copy_(terminated)  # [K, A, E] view
        reward = torch.empty((a_n, e_n, k_n), dtype=torch.float32, device=self.device)  # [A, E, K]
        reward.permute(2, 0, 1).copy_(self._reward(terminated))  # [K, A, E] view
        return ModelPrediction(
            next_obs=next_obs,  # [A, E, K, D]
            reward=reward,  # [A, E, K]
            terminated=term,  # [A, E, K]
            valid=torch.ones((a_n, e_n, k_n), dtype=torch.bool, device=self.device),  # [A, E, K]
        )

    def model_states(self, state: ClassicState) -> ClassicState:
        """The successor of every action as one state of E*K envs per agent: row ``e * K + k``, action ``k``.

        The same action-major integration as ``model`` (the same floats: ``observe`` of the result is
        ``model(state).next_obs``), no reset, each env's clock ``t`` and episode number repeated K times.
        """
        a_n, e_n = state.s.shape[:-1]
        k_n = self.num_actions
        comps = tuple(c.unsqueeze(0).expand(k_n, a_n, e_n) for c in state.s.unbind(-1))  # n x [K, A, E]
        nxt = self._dynamics(comps, self._actions.view(k_n, 1, 1))  # n x [K, A, E]
        s = torch.stack(nxt, dim=0).permute(0, 2, 3, 1).reshape(self.state_dim, a_n, e_n * k_n)  # [n, A, E*K]
        t = state.t.repeat_interleave(k_n, dim=1)  # [A, E*K]
        episode = state.episode.repeat_interleave(k_n, dim=1)  # [A, E*K]
        return ClassicState(s=s.movedim(0, -1), t=t, episode=episode)  # s [A, E*K, n], component-major

    def model_step(self, state: ClassicState, actions: torch.Tensor) -> tuple[ModelPrediction, ClassicState]:
        """The successor of each env under its own action ``actions`` [A, E] long: ([A, E, 1(, D)], state [A, E]).

        The same ``_dynamics`` arithmetic as ``model_states`` (elementwise, so the same floats as its row for
        that action and as ``model``'s column), one successor per env; no reset, clock and episode kept.
        """
        a_n, e_n = state.s.shape[:-1]
        nxt = self._dynamics(state.s.unbind(-1), actions)  # n x [A, E]
        terminated = self._terminal(nxt)  # [A, E]
        packed = torch.stack(nxt, dim=0)  # [n, A, E]
        next_obs = self._scaled_cm(self._raw_cm(nxt, packed))  # [A, E, D]
        pred = ModelPrediction(
            next_obs=next_obs.view(a_n, e_n, 1, self.obs_dim),  # [A, E, 1, D]
            reward=self._reward(terminated).view(a_n, e_n, 1),  # [A, E, 1]
            terminated=terminated.view(a_n, e_n, 1),  # [A, E, 1]
            valid=torch.ones((a_n, e_n, 1), dtype=torch.bool, device=self.device),  # [A, E, 1]
        )
        return pred, ClassicState(s=packed.movedim(0, -1), t=state.t, episode=state.episode)  # s [A, E, n]

    def observe(self, state: ClassicState) -> torch.Tensor:
        """Agent observations [A, E, D] float32 in [0, 1] of a state."""
        return self._observe_s(state.s)  # [A, E, D]

    def state_from_obs(self, obs: torch.Tensor) -> ClassicState:
        """A state [A, 1] (every agent alike) whose observation is ``obs`` [D] (to float32 precision)."""
        o = torch.as_tensor(obs, dtype=torch.float32, device=self.device).reshape(-1)  # [D]
        s = self._state_from_raw(self.unscale(o))  # [n]
        return self.state_at(s.expand(self.num_agents, 1, self.state_dim))  # [A, 1]

    def states_from_obs(self, obs: torch.Tensor) -> ClassicState:
        """States [A, M] whose observations are ``obs`` [A, M, D] (to float32 precision), clocks and episodes 0."""
        o = torch.as_tensor(obs, dtype=torch.float32, device=self.device)  # [A, M, D]
        return self.state_at(self._state_from_raw(self.unscale(o)))  # [A, M]

    def representative_states(self, count: int) -> torch.Tensor:
        """[A, count, D] observations: ``uniform_fraction`` uniform over the state box, the rest rollouts.

        The uniform part draws physical states uniformly between ``STATE_LOW`` and ``STATE_HIGH`` and observes
        them (so Acrobot's (cos, sin) pairs stay on the circle); the rollout part is a uniform subsample of the
        observations of random-policy episodes (``sampling.rollout_observations``) of a sibling env. Agent a's
        sample depends only on ``seeds[a]``.
        """
        n_uni, n_roll = sampling.split_count(count, self.uniform_fraction)
        parts = []
        if n_uni:
            u = uniform64(self.seeds, STREAM_SAMPLE, 0, (n_uni, self.state_dim))  # [A, M1, n]
            parts.append(self._observe_s(self._state_low + self._state_span * u))  # [A, M1, D]
        if n_roll:
            sibling = type(self)(
                self.num_agents,
                sampling.rollout_envs(n_roll, self.max_steps),
                self.max_steps,
                self.seeds,
                self.device,
                episode_offset=ROLLOUT_EPISODE_OFFSET,
            )
            parts.append(sampling.rollout_observations(sibling, n_roll, self.seeds, self.max_steps))  # [A, M2, D]
        return torch.cat(parts, dim=1)  # [A, M, D]

    def describe(self) -> str:
        """The env's name in messages: its class and the Gymnasium id it reproduces."""
        return f"{type(self).__name__} ({self.gym_id})"

    def __repr__(self) -> str:
        """Class, A, E and the episode cap."""
        return f"{type(self).__name__}(A={self.num_agents}, E={self.num_envs}, max_steps={self.max_steps})"


def angle_wrap(x: torch.Tensor, low: float, high: float, passes: int = 4) -> torch.Tensor:
    """Gymnasium's ``wrap``: add or subtract ``high - low`` until ``x`` [...] is in [low, high] (same rounding).

    Gymnasium loops while out of range; here ``passes`` masked passes per side, enough for any step of
    Acrobot (its velocities are bounded).
    """
    diff = high - low
    for _ in range(passes):
        x = torch.where(x > high, x - diff, x)  # [...]
    for _ in range(passes):
        x = torch.where(x < low, x + diff, x)  # [...]
    return x  # [...]


PI = math.pi
"""``math.pi`` (``numpy.pi`` is the same double)."""
