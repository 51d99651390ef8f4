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

import torch

from somtd import rng
from somtd.envs.base import EnvBase, StepResult
from somtd.learners.base import LearnerBase
from somtd.values.base import ValueFunction
from somtd.values.som_value import SomValueMap


def first_true(mask: torch.Tensor) -> torch.Tensor:
    """Index of the first True along the last dim [..., K] -> [...] (0 where none)."""
    return mask.to(torch.uint8).argmax(dim=-1)  # [...]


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
    """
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
    ) -> None:
        """Learner of ``value`` with per-agent ``gamma``, ``epsilon`` and ``seeds`` [A].

        ``model_reward``: the look-ahead adds r(s, a) (eq. 6); ``bootstrap_truncated``: bootstrap from V(s')
        at truncation.
        """
        self.value = value
        self.gamma = gamma  # [A]
        self.epsilon = epsilon  # [A]
        self.seeds = seeds  # [A]
        self.model_reward = model_reward
        self.bootstrap_truncated = bootstrap_truncated
        # Feature reuse (soft SOM without refinement, ``SomValueMap.reusable_features``): the last training
        # act's chosen successors [A, E, D] with their soft features [A, E, N] and values [A, E], then the last
        # learn's next_obs [A, E, D] with its features [A, E, N]; with the versions of the prototypes (and of the
        # output weights) they are valid for.
        self._succ: tuple[torch.Tensor, torch.Tensor, torch.Tensor, int, int] | None = None
        self._next: tuple[torch.Tensor, torch.Tensor, int] | None = None

    def _reuse(self, e: int, k: int) -> bool:
        """Whether the value's soft features of E x K successors can serve V(s') and V(s) bit for bit."""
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

        A training act whose successors' features can be reused (``_reuse``) keeps them for ``learn``.
        """
        self._succ = None
        pred = env.model(state)
        a, e, k, d = pred.next_obs.shape  # A, E, K, D
        if greedy or not self._reuse(e, k):
            q = self.score(pred.next_obs, pred.reward, pred.terminated)  # [A, E, K]
            return epsilon_greedy(q, pred.valid, self.epsilon, self.seeds, step, greedy, self.eval_ties)  # [A, E]
        feat = self.value.features(pred.next_obs.reshape(a, e * k, d))  # [A, E*K, N]
        v_next = self.value.value_from(feat).view(a, e, k)  # [A, E, K]: score's values, the same floats
        q = self.q_from(v_next, pred.reward, pred.terminated)  # [A, E, K]
        actions = epsilon_greedy(q, pred.valid, self.epsilon, self.seeds, step, greedy, self.eval_ties)  # [A, E]
        n = feat.shape[-1]  # N
        # row (a, e, actions[a, e]) of the flattened [A*E*K] successors: whole-row copies (index_select)
        rows = (torch.arange(a * e, device=actions.device) * k).view(a, e) + actions  # [A, E]
        chosen_obs = pred.next_obs.reshape(a * e * k, d).index_select(0, rows.view(-1)).view(a, e, d)  # [A, E, D]
        chosen_feat = feat.reshape(a * e * k, n).index_select(0, rows.view(-1)).view(a, e, n)  # [A, E, N]
        chosen_v = v_next.reshape(-1).index_select(0, rows.view(-1)).view(a, e)  # [A, E]
        self._succ = (chosen_obs, chosen_feat, chosen_v, self.value.w._version, self.value.v._version)
        return actions

    def targets(self, result: StepResult, v_next: torch.Tensor | None = None) -> torch.Tensor:
        """Y = r + gamma * V(s'), V(s') = 0 at terminal states (and at truncation unless bootstrapping).

        ``v_next`` [A, E] may pass V(s') already evaluated with the current output weights.
        """
        if v_next is None:
            v_next = self.value.value(result.next_obs)  # [A, E]
        boot = ~result.terminated  # [A, E]
        if not self.bootstrap_truncated:
            boot = boot & ~result.truncated  # [A, E]
        v_next = torch.where(boot, v_next, torch.zeros_like(v_next))  # [A, E]
        return result.reward + self.gamma.view(-1, 1) * v_next  # [A, E]

    def learn(self, obs: torch.Tensor, result: StepResult, active: torch.Tensor) -> torch.Tensor:
        """TD(0) update of V(obs) toward r + gamma * V(s') for active agents; returns the TD error [A, E].

        After a training act that kept its successors' soft features (``act``), the features of s' are the
        chosen successor's (recomputed only in rows where s' differs from the model's prediction), V(s') is the
        look-ahead's where no row differs, and the features of s are the last step's s' (recomputed in rows
        that were reset): the same floats as evaluating them anew (``SomValueMap.features_known``), half the
        readout work per step on an exact model.
        """
        succ, self._succ = self._succ, None
        if succ is None or succ[3] != self.value.w._version or succ[0].shape != result.next_obs.shape:
            self._next = None
            y = self.targets(result)  # [A, E]
            mask = active.view(-1, 1).expand_as(y)  # [A, E]
            return self.value.update(obs, y, mask)  # [A, E]
        chosen_obs, chosen_feat, chosen_v, version, v_version = succ  # [A, E, D], [A, E, N], [A, E]
        f_next, all_known = self.value.features_known(result.next_obs, chosen_obs, chosen_feat)  # [A, E, N]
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
        return self.value.update_from(f_obs, y, mask)  # [A, E]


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
