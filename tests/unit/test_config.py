"""Config loading: strict keys and types, ranges, --set overrides, every shipped config is valid."""

from pathlib import Path

import pytest

from somtd.config import Config, ConfigError, config_from_dict, dump_config, load_config, read_yaml

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("path", sorted((ROOT / "configs").glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_configs_load_and_round_trip(path):
    cfg = load_config(path)
    import yaml

    assert config_from_dict(yaml.safe_load(dump_config(cfg))) == cfg


def test_defaults_are_valid():
    assert config_from_dict({}) == Config()


@pytest.mark.parametrize(
    "data, needle",
    [
        ({"agent": {"som": {"rowz": 3}}}, "agent.som.rowz: unknown key"),
        ({"agent": {"som": {"rows": "ten"}}}, "agent.som.rows: expected int"),
        ({"agent": {"gamma": 1.5}}, "agent.gamma: must be in [0, 1]"),
        ({"agent": {"epsilon": True}}, "agent.epsilon: expected a number"),
        ({"env": {"num_envs": 0}}, "env.num_envs: must be >= 1"),
        ({"env": 3}, "env: expected a mapping"),
        ({"pretrain": {"mode": "fast"}}, "pretrain.mode: expected online or batch"),
        ({"pretrain": {"schedule": "cosine"}}, "pretrain.schedule: unknown 'cosine'"),
        ({"agent": {"value": "mlp"}}, "agent.value: unknown 'mlp'"),
        ({"online": {"eta2": 0}}, "online.eta2: must be in (0, 1]"),
        ({"episodes": 0}, "episodes: must be >= 1"),
        ({"agent": {"som": {"neighbourhood": "cone"}}}, "agent.som.neighbourhood: unknown 'cone'"),
        ({"logging": {"tensorboard": "yes"}}, "logging.tensorboard: expected true or false"),
    ],
)
def test_bad_config_names_the_key(data, needle):
    with pytest.raises(ConfigError) as exc:
        config_from_dict(data)
    assert needle in str(exc.value)


def test_set_overrides_parse_yaml_scalars_and_reject_unknown_keys(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("agent:\n  epsilon: 0.1\n")
    cfg = load_config(p, ["agent.epsilon=0.25", "agent.som.rows=4", "online.refine=false", "env.gridworld.map=tiny5"])
    assert cfg.agent.epsilon == 0.25 and cfg.agent.som.rows == 4 and cfg.online.refine is False
    assert cfg.env.gridworld.map == "tiny5"
    with pytest.raises(ConfigError, match="agent.sommm: unknown key"):
        load_config(p, ["agent.sommm.rows=3"])
    with pytest.raises(ConfigError, match="expected KEY=VALUE"):
        load_config(p, ["agent.epsilon"])
    with pytest.raises(ConfigError, match="agent.gamma: is not a section"):
        load_config(p, ["agent.gamma.x=1"])


def test_yaml_syntax_error_names_file_and_line(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("agent:\n  gamma: [1, 2\nseed: 3\n")
    with pytest.raises(ConfigError, match=r"bad.yaml:\d+:\d+: invalid YAML"):
        read_yaml(p)
    with pytest.raises(ConfigError, match="config file not found"):
        read_yaml(tmp_path / "missing.yaml")


def test_warnings_for_settings_that_do_nothing():
    from somtd.config import config_warnings

    assert any("online.sigma has no effect" in w for w in config_warnings(load_config("gridworld.yaml")))
    assert config_warnings(load_config("gridworld.yaml", ["agent.som.readout=winner"])) == []
    assert config_warnings(load_config("khepera_fig6.yaml")) == []  # winner readout with refinement
    assert any("online.sigma" in w for w in config_warnings(load_config("khepera.yaml")))  # soft, refine false
    assert config_warnings(load_config("khepera.yaml", ["agent.learner=random"])) == []
