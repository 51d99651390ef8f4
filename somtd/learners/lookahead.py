"""A multi-step model look-ahead for ``TD0Model`` (``agent.lookahead_depth``): the tree of every action sequence.

Depth 1 is the paper's look-ahead, ``Q_1(s, a) = r(s, a) + gamma * V(f(s, a))`` (``TD0Model.score``: V = 0 at a
terminal successor, r only with ``model_reward``). Depth d expands the env's model d - 1 more times:

    Q_d(s, a) = r(s, a) + gamma * max over valid a' of Q_{d-1}(f(s, a), a'),

and a terminal successor cuts its subtree (its continuation is 0, what the value of a terminal state is). The
tree is batched level by level: level l holds the E*K^l states reached by every sequence of l actions,
one batched state of the env's own type (``EnvBase.model_states``: row ``m * K + k`` is row ``m``'s successor
under action ``k``), so one ``model`` call per level predicts its K successors and the values are read only at
the leaves (one value call on [A, E*K^d, D]). The cost grows as K^d: CartPole (K = 2) at depth 4 reads 16 times
the successors of depth 1, MountainCar and Acrobot (K = 3) 27 times at depth 3.

Only acting uses the tree (training's epsilon-greedy and the greedy evaluation, or the greedy acts alone with
``agent.lookahead_greedy_only``); the TD(0) target stays the paper's one-step r + gamma * V(s') of the real
transition.

Held actions (``agent.lookahead_repeat`` h > 1): each tree edge holds its action for h model steps, so a tree of
depth d sees d * h steps at the cost of d levels: the edge's reward is the discounted sum of its h rewards (cut
after a terminal step), its successor the state after h steps and the backup discounts by gamma^h. The hold
follows the row of the held action through each step's ``model_states`` (``_rows``: the env's state must be a
dataclass of [A, E, ...] tensors, as the classic envs' and the gridworld's are); which actions are valid is
decided at the hold's first step. An env with ``model_step`` (``EnvBase.model_step``: the classic envs, the
gridworld) integrates each hold step j >= 1 once per row, under the row's held action, instead of K times in
``model`` and K more in ``model_states`` (the same floats, one integration in 2K).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import torch

from somtd.envs.base import EnvBase, EnvProtocolError, ModelPrediction

MAX_DEPTH = 6
"""The deepest look-ahead ``agent.lookahead_depth`` accepts (K^6 leaves per env: 729 for K = 3)."""
MAX_REPEAT = 16
"""The longest hold ``agent.lookahead_repeat`` accepts."""


def check_env(env: EnvBase, depth: int, repeat: int = 1) -> None:
    """Raise ``EnvProtocolError`` (one line naming the key) when the look-ahead needs what ``env`` lacks."""
    for key, n in (("agent.lookahead_depth", depth), ("agent.lookahead_repeat", repeat)):
        if n > 1 and not env.supports("model_states"):
            raise EnvProtocolError(
                f"{key}: {n} needs an env with model_states(state) (its predicted successor states); "
                f"{env.describe()} has none, use 1"
            )


def _rows(state: Any, rows: torch.Tensor) -> Any:
    """The envs ``rows`` [M'] long of a batched dataclass state (every [A, E, ...] tensor field indexed on dim 1)."""
    if not dataclasses.is_dataclass(state):
        raise EnvProtocolError(f"agent.lookahead_repeat: needs a dataclass env state, got {type(state).__name__}")
    parts = {}
    for f in dataclasses.fields(state):
        x = getattr(state, f.name)
        if isinstance(x, torch.Tensor) and x.dim() >= 2:
            parts[f.name] = x.index_select(1, rows)  # [A, M', ...]
    return dataclasses.replace(state, **parts)


def held(
    env: EnvBase, state: Any, repeat: int, gamma: torch.Tensor, model_reward: bool, successors: bool = True
) -> tuple[ModelPrediction, Any, torch.Tensor]:
    """Every action of every env held for ``repeat`` model steps: (edge, states after the hold, gamma^repeat).

    The edge is a prediction [A, M, K(, D)], the states [A, M*K] (None without ``successors``), the discount
    [A, 1, 1]. The edge's ``reward`` is sum_j gamma^j r_j over the hold (zeros without ``model_reward``), cut after the
    first terminal step; ``terminated`` marks a hold that hit a terminal state; ``next_obs`` is the
    observation after the last step; ``valid`` is the first step's.
    """
    pred = env.model(state)  # [A, M, K(, D)]
    a, m, k = pred.reward.shape  # A, M, K
    g = pred.reward.clone() if model_reward else torch.zeros_like(pred.reward)  # [A, M, K]
    alive = ~pred.terminated  # [A, M, K]
    obs = pred.next_obs  # [A, M, K, D]
    disc = gamma.view(-1, 1, 1)  # [A, 1, 1]: gamma^j
    rows = torch.arange(m * k, device=g.device)  # [M*K]: row m*K + k holds action k
    keep = rows * k + rows % k  # [M*K]: its child under the same action k in the next expansion
    st = env.model_states(state) if repeat > 1 or successors else None  # [A, M*K] envs
    step = env.supports("model_step")  # one successor per row instead of K, then the held one's pick
    acts = (rows % k).view(1, -1).expand(a, -1) if step else None  # [A, M*K]: the held action of each row
    for j in range(1, repeat):
        if step:
            p, st_next = env.model_step(st, acts)  # [A, M*K, 1(, D)], [A, M*K] envs
            r = p.reward.reshape(a, m, k)  # [A, M, K]
            t = p.terminated.reshape(a, m, k)  # [A, M, K]
            obs = p.next_obs.reshape(a, m, k, -1)  # [A, M, K, D]
        else:
            p = env.model(st)  # [A, M*K, K(, D)]
            r = p.reward.reshape(a, m * k * k).index_select(1, keep).view(a, m, k)  # [A, M, K]
            t = p.terminated.reshape(a, m * k * k).index_select(1, keep).view(a, m, k)  # [A, M, K]
            obs = p.next_obs.reshape(a, m * k * k, -1).index_select(1, keep).view(a, m, k, -1)  # [A, M, K, D]
        if model_reward:
            g = g + torch.where(alive, disc * r, torch.zeros_like(r))  # [A, M, K]
        alive = alive & ~t  # [A, M, K]
        disc = disc * gamma.view(-1, 1, 1)  # [A, 1, 1]
        if step:
            st = st_next  # [A, M*K] envs
        elif j < repeat - 1 or successors:
            st = _rows(env.model_states(st), keep)  # [A, M*K] envs
    edge = ModelPrediction(next_obs=obs, reward=g, terminated=~alive, valid=pred.valid)
    return edge, st if successors else None, disc


def expand(env: EnvBase, state: Any, depth: int) -> list[ModelPrediction]:
    """The model's predictions of the tree's ``depth`` levels: level l is [A, E*K^l, K(, D)].

    Level l's row ``m * K + k`` predicts from row ``m`` of level l - 1 after action ``k``.
    """
    levels = [env.model(state)]  # level 0: [A, E, K(, D)]
    for _ in range(depth - 1):
        state = env.model_states(state)  # [A, E*K^l] envs
        levels.append(env.model(state))  # [A, E*K^l, K(, D)]
    return levels


def tree_scores(
    learner: Any, env: EnvBase, state: Any, depth: int, repeat: int = 1
) -> tuple[torch.Tensor, torch.Tensor]:
    """Q_depth [A, E, K] of every action of every env and the valid mask [A, E, K] of the root.

    ``learner`` is a ``TD0Model`` (its ``score`` gives Q_1 at the leaves, its ``gamma`` [A] and
    ``model_reward`` the backups). ``repeat`` > 1 holds each edge's action that many steps (``held``).
    """
    if repeat > 1:
        return _held_tree(learner, env, state, depth, repeat)
    levels = expand(env, state, depth)
    leaf = levels[-1]  # [A, E*K^(d-1), K(, D)]
    q = learner.score(leaf.next_obs, leaf.reward, leaf.terminated)  # [A, E*K^(d-1), K]: Q_1
    gamma = learner.gamma.view(-1, 1, 1)  # [A, 1, 1]
    for pred, nxt in zip(reversed(levels[:-1]), reversed(levels[1:]), strict=True):
        a, m, k = pred.reward.shape  # A, M = E*K^l, K
        child = q.view(a, m, k, k)  # [A, M, K, K']: Q_{d-l-1} of row (m, k)'s successor
        ninf = torch.full_like(child, -torch.inf)  # [A, M, K, K']
        best = torch.where(nxt.valid.view(a, m, k, k), child, ninf).amax(dim=-1)  # [A, M, K]
        best = torch.where(pred.terminated, torch.zeros_like(best), best)  # [A, M, K]: a terminal cuts
        q = gamma * best  # [A, M, K]
        if learner.model_reward:
            q = q + pred.reward  # [A, M, K]
    return q, levels[0].valid  # [A, E, K], [A, E, K]


def held_q(edge: ModelPrediction, disc: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """A held edge's score [A, M, K]: gamma^repeat * V(after the hold) + the hold's reward, V = 0 after a terminal.

    ``edge`` and ``disc`` are ``held``'s, ``v`` [A, M, K] the values of ``edge.next_obs``: the leaves of the held
    tree and the value sweeps (``somtd.learners.sweeps``) score here.
    """
    return disc * torch.where(edge.terminated, torch.zeros_like(v), v) + edge.reward  # [A, M, K]


def _held_tree(learner: Any, env: EnvBase, state: Any, depth: int, repeat: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``tree_scores`` with every edge holding its action ``repeat`` steps (``held``)."""
    edges = []
    for level in range(depth):
        edge, state, disc = held(env, state, repeat, learner.gamma, learner.model_reward, level < depth - 1)
        edges.append(edge)  # [A, E*K^level, K(, D)]
    leaf = edges[-1]
    a, m, k, d = leaf.next_obs.shape  # A, M, K, D
    v = learner.value.value(leaf.next_obs.reshape(a, m * k, d)).view(a, m, k)  # [A, M, K]
    q = held_q(leaf, disc, v)  # [A, M, K]
    for edge, nxt in zip(reversed(edges[:-1]), reversed(edges[1:]), strict=True):
        a, m, k = edge.reward.shape  # A, M, K
        child = q.view(a, m, k, k)  # [A, M, K, K']
        ninf = torch.full_like(child, -torch.inf)  # [A, M, K, K']
        best = torch.where(nxt.valid.view(a, m, k, k), child, ninf).amax(dim=-1)  # [A, M, K]
        q = disc * torch.where(edge.terminated, torch.zeros_like(best), best) + edge.reward  # [A, M, K]
    return q, edges[0].valid  # [A, E, K], [A, E, K]
