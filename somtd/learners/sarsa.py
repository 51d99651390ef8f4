"""Sarsa(lambda) with eligibility traces (Sutton & Barto 2018, section 12.7), batched over agents and envs.

Model-free, on-policy: for the transition (S, A, R, S') of every env, A' is chosen epsilon-greedily from S'
with the weights before the update (the action the env then takes: ``act`` returns it), and

    delta = R + gamma * Q(S', A') - Q(S, A)        (R alone when S' is terminal)
    z    <- z + x(S, A)  (accumulating)   or   z <- max(z, x(S, A))  (replacing)
    w    <- w + step * delta * z
    z    <- gamma * lambda * z                      (cleared at the end of the env's episode)

``x(S, A)`` is the gradient of Q(S, A) in the weights: its features in the taken action's column. For tiles,
the T active tiles (ones: binary features, so ``replacing`` is the book's z_i = 1); for a Q-SOM the readout's
weights per neuron (the soft readout's normalised Gaussian g(S), or the winner's one-hot); for a table of
action values the one-hot of the state. ``step`` is the value's own step size: alpha / tilings for tiles,
``online.eta2`` for a SOM, ``agent.table.alpha`` for a table. A Q-SOM with ``online.refine`` also refines its
prototypes at the visited states as under Q-learning (eq. 3).

Traces are dense ``[A, E, F * K]`` tensors (F weights per action, K actions), one per env; with E > 1 the
weight step is the sum of the envs' steps. On truncation the target bootstraps from Q(S', A'') with A'' the
policy's action in S' (the env's next action is taken in the reset state), unless ``bootstrap_truncated`` is
off. The traces, the chosen next actions and their step are the learner's checkpoint state, so a resumed run
continues exactly.
"""

from __future__ import annotations

from typing import Any

import torch

from somtd.envs.base import EnvBase, StepResult
from somtd.learners.base import LearnerBase
from somtd.learners.td0 import epsilon_greedy
from somtd.som import sq_distances
from somtd.values.base import normalised_update

TRACES = ("replacing", "accumulating")


