"""somtd-sweep: grid expansion, population == solo end to end, failed members, outputs, CLI errors, Ctrl-C."""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import signal
from pathlib import Path

import pytest
import torch
import yaml

from somtd.cli.sweep import main
from somtd.config import config_from_dict, load_config
from somtd.population import build_population
from somtd.run.loop import initial_loop_state, train_steps
from somtd.run.metrics import summarise
from somtd.run.rollout import evaluation_episodes, greedy_rollout
from somtd.sweep.members import OBJECTIVES, group_members, make_members, run_members
from somtd.sweep.space import SweepError, expand_grid, parse_grid, parse_search

TINY = {
    "seed": 3,
    "episodes": 6,
    "env": {"name": "gridworld", "gridworld": {"map": "tiny5"}, "max_steps": 100},
    "agent": {"epsilon": 0.1, "som": {"rows": 3, "cols": 3}},
    "pretrain": {"epochs": 4},
    "online": {"sigma": 0.5, "eta": 0.1, "eta2": 0.5, "refine": True},
    "logging": {"checkpoint_every": 0, "tensorboard": False},
}
EPS = OBJECTIVES["episodes_to_optimal"]


@pytest.fixture
def base_yaml(tmp_path: Path) -> Path:
    p = tmp_path / "base.yaml"
    p.write_text(yaml.safe_dump(TINY))
    return p


def solo(cfg):
    """A solo run of one member config: its episodes (agent column 0) and summary entry."""
    pop = build_population([cfg])
    ls = initial_loop_state(pop)
    train_steps(pop, ls)
    total = ls.agent_steps.tolist() if ls.agent_steps is not None else None
    summary = summarise(
        pop,
        ls.rows,
        greedy_rollout(pop),
        row_steps=ls.row_steps,
        total_steps=total,
        evaluation=evaluation_episodes(pop),
    )
    return ls.rows, summary["agents"][0]


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path) as f:
        return list(csv.DictReader(f))


# -- grid expansion and parsing ------------------------------------------------------------------------------


def test_grid_expansion_is_the_cartesian_product_first_key_slowest():
    grid = [parse_grid("agent.som.rows=3,4"), parse_grid("online.sigma=0.25,0.5,1")]
    assert grid[0] == ("agent.som.rows", [3, 4])
    combos = expand_grid(grid)
    assert len(combos) == 6
    assert combos[0] == {"agent.som.rows": 3, "online.sigma": 0.25}
    assert combos[2] == {"agent.som.rows": 3, "online.sigma": 1}
    assert combos[3] == {"agent.som.rows": 4, "online.sigma": 0.25}
    members = make_members(combos, TINY, seeds=3)
    assert len(members) == 18
    assert [m.cfg.seed for m in members[:4]] == [3, 4, 5, 3]  # seed_j = base seed + j
    assert [m.trial for m in members[:4]] == [0, 0, 0, 1]
    assert all(m.cfg.agents == 1 for m in members)
    assert members[4].cfg.online.sigma == 0.5 and members[4].cfg.agent.som.rows == 3
    # shape keys split populations, per-agent keys do not
    groups = group_members(members)
    assert [len(g) for g in groups] == [9, 9]
    assert {m.cfg.agent.som.rows for m in groups[1]} == {4}
    assert [len(g) for g in group_members(members, max_population=4)] == [4, 4, 1, 4, 4, 1]


def test_search_parsing_ints_logs_and_choices():
    d = parse_search("agent.som.rows=2:6")
    assert (d.kind, d.low, d.high, d.log) == ("int", 2, 6, False)
    d = parse_search("online.eta2=0.01:1:log")
    assert (d.kind, d.low, d.high, d.log) == ("float", 0.01, 1.0, True)
    d = parse_search("agent.som.readout=winner,soft")
    assert d.kind == "categorical" and d.choices == ("winner", "soft")
    bad_specs = (
        "agent.som.rows=2.5:6",
        "online.eta2=1:0.1",
        "online.eta2=0:1:log",
        "agent.som.readout=0:1",
        "x=1:2",
    )
    for bad in bad_specs:
        with pytest.raises(SweepError):
            parse_search(bad)


# -- population == solo, end to end --------------------------------------------------------------------------


