"""Planning over remembered look-aheads (Dyna-style) for the model-based TD(0) learner.

``TD0Model`` already asks the env's model, at every visited state s, for (r(s, a), f(s, a), terminal(s, a)) of
every action and the valid mask. ``PlanningTD0`` keeps those look-aheads in a ring buffer per agent (the
``planning_buffer`` most recent visited states of its E envs) and, after each real TD(0) update, performs
``planning_steps`` extra value-iteration backups, each on ``planning_batch`` remembered states drawn uniformly
(counter-based, per agent):

    V(s) <- max over valid a of  r(s, a) + gamma * V(f(s, a))    (V(f) = 0 where f is terminal),

through the value function's own update (eq. 7 / the soft readout's rule / the table's eq. 5).

``lower_only`` (``agent.planning.lower_only``, default on): a backup only applies where its target is below the
current V(s). With an optimistic initialisation (``value_init`` at or above every true value: 0 with costs of
-1) value iteration from above only ever lowers values, so for a table this changes nothing; for the soft SOM
readout, whose semi-gradient update moves the neighbours of s too, two-sided backups under the max diverged
upward on paper17 (values ~1e37 within 20 episodes on 1-4 of 8 seeds, at every step size tried: the known
instability of value iteration with a generalising approximator), one-sided ones did not. Turn it off when
value_init is not optimistic. The backups use
no new env calls: they replay what the model said at the remembered state, which for a deterministic model is
the model itself; under a changing value function they re-evaluate it with the current V. With
``model_reward: false`` the look-ahead scores only gamma * V(f) and the backup target adds no reward either
(a backup cannot see the reward a model does not predict), as in the acting rule.

The buffer lives in the learner, not the value function; ``state_dict``/``load_state_dict`` carry it (the
remembered look-aheads, the write pointer and the fill count), and the training loop saves the learner's
``state_dict`` in checkpoints, so a resumed run with planning replays the same states as the uninterrupted
run. The draws use ``somtd.rng.STREAM_PLANNING`` keyed by the step of the last training act.
"""

from __future__ import annotations

from typing import Any

import torch

from somtd import rng
from somtd.envs.base import EnvBase, StepResult
from somtd.learners.td0 import TD0Model, epsilon_greedy
from somtd.values.base import ValueFunction


