"""somtd: self-organising maps as reinforcement-learning value functions, batched in PyTorch.

Shape letters used in comments throughout: A agents (independent learners), E envs per agent,
N neurons, D input dims, K actions, S discrete states, M samples.
"""

from somtd.envs.registration import register_envs

__version__ = "0.1.0"

register_envs()  # the gymnasium ids (string entry points: nothing heavy is imported until gymnasium.make)


def load(run_dir, overrides=(), device="cpu"):
    """The trained agents of a run directory (``somtd.run.agents.load``; see docs/looking.md)."""
    from somtd.run.agents import load as _load

    return _load(run_dir, overrides, device)
