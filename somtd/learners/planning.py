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
from somtd.learners._planning_kernels import draw_slots, plan_backups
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
        self.fused = True  # CPU: the static-feature backups run in one numba call (False: the torch ops)
        self._pending: tuple[torch.Tensor, ...] | None = None  # the look-ahead of the last training act
        self._buf: dict[str, torch.Tensor] | None = None
        self._ptr = 0  # next slot to write (shared: every agent writes E slots per step)
        self._filled = 0  # slots holding a look-ahead
        self._step = 0  # the training step of the last act (keys the planning draws)
        # With static value features (a SOM without refinement) the features of every remembered state are kept
        # next to it: "obs" [A, B(, N)] and "next_obs" [A, B, K(, N)] (winners, or soft weights), so a backup
        # evaluates nothing but the output weights. Derived data: not checkpointed, rebuilt after a load.
        self._fbuf: dict[str, torch.Tensor] | None = None
        self._pending_feat: torch.Tensor | None = None  # features of the last act's successors [A, E*K(, N)]
        self._obs_feat: torch.Tensor | None = None  # features of the last learned states [A, E(, N)]

    def _static(self) -> bool:
        """Whether the value's features stay valid across updates (``SomValueMap`` without refinement)."""
        return bool(getattr(self.value, "static_features", lambda: False)())

    def act(self, env: EnvBase, state: Any, obs: torch.Tensor, step: int, greedy: bool = False) -> torch.Tensor:
        """``TD0Model.act``, remembering the training act's look-ahead for the buffer."""
        if greedy:
            return super().act(env, state, obs, step, greedy=True)
        pred = env.model(state)
        if self._static():
            # the look-ahead's features are evaluated once here and remembered for the planning backups
            a, e, k, d = pred.next_obs.shape  # A, E, K, D
            self._pending_feat = self.value.features(pred.next_obs.reshape(a, e * k, d))  # [A, E*K(, N)]
            v_next = self.value.value_from(self._pending_feat).view(a, e, k)  # [A, E, K]
            q = self.q_from(v_next, pred.reward, pred.terminated)  # [A, E, K]
        else:
            q = self.score(pred.next_obs, pred.reward, pred.terminated)  # [A, E, K]
        valid = pred.valid  # [A, E, K]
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
        if self._ptr + e <= self.capacity:
            slots = slice(self._ptr, self._ptr + e)  # no wrap: a plain slice copy (the same writes, no index_put)
        else:
            slots = (self._ptr + torch.arange(e, device=obs.device)) % self.capacity  # [E]
        self._buf["obs"][:, slots] = obs  # [A, E, D]
        self._buf["next_obs"][:, slots] = nxt  # [A, E, K, D]
        self._buf["reward"][:, slots] = rew  # [A, E, K]
        self._buf["terminated"][:, slots] = term  # [A, E, K]
        self._buf["valid"][:, slots] = valid  # [A, E, K]
        self._remember_features(slots, a, e, k)
        self._ptr = (self._ptr + e) % self.capacity
        self._filled = min(self._filled + e, self.capacity)

    def _remember_features(self, slots: torch.Tensor | slice, a: int, e: int, k: int) -> None:
        """Store this step's features next to its look-aheads (static features and a buffer under 512 MiB)."""
        f_next, f_obs = self._pending_feat, self._obs_feat
        self._pending_feat = self._obs_feat = None
        if f_next is None or f_obs is None:
            self._fbuf = None
            return
        per = f_obs.shape[2] if f_obs.dim() == 3 else 1  # N (soft weights) or 1 (winner)
        if a * self.capacity * (k + 1) * per * f_obs.element_size() > 512 << 20:
            self._fbuf = None
            return
        if self._fbuf is None:
            if self._filled:  # e.g. after a load: rebuild from the remembered states
                self._fbuf = self._features_of_buffer()
            else:
                b = self.capacity
                self._fbuf = {
                    "obs": f_obs.new_zeros((a, b, *f_obs.shape[2:])),  # [A, B(, N)]
                    "next_obs": f_next.new_zeros((a, b, k, *f_next.shape[2:])),  # [A, B, K(, N)]
                }
        self._fbuf["obs"][:, slots] = f_obs  # [A, E(, N)]
        self._fbuf["next_obs"][:, slots] = f_next.view(a, e, k, *f_next.shape[2:])  # [A, E, K(, N)]

    def _features_of_buffer(self) -> dict[str, torch.Tensor]:
        """Features of every remembered state, evaluated from the buffer (after ``load_state_dict``)."""
        buf = self._buf
        a, b, k, d = buf["next_obs"].shape  # A, B, K, D
        f_obs = self.value.features(buf["obs"])  # [A, B(, N)]
        f_next = self.value.features(buf["next_obs"].reshape(a, b * k, d))  # [A, B*K(, N)]
        return {"obs": f_obs, "next_obs": f_next.view(a, b, k, *f_next.shape[2:])}

    def state_dict(self) -> dict[str, Any]:
        """The remembered look-aheads, for checkpoints (a resumed run replays the same states)."""
        return {"buf": dict(self._buf) if self._buf is not None else {}, "ptr": self._ptr, "filled": self._filled}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore the remembered look-aheads of ``state_dict``."""
        self._buf = dict(state["buf"]) or None
        self._ptr, self._filled = int(state["ptr"]), int(state["filled"])
        self._fbuf = None  # derived from the buffer; rebuilt on the next remembered step

    def _draw_index(self, j: int) -> torch.Tensor:
        """The buffer slots [A, M] of backup j of this step (counter-based, per agent)."""
        counter = self._step * self.planning_steps + j
        return rng.randint(self.seeds, rng.STREAM_PLANNING, counter, (self.planning_batch,), self._filled)  # [A, M]

    def _draw_indices(self) -> torch.Tensor:
        """Every backup's slots of this step [A, P*M] in one RNG call, equal to P calls of ``_draw_index``.

        The seeds are repeated per backup with the backup's counter as a tensor: element for element the same
        SplitMix64 keys and positions as the separate draws.
        """
        p, m = self.planning_steps, self.planning_batch
        a = self.seeds.shape[0]
        seeds = self.seeds.repeat_interleave(p)  # [A*P]
        counters = (self._step * p + torch.arange(p, device=seeds.device)).repeat(a).unsqueeze(-1)  # [A*P, 1]
        idx = rng.randint(seeds, rng.STREAM_PLANNING, counters, (m,), self._filled)  # [A*P, M]
        return idx.view(a, p * m)  # [A, P*M]

    def _draw(self, j: int) -> dict[str, torch.Tensor]:
        """The remembered look-aheads of backup j of this step (see ``_gather``)."""
        return self._gather(self._draw_index(j))

    def _gather(self, idx: torch.Tensor) -> dict[str, torch.Tensor]:
        """The remembered look-aheads at slots idx [A, M].

        obs [A, M, D], next_obs [A, M, K, D], reward / terminated / valid [A, M, K].
        """
        return {key: self._gather_feat(t, idx) for key, t in self._buf.items()}

    def _backup(self, q: torch.Tensor, valid: torch.Tensor, v_obs, mask: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """Targets max_a q [A, M] over valid actions and the mask of backups that apply ([A, M] each)."""
        q = torch.where(valid, q, torch.full_like(q, -torch.inf))  # [A, M, K]
        y = q.amax(dim=-1)  # [A, M]
        ok = mask & valid.any(dim=-1)  # [A, M]
        if self.lower_only:
            ok = ok & (y < v_obs())  # [A, M]
        return torch.where(ok, y, torch.zeros_like(y)), ok  # [A, M], [A, M]

    def plan(self, active: torch.Tensor) -> None:
        """``planning_steps`` batched backups on remembered states, for agents where ``active`` [A].

        When the value's features are static (a SOM without refinement: the prototypes never move), every
        backup's states are drawn first and their features (winners or soft weights) evaluated in ONE batched
        call; the backups then run in order on the output weights only, with exactly the arithmetic of
        ``score`` and ``update`` (the same targets and values, a fraction of the work). On CPU the draw and all
        P backups run in two numba calls (``_planning_kernels``: the remembered features are read in place;
        the same slots, and output weights equal to the torch ops within float rounding); CUDA, or a feature
        buffer over 512 MiB, runs the torch ops (``_plan_torch``).
        """
        m = self.planning_batch
        mask = active.view(-1, 1).expand(-1, m)  # [A, M]
        value = self.value
        if not (hasattr(value, "static_features") and value.static_features()):
            for j in range(self.planning_steps):
                b = self._draw(j)
                q = self.score(b["next_obs"], b["reward"], b["terminated"])  # [A, M, K]
                y, ok = self._backup(q, b["valid"], lambda b=b: value.value(b["obs"]), mask)  # [A, M], [A, M]
                value.update(b["obs"], y, ok)  # [A, M]
            return
        p = self.planning_steps
        if self.fused and self._fbuf is not None and value.v.device.type == "cpu":
            # the fused kernels: every backup's slots in one call (the same integers as ``_draw_indices``), then
            # every backup of this step in one call, reading the buffers in place
            idx = draw_slots(self.seeds, rng.STREAM_PLANNING, self._step * p, p, m, self._filled)  # [A, P*M]
            plan_backups(
                value.v,
                idx,
                (self._fbuf["obs"], self._fbuf["next_obs"]),
                self._buf,
                active,
                self.gamma,
                value.eta2,
                steps=p,
                batch=m,
                soft=value.readout == "soft",
                model_reward=self.model_reward,
                lower_only=self.lower_only,
                h_tab=value._h_tab,
                h_idx=value._h_idx,
            )
            return
        self._plan_torch(self._draw_indices(), mask)

    def _plan_torch(self, idx: torch.Tensor, mask: torch.Tensor) -> None:
        """The static-feature backups of ``plan`` as torch ops (CUDA, and feature buffers over 512 MiB).

        ``idx`` [A, P*M] are this step's drawn slots, ``mask`` [A, M] the active agents.
        """
        p, m, value = self.planning_steps, self.planning_batch, self.value
        buf = self._buf
        a, _, k, d = buf["next_obs"].shape  # A, B, K, D
        # only what the backups read: the rewards, flags and features (not the remembered states themselves)
        allb = {key: self._gather_feat(buf[key], idx) for key in ("reward", "terminated", "valid")}  # [A, P*M, K]
        if self._fbuf is not None:
            f_obs_all = self._gather_feat(self._fbuf["obs"], idx)  # [A, P*M(, N)]
            f_next_all = self._gather_feat(self._fbuf["next_obs"], idx)  # [A, P*M, K(, N)]
            f_next_all = f_next_all.reshape(a, -1, *f_next_all.shape[3:])  # [A, P*M*K(, N)]
        else:
            nxt = self._gather_feat(buf["next_obs"], idx).reshape(a, p * m * k, d)  # [A, P*M*K, D]
            states = torch.cat((nxt, self._gather_feat(buf["obs"], idx)), dim=1)  # [A, P*M*(K+1), D]
            feats = value.features(states)  # [A, P*M*(K+1)(, N)]
            f_next_all, f_obs_all = feats[:, : p * m * k], feats[:, p * m * k :]  # [A, P*M*K(, N)], [A, P*M(, N)]
        gamma = self.gamma.view(-1, 1, 1)  # [A, 1, 1]
        # the parts of every backup that do not depend on the output weights, for all P backups at once
        can = mask.repeat(1, p) & allb["valid"].any(dim=-1)  # [A, P*M]
        for j in range(p):
            rows, rows_k = slice(j * m, (j + 1) * m), slice(j * m * k, (j + 1) * m * k)
            f_obs = f_obs_all[:, rows]  # [A, M(, N)]
            v_next = value.value_from(f_next_all[:, rows_k]).view(a, m, k)  # [A, M, K]
            # ``score``'s arithmetic (``q_from``) and ``_backup``'s, with scalar fills (the same floats)
            q = gamma * torch.where(allb["terminated"][:, rows], 0.0, v_next)  # [A, M, K]
            if self.model_reward:
                q = q + allb["reward"][:, rows]  # [A, M, K]
            y = torch.where(allb["valid"][:, rows], q, -torch.inf).amax(dim=-1)  # [A, M]
            ok = can[:, rows]  # [A, M]
            v_obs = value.value_from(f_obs) if self.lower_only else None  # [A, M]
            if v_obs is not None:
                ok = ok & (y < v_obs)  # [A, M]
            y = torch.where(ok, y, 0.0)  # [A, M]
            # V(s) before the update is v_obs where the backup applies (see ``update_from``)
            value.update_from(f_obs, y, ok, before=None if v_obs is None else torch.where(ok, v_obs, 0.0))

    @staticmethod
    def _gather_feat(f: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        """Rows idx [A, R] of a buffer [A, B, ...] -> [A, R, ...] (one ``index_select`` of whole rows)."""
        a, b = f.shape[0], f.shape[1]
        flat = (idx + torch.arange(a, device=idx.device).unsqueeze(-1) * b).reshape(-1)  # [A*R]
        rows = torch.index_select(f.reshape(a * b, -1), 0, flat)  # [A*R, prod(...)]
        return rows.view(a, idx.shape[1], *f.shape[2:])  # [A, R, ...]

    def learn(self, obs: torch.Tensor, result: StepResult, active: torch.Tensor) -> torch.Tensor:
        """The real TD(0) update, then remember this step's look-aheads and plan; returns the TD error [A, E]."""
        if self._pending is not None and self._pending_feat is not None:
            # TD0Model.learn with the learned states' features kept for the buffer (the same update)
            y = self.targets(result)  # [A, E]
            self._obs_feat = self.value.features(obs)  # [A, E(, N)]
            td = self.value.update_from(self._obs_feat, y, active.view(-1, 1).expand_as(y))  # [A, E]
        else:
            td = super().learn(obs, result, active)  # [A, E]
        if self._pending is not None:
            self._remember(obs)
            self._pending = None
            if self.planning_steps:
                self.plan(active)
        return td
