"""Batched Khepera I obstacle-avoidance simulation (paper, section 5.2): pymunk physics, batched IR sensors.

API::

    from somtd.envs.khepera import KheperaEnv, KheperaParams, load_arena
    env = KheperaEnv(load_arena("office"), KheperaParams(), num_agents=A, num_envs=E, max_steps=50,
                     seeds=torch.arange(A), device="cpu")
    state, obs = env.reset()                      # obs [A, E, 8] = IR readings / 1023
    pred = env.model(state)                       # look-ahead of actions 0 left, 1 right, 2 forward
    res = env.step(state, actions)                # actions [A, E] long; res.info["collision"|"distance"|"pose"]

Modules: ``arena`` (YAML arenas, ``ArenaError``), ``robot`` (``KheperaParams``, sensor layout, kinematics,
response curve), ``geometry`` (culled batched ray casting and clearance), ``physics`` (pymunk worlds and the
segment-query reference), ``env`` (``KheperaEnv``), ``gym_env`` (gymnasium envs, ``register()`` for
``somtd/Khepera-v0``). Benchmark: ``scripts/bench_khepera_env.py``.
"""

from .arena import Arena, ArenaError, Box, Circle, builtin_arenas, load_arena, parse_arena
from .env import KheperaEnv, KheperaModelPrediction, KheperaState
from .robot import ACTION_FORWARD, ACTION_LEFT, ACTION_RIGHT, KheperaParams

__all__ = [
    "ACTION_FORWARD",
    "ACTION_LEFT",
    "ACTION_RIGHT",
    "Arena",
    "ArenaError",
    "Box",
    "Circle",
    "KheperaEnv",
    "KheperaModelPrediction",
    "KheperaParams",
    "KheperaState",
    "builtin_arenas",
    "load_arena",
    "parse_arena",
]