def test_every_member_of_a_sweep_population_equals_its_solo_run():
    combos = expand_grid([parse_grid("online.eta2=0.2,0.9"), parse_grid("agent.epsilon=0,0.3")])
    members = make_members(combos, TINY, seeds=2)
    assert len(group_members(members)) == 1  # one population of 8 agents
    results = run_members(members, EPS)
    assert [r.status for r in results] == ["ok"] * 8
    for r in results:
        rows, entry = solo(r.member.cfg)
        assert r.rows == rows, f"member {r.member.index} differs from its solo run"
        assert {k: v for k, v in r.summary.items() if k not in ("agent",)} == {
            k: v for k, v in entry.items() if k not in ("agent",)
        }
    # the members really differ (the test would be vacuous otherwise)
    assert len({tuple(map(tuple, r.rows)) for r in results}) > 4


def test_cli_episodes_csv_equals_solo_runs(base_yaml: Path, tmp_path: Path):
    rc = main(
        ["--config", str(base_yaml), "--grid", "online.sigma=0.25,1", "--grid", "agent.som.rows=3,4"]
        + ["--seeds", "2", "--logdir", str(tmp_path / "runs"), "--run-name", "g", "--quiet"]
    )
    assert rc == 0
    d = tmp_path / "runs" / "g"
    eps = read_csv(d / "episodes.csv")
    sweep = read_csv(d / "sweep.csv")
    assert len(sweep) == 8
    for row in sweep:
        cfg = load_config(base_yaml, [f"online.sigma={row['online.sigma']}", f"agent.som.rows={row['agent.som.rows']}"])
        cfg = dataclasses.replace(cfg, seed=int(row["seed"]))
        rows, entry = solo(cfg)
        mine = [
            [int(e["env"]), int(e["episode"]), float(e["return"]), int(e["length"])]
            for e in eps
            if e["member"] == row["member"]
        ]
        assert mine == [[r[1], r[2], r[3], r[4]] for r in rows]
        want = entry["episodes_to_optimal"]
        assert float(row["objective"]) == (want if want is not None else TINY["episodes"] + 1)


# -- failures ------------------------------------------------------------------------------------------------


def test_a_failed_member_does_not_disturb_the_others():
    combos = expand_grid([parse_grid("online.eta2=0.2,0.5,0.9")])
    members = make_members(combos, TINY, seeds=1)

    def poison(pop, group):  # member 1's values become NaN before the first step
        pop.value.v[1] = float("nan")  # [N]

    results = run_members(members, EPS, inject=poison)
    assert [r.status for r in results] == ["ok", "failed", "ok"]
    assert results[1].rows == [] and results[1].objective == TINY["episodes"] + 1  # worst, not missing
    without = run_members([members[0], members[2]], EPS)
    assert results[0].rows == without[0].rows and results[2].rows == without[1].rows
    assert results[0].summary == without[0].summary
    assert results[2].summary["episodes"] == TINY["episodes"]


def test_failure_midway_keeps_earlier_episodes_and_masks_the_rest():
    members = make_members([{}], TINY, seeds=3)

    def poison_later(pop, group):
        orig = pop.learner.learn
        calls = {"n": 0}

        def learn(obs, res, active):
            calls["n"] += 1
            if calls["n"] == 40:
                pop.value.v[2, 0] = float("inf")  # [A, N] one entry of member 2
            return orig(obs, res, active)

        pop.learner.learn = learn

    results = run_members(members, EPS, inject=poison_later)
    assert [r.status for r in results] == ["ok", "ok", "failed"]
    ref = run_members(members[:2], EPS)
    assert [r.rows for r in results[:2]] == [r.rows for r in ref]
    assert len(results[2].rows) < TINY["episodes"]


def test_cli_failed_member_is_marked_in_sweep_csv(base_yaml: Path, tmp_path: Path, capsys):
    # the eta2 = 0.9 members' values become NaN before the first step (value_init: inf, which did this before,
    # is now refused by the config's finite-float check)
    def poison(pop, group):
        for k, m in enumerate(group):
            if m.params["online.eta2"] == 0.9:
                pop.value.v[k] = float("nan")  # [N]

    rc = main(
        ["--config", str(base_yaml), "--grid", "online.eta2=0.5,0.9", "--seeds", "2"]
        + ["--logdir", str(tmp_path), "--run-name", "f"],
        _inject=poison,
    )
    assert rc == 0
    rows = read_csv(tmp_path / "f" / "sweep.csv")
    assert [r["status"] for r in rows] == ["ok", "ok", "failed", "failed"]
    assert all(float(r["objective"]) == TINY["episodes"] + 1 for r in rows[2:])
    out = capsys.readouterr().out
    assert "failed" in out.splitlines()[0]
    best = yaml.safe_load((tmp_path / "f" / "best.yaml").read_text())
    assert best["online"]["eta2"] == 0.5


