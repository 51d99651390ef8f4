"""The 0.2 config layout (issue 12): one key per setting, only the sections a run reads, 0.1 keys as aliases,
0.1 dicts (config.yaml, checkpoint["config"]) normalised to the new layout."""

import dataclasses
import logging
from pathlib import Path

import pytest
import yaml

from somtd.config import (
    ALIASES,
    Config,
    ConfigError,
    config_from_dict,
    config_to_dict,
    dump_config,
    flatten,
    load_config,
    normalise_config_dict,
)
from somtd.config import loading as config_loading
from somtd.population import PER_AGENT_KEYS

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "tests" / "golden" / "configs"

# Full dumps written by somtd 0.1's dump_config (the code of 83a8a82), of the frozen configs with overrides:
# khepera.yaml + env.forward_reward=5 agents=2; gridworld_table.yaml + agent.planning_steps=2
# agent.planning_buffer=99; gridworld.yaml + consolidation.enabled=true.
V01_KHEPERA = """\
seed: 0
episodes: 100
agents: 2
env:
  name: khepera
  map: paper17
  arena: office
  num_envs: 1
  max_steps: 50
  forward_reward: 5.0
  collision_ends_episode: false
  khepera:
    body_radius: 0.0275
    wheel_base: 0.053
    mass: 0.07
    forward_speed: 0.1
    turn_speed: 0.07
    turn_forward_speed: 0.0
    max_wheel_speed: 1.0
    step_duration: 0.1
    physics_substeps: 4
    solver_iterations: 10
    collision_slop: 0.0001
    collision_bias: 1.0e-06
    drive_force_margin: 1.25
    contact_tolerance: 0.001
    sensor_range: 0.05
    sensor_rays: 3
    sensor_aperture: 30.0
    sensor_exponent: 1.0
    sensor_inset: 0.0035
    noise_std: 0.0
    state_threshold: 0.25
    forward_reward: 0.0
    collision_reward: -1.0
    collision_ends_episode: false
    start_clearance: 0.005
    grid_cell: 0.02
    heading_bins: 16
agent:
  learner: td0_model
  value: som
  gamma: 1.0
  epsilon: 0.01
  value_init: 0.0
  readout: winner
  soft_width: 0.6
  table_alpha: 1.0
  model_reward: false
  bootstrap_truncated: false
  planning_steps: 0
  planning_batch: 16
  planning_buffer: 2048
  planning_lower_only: true
  som:
    rows: 30
    cols: 30
    neighbourhood: gaussian
    init: uniform
pretrain:
  sample: 5000
  arenas: []
  epochs: 90
  mode: batch
  schedule: linear
  per: epoch
  sigma_start: 10.0
  sigma_end: 0.5
  eta_start: 0.5
  eta_end: 0.01
online:
  sigma: 0.1
  eta: 0.3
  eta2: 0.5
  refine: true
logging:
  tensorboard: true
  checkpoint_every: 50
  image_every: 0
  eval_every: 0
consolidation:
  enabled: false
  threshold: 0.3
  buffer: 64
  every: 10
  epochs: 10
  sigma_start: 1.0
  sigma_end: 0.3
  eta_start: 0.1
  eta_end: 0.01
  ridge: 0.01
"""


