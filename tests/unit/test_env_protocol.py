"""The env protocol (``somtd.envs.base``): check_env, the adapter, supports(); the registries; import costs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from somtd.config import ConfigError, load_config
from somtd.envs.base import CAPABILITIES, EnvBase, EnvProtocolError, check_env
from somtd.envs.gridworld import GridWorld, load_map
from somtd.learners.registry import LEARNERS
from somtd.population import build_env
from somtd.values.registry import VALUES

REPO = Path(__file__).resolve().parents[2]
"""The repository root (``tests.my_env`` is imported from there, as ``env.name: tests.my_env:Class``)."""
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from tests.my_env import Corridor, NoStepCorridor  # noqa: E402


def _corridor(cls: type = Corridor) -> object:
    """A one-agent corridor of class ``cls``."""
    return cls(num_agents=1, num_envs=2, max_steps=20, seeds=torch.tensor([0]))


def _gridworld() -> GridWorld:
    """A one-agent tiny5 gridworld."""
    return GridWorld(load_map("tiny5"), 1, 2, 50, torch.tensor([0]))


def test_check_env_refuses_a_user_env_without_step_in_one_line():
    """A missing required method names itself and the env in one line."""
    with pytest.raises(EnvProtocolError) as err:
        check_env(_corridor(NoStepCorridor), "tests.my_env:NoStepCorridor")
    assert str(err.value) == "env tests.my_env:NoStepCorridor lacks required method step(state, actions)"


def test_build_env_reports_protocol_and_constructor_errors_as_one_line_config_errors():
    """build_env turns EnvProtocolError and a user constructor's exception into a one-line ConfigError."""
    seeds = torch.tensor([0])
    cfg = load_config(None, ["env.name=tests.my_env:NoStepCorridor"])
    with pytest.raises(ConfigError) as err:
        build_env(cfg, 1, seeds, torch.device("cpu"))
    assert str(err.value) == "env.name: env tests.my_env:NoStepCorridor lacks required method step(state, actions)"
    cfg = load_config(None, ["env.name=tests.my_env:BrokenCorridor"])
    with pytest.raises(ConfigError) as err:
        build_env(cfg, 1, seeds, torch.device("cpu"))
    msg = str(err.value)
    assert msg.startswith("env.name: tests.my_env:BrokenCorridor") and "\n" not in msg
    assert "corridor length must be >= 2" in msg


def test_check_env_requires_attributes_of_a_subclass():
    """An EnvBase subclass without a required attribute is refused by name."""

    class NoObsDim(EnvBase):
        num_agents, num_envs, num_actions, max_steps = 1, 1, 2, 10

        def reset(self):
            """Unused."""

        def step(self, state, actions):
            """Unused."""

        def representative_states(self, count):
            """Unused."""

    with pytest.raises(EnvProtocolError, match="lacks required attribute obs_dim"):
        check_env(NoObsDim(), "NoObsDim")


def test_adapter_forwards_what_the_user_env_has_and_defaults_the_rest():
    """The corridor (no EnvBase) is adapted: its members are bound, observe falls back to the default."""
    raw = _corridor()
    env = check_env(raw)
    assert isinstance(env, EnvBase) and env.kind == "custom"
    assert env.num_actions == 2 and env.obs_dim == 1 and env.num_states == 10
    assert env.shortest_path_length == 6 and env.action_names == ("left", "right")  # forwarded attributes
    assert env.supports("model") and env.supports("state_index") and env.supports("valid_actions")
    assert not env.supports("observe") and not env.supports("state_from_obs") and not env.supports("get_state")
    state, obs = env.reset()  # [A, E, 1]
    assert torch.equal(env.valid_actions_obs(obs), torch.ones(1, 2, 2, dtype=torch.bool))  # [A, E, K]
    assert env.get_state(state).keys() == {"pos", "t"}
    assert torch.equal(env.set_state(env.get_state(state), like=state).pos, state.pos)
    with pytest.raises(EnvProtocolError, match="cannot make an observation"):
        env.observe(state)
    with pytest.raises(ValueError, match="next_obs"):
        env.state_from_obs(torch.tensor([0.5]))
    assert check_env(env) is env  # an EnvBase passes through


def test_supports_tells_the_overridden_capabilities():
    """GridWorld provides its own cells' capabilities; the defaults are not counted."""
    env = check_env(_gridworld())
    assert env.kind == "gridworld"
    for name in ("model", "observe", "state_from_obs", "state_index", "valid_actions_obs", "valid_actions"):
        assert env.supports(name), name
    assert not env.supports("get_state") and not env.supports("set_state")
    with pytest.raises(ValueError, match="unknown env capability"):
        env.supports("fly")
    assert set(CAPABILITIES) >= {"model", "observe", "state_from_obs", "state_index", "get_state"}


def test_gridworld_state_from_obs_and_wall_cells():
    """state_from_obs builds an [A, 1] state at the observed cell and refuses walls."""
    env = _gridworld()
    state = env.state_from_obs(env.cell_obs(torch.tensor(1)))  # [D]
    assert state.cell.shape == (1, 1) and int(state.cell) == 1
    wall = int(np.flatnonzero(env.grid_map.walls)[0])
    with pytest.raises(ValueError, match="wall cell"):
        env.state_from_obs(env.cell_obs(torch.tensor(wall)))
    torch.testing.assert_close(
        env.valid_actions_obs(env.cell_obs(torch.tensor([[0, 1]]))), env.cell_valid(torch.tensor([[0, 1]]))
    )


def test_registries_and_config_names():
    """Config refuses names the registries do not hold, listing the allowed ones."""
    assert {"td0_model", "qlearning", "sarsa", "random"} <= set(LEARNERS) and set(VALUES) == {"som", "table", "tiles"}
    assert LEARNERS["qlearning"].action_values and LEARNERS["sarsa"].action_values
    assert not LEARNERS["random"].needs_value
    with pytest.raises(ConfigError, match="agent.learner: unknown 'dqn'; expected one of td0_model, qlearning, "):
        load_config(None, ["agent.learner=dqn"])
    with pytest.raises(ConfigError, match="agent.value: unknown 'mlp'; expected one of som, table, tiles"):
        load_config(None, ["agent.value=mlp"])


def _python(code: str) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter at the repository root."""
    return subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)


def test_importing_the_config_does_not_import_pymunk():
    """somtd.config embeds KheperaParams without loading the physics."""
    r = _python("import somtd.config, sys; assert 'pymunk' not in sys.modules, 'pymunk imported'")
    assert r.returncode == 0, r.stderr


def test_importing_somtd_registers_the_gym_ids():
    """Import somtd alone makes the gymnasium ids available."""
    code = (
        "import somtd, gymnasium, sys\n"
        "assert 'somtd/GridWorld-v0' in gymnasium.registry and 'somtd/Khepera-v0' in gymnasium.registry\n"
        "assert 'pymunk' not in sys.modules\n"
        "gymnasium.make('somtd/GridWorld-v0').reset(seed=0)\n"
    )
    r = _python(code)
    assert r.returncode == 0, r.stderr
