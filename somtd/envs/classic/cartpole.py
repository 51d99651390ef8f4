"""``CartPole``: Gymnasium's ``CartPole-v1`` (Barto, Sutton & Anderson 1983), batched in torch, float64 state.

Dynamics, constants and integrator are Gymnasium's ``CartPoleEnv`` (explicit Euler, tau = 0.02 s, force
+-10 N, gravity 9.8, cart 1.0 kg, pole 0.1 kg, half length 0.5 m), written as the same expressions in the same
order so each step rounds like Gymnasium's. State ``(x, x_dot, theta, theta_dot)``; actions 0 push left, 1 push
right. Start states uniform in [-0.05, 0.05]^4. Terminated when |x| > 2.4 or |theta| > 12 degrees; truncated
at 500 steps; reward +1 every step, the terminating one included (``reward_threshold`` 475).

Observation (D = 4), scaled to [0, 1] and clipped from these bounds:

============  ==================  =============================================================
feature       bounds              why
============  ==================  =============================================================
x             [-2.4, 2.4]         the termination threshold (only terminal successors lie beyond)
x_dot         [-3.0, 3.0]         unbounded in Gymnasium; chosen: random-policy max 3.6, p99.9 2.0
theta         [-0.2094, 0.2094]   12 degrees, the termination threshold
theta_dot     [-3.5, 3.5]         unbounded in Gymnasium; chosen: random-policy max 3.8, p99.9 2.7
============  ==================  =============================================================
"""

from __future__ import annotations

import math

import numpy as np
import torch

from somtd.envs.base import ModelPrediction, StepResult
from somtd.envs.classic import kernels
from somtd.envs.classic.common import ENV_INDEX_BITS, ClassicControlEnv, ClassicState
from somtd.rng import STREAM_RESET

GRAVITY = 9.8
MASSCART = 1.0
MASSPOLE = 0.1
TOTAL_MASS = MASSPOLE + MASSCART
LENGTH = 0.5  # half the pole's length
POLEMASS_LENGTH = MASSPOLE * LENGTH
FORCE_MAG = 10.0
TAU = 0.02
THETA_THRESHOLD = 12 * 2 * math.pi / 360
"""12 degrees in radians, as Gymnasium computes it."""
X_THRESHOLD = 2.4
_KERNEL_CONSTS = np.array(
    [FORCE_MAG, POLEMASS_LENGTH, TOTAL_MASS, MASSPOLE, LENGTH, GRAVITY, TAU, X_THRESHOLD, THETA_THRESHOLD]
)
"""The constants of ``kernels.cartpole_step`` in its order (the same doubles as the torch expressions')."""
_RESET_KEY = np.uint64(kernels.stream_key(STREAM_RESET))
X_DOT_BOUND = 3.0
"""Clip bound of the scaled cart velocity (m/s)."""
THETA_DOT_BOUND = 3.5
"""Clip bound of the scaled pole angular velocity (rad/s)."""


