"""``GymEnv``: any Gymnasium env with Discrete actions as a batched ``EnvBase`` (``env.name: gym:<ID>``).

One Gymnasium vector env of E copies per agent: agent k's vector env is seeded from ``seeds[k]`` alone, so its
episodes never depend on the other agents and a population member equals its solo run. Sub-env i of agent k
is reset with seed ``splitmix64(seeds[k] * 2**20 + i) mod 2**63`` (distinct seeds per env, no overlap
between agents k, k+1 as plain ``seed + i`` would give); later episodes continue each sub-env's own
``np_random``, as Gymnasium's autoreset does.

Autoreset: the vector env runs in Gymnasium's ``SAME_STEP`` mode, where a finished sub-env is reset inside the
step that finished it and the episode's final observation is in ``info["final_obs"]``: ``StepResult.next_obs``
is that final observation (what the TD target bootstraps from) and ``obs`` the reset one, so there is no
phantom transition. ``vectorization="vector_entry_point"`` uses the env's own vector env instead when it
supports ``SAME_STEP``; one that auto-resets in ``NEXT_STEP`` mode only (e.g. ``CartPoleVectorEnv``) is refused,
since the reset observation would come one step late, with a phantom transition in between.

Observations:

- ``Box`` (any shape, flattened to D): each feature mapped linearly from its bounds to [0, 1] and clipped.
  A feature with an infinite bound (or one beyond +-1e30, e.g. float32 max) is standardised by running
  statistics instead: ``0.5 + (x - mean) / (6 std)`` clipped to [0, 1] (+-3 std span [0, 1]), with the mean
  and variance of all of that agent's raw observations so far (reset and step observations, and the
  rollouts of ``representative_states``, which seed them). The statistics are per agent (population =
  solo) and part of the env object, not of its state; they take in the first observations and the successor
  observation of every step.
- ``Discrete(n)``: one-hot, D = n (for SOMs), with ``num_states = n`` and ``state_index`` (the argmax) for
  ``agent.value: table``.

Anything else (continuous actions, Dict, Tuple, MultiDiscrete observations, ...) raises ``EnvProtocolError``
with one line. There is no ``model`` (model-free learners only). The env is stateful (the Gymnasium envs hold
their state): ``step`` ignores the state it is given beyond its step counter, and resuming a checkpoint starts
fresh episodes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from somtd.envs import sampling
from somtd.envs.base import EnvBase, EnvProtocolError, StepResult
from somtd.rng import splitmix64

UNBOUNDED = 1e30
"""A Box bound at or beyond this magnitude counts as infinite (running statistics scale that feature)."""
STD_SPAN = 6.0
"""Standardised features: ``0.5 + (x - mean) / (STD_SPAN * std)``, so +-3 std span [0, 1]."""
VECTORIZATION = ("sync", "vector_entry_point")
"""Values of the ``vectorization`` option."""


def env_seed(seed: int, index: int) -> int:
    """The reset seed of sub-env ``index`` of the agent whose seed is ``seed`` (a non-negative int < 2**63)."""
    return splitmix64(((int(seed) << 20) + index) & ((1 << 64) - 1)) >> 1


@dataclass
class GymState:
    """Step counters of the adapted envs (the physical state lives inside the Gymnasium envs)."""

    t: torch.Tensor
    """[A, E] long: steps taken in the current episode."""


class _RunningStats:
    """Per-agent running mean and variance of some features (Chan et al.'s parallel update), float64 NumPy."""

    def __init__(self, num_agents: int, dim: int) -> None:
        self.count = np.zeros(num_agents)  # [A]
        self.mean = np.zeros((num_agents, dim))  # [A, F]
        self.m2 = np.zeros((num_agents, dim))  # [A, F]

    def update(self, x: np.ndarray) -> None:
        """Add samples ``x`` [A, M, F]."""
        m = x.shape[1]
        if m == 0:
            return
        b_mean = x.mean(axis=1)  # [A, F]
        b_m2 = ((x - b_mean[:, None]) ** 2).sum(axis=1)  # [A, F]
        n = self.count[:, None]  # [A, 1]
        tot = n + m  # [A, 1]
        delta = b_mean - self.mean  # [A, F]
        self.mean = self.mean + delta * (m / tot)  # [A, F]
        self.m2 = self.m2 + b_m2 + delta**2 * (n * m / tot)  # [A, F]
        self.count = self.count + m  # [A]

    def std(self) -> np.ndarray:
        """[A, F] standard deviations (1 before any sample, never below 1e-8)."""
        var = np.where(self.count[:, None] > 1, self.m2 / np.maximum(self.count[:, None] - 1, 1), 1.0)  # [A, F]
        return np.sqrt(np.maximum(var, 1e-16))  # [A, F]


def _space_error(env_id: str, what: str) -> EnvProtocolError:
    return EnvProtocolError(f"gym:{env_id}: {what}")


class GymEnv(EnvBase):
    """A Gymnasium env id as a batched ``EnvBase``: A agents x E copies (see the module docstring).

    Args:
        env_id: Gymnasium id (``CartPole-v1``, ``module:Id-v0`` imports the module first).
        num_agents: A.
        num_envs: E, copies per agent (one vector env per agent).
        max_steps: Episode cap, passed to ``gymnasium.make`` as ``max_episode_steps``; None: the spec's.
        seeds: [A] int64, agent k's envs are seeded from ``seeds[k]`` only.
        device: Where the returned tensors live (the Gymnasium envs run on the CPU).
        kwargs: Keyword arguments of ``gymnasium.make`` (``env.gym.kwargs``).
        vectorization: ``sync`` (``SyncVectorEnv`` of E ``gymnasium.make`` copies) or ``vector_entry_point``.
        uniform_fraction: Share of ``representative_states`` drawn uniformly over the observation bounds.
        seed_offset: Added to every seed (the representative-state rollouts use fresh envs with an offset).
    """

    kind = "gym"
    _keep_raw = False

    def __init__(
        self,
        env_id: str,
        num_agents: int,
        num_envs: int,
        max_steps: int | None,
        seeds: torch.Tensor,
        device: str | torch.device = "cpu",
        kwargs: dict[str, Any] | None = None,
        vectorization: str = "sync",
        uniform_fraction: float = 0.5,
        seed_offset: int = 0,
    ) -> None:
        import gymnasium
        from gymnasium import spaces
        from gymnasium.vector import AutoresetMode

        if num_agents < 1 or num_envs < 1:
            raise ValueError(f"need num_agents, num_envs >= 1, got {num_agents}, {num_envs}")
        if vectorization not in VECTORIZATION:
            raise ValueError(
                f"gym:{env_id}: vectorization must be one of {', '.join(VECTORIZATION)}, got {vectorization!r}"
            )
        if not 0.0 <= float(uniform_fraction) <= 1.0:
            raise ValueError(f"uniform_fraction must be in [0, 1], got {uniform_fraction!r}")
        self.env_id = env_id
        self.device = torch.device(device)
        self.seeds = torch.as_tensor(seeds, dtype=torch.int64).cpu()  # [A]
        if self.seeds.shape != (num_agents,):
            raise ValueError(f"seeds must have shape [{num_agents}], got {list(self.seeds.shape)}")
        self.num_agents, self.num_envs = int(num_agents), int(num_envs)
        self.kwargs = dict(kwargs or {})
        self.vectorization = vectorization
        self.uniform_fraction = float(uniform_fraction)
        self.seed_offset = int(seed_offset)
        try:
            spec = gymnasium.spec(env_id)
        except Exception as exc:  # gymnasium raises several error types for unknown / unimportable ids
            raise EnvProtocolError(f"gym:{env_id}: {' '.join(str(exc).split())}") from None
        if max_steps is None:
            max_steps = spec.max_episode_steps
            if max_steps is None:
                raise EnvProtocolError(f"gym:{env_id} has no max_episode_steps in its spec; set env.max_steps")
        self.max_steps = int(max_steps)
        self.reward_threshold = spec.reward_threshold
        make_kwargs = {**self.kwargs, "max_episode_steps": self.max_steps}
        self.vec: list[Any] = []
        for _ in range(self.num_agents):
            if vectorization == "sync":
                v = gymnasium.make_vec(
                    env_id,
                    num_envs=self.num_envs,
                    vectorization_mode="sync",
                    vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP},
                    **make_kwargs,
                )
            else:
                v = gymnasium.make_vec(
                    env_id, num_envs=self.num_envs, vectorization_mode="vector_entry_point", **make_kwargs
                )
            mode = v.metadata.get("autoreset_mode")
            if mode != AutoresetMode.SAME_STEP:
                v.close()
                raise EnvProtocolError(
                    f"gym:{env_id}: its vector env auto-resets in {getattr(mode, 'value', mode)} mode, not "
                    "same-step (the reset observation would come a step late); use vectorization: sync"
                )
            self.vec.append(v)
            if len(self.vec) == 1:
                self._check_spaces(v.single_action_space, v.single_observation_space, spaces)
        obs_space = self.vec[0].single_observation_space
        self._discrete_obs = isinstance(obs_space, spaces.Discrete)
        self.num_actions = int(self.vec[0].single_action_space.n)
        self._action_start = int(self.vec[0].single_action_space.start)
        if self._discrete_obs:
            self.obs_dim = int(obs_space.n)
            self.num_states = self.obs_dim
            self._obs_start = int(obs_space.start)
            self.obs_meaning = f"one-hot of gym:{env_id}'s Discrete({obs_space.n}) observation"
        else:
            low = np.asarray(obs_space.low, dtype=np.float64).reshape(-1)  # [D]
            high = np.asarray(obs_space.high, dtype=np.float64).reshape(-1)  # [D]
            self.obs_dim = int(low.size)
            self._bounded = (
                np.isfinite(low) & np.isfinite(high) & (np.abs(low) < UNBOUNDED) & (np.abs(high) < UNBOUNDED)
            )
            self._low = np.where(self._bounded, low, 0.0)  # [D]
            span = np.where(self._bounded, high - low, 1.0)  # [D]
            self._inv_span = 1.0 / np.where(span > 0, span, 1.0)  # [D]
            self._stats = _RunningStats(self.num_agents, int((~self._bounded).sum()))
            self.obs_meaning = (
                f"gym:{env_id}'s Box observation flattened to {self.obs_dim} features, each scaled to [0, 1] from its "
                f"bounds ({int((~self._bounded).sum())} unbounded features by running mean +- 3 std)"
            )
        self.action_names = tuple(str(i + self._action_start) for i in range(self.num_actions))

    def _check_spaces(self, action_space: Any, obs_space: Any, spaces: Any) -> None:
        """One-line ``EnvProtocolError`` for spaces the adapter cannot handle."""
        if not isinstance(action_space, spaces.Discrete):
            kind = "continuous (Box)" if isinstance(action_space, spaces.Box) else type(action_space).__name__
            raise _space_error(self.env_id, f"{kind} actions are not supported; somtd needs Discrete actions")
        if not isinstance(obs_space, spaces.Box | spaces.Discrete):
            raise _space_error(
                self.env_id, f"{type(obs_space).__name__} observations are not supported; somtd needs Box or Discrete"
            )

    def describe(self) -> str:
        """``gym:<ID>``."""
        return f"gym:{self.env_id}"

    def __repr__(self) -> str:
        """Id, A, E and the episode cap."""
        return f"GymEnv({self.env_id!r}, A={self.num_agents}, E={self.num_envs}, max_steps={self.max_steps})"

    def close(self) -> None:
        """Close the Gymnasium vector envs."""
        for v in self.vec:
            v.close()

    # --- observations -------------------------------------------------------------------------------------

    def _raw(self, obs: Any) -> np.ndarray:
        """One agent's batched Gymnasium observation as [E, D] float64 (Box) or [E] int64 (Discrete)."""
        if self._discrete_obs:
            return np.asarray(obs, dtype=np.int64).reshape(self.num_envs) - self._obs_start  # [E]
        return np.asarray(obs, dtype=np.float64).reshape(self.num_envs, self.obs_dim)  # [E, D]

    def _scale(self, raw: np.ndarray) -> torch.Tensor:
        """Agent observations [A, M, D] float32 of raw observations [A, M, D] (Box) or [A, M] (Discrete).

        With ``_keep_raw`` (the rollout envs of ``representative_states``), the raw values as float64.
        """
        if self._keep_raw:
            return torch.from_numpy(np.array(raw, dtype=np.float64))  # [A, M, D]
        if self._discrete_obs:
            onehot = np.zeros((*raw.shape, self.obs_dim), dtype=np.float32)  # [A, M, D]
            np.put_along_axis(onehot, raw[..., None], 1.0, axis=-1)
            return torch.from_numpy(onehot).to(self.device)  # [A, M, D]
        x = (raw - self._low) * self._inv_span  # [A, M, D]
        if not self._bounded.all():
            free = ~self._bounded
            z = (raw[..., free] - self._stats.mean[:, None]) / (STD_SPAN * self._stats.std()[:, None])  # [A, M, F]
            x[..., free] = 0.5 + z
        return torch.from_numpy(np.clip(x, 0.0, 1.0).astype(np.float32)).to(self.device)  # [A, M, D]

    def _observe_raw(self, raw: np.ndarray) -> None:
        """Add raw Box observations [A, M, D] to the running statistics of the unbounded features."""
        if not self._discrete_obs and not self._bounded.all():
            self._stats.update(raw[..., ~self._bounded])

    def state_index(self, obs: torch.Tensor) -> torch.Tensor:
        """Discrete observations only: the index [...] long of one-hot observations [..., n]."""
        if not self._discrete_obs:
            return super().state_index(obs)
        return obs.argmax(dim=-1)  # [...]

    # --- EnvBase ------------------------------------------------------------------------------------------

    def reset(self) -> tuple[GymState, torch.Tensor]:
        """Reset every agent's vector env with its own seeds: (state, obs [A, E, D])."""
        raws = []
        for k, v in enumerate(self.vec):
            base = int(self.seeds[k]) + self.seed_offset
            obs, _ = v.reset(seed=[env_seed(base, i) for i in range(self.num_envs)])
            raws.append(self._raw(obs))
        raw = np.stack(raws)  # [A, E, D] or [A, E]
        self._observe_raw(raw)
        t = torch.zeros((self.num_agents, self.num_envs), dtype=torch.int64, device=self.device)  # [A, E]
        return GymState(t=t), self._scale(raw)  # [A, E, D]

    def step(self, state: GymState, actions: torch.Tensor) -> StepResult:
        """Step every agent's vector env by ``actions`` [A, E] long; ``next_obs`` is the final obs of an episode."""
        acts = actions.detach().cpu().numpy().astype(np.int64) + self._action_start  # [A, E]
        obs_l, nxt_l, rew_l, term_l, trunc_l = [], [], [], [], []
        for k, v in enumerate(self.vec):
            obs, rew, term, trunc, info = v.step(acts[k])
            o = self._raw(obs)  # [E, D] or [E]
            nxt = o.copy()
            if "_final_obs" in info:
                mask = np.asarray(info["_final_obs"], dtype=bool)  # [E]
                for i in np.flatnonzero(mask):
                    final = np.asarray(info["final_obs"][i])
                    nxt[i] = int(final) - self._obs_start if self._discrete_obs else final.reshape(-1)
            obs_l.append(o)
            nxt_l.append(nxt)
            rew_l.append(np.asarray(rew, dtype=np.float32))
            term_l.append(np.asarray(term, dtype=bool))
            trunc_l.append(np.asarray(trunc, dtype=bool))
        raw_obs, raw_next = np.stack(obs_l), np.stack(nxt_l)  # [A, E, D] or [A, E]
        self._observe_raw(raw_next)
        terminated = torch.from_numpy(np.stack(term_l)).to(self.device)  # [A, E]
        truncated = torch.from_numpy(np.stack(trunc_l)).to(self.device) & ~terminated  # [A, E]
        done = terminated | truncated  # [A, E]
        t = state.t + 1  # [A, E]
        return StepResult(
            state=GymState(t=t.masked_fill(done, 0)),  # [A, E]
            obs=self._scale(raw_obs),  # [A, E, D]
            next_obs=self._scale(raw_next),  # [A, E, D]
            reward=torch.from_numpy(np.stack(rew_l)).to(self.device),  # [A, E]
            terminated=terminated,
            truncated=truncated,
            info={"t": t},
        )

    def representative_states(self, count: int) -> torch.Tensor:
        """[A, count, D] observations: ``uniform_fraction`` uniform in [0, 1]^D, the rest random-policy rollouts.

        Discrete observations: all n one-hot vectors ([A, n, n]; ``count`` is ignored). Box: the rollouts run
        fresh copies of the env (seeds offset by 2**32, so no training episode is replayed) and also seed the
        running statistics of unbounded features; the uniform part is uniform over the scaled box (over the
        bounds, or mean +- 3 std for unbounded features).
        """
        if self._discrete_obs:
            eye = torch.eye(self.obs_dim, dtype=torch.float32, device=self.device)  # [n, n]
            return eye.unsqueeze(0).expand(self.num_agents, -1, -1).clone()  # [A, n, n]
        n_uni, n_roll = sampling.split_count(count, self.uniform_fraction)
        parts = []
        if n_roll:
            sib = GymEnv(
                self.env_id,
                self.num_agents,
                sampling.rollout_envs(n_roll, self.max_steps),
                self.max_steps,
                self.seeds,
                "cpu",
                self.kwargs,
                self.vectorization,
                seed_offset=self.seed_offset + (1 << 32),
            )
            sib._keep_raw = True
            raw = sampling.rollout_observations(sib, n_roll, self.seeds, self.max_steps)  # [A, M2, D] raw float
            sib.close()
            self._observe_raw(raw.numpy())
            parts.append(self._scale(raw.numpy()))  # [A, M2, D]
        if n_uni:
            zeros = torch.zeros(self.obs_dim)  # [D]
            parts.append(sampling.uniform_box(self.seeds, n_uni, zeros, zeros + 1.0).to(self.device))  # [A, M1, D]
        return sampling.mix(parts[::-1])  # [A, M, D]
