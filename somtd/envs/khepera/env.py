"""``KheperaEnv``: A agents x E worlds of the Khepera obstacle-avoidance task (paper, section 5.2), batched.

Each world is one Khepera I on a desk arena (``arena.py``). Actions (K = 3): 0 turn left, 1 turn right,
2 forward (wheel speeds in ``KheperaParams``). Observation (D = 8): the 8 IR readings / 1023. Reward:
``collision_reward`` (-1) for a step that ends with the robot closer than ``contact_tolerance`` to a wall or
block, else 0, plus ``forward_reward`` per metre moved forward, minus ``turn_reversal_cost`` for a turn that undoes
the previous step's turn (off by default). Episodes last ``max_steps`` steps (50 in the
paper) and do not end at a collision unless ``collision_ends_episode``.

State and side effects: ``KheperaState`` holds the poses and counters; the physics lives in pymunk Spaces
inside the env (``physics.py``). ``step`` writes the state's poses into pymunk, steps it and reads the poses
back, so it *mutates the Spaces*; stepping the same state again reproduces the motion exactly without contact,
and to < 0.1 mm while pushing against something (pymunk's warm-start impulses, see ``physics.py``). ``model``
and ``representative_states`` never touch pymunk. ``get_state``/``set_state`` convert a state to and from a
dict of tensors for checkpoints (poses, counters and the previous actions are the whole state; velocities are
zeroed every step).

Randomness (``somtd.rng``): start poses use ``STREAM_RESET`` with counter = 64 * (the world's episode number)
+ retry, sensor noise ``STREAM_NOISE`` with counter = 2 * clock (+1 for auto-reset observations), the
representative set ``STREAM_SAMPLE``. Element indices include the world index, so agent a's draws depend only
on seeds[a].
"""

from __future__ import annotations

import functools
import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from somtd.envs import base
from somtd.envs.khepera import _kernels
from somtd.envs.khepera.arena import Arena, load_arena
from somtd.envs.khepera.geometry import ArenaGeometry
from somtd.envs.khepera.physics import PhysicsWorlds
from somtd.envs.khepera.robot import (
    NUM_ACTIONS,
    NUM_SENSORS,
    SENSOR_MAX,
    KheperaParams,
    action_deltas,
    active_reach,
    response,
)
from somtd.rng import STREAM_NOISE, STREAM_RESET, STREAM_SAMPLE, normal, uniform


@functools.lru_cache(maxsize=8)
def _geometry(arena: Arena, params: KheperaParams) -> ArenaGeometry:
    """The (read-only) ``ArenaGeometry`` of an arena and parameter set, built once per process.

    Building it costs ~0.1 s for ``office`` and ~2 s for the 16 tiled desks of ``random``; an evaluation env
    (``somtd.run.rollout.fresh_env``) and ``representative_states`` reuse the training env's.
    """
    return ArenaGeometry(arena, params)


_NO_NOISE = np.zeros((0, 0, 0))  # the step kernel's noise argument without noise (never read)

START_CANDIDATES = 32
"""Uniform candidate poses drawn per reset; the first collision-free one is used (else fresh draws)."""


def _scaled(values: np.ndarray) -> np.ndarray:
    """Observation from raw readings: values / 1023 as float32 (one rounding, the same everywhere)."""
    return (values * (1.0 / SENSOR_MAX)).astype(np.float32)  # same shape


def _fill_free_poses(
    geom: ArenaGeometry,
    todo: np.ndarray,
    draw: Callable[[int], torch.Tensor],
    margin: float,
    region: tuple[float, float, float, float],
    max_clearance: float = math.inf,
    *,
    what: str,
) -> np.ndarray:
    """Free poses [A, X, 3] where ``todo`` [A, X] holds (zeros elsewhere), by up to 64 rejection rounds.

    ``draw(attempt)`` gives the round's uniforms [A, X, C, 3]; each still-empty slot takes the first of its
    candidates that ``geom.sample_free_poses`` accepts. Raises ``RuntimeError`` naming the arena if some stay empty.
    """
    a_n, x_n = todo.shape  # A, X
    poses = np.zeros((a_n, x_n, 3))  # [A, X, 3]
    todo = todo.copy()  # [A, X]
    for attempt in range(64):
        if not todo.any():
            break
        u = draw(attempt)  # [A, X, C, 3]
        cand, found = geom.sample_free_poses(
            u.double().numpy().reshape(a_n * x_n, START_CANDIDATES, 3), margin, region, max_clearance
        )  # [A*X, 3], [A*X]
        cand, found = cand.reshape(a_n, x_n, 3), found.reshape(a_n, x_n)  # [A, X, 3], [A, X]
        take = todo & found  # [A, X]
        poses[take] = cand[take]
        todo &= ~take
    if todo.any():
        raise RuntimeError(f"no {what} poses found in arena {geom.arena.name!r}")
    return poses  # [A, X, 3]