class PlanningTD0(TD0Model):
    """TD(0) with a model plus ``planning_steps`` Dyna backups per real step on remembered states."""

    def __init__(
        self,
        value: ValueFunction,
        *,
        planning_steps: int,
        planning_batch: int = 16,
        planning_buffer: int = 2048,
        lower_only: bool = True,
        **kwargs: Any,
    ) -> None:
        """``TD0Model(value, **kwargs)`` plus the planning options (``agent.planning.*``, see the module doc)."""
        super().__init__(value, **kwargs)
        if planning_steps < 0 or planning_batch < 1 or planning_buffer < 1:
            raise ValueError("planning_steps >= 0, planning_batch >= 1 and planning_buffer >= 1 are required")
        self.planning_steps = planning_steps
        self.planning_batch = planning_batch
        self.capacity = planning_buffer  # B
        self.lower_only = lower_only
        self._pending: tuple[torch.Tensor, ...] | None = None  # the look-ahead of the last training act
        self._buf: dict[str, torch.Tensor] | None = None
        self._ptr = 0  # next slot to write (shared: every agent writes E slots per step)
        self._filled = 0  # slots holding a look-ahead
        self._step = 0  # the training step of the last act (keys the planning draws)

    def act(self, env: EnvBase, state: Any, obs: torch.Tensor, step: int, greedy: bool = False) -> torch.Tensor:
        """``TD0Model.act``, remembering the training act's look-ahead for the buffer."""
        if greedy:
            return super().act(env, state, obs, step, greedy=True)
        pred = env.model(state)
        q, valid = self.score(pred.next_obs, pred.reward, pred.terminated), pred.valid  # [A, E, K], [A, E, K]
        self._pending = (pred.next_obs, pred.reward, pred.terminated, pred.valid)
        self._step = step
        return epsilon_greedy(q, valid, self.epsilon, self.seeds, step, greedy)  # [A, E]

    def _remember(self, obs: torch.Tensor) -> None:
        """Write this step's E look-aheads at obs [A, E, D] into the ring buffer."""
        nxt, rew, term, valid = self._pending
        a, e, k, d = nxt.shape  # A, E, K, D
        if self._buf is None:
            b = self.capacity
            self._buf = {
                "obs": obs.new_zeros(a, b, d),  # [A, B, D]
                "next_obs": nxt.new_zeros(a, b, k, d),  # [A, B, K, D]
                "reward": rew.new_zeros(a, b, k),  # [A, B, K]
                "terminated": term.new_zeros(a, b, k),  # [A, B, K]
                "valid": valid.new_zeros(a, b, k),  # [A, B, K]
            }
        slots = (self._ptr + torch.arange(e, device=obs.device)) % self.capacity  # [E]
        self._buf["obs"][:, slots] = obs  # [A, E, D]
        self._buf["next_obs"][:, slots] = nxt  # [A, E, K, D]
        self._buf["reward"][:, slots] = rew  # [A, E, K]
        self._buf["terminated"][:, slots] = term  # [A, E, K]
        self._buf["valid"][:, slots] = valid  # [A, E, K]
        self._ptr = (self._ptr + e) % self.capacity
        self._filled = min(self._filled + e, self.capacity)

    def state_dict(self) -> dict[str, Any]:
        """The remembered look-aheads, for checkpoints (a resumed run replays the same states)."""
        return {"buf": dict(self._buf) if self._buf is not None else {}, "ptr": self._ptr, "filled": self._filled}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore the remembered look-aheads of ``state_dict``."""
        self._buf = dict(state["buf"]) or None
        self._ptr, self._filled = int(state["ptr"]), int(state["filled"])

    def plan(self, active: torch.Tensor) -> None:
        """``planning_steps`` batched backups on remembered states, for agents where ``active`` [A]."""
        buf = self._buf
        m = self.planning_batch
        mask = active.view(-1, 1).expand(-1, m)  # [A, M]
        for j in range(self.planning_steps):
            counter = self._step * self.planning_steps + j
            idx = rng.randint(self.seeds, rng.STREAM_PLANNING, counter, (m,), self._filled)  # [A, M]
            obs = torch.gather(buf["obs"], 1, idx.unsqueeze(-1).expand(-1, -1, buf["obs"].shape[-1]))  # [A, M, D]
            k, d = buf["next_obs"].shape[2], buf["next_obs"].shape[3]  # K, D
            ix4 = idx.view(*idx.shape, 1, 1).expand(-1, -1, k, d)  # [A, M, K, D]
            nxt = torch.gather(buf["next_obs"], 1, ix4)  # [A, M, K, D]
            ix3 = idx.unsqueeze(-1).expand(-1, -1, k)  # [A, M, K]
            rew = torch.gather(buf["reward"], 1, ix3)  # [A, M, K]
            term = torch.gather(buf["terminated"], 1, ix3)  # [A, M, K]
            valid = torch.gather(buf["valid"], 1, ix3)  # [A, M, K]
            q = self.score(nxt, rew, term)  # [A, M, K]
            q = torch.where(valid, q, torch.full_like(q, -torch.inf))  # [A, M, K]
            y = q.amax(dim=-1)  # [A, M]
            ok = mask & valid.any(dim=-1)  # [A, M]
            if self.lower_only:
                ok = ok & (y < self.value.value(obs))  # [A, M]
            y = torch.where(ok, y, torch.zeros_like(y))  # [A, M]
            self.value.update(obs, y, ok)  # [A, M]

    def learn(self, obs: torch.Tensor, result: StepResult, active: torch.Tensor) -> torch.Tensor:
        """The real TD(0) update, then remember this step's look-aheads and plan; returns the TD error [A, E]."""
        td = super().learn(obs, result, active)  # [A, E]
        if self._pending is not None:
            self._remember(obs)
            self._pending = None
            if self.planning_steps:
                self.plan(active)
        return td
