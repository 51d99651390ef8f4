"""Sarsa(lambda): the trace arithmetic of the book's boxed algorithm on one tile per state, by hand."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import torch

from somtd.envs.base import StepResult
from somtd.learners.sarsa import Sarsa, trace_target
from somtd.values.tiles import TileCoder, TileQ


def _setup(traces: str, lam: float = 0.5, gamma: float = 1.0):
    coder = TileCoder(1, 1, 4, 4096)  # one tiling of 4 tiles over [0, 1]: tile = floor(4 x)
    q = TileQ(coder, 2, torch.zeros(1), torch.tensor([0.5]))  # alpha 0.5, one tiling: step 0.5
    env = SimpleNamespace(
        num_envs=1,
        valid_actions=lambda state: torch.ones(1, 1, 2, dtype=torch.bool),
        valid_actions_obs=lambda obs: torch.ones(*obs.shape[:-1], 2, dtype=torch.bool),
    )
    learner = Sarsa(
        q,
        gamma=torch.tensor([gamma]),
        epsilon=torch.zeros(1),
        trace_decay=torch.tensor([lam]),
        seeds=torch.zeros(1, dtype=torch.int64),
        env=env,
        traces=traces,
    )
    return q, env, learner


def _obs(x: float) -> torch.Tensor:
    return torch.tensor([[[x]]])  # [1, 1, 1]


def _step(learner, env, x: float, x_next: float, reward: float, step: int, done: bool = False):
    a = learner.act(env, None, _obs(x), step)  # [1, 1]
    res = StepResult(
        state=None,
        obs=_obs(x_next),
        next_obs=_obs(x_next),
        reward=torch.tensor([[reward]]),
        terminated=torch.tensor([[done]]),
        truncated=torch.zeros(1, 1, dtype=torch.bool),
    )
    return a, learner.learn(_obs(x), res, torch.ones(1, dtype=torch.bool))


@pytest.mark.parametrize("traces", ["replacing", "accumulating"])
def test_revisited_state_trace_and_weights_follow_the_book(traces: str) -> None:
    q, env, learner = _setup(traces)
    # step 0: tile 0 -> tile 0, reward -1: delta = -1, z = e(0, a0), w(0, a0) = 0.5 * -1
    a0, d0 = _step(learner, env, 0.1, 0.15, -1.0, 0)
    assert d0.item() == -1.0
    col0 = a0.item()
    assert q.w[0, 0, col0].item() == -0.5
    assert learner.z[0, 0, 0 * 2 + col0].item() == 0.5  # decayed by gamma * lambda after the step
    # step 1 from the same tile: the action A' of learn is the one act returns
    a1 = learner.act(env, None, _obs(0.15), 1)
    assert torch.equal(a1, learner._next)
    _, d1 = _step(learner, env, 0.15, 0.9, -1.0, 1)
    col1 = a1.item()
    z_before = (1.0 if traces == "replacing" else 1.5) if col1 == col0 else 1.0
    q_s = -0.5 if col1 == col0 else 0.0
    assert d1.item() == pytest.approx(-1.0 - q_s)
    assert learner.z[0, 0, col1].item() == pytest.approx(0.5 * z_before)
    # terminal: traces cleared
    _step(learner, env, 0.9, 0.95, -1.0, 2, done=True)
    assert learner.z.abs().sum().item() == 0.0


def test_state_dict_round_trips_the_traces_and_next_action() -> None:
    q, env, learner = _setup("replacing")
    _step(learner, env, 0.1, 0.4, -1.0, 0)
    state = learner.state_dict()
    _, _, fresh = _setup("replacing")
    fresh.load_state_dict(state)
    assert torch.equal(fresh.z, learner.z) and torch.equal(fresh._next, learner._next)
    assert fresh._next_step == 1


def test_unknown_value_kind_is_refused() -> None:
    with pytest.raises(ValueError, match="cannot keep traces"):
        trace_target(object())
