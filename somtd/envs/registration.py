"""Gymnasium registration of the somtd envs.

``register_envs()`` registers ``somtd/Khepera-v0`` (``khepera.gym_env``, rgb_array rendering) and
``somtd/GridWorld-v0``: single env ``gridworld_gym:GridWorldEnv``, native
vector env ``gridworld_gym:GridWorldVectorEnv`` (``make_vec(id, n, vectorization_mode="vector_entry_point")``,
which is also ``make_vec``'s default for this id; ask for ``"sync"`` to get a ``SyncVectorEnv``). It is
idempotent: ids already in ``gymnasium.registry`` are left alone.

The spec sets no ``max_episode_steps`` (so ``gymnasium.make`` adds no ``TimeLimit``): both envs truncate by
themselves at their ``max_episode_steps`` keyword (default 1000). ``gymnasium.make(id, max_episode_steps=n)``
still works: it adds a ``TimeLimit`` on top, while ``make_vec`` passes the keyword to the vector env itself.
"""

from __future__ import annotations

import gymnasium

GRIDWORLD_ID = "somtd/GridWorld-v0"
KHEPERA_ID = "somtd/Khepera-v0"


def register_envs() -> None:
    """Register the somtd gymnasium ids that are not registered yet."""
    if GRIDWORLD_ID not in gymnasium.registry:
        gymnasium.register(
            id=GRIDWORLD_ID,
            entry_point="somtd.envs.gridworld_gym:GridWorldEnv",
            vector_entry_point="somtd.envs.gridworld_gym:GridWorldVectorEnv",
            kwargs={"map_name": "paper17"},
        )
    if KHEPERA_ID not in gymnasium.registry:  # string entry points: pymunk is imported only on make()
        gymnasium.register(
            id=KHEPERA_ID,
            entry_point="somtd.envs.khepera.gym_env:KheperaGymEnv",
            vector_entry_point="somtd.envs.khepera.gym_env:KheperaVectorEnv",
        )