@dataclass
class KheperaState:
    """Batched env state. Poses are float64 (metres, radians) in each world's local arena coordinates."""

    pose: torch.Tensor  # [A, E, 3] (x, y, heading)
    t: torch.Tensor  # [A, E] long: steps taken in the current episode
    episode: torch.Tensor  # [A, E] long: episodes started in this world (the reset stream's counter)
    clock: int  # env steps since ``reset()`` (the noise stream's counter)
    clearance: torch.Tensor | None = None  # [A, E] float64: derived from ``pose`` (cache; None = recompute)
    prev_action: torch.Tensor | None = None  # [A, E] long: the last step's action, -1 at an episode's start
    # (None = -1 everywhere); the turn-reversal cost (``KheperaParams.turn_reversal_cost``) reads it


@dataclass
class KheperaModelPrediction(base.ModelPrediction):
    """``ModelPrediction`` plus the predicted contact and pose of each action."""

    collision: torch.Tensor  # [A, E, K] bool
    pose: torch.Tensor  # [A, E, K, 3] float64


class KheperaEnv(base.EnvBase):
    """Batched Khepera env, an ``somtd.envs.base.EnvBase`` (see the module docstring)."""

    kind = "khepera"
    action_names = ("turn left", "turn right", "forward")
    obs_meaning = (
        "8 IR proximity readings / 1023 (1 = contact, 0 = nothing within ~5 cm): sensor 0 left side, "
        "1 left 45 deg, 2 front left, 3 front right, 4 right 45 deg, 5 right side, 6 back right, 7 back left"
    )
    num_actions = NUM_ACTIONS
    obs_dim = NUM_SENSORS
    num_states = 2**NUM_SENSORS

    def __init__(
        self,
        arena: Arena | str = "office",
        params: KheperaParams | None = None,
        num_agents: int = 1,
        num_envs: int = 1,
        max_steps: int = 50,
        seeds: torch.Tensor | None = None,
        device: str | torch.device = "cpu",
    ):
        """Build it; the arguments are described in the class docstring."""
        self.arena = load_arena(arena)
        self.params = params if params is not None else KheperaParams()
        if num_agents < 1 or num_envs < 1 or max_steps < 1:
            raise ValueError("num_agents, num_envs and max_steps must be >= 1")
        self.num_agents, self.num_envs, self.max_steps = num_agents, num_envs, max_steps
        if seeds is None:
            seeds = torch.arange(num_agents, dtype=torch.int64)  # [A]
        seeds = torch.as_tensor(seeds, dtype=torch.int64).reshape(-1).cpu()  # [A]
        if seeds.shape[0] != num_agents:
            raise ValueError(f"seeds must have shape [{num_agents}], got {tuple(seeds.shape)}")
        self.seeds = seeds  # [A]
        self.device = torch.device(device)
        self.geometry = _geometry(self.arena, self.params)
        self.physics = PhysicsWorlds(self.arena, self.params, num_agents, num_envs)
        self._deltas = action_deltas(self.params)  # [K, 3] body-frame move of each action
        self._reach = active_reach(self.params)
        self._model_cache: tuple | None = None  # see _cached_model
        assert self.geometry.near_margin > self._reach  # activation decided on exact clearances

    # ------------------------------------------------------------------ helpers
    def _out(self, x: np.ndarray, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(x)).to(device=self.device, dtype=dtype)  # same shape

    def _noise(self, values: np.ndarray, counter: int) -> np.ndarray:
        """Add seeded Gaussian noise to readings [A, E, 8] (raw units) and clip."""
        std = self.params.noise_std
        if std <= 0.0:
            return values  # [A, E, 8]
        z = normal(self.seeds, STREAM_NOISE, counter, (self.num_envs, NUM_SENSORS))  # [A, E, 8]
        return np.clip(values + std * z.double().numpy(), 0.0, SENSOR_MAX)  # [A, E, 8]

    def _readings(self, pose: np.ndarray) -> np.ndarray:
        """Noise-free readings [..., 8] (raw units) at poses [..., 3]."""
        flat = pose.reshape(-1, 3)  # [Q, 3]
        return self.geometry.sensor_values(flat).reshape(*pose.shape[:-1], NUM_SENSORS)  # [..., 8]

    def _clearance(self, pose: np.ndarray) -> np.ndarray:
        """Robot clearance [...] at poses [..., 3]."""
        return self.geometry.clearance(pose.reshape(-1, 3)[:, :2]).reshape(pose.shape[:-1])  # [...]

    def _start_poses(self, episode: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Collision-free random start poses [A, E, 3] for episode numbers [A, E] (only ``mask`` is used)."""
        a_n, e_n = self.num_agents, self.num_envs

        def draw(attempt: int) -> torch.Tensor:
            counter = torch.from_numpy(episode * 64 + attempt).view(a_n, e_n, 1, 1)  # [A, E, 1, 1]
            return uniform(self.seeds, STREAM_RESET, counter, (e_n, START_CANDIDATES, 3))  # [A, E, C, 3]

        return _fill_free_poses(
            self.geometry, mask, draw, self.params.start_clearance, self.arena.start_bounds, what="collision-free start"
        )  # [A, E, 3]

    def _prev_action(self, state: KheperaState) -> np.ndarray:
        """The state's previous actions [A, E] (-1: none, an episode's first step)."""
        if state.prev_action is None:
            return np.full((self.num_agents, self.num_envs), -1, dtype=np.int64)  # [A, E]
        return state.prev_action.numpy()  # [A, E]

    def _reversal_cost(self, prev: np.ndarray, act: np.ndarray) -> np.ndarray:
        """``turn_reversal_cost`` where turn ``act`` [...] undoes turn ``prev`` [...] (0 left, 1 right), else 0."""
        undo = (act < 2) & (prev >= 0) & (prev < 2) & (act != prev)  # [...]
        return np.where(undo, self.params.turn_reversal_cost, 0.0)  # [...]

    def _state_clearance(self, state: KheperaState) -> np.ndarray:
        if state.clearance is not None:
            return state.clearance.numpy()  # [A, E]
        return self._clearance(state.pose.numpy())  # [A, E]

    def _cached_model(self, state: KheperaState) -> tuple[np.ndarray, ...] | None:
        """The last ``model`` result (poses, clearances, readings, pushed) if computed for this very state.

        Plus (kernel path) numpy's cos and sin [A, E] of the state's headings, which ``step`` reuses.
        """
        c = self._model_cache
        if c is None or c[0]() is not state or not np.array_equal(c[1], state.pose.numpy()):
            return None  # another state, or its poses were changed since (in any way)
        return c[2:]

    # ------------------------------------------------------------------ protocol
    def reset(self) -> tuple[KheperaState, torch.Tensor]:
        """Start episode 0 in every world; returns (state, obs [A, E, 8])."""
        a_n, e_n = self.num_agents, self.num_envs
        episode = np.zeros((a_n, e_n), dtype=np.int64)  # [A, E]
        pose = self._start_poses(episode, np.ones((a_n, e_n), dtype=bool))  # [A, E, 3]
        obs = _scaled(self._noise(self._readings(pose), 1))  # [A, E, 8]
        state = KheperaState(
            pose=torch.from_numpy(pose),
            t=torch.zeros(a_n, e_n, dtype=torch.int64),  # [A, E, 3], [A, E]
            episode=torch.from_numpy(episode),
            clock=0,
            clearance=torch.from_numpy(self._clearance(pose)),  # [A, E]
            prev_action=torch.full((a_n, e_n), -1, dtype=torch.int64),  # [A, E]
        )
        return state, self._out(obs)

    def reset_worlds(self, state: KheperaState, mask: torch.Tensor) -> tuple[KheperaState, torch.Tensor]:
        """Start the next episode in the worlds ``mask`` [A, E]; returns (state, obs [A, E, 8])."""
        m = mask.cpu().numpy().astype(bool)  # [A, E]
        pose = state.pose.numpy().copy()  # [A, E, 3]
        episode = state.episode.numpy().copy()  # [A, E]
        t = state.t.numpy().copy()  # [A, E]
        clear = self._state_clearance(state).copy()  # [A, E]
        prev = self._prev_action(state).copy()  # [A, E]
        prev[m] = -1
        episode[m] += 1
        t[m] = 0
        if m.any():
            pose[m] = self._start_poses(episode, m)[m]
            clear[m] = self._clearance(pose[m])
        obs = _scaled(self._noise(self._readings(pose), 2 * state.clock + 1))  # [A, E, 8]
        new = KheperaState(
            pose=torch.from_numpy(pose),
            t=torch.from_numpy(t),
            episode=torch.from_numpy(episode),
            clock=state.clock,
            clearance=torch.from_numpy(clear),
            prev_action=torch.from_numpy(prev),
        )  # [A, E, 3], [A, E] x4
        return new, self._out(obs)

    def step(self, state: KheperaState, actions: torch.Tensor) -> base.StepResult:
        """Apply ``actions`` [A, E] (0 left, 1 right, 2 forward), auto-reset finished worlds.

        ``info``: ``collision`` [A, E] bool, ``distance`` [A, E] metres travelled, ``forward`` [A, E] metres
        along the start heading (>= 0), ``clearance`` [A, E] metres to the nearest surface, ``pose`` [A, E, 3]
        float64 successor pose (before any reset), ``simulated`` [A, E] bool (stepped by pymunk; the others
        were far from everything and moved kinematically).
        """
        act = actions.cpu().numpy().astype(np.int64)  # [A, E]
        if act.shape != (self.num_agents, self.num_envs):
            raise ValueError(f"actions must have shape {(self.num_agents, self.num_envs)}, got {act.shape}")
        if act.min() < 0 or act.max() >= NUM_ACTIONS:
            raise ValueError("actions must be in {0, 1, 2}")
        pose0 = state.pose.numpy()  # [A, E, 3]
        # only robots that could touch something this step are simulated by pymunk; others move kinematically
        clear0 = self._state_clearance(state)  # [A, E]
        active = clear0 < self._reach  # [A, E]
        cached = self._cached_model(state)
        kernels = self.geometry.use_kernels
        if kernels:  # numpy's cos/sin of the headings, once per state (the look-ahead's if it ran)
            cs = cached[4] if cached is not None else None  # (None: a numpy-path look-ahead)
            cs = cs if cs is not None else (np.cos(pose0[..., 2]), np.sin(pose0[..., 2]))  # [A, E] x2
        share = kernels and pose0.flags.c_contiguous and pose0.dtype == np.float64  # physics' own cos/sin input
        pose1, kinematic = self.physics.step(pose0, act, active, cs if share else None)  # [A, E, 3], [A, E]
        if cached is not None and kernels:
            clearance, values = self._reuse_kernel(act, cached, kinematic, pose1)  # [A, E], [A, E, 8]
        elif cached is None:  # no look-ahead of this state: evaluate every world
            clearance = self._clearance(pose1)  # [A, E]
            values = self._readings(pose1)  # [A, E, 8]
        else:
            # a robot that moved exactly kinematically (far from everything, or simulated without touching
            # anything) is at the model's predicted pose: reuse the model's clearance and readings there
            # (bitwise what recomputing gives); evaluate only the robots that had a contact
            pred, pred_clear, pred_values, pushed = cached[:4]  # [A, E, K, 3], [A, E, K], [A, E, K, 8], [A, E, K]
            aa, ee = np.indices(act.shape)  # [A, E] each
            kinematic &= ~pushed[aa, ee, act]  # (a pushed-out prediction is not the kinematic pose)
            contact = ~kinematic  # [A, E]
            pose1[kinematic] = pred[aa, ee, act][kinematic]
            clearance = pred_clear[aa, ee, act]  # [A, E]
            values = pred_values[aa, ee, act]  # [A, E, 8]
            if contact.any():
                clearance[contact] = self._clearance(pose1[contact])  # [n]
                values[contact] = self._readings(pose1[contact])  # [n, 8]
        if kernels:
            out = self._finish_kernel(state, act, pose0, cs, clearance, values, pose1)
        else:
            out = self._finish_numpy(state, act, pose0, clearance, values, pose1)
        return self._result(state, act, pose1, clearance, active, *out)

    def _reuse_kernel(self, act: np.ndarray, cached: tuple, kinematic: np.ndarray, pose1: np.ndarray) -> tuple:
        """``step``'s look-ahead reuse in one numba pass (``_kernels.step_gather``: the numpy branch's floats).

        Fills ``pose1`` [A, E, 3], ``kinematic`` [A, E]; returns clearances [A, E], readings [A, E, 8].
        """
        pred, pred_clear, pred_values, pushed = cached[:4]  # [A, E, K, 3], [A, E, K], [A, E, K, 8], [A, E, K]
        clearance = np.empty(act.shape)  # [A, E]
        values = np.empty((*act.shape, NUM_SENSORS))  # [A, E, 8]
        contact = np.empty(act.shape, dtype=bool)  # [A, E]
        if _kernels.step_gather(
            act, pred, pred_clear, pred_values, pushed, kinematic, pose1, clearance, values, contact
        ):
            clearance[contact] = self._clearance(pose1[contact])  # [n]
            values[contact] = self._readings(pose1[contact])  # [n, 8]
        return clearance, values  # [A, E], [A, E, 8]

    def _finish_kernel(self, state, act, pose0, cs, clearance, values, pose1) -> tuple:
        """``_finish_numpy`` in one numba pass (``_kernels.step_finish``): the same floats and flags.

        ``cs``: numpy's cos and sin [A, E] of ``pose0``'s headings. The float32 outputs are written by the
        kernel (numpy's float64 value rounded once, as ``_out``'s cast).
        """
        p = self.params
        shape = act.shape  # (A, E)
        z = _NO_NOISE
        if p.noise_std > 0.0:
            z = normal(self.seeds, STREAM_NOISE, 2 * state.clock + 2, (self.num_envs, NUM_SENSORS)).double().numpy()
        distance, forward, clear32, reward = (np.empty(shape, dtype=np.float32) for _ in range(4))  # [A, E] each
        obs = np.empty((*shape, NUM_SENSORS), dtype=np.float32)  # [A, E, 8]
        t = np.empty(shape, dtype=np.int64)  # [A, E]
        collision, terminated, truncated, done, under = (np.empty(shape, dtype=bool) for _ in range(5))  # [A, E] each
        n_done, n_under = _kernels.step_finish(
            pose0, pose1, cs[0], cs[1], clearance, values, z, float(p.noise_std),
            SENSOR_MAX, 1.0 / SENSOR_MAX, state.t.numpy(), self._prev_action(state), act, float(p.contact_tolerance),
            float(p.collision_reward), float(p.forward_reward), float(p.turn_reversal_cost),
            bool(p.collision_ends_episode), self.max_steps, distance, forward, clear32, reward, obs, t, collision,
            terminated, truncated, done, under,
        )  # fmt: skip
        if n_under:
            self.physics.flush_bias(under)  # no pending pymunk overlap correction survives the step
        return t, clear32, obs, distance, forward, collision, reward, terminated, truncated, done if n_done else None

    def _finish_numpy(self, state, act, pose0, clearance, values, pose1) -> tuple:
        """The rest of ``step`` from the new poses, clearances and noise-free readings: the numpy reference.

        Returns t, the info clearance, next_obs, distance, forward, collision, reward, terminated, truncated
        [A, E] (next_obs [A, E, 8]) and done [A, E] (None where no world is done).
        """
        p = self.params
        disp = pose1[..., :2] - pose0[..., :2]  # [A, E, 2]
        distance = np.hypot(disp[..., 0], disp[..., 1])  # [A, E]
        heading = np.cos(pose0[..., 2]), np.sin(pose0[..., 2])  # [A, E] x2
        forward = np.maximum(disp[..., 0] * heading[0] + disp[..., 1] * heading[1], 0.0)  # [A, E]
        self.physics.flush_bias(clearance < 0.0)  # no pending pymunk overlap correction survives the step
        collision = clearance < p.contact_tolerance  # [A, E]
        next_obs = _scaled(self._noise(values, 2 * state.clock + 2))  # [A, E, 8]
        reward = np.where(collision, p.collision_reward, 0.0) + p.forward_reward * forward  # [A, E]
        if p.turn_reversal_cost != 0.0:
            reward = reward - self._reversal_cost(self._prev_action(state), act)  # [A, E]
        t = state.t.numpy() + 1  # [A, E]
        terminated = collision if p.collision_ends_episode else np.zeros_like(collision)  # [A, E]
        truncated = (t >= self.max_steps) & ~terminated  # [A, E]
        done = terminated | truncated  # [A, E]
        done = done if done.any() else None  # (no reset)
        return t, clearance, next_obs, distance, forward, collision, reward, terminated, truncated, done

    def _result(self, state, act, pose1, clearance, active, t, clear_info, next_obs, distance, forward, collision,
                reward, terminated, truncated, done) -> base.StepResult:  # fmt: skip
        """``step``'s ``StepResult`` from the finished arrays; the worlds ``done`` [A, E] (None: none) auto-reset."""
        mid = KheperaState(
            pose=torch.from_numpy(pose1),
            t=torch.from_numpy(t),
            episode=state.episode.clone(),
            clock=state.clock + 1,
            clearance=torch.from_numpy(clearance),
            prev_action=torch.from_numpy(act.copy()),
        )  # [A, E, 3], [A, E] x4
        next_obs_t = self._out(next_obs)  # [A, E, 8]
        if done is not None:
            new, obs_reset = self.reset_worlds(mid, torch.from_numpy(done))  # _, [A, E, 8]
            obs = torch.where(self._out(done, torch.bool)[..., None], obs_reset, next_obs_t)  # [A, E, 8]
        else:
            new, obs = mid, next_obs_t
        info = {
            "collision": self._out(collision, torch.bool),
            "distance": self._out(distance),
            "forward": self._out(forward),
            "clearance": self._out(clear_info),
            "pose": self._out(pose1, torch.float64),
            "simulated": self._out(active, torch.bool),
        }
        return base.StepResult(
            state=new,
            obs=obs,
            next_obs=next_obs_t,
            reward=self._out(reward),
            terminated=self._out(terminated, torch.bool),
            truncated=self._out(truncated, torch.bool),
            info=info,
        )

    def valid_actions(self, state: KheperaState) -> torch.Tensor:
        """All three actions are always allowed: [A, E, 3] True."""
        return torch.ones(self.num_agents, self.num_envs, NUM_ACTIONS, dtype=torch.bool, device=self.device)  # [A,E,K]

    def predict_poses(self, pose: np.ndarray, clearance: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Look-ahead poses [..., K, 3] from poses [..., 3], and their clearance [..., K].

        The exact kinematic pose of each action, pushed out along the surface normal where it would overlap a
        wall or block (its clearance is then reported as 0: touching). ``clearance`` of ``pose`` [...]
        (optional) is reused for actions that do not translate.
        """
        pred, clear, _ = self._predict(pose, clearance)  # [..., K, 3], [..., K]
        return pred, clear

    def _predict(
        self, pose: np.ndarray, clearance: np.ndarray | None, cs: tuple | None = None
    ) -> tuple[np.ndarray, ...]:
        """``predict_poses`` plus ``pushed`` [..., K]: which predictions were pushed out of an overlap.

        ``cs``: numpy's cos and sin [...] of ``pose``'s headings, if already computed.
        """
        if clearance is None:
            clearance = self._clearance(pose)  # [...]
        lead, k = pose.shape[:-1], NUM_ACTIONS
        flat_cs = None if cs is None else (cs[0].reshape(-1), cs[1].reshape(-1))  # [M] x2
        pred, clear, over = self.geometry.predict(
            pose.reshape(-1, 3), self._deltas, clearance.reshape(-1), flat_cs
        )  # [M, K, 3], [M, K] x2
        return pred.reshape(*lead, k, 3), clear.reshape(*lead, k), over.reshape(*lead, k)  # [..., K, 3], [..., K] x2

    def model(self, state: KheperaState) -> KheperaModelPrediction:
        """Look-ahead for all 3 actions of every world without stepping pymunk.

        The successor pose of each action is the exact differential-drive pose; where it would overlap a wall
        or block it is pushed out along the surface normal (a frictionless stand-in for the physics' contact
        response). The readings (noise-free) and the contact test are evaluated at that pose. Without a
        contact this equals ``step`` to float precision; with one it is an approximation (pymunk lets the
        robot overlap by up to one substep's travel and resolves it over a few substeps, and the drive joint's
        finite force slows a sliding robot).
        """
        p = self.params
        pose0 = state.pose.numpy()  # [A, E, 3]
        kernels = self.geometry.use_kernels
        cs = (np.cos(pose0[..., 2]), np.sin(pose0[..., 2])) if kernels else None  # [A, E] x2, shared with step
        pred, clearance, pushed = self._predict(pose0, self._state_clearance(state), cs)  # [A,E,K,3], [A,E,K] x2
        values = self._readings(pred)  # [A, E, K, 8]
        self._model_cache = (weakref.ref(state), pose0.copy(), pred, clearance, values, pushed, cs)
        if kernels:
            shape = clearance.shape  # (A, E, K)
            collision, terminated = np.empty(shape, dtype=bool), np.empty(shape, dtype=bool)  # [A, E, K] each
            reward = np.empty(shape, dtype=np.float32)  # [A, E, K]
            obs = np.empty((*shape, NUM_SENSORS), dtype=np.float32)  # [A, E, K, 8]
            _kernels.model_finish(
                pose0, cs[0], cs[1], pred, clearance, values, 1.0 / SENSOR_MAX, self._prev_action(state),
                float(p.contact_tolerance), bool(p.model_contact), float(p.collision_reward), float(p.forward_reward),
                float(p.turn_reversal_cost), bool(p.collision_ends_episode), collision, reward, terminated, obs,
            )  # fmt: skip
        else:
            collision, reward, terminated, obs = self._model_numpy(state, pose0, pred, clearance, values)
        return KheperaModelPrediction(
            next_obs=self._out(obs),
            reward=self._out(reward),
            terminated=self._out(terminated, torch.bool),
            valid=torch.ones(*collision.shape, dtype=torch.bool, device=self.device),  # [A, E, K]
            collision=self._out(collision, torch.bool),
            pose=self._out(pred, torch.float64),
        )

    def _model_numpy(self, state, pose0, pred, clearance, values) -> tuple[np.ndarray, ...]:
        """``model``'s collision, reward, terminated [A, E, K] and obs [A, E, K, 8]: the numpy reference."""
        p = self.params
        collision = clearance < p.contact_tolerance  # [A, E, K]
        reward = np.where(collision & p.model_contact, p.collision_reward, 0.0)  # [A, E, K]
        if p.forward_reward != 0.0:
            disp = pred[..., :2] - pose0[..., None, :2]  # [A, E, K, 2]
            c, s = np.cos(pose0[..., 2])[..., None], np.sin(pose0[..., 2])[..., None]  # [A, E, 1]
            reward += p.forward_reward * np.maximum(disp[..., 0] * c + disp[..., 1] * s, 0.0)  # [A, E, K]
        if p.turn_reversal_cost != 0.0:
            every = np.arange(NUM_ACTIONS)  # [K]
            reward -= self._reversal_cost(self._prev_action(state)[..., None], every)  # [A, E, K]
        terminated = collision if p.collision_ends_episode else np.zeros_like(collision)  # [A, E, K]
        return collision, reward, terminated, _scaled(values)  # [A, E, K] x3, [A, E, K, 8]

    def state_index(self, obs: torch.Tensor) -> torch.Tensor:
        """Binarise at ``state_threshold`` (bit k = obs[..., k] > threshold): [...] long in [0, 256)."""
        bits = (obs > self.params.state_threshold).to(torch.int64)  # [..., 8]
        weights = 2 ** torch.arange(NUM_SENSORS, device=obs.device, dtype=torch.int64)  # [8]
        return (bits * weights).sum(-1)  # [...]

    def representative_states(self, count: int, arenas: list[Arena | str] | None = None) -> torch.Tensor:
        """[A, M, 8] readings (noise-free, / 1023) at ``count`` random collision-free poses per agent.

        Poses are uniform over the free desk (heading uniform), drawn from ``STREAM_SAMPLE`` with agent a's
        seed. With ``params.pretrain_near`` > 0, the last round(``pretrain_near`` * m) of each arena's m poses
        are drawn uniformly among the poses whose clearance is at most ``pretrain_near_distance`` (near an
        obstacle; their own counters of the stream). With ``arenas`` given, the M poses are split evenly (in
        order) over those arenas instead of the training arena.
        """
        if count < 1:
            raise ValueError("count must be >= 1")
        geoms = [self.geometry] if arenas is None else [_geometry(load_arena(a), self.params) for a in arenas]
        chunks = np.array_split(np.arange(count), len(geoms))  # [m] per arena
        out = np.zeros((self.num_agents, count, NUM_SENSORS))  # [A, M, 8]
        for gi, (geom, idx) in enumerate(zip(geoms, chunks, strict=True)):
            m = idx.size
            near = int(round(self.params.pretrain_near * m))
            parts = [
                self._sample_poses(geom, m - near, gi * 4096, math.inf),
                self._sample_poses(geom, near, gi * 4096 + 2048, self.params.pretrain_near_distance),
            ]  # [A, m - near, 3], [A, near, 3]
            poses = np.concatenate(parts, axis=1)  # [A, m, 3]
            out[:, idx] = geom.sensor_values(poses.reshape(-1, 3)).reshape(self.num_agents, m, NUM_SENSORS)
        return self._out(_scaled(out))  # [A, M, 8]

    def _sample_poses(self, geom: ArenaGeometry, m: int, counter0: int, max_clearance: float) -> np.ndarray:
        """[A, m, 3] uniform free poses of ``geom`` with clearance at most ``max_clearance``.

        Drawn from ``STREAM_SAMPLE`` counters ``counter0`` + attempt (64 attempts of ``START_CANDIDATES``
        candidates each).
        """
        a_n = self.num_agents
        if m == 0:
            return np.zeros((a_n, 0, 3))  # [A, 0, 3]
        w, h = geom.arena.size

        def draw(attempt: int) -> torch.Tensor:
            return uniform(self.seeds, STREAM_SAMPLE, counter0 + attempt, (m, START_CANDIDATES, 3))  # [A, m, C, 3]

        todo = np.ones((a_n, m), dtype=bool)  # [A, m]
        return _fill_free_poses(geom, todo, draw, 0.0, (0.0, 0.0, w, h), max_clearance, what="free")  # [A, m, 3]

    # ------------------------------------------------------------------ checkpoints and references
    def get_state(self, state: KheperaState) -> dict[str, torch.Tensor]:
        """A checkpointable dict of the state (poses and counters are all there is)."""
        return {
            "pose": state.pose.clone(),
            "t": state.t.clone(),
            "episode": state.episode.clone(),
            "clock": torch.tensor(state.clock, dtype=torch.int64),
            "prev_action": torch.from_numpy(self._prev_action(state).copy()),
        }  # [A, E, 3], [A, E] x2, [], [A, E]

    def set_state(self, d: dict[str, torch.Tensor], like: KheperaState | None = None) -> KheperaState:
        """Inverse of ``get_state`` (``like`` is not needed); the next ``step`` writes the poses into pymunk."""
        pose = torch.as_tensor(d["pose"], dtype=torch.float64).cpu().clone()  # [A, E, 3]
        if pose.shape != (self.num_agents, self.num_envs, 3):
            raise ValueError(f"pose must have shape {(self.num_agents, self.num_envs, 3)}, got {tuple(pose.shape)}")
        return KheperaState(
            pose=pose,
            t=torch.as_tensor(d["t"]).long().cpu().clone(),
            episode=torch.as_tensor(d["episode"]).long().cpu().clone(),
            clock=int(d["clock"]),
            clearance=torch.from_numpy(self._clearance(pose.numpy())),
            prev_action=torch.as_tensor(d["prev_action"]).long().cpu().clone() if "prev_action" in d else None,
        )  # [A, E] each (a checkpoint from before prev_action: none)

    def observe(self, state: KheperaState) -> torch.Tensor:
        """Noise-free observation [A, E, 8] of ``state``'s poses."""
        return self._out(_scaled(self._readings(state.pose.numpy())))  # [A, E, 8]

    def reference_sensor_values(self, pose: np.ndarray, agent: int = 0, world: int = 0) -> np.ndarray:
        """Readings [Q, 8] at local poses [Q, 3] via pymunk ``segment_query_first``, one ray at a time."""
        rays = self.geometry.rays
        pose = np.asarray(pose, dtype=np.float64)  # [Q, 3]
        hits = self.physics.reference_ray_hits(agent, world, pose, rays)  # [Q, K, J]
        return response(hits - rays.t_rim[None], self.params).mean(-1)  # [Q, 8]

    def __repr__(self) -> str:
        """A short description."""
        return (
            f"KheperaEnv(arena={self.arena.name!r}, A={self.num_agents}, E={self.num_envs}, max_steps={self.max_steps})"
        )
