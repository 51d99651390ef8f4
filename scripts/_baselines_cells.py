"""The cells of ``reproduce_baselines.py``'s grid, as data: the tasks, value functions and learners, each
(task, value) row's base config (``cell_spec``), the tuned tiles settings per (task, learner) (``TILES_GRID``) and
what ``--protocol tune`` tries (``TUNE_GRID``), and a cell's config and overrides (``cell_overrides``) and its
config's blob. Nothing here trains; ``_baselines_tables.py`` reads the same settings to mark cells that ran on others.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

VALUES = ("table", "tiles", "som")
LEARNERS = ("td0_model", "qlearning", "sarsa")
TASKS = ("mountaincar", "cartpole", "acrobot", "gridworld")
SEED0 = 1000


BUDGET_KEYS = ("steps", "episodes", "env.num_envs", "env.max_steps", "logging.eval_episodes")
"""Keys a tiles cell copies from the task's SOM config, so both rows train and evaluate on the same budget."""


def budget(cfg) -> list[str]:
    """The ``BUDGET_KEYS`` of a loaded config as overrides."""
    out = []
    for key in BUDGET_KEYS:
        obj = cfg
        for part in key.split("."):
            obj = getattr(obj, part)
        out.append(f"{key}={obj}")
    return out


SOM_CONFIGS = {"acrobot": "acrobot_td0.yaml", "cartpole": "cartpole_td0.yaml", "mountaincar": "mountaincar_td0.yaml"}
"""SOM rows that read another config than configs/<task>.yaml: acrobot.yaml shipped Sarsa(lambda) from issue 14's
round 3 (now acrobot_sarsa.yaml) and value sweeps since round 6; acrobot_td0.yaml keeps the TD(0) settings the
Acrobot SOM cells ran with (the same settings). cartpole.yaml acts on a 4-step look-ahead since round 5 (td0_model
only); cartpole_td0.yaml keeps the one-step settings the CartPole SOM cells ran with; likewise mountaincar.yaml (a
2-step look-ahead in round 5, value sweeps since round 6) and mountaincar_td0.yaml (the MountainCar SOM cells'
one-step settings)."""


def cell_spec(task: str, value: str) -> tuple[Path, list[str]] | str:
    """(config, overrides) of the (task, value) row's base, or why the value function does not fit the task.

    The SOM rows read the task's own config (configs/<task>.yaml, or ``SOM_CONFIGS``); the tiles rows of a
    control task read configs/<task>_tiles.yaml with the SOM config's budget (``BUDGET_KEYS``); the gridworld's
    tiles row is configs/gridworld.yaml with ``agent.value=tiles``; the table fits the gridworld only.
    """
    from somtd.config import load_config

    base = ROOT / "configs" / f"{task}.yaml"
    if value == "som":
        return ROOT / "configs" / SOM_CONFIGS.get(task, f"{task}.yaml"), []
    if task == "gridworld":
        if value == "table":
            return ROOT / "configs" / "gridworld_table.yaml", []
        return base, ["agent.value=tiles", *GRID_TILES]
    if value == "table":
        return "n/a: a look-up table needs discrete states (the env has continuous observations)"
    return ROOT / "configs" / f"{task}_tiles.yaml", [*budget(load_config(str(base), []))]


TILES_GRID: dict[tuple[str, str], tuple[str, ...]] = {
    ("mountaincar", "td0_model"): ("agent.tiles.alpha=0.3",),
    ("mountaincar", "qlearning"): ("agent.tiles.alpha=1.2",),
    ("mountaincar", "sarsa"): ("agent.tiles.alpha=0.6",),
    ("cartpole", "td0_model"): ("agent.tiles.alpha=1.0",),
    ("cartpole", "qlearning"): ("agent.tiles.alpha=1.0",),
    ("acrobot", "td0_model"): ("agent.tiles.alpha=0.125",),
    ("acrobot", "qlearning"): ("agent.tiles.alpha=0.5",),
    ("gridworld", "td0_model"): ("agent.tiles.alpha=1.0",),
    ("gridworld", "qlearning"): ("agent.tiles.alpha=1.0",),
    ("gridworld", "sarsa"): ("agent.tiles.alpha=1.0", "agent.sarsa.trace_decay=0.9"),
}
"""Tiles overrides of the grid per (task, learner), chosen by ``--protocol tune`` on seeds below 1000
(docs/results/baselines_tuning.json; ``TUNE_GRID`` lists what was tried). mountaincar_tiles.yaml is the book's
setting (E = 1, alpha 1.2); with the SOM config's E = 8 envs the eight envs' trace steps add up and alpha 1.2
diverges to the 200-step cap, so Sarsa(lambda) uses alpha 0.6, the best of {0.3, 0.6, 1.2} on seeds 0-1."""
TILES_FROM: dict[tuple[str, str], str] = {
    ("mountaincar", "sarsa"): "an earlier round: best alpha of {0.3, 0.6, 1.2} on seeds 0-1 at E = 8 (no raw output)",
    ("cartpole", "sarsa"): "an earlier round: best alpha of {0.25, 0.5, 1.0} on seeds 0-1 (cartpole_tiles.yaml)",
}
"""How the tiles settings of a (task, learner) without a sweep in baselines_tuning.json were chosen."""
GRID_TILES = ("agent.tiles.per_dim=17",)
"""The gridworld's tiles: 8 tilings of 17 x 17 tiles over the 17 x 17 maze (a tile a cell wide; the
offsets make neighbouring cells share tiles), alpha 0.5 (the default); no separate config."""


