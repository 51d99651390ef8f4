"""Env names -> env builders: the native classic-control envs and the ``gym:<ID>`` adapter.

``build(name, ...)`` is what ``somtd.population.build_env`` delegates to for ``env.name`` values it does not
build itself; ``is_known(name)`` tells whether ``build`` handles a name (for config validation),
``default_max_steps(name)`` and ``reward_threshold(name)`` give the Gymnasium spec's figures without building
the env. Every failure is a ``ValueError`` (``EnvProtocolError`` for env-side problems) with a one-line
message, which the caller prefixes with the config key.

Options (``options`` dict, e.g. from ``env.gym`` / ``env.classic`` in a config):

=========================  ===================  ===========================================================
name                       key                  meaning
=========================  ===================  ===========================================================
mountaincar, cartpole,     ``uniform_fraction``  share of ``representative_states`` drawn uniformly over the
acrobot                                          state bounds (default 0.5; the rest: random-policy rollouts)
``gym:<ID>``               ``kwargs``            keyword arguments of ``gymnasium.make`` (dict)
                           ``vectorization``     ``sync`` (default) or ``vector_entry_point``
                           ``uniform_fraction``  as above (uniform over the scaled observation box)
=========================  ===================  ===========================================================
"""

from __future__ import annotations

from typing import Any

import torch

from somtd.envs.base import EnvBase, check_env

CLASSIC_NAMES: tuple[str, ...] = ("mountaincar", "cartpole", "acrobot")
"""The native envs' names."""
GYM_PREFIX = "gym:"
"""``env.name`` prefix of the Gymnasium adapter."""
CLASSIC_OPTIONS: frozenset[str] = frozenset({"uniform_fraction"})
"""Option keys of the native envs."""
GYM_OPTIONS: frozenset[str] = frozenset({"kwargs", "vectorization", "uniform_fraction"})
"""Option keys of ``gym:<ID>``."""


def is_known(name: str) -> bool:
    """Whether ``build`` handles ``name`` (a native name, or ``gym:`` followed by an id)."""
    return name in CLASSIC_NAMES or (name.startswith(GYM_PREFIX) and len(name) > len(GYM_PREFIX))


def _check_options(name: str, options: dict[str, Any], allowed: frozenset[str]) -> None:
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise ValueError(f"{name}: unknown option {unknown[0]!r}; expected one of {', '.join(sorted(allowed))}")


def _gym_id(name: str) -> str:
    if not is_known(name) or name in CLASSIC_NAMES:
        raise ValueError(f"unknown env {name!r}; expected {', '.join(CLASSIC_NAMES)} or gym:<ID>")
    return name[len(GYM_PREFIX) :]


def build(
    name: str,
    *,
    num_agents: int,
    num_envs: int,
    max_steps: int | None,
    seeds: torch.Tensor,
    device: str | torch.device = "cpu",
    options: dict[str, Any] | None = None,
) -> EnvBase:
    """Build and check (``check_env``) the env named ``name`` for A agents x E envs.

    Args:
        name: ``mountaincar``, ``cartpole``, ``acrobot`` or ``gym:<ID>`` (e.g. ``gym:CartPole-v1``).
        num_agents: A.
        num_envs: E per agent.
        max_steps: Episode cap; None: the Gymnasium spec's ``max_episode_steps`` (200 / 500 / 500 natively).
        seeds: [A] int64, one per agent (agent k = a solo run with ``seeds[k]``).
        device: Where the tensors live.
        options: Per-env options (see the module docstring); unknown keys raise ``ValueError``.

    Returns:
        The env, an ``EnvBase``.
    """
    options = dict(options or {})
    common = {"num_agents": num_agents, "num_envs": num_envs, "max_steps": max_steps, "seeds": seeds, "device": device}
    if name in CLASSIC_NAMES:
        from somtd.envs.classic import CLASSIC_ENVS

        _check_options(name, options, CLASSIC_OPTIONS)
        return check_env(CLASSIC_ENVS[name](**common, **options), name)
    env_id = _gym_id(name)
    _check_options(name, options, GYM_OPTIONS)
    kwargs = options.pop("kwargs", None) or {}
    if not isinstance(kwargs, dict):
        raise ValueError(f"{name}: kwargs must be a mapping, got {type(kwargs).__name__}")
    from somtd.envs.gym_adapter import GymEnv

    return check_env(GymEnv(env_id, **common, kwargs=kwargs, **options), name)


def default_max_steps(name: str) -> int | None:
    """The episode cap ``build`` uses when ``max_steps`` is None (None: a ``gym:`` spec without one)."""
    if name in CLASSIC_NAMES:
        from somtd.envs.classic import CLASSIC_ENVS

        return CLASSIC_ENVS[name].default_max_steps
    import gymnasium

    return gymnasium.spec(_gym_id(name)).max_episode_steps


def reward_threshold(name: str) -> float | None:
    """The Gymnasium spec's ``reward_threshold`` (solved: mean return of 100 episodes); None when it has none."""
    if name in CLASSIC_NAMES:
        from somtd.envs.classic import CLASSIC_ENVS

        return CLASSIC_ENVS[name].reward_threshold
    import gymnasium

    return gymnasium.spec(_gym_id(name)).reward_threshold