class CartPole(ClassicControlEnv):
    """Batched ``CartPole-v1``: A agents x E envs; see the module docstring and ``ClassicControlEnv``."""

    kind = "cartpole"
    gym_id = "CartPole-v1"
    default_max_steps = 500
    reward_threshold = 475.0
    num_actions = 2
    obs_dim = 4
    state_dim = 4
    action_names = ("push_left", "push_right")
    obs_meaning = (
        "(x, x_dot, theta, theta_dot) of Gymnasium's CartPole-v1 scaled to [0, 1] from "
        "x in [-2.4, 2.4], x_dot in [-3, 3], theta in [-12 deg, 12 deg], theta_dot in [-3.5, 3.5] (clipped)"
    )
    START_LOW = (-0.05,) * 4
    START_HIGH = (0.05,) * 4
    STATE_LOW = (-X_THRESHOLD, -X_DOT_BOUND, -THETA_THRESHOLD, -THETA_DOT_BOUND)
    STATE_HIGH = (X_THRESHOLD, X_DOT_BOUND, THETA_THRESHOLD, THETA_DOT_BOUND)
    OBS_LOW = STATE_LOW
    OBS_HIGH = STATE_HIGH

    def _dynamics(self, s: tuple[torch.Tensor, ...], actions: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """One Euler step of Gymnasium's cart-pole equations (same expressions and rounding): 4 x [...]."""
        x, x_dot, theta, theta_dot = s  # [...] each
        force = torch.where(actions == 1, FORCE_MAG, -FORCE_MAG)  # [...] float32: +-10, exact
        costheta = torch.cos(theta)  # [...]
        sintheta = torch.sin(theta)  # [...]
        # temp = (force + POLEMASS_LENGTH * theta_dot**2 * sintheta) / TOTAL_MASS, in place
        temp = theta_dot.square().mul_(POLEMASS_LENGTH).mul_(sintheta).add_(force).div_(TOTAL_MASS)  # [...]
        # thetaacc = (GRAVITY * sintheta - costheta * temp) / (LENGTH * (4/3 - MASSPOLE * cos**2 / TOTAL_MASS))
        denom = costheta.square().mul_(MASSPOLE).div_(TOTAL_MASS).neg_().add_(4.0 / 3.0).mul_(LENGTH)  # [...]
        thetaacc = (sintheta * GRAVITY).sub_(costheta * temp).div_(denom)  # [...]
        # xacc = temp - POLEMASS_LENGTH * thetaacc * costheta / TOTAL_MASS
        xacc = (thetaacc * POLEMASS_LENGTH).mul_(costheta).div_(TOTAL_MASS).neg_().add_(temp)  # [...]
        return (
            x + TAU * x_dot,  # [...]
            x_dot + TAU * xacc,  # [...]
            theta + TAU * theta_dot,  # [...]
            theta_dot + TAU * thetaacc,  # [...]
        )

    def _cos_sin(self, s: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The cosines and sines [A*E] of the pole angles of state ``s`` [A, E, 4], as the torch path has them.

        The last pair is kept for the same tensor at the same version: the training loop's ``model`` and
        ``step`` of one state share it (the same floats; one pair of vectorised calls per step instead of two).
        """
        key = (id(s), s._version, s.data_ptr())
        kept = getattr(self, "_trig", None)
        if kept is not None and kept[0] == key and kept[1] is s:
            return kept[2], kept[3]
        theta = s.unbind(-1)[2]  # [A, E], the view the torch path takes cos/sin of
        cos_t = torch.cos(theta).reshape(-1)  # [A*E]
        sin_t = torch.sin(theta).reshape(-1)  # [A*E]
        self._trig = (key, s, cos_t, sin_t)
        return cos_t, sin_t

    def step(self, state: ClassicState, actions: torch.Tensor) -> StepResult:
        """``ClassicControlEnv.step``; on CPU with integer actions one fused pass (``kernels.cartpole_step``).

        The fused pass gives the same floats as the torch path (``cos``/``sin`` still come from torch, on the
        same tensor); CUDA and other action dtypes take the torch path.
        """
        if self.device.type != "cpu" or actions.dtype not in (torch.int64, torch.int32) or self.state_dim != 4:
            return super().step(state, actions)
        cos_t, sin_t = self._cos_sin(state.s)  # [A*E] each
        a_n, e_n = state.t.shape
        n = a_n * e_n  # A*E
        s_cm = state.s.movedim(-1, 0).reshape(4, -1)  # [n, A*E] (a view when component-major)
        seeds, start_low, start_span, obs_low, obs_inv_span = self._kernel_arrays()
        # outputs allocated by numpy and handed to torch without a copy
        s_new = np.empty((4, n))  # [n, A*E]
        next_obs, obs = np.empty((n, 4), dtype=np.float32), np.empty((n, 4), dtype=np.float32)  # [A*E, D] each
        terminated, truncated = np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.bool_)  # [A*E] each
        t_info, t_out, episode_out = (np.empty(n, dtype=np.int64) for _ in range(3))  # [A*E] each
        kernels.cartpole_step(
            s_cm.numpy(),
            cos_t.numpy(),
            sin_t.numpy(),
            actions.to(torch.int64).reshape(-1).numpy(),
            state.t.reshape(-1).numpy(),
            state.episode.reshape(-1).numpy(),
            seeds,
            e_n,
            self.max_steps,
            _RESET_KEY,
            ENV_INDEX_BITS,
            _KERNEL_CONSTS,
            start_low,
            start_span,
            obs_low,
            obs_inv_span,
            s_new,
            next_obs,
            obs,
            terminated,
            truncated,
            t_info,
            t_out,
            episode_out,
        )

        ae, aed = (a_n, e_n), (a_n, e_n, 4)
        reward = torch.ones(ae, dtype=torch.float32)  # [A, E]
        t_info_t, t_out_t, episode_t = (torch.from_numpy(x).view(ae) for x in (t_info, t_out, episode_out))  # [A, E]
        terminated_t, truncated_t = (
            torch.from_numpy(terminated).view(ae),
            torch.from_numpy(truncated).view(ae),
        )  # [A, E]
        new = ClassicState(s=torch.from_numpy(s_new).view(4, a_n, e_n).movedim(0, -1), t=t_out_t, episode=episode_t)
        obs_t, next_obs_t = torch.from_numpy(obs).view(aed), torch.from_numpy(next_obs).view(aed)  # [A, E, D] each
        return StepResult(new, obs_t, next_obs_t, reward, terminated_t, truncated_t, {"t": t_info_t})

    def _kernel_arrays(self) -> tuple[np.ndarray, ...]:
        """The numpy views of the constant tensors the CPU kernels read (seeds, start box, observation bounds)."""
        kept = getattr(self, "_np_arrays", None)
        if kept is None or kept[0] is not self.seeds:
            arrays = (self.seeds, self._start_low, self._start_span, self._obs_low, self._obs_inv_span)
            kept = self._np_arrays = (self.seeds, tuple(t.numpy() for t in arrays))
        return kept[1]

    def model(self, state: ClassicState) -> ModelPrediction:
        """``ClassicControlEnv.model``; on CPU one fused pass (``kernels.cartpole_model``), the same floats."""
        if self.device.type != "cpu" or self.num_actions != 2:
            return super().model(state)
        cos_t, sin_t = self._cos_sin(state.s)  # [A*E] each
        a_n, e_n = state.s.shape[:-1]
        next_obs = np.empty((a_n * e_n, 2, 4), dtype=np.float32)  # [A*E, K, D]
        term = np.empty((a_n * e_n, 2), dtype=np.bool_)  # [A*E, K]
        obs_low, obs_inv_span = self._kernel_arrays()[3:]
        s_cm = state.s.movedim(-1, 0).reshape(4, -1).numpy()  # [n, A*E]
        kernels.cartpole_model(
            s_cm, cos_t.numpy(), sin_t.numpy(), _KERNEL_CONSTS, obs_low, obs_inv_span, next_obs, term
        )
        return ModelPrediction(
            next_obs=torch.from_numpy(next_obs).view(a_n, e_n, 2, 4),  # [A, E, K, D]
            reward=torch.ones((a_n, e_n, 2), dtype=torch.float32),  # [A, E, K]
            terminated=torch.from_numpy(term).view(a_n, e_n, 2),  # [A, E, K]
            valid=torch.ones((a_n, e_n, 2), dtype=torch.bool),  # [A, E, K]
        )

    def model_step(self, state: ClassicState, actions: torch.Tensor) -> tuple[ModelPrediction, ClassicState]:
        """``ClassicControlEnv.model_step``; on CPU one fused pass (``kernels.cartpole_model_step``), the same floats.

        ``cos``/``sin`` come from torch on the same ``theta`` view the torch path takes them of.
        """
        if self.device.type != "cpu" or actions.dtype not in (torch.int64, torch.int32) or self.state_dim != 4:
            return super().model_step(state, actions)
        a_n, e_n = state.s.shape[:-1]
        n = a_n * e_n  # A*E
        theta = state.s.unbind(-1)[2]  # [A, E]
        cos_t, sin_t = torch.cos(theta).reshape(-1), torch.sin(theta).reshape(-1)  # [A*E] each
        obs_low, obs_inv_span = self._kernel_arrays()[3:]
        s_new = np.empty((4, n))  # [n, A*E]
        next_obs = np.empty((n, 4), dtype=np.float32)  # [A*E, D]
        term = np.empty(n, dtype=np.bool_)  # [A*E]
        kernels.cartpole_model_step(
            state.s.movedim(-1, 0).reshape(4, -1).numpy(),
            cos_t.numpy(),
            sin_t.numpy(),
            actions.to(torch.int64).reshape(-1).contiguous().numpy(),
            _KERNEL_CONSTS,
            obs_low,
            obs_inv_span,
            s_new,
            next_obs,
            term,
        )
        pred = ModelPrediction(
            next_obs=torch.from_numpy(next_obs).view(a_n, e_n, 1, 4),  # [A, E, 1, D]
            reward=torch.ones((a_n, e_n, 1), dtype=torch.float32),  # [A, E, 1]
            terminated=torch.from_numpy(term).view(a_n, e_n, 1),  # [A, E, 1]
            valid=torch.ones((a_n, e_n, 1), dtype=torch.bool),  # [A, E, 1]
        )
        s_t = torch.from_numpy(s_new).view(4, a_n, e_n).movedim(0, -1)  # [A, E, n], component-major
        return pred, ClassicState(s=s_t, t=state.t, episode=state.episode)

    def _terminal(self, s: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """Cart off the track or pole past 12 degrees: [...] bool."""
        return (s[0].abs() > X_THRESHOLD).logical_or_(s[2].abs() > THETA_THRESHOLD)  # [...]

    def _reward(self, terminated: torch.Tensor) -> torch.Tensor:
        """+1 for every step: [...] float32."""
        return torch.ones(terminated.shape, dtype=torch.float32, device=terminated.device)  # [...]