EVAL_TIES = "logging.eval_ties=random"
"""Every grid cell (and tuning member) evaluates greedily with ties broken at random: a piecewise-constant value
(tiles, a table, the SOM's winner readout) ties often, and the lowest index (action 0) would bias it."""


def cell_overrides(task: str, value: str, learner: str, seeds: int, seed0: int) -> tuple[Path, list[str]] | str:
    """The config and overrides of one cell (or why it does not fit): ``cell_spec`` plus the learner's tuned
    tiles settings, the learner, random evaluation ties, agents and the first seed."""
    spec = cell_spec(task, value)
    if isinstance(spec, str):
        return spec
    config, extra = spec
    tuned = TILES_GRID.get((task, learner), ()) if value == "tiles" else ()
    return config, [*extra, *tuned, f"agent.learner={learner}", EVAL_TIES, f"agents={seeds}", f"seed={seed0}"]


TUNE_SEEDS = 4
"""Tuning seeds per setting: 0-3, below the held-out 1000-1019."""
TUNE_GRID: dict[tuple[str, str], dict[str, list]] = {
    ("mountaincar", "td0_model"): {"agent.tiles.alpha": [0.15, 0.3, 0.6, 1.2]},
    ("mountaincar", "qlearning"): {"agent.tiles.alpha": [0.15, 0.3, 0.6, 1.2, 2.4]},
    ("mountaincar", "sarsa"): {"agent.tiles.alpha": [0.3, 0.6, 1.2]},
    ("cartpole", "td0_model"): {"agent.tiles.alpha": [0.25, 0.5, 1.0, 2.0]},
    ("cartpole", "qlearning"): {"agent.tiles.alpha": [0.25, 0.5, 1.0, 2.0]},
    ("cartpole", "sarsa"): {"agent.tiles.alpha": [0.5, 1.0, 2.0]},
    ("acrobot", "sarsa"): {"agent.tiles.per_dim": [4, 6], "agent.tiles.alpha": [0.25, 0.5, 1.0]},
    ("acrobot", "td0_model"): {"agent.tiles.alpha": [0.125, 0.25, 0.5]},  # per_dim 4: the Sarsa sweep's
    ("acrobot", "qlearning"): {"agent.tiles.alpha": [0.125, 0.25, 0.5]},
    ("gridworld", "td0_model"): {"agent.tiles.alpha": [0.25, 0.5, 1.0]},
    ("gridworld", "qlearning"): {"agent.tiles.alpha": [0.5, 1.0]},
    ("gridworld", "sarsa"): {"agent.tiles.alpha": [0.25, 0.5, 1.0], "agent.sarsa.trace_decay": [0.5, 0.9]},
}
"""What ``--protocol tune`` tries per (task, learner) for the tiles rows, each setting on ``TUNE_SEEDS`` seeds
at the grid's budget with random evaluation ties; the best mean objective goes into ``TILES_GRID``."""


def cell_key(c: dict) -> tuple[str, str, str]:
    """A cell's (task, value, learner)."""
    return c["task"], c["value"], c["learner"]


def cell_order(c: dict) -> tuple[int, int, int]:
    """Where a cell stands in the raw grid JSON: by task, value and learner in the order of the table."""
    return TASKS.index(c["task"]), VALUES.index(c["value"]), LEARNERS.index(c["learner"])


def config_blob(config: str) -> str:
    """The git blob hash of a config file as it is now (a cell records the one it ran on)."""
    return subprocess.run(["git", "hash-object", config], cwd=ROOT, capture_output=True, text=True).stdout.strip()
