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

Only acting uses the tree (training's epsilon-greedy and the greedy evaluation); the TD(0) target stays the
paper's one-step r + gamma * V(s') of the real transition.
"""

from __future__ import annotations

from typing import Any

import torch

from somtd.envs.base import EnvBase, EnvProtocolError, ModelPrediction

MAX_DEPTH = 6
"""The deepest look-ahead ``agent.lookahead_depth`` accepts (K^6 leaves per env: 729 for K = 3)."""


def check_env(env: EnvBase, depth: int) -> None:
    """Raise ``EnvProtocolError`` (one line naming the key) when ``depth`` > 1 needs what ``env`` lacks."""
    if depth > 1 and not env.supports("model_states"):
        raise EnvProtocolError(
            f"agent.lookahead_depth: {depth} needs an env with model_states(state) (its predicted successor "
            f"states); {env.describe()} has none, use 1"
        )


def expand(env: EnvBase, state: Any, depth: int) -> list[ModelPrediction]:
    """The model's predictions of the tree's ``depth`` levels: level l is [A, E*K^l, K(, D)].

    Level l's row ``m * K + k`` predicts from row ``m`` of level l - 1 after action ``k``.
    """
    levels = [env.model(state)]  # level 0: [A, E, K(, D)]
    for _ in range(depth - 1):
        state = env.model_states(state)  # [A, E*K^l] envs
        levels.append(env.model(state))  # [A, E*K^l, K(, D)]
    return levels


def tree_scores(learner: Any, env: EnvBase, state: Any, depth: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Q_depth [A, E, K] of every action of every env and the valid mask [A, E, K] of the root.

    ``learner`` is a ``TD0Model`` (its ``score`` gives Q_1 at the leaves, its ``gamma`` [A] and
    ``model_reward`` the backups).
    """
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
