"""``agent.learner: braitenberg``: the classic Khepera obstacle avoider, a non-learning reference policy.

Drive forward while the six front and side IR sensors (0 left side, 1 left 45, 2 front left, 3 front right,
4 right 45, 5 right side; the two back sensors are ignored) all read at most ``agent.braitenberg.threshold``
(a fraction of the sensor range, the observation is reading / 1023); otherwise turn on the spot away from the
side that reads more (left sensors 0-2 summed against right sensors 3-5; a tie turns left). It uses the
Khepera env's 3 actions (0 turn left, 1 turn right, 2 forward), reads only the observation (never the model)
and learns nothing. The threshold is per agent, so a sweep or a population can tune it in one batch.
"""

from __future__ import annotations

from typing import Any

import torch

from somtd.envs.base import EnvBase, StepResult
from somtd.learners.base import LearnerBase

TURN_LEFT, TURN_RIGHT, FORWARD = 0, 1, 2
"""The Khepera env's action indices."""
LEFT_SENSORS = (0, 1, 2)
"""Left side, left 45 deg, front left."""
RIGHT_SENSORS = (3, 4, 5)
"""Front right, right 45 deg, right side."""


class Braitenberg(LearnerBase):
    """Forward unless a front/side sensor reads above the threshold, then turn away from the busier side."""

    def __init__(self, threshold: torch.Tensor) -> None:
        """Policy of agents with per-agent ``threshold`` [A] (fractions of the sensor range, in [0, 1])."""
        self.threshold = threshold  # [A]

    def act(self, env: EnvBase, state: Any, obs: torch.Tensor, step: int, greedy: bool = False) -> torch.Tensor:
        """Actions [A, E] from the observations ``obs`` [A, E, 8]; deterministic (``greedy`` changes nothing)."""
        if obs.shape[-1] < 6:
            raise ValueError(f"braitenberg needs the Khepera's 8 IR readings, got observations of {obs.shape[-1]}")
        left = obs[..., list(LEFT_SENSORS)]  # [A, E, 3]
        right = obs[..., list(RIGHT_SENSORS)]  # [A, E, 3]
        near = torch.maximum(left.amax(-1), right.amax(-1))  # [A, E]
        thr = self.threshold.to(obs.device, obs.dtype).view(-1, 1)  # [A, 1]
        turn = torch.where(left.sum(-1) > right.sum(-1), TURN_RIGHT, TURN_LEFT)  # [A, E]
        return torch.where(near > thr, turn, FORWARD).to(torch.int64)  # [A, E]

    def learn(self, obs: torch.Tensor, result: StepResult, active: torch.Tensor) -> torch.Tensor:
        """Nothing to learn: zeros [A, E]."""
        return torch.zeros_like(result.reward)  # [A, E]
