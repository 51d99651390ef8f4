"""Native batched classic-control envs reproducing Gymnasium's ``MountainCar-v0``, ``CartPole-v1``, ``Acrobot-v1``.

Pure torch, ``[A, E]`` batched, float64 state, float32 observations in [0, 1], auto-reset by mask, an exact
``model`` (docs/control.md). ``CLASSIC_ENVS`` maps the config names (``env.name``) to the classes.
"""

from somtd.envs.classic.acrobot import Acrobot
from somtd.envs.classic.cartpole import CartPole
from somtd.envs.classic.common import ClassicControlEnv, ClassicState
from somtd.envs.classic.mountaincar import MountainCar

CLASSIC_ENVS: dict[str, type[ClassicControlEnv]] = {
    "mountaincar": MountainCar,
    "cartpole": CartPole,
    "acrobot": Acrobot,
}
"""``env.name`` -> env class."""

__all__ = ["CLASSIC_ENVS", "Acrobot", "CartPole", "ClassicControlEnv", "ClassicState", "MountainCar"]
