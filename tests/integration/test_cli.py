"""somtd-train end to end, in-process: run directory, TensorBoard scalars, determinism, resume, bad input."""

import csv
import io
import json
from pathlib import Path

import pytest
import torch

from somtd.cli.train import main

TINY = [
    "--set",
    "env.gridworld.map=tiny5",
    "--set",
    "episodes=6",
    "--set",
    "agent.som.rows=3",
    "--set",
    "agent.som.cols=3",
    "--set",
    "pretrain.epochs=5",
    "--set",
    "logging.checkpoint_every=2",
    "--quiet",
]
ROOT = Path(__file__).resolve().parents[2]
GRID = str(ROOT / "configs" / "gridworld.yaml")


def _train(tmp_path, name, *extra):
    rc = main(["--config", GRID, "--logdir", str(tmp_path), "--run-name", name, *TINY, *extra])
    assert rc == 0
    return tmp_path / name


def _rows(run_dir):
    with open(run_dir / "episodes.csv") as f:
        return list(csv.DictReader(f))


def test_run_directory_contents_and_tensorboard_scalars(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run = _train(tmp_path, "r", "--set", "agents=2")
    for name in ("config.yaml", "meta.json", "episodes.csv", "summary.json", "checkpoint.pt"):
        assert (run / name).is_file(), name
    meta = json.loads((run / "meta.json").read_text())
    assert meta["threads"] == 1 and meta["device"] == "cpu" and meta["torch"] == torch.__version__
    assert meta["end_time"] is not None
    summary = json.loads((run / "summary.json").read_text())
    assert summary["shortest_path"] == 14
    assert [a["seed"] for a in summary["agents"]] == [0, 1]
    rows = _rows(run)
    assert [r["episode"] for r in rows if r["agent"] == "1"] == [str(i) for i in range(1, 7)]
    for k in (0, 1):
        acc = EventAccumulator(str(run / f"agent_{k:03d}"))
        acc.Reload()
        tags = acc.Tags()["scalars"]
        for tag in ("charts/episodic_return", "charts/episodic_length", "charts/SPS", "losses/td_error"):
            assert tag in tags, tag
        returns = [e.value for e in acc.Scalars("charts/episodic_return")]
        assert returns == [float(r["return"]) for r in rows if r["agent"] == str(k)]
        assert [e.step for e in acc.Scalars("charts/episodic_return")] == list(range(1, 7))


def test_same_seed_twice_is_identical(tmp_path):
    a = _train(tmp_path, "a", "--set", "agent.epsilon=0.2")
    b = _train(tmp_path, "b", "--set", "agent.epsilon=0.2")
    assert (a / "episodes.csv").read_text() == (b / "episodes.csv").read_text()


def test_resume_equals_uninterrupted_run(tmp_path):
    from somtd.config import load_config
    from somtd.run.training import run_training

    overrides = [TINY[i + 1] for i in range(0, len(TINY) - 1, 2)] + ["agent.epsilon=0.2", "episodes=8"]
    cfg = load_config(GRID, overrides)
    full = run_training(cfg, tmp_path / "full", progress=False)
    part = run_training(cfg, tmp_path / "part", progress=False, stop_after_episodes=3)
    assert not (tmp_path / "part" / "summary.json").exists()
    assert 3 <= len(part.rows) < len(full.rows)
    assert main(["--resume", str(tmp_path / "part"), "--quiet"]) == 0
    assert (tmp_path / "part" / "episodes.csv").read_text() == (tmp_path / "full" / "episodes.csv").read_text()
    s_full = json.loads((tmp_path / "full" / "summary.json").read_text())
    s_part = json.loads((tmp_path / "part" / "summary.json").read_text())
    assert s_full == s_part


def _bad(tmp_path, capsys, argv):
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("somtd-train: error: "), err
    assert "Traceback" not in err[0]
    return err[0]


def test_bad_inputs_exit_2_with_one_line_naming_the_problem(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("agent:\n  som:\n    rows: 3\n")
    bad_map = tmp_path / "m.txt"
    bad_map.write_text("S..\n.x.\n..G\n")
    unreachable = tmp_path / "u.txt"
    unreachable.write_text("S#.\n##.\n..G\n")
    badyaml = tmp_path / "y.yaml"
    badyaml.write_text("agent: [1,\n")
    out = str(tmp_path / "runs")
    cases = [
        (["--config", str(cfg), "--set", "agent.som.rowz=3"], "agent.som.rowz"),
        (["--config", str(cfg), "--set", "agent.gamma=2"], "agent.gamma"),
        (["--config", str(cfg), "--set", "agent.epsilon=lots"], "agent.epsilon"),
        (["--config", str(cfg), "--set", "env.gridworld.map=" + str(bad_map)], ":2:2: unknown character"),
        (["--config", str(cfg), "--set", "env.gridworld.map=" + str(unreachable)], "unreachable"),
        (["--config", str(cfg), "--set", "env.gridworld.map=nosuchmap"], "env.gridworld.map"),
        (["--config", str(cfg), "--set", "env.name=atari"], "env.name"),
        (["--config", str(tmp_path / "missing.yaml")], "config file not found"),
        (["--config", str(badyaml)], "y.yaml:"),
        (["--config", str(cfg), "--threads", "0"], "--threads"),
        (["--config", str(cfg), "--device", "tpu"], "--device"),
        (["--config", str(cfg), "--bogus"], "unrecognized arguments"),
        (["--config", str(cfg), "--set", "noequals"], "KEY=VALUE"),
        ([], "--config"),
        (["--resume", str(tmp_path / "nowhere")], "--resume"),
    ]
    for argv, needle in cases:
        line = _bad(tmp_path, capsys, [*argv, "--logdir", out, "--run-name", "x", "--quiet"])
        assert needle in line, (argv, line)
    assert not (tmp_path / "runs" / "x").exists()  # nothing half-written


def test_existing_run_dir_is_refused_and_untouched(tmp_path, capsys):
    run = _train(tmp_path, "r")
    before = (run / "episodes.csv").read_text()
    line = _bad(tmp_path, capsys, ["--config", GRID, "--logdir", str(tmp_path), "--run-name", "r", *TINY])
    assert "already exists" in line
    assert (run / "episodes.csv").read_text() == before


def test_corrupt_checkpoint_is_one_line_exit_2(tmp_path, capsys):
    run = _train(tmp_path, "r")
    (run / "checkpoint.pt").write_bytes(b"not a checkpoint")
    line = _bad(tmp_path, capsys, ["--resume", str(run), "--quiet"])
    assert "checkpoint" in line


def test_images_and_eval_curves_are_in_the_event_files(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run = _train(tmp_path, "img", "--set", "logging.image_every=3", "--set", "logging.eval_every=3")
    acc = EventAccumulator(str(run / "agent_000"), size_guidance={"images": 0})
    acc.Reload()
    assert {"images/value", "images/neurons"} <= set(acc.Tags()["images"])
    assert [e.step for e in acc.Images("images/value")] == [0, 3, 6]
    img = acc.Images("images/neurons")[-1]
    assert img.width > 100 and img.height > 100 and img.encoded_image_string[:4] == b"\x89PNG"
    for tag in ("eval/greedy_return", "som/quantization_error", "som/topographic_error"):
        assert [e.step for e in acc.Scalars(tag)] == [0, 3, 6], tag
    summary = json.loads((run / "summary.json").read_text())
    assert acc.Scalars("eval/greedy_return")[-1].value == summary["agents"][0]["greedy_return"]


def test_builtin_config_resolves_from_another_directory(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["--print-config", "--config", "khepera.yaml", "--set", "pretrain.arenas=[empty, cluttered]"]) == 0
    out = capsys.readouterr().out
    assert "name: khepera" in out and "- cluttered" in out
    assert main(["--list-configs"]) == 0
    assert "khepera.yaml" in capsys.readouterr().out


def test_pretrain_arenas_are_checked(tmp_path, capsys):
    line = _bad(
        tmp_path,
        capsys,
        [
            "--config",
            "khepera.yaml",
            "--set",
            "pretrain.arenas=[nosuch]",
            "--quiet",
            "--logdir",
            str(tmp_path),
            "--set",
            "agent.som.rows=2",
            "--set",
            "pretrain.sample=10",
        ],
    )
    assert "pretrain.arenas" in line
    line = _bad(
        tmp_path, capsys, ["--config", GRID, "--set", "pretrain.arenas=[empty]", "--quiet", "--logdir", str(tmp_path)]
    )
    assert "pretrain.arenas: only the khepera env" in line


@pytest.mark.parametrize(
    "option",
    ["agent.planning.steps=2", "consolidation.enabled=true", "agent.learner=qlearning"],
    ids=["planning", "consolidation", "qsom"],
)
def test_resume_with_each_option_equals_uninterrupted_run(tmp_path, option):
    # learner and value state beyond the map (remembered look-aheads, dynamic neurons) travel in the checkpoint
    from somtd.config import load_config
    from somtd.run.training import run_training

    extra = ["consolidation.every=2"] if option.startswith("consolidation") else []
    # env.max_steps=150: the 3x3 map rarely finds tiny5's goal, so episodes would run to the 1000-step cap
    overrides = [TINY[i + 1] for i in range(0, len(TINY) - 1, 2)] + ["episodes=8", "env.max_steps=150", option, *extra]
    cfg = load_config(GRID, overrides)
    run_training(cfg, tmp_path / "full", progress=False)
    run_training(cfg, tmp_path / "part", progress=False, stop_after_episodes=3)
    assert main(["--resume", str(tmp_path / "part"), "--quiet"]) == 0
    assert (tmp_path / "part" / "episodes.csv").read_text() == (tmp_path / "full" / "episodes.csv").read_text()


def test_progress_in_a_log_file_is_a_plain_line_every_tenth(tmp_path, capsys):
    """Issue 12: stderr not a terminal -> one plain line per 10% (not tqdm's two lines per episode)."""
    from somtd.run.progress import Progress

    log = io.StringIO()
    p = Progress(100, 0, "run", stream=log)
    for _ in range(100):
        p.update(1, ret="-14.0")
    p.close()
    lines = log.getvalue().splitlines()
    assert len(lines) == 10 and lines[-1].startswith("run: 100/100 episodes (100%)"), lines


def test_quiet_keeps_the_run_directory_line(tmp_path, capsys):
    _train(tmp_path, "q")  # TINY has --quiet
    out = capsys.readouterr().out.splitlines()
    assert out == [f"run directory: {tmp_path / 'q'}"]


def test_eval_curves_and_images_change_no_result(tmp_path):
    """The shipped configs log eval/* and images (issue 12): greedy rollouts draw no random numbers, so the
    training episodes are bit for bit those of a run without them."""
    a = _train(tmp_path, "plain", "--set", "agent.epsilon=0.2", "--set", "logging.tensorboard=true")
    b = _train(
        tmp_path, "logged", "--set", "agent.epsilon=0.2", "--set", "logging.tensorboard=true",
        "--set", "logging.eval_every=2", "--set", "logging.image_every=3",
    )  # fmt: skip
    assert (a / "episodes.csv").read_text() == (b / "episodes.csv").read_text()
    assert any((b / "agent_000").iterdir())
