"""The Braitenberg reference policy: its rule, its config section and a short run in the Khepera env."""

from __future__ import annotations

import pytest
import torch

from somtd.config import ConfigError
from somtd.config.layout import config_to_dict, load_config
from somtd.learners.braitenberg import FORWARD, TURN_LEFT, TURN_RIGHT, Braitenberg
from somtd.population import build_population, solo_configs
from somtd.run.rollout import evaluation_episodes


def test_rule_forward_turn_away_and_back_sensors_ignored():
    """Free -> forward; left busier -> turn right; right busier -> turn left; back sensors never matter."""
    pol = Braitenberg(torch.tensor([0.1, 0.5]))  # [A=2]
    obs = torch.zeros(2, 4, 8)  # [A, E, 8]
    obs[:, 1, 1] = 0.3  # left 45 deg
    obs[:, 2, 4] = 0.3  # right 45 deg
    obs[:, 3, 6:] = 1.0  # back sensors only
    act = pol.act(None, None, obs, 0)  # [A, E]
    assert act[0].tolist() == [FORWARD, TURN_RIGHT, TURN_LEFT, FORWARD]
    assert act[1].tolist() == [FORWARD] * 4  # 0.3 is under agent 1's threshold
    assert act.dtype == torch.int64


def test_config_section_written_only_for_braitenberg():
    """``agent.braitenberg`` is read (and dumped) only for that learner, and its threshold is checked."""
    cfg = load_config(None, ["env.name=khepera", "agent.learner=braitenberg", "agent.braitenberg.threshold=0.2"])
    d = config_to_dict(cfg)
    assert d["agent"]["braitenberg"] == {"threshold": 0.2}
    assert "som" not in d["agent"] and "pretrain" not in d
    other = config_to_dict(load_config(None, ["env.name=khepera", "agent.braitenberg.threshold=0.2"]))
    assert "braitenberg" not in other["agent"]
    with pytest.raises(ConfigError, match="agent.braitenberg.threshold"):
        load_config(None, ["env.name=khepera", "agent.learner=braitenberg", "agent.braitenberg.threshold=1.5"])


def test_drives_without_collisions_in_office():
    """The default threshold drives in ``office`` with (almost) no contact, farther than turning on the spot."""
    cfg = load_config(
        None,
        ["env.name=khepera", "agent.learner=braitenberg", "agents=2", "logging.eval_episodes=4", "env.max_steps=30"],
    )
    ev = evaluation_episodes(build_population(solo_configs(cfg)))
    assert ev is not None and ev.distance is not None
    assert float(ev.collisions.mean()) <= 0.25
    assert float(ev.distance.mean()) > 0.1  # 30 steps of at most 1 cm
