"""``Acrobot``: Gymnasium's ``Acrobot-v1`` (Sutton 1996, the "book" dynamics), batched in torch, float64 state.

Dynamics, constants and integrator are Gymnasium's ``AcrobotEnv``: two links of length 1 m and mass 1 kg,
centres of mass at 0.5 m, moments of inertia 1, g = 9.8, torque -1 / 0 / +1 on the joint between the links
(actions 0, 1, 2), one classic Runge-Kutta 4 step of dt = 0.2 s per action (Gymnasium's ``rk4`` over
``[0, dt]``, the same expressions in the same order), then both angles wrapped into [-pi, pi] and the
velocities clipped to [-4 pi, 4 pi] and [-9 pi, 9 pi]. No torque noise. State ``(theta1, theta2, dtheta1,
dtheta2)``; start states uniform in [-0.1, 0.1]^4, rounded to float32 as Gymnasium does. Terminated when the
free end is more than one link length above the pivot (-cos(theta1) - cos(theta1 + theta2) > 1); truncated at
500 steps; reward -1 per step, 0 for the terminating one (``reward_threshold`` -100).

Observation (D = 6): Gymnasium's ``(cos theta1, sin theta1, cos theta2, sin theta2, dtheta1, dtheta2)``
scaled to [0, 1] from its own bounds: [-1, 1] for the cosines and sines, [-4 pi, 4 pi] and [-9 pi, 9 pi] for
the velocities.

Acrobot is chaotic: a one-ulp difference of a cosine (torch and NumPy may round some transcendental values
differently) grows over an episode, so parity with Gymnasium holds to 1e-6 for the first ~100 steps of an
episode and in distribution (episode lengths) after that.
"""

from __future__ import annotations

import torch

from somtd.envs.classic.common import PI, ClassicControlEnv, angle_wrap

DT = 0.2
LINK_LENGTH_1 = 1.0
LINK_MASS_1 = 1.0
LINK_MASS_2 = 1.0
LINK_COM_POS_1 = 0.5
LINK_COM_POS_2 = 0.5
LINK_MOI = 1.0
MAX_VEL_1 = 4 * PI
MAX_VEL_2 = 9 * PI
GRAVITY = 9.8


def _dsdt(theta1: torch.Tensor, theta2: torch.Tensor, dtheta1: torch.Tensor, dtheta2: torch.Tensor, a: torch.Tensor):
    """Gymnasium's ``AcrobotEnv._dsdt`` ("book" dynamics): the time derivative, four [...] float64 tensors."""
    m1, m2, l1, lc1, lc2 = LINK_MASS_1, LINK_MASS_2, LINK_LENGTH_1, LINK_COM_POS_1, LINK_COM_POS_2
    i1 = i2 = LINK_MOI
    g = GRAVITY
    cos2 = torch.cos(theta2)  # [...]
    sin2 = torch.sin(theta2)  # [...]
    d1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * cos2) + i1 + i2  # [...]
    d2 = m2 * (lc2**2 + l1 * lc2 * cos2) + i2  # [...]
    phi2 = m2 * lc2 * g * torch.cos(theta1 + theta2 - PI / 2.0)  # [...]
    phi1 = (
        -m2 * l1 * lc2 * dtheta2**2 * sin2
        - 2 * m2 * l1 * lc2 * dtheta2 * dtheta1 * sin2
        + (m1 * lc1 + m2 * l1) * g * torch.cos(theta1 - PI / 2)
        + phi2
    )  # [...]
    ddtheta2 = (a + d2 / d1 * phi1 - m2 * l1 * lc2 * dtheta1**2 * sin2 - phi2) / (m2 * lc2**2 + i2 - d2**2 / d1)
    ddtheta1 = -(d2 * ddtheta2 + phi1) / d1  # [...]
    return dtheta1, dtheta2, ddtheta1, ddtheta2