# -- outputs -------------------------------------------------------------------------------------------------


def test_outputs_table_best_yaml_and_tensorboard_hparams(base_yaml: Path, tmp_path: Path, capsys):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    rc = main(
        ["--config", str(base_yaml), "--grid", "online.eta2=0.1,0.9", "--seeds", "2"]
        + ["--set", "logging.tensorboard=true", "--objective", "return_last10"]
        + ["--logdir", str(tmp_path), "--run-name", "o"]
    )
    assert rc == 0
    d = tmp_path / "o"
    rows = read_csv(d / "sweep.csv")
    assert list(rows[0])[:6] == ["member", "trial", "seed", "online.eta2", "objective", "status"]
    assert [r["seed"] for r in rows] == ["3", "4", "3", "4"]
    means = {}
    for t in ("0", "1"):
        vals = [float(r["objective"]) for r in rows if r["trial"] == t]
        means[t] = sum(vals) / 2
    best_trial = max(means, key=means.get)  # return_last10 is maximised
    table = capsys.readouterr().out.splitlines()
    assert "return_last10 mean" in table[0]
    assert table[1].split()[1] == best_trial  # best first
    assert float(table[1].split()[-2]) == pytest.approx(means[best_trial], abs=1e-3)
    best = (d / "best.yaml").read_text()
    cfg = config_from_dict(yaml.safe_load(best))
    assert cfg.agents == 2 and cfg.seed == 3
    assert cfg.online.eta2 == [0.1, 0.9][int(best_trial)]
    # runnable with somtd-train
    from somtd.cli.train import main as train_main

    argv = ["--config", str(d / "best.yaml"), "--logdir", str(tmp_path), "--run-name", "b", "--quiet"]
    assert train_main(argv) == 0
    # TensorBoard: one run per member with its hyperparameters and the summary metrics
    runs = sorted(p.name for p in d.glob("member_*"))
    assert runs == ["member_0000", "member_0001", "member_0002", "member_0003"]
    acc = EventAccumulator(str(d / "member_0002"))
    acc.Reload()
    assert "charts/episodic_return" in acc.Tags()["scalars"]
    assert "summary/objective_return_last10" in acc.Tags()["scalars"]
    logged = acc.Scalars("summary/objective_return_last10")[0].value
    assert logged == pytest.approx(float(rows[2]["objective"]))
    from tensorboard.plugins.hparams import plugin_data_pb2

    content = acc.PluginTagToContent("hparams")
    session = plugin_data_pb2.HParamsPluginData.FromString(content["_hparams_/session_start_info"])
    hp = session.session_start_info.hparams
    assert hp["online.eta2"].number_value == pytest.approx(0.9) and hp["seed"].number_value == 3


# -- CLI errors ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--grid", "agent.nope=1,2"], "agent.nope"),
        (["--grid", "online.sigma"], "online.sigma"),
        (["--grid", "online.sigma="], "online.sigma"),
        (["--grid", "online.sigma=0.1,,0.2"], "online.sigma"),
        (["--grid", "online.eta2=0.5,7"], "online.eta2"),
        (["--grid", "agent.som.rows=3,ten"], "agent.som.rows"),
        (["--grid", "seed=1,2"], "--seeds"),
        (["--grid", "online.sigma=1,2", "--grid", "online.sigma=3"], "online.sigma"),
        (["--search", "online.eta2=0.1:1"], "--trials"),
        (["--search", "online.nope=0.1:1", "--trials", "2"], "online.nope"),
        (["--search", "online.eta2=0.1-1", "--trials", "2"], "online.eta2"),
        (["--search", "online.eta2=0.5:2", "--trials", "2"], "online.eta2"),
        (["--search", "agent.som.rows=2:4.5", "--trials", "2"], "agent.som.rows"),
        (["--search", "online.eta2=0.1:1:log", "--trials", "0"], "--trials"),
        (["--grid", "online.sigma=1,2", "--objective", "speed"], "speed"),
        (["--grid", "online.sigma=1,2", "--storage", "journal:x"], "--storage"),
        (["--grid", "online.sigma=1,2", "--set", "agent.bad=1"], "agent.bad"),
        ([], "--grid"),
        (["--search", "online.eta2=0.1:1", "--trials", "2", "--storage", "nodb"], "nodb"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv, needle, base_yaml: Path, tmp_path: Path, capsys):
    rc = main(["--config", str(base_yaml), "--logdir", str(tmp_path), "--quiet", *argv])
    err = capsys.readouterr().err
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("somtd-sweep: error: "), err
    assert needle in lines[0]
    assert "Traceback" not in err
    assert not any(tmp_path.glob("*_sweep_*"))


