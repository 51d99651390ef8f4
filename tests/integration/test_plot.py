"""somtd-plot: overlays runs with one labelled line per run, smoothing matches a loop, errors exit 2."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from somtd.cli.plot import main
from somtd.run.plot import aggregate, plot_runs, read_curves, smooth


def _fake_run(root: Path, name: str, returns: list[list[float]], shortest: int | None = 14) -> Path:
    """A run directory with only episodes.csv (agents x episodes) and a summary.json."""
    run = root / name
    run.mkdir()
    lines = ["agent,env,episode,return,length,collisions,distance"]
    for a, rets in enumerate(returns):
        for ep, r in enumerate(rets, start=1):
            lines.append(f"{a},0,{ep},{r},{int(-r)},{ep % 3},0.0")
    (run / "episodes.csv").write_text("\n".join(lines) + "\n")
    if shortest is not None:
        (run / "summary.json").write_text(f'{{"shortest_path": {shortest}, "agents": []}}')
    return run


@pytest.fixture
def runs(tmp_path: Path) -> list[Path]:
    rng = np.random.default_rng(0)
    a = _fake_run(tmp_path, "som", (-14 - rng.integers(0, 30, size=(4, 25))).tolist())
    b = _fake_run(tmp_path, "table", (-14 - rng.integers(0, 60, size=(3, 25))).tolist())
    c = _fake_run(tmp_path, "solo", [[-40.0, -30.0, -20.0, -14.0]], shortest=None)
    return [a, b, c]


def test_plot_writes_png_with_one_line_per_run(runs: list[Path], tmp_path: Path, capsys) -> None:
    out = tmp_path / "fig3.png"
    assert main([*map(str, runs), "--out", str(out), "--label", "SOM 10x10", "table", "one", "--smooth", "3"]) == 0
    assert out.is_file() and 0 < out.stat().st_size < 100_000
    assert "wrote" in capsys.readouterr().out

    fig = plot_runs(runs, "return", ["SOM 10x10", "table", "one"], smooth_window=3)
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["SOM 10x10 (4 agents)", "table (3 agents)", "one"]
    data_lines = [ln for ln in ax.get_lines() if ln.get_label() in labels]
    assert len(data_lines) == 3
    assert len(ax.collections) == 2  # IQR bands for the two multi-agent runs, none for the solo run
    assert any(ln.get_linestyle() == "--" for ln in ax.get_lines())  # the optimum -14
    assert ax.get_xlabel() == "Episode"


def test_default_labels_are_run_names(runs: list[Path]) -> None:
    fig = plot_runs(runs[:2], "collisions", band="minmax")
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels == ["som (4 agents)", "table (3 agents)"]
    assert "Collisions" in fig.axes[0].get_ylabel()
    assert not any(ln.get_linestyle() == "--" for ln in fig.axes[0].get_lines())  # optimum only for return


def test_mean_and_bands(runs: list[Path]) -> None:
    curves = read_curves(runs[0], "return")  # [A, T]
    assert curves.shape == (4, 25)
    mean, lo, hi = aggregate(curves, "iqr")
    np.testing.assert_allclose(mean, curves.mean(0))
    np.testing.assert_allclose(lo, np.percentile(curves, 25, axis=0))
    _, lo, hi = aggregate(curves, "minmax")
    np.testing.assert_allclose(hi, curves.max(0))
    assert aggregate(curves[:1], "iqr")[1] is None


def test_smooth_matches_a_loop() -> None:
    x = np.array([[1.0, 2.0, 6.0, 3.0, np.nan], [0.0, 0.0, 3.0, 3.0, 3.0]])
    w = 2
    got = smooth(x, w)
    for a in range(2):
        for t in range(5):
            if np.isnan(x[a, t]):
                assert np.isnan(got[a, t])
                continue
            win = [v for v in x[a, max(0, t - w + 1) : t + 1] if not np.isnan(v)]
            assert got[a, t] == pytest.approx(sum(win) / len(win))
    np.testing.assert_array_equal(smooth(x, 1), x)


def test_real_run(tmp_path: Path) -> None:
    from somtd.cli.train import main as train_main

    config = Path(__file__).resolve().parents[2] / "configs/gridworld_table.yaml"
    argv = ["--config", str(config), "--set", "env.gridworld.map=tiny5", "--set", "episodes=5",
            "--set", "agents=2", "--set", "logging.tensorboard=false", "--quiet",
            "--logdir", str(tmp_path), "--run-name", "t"]  # fmt: skip
    assert train_main(argv) == 0
    assert read_curves(tmp_path / "t", "length").shape == (2, 5)
    assert main([str(tmp_path / "t"), "--metric", "length", "--out", str(tmp_path / "l.png")]) == 0


def _error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("somtd-plot: error: "), err
    return err[0]


def test_errors_exit_2(runs: list[Path], tmp_path: Path, capsys) -> None:
    out = str(tmp_path / "x.png")
    assert main([str(runs[0]), str(runs[1]), "--label", "only-one", "--out", out]) == 2
    assert "2 runs" in _error(capsys)
    assert main([str(tmp_path / "missing"), "--out", out]) == 2
    assert "episodes.csv" in _error(capsys)
    assert main([str(runs[0]), "--metric", "reward", "--out", out]) == 2
    _error(capsys)
    assert main([str(runs[0]), "--smooth", "0", "--out", out]) == 2
    _error(capsys)
    assert main([str(runs[0]), "--out", str(tmp_path / "x.pdf")]) == 2
    _error(capsys)
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "episodes.csv").write_text("agent,env,episode,return\n0,0,one,-3\n")
    assert main([str(bad), "--out", out]) == 2
    assert "malformed" in _error(capsys)
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "episodes.csv").write_text("agent,env,episode,return,length,collisions,distance\n")
    assert main([str(empty), "--out", out]) == 2
    assert "no episodes" in _error(capsys)


def test_distance_metric_and_integer_ticks_on_counts(runs: list[Path], tmp_path: Path) -> None:
    assert main([str(runs[0]), "--metric", "distance", "--out", str(tmp_path / "d.png")]) == 0
    fig = plot_runs([runs[0], runs[1]], metric="length")
    ticks = fig.axes[0].get_yticks()
    assert np.all(ticks == np.round(ticks)), ticks  # steps are counts: no 17.5 tick
    assert "Distance" in plot_runs([runs[0]], metric="distance").axes[0].get_ylabel()


def test_runs_of_different_envs_are_refused(runs: list[Path], tmp_path: Path, capsys) -> None:
    (runs[0] / "config.yaml").write_text("env:\n  name: gridworld\n")
    (runs[1] / "config.yaml").write_text("env:\n  name: khepera\n")
    assert main([str(runs[0]), str(runs[1]), "--out", str(tmp_path / "x.png")]) == 2
    line = _error(capsys)
    assert "gridworld" in line and "khepera" in line
