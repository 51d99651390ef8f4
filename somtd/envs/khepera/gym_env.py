"""Gymnasium front-ends of the Khepera env: ``KheperaGymEnv`` (one robot) and ``KheperaVectorEnv`` (N robots).

``register()`` registers ``somtd/Khepera-v0`` (idempotent) with both entry points::

    import gymnasium as gym
    from somtd.envs.khepera.gym_env import register
    register()
    env = gym.make("somtd/Khepera-v0", arena="office", render_mode="rgb_array")
    venv = gym.make_vec("somtd/Khepera-v0", num_envs=8, vectorization_mode="vector_entry_point")

Observations are float32 [8] in [0, 1] (IR readings / 1023), actions Discrete(3): 0 left, 1 right, 2 forward.
Episodes are truncated by the env itself after ``max_steps`` (no TimeLimit wrapper needed). The vector env
auto-resets in the same step (``AutoresetMode.SAME_STEP``): the returned observation of a finished robot is
the first of its next episode, the last one is in ``info["final_obs"]`` (where ``info["_final_obs"]``).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from somtd.envs.khepera.arena import Arena
from somtd.envs.khepera.env import KheperaEnv, KheperaState
from somtd.envs.khepera.robot import NUM_ACTIONS, NUM_SENSORS, KheperaParams

ENV_ID = "somtd/Khepera-v0"


def register() -> None:
    """Register ``somtd/Khepera-v0`` with gymnasium (single and vector entry points); safe to call twice."""
    if ENV_ID in gym.registry:
        return
    gym.register(
        id=ENV_ID,
        entry_point="somtd.envs.khepera.gym_env:KheperaGymEnv",
        vector_entry_point="somtd.envs.khepera.gym_env:KheperaVectorEnv",
    )


def render_world(
    env: KheperaEnv, pose: np.ndarray, readings: np.ndarray | None = None, px_per_m: float = 500.0
) -> np.ndarray:
    """Top-down RGB image [H, W, 3] uint8 of the arena with the robot at ``pose`` [3] and its sensor rays.

    Rays are drawn from the rim over the sensor range, red in proportion to the reading ``readings`` [8]
    (raw 0..1023, default: noise-free readings at ``pose``).
    """
    from PIL import Image, ImageDraw

    arena, params, rays = env.arena, env.params, env.geometry.rays
    w, h = arena.size
    pad = 10
    width, height = int(round(w * px_per_m)) + 2 * pad, int(round(h * px_per_m)) + 2 * pad

    def px(x: float, y: float) -> tuple[float, float]:
        return pad + x * px_per_m, height - pad - y * px_per_m

    img = Image.new("RGB", (width, height), (60, 60, 60))
    draw = ImageDraw.Draw(img)
    draw.rectangle([px(0, h), px(w, 0)], fill=(235, 225, 200))  # the desk
    for box in arena.boxes:
        corners = [px(float(x), float(y)) for x, y in box.corners()]
        draw.polygon(corners, fill=(150, 100, 50), outline=(90, 60, 30))
    for c in arena.circles:
        (cx, cy), r = c.center, c.radius
        draw.ellipse([px(cx - r, cy + r), px(cx + r, cy - r)], fill=(150, 100, 50), outline=(90, 60, 30))
    x, y, th = (float(v) for v in pose)
    if readings is None:
        readings = env.geometry.sensor_values(np.asarray(pose, dtype=np.float64)[None])[0]  # [8]
    c, s = math.cos(th), math.sin(th)
    for k in range(rays.origin.shape[0]):
        shade = float(np.clip(readings[k] / 1023.0, 0.0, 1.0))
        col = (int(80 + 175 * shade), int(80 * (1 - shade)), int(80 * (1 - shade)))
        for j in range(rays.origin.shape[1]):
            o, u = rays.origin[k, j], rays.direction[k, j]
            a = o + rays.t_rim[k, j] * u  # [2] rim point, body frame
            b = o + rays.length[k, j] * u  # [2] end of range
            pa = (x + c * a[0] - s * a[1], y + s * a[0] + c * a[1])
            pb = (x + c * b[0] - s * b[1], y + s * b[0] + c * b[1])
            draw.line([px(*pa), px(*pb)], fill=col, width=1)
    r = params.body_radius
    draw.ellipse([px(x - r, y + r), px(x + r, y - r)], fill=(40, 140, 60), outline=(20, 70, 30))
    draw.line([px(x, y), px(x + c * r, y + s * r)], fill=(255, 255, 255), width=2)
    return np.asarray(img, dtype=np.uint8)  # [H, W, 3]


class KheperaGymEnv(gym.Env):
    """One Khepera robot as a ``gymnasium.Env`` (a ``KheperaEnv`` with A = E = 1 underneath)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        arena: Arena | str = "office",
        params: KheperaParams | None = None,
        max_steps: int = 50,
        render_mode: str | None = None,
    ):
        """Build it; the arguments are described in the class docstring."""
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            modes = self.metadata["render_modes"]
            raise ValueError(f"render_mode must be one of {modes}, got {render_mode!r}")
        self.render_mode = render_mode
        self.env = KheperaEnv(
            arena, params, num_agents=1, num_envs=1, max_steps=max_steps, seeds=torch.zeros(1, dtype=torch.int64)
        )
        self.observation_space = spaces.Box(0.0, 1.0, (NUM_SENSORS,), dtype=np.float32)
        self.action_space = spaces.Discrete(NUM_ACTIONS)
        self._state: KheperaState | None = None
        self._last_pose = np.zeros(3)  # [3]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset; see the class docstring."""
        super().reset(seed=seed)
        if seed is not None or self._state is None:
            s = seed if seed is not None else int(self.np_random.integers(0, 2**31 - 1))
            self.env.seeds = torch.tensor([s], dtype=torch.int64)  # [1]
            self._state, obs = self.env.reset()
        else:
            self._state, obs = self.env.reset_worlds(self._state, torch.ones(1, 1, dtype=torch.bool))
        self._last_pose = self._state.pose[0, 0].numpy().copy()  # [3]
        return obs[0, 0].numpy(), {"pose": self._last_pose.copy()}

    def step(self, action):
        """Step; see the class docstring."""
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        res = self.env.step(self._state, torch.tensor([[int(action)]], dtype=torch.int64))
        self._state = res.state
        self._last_pose = res.info["pose"][0, 0].numpy().copy()  # [3]
        info = {k: v[0, 0].numpy() if v.dim() > 2 else v[0, 0].item() for k, v in res.info.items()}
        return (
            res.next_obs[0, 0].numpy(),
            float(res.reward[0, 0]),
            bool(res.terminated[0, 0]),
            bool(res.truncated[0, 0]),
            info,
        )

    def render(self):
        """Render; see the class docstring."""
        if self.render_mode != "rgb_array":
            return None
        return render_world(self.env, self._last_pose)


