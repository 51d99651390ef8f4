"""One test per defect of issue 11: locks, one-line errors, Ctrl-C, tracebacks, TensorBoard after resume,
checkpoints lacking keys, module:Class run directories."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch

from somtd.cli.eval import main as eval_main
from somtd.cli.train import main as train_main

REPO = Path(__file__).resolve().parents[2]
TINY = ["--config", str(REPO / "configs/gridworld.yaml"), "--quiet"]
for _o in ("env.gridworld.map=tiny5", "episodes=6", "agent.som.rows=4", "agent.som.cols=4", "pretrain.epochs=5"):
    TINY += ["--set", _o]


def _train(tmp_path: Path, name: str, *extra: str) -> int:
    return train_main(
        [*TINY, "--logdir", str(tmp_path), "--run-name", name, "--set", "logging.tensorboard=false", *extra]
    )


def test_help_exits_0(capsys) -> None:
    assert train_main(["--help"]) == 0


@pytest.mark.parametrize("content", [b"\x00\x01\xff\xfe binary", "seed: 0\nname: caf\xe9\n".encode("latin-1")])
def test_undecodable_config_is_one_line(tmp_path: Path, capsys, content: bytes) -> None:
    cfg = tmp_path / "bad.yaml"
    cfg.write_bytes(content)
    assert train_main(["--config", str(cfg), "--logdir", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("somtd-train: error:")


def test_bad_run_dirs_are_one_line(tmp_path: Path, capsys) -> None:
    (tmp_path / "afile").write_text("x")
    assert train_main([*TINY, "--logdir", str(tmp_path / "afile")]) == 2
    assert train_main([*TINY, "--logdir", str(tmp_path), "--run-name", "x" * 300]) == 2
    errs = [ln for ln in capsys.readouterr().err.splitlines() if "error" in ln]
    assert len(errs) == 2 and all(e.startswith("somtd-train: error:") for e in errs)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_interrupt_in_preclassification_exits_130_and_leaves_nothing(tmp_path: Path, monkeypatch) -> None:
    import somtd.cli.train as t

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(t, "build_population", boom)
    assert _train(tmp_path, "r") == 130
    assert not (tmp_path / "r").exists()


def test_unexpected_error_names_its_traceback(tmp_path: Path, monkeypatch, capsys) -> None:
    import somtd.cli.train as t

    def boom(*a, **k):
        raise RuntimeError("a bug")

    monkeypatch.setattr(t, "run_training", boom)
    assert _train(tmp_path, "r") == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a bug" in err[0] and "traceback in" in err[0]
    log = Path(err[0].rsplit("traceback in ", 1)[1].rstrip(")"))
    assert "RuntimeError: a bug" in log.read_text()


def test_checkpoint_lacking_keys_is_one_line(tmp_path: Path, capsys) -> None:
    assert _train(tmp_path, "r") == 0
    ck = tmp_path / "r" / "checkpoint.pt"
    payload = torch.load(ck, weights_only=True)
    del payload["loop"]["rows"]
    torch.save(payload, ck)
    assert train_main(["--resume", str(tmp_path / "r"), "--quiet"]) == 2
    assert "lacks loop.rows" in capsys.readouterr().err


def test_second_resume_refused_while_locked(tmp_path: Path, capsys) -> None:
    assert _train(tmp_path, "r") == 0
    run = tmp_path / "r"
    holder = subprocess.Popen(
        [sys.executable, "-c", f"from somtd.run.rundir import RunLock; lk = RunLock.acquire({str(run)!r}); print('ok', "
         "flush=True); import time; time.sleep(60)"],
        stdout=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "ok"
        assert train_main(["--resume", str(run), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert f"pid {holder.pid}" in err and len(err.strip().splitlines()) == 1
        # readers work on the checkpoint but write nothing into the locked directory
        assert eval_main([str(run)]) == 2
        assert "in use by a training run" in capsys.readouterr().err
        assert eval_main([str(run), "--out", str(tmp_path / "e.png")]) == 0
        assert not (run / "eval.png").exists()
    finally:
        holder.kill()
        holder.wait()
    assert train_main(["--resume", str(run), "--quiet"]) == 0  # the dead holder's lock is gone


def test_two_new_runs_one_name(tmp_path: Path) -> None:
    from somtd.run.rundir import RunDirError, RunLock

    lock = RunLock.claim(tmp_path / "r")
    with pytest.raises(RunDirError, match="already exists"):
        RunLock.claim(tmp_path / "r")
    lock.release()


@pytest.mark.slow
def test_tensorboard_repeats_no_step_after_resume(tmp_path: Path) -> None:
    from tensorboard.backend.event_processing.event_file_loader import EventFileLoader

    from somtd.cli.faultserver import ForkServer

    s = ForkServer()
    try:
        base = [*TINY, "--logdir", str(tmp_path), "--run-name", "r", "--set", "logging.checkpoint_every=2"]
        assert s.run(base, "checkpoint.pt:opened@3") == -9  # killed after episodes were logged past episode 2
        assert s.run(["--resume", str(tmp_path / "r"), "--quiet"]) == 0
    finally:
        s.close()
    seen: dict[tuple[str, int], int] = {}
    for f in sorted((tmp_path / "r" / "agent_000").glob("events.out.tfevents.*")):
        for ev in EventFileLoader(str(f)).Load():
            for v in ev.summary.value:
                key = (v.tag, ev.step)
                seen[key] = seen.get(key, 0) + 1
    assert seen and max(seen.values()) == 1, [k for k, n in seen.items() if n > 1]
    assert sum(1 for t, _ in seen if t == "charts/episodic_return") == 6


def test_module_env_not_imported_unasked(tmp_path: Path, capsys) -> None:
    run = tmp_path / "r"
    run.mkdir()
    (run / "config.yaml").write_text("env:\n  name: somtd_evil_module:Env\n")
    assert eval_main([str(run)]) == 2
    assert "--allow-import" in capsys.readouterr().err
    assert "somtd_evil_module" not in sys.modules