def test_missing_config_and_existing_dir(base_yaml: Path, tmp_path: Path, capsys):
    assert main(["--config", str(tmp_path / "nope.yaml"), "--grid", "online.sigma=1,2"]) == 2
    (tmp_path / "x").mkdir()
    argv = ["--config", str(base_yaml), "--grid", "online.sigma=1,2"]
    argv += ["--logdir", str(tmp_path), "--run-name", "x"]
    assert main(argv) == 2
    err = capsys.readouterr().err.splitlines()
    assert "config file not found" in err[0] and "already exists" in err[1]


# -- Ctrl-C --------------------------------------------------------------------------------------------------


def test_ctrl_c_writes_what_finished_and_exits_130(base_yaml: Path, tmp_path: Path, capsys):
    built = []

    def ctrl_c_on_second_population(pop, group):
        built.append(len(group))
        if len(built) == 2:
            os.kill(os.getpid(), signal.SIGINT)  # the handler only raises a flag

    argv = ["--config", str(base_yaml), "--grid", "agent.som.rows=3,4", "--grid", "online.sigma=0.5,1"]
    argv += ["--seeds", "2", "--logdir", str(tmp_path), "--run-name", "c", "--quiet"]
    before = signal.getsignal(signal.SIGINT)  # default_int_handler, or SIG_IGN when started in the background
    rc = main(argv, _inject=ctrl_c_on_second_population)
    assert rc == 130
    assert built == [4, 4]
    rows = read_csv(tmp_path / "c" / "sweep.csv")
    assert [r["status"] for r in rows] == ["ok"] * 4 + ["interrupted"] * 4
    assert all(r["objective"] == "" for r in rows[4:])
    eps = read_csv(tmp_path / "c" / "episodes.csv")
    assert {e["member"] for e in eps} == {"0", "1", "2", "3"}
    assert (tmp_path / "c" / "best.yaml").is_file()
    assert signal.getsignal(signal.SIGINT) is before  # restored to what it was


def test_null_objective_scores_worst_not_missing():
    from somtd.sweep.members import score

    cfg = make_members([{}], TINY, seeds=1)[0].cfg
    eps, length, ret = OBJECTIVES["episodes_to_optimal"], OBJECTIVES["greedy_length"], OBJECTIVES["return_last10"]
    assert score(eps, "ok", {"episodes_to_optimal": None}, cfg) == TINY["episodes"] + 1  # never optimal
    assert score(eps, "ok", {"episodes_to_optimal": 3}, cfg) == 3.0
    assert score(eps, "failed", {"episodes_to_optimal": 3}, cfg) == TINY["episodes"] + 1  # failed: worst
    assert score(length, "ok", {"greedy_length": None}, cfg) == TINY["env"]["max_steps"] + 1
    assert score(ret, "ok", {"return_last10": None}, cfg) == -math.inf
    assert score(eps, "interrupted", None, cfg) is None  # not finished: no score at all
    assert torch.get_num_threads() == 1


# -- the sweep: section and linked keys --------------------------------------------------------------------------


