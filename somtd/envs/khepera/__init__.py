"""Batched Khepera I obstacle-avoidance simulation (paper, section 5.2): pymunk physics, batched sensors."""

from .arena import Arena, ArenaError, Box, Circle, builtin_arenas, load_arena, parse_arena
from .env import KheperaEnv, KheperaModelPrediction, KheperaState
from .robot import ACTION_FORWARD, ACTION_LEFT, ACTION_RIGHT, KheperaParams

__all__ = [
    "ACTION_FORWARD", "ACTION_LEFT", "ACTION_RIGHT", "Arena", "ArenaError", "Box", "Circle", "KheperaEnv",
    "KheperaModelPrediction", "KheperaParams", "KheperaState", "builtin_arenas", "load_arena", "parse_arena",
]
