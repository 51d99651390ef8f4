"""``MountainCar``: Gymnasium's ``MountainCar-v0`` (Moore 1990), batched in torch, float64 state.

Dynamics are Gymnasium's ``MountainCarEnv`` as the same expressions: velocity += (action - 1) * 0.001 -
0.0025 * cos(3 * position), clipped to [-0.07, 0.07]; position += velocity, clipped to [-1.2, 0.6]; at the left
wall a negative velocity becomes 0. State ``(position, velocity)``; actions 0 accelerate left, 1 none,
2 right. Start position uniform in [-0.6, -0.4], velocity 0. Terminated when position >= 0.5 (and velocity
>= 0, Gymnasium's ``goal_velocity``); truncated at 200 steps; reward -1 every step (``reward_threshold`` -110).

Observation (D = 2): position and velocity scaled to [0, 1] from Gymnasium's own bounds, position in
[-1.2, 0.6] and velocity in [-0.07, 0.07] (both are clipped there by the dynamics).
"""

from __future__ import annotations

import torch

from somtd.envs.classic.common import ClassicControlEnv

MIN_POSITION = -1.2
MAX_POSITION = 0.6
MAX_SPEED = 0.07
GOAL_POSITION = 0.5
GOAL_VELOCITY = 0.0
FORCE = 0.001
GRAVITY = 0.0025


class MountainCar(ClassicControlEnv):
    """Batched ``MountainCar-v0``: A agents x E envs; see the module docstring and ``ClassicControlEnv``."""

    kind = "mountaincar"
    gym_id = "MountainCar-v0"
    default_max_steps = 200
    reward_threshold = -110.0
    num_actions = 3
    obs_dim = 2
    state_dim = 2
    action_names = ("left", "none", "right")
    obs_meaning = (
        "(position, velocity) of Gymnasium's MountainCar-v0 scaled to [0, 1] from position in [-1.2, 0.6] and "
        "velocity in [-0.07, 0.07]"
    )
    START_LOW = (-0.6, 0.0)
    START_HIGH = (-0.4, 0.0)
    STATE_LOW = (MIN_POSITION, -MAX_SPEED)
    STATE_HIGH = (MAX_POSITION, MAX_SPEED)
    OBS_LOW = STATE_LOW
    OBS_HIGH = STATE_HIGH

    def _dynamics(self, s: tuple[torch.Tensor, ...], actions: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """One step of Gymnasium's mountain-car update (same expressions and rounding): 2 x [...] float64."""
        position, velocity = s  # [...] each
        push = (actions - 1).to(torch.float64).mul_(FORCE)  # [...] (or broadcastable: model's [K, 1, 1])
        accel = torch.cos(3 * position).mul_(-GRAVITY).add_(push)  # [...]: push + cos(3 p) * (-gravity)
        velocity = (velocity + accel).clamp_(-MAX_SPEED, MAX_SPEED)  # [...]
        position = (position + velocity).clamp_(MIN_POSITION, MAX_POSITION)  # [...]
        velocity = velocity.masked_fill_((position == MIN_POSITION).logical_and_(velocity < 0), 0.0)  # [...]
        return position, velocity

    def _terminal(self, s: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """On top of the right hill: [...] bool."""
        return (s[0] >= GOAL_POSITION).logical_and_(s[1] >= GOAL_VELOCITY)  # [...]

    def _reward(self, terminated: torch.Tensor) -> torch.Tensor:
        """-1 for every step: [...] float32."""
        return torch.full(terminated.shape, -1.0, dtype=torch.float32, device=terminated.device)  # [...]