def test_repo_sweep_config_and_its_documented_command(tmp_path: Path):
    import shlex

    from somtd.cli.sweep import build_parser, sweep_options
    from somtd.config import load_config as load
    from somtd.sweep.driver import make_plan

    repo = Path(__file__).resolve().parents[2]
    path = repo / "configs/sweep_gridworld.yaml"
    assert load(path).agents == 10  # a plain somtd-train config too
    (line,) = [ln for ln in path.read_text().splitlines() if ln.startswith("#   somtd-sweep ")]
    argv = shlex.split(line[len("#   somtd-sweep ") :])
    argv[argv.index("--config") + 1] = str(path)
    plan = make_plan(sweep_options(build_parser().parse_args(argv), argv))
    assert plan.seeds == 10 and plan.objective.name == "episodes_to_optimal"
    members = make_members(expand_grid(plan.grid), plan.base, plan.seeds)
    assert len(members) == 160
    groups = group_members(members)
    assert [len(g) for g in groups] == [40] * 4
    assert {(m.cfg.agent.som.rows, m.cfg.agent.som.cols) for m in members} == {(6, 6), (8, 8), (10, 10), (12, 12)}
    assert {m.cfg.online.sigma for m in members} == {0.1, 0.25, 0.5, 1.0}
    assert members[0].cfg.agent.som.readout == "winner"
    assert {m.cfg.seed for m in members} == set(range(10))


def test_sweep_section_flags_override_and_linked_keys(tmp_path: Path):
    cfg = {**TINY, "sweep": {"seeds": 3, "grid": {"agent.som.rows+agent.som.cols": [2, 3]}}}
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(cfg))
    assert main(["--config", str(p), "--logdir", str(tmp_path), "--run-name", "a", "--quiet"]) == 0
    rows = read_csv(tmp_path / "a" / "sweep.csv")
    assert len(rows) == 6 and rows[0]["agent.som.rows+agent.som.cols"] == "2"
    best = yaml.safe_load((tmp_path / "a" / "best.yaml").read_text())
    assert best["agent"]["som"]["rows"] == best["agent"]["som"]["cols"] and "sweep" not in best
    # flags win: --seeds overrides, --grid replaces the file's grid
    argv = ["--config", str(p), "--seeds", "1", "--grid", "online.sigma=0.5,1"]
    assert main([*argv, "--logdir", str(tmp_path), "--run-name", "b", "--quiet"]) == 0
    rows = read_csv(tmp_path / "b" / "sweep.csv")
    assert len(rows) == 2 and "online.sigma" in rows[0] and "agent.som.rows+agent.som.cols" not in rows[0]
    p.write_text(yaml.safe_dump({**TINY, "sweep": {"grids": {}}}))
    assert main(["--config", str(p), "--logdir", str(tmp_path), "--quiet"]) == 2
    with pytest.raises(SweepError, match="different types"):
        parse_grid("agent.som.rows+online.sigma=1,2")


def test_sweeping_a_key_that_does_nothing_warns(tmp_path, capsys):
    from pathlib import Path

    cfg = Path(__file__).resolve().parents[2] / "configs" / "gridworld.yaml"
    argv = [
        "--config",
        str(cfg),
        "--grid",
        "online.sigma=0.1,0.5",
        "--seeds",
        "1",
        "--set",
        "env.gridworld.map=tiny5",
        "--set",
        "episodes=2",
        "--set",
        "agent.som.rows=3",
        "--set",
        "agent.som.cols=3",
        "--set",
        "pretrain.epochs=2",
        "--logdir",
        str(tmp_path),
        "--run-name",
        "w",
    ]
    assert main(argv) == 0
    assert "somtd-sweep: warning: online.sigma has no effect" in capsys.readouterr().err


# -- built-in config names and the 0.1 keys (issue 12) ----------------------------------------------------------

TINY_SET = ("env.gridworld.map=tiny5", "episodes=3", "agent.som.rows=3", "agent.som.cols=3", "pretrain.epochs=2")