class KheperaVectorEnv(VectorEnv):
    """``num_envs`` Khepera robots (independent worlds) as a native ``VectorEnv`` (SAME_STEP autoreset)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10, "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        arena: Arena | str = "office",
        params: KheperaParams | None = None,
        max_steps: int = 50,
        render_mode: str | None = None,
        **kwargs: Any,
    ):
        """Build it; the arguments are described in the class docstring."""
        if kwargs:
            raise TypeError(f"unexpected arguments {sorted(kwargs)}")
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.env = KheperaEnv(
            arena, params, num_agents=1, num_envs=num_envs, max_steps=max_steps, seeds=torch.zeros(1, dtype=torch.int64)
        )
        self.single_observation_space = spaces.Box(0.0, 1.0, (NUM_SENSORS,), dtype=np.float32)
        self.single_action_space = spaces.Discrete(NUM_ACTIONS)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._state: KheperaState | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset; see the class docstring."""
        if seed is not None:
            self._np_random_seed = seed
            self.env.seeds = torch.tensor([seed], dtype=torch.int64)  # [1]
        self._state, obs = self.env.reset()
        return obs[0].numpy(), {}

    def step(self, actions):
        """Step; see the class docstring."""
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        act = torch.as_tensor(np.asarray(actions), dtype=torch.int64).reshape(1, self.num_envs)  # [1, N]
        res = self.env.step(self._state, act)
        self._state = res.state
        done = (res.terminated | res.truncated)[0].numpy()  # [N]
        info: dict[str, Any] = {k: v[0].numpy() for k, v in res.info.items()}
        if done.any():
            info["final_obs"] = res.next_obs[0].numpy()  # [N, 8]
            info["_final_obs"] = done
        return (
            res.obs[0].numpy(),
            res.reward[0].numpy().astype(np.float64),
            res.terminated[0].numpy(),
            res.truncated[0].numpy(),
            info,
        )

    def render(self):
        """Render; see the class docstring."""
        if self.render_mode != "rgb_array" or self._state is None:
            return None
        return render_world(self.env, self._state.pose[0, 0].numpy())
