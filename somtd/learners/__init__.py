"""Learners: TD(0) with a model (the paper), a random baseline; later Q-learning."""

from somtd.learners.td0 import RandomPolicy, TD0Model, epsilon_greedy

__all__ = ["RandomPolicy", "TD0Model", "epsilon_greedy"]