def test_a_builtin_config_name_resolves_as_in_somtd_train(tmp_path: Path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # no gridworld.yaml here: only the built-in name can resolve
    argv = ["--config", "gridworld.yaml", "--grid", "online.sigma=0.5,1", "--seeds", "1"]
    for o in TINY_SET:
        argv += ["--set", o]
    assert main([*argv, "--logdir", str(tmp_path), "--run-name", "b", "--quiet"]) == 0, capsys.readouterr().err
    rows = read_csv(tmp_path / "b" / "sweep.csv")
    assert [r["online.sigma"] for r in rows] == ["0.5", "1"] and {r["status"] for r in rows} == {"ok"}
    best = yaml.safe_load((tmp_path / "b" / "best.yaml").read_text())
    assert best["env"]["gridworld"]["map"] == "tiny5"
    # a bare name without .yaml too, as somtd-train takes it; an unknown name lists the built-in configs
    assert main(["--config", "gridworld", *argv[2:], "--logdir", str(tmp_path), "--run-name", "c", "--quiet"]) == 0
    capsys.readouterr()
    assert main(["--config", "nosuch.yaml", *argv[2:], "--logdir", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "config file not found" in err and "gridworld.yaml" in err


def test_old_swept_keys_map_to_the_new_layout(tmp_path: Path, caplog):
    from somtd.sweep.space import canonical_key, member_config, section_space

    assert canonical_key("agent.readout") == "agent.som.readout"
    assert canonical_key("agent.planning_steps+agent.planning_batch") == "agent.planning.steps+agent.planning.batch"
    assert canonical_key("agent.som.rows") == "agent.som.rows"
    assert parse_grid("agent.readout=winner,soft") == ("agent.som.readout", ["winner", "soft"])
    assert parse_search("agent.soft_width=0.5:2").key == "agent.som.soft_width"
    grid, dims = section_space({"grid": {"env.map": ["tiny5"]}, "search": {"agent.table_alpha": "0.1:1"}})
    assert grid == [("env.gridworld.map", ["tiny5"])] and dims[0].key == "agent.table.alpha"
    # a base config in the old layout and a swept new key (or old key) do not conflict
    old = {**TINY, "env": {"name": "gridworld", "map": "tiny5", "max_steps": 100}}
    old["agent"] = {**TINY["agent"], "readout": "winner"}
    for key in ("agent.som.readout", "agent.readout"):
        cfg = member_config(old, {key: "soft"})
        assert cfg.agent.som.readout == "soft" and cfg.env.gridworld.map == "tiny5"
    assert old["agent"]["readout"] == "winner"  # the base is not modified


def test_cli_sweeps_an_old_key_over_an_old_layout_base(tmp_path: Path, capsys):
    old = {**TINY, "env": {"name": "gridworld", "map": "tiny5", "max_steps": 100}}
    old["agent"] = {**TINY["agent"], "readout": "winner"}
    p = tmp_path / "old.yaml"
    p.write_text(yaml.safe_dump(old))
    argv = ["--config", str(p), "--grid", "agent.readout=winner,soft", "--seeds", "1", "--set", "episodes=3"]
    assert main([*argv, "--logdir", str(tmp_path), "--run-name", "o", "--quiet"]) == 0, capsys.readouterr().err
    rows = read_csv(tmp_path / "o" / "sweep.csv")
    assert [r["agent.som.readout"] for r in rows] == ["winner", "soft"]
    saved = yaml.safe_load((tmp_path / "o" / "config.yaml").read_text())
    assert "map" not in saved["env"] and saved["env"]["gridworld"]["map"] == "tiny5"
    best = yaml.safe_load((tmp_path / "o" / "best.yaml").read_text())
    assert best["agent"]["som"]["readout"] in ("winner", "soft") and "readout" not in best["agent"]
    # an old key and its new key are one key: given twice
    argv = ["--config", str(p), "--grid", "agent.readout=winner,soft", "--grid", "agent.som.readout=soft,winner"]
    assert main([*argv, "--logdir", str(tmp_path), "--quiet"]) == 2
    assert "given twice" in capsys.readouterr().err


def test_greedy_length_worst_uses_the_envs_own_cap(tmp_path: Path, monkeypatch):
    from somtd.population import USER_ENV_MAX_STEPS
    from somtd.sweep.members import env_cap

    (tmp_path / "capped_env.py").write_text(
        "class Capped:\n"
        "    def __init__(self, num_agents, num_envs, max_steps=37, seeds=None, device=None):\n"
        "        pass\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    length = OBJECTIVES["greedy_length"]
    for name, cap in (("capped_env:Capped", 37), ("no_such_module_xyz:Env", USER_ENV_MAX_STEPS)):
        cfg = config_from_dict({**TINY, "env": {"name": name}})
        assert cfg.env.max_steps is None and env_cap(cfg) == cap
        assert length.worst(cfg) == cap + 1
    assert env_cap(config_from_dict({**TINY, "env": {"name": "gridworld"}})) == 1000
