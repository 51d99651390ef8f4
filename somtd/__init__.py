"""somtd: self-organising maps as reinforcement-learning value functions, batched in PyTorch.

Shape letters used in comments throughout: A agents (independent learners), E envs per agent,
N neurons, D input dims, K actions, S discrete states, M samples.
"""

__version__ = "0.1.0"


def load(run_dir, overrides=(), device="cpu"):
    """The trained agents of a run directory (``somtd.api.load``; see docs/looking.md)."""
    from somtd.api import load as _load

    return _load(run_dir, overrides, device)
