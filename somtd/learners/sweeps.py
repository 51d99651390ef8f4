"""Value sweeps at the prototypes (``agent.planning.sweeps``): fitted value iteration through the env's exact model.

Before the first env step, every neuron's prototype w_n is taken as a state (``EnvBase.states_from_obs``) and
its output weight set to the best held one-level look-ahead score,

    v_n <- max over valid a of  R_h(w_n, a) + gamma^h * (terminal ? 0 : V(f^h(w_n, a))),

where f^h and R_h hold action a for h = ``agent.lookahead_repeat`` model steps (``lookahead.held``: the held
look-ahead's own edges, scored by ``lookahead.held_q``, the scorer of its leaves) and V is the map's own readout.
Both readouts are averagers in Gordon's sense (1995): V(x) is a convex combination of the v_n (soft: a normalised
Gaussian; winner: one of them), so the sweep is a max-norm non-expansion, a contraction for gamma < 1 and, with
gamma = 1, one wherever every policy reaches a terminal state; unlike semi-gradient backups
(``somtd.learners.planning``) it cannot diverge. Sweeps are Jacobi (every neuron from the previous sweep's
weights) and stop per agent at max |dv| < ``agent.planning.sweep_tol`` or after ``agent.planning.sweeps``
sweeps: an agent's sweeps depend on its own map only, so agent a of a population equals its solo run.

The prototypes do not move during the sweeps, so the successors' readout features are computed once per call:
soft readout [A, N*K, N] float32 (4 * A * N^2 * K bytes: 97 MB for 10 agents of 900 neurons and K = 3),
winner readout [A, N*K] long; each sweep is then one matrix-vector product per agent (soft) or a gather
(winner) and a max.
The result lives in the value function's output weights, which checkpoints carry. A resumed run builds its
population as a new one does (pre-classification, then these sweeps) before the checkpoint's weights replace the
result: the same floats, at the sweeps' cost once more. The sweeps take no env steps: they use the model at the
prototypes only.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch

from somtd.envs.base import EnvBase, EnvProtocolError
from somtd.learners import lookahead
from somtd.values.som_value import SomValueMap

MAX_SWEEPS = 1 << 20
"""The most sweeps ``agent.planning.sweeps`` accepts."""


@dataclass(frozen=True)
class SweepReport:
    """What ``sweep_values`` did, per agent."""

    sweeps: torch.Tensor
    """[A] long: sweeps run (the last one's change was below the tolerance, or the cap was reached)."""
    residual: torch.Tensor
    """[A] float32: max |dv| of the agent's last sweep."""


def check_env(env: EnvBase, value: Any) -> None:
    """Raise ``EnvProtocolError`` (one line naming ``agent.planning.sweeps``) where the sweeps cannot run."""
    key = "agent.planning.sweeps"
    if type(value) is not SomValueMap:
        raise EnvProtocolError(f"{key}: needs the SOM value map (agent.value: som), got {type(value).__name__}")
    for cap, what in (("states_from_obs", "states_from_obs(obs), its states at observations"), ("model", "model")):
        if not env.supports(cap):
            raise EnvProtocolError(f"{key}: needs an env with {what}; {env.describe()} has none, use 0")


def _successor_values(value: SomValueMap, feat: torch.Tensor) -> torch.Tensor:
    """V [A, N*K] of the successors from their ``features`` ``feat`` with the current output weights.

    The winner readout is ``value_from`` (a gather, exact); the soft one is one matrix-vector product per agent
    (``torch.mv``): ``value_from``'s batched product picks its kernel by the batch size A, so its floats for
    agent a would differ by an ulp between a population and a solo run, and the sweeps amplify that.
    """
    if value.readout == "winner":
        return value.value_from(feat)  # [A, N*K]
    return torch.stack([torch.mv(feat[i], value.v[i]) for i in range(feat.shape[0])])  # [A, N*K]


PROGRESS_SECONDS = 10.0
"""Long sweeps call ``progress`` at most this often (a tiny ``sweep_tol`` may never be met in float32)."""


def sweep_values(
    learner: Any,
    env: EnvBase,
    max_sweeps: int,
    tol: float,
    progress: Callable[[int, float], None] | None = None,
) -> SweepReport:
    """Run the value sweeps on ``learner.value`` (a ``SomValueMap``) in place; returns what each agent did.

    ``learner`` is a ``TD0Model`` (its ``value``, ``gamma`` [A], ``model_reward`` and ``lookahead_repeat``, the
    hold h). Agent a stops after the sweep whose max |dv| is below ``tol`` (its weights are that sweep's) or
    after ``max_sweeps``. Memory: the successors' features (the module docstring), computed once.
    ``progress(sweeps_done, largest max |dv| among the agents still sweeping)`` is called every
    ``PROGRESS_SECONDS`` while they run (the caller prints it: this layer writes nothing).
    """
    value = learner.value
    check_env(env, value)
    a, n, d = value.w.shape  # A, N, D
    state = env.states_from_obs(value.w)  # [A, N] envs at the prototypes
    edge, _, disc = lookahead.held(env, state, learner.lookahead_repeat, learner.gamma, True, successors=False)
    k = edge.reward.shape[2]  # K
    feat = value.features(edge.next_obs.reshape(a, n * k, d))  # [A, N*K, N] soft, [A, N*K] winner
    valid = edge.valid  # [A, N, K]
    ninf = torch.full(valid.shape, -torch.inf, dtype=value.v.dtype, device=value.v.device)  # [A, N, K]
    some = valid.any(dim=-1)  # [A, N]: a neuron without a valid action keeps its weight
    active = torch.ones(a, dtype=torch.bool, device=value.v.device)  # [A]
    sweeps = torch.zeros(a, dtype=torch.int64)  # [A]
    residual = torch.zeros(a, dtype=torch.float32)  # [A]
    last = time.monotonic()
    for i in range(max_sweeps):
        v_next = _successor_values(value, feat).view(a, n, k)  # [A, N, K]
        q = torch.where(valid, lookahead.held_q(edge, disc, v_next), ninf)  # [A, N, K]
        new = torch.where(some, q.amax(dim=-1), value.v)  # [A, N]
        change = (new - value.v).abs().amax(dim=-1)  # [A]
        value.v.copy_(torch.where(active.view(-1, 1), new, value.v))  # [A, N]: stopped agents keep theirs
        on = active.cpu()  # [A]
        sweeps += on.to(torch.int64)  # [A]
        residual = torch.where(on, change.cpu(), residual)  # [A]
        active = active & ~(change < tol)  # [A] (a NaN change keeps sweeping to the cap)
        if not bool(active.any()):
            break
        if progress is not None and time.monotonic() - last >= PROGRESS_SECONDS:
            last = time.monotonic()
            progress(i + 1, float(torch.where(on, residual, 0.0).max()))
    return SweepReport(sweeps=sweeps, residual=residual)


__all__ = ["MAX_SWEEPS", "PROGRESS_SECONDS", "SweepReport", "check_env", "sweep_values"]
