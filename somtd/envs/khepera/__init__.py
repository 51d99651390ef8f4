"""Batched Khepera I obstacle-avoidance simulation (paper, section 5.2): pymunk physics, batched IR sensors.

API::

    from somtd.envs.khepera import KheperaEnv, KheperaParams, load_arena
    env = KheperaEnv(load_arena("office"), KheperaParams(), num_agents=A, num_envs=E, max_steps=50,
                     seeds=torch.arange(A), device="cpu")
    state, obs = env.reset()                      # obs [A, E, 8] = IR readings / 1023
    pred = env.model(state)                       # look-ahead of actions 0 left, 1 right, 2 forward
    res = env.step(state, actions)                # actions [A, E] long; res.info["collision"|"distance"|"pose"]

Modules: ``params`` (``KheperaParams``), ``arena`` (YAML arenas, ``ArenaError``), ``robot`` (sensor layout,
kinematics, response curve), ``geometry`` (culled batched ray casting and clearance), ``physics`` (pymunk
worlds and the segment-query reference), ``env`` (``KheperaEnv``), ``gym_env`` (gymnasium envs, ``register()``
for ``somtd/Khepera-v0``). Benchmark: ``scripts/bench_khepera_env.py``.

The names below are imported lazily (module ``__getattr__``): importing this package, ``params``, ``arena`` or
``robot`` does not import pymunk; only ``env``, ``physics`` and ``gym_env`` do, i.e. building a Khepera env.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY: dict[str, str] = {
    "ACTION_FORWARD": "somtd.envs.khepera.robot",
    "ACTION_LEFT": "somtd.envs.khepera.robot",
    "ACTION_RIGHT": "somtd.envs.khepera.robot",
    "Arena": "somtd.envs.khepera.arena",
    "ArenaError": "somtd.envs.khepera.arena",
    "Box": "somtd.envs.khepera.arena",
    "Circle": "somtd.envs.khepera.arena",
    "KheperaEnv": "somtd.envs.khepera.env",
    "KheperaModelPrediction": "somtd.envs.khepera.env",
    "KheperaParams": "somtd.envs.khepera.params",
    "KheperaState": "somtd.envs.khepera.env",
    "RandomArenaParams": "somtd.envs.khepera.params",
    "builtin_arenas": "somtd.envs.khepera.arena",
    "load_arena": "somtd.envs.khepera.arena",
    "parse_arena": "somtd.envs.khepera.arena",
    "random_arena": "somtd.envs.khepera.arena",
}
"""Public name -> the module that defines it (imported on first access)."""

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    """Import a public name's module on first access (PEP 562), so pymunk loads only with the env."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The module's names, the lazy ones included."""
    return sorted(set(globals()) | set(_LAZY))