V01_TABLE = """\
seed: 0
episodes: 100
agents: 1
env:
  name: gridworld
  map: paper17
  arena: office
  num_envs: 1
  max_steps: 1000
  forward_reward: 0.0
  collision_ends_episode: false
  khepera:
    body_radius: 0.0275
    wheel_base: 0.053
    mass: 0.07
    forward_speed: 0.1
    turn_speed: 0.07
    turn_forward_speed: 0.0
    max_wheel_speed: 1.0
    step_duration: 0.1
    physics_substeps: 4
    solver_iterations: 10
    collision_slop: 0.0001
    collision_bias: 1.0e-06
    drive_force_margin: 1.25
    contact_tolerance: 0.001
    sensor_range: 0.05
    sensor_rays: 3
    sensor_aperture: 30.0
    sensor_exponent: 1.0
    sensor_inset: 0.0035
    noise_std: 0.0
    state_threshold: 0.25
    forward_reward: 0.0
    collision_reward: -1.0
    collision_ends_episode: false
    start_clearance: 0.005
    grid_cell: 0.02
    heading_bins: 16
agent:
  learner: td0_model
  value: table
  gamma: 1.0
  epsilon: 0.0
  value_init: 0.0
  readout: soft
  soft_width: 0.6
  table_alpha: 1.0
  model_reward: true
  bootstrap_truncated: true
  planning_steps: 2
  planning_batch: 16
  planning_buffer: 99
  planning_lower_only: true
  som:
    rows: 10
    cols: 10
    neighbourhood: gaussian
    init: uniform
pretrain:
  sample: 1000
  arenas: []
  epochs: 100
  mode: online
  schedule: linear
  per: epoch
  sigma_start: 3.0
  sigma_end: 0.5
  eta_start: 0.5
  eta_end: 0.01
online:
  sigma: 0.1
  eta: 0.3
  eta2: 0.5
  refine: true
logging:
  tensorboard: true
  checkpoint_every: 50
  image_every: 0
  eval_every: 0
consolidation:
  enabled: false
  threshold: 0.3
  buffer: 64
  every: 10
  epochs: 10
  sigma_start: 1.0
  sigma_end: 0.3
  eta_start: 0.1
  eta_end: 0.01
  ridge: 0.01
"""


V01_GRID = """\
seed: 0
episodes: 100
agents: 1
env:
  name: gridworld
  map: paper17
  arena: office
  num_envs: 1
  max_steps: 1000
  forward_reward: 0.0
  collision_ends_episode: false
  khepera:
    body_radius: 0.0275
    wheel_base: 0.053
    mass: 0.07
    forward_speed: 0.1
    turn_speed: 0.07
    turn_forward_speed: 0.0
    max_wheel_speed: 1.0
    step_duration: 0.1
    physics_substeps: 4
    solver_iterations: 10
    collision_slop: 0.0001
    collision_bias: 1.0e-06
    drive_force_margin: 1.25
    contact_tolerance: 0.001
    sensor_range: 0.05
    sensor_rays: 3
    sensor_aperture: 30.0
    sensor_exponent: 1.0
    sensor_inset: 0.0035
    noise_std: 0.0
    state_threshold: 0.25
    forward_reward: 0.0
    collision_reward: -1.0
    collision_ends_episode: false
    start_clearance: 0.005
    grid_cell: 0.02
    heading_bins: 16
agent:
  learner: td0_model
  value: som
  gamma: 1.0
  epsilon: 0.0
  value_init: 0.0
  readout: soft
  soft_width: 0.6
  table_alpha: 1.0
  model_reward: true
  bootstrap_truncated: true
  planning_steps: 0
  planning_batch: 16
  planning_buffer: 2048
  planning_lower_only: true
  som:
    rows: 10
    cols: 10
    neighbourhood: gaussian
    init: uniform
pretrain:
  sample: 1000
  arenas: []
  epochs: 100
  mode: online
  schedule: linear
  per: epoch
  sigma_start: 3.0
  sigma_end: 0.5
  eta_start: 0.5
  eta_end: 0.01
online:
  sigma: 0.5
  eta: 0.0
  eta2: 1.0
  refine: false
logging:
  tensorboard: true
  checkpoint_every: 50
  image_every: 0
  eval_every: 0
consolidation:
  enabled: true
  threshold: 0.3
  buffer: 64
  every: 10
  epochs: 10
  sigma_start: 1.0
  sigma_end: 0.3
  eta_start: 0.1
  eta_end: 0.01
  ridge: 0.01
"""


@pytest.fixture(autouse=True)
def _fresh_warnings():
    config_loading._WARNED.clear()
    yield
    config_loading._WARNED.clear()