class Acrobot(ClassicControlEnv):
    """Batched ``Acrobot-v1``: A agents x E envs; see the module docstring and ``ClassicControlEnv``."""

    kind = "acrobot"
    gym_id = "Acrobot-v1"
    default_max_steps = 500
    reward_threshold = -100.0
    num_actions = 3
    obs_dim = 6
    state_dim = 4
    action_names = ("torque_-1", "torque_0", "torque_+1")
    obs_meaning = (
        "(cos theta1, sin theta1, cos theta2, sin theta2, dtheta1, dtheta2) of Gymnasium's Acrobot-v1 scaled to "
        "[0, 1] from [-1, 1] for cos and sin, [-4 pi, 4 pi] for dtheta1 and [-9 pi, 9 pi] for dtheta2"
    )
    START_LOW = (-0.1,) * 4
    START_HIGH = (0.1,) * 4
    START_FLOAT32 = True
    STATE_LOW = (-PI, -PI, -MAX_VEL_1, -MAX_VEL_2)
    STATE_HIGH = (PI, PI, MAX_VEL_1, MAX_VEL_2)
    OBS_LOW = (-1.0, -1.0, -1.0, -1.0, -MAX_VEL_1, -MAX_VEL_2)
    OBS_HIGH = (1.0, 1.0, 1.0, 1.0, MAX_VEL_1, MAX_VEL_2)

    def _dynamics(self, s: tuple[torch.Tensor, ...], actions: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """One rk4 step of dt = 0.2 s, wrap and clip, as Gymnasium's ``step``: 4 x [...] float64."""
        torque = actions.to(torch.float64) - 1.0  # [...]: AVAIL_TORQUE[a] = -1, 0, +1
        dt = DT - 0.0  # Gymnasium: t[i + 1] - t[i] with t = [0, dt]
        dt2 = dt / 2.0
        k1 = _dsdt(*s, torque)  # 4 x [...]
        k2 = _dsdt(*(y + dt2 * k for y, k in zip(s, k1, strict=True)), torque)  # 4 x [...]
        k3 = _dsdt(*(y + dt2 * k for y, k in zip(s, k2, strict=True)), torque)  # 4 x [...]
        k4 = _dsdt(*(y + dt * k for y, k in zip(s, k3, strict=True)), torque)  # 4 x [...]
        # y0 + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4), left to right as NumPy evaluates it
        ns = [
            y + (a + 2 * b).add_(2 * c).add_(d).mul_(dt / 6.0) for y, a, b, c, d in zip(s, k1, k2, k3, k4, strict=True)
        ]  # 4 x [...]
        return (
            angle_wrap(ns[0], -PI, PI),  # [...]
            angle_wrap(ns[1], -PI, PI),  # [...]
            ns[2].clamp_(-MAX_VEL_1, MAX_VEL_1),  # [...]
            ns[3].clamp_(-MAX_VEL_2, MAX_VEL_2),  # [...]
        )

    def _terminal(self, s: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """The free end above the bar: [...] bool."""
        return (-torch.cos(s[0]) - torch.cos(s[1] + s[0])) > 1.0  # [...]

    def _reward(self, terminated: torch.Tensor) -> torch.Tensor:
        """-1 per step, 0 for the terminating one: [...] float32."""
        return terminated.to(torch.float32) - 1.0  # [...]

    def _raw_obs(self, s: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, ...]:
        """(cos theta1, sin theta1, cos theta2, sin theta2, dtheta1, dtheta2): 6 x [...] float64."""
        th1, th2, dth1, dth2 = s  # [...] each
        return th1.cos(), th1.sin(), th2.cos(), th2.sin(), dth1, dth2

    def _raw_cm(self, s: tuple[torch.Tensor, ...], packed: torch.Tensor) -> torch.Tensor:
        """The raw observation component-major: [6, ...] float64."""
        return torch.stack(self._raw_obs(s), dim=0)  # [6, ...]

    def _state_from_raw(self, raw: torch.Tensor) -> torch.Tensor:
        """Angles from their (cos, sin) pairs by atan2, velocities as they are: [..., 4] float64."""
        th1 = torch.atan2(raw[..., 1], raw[..., 0])  # [...]
        th2 = torch.atan2(raw[..., 3], raw[..., 2])  # [...]
        return torch.stack((th1, th2, raw[..., 4], raw[..., 5]), dim=-1)  # [..., 4]
