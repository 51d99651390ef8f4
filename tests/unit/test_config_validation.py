"""Validation (issue 11 item 5): finite floats, YAML numbers in every float() notation, duplicate keys, hard
ceilings and the up-front memory estimate."""

import time

import pytest

from somtd.config import (
    MAX_AGENTS,
    Config,
    ConfigError,
    check_memory,
    config_from_dict,
    default_memory_limit,
    estimate_memory_bytes,
    load_config,
    parse_memory_limit,
    parse_yaml,
    read_yaml,
)


@pytest.mark.parametrize(
    "override, key",
    [
        ("agent.value_init=.nan", "agent.value_init"),
        ("agent.value_init=nan", "agent.value_init"),
        ("online.sigma=.inf", "online.sigma"),
        ("online.eta=inf", "online.eta"),
        ("agent.som.soft_width=.inf", "agent.som.soft_width"),
        ("pretrain.sigma_start=-.inf", "pretrain.sigma_start"),
        ("env.khepera.forward_reward=.inf", "env.khepera.forward_reward"),
    ],
)
def test_non_finite_floats_are_refused_naming_the_key(override, key):
    with pytest.raises(ConfigError) as exc:
        load_config("khepera.yaml" if "khepera" in key else "gridworld.yaml", [override])
    msg = str(exc.value)
    assert msg.startswith(key + ":") and "\n" not in msg


@pytest.mark.parametrize(
    "text, value",
    [("1e9", 1e9), ("1e-3", 1e-3), ("1E5", 1e5), (".5", 0.5), ("-1.5e-2", -0.015), ("+2.", 2.0), ("1.5e3", 1500.0)],
)
def test_yaml_reads_every_float_notation(text, value):
    assert parse_yaml(f"x: {text}") == {"x": value}
    cfg = load_config("gridworld.yaml", [f"agent.value_init={text}"])
    assert cfg.agent.value_init == value


def test_yaml_ints_strings_and_quoted_numbers():
    assert parse_yaml("a: 12\nb: abc\nc: '1e-3'\nd: 1_000\ne: -.inf") == {
        "a": 12,
        "b": "abc",
        "c": "1e-3",
        "d": 1000,
        "e": float("-inf"),
    }
    assert load_config(None, ["agent.epsilon='1e-3'"]).agent.epsilon == 1e-3  # float keys read float() strings


def test_int_keys_take_integral_floats_only():
    assert load_config(None, ["pretrain.sample=1e3"]).pretrain.sample == 1000
    with pytest.raises(ConfigError, match="pretrain.sample: expected int, got 2.5"):
        load_config(None, ["pretrain.sample=2.5"])
    with pytest.raises(ConfigError, match="pretrain.sample: expected int"):
        load_config(None, ["pretrain.sample=.inf"])


def test_file_with_exponent_numbers(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("agent:\n  epsilon: 1e-3\n  value_init: -1E1\npretrain:\n  sample: 2e3\n")
    cfg = load_config(p)
    assert (cfg.agent.epsilon, cfg.agent.value_init, cfg.pretrain.sample) == (1e-3, -10.0, 2000)


def test_duplicate_yaml_keys_are_an_error_naming_key_and_line(tmp_path):
    p = tmp_path / "dup.yaml"
    p.write_text("agent:\n  epsilon: 0.1\n  gamma: 0.9\n  epsilon: 0.2\n")
    with pytest.raises(ConfigError, match=r"dup.yaml:4:3: invalid YAML: duplicate key 'epsilon'"):
        read_yaml(p)
    p.write_text("seed: 1\nseed: 2\n")
    with pytest.raises(ConfigError, match=r"dup.yaml:2:1: .*duplicate key 'seed'"):
        load_config(p)
    p.write_text("agent:\n  som:\n    rows: 3\nenv:\n  som:\n    rows: 3\n")  # same key in two mappings is fine
    assert read_yaml(p)["env"] == {"som": {"rows": 3}}


@pytest.mark.parametrize(
    "override, key",
    [
        ("agents=1000000000", "agents"),
        ("agents=1e9", "agents"),
        ("env.num_envs=1000000000", "env.num_envs"),
        ("agent.planning.buffer=10000000000", "agent.planning.buffer"),
        ("pretrain.sample=1e12", "pretrain.sample"),
    ],
)
def test_absurd_sizes_fail_in_milliseconds(override, key):
    t = time.perf_counter()
    with pytest.raises(ConfigError) as exc:
        load_config("gridworld_table.yaml" if "planning" in key else "gridworld.yaml", [override], max_memory=0)
    assert time.perf_counter() - t < 1.0
    assert str(exc.value).startswith(key + ":") and "must be <=" in str(exc.value)
    assert MAX_AGENTS <= 1 << 20


def test_memory_estimate_grows_with_the_shapes_and_is_checked():
    small = load_config("gridworld.yaml", max_memory=0)
    assert 0 < estimate_memory_bytes(small) < 1 << 30
    big = load_config("khepera_fig6.yaml", ["agents=4096", "env.num_envs=256"], max_memory=0)
    need = estimate_memory_bytes(big)
    assert need > 100 * (1 << 30)  # 1M Khepera envs, 30x30 maps: far beyond a laptop
    with pytest.raises(ConfigError) as exc:
        check_memory(big, 8 << 30)
    msg = str(exc.value)
    assert "needs about" in msg and "above the limit of 8.0 GiB (--max-memory)" in msg and "\n" not in msg
    check_memory(big, 0)  # 0: no check
    check_memory(small, 8 << 30)
    plan = load_config(
        "gridworld_table.yaml", ["agent.planning.steps=1", "agent.planning.buffer=16000000"], max_memory=0
    )
    assert estimate_memory_bytes(plan) > 16_000_000 * 16
    with pytest.raises(ConfigError, match="--max-memory"):
        load_config("khepera.yaml", ["agents=4096", "env.num_envs=256"], max_memory=8 << 30)


def test_load_config_checks_the_default_limit():
    limit = default_memory_limit()
    assert limit >= 0
    if limit:
        with pytest.raises(ConfigError, match="--max-memory"):
            load_config("khepera.yaml", ["agents=65536", "env.num_envs=256"])


def test_parse_memory_limit():
    assert parse_memory_limit("8G") == 8 << 30
    assert parse_memory_limit("512MiB") == 512 << 20
    assert parse_memory_limit("1e9") == 10**9
    assert parse_memory_limit("0") == 0
    assert 0 <= parse_memory_limit("50%")
    with pytest.raises(ConfigError, match="--max-memory"):
        parse_memory_limit("lots")


def test_defaults_pass_and_old_behaviours_kept():
    assert config_from_dict({}) == Config()
    with pytest.raises(ConfigError, match="agent.epsilon: expected a number"):
        config_from_dict({"agent": {"epsilon": True}})
    with pytest.raises(ConfigError, match="agent.epsilon: expected a number"):
        config_from_dict({"agent": {"epsilon": "lots"}})
