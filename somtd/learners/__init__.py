"""Learners.

TD(0) with a model (the paper), with Dyna planning, model-free Q-learning on a Q-SOM, a random baseline.
"""

from somtd.learners.planning import PlanningTD0
from somtd.learners.qlearning import QLearning
from somtd.learners.td0 import RandomPolicy, TD0Model, epsilon_greedy

__all__ = ["PlanningTD0", "QLearning", "RandomPolicy", "TD0Model", "epsilon_greedy"]
