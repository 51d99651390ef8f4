"""somtd-eval on a (tiny) Khepera run: reproduces the training's greedy rollout, renders trajectory and GIF."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("somtd.envs.khepera")
pytest.importorskip("pymunk")

from somtd.cli.eval import main
from somtd.run.agents import load  # noqa: E402
from somtd.run.evaluate import evaluate  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory, train_tiny: Callable[..., Path]) -> Path:
    logdir = tmp_path_factory.mktemp("kh")
    # the winner readout: test_export_khepera checks the exported V by its nearest-prototype lookup
    # (configs/khepera.yaml ships the soft readout since issue 16's V robot)
    return train_tiny(logdir, "kh", "agent.som.readout=winner", config="khepera")


def test_eval_with_training_seed_reproduces_summary(run: Path) -> None:
    summary = json.loads((run / "summary.json").read_text())["agents"][0]
    res = evaluate(run, episodes=1, seed=0)  # seed 0 = the training seed: same start pose as greedy_rollout
    rec = res.records[0][0]
    assert rec.ret == pytest.approx(summary["greedy_return"])
    assert rec.collisions == summary["greedy_collisions"]
    assert rec.length == 20 and not rec.terminated
    assert np.asarray(rec.poses).shape == (21, 3) and len(rec.collided) == 21


def test_eval_fresh_seeds_png_and_gif(run: Path, tmp_path: Path, capsys) -> None:
    assert main([str(run), "--episodes", "2", "--out", str(tmp_path / "t.png")]) == 0
    assert "khepera office" in capsys.readouterr().out
    assert 0 < (tmp_path / "t.png").stat().st_size < 100_000
    assert (
        main([str(run), "--render", "gif", "--out", str(tmp_path / "t.gif"), "--set", "env.khepera.arena=empty"]) == 0
    )
    from PIL import Image

    with Image.open(tmp_path / "t.gif") as im:
        assert im.n_frames == 21


def test_load_act_needs_a_prediction(run: Path) -> None:
    a = load(run)[0]
    assert isinstance(a.value(np.zeros(8)), float)
    with pytest.raises(ValueError, match="next_obs"):
        a.act(np.zeros(8))
    # an obstacle right in front after "forward", free after the turns: with a trained map either is fine,
    # but the choice must be the argmax of the look-ahead
    nxt = np.zeros((3, 8))
    nxt[2, 2:4] = 1.0
    q = a.q(nxt)
    assert q[a.act(next_obs=nxt)] == q.max()


def test_agent_images(run: Path) -> None:
    from somtd.run.agents import load_population
    from somtd.run.rollout import greedy_rollout
    from somtd.run.tblog import pictures

    pop = load_population(run).pop
    imgs = pictures(pop, 0, greedy_rollout(pop))
    assert set(imgs) == {"prototypes", "trajectory"}
    assert all(img.dtype == np.uint8 and img.ndim == 3 for img in imgs.values())


def test_export_khepera(run: Path, tmp_path: Path) -> None:
    from somtd.cli.export import main as export_main

    assert export_main([str(run), "--out", str(tmp_path / "k.npz")]) == 0
    p = np.load(tmp_path / "k.npz")
    assert p["w"].shape == (16, 8) and str(p["readout"]) == "winner"
    assert "IR" in str(p["obs_meaning"]) and list(p["action_names"]) == ["turn left", "turn right", "forward"]
    assert bool(p["model_reward"])  # configs/khepera.yaml (the driving robot): the look-ahead adds r(s, a)
    a = load(run)[0]
    obs = np.random.default_rng(0).random((10, 8))
    d2 = ((obs[:, None] - p["w"][None]) ** 2).sum(-1)
    np.testing.assert_allclose(p["v"][d2.argmin(-1)], a.value(obs), atol=1e-6)
