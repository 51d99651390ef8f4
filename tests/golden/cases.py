"""The behaviour-freeze recordings: short runs of every shipped config (and of each learner / value option),
recorded before the top-floor reorganisation (issue 10) and checked bit for bit by ``test_golden.py``.

Each case: the frozen config file under ``tests/golden/configs/`` (copies of the configs shipped at the time)
plus ``--set`` overrides that keep the run short. Regenerate with ``python tests/golden/record.py`` only in a
commit that changes numerics or defaults on purpose, and say why in its message.
"""

from __future__ import annotations

CASES: dict[str, tuple[str, tuple[str, ...]]] = {
    "gridworld": ("gridworld.yaml", ("agents=3", "episodes=6", "env.max_steps=150", "pretrain.epochs=20")),
    "gridworld_tiny5": (
        "gridworld.yaml",
        ("agents=2", "episodes=12", "env.map=tiny5", "agent.som.rows=4", "agent.som.cols=4"),
    ),
    "gridworld_som8": ("gridworld_som8.yaml", ("agents=2", "episodes=6", "env.max_steps=150", "pretrain.epochs=20")),
    "gridworld_table": ("gridworld_table.yaml", ("agents=2", "episodes=6", "env.max_steps=150", "pretrain.epochs=20")),
    "sweep_gridworld": ("sweep_gridworld.yaml", ("agents=2", "episodes=5", "env.max_steps=150", "pretrain.epochs=20")),
    "gridworld_refine_e2": (
        "gridworld.yaml",
        (
            "agents=2",
            "episodes=5",
            "env.max_steps=150",
            "pretrain.epochs=20",
            "env.num_envs=2",
            "online.refine=true",
            "online.eta=0.1",
            "agent.epsilon=0.1",
        ),
    ),
    "gridworld_qlearning": (
        "gridworld.yaml",
        ("agents=2", "episodes=5", "env.max_steps=150", "pretrain.epochs=20", "agent.learner=qlearning"),
    ),
    "gridworld_planning": (
        "gridworld.yaml",
        ("agents=2", "episodes=5", "env.max_steps=150", "pretrain.epochs=20", "agent.planning_steps=2"),
    ),
    "gridworld_consolidation": (
        "gridworld.yaml",
        (
            "agents=2",
            "episodes=5",
            "env.max_steps=150",
            "pretrain.epochs=20",
            "consolidation.enabled=true",
            "consolidation.every=2",
        ),
    ),
    "khepera": ("khepera.yaml", ("agents=2", "episodes=3", "pretrain.sample=400", "pretrain.epochs=5")),
    "khepera_random": ("khepera.yaml", ("agents=2", "episodes=3", "agent.learner=random")),
    "khepera_forward_e2": (
        "khepera.yaml",
        (
            "agents=2",
            "episodes=3",
            "env.num_envs=2",
            "env.forward_reward=5",
            "agent.model_reward=true",
            "pretrain.sample=400",
            "pretrain.epochs=5",
            "agent.som.rows=8",
            "agent.som.cols=8",
        ),
    ),
}
"""name -> (frozen config file, overrides)."""

SUMMARY_FIELDS = (
    "agent",
    "seed",
    "episodes",
    "episodes_to_optimal",
    "greedy_length",
    "greedy_return",
    "greedy_collisions",
    "return_first10",
    "return_last10",
    "collisions_first10",
    "collisions_last10",
    "distance_last10",
    "failed",
)
"""summary.json fields (per agent) that the recordings hold."""
