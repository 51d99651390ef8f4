"""TD(0) value iteration with a model (paper section 3).

For every env and every action valid in its state the env's model predicts (next state, reward); the look-ahead
scores r + gamma * V(next) for all of them in one batched value call and takes the best valid action. The paper
writes argmin, but its rewards are costs (-1), so the best action maximises. Ties are broken at random (seeded,
per agent); the policy is epsilon-greedy over the valid actions. After the env step the target is
y = r + gamma * V(s') (y = r when s' is terminal; on truncation it bootstraps unless ``bootstrap_truncated`` is
off, which makes the time limit the end of the return, as the Khepera experiment with gamma = 1 needs).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from numba import njit

from somtd import rng
from somtd.envs.base import EnvBase, StepResult
from somtd.learners import lookahead as tree
from somtd.learners.base import LearnerBase
from somtd.values.base import ValueFunction
from somtd.values.som_value import SomValueMap


def first_true(mask: torch.Tensor) -> torch.Tensor:
    """Index of the first True along the last dim [..., K] -> [...] (0 where none)."""
    return mask.to(torch.uint8).argmax(dim=-1)  # [...]


@njit(cache=True, nogil=True)
def _explore_kernel(q, valid, eps, seeds, key, mode, out):  # noqa: PLR0912 - one pass, the torch ops' branches
    """``epsilon_greedy``'s decisions in one pass over [A, E]: the torch ops' choices, the same random bits.

    ``q`` [A, E, K] float32, ``valid`` [A, E, K] bool, ``eps`` [A] float64 (exact for float32 epsilon), ``seeds``
    [A] int64, ``key`` the ``rng.draw_key`` of the step's stream, ``mode`` 0 training, 1 greedy with the first
    best, 2 greedy with random ties; ``out`` [A, E] int64. Each step is the torch one's: the max of the valid
    scores (NaN propagating: then no action is best), best = valid and equal to it, argmax (first of equal
    maxima) of the best actions' uniforms or -1, and so on; a uniform is only drawn where it can change the
    argmax (a unique best needs none: every uniform is >= 0 > -1), which leaves the choice unchanged.
    """
    a_n, e_n, k_n = q.shape
    width = 2 * k_n + 1 if mode == 0 else k_n  # the uniforms per env of the draw
    ninf = np.float32(-np.inf)
    for a in range(a_n):
        h = rng.agent_state_u64(seeds[a], key)
        for e in range(e_n):
            base = e * width
            if mode == 0 and np.float64(rng.uniform_u64(h, base + 2 * k_n)) < eps[a]:
                bi, bs = 0, np.float32(-1.0)  # explore: argmax of the valid actions' uniforms, -1 elsewhere
                for k in range(k_n):
                    u = rng.uniform_u64(h, base + k_n + k) if valid[a, e, k] else np.float32(-1.0)
                    if u > bs:
                        bi, bs = k, u
                out[a, e] = bi
                continue
            mx, nan = ninf, False  # amax of where(valid, q, -inf)
            for k in range(k_n):
                if valid[a, e, k]:
                    x = q[a, e, k]
                    if x != x:
                        nan = True
                    elif x > mx:
                        mx = x
            first, count = 0, 0  # best actions: valid and equal to the max
            if not nan:
                for k in range(k_n):
                    if valid[a, e, k] and q[a, e, k] == mx:
                        if count == 0:
                            first = k
                        count += 1
            if count <= 1 or mode == 1:
                out[a, e] = first  # the only best (or none: 0), or the first best
                continue
            bi, bs = 0, np.float32(-1.0)  # a tie: argmax of the best actions' uniforms
            for k in range(k_n):
                if valid[a, e, k] and q[a, e, k] == mx:
                    u = rng.uniform_u64(h, base + k)
                    if u > bs:
                        bi, bs = k, u
            out[a, e] = bi


@njit(cache=True, nogil=True)
def _act_kernel(v_next, reward, terminated, valid, gamma, model_reward, eps, seeds, key, next_obs, q, out, chosen):  # noqa: ANN001, PLR0913
    """A training act of ``TD0Model`` after the look-ahead's values, in numba: q, the choice, the chosen successors.

    ``q`` [A, E, K] is ``q_from``'s float32 arithmetic (gamma * V, V = 0 at terminal successors, + r with
    ``model_reward``), ``out`` [A, E] the choice of ``_explore_kernel`` (training mode) on it, ``chosen`` [A, E, D]
    the observations of the chosen successors (``next_obs`` [A, E, K, D]): the same floats and actions as the
    torch ops.
    """
    a_n, e_n, k_n = q.shape
    zero = np.float32(0.0)
    for a in range(a_n):
        g = gamma[a]
        for e in range(e_n):
            for k in range(k_n):
                x = g * (zero if terminated[a, e, k] else v_next[a, e, k])
                q[a, e, k] = x + reward[a, e, k] if model_reward else x
    _explore_kernel(q, valid, eps, seeds, key, 0, out)
    for a in range(a_n):
        for e in range(e_n):
            k = out[a, e]
            for d in range(chosen.shape[2]):
                chosen[a, e, d] = next_obs[a, e, k, d]


@njit(cache=True, nogil=True)
def _targets_kernel(reward, v_next, terminated, truncated, gamma, boot_truncated, y):  # noqa: ANN001
    """``TD0Model.targets``' torch ops in one pass over [A, E] float32: r + gamma * (V(s') or 0), in their order."""
    zero = np.float32(0.0)
    for a in range(y.shape[0]):
        g = gamma[a]
        for e in range(y.shape[1]):
            boot = not terminated[a, e] and (boot_truncated or not truncated[a, e])
            y[a, e] = reward[a, e] + g * (v_next[a, e] if boot else zero)


_FUSED_EXPLORE = True
"""Whether ``epsilon_greedy`` runs ``_explore_kernel`` on CPU (private switch: off gives the torch ops, for the
paired benchmark and the tests)."""


def _fused_explore(
    q: torch.Tensor, valid: torch.Tensor, epsilon: torch.Tensor, seeds: torch.Tensor, step: int, greedy: bool, ties: str
) -> torch.Tensor | None:
    """``epsilon_greedy`` by ``_explore_kernel`` [A, E], or None where it does not apply (off CPU, other dtypes)."""
    if not (
        _FUSED_EXPLORE
        and q.device.type == "cpu"
        and q.dtype == torch.float32
        and q.dim() == 3
        and valid.dtype == torch.bool
        and valid.shape == q.shape
        and isinstance(step, int)
        and seeds.shape == (q.shape[0],)
        and (greedy or (isinstance(epsilon, torch.Tensor) and epsilon.numel() == q.shape[0]))
    ):
        return None
    mode = 0 if not greedy else (2 if ties == "random" else 1)
    stream = rng.STREAM_EXPLORE if mode == 0 else rng.STREAM_EVAL_TIES
    a_n, e_n = q.shape[0], q.shape[1]  # A, E
    eps = np.zeros(a_n) if greedy else epsilon.detach().cpu().numpy().astype(np.float64).reshape(-1)  # [A]
    seeds_np = seeds.to(torch.int64).numpy()  # [A] (no copy when already int64)
    out = np.empty((a_n, e_n), dtype=np.int64)  # [A, E]
    key = np.uint64(rng.draw_key(stream, step))
    _explore_kernel(q.contiguous().numpy(), valid.contiguous().numpy(), eps, seeds_np, key, mode, out)
    return torch.from_numpy(out)  # [A, E]


def epsilon_greedy(
    q: torch.Tensor,
    valid: torch.Tensor,
    epsilon: torch.Tensor,
    seeds: torch.Tensor,
    step: int,
    greedy: bool,
    ties: str = "first",
) -> torch.Tensor:
    """Epsilon-greedy choice over valid actions from scores ``q`` [A, E, K]; returns [A, E] long.

    ``greedy``: epsilon 0, and exact ties among the best valid actions go to the lowest action index
    (``ties="first"``) or to one of them uniformly at random (``"random"``, ``logging.eval_ties``), drawn from
    ``STREAM_EVAL_TIES`` keyed by the agent's seed and ``step``: reproducible, no training stream touched, and
    a choice without a tie is the same under both rules.

    On CPU one fused pass (``_explore_kernel``) makes the torch ops' decisions from the same random bits
    (``tests/unit/test_fused_explore.py``); elsewhere the torch ops run.
    """
    fused = _fused_explore(q, valid, epsilon, seeds, step, greedy, ties)
    if fused is not None:
        return fused  # [A, E]
    q = torch.where(valid, q, torch.full_like(q, -torch.inf))  # [A, E, K]
    best = (q == q.amax(dim=-1, keepdim=True)) & valid  # [A, E, K]
    e, k = q.shape[1], q.shape[2]  # E, K
    if greedy:
        if ties == "random":
            u = rng.uniform(seeds, rng.STREAM_EVAL_TIES, step, (e, k))  # [A, E, K]
            return torch.where(best, u, torch.full_like(u, -1.0)).argmax(dim=-1)  # [A, E]
        return first_true(best)  # [A, E]
    # one draw per step serves tie-breaking, the exploration coin and the random action
    u = rng.uniform(seeds, rng.STREAM_EXPLORE, step, (e, 2 * k + 1))  # [A, E, 2K+1]
    neg = torch.full_like(q, -1.0)  # [A, E, K]
    a_greedy = torch.where(best, u[..., :k], neg).argmax(dim=-1)  # [A, E]
    a_random = torch.where(valid, u[..., k : 2 * k], neg).argmax(dim=-1)  # [A, E]
    explore = u[..., 2 * k] < epsilon.view(-1, 1)  # [A, E]
    return torch.where(explore, a_random, a_greedy)  # [A, E]


class TD0Model(LearnerBase):
    """TD(0) with one-step model look-ahead, batched over agents and envs; hyperparameters are [A] tensors."""

    def __init__(
        self,
        value: ValueFunction,
        *,
        gamma: torch.Tensor,
        epsilon: torch.Tensor,
        seeds: torch.Tensor,
        model_reward: bool = True,
        bootstrap_truncated: bool = True,
        lookahead_depth: int = 1,
        lookahead_repeat: int = 1,
        lookahead_greedy_only: bool = False,
    ) -> None:
        """Learner of ``value`` with per-agent ``gamma``, ``epsilon`` and ``seeds`` [A].

        ``model_reward``: the look-ahead adds r(s, a) (eq. 6); ``bootstrap_truncated``: bootstrap from V(s')
        at truncation; ``lookahead_depth`` > 1: act on the model's tree of that many steps, each edge held
        ``lookahead_repeat`` steps, in greedy acts only with ``lookahead_greedy_only``
        (``somtd.learners.lookahead``; the env needs ``model_states``).
        """
        self.value = value
        self.gamma = gamma  # [A]
        self.epsilon = epsilon  # [A]
        self.seeds = seeds  # [A]
        self.model_reward = model_reward
        self.bootstrap_truncated = bootstrap_truncated
        self.lookahead_depth = int(lookahead_depth)
        self.lookahead_repeat = int(lookahead_repeat)
        self.lookahead_greedy_only = bool(lookahead_greedy_only)
        # Feature reuse (``SomValueMap.reusable_features``: soft without refinement, winners on CPU): the last training
        # act's chosen successors [A, E, D], the features [A, E*K, N] (winners [A, E*K]) and values [A, E*K] of all its
        # successors and the actions [A, E], then the last
        # learn's next_obs [A, E, D] with its features [A, E, N]; with the versions of the prototypes (and of the
        # output weights) they are valid for.
        self._succ: tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, int, int] | None = None
        self._next: tuple[torch.Tensor, torch.Tensor, int] | None = None

    def _reuse(self, e: int, k: int) -> bool:
        """Whether the value's features of E x K successors can serve V(s') (and V(s)) bit for bit."""
        return isinstance(self.value, SomValueMap) and self.value.reusable_features(e, k)

    def score(self, next_obs: torch.Tensor, reward: torch.Tensor, terminated: torch.Tensor) -> torch.Tensor:
        """The one look-ahead scorer: r + gamma * V(next) [A, M, K] of predicted successors ``next_obs``.

        ``next_obs`` is [A, M, K, D], with rewards and terminal flags [A, M, K] (V = 0 at terminal successors;
        r only with ``model_reward``). The training act, planning backups and ``somtd.load``'s ``q`` all score
        here.
        """
        a, m, k, d = next_obs.shape  # A, M, K, D
        v_next = self.value.value(next_obs.reshape(a, m * k, d)).view(a, m, k)  # [A, M, K]
        return self.q_from(v_next, reward, terminated)  # [A, M, K]

    def q_from(self, v_next: torch.Tensor, reward: torch.Tensor, terminated: torch.Tensor) -> torch.Tensor:
        """``score``'s arithmetic on successor values ``v_next`` [A, M, K] already evaluated."""
        v_next = torch.where(terminated, torch.zeros_like(v_next), v_next)  # [A, M, K]
        q = self.gamma.view(-1, 1, 1) * v_next  # [A, M, K]
        if self.model_reward:
            q = q + reward  # [A, M, K]
        return q

    def lookahead(self, env: EnvBase, state: Any) -> tuple[torch.Tensor, torch.Tensor]:
        """Scores r(s, a) + gamma * V(f(s, a)) [A, E, K] of the env's model and the valid mask [A, E, K]."""
        pred = env.model(state)
        return self.score(pred.next_obs, pred.reward, pred.terminated), pred.valid  # [A, E, K], [A, E, K]

    def act(self, env: EnvBase, state: Any, obs: torch.Tensor, step: int, greedy: bool = False) -> torch.Tensor:
        """Epsilon-greedy actions [A, E] over the model's look-ahead scores.

        A training act whose successors' features can be reused (``_reuse``) keeps them for ``learn``. With
        ``lookahead_depth`` > 1 the scores are the tree's ``Q_d`` (``lookahead.tree_scores``, no feature reuse).
        """
        self._succ = None
        deep = self.lookahead_depth > 1 or self.lookahead_repeat > 1
        if deep and (greedy or not self.lookahead_greedy_only):
            q, valid = tree.tree_scores(self, env, state, self.lookahead_depth, self.lookahead_repeat)  # [A, E, K] x2
            return epsilon_greedy(q, valid, self.epsilon, self.seeds, step, greedy, self.eval_ties)  # [A, E]
        pred = env.model(state)
        a, e, k, d = pred.next_obs.shape  # A, E, K, D
        if greedy or not self._reuse(e, k):
            q = self.score(pred.next_obs, pred.reward, pred.terminated)  # [A, E, K]
            return epsilon_greedy(q, pred.valid, self.epsilon, self.seeds, step, greedy, self.eval_ties)  # [A, E]
        feat = self.value.features(pred.next_obs.reshape(a, e * k, d))  # [A, E*K, N]
        v_next = self.value.value_from(feat).view(a, e, k)  # [A, E, K]: score's values, the same floats
        fused = self._fused_act(pred, v_next, step)
        if fused is not None:
            actions, chosen_obs = fused  # [A, E], [A, E, D]
        else:
            q = self.q_from(v_next, pred.reward, pred.terminated)  # [A, E, K]
            actions = epsilon_greedy(q, pred.valid, self.epsilon, self.seeds, step, greedy, self.eval_ties)  # [A, E]
            # the chosen successors' observations (a copy: an env may reuse its buffers); their features and
            # values stay in the look-ahead's tensors, which are this learner's own, and ``learn`` takes their rows
            rows = (torch.arange(a * e, device=actions.device) * k).view(a, e) + actions  # [A, E]
            chosen_obs = pred.next_obs.reshape(a * e * k, d).index_select(0, rows.view(-1)).view(a, e, d)  # [A, E, D]
        self._succ = (chosen_obs, feat, v_next.view(a, e * k), actions, self.value.w._version, self.value.v._version)
        return actions

    def _fused_act(self, pred: Any, v_next: torch.Tensor, step: int) -> tuple[torch.Tensor, torch.Tensor] | None:
        """(actions [A, E], chosen successors [A, E, D]) by ``_act_kernel``, or None where it does not apply.

        It applies to a training act on CPU with float32 values, rewards and gamma, where ``q_from`` is this
        class's (a subclass's own scoring keeps the torch path) and the fused epsilon-greedy is on.
        """
        parts = (v_next, pred.reward, pred.next_obs, self.gamma)
        if not (
            _FUSED_EXPLORE
            and type(self).q_from is TD0Model.q_from
            and isinstance(step, int)
            and all(t.dtype == torch.float32 and t.device.type == "cpu" and t.is_contiguous() for t in parts)
            and pred.terminated.dtype == pred.valid.dtype == torch.bool
            and pred.reward.shape == pred.terminated.shape == pred.valid.shape == v_next.shape
            and self.seeds.shape == self.epsilon.shape == (v_next.shape[0],)
        ):
            return None
        a, e, k, d = pred.next_obs.shape  # A, E, K, D
        q = np.empty((a, e, k), dtype=np.float32)  # [A, E, K]
        out = np.empty((a, e), dtype=np.int64)  # [A, E]
        chosen = np.empty((a, e, d), dtype=np.float32)  # [A, E, D]
        eps = self.epsilon.detach().cpu().numpy().astype(np.float64)  # [A]
        seeds = self.seeds.to(torch.int64).numpy()  # [A] (no copy when already int64)
        flags = (pred.terminated.contiguous().numpy(), pred.valid.contiguous().numpy())  # [A, E, K] each
        key = np.uint64(rng.draw_key(rng.STREAM_EXPLORE, step))
        _act_kernel(
            v_next.numpy(), pred.reward.numpy(), *flags, self.gamma.numpy(), self.model_reward, eps, seeds, key,
            pred.next_obs.numpy(), q, out, chosen
        )  # fmt: skip
        return torch.from_numpy(out), torch.from_numpy(chosen)  # [A, E], [A, E, D]

    def targets(self, result: StepResult, v_next: torch.Tensor | None = None) -> torch.Tensor:
        """Y = r + gamma * V(s'), V(s') = 0 at terminal states (and at truncation unless bootstrapping).

        ``v_next`` [A, E] may pass V(s') already evaluated with the current output weights.
        """
        if v_next is None:
            v_next = self.value.value(result.next_obs)  # [A, E]
        parts = (result.reward, v_next, self.gamma)
        if all(t.dtype == torch.float32 and t.device.type == "cpu" and t.is_contiguous() for t in parts) and (
            result.reward.shape == v_next.shape == result.terminated.shape == result.truncated.shape
        ):
            y = np.empty(v_next.shape, dtype=np.float32)  # [A, E]
            flags = (result.terminated.contiguous().numpy(), result.truncated.contiguous().numpy())  # [A, E] each
            boot_trunc = self.bootstrap_truncated
            _targets_kernel(result.reward.numpy(), v_next.numpy(), *flags, self.gamma.numpy(), boot_trunc, y)
            return torch.from_numpy(y)  # [A, E]
        boot = ~result.terminated  # [A, E]
        if not self.bootstrap_truncated:
            boot = boot & ~result.truncated  # [A, E]
        v_next = torch.where(boot, v_next, torch.zeros_like(v_next))  # [A, E]
        return result.reward + self.gamma.view(-1, 1) * v_next  # [A, E]

    def learn(self, obs: torch.Tensor, result: StepResult, active: torch.Tensor) -> torch.Tensor:
        """TD(0) update of V(obs) toward r + gamma * V(s') for active agents; returns the TD error [A, E].

        After a training act that kept its successors' features (``act``), the features of s' are the
        chosen successor's (recomputed only in rows where s' differs from the model's prediction), V(s') is the
        look-ahead's where no row differs, and the features of s are the last step's s' (recomputed in rows
        that were reset): the same floats as evaluating them anew (``SomValueMap.features_taken`` and
        ``features_known``), half the readout work per step on an exact model. With refinement (winner readout)
        the features of s are searched anew (the prototypes moved) and passed to the update.
        """
        succ, self._succ = self._succ, None
        if succ is None or succ[4] != self.value.w._version or succ[0].shape != result.next_obs.shape:
            self._next = None
            y = self.targets(result)  # [A, E]
            mask = active.view(-1, 1).expand_as(y)  # [A, E]
            return self.value.update(obs, y, mask)  # [A, E]
        chosen_obs, succ_feat, succ_v, actions, version, v_version = succ  # [A, E, D], [A, E*K, N], [A, E*K], [A, E]
        if self.value.refine and succ_feat.dim() == 2:  # winners, prototypes refined: s's winners searched anew
            # in the same search as the rows of s' the model missed
            taken = self.value.winners_taken(result.next_obs, chosen_obs, succ_feat, succ_v, actions, obs)
            f_next, chosen_v, all_known, f_obs = taken  # [A, E], [A, E], bool, [A, E]
            if not (all_known and v_version == self.value.v._version):
                chosen_v = self.value.value_from(f_next)  # [A, E]
            self._next = None  # the update moves the prototypes
            mask = active.view(-1, 1).expand_as(chosen_v)  # [A, E]
            return self.value.update(obs, self.targets(result, chosen_v), mask, feat=f_obs)  # [A, E]
        f_next, chosen_v, all_known = self.value.features_taken(result.next_obs, chosen_obs, succ_feat, succ_v, actions)
        if not (all_known and v_version == self.value.v._version):
            chosen_v = self.value.value_from(f_next)  # [A, E]
        y = self.targets(result, chosen_v)  # [A, E]
        prev = self._next
        if prev is not None and prev[2] == version and prev[0].shape == obs.shape:
            f_obs = self.value.features_known(obs, prev[0], prev[1])[0]  # [A, E, N]
        else:
            f_obs = self.value.features(obs)  # [A, E, N]
        self._next = (result.next_obs.clone(), f_next, version)  # a copy: an env may reuse its buffers
        mask = active.view(-1, 1).expand_as(y)  # [A, E]
        return self.value.update(obs, y, mask, feat=f_obs)  # [A, E]


class RandomPolicy(LearnerBase):
    """Uniform over the valid actions, learns nothing: the baseline of the Khepera experiment."""

    def __init__(self, seeds: torch.Tensor) -> None:
        """Random policy of agents with ``seeds`` [A]."""
        self.seeds = seeds  # [A]

    def act(self, env: EnvBase, state: Any, obs: torch.Tensor, step: int, greedy: bool = False) -> torch.Tensor:
        """A uniformly random valid action [A, E] per env."""
        valid = env.valid_actions(state)  # [A, E, K]
        return rng.choose_masked(self.seeds, rng.STREAM_EXPLORE_ACTION, step, valid)  # [A, E]

    def learn(self, obs: torch.Tensor, result: StepResult, active: torch.Tensor) -> torch.Tensor:
        """Nothing to learn: zeros [A, E]."""
        return torch.zeros_like(result.reward)  # [A, E]
