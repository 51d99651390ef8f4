"""The gridworld env baselines of ``bench_core.py``'s env section: the recorded valid actions it replays and
``LeanGridEnv``, the fair plain-Python baseline run under ``gymnasium.vector.SyncVectorEnv``.

Split out of ``bench_core.py`` (the 600-line limit of scripts/, ``tests/unit/test_layers.py``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch


def record_valid_actions(env: Any, steps: int, seed: int) -> torch.Tensor:
    """Random valid actions [T, A, E] from an untimed run from reset (the env is deterministic)."""
    g = torch.Generator().manual_seed(seed)
    state, _ = env.reset()
    acts = []
    for _ in range(steps):
        u = torch.rand((*state.cell.shape, 4), generator=g)  # [A, E, K]
        a = torch.where(env.valid_actions(state), u, -1.0).argmax(dim=-1)  # [A, E]
        acts.append(a)
        state = env.step(state, a).state
    return torch.stack(acts)  # [T, A, E]


class LeanGridEnv:
    """The fair env baseline: the gridworld as a competent user writes it for speed in plain Python.

    Same dynamics as ``GridWorldEnv`` (moves into walls stay put, cost -1, goal terminates, truncation at
    ``max_steps``), but a precomputed successor table, no action mask or info dict per step, and the observation
    from a precomputed per-cell table. Under the same ``SyncVectorEnv`` it visits the same cells.
    """

    def __init__(self, gmap: Any, max_steps: int) -> None:
        import gymnasium

        h, w = gmap.height, gmap.width
        walls = gmap.walls.tolist()
        moves = ((-1, 0), (0, 1), (1, 0), (0, -1))

        def nxt(r: int, c: int, dr: int, dc: int) -> int:
            rr, cc = r + dr, c + dc
            free = 0 <= rr < h and 0 <= cc < w and not walls[rr][cc]
            return rr * w + cc if free else r * w + c

        self._succ = [[nxt(r, c, dr, dc) for dr, dc in moves] for r in range(h) for c in range(w)]
        rs, cs = max(h - 1, 1), max(w - 1, 1)
        self._obs = [np.array([r / rs, c / cs], dtype=np.float32) for r in range(h) for c in range(w)]  # S x [D]
        self._start = gmap.start[0] * w + gmap.start[1]
        self._goal = gmap.goal[0] * w + gmap.goal[1]
        self._max = max_steps
        self.observation_space = gymnasium.spaces.Box(0.0, 1.0, shape=(2,), dtype=np.float32)
        self.action_space = gymnasium.spaces.Discrete(4)
        self.metadata: dict[str, Any] = {}
        self.render_mode = None
        self.spec = None
        self.np_random = None
        self._cell, self._t = self._start, 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Back to the start cell."""
        self._cell, self._t = self._start, 0
        return self._obs[self._cell], {}

    def step(self, action: int):
        """One move through the successor table."""
        self._cell = self._succ[self._cell][action]
        self._t += 1
        term = self._cell == self._goal
        return self._obs[self._cell], -1.0, term, (not term) and self._t >= self._max, {}

    def close(self) -> None:
        """Nothing to release."""

    @property
    def unwrapped(self) -> LeanGridEnv:
        """Itself (gymnasium's wrapper protocol)."""
        return self
