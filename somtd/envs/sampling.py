"""Representative states for envs whose states cannot be enumerated (the SOM's pre-classification, phase 1).

The sample mixes two sources (``uniform_fraction`` of the first, the rest of the second):

- **uniform** samples over the env's state bounds, so the map has prototypes everywhere the agent *may* go
  (a learning agent leaves the region a random policy visits: MountainCar's hill tops, a balanced pole);
- **random-policy rollouts**: observations along episodes of uniformly random actions, auto-reset included,
  so the densely visited region (start states and their neighbourhood) gets the resolution it needs.

``rollout_observations`` runs any ``EnvBase`` (built with ``rollout_envs(count, horizon)`` envs per agent) for
``horizon`` steps and keeps a uniform subsample without replacement of its observations. Everything is drawn
from ``somtd.rng`` with the agents' seeds (``STREAM_SAMPLE``), so agent a's sample depends only on ``seeds[a]``.
"""

from __future__ import annotations

import math

import torch

from somtd.envs.base import EnvBase
from somtd.rng import STREAM_SAMPLE, randint, uniform

ROLLOUT_ACTION_COUNTER = 1
"""Counter of the rollout's random actions at step t: ``ROLLOUT_ACTION_COUNTER + t``."""
SUBSAMPLE_COUNTER = 1 << 40
"""Counter of the subsample's random keys."""
MIN_ROLLOUT_ENVS = 8
"""At least this many rollout envs per agent (more episodes, less correlated samples)."""


def split_count(count: int, uniform_fraction: float) -> tuple[int, int]:
    """``(uniform, rollout)`` sample counts for ``count`` states (``round(count * uniform_fraction)`` uniform)."""
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    if not 0.0 <= uniform_fraction <= 1.0:
        raise ValueError(f"uniform_fraction must be in [0, 1], got {uniform_fraction!r}")
    n_uni = int(round(count * uniform_fraction))
    return n_uni, count - n_uni


def rollout_envs(count: int, horizon: int) -> int:
    """Rollout envs per agent so that ``horizon`` steps of them give about twice ``count`` observations."""
    return max(MIN_ROLLOUT_ENVS, math.ceil(2 * count / max(horizon, 1)))


def subsample(seeds: torch.Tensor, x: torch.Tensor, count: int, counter: int = SUBSAMPLE_COUNTER) -> torch.Tensor:
    """``count`` rows per agent of ``x`` [A, N, D], uniform without replacement (with it when N < count).

    The keys come from ``STREAM_SAMPLE`` with agent a's seed: [A, count, D].
    """
    n = x.shape[1]
    if n >= count:
        keys = uniform(seeds, STREAM_SAMPLE, counter, (n,))  # [A, N]
        idx = keys.argsort(dim=1, stable=True)[:, :count]  # [A, count]
    else:
        idx = randint(seeds, STREAM_SAMPLE, counter, (count,), n)  # [A, count]
    return x.gather(1, idx.unsqueeze(-1).expand(-1, -1, x.shape[2]))  # [A, count, D]


def rollout_observations(env: EnvBase, count: int, seeds: torch.Tensor, horizon: int) -> torch.Tensor:
    """[A, count, D] observations of ``env`` under the uniformly random policy.

    Runs ``horizon`` steps of all of ``env``'s A x E envs (auto-reset included: finished episodes restart),
    collects the observation before each action (start states included), and returns a uniform subsample.
    Actions are ``randint`` draws from ``STREAM_SAMPLE`` with counter ``ROLLOUT_ACTION_COUNTER + t``.
    """
    state, obs = env.reset()  # [A, E, D]
    a_n, e_n = env.num_agents, env.num_envs
    seen = [obs]
    for t in range(horizon - 1):
        actions = randint(seeds, STREAM_SAMPLE, ROLLOUT_ACTION_COUNTER + t, (e_n,), env.num_actions)  # [A, E]
        res = env.step(state, actions)
        state = res.state
        seen.append(res.obs)  # [A, E, D]
    allobs = torch.stack(seen, dim=1).reshape(a_n, -1, obs.shape[-1])  # [A, T*E, D]
    return subsample(seeds, allobs, count)  # [A, count, D]


def uniform_box(
    seeds: torch.Tensor, count: int, low: torch.Tensor, high: torch.Tensor, counter: int = 0
) -> torch.Tensor:
    """[A, count, D] float32 points uniform in the box ``low``..``high`` (each [D]), from ``STREAM_SAMPLE``."""
    u = uniform(seeds, STREAM_SAMPLE, counter, (count, low.shape[0]))  # [A, count, D]
    return low.to(u) + (high - low).to(u) * u  # [A, count, D]


def mix(parts: list[torch.Tensor]) -> torch.Tensor:
    """Concatenate [A, M_i, D] samples along M, skipping empty parts: [A, M, D]."""
    return torch.cat([p for p in parts if p.shape[1] > 0], dim=1)  # [A, M, D]