@pytest.mark.parametrize("path", sorted((ROOT / "configs").glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_configs_equal_the_frozen_old_layout_ones(path):
    """Same settings as the frozen 0.1 configs, except logging: the shipped configs now log eval curves and
    images (issue 12), which draw no random numbers and change no result (test_cli checks it).

    ``khepera_fig6.yaml`` is the former ``khepera.yaml`` (issue 16); configs with no frozen one are skipped."""
    new = load_config(path)
    frozen = GOLDEN / {"khepera_fig6.yaml": "khepera.yaml", "khepera.yaml": ""}.get(path.name, path.name)
    if not frozen.is_file():
        pytest.skip(f"{path.name} has no frozen 0.1 counterpart")
    old = load_config(frozen)
    assert dataclasses.replace(new, logging=old.logging) == old
    assert config_from_dict(config_to_dict(new)) == new
    assert config_from_dict(yaml.safe_load(dump_config(new))) == new


def test_shipped_configs_use_no_old_key(caplog):
    with caplog.at_level(logging.WARNING, logger="somtd.config"):
        for path in sorted((ROOT / "configs").glob("*.yaml")):
            load_config(path)
    assert not caplog.records


def test_dump_holds_only_what_the_run_reads():
    grid = config_to_dict(load_config("gridworld.yaml"))
    assert "khepera" not in grid["env"] and "gym" not in grid["env"] and grid["env"]["gridworld"] == {"map": "paper17"}
    assert "table" not in grid["agent"] and "planning" not in grid["agent"] and "tiles" not in grid["agent"]
    assert "consolidation" not in grid and {"pretrain", "online"} <= grid.keys()
    table = config_to_dict(load_config("gridworld_table.yaml"))
    assert "som" not in table["agent"] and "pretrain" not in table and "online" not in table
    assert table["agent"]["table"] == {"alpha": 1.0}
    kh = config_to_dict(load_config("khepera.yaml"))
    assert "gridworld" not in kh["env"] and kh["env"]["khepera"]["arena"] == "office"
    assert list(kh["env"]["khepera"])[:3] == ["arena", "forward_reward", "collision_ends_episode"]
    rnd = config_to_dict(load_config("khepera.yaml", ["agent.learner=random"]))
    assert "som" not in rnd["agent"] and "pretrain" not in rnd
    plan = config_to_dict(load_config("gridworld_table.yaml", ["agent.planning.steps=2"]))
    assert plan["agent"]["planning"]["steps"] == 2
    cons = config_to_dict(load_config("gridworld.yaml", ["consolidation.enabled=true"]))
    assert cons["consolidation"]["enabled"] is True
    user = config_to_dict(load_config(None, ["env.name=tests.my_env:Corridor"]))
    assert set(user["env"]) == {"name", "num_envs", "max_steps"} and user["env"]["max_steps"] is None
    flat = flatten(kh)
    assert len(flat) < 85 and not any(k.startswith("env.gridworld") for k in flat)  # 83 with lookahead_*


def test_one_key_per_setting_forward_reward():
    cfg = load_config("khepera.yaml", ["env.khepera.forward_reward=5"])
    assert cfg.env.khepera.forward_reward == 5.0 and cfg.env.khepera.params().forward_reward == 5.0
    assert flatten(config_to_dict(cfg))["env.khepera.forward_reward"] == 5.0
    assert "env.forward_reward" not in flatten(config_to_dict(cfg))


def test_unread_sections_are_reset_so_the_view_round_trips():
    cfg = load_config("gridworld.yaml", ["env.khepera.arena=empty", "agent.table.alpha=0.5", "agent.planning.batch=3"])
    assert cfg == load_config("gridworld.yaml")
    cfg = load_config("gridworld.yaml", ["agent.value=table"])
    assert config_from_dict(config_to_dict(cfg)) == cfg


def test_max_steps_defaults_to_the_env_kinds_cap():
    assert load_config(None).env.max_steps == 1000
    assert load_config(None, ["env.name=khepera"]).env.max_steps == 50
    assert Config().env.max_steps == 1000
    assert load_config(None, ["env.name=tests.my_env:Corridor"]).env.max_steps is None


@pytest.mark.parametrize("old, new", sorted(ALIASES.items()))
def test_every_alias_works_in_set_and_in_files_with_one_warning(old, new, tmp_path, caplog):
    value = {
        "env.map": "tiny5",
        "env.arena": "empty",
        "env.forward_reward": 2.5,
        "env.collision_ends_episode": True,
        "agent.readout": "winner",
        "agent.soft_width": 0.3,
        "agent.table_alpha": 0.5,
        "agent.planning_steps": 3,
        "agent.planning_batch": 5,
        "agent.planning_buffer": 7,
        "agent.planning_lower_only": False,
    }[old]
    base = {"agent.table_alpha": "gridworld_table.yaml", "env.map": "gridworld.yaml"}.get(old, "gridworld.yaml")
    if old.startswith("env.") and old != "env.map":
        base = "khepera.yaml"
    extra = ["agent.planning.steps=1"] if old.startswith("agent.planning_") and old != "agent.planning_steps" else []
    if old == "agent.table_alpha":
        base = "gridworld_table.yaml"
    want = load_config(base, [*extra, f"{new}={yaml.safe_dump(value).splitlines()[0]}"])
    with caplog.at_level(logging.WARNING, logger="somtd.config"):
        got = load_config(base, [*extra, f"{old}={yaml.safe_dump(value).splitlines()[0]}"])
        load_config(base, [*extra, f"{old}={yaml.safe_dump(value).splitlines()[0]}"])
    assert got == want
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1 and old in lines[0] and new in lines[0] and "\n" not in lines[0]
    # in a file (the old layout's place of the key), against the new key in a file
    name = {"env.": "khepera", "agent": "gridworld"}[old[:4] if old.startswith("env.") else "agent"]
    name = "gridworld" if old == "env.map" else "gridworld" if old == "agent.table_alpha" else name
    top = {"value": "table"} if old == "agent.table_alpha" else {}
    sec, key = old.split(".")
    nsec, *nmid, nkey = new.split(".")
    p, q = tmp_path / "old.yaml", tmp_path / "new.yaml"
    p.write_text(yaml.safe_dump({"env": {"name": name}} | ({sec: {key: value} | top} if sec == "agent" else {})))
    if sec == "env":
        p.write_text(yaml.safe_dump({"env": {"name": name, key: value}, "agent": top}))
        q.write_text(yaml.safe_dump({"env": {"name": name, nmid[0]: {nkey: value}}, "agent": top}))
    else:
        q.write_text(yaml.safe_dump({"env": {"name": name}, "agent": {nmid[0]: {nkey: value}} | top}))
    assert load_config(p, extra) == load_config(q, extra)
    assert load_config(p, extra) != load_config(None, ["env.name=" + name, *extra])


def test_alias_and_new_key_set_differently_is_an_error_naming_both(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("env:\n  map: tiny5\n  gridworld:\n    map: open17\n")
    with pytest.raises(ConfigError, match=r"env\.map.*env\.gridworld\.map"):
        load_config(p)
    p.write_text("env:\n  map: tiny5\n  gridworld:\n    map: tiny5\n")  # the same value is fine
    assert load_config(p).env.gridworld.map == "tiny5"
    with pytest.raises(ConfigError, match=r"agent\.readout.*agent\.som\.readout"):
        config_from_dict({"agent": {"readout": "winner", "som": {"readout": "soft"}}})


def test_old_layout_file_with_new_and_old_overrides():
    old = GOLDEN / "gridworld.yaml"
    assert load_config(old, ["env.map=tiny5"]).env.gridworld.map == "tiny5"
    assert load_config(old, ["env.gridworld.map=tiny5"]).env.gridworld.map == "tiny5"
    assert load_config(GOLDEN / "khepera.yaml", ["env.forward_reward=5"]).env.khepera.forward_reward == 5.0
    assert load_config(GOLDEN / "khepera.yaml", ["env.khepera.forward_reward=5"]).env.khepera.forward_reward == 5.0


@pytest.mark.parametrize(
    "text, frozen, overrides",
    [
        (V01_KHEPERA, "khepera_fig6.yaml", ["env.khepera.forward_reward=5", "agents=2"]),
        (V01_TABLE, "gridworld_table.yaml", ["agent.planning.steps=2", "agent.planning.buffer=99"]),
        (V01_GRID, "gridworld.yaml", ["consolidation.enabled=true"]),
    ],
    ids=["khepera", "table", "grid"],
)
def test_v01_full_dump_normalises_to_the_new_dict(text, frozen, overrides, caplog):
    old = yaml.safe_load(text)
    before = yaml.safe_load(text)
    # the shipped configs log eval curves and images since 0.2; the 0.1 dumps do not
    new_cfg = load_config(ROOT / "configs" / frozen, [*overrides, "logging.eval_every=0", "logging.image_every=0"])
    with caplog.at_level(logging.WARNING, logger="somtd.config"):
        got = normalise_config_dict(old)
    assert not caplog.records  # normalising a 0.1 run directory is silent
    assert old == before  # not modified
    assert got == config_to_dict(new_cfg)
    assert normalise_config_dict(got) == got
    assert normalise_config_dict(config_to_dict(new_cfg)) == got
    assert config_from_dict(got) == new_cfg
    assert config_from_dict(old) == new_cfg  # config_from_dict reads it too (with warnings)


def test_normalise_of_a_solo_checkpoint_config_and_a_bad_dict():
    cfg = load_config("khepera.yaml")
    assert normalise_config_dict(config_to_dict(cfg)) == config_to_dict(cfg)
    assert normalise_config_dict({}) == config_to_dict(Config())
    with pytest.raises(ConfigError, match="agent.gamma"):
        normalise_config_dict({"agent": {"gamma": 2}})


def test_per_agent_keys_use_the_new_names():
    flat = flatten(config_to_dict(load_config("gridworld.yaml")))
    assert "agent.som.soft_width" in PER_AGENT_KEYS and "agent.table.alpha" in PER_AGENT_KEYS
    assert not set(PER_AGENT_KEYS) & set(ALIASES)
    assert {k for k in PER_AGENT_KEYS if k.startswith("agent.som")} <= set(flat)


def test_gym_section_is_reserved_and_validated():
    cfg = load_config(None, ["env.name=gym:CartPole-v1", "env.gym.kwargs.render_mode=rgb_array"])
    assert config_to_dict(cfg)["env"]["gym"] == {"kwargs": {"render_mode": "rgb_array"}}
    assert config_from_dict(config_to_dict(cfg)) == cfg
    with pytest.raises(ConfigError, match="env.gym.kwargs"):
        config_from_dict({"env": {"gym": {"kwargs": [1]}}})
    with pytest.raises(ConfigError, match="env.name"):
        load_config(None, ["env.name=gym:"])


def test_tiles_and_sarsa_sections_are_read_only_by_their_kinds():
    t = Config().agent.tiles
    assert (t.tilings, t.per_dim, t.size, t.alpha) == (8, 8, 4096, 0.5)
    s = Config().agent.sarsa
    assert (s.trace_decay, s.traces) == (0.9, "replacing")
    d = config_to_dict(config_from_dict({"agent": {"value": "tiles", "learner": "sarsa"}}))
    assert "tiles" in d["agent"] and "sarsa" in d["agent"] and "som" not in d["agent"]
    d = config_to_dict(config_from_dict({"agent": {"sarsa": {"trace_decay": 0.5}}}))
    assert "tiles" not in d["agent"] and "sarsa" not in d["agent"]
    with pytest.raises(ConfigError, match="agent.sarsa.traces"):
        config_from_dict({"agent": {"learner": "sarsa", "sarsa": {"traces": "dutch"}}})