class TraceTarget:
    """What Sarsa(lambda) needs of an action-value function: features, the weights it steps, the step size.

    Built by ``trace_target`` for tiles (their own ``trace_*`` methods), Q-SOMs and tables of action values.
    """

    def __init__(self, value: Any) -> None:
        """Wrap ``value``; ``trace_target`` picks the subclass."""
        self.value = value

    def features(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Active feature indices [A, M, P] long in [0, F) and their activations [A, M, P] of obs [A, M, D]."""
        return self.value.trace_features(obs)  # [A, M, P], [A, M, P]

    def params(self) -> torch.Tensor:
        """The weights [A, F, K] the traces step (updated in place)."""
        return self.value.trace_params()  # [A, F, K]

    def step(self) -> torch.Tensor:
        """Step size per agent [A]."""
        return self.value.trace_step()  # [A]

    def after_update(self, obs: torch.Tensor, mask: torch.Tensor) -> None:
        """Bookkeeping after a weight step at visited obs [A, E, D] (mask [A, E]); default none."""


class _SomTarget(TraceTarget):
    """Q-SOM: features are the readout's weights per neuron; step ``eta2``; ``v`` kept = max_k q."""

    def features(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        v = self.value
        d2 = sq_distances(obs, v.w)  # [A, M, N]
        if v.readout == "winner":
            c = d2.argmin(dim=-1, keepdim=True)  # [A, M, 1]
            return c, torch.ones(c.shape, dtype=v.q.dtype, device=c.device)  # [A, M, 1], [A, M, 1]
        g = torch.softmax(v._soft_logits(d2), dim=-1)  # [A, M, N]
        idx = torch.arange(g.shape[-1], device=g.device).expand(g.shape)  # [A, M, N]
        return idx, g  # [A, M, N], [A, M, N]

    def params(self) -> torch.Tensor:
        return self.value.q  # [A, N, K]

    def step(self) -> torch.Tensor:
        return self.value.eta2  # [A]

    def after_update(self, obs: torch.Tensor, mask: torch.Tensor) -> None:
        v = self.value
        v.v = v.q.amax(dim=-1)  # [A, N]
        if v.refine:
            c = sq_distances(obs, v.w).argmin(dim=-1)  # [A, E]
            h = v._h_tab[v._h_idx.view(-1, 1), c] * mask.to(v.w.dtype).unsqueeze(-1)  # [A, E, N]
            v.w += normalised_update(h, obs, v.w, v.eta)  # [A, N, D]


class _TableTarget(TraceTarget):
    """A table of action values ``q`` [A, S, K] indexed by ``index_fn``: one-hot features, step ``alpha``."""

    def features(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        idx = self.value.index_fn(obs).unsqueeze(-1)  # [A, M, 1]
        return idx, torch.ones(idx.shape, dtype=self.value.q.dtype, device=idx.device)  # [A, M, 1], [A, M, 1]

    def params(self) -> torch.Tensor:
        return self.value.q  # [A, S, K]

    def step(self) -> torch.Tensor:
        return self.value.alpha  # [A]

    def after_update(self, obs: torch.Tensor, mask: torch.Tensor) -> None:
        if isinstance(getattr(self.value, "v", None), torch.Tensor):
            self.value.v = self.value.q.amax(dim=-1)  # [A, S]


def trace_target(value: Any) -> TraceTarget:
    """The ``TraceTarget`` of an action-value function; ``ValueError`` when Sarsa(lambda) cannot trace it."""
    from somtd.values.qsom import QSomMap

    if hasattr(value, "trace_features"):
        return TraceTarget(value)
    if isinstance(value, QSomMap):
        return _SomTarget(value)
    q = getattr(value, "q", None)
    if isinstance(q, torch.Tensor) and q.dim() == 3 and hasattr(value, "index_fn") and hasattr(value, "alpha"):
        return _TableTarget(value)
    raise ValueError(f"sarsa cannot keep traces over {type(value).__name__} (tiles, a Q-SOM or a table of Q)")


class Sarsa(LearnerBase):
    """Sarsa(lambda) on an action-value function (tiles, Q-SOM, table); hyperparameters are [A] tensors.

    Args:
        value: The ``ActionValueFunction``.
        gamma: Discount [A].
        epsilon: Exploration [A].
        trace_decay: The book's lambda [A].
        seeds: [A] int64 (the exploration streams, shared with ``epsilon_greedy``).
        env: The training env (its valid actions after each step, E for the traces).
        traces: ``replacing`` or ``accumulating``.
        bootstrap_truncated: Bootstrap from Q(S', A'') at truncation.
    """

    def __init__(
        self,
        value: Any,
        *,
        gamma: torch.Tensor,
        epsilon: torch.Tensor,
        trace_decay: torch.Tensor,
        seeds: torch.Tensor,
        env: EnvBase,
        traces: str = "replacing",
        bootstrap_truncated: bool = True,
    ) -> None:
        """Build it; the arguments are described in the class docstring."""
        if traces not in TRACES:
            raise ValueError(f"unknown traces {traces!r}; expected one of {', '.join(TRACES)}")
        self.value = value
        self.target = trace_target(value)
        self.gamma = gamma  # [A]
        self.epsilon = epsilon  # [A]
        self.decay = (gamma * trace_decay).to(torch.float32)  # [A] gamma * lambda
        self.seeds = seeds  # [A]
        self.env = env
        self.replacing = traces == "replacing"
        self.bootstrap_truncated = bootstrap_truncated
        p = self.target.params()  # [A, F, K]
        a, f, k = p.shape
        self.num_actions = k  # K
        self.z = torch.zeros(a, env.num_envs, f * k, dtype=p.dtype, device=p.device)  # [A, E, F*K]
        self._actions: torch.Tensor | None = None  # [A, E] actions of the current step
        self._step = -1
        self._next: torch.Tensor | None = None  # [A, E] A', chosen in learn for step _next_step
        self._next_step = -1

    def act(self, env: EnvBase, state: Any, obs: torch.Tensor, step: int, greedy: bool = False) -> torch.Tensor:
        """Actions [A, E]: the A' chosen by the last ``learn`` for this step, else epsilon-greedy over Q(obs, .)."""
        if not greedy and self._next is not None and self._next_step == step:
            actions = self._next  # [A, E]
        else:
            if obs is None:
                obs = env.observe(state)  # [A, E, D]
            q = self.value.q_values(obs)  # [A, E, K]
            valid = env.valid_actions(state)  # [A, E, K]
            actions = epsilon_greedy(q, valid, self.epsilon, self.seeds, step, greedy, self.eval_ties)  # [A, E]
        if not greedy:
            self._actions, self._step = actions, step
        return actions

    def learn(self, obs: torch.Tensor, result: StepResult, active: torch.Tensor) -> torch.Tensor:
        """One Sarsa(lambda) step for the transition obs -> result of active agents; returns delta [A, E]."""
        if self._actions is None:
            raise RuntimeError("Sarsa.learn needs the actions of a preceding act(greedy=False)")
        a_now, step = self._actions, self._step  # [A, E]
        e = obs.shape[1]  # E
        q_all = self.value.q_values(torch.cat([obs, result.obs, result.next_obs], dim=1))  # [A, 3E, K]
        q_s, q_post, q_next = q_all[:, :e], q_all[:, e : 2 * e], q_all[:, 2 * e :]  # [A, E, K] each
        valid_post = self.env.valid_actions(result.state)  # [A, E, K]
        a_next = epsilon_greedy(q_post, valid_post, self.epsilon, self.seeds, step + 1, False)  # [A, E]
        done = result.terminated | result.truncated  # [A, E]
        if bool(done.any()):  # S' is not the state the env acts in next: the policy's action in S'
            valid_next = self.env.valid_actions_obs(result.next_obs)  # [A, E, K]
            a_end = epsilon_greedy(q_next, valid_next, self.epsilon, self.seeds, step + 1, False)  # [A, E]
            a_boot = torch.where(done, a_end, a_next)  # [A, E]
        else:
            a_boot = a_next  # [A, E]
        q_boot = torch.gather(q_next, 2, a_boot.unsqueeze(-1)).squeeze(-1)  # [A, E]
        boot = ~result.terminated  # [A, E]
        if not self.bootstrap_truncated:
            boot = boot & ~result.truncated  # [A, E]
        y = result.reward + self.gamma.view(-1, 1) * torch.where(boot, q_boot, torch.zeros_like(q_boot))  # [A, E]
        delta = y - torch.gather(q_s, 2, a_now.unsqueeze(-1)).squeeze(-1)  # [A, E]
        mask = active.view(-1, 1).expand_as(delta)  # [A, E]
        delta = torch.where(mask, delta, torch.zeros_like(delta))  # [A, E]
        # z <- z + x(S, A) or max(z, x(S, A)), in the taken action's column
        idx, act = self.target.features(obs)  # [A, E, P], [A, E, P]
        pos = idx * self.num_actions + a_now.unsqueeze(-1)  # [A, E, P]
        if self.replacing:
            self.z.scatter_reduce_(2, pos, act, reduce="amax")  # [A, E, F*K]
        else:
            self.z.scatter_add_(2, pos, act)  # [A, E, F*K]
        # w <- w + step * sum_e delta_e z_e
        p = self.target.params()  # [A, F, K]
        dw = torch.bmm(delta.unsqueeze(1), self.z).squeeze(1)  # [A, F*K]
        p.view(p.shape[0], -1).add_(self.target.step().view(-1, 1) * dw)  # [A, F*K]
        self.target.after_update(obs, mask)
        self.z.mul_(self.decay.view(-1, 1, 1)).masked_fill_(done.unsqueeze(-1), 0.0)  # [A, E, F*K]
        self._next, self._next_step = a_next, step + 1
        return delta

    def state_dict(self) -> dict[str, Any]:
        """Traces, the chosen next actions and their step: a resumed run acts and learns on exactly."""
        nxt = self._next.clone() if self._next is not None else None
        return {"z": self.z.clone(), "next": nxt, "next_step": self._next_step}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` returned (the traces' shape must match)."""
        if state["z"].shape != self.z.shape:
            raise ValueError(f"sarsa traces shape {tuple(state['z'].shape)} does not match {tuple(self.z.shape)}")
        self.z.copy_(state["z"])
        self._next = state["next"].clone() if state["next"] is not None else None
        self._next_step = int(state["next_step"])
