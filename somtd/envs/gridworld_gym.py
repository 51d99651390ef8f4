"""Gymnasium 1.x front-ends of the gridworld.

``GridWorldEnv`` is a single env written in plain Python (no torch; numpy only for the observation), the same
dynamics as the batched ``somtd.envs.gridworld.GridWorld`` implemented independently: it is the reference the
batched env is tested against and the baseline it is benchmarked against. It accepts every action of
``Discrete(4)``: a blocked move (into a wall or off the grid) leaves the agent in place at a cost of -1.
``info["action_mask"]`` (np.int8 [4], 1 = the move is in A(s)) comes with every reset and step, together with
``info["t"]`` (moves in the episode so far) and, on steps, ``info["blocked"]``. The episode is truncated after
``max_episode_steps`` moves (None: never) unless the last move terminated it.

``GridWorldVectorEnv`` is a native ``gymnasium.vector.VectorEnv`` over the batched torch env (A = 1, E =
``num_envs``), numpy in and out. It follows ``AutoresetMode.SAME_STEP`` (the batched env resets finished envs
inside ``step``): the returned observation of a finished env is already the start cell, and the successor
observation is in ``infos["final_obs"]`` (object array, ``infos["_final_obs"]`` marks the finished envs) with
that transition's info in ``infos["final_info"]``. The infos are laid out exactly as
``gymnasium.vector.SyncVectorEnv`` in SAME_STEP mode lays out those of ``GridWorldEnv`` (the tests check
this). ``reset(options={"reset_mask": m})`` resets only the envs where the bool array ``m`` [E] is True.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from somtd.envs.gridworld import MOVES, GridMap, GridState, GridWorld, load_map

_COLOURS = {
    "free": (245, 242, 232),
    "wall": (133, 94, 66),  # wooden blocks
    "start": (196, 224, 196),
    "goal": (60, 170, 80),
    "agent": (40, 90, 210),
}


def _as_map(map_name: str | GridMap) -> GridMap:
    return map_name if isinstance(map_name, GridMap) else load_map(map_name)


class GridWorldEnv(gymnasium.Env):
    """Single gridworld env in plain Python. Actions 0 up, 1 right, 2 down, 3 left; obs (r/(H-1), c/(W-1))."""

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 8}

    def __init__(
        self,
        map_name: str | GridMap = "paper17",
        max_episode_steps: int | None = 1000,
        render_mode: str | None = None,
        cell_pixels: int = 16,
    ) -> None:
        """Build it; the arguments are described in the class docstring."""
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.grid_map = _as_map(map_name)
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        self.cell_pixels = cell_pixels
        self._h, self._w = self.grid_map.height, self.grid_map.width
        self._walls = self.grid_map.walls.tolist()
        self._rs, self._cs = max(self._h - 1, 1), max(self._w - 1, 1)
        self.observation_space = spaces.Box(0.0, 1.0, shape=(2,), dtype=np.float32)
        self.action_space = spaces.Discrete(4)
        self._pos = self.grid_map.start
        self._t = 0

    def _free(self, r: int, c: int) -> bool:
        return 0 <= r < self._h and 0 <= c < self._w and not self._walls[r][c]

    def _obs(self) -> np.ndarray:
        r, c = self._pos
        return np.array([r / self._rs, c / self._cs], dtype=np.float32)

    def _mask(self) -> np.ndarray:
        r, c = self._pos
        return np.array([self._free(r + dr, c + dc) for dr, dc in MOVES], dtype=np.int8)

    @property
    def position(self) -> tuple[int, int]:
        """Current (row, col)."""
        return self._pos

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset; see the class docstring."""
        super().reset(seed=seed)
        self._pos = self.grid_map.start
        self._t = 0
        return self._obs(), {"action_mask": self._mask(), "t": 0}

    def step(self, action):
        """Step; see the class docstring."""
        a = int(action)
        if not 0 <= a < 4:
            raise ValueError(f"action must be in 0..3, got {action!r}")
        dr, dc = MOVES[a]
        r, c = self._pos[0] + dr, self._pos[1] + dc
        blocked = not self._free(r, c)
        if not blocked:
            self._pos = (r, c)
        self._t += 1
        terminated = self._pos == self.grid_map.goal
        truncated = (not terminated) and self.max_episode_steps is not None and self._t >= self.max_episode_steps
        info = {"action_mask": self._mask(), "t": self._t, "blocked": blocked}
        return self._obs(), -1.0, terminated, truncated, info

    def render(self):
        """Render; see the class docstring."""
        if self.render_mode == "ansi":
            rows = [list(line) for line in self.grid_map.to_text().splitlines()]
            rows[self._pos[0]][self._pos[1]] = "A"
            return "\n".join("".join(row) for row in rows) + "\n"
        if self.render_mode == "rgb_array":
            p = self.cell_pixels
            img = np.empty((self._h, self._w, 3), dtype=np.uint8)
            img[...] = _COLOURS["free"]
            img[self.grid_map.walls] = _COLOURS["wall"]
            img[self.grid_map.start] = _COLOURS["start"]
            img[self.grid_map.goal] = _COLOURS["goal"]
            img = np.repeat(np.repeat(img, p, axis=0), p, axis=1)
            r, c = self._pos
            m = max(p // 5, 1)
            img[r * p + m : (r + 1) * p - m, c * p + m : (c + 1) * p - m] = _COLOURS["agent"]
            return img
        return None


class GridWorldVectorEnv(VectorEnv):
    """``num_envs`` gridworlds stepped as one batched torch env; numpy in and out, SAME_STEP autoreset."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        map_name: str | GridMap = "paper17",
        max_episode_steps: int | None = 1000,
        device: str | torch.device = "cpu",
        render_mode: str | None = None,
    ) -> None:
        """Build it; the arguments are described in the class docstring."""
        if render_mode is not None:
            raise ValueError("GridWorldVectorEnv does not render")
        self.grid_map = _as_map(map_name)
        self.num_envs = num_envs
        self.max_episode_steps = max_episode_steps
        self.render_mode = None
        max_steps = max_episode_steps if max_episode_steps is not None else 2**62
        self.env = GridWorld(
            self.grid_map, 1, num_envs, max_steps, seeds=torch.zeros(1, dtype=torch.int64), device=device
        )
        self.single_observation_space = spaces.Box(0.0, 1.0, shape=(2,), dtype=np.float32)
        self.single_action_space = spaces.Discrete(4)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._state: GridState | None = None

    @property
    def state(self) -> GridState | None:
        """The batched env state (A = 1)."""
        return self._state

    def _mask(self, cells: torch.Tensor) -> np.ndarray:
        return self.env.cell_valid(cells).to(torch.int8).cpu().numpy()  # [E, K]

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        """Reset; see the class docstring."""
        if isinstance(seed, (list, tuple)):
            seed = seed[0] if seed else None
        super().reset(seed=seed)
        if seed is not None:  # the dynamics are deterministic; kept for the protocol
            self.env.seeds = torch.tensor([seed], dtype=torch.int64, device=self.env.device)  # [A]
        fresh, _ = self.env.reset()
        reset_mask = None if options is None else options.get("reset_mask")
        if reset_mask is not None and self._state is not None:
            m = torch.as_tensor(np.asarray(reset_mask, dtype=bool), device=self.env.device)  # [E]
            m = m.view(1, -1)  # [A, E]
            self._state = GridState(
                cell=torch.where(m, fresh.cell, self._state.cell),  # [A, E]
                t=torch.where(m, fresh.t, self._state.t),  # [A, E]
            )
        else:
            self._state = fresh
        obs = self.env.cell_obs(self._state.cell)[0].cpu().numpy()  # [E, D]
        every = np.ones(self.num_envs, dtype=bool)
        info = {"action_mask": self._mask(self._state.cell[0]), "_action_mask": every}
        info.update({"t": self._state.t[0].cpu().numpy(), "_t": every.copy()})
        return obs, info

    def step(self, actions):
        """Step; see the class docstring."""
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        a = torch.as_tensor(np.asarray(actions), dtype=torch.int64, device=self.env.device)  # [E]
        a = a.view(1, -1)  # [A, E]
        if a.shape[1] != self.num_envs:
            raise ValueError(f"expected {self.num_envs} actions, got {a.shape[1]}")
        if bool(((a < 0) | (a >= 4)).any()):
            raise ValueError("actions must be in 0..3")
        res = self.env.step(self._state, a)
        self._state = res.state
        obs = res.obs[0].cpu().numpy()  # [E, D]
        rewards = res.reward[0].cpu().numpy().astype(np.float64)  # [E]
        terminated = res.terminated[0].cpu().numpy()  # [E]
        truncated = res.truncated[0].cpu().numpy()  # [E]
        done = terminated | truncated  # [E]
        live = ~done  # [E]
        t_step = res.info["t"][0].cpu().numpy()  # [E]
        blocked = res.info["blocked"][0].cpu().numpy()  # [E]
        infos: dict[str, Any] = {
            "action_mask": self._mask(res.state.cell[0]),
            "_action_mask": np.ones(self.num_envs, dtype=bool),
            "t": np.where(done, 0, t_step),
            "_t": np.ones(self.num_envs, dtype=bool),
        }
        if live.any():
            infos["blocked"], infos["_blocked"] = blocked & live, live
        if done.any():
            next_obs = res.next_obs[0].cpu().numpy()  # [E, D]
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                final_obs[i] = next_obs[i].copy()
            succ = self.env.state_index(res.next_obs[0])  # [E]
            infos["final_obs"], infos["_final_obs"] = final_obs, done.copy()
            infos["final_info"] = {
                "action_mask": self._mask(succ) * done[:, None].astype(np.int8),
                "_action_mask": done.copy(),
                "t": np.where(done, t_step, 0),
                "_t": done.copy(),
                "blocked": blocked & done,
                "_blocked": done.copy(),
            }
            infos["_final_info"] = done.copy()
        return obs, rewards, terminated, truncated, infos
