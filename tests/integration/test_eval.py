"""somtd-eval: reproduces the training's greedy rollout, renders, refuses bad runs with one line, exit 2."""

from __future__ import annotations

import importlib.util
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch

from somtd.cli.eval import main
from somtd.run.rollout import greedy_episodes

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory, train_tiny: Callable[..., Path]) -> Path:
    return train_tiny(tmp_path_factory.mktemp("eval"), "som", "agents=2")


@pytest.fixture(scope="module")
def table_run(tmp_path_factory: pytest.TempPathFactory, train_tiny: Callable[..., Path]) -> Path:
    return train_tiny(tmp_path_factory.mktemp("eval_table"), "table", "agent.value=table")


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("somtd-eval: error: ")
    assert "Traceback" not in err
    return lines[0]


def test_eval_reproduces_greedy_length_of_summary(run: Path, tmp_path: Path, capsys) -> None:
    summary = json.loads((run / "summary.json").read_text())
    lengths = [a["greedy_length"] for a in summary["agents"]]
    assert all(n is not None for n in lengths), "the tiny run should have learned a path"
    out = tmp_path / "eval.png"
    assert main([str(run), "--episodes", "3", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    rows = [line.split() for line in text.splitlines() if line.split() and line.split()[0].isdigit()]
    assert len(rows) == 2  # one row per agent
    for k, row in enumerate(rows):
        assert int(row[0]) == k
        assert int(row[2]) == 3  # episodes
        assert float(row[3]) == -lengths[k]  # return
        assert float(row[6]) == lengths[k]  # length
        assert int(row[8]) == 3 and int(row[9]) == 0  # all terminated, none truncated
    assert "deterministic: the 3 greedy episodes of an agent are identical" in text
    # two agents: one picture each, small
    for k in range(2):
        png = tmp_path / f"eval_agent{k:03d}.png"
        assert png.is_file() and 0 < png.stat().st_size < 100_000


def test_greedy_episodes_records_paths(run: Path) -> None:
    from somtd.run.agents import load_population

    loaded = load_population(run, num_envs=2)
    recs = greedy_episodes(loaded.pop.learner, loaded.pop.env, loaded.pop.seeds).records()
    summary = json.loads((run / "summary.json").read_text())
    for k, agent_recs in enumerate(recs):
        for r in agent_recs:
            assert r.terminated and r.length == summary["agents"][k]["greedy_length"]
            assert len(r.obs) == r.length + 1
            assert r.obs[0] == [0.0, 0.0] and r.obs[-1] == [1.0, 1.0]  # start and goal of tiny5


def test_fresh_env_and_act_state(run: Path) -> None:
    from somtd.run.agents import load
    from somtd.run.rollout import fresh_env

    agents = load(run)
    env = fresh_env(agents.pop, num_envs=3)
    assert env is not agents.env and env.num_envs == 3
    recs = greedy_episodes(agents.pop.learner, env, agents.pop.seeds).records()
    assert len(recs) == 2 and len(recs[0]) == 3
    state, obs = env.reset()
    for k, a in enumerate(agents):
        assert (a.act_state(state) == a.act(obs[k, 0])).all()
    # the greedy path is what act() follows cell by cell
    a = agents[0]
    for here, there in zip(recs[0][0].obs[:-1], recs[0][0].obs[1:], strict=True):
        step = np.array(env.grid_map.walls.shape) - 1
        move = np.rint((np.array(there) - np.array(here)) * step).astype(int)
        assert tuple(move) == ((-1, 0), (0, 1), (1, 0), (0, -1))[a.act(here)]


def test_eval_gif_and_other_map(run: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "walk.gif"
    assert main([str(run), "--render", "gif", "--out", str(out), "--set", "env.gridworld.map=open17"]) == 0
    assert "open17" in capsys.readouterr().out
    from PIL import Image

    for k in range(2):
        with Image.open(tmp_path / f"walk_agent{k:03d}.gif") as im:
            assert im.n_frames > 1


def test_eval_render_none_writes_nothing(run: Path, tmp_path: Path) -> None:
    assert main([str(run), "--render", "none", "--out", str(tmp_path / "x.png")]) == 0
    assert not list(tmp_path.iterdir())


def test_corrupt_checkpoint_exits_2(run: Path, tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "config.yaml").write_text((run / "config.yaml").read_text())
    (bad / "checkpoint.pt").write_bytes(b"not a checkpoint at all")
    assert main([str(bad)]) == 2
    assert "cannot read checkpoint" in _one_error_line(capsys)


def test_truncated_checkpoint_exits_2(run: Path, tmp_path: Path, capsys) -> None:
    bad = tmp_path / "trunc"
    bad.mkdir()
    (bad / "config.yaml").write_text((run / "config.yaml").read_text())
    data = (run / "checkpoint.pt").read_bytes()
    (bad / "checkpoint.pt").write_bytes(data[: len(data) // 2])
    assert main([str(bad)]) == 2
    _one_error_line(capsys)


def test_mismatched_checkpoint_exits_2(run: Path, table_run: Path, tmp_path: Path, capsys) -> None:
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    (mixed / "config.yaml").write_text((run / "config.yaml").read_text())
    (mixed / "checkpoint.pt").write_bytes((table_run / "checkpoint.pt").read_bytes())
    assert main([str(mixed)]) == 2
    assert "different config" in _one_error_line(capsys)


def test_checkpoint_with_wrong_tensors_exits_2(run: Path, tmp_path: Path, capsys) -> None:
    bad = tmp_path / "shapes"
    bad.mkdir()
    (bad / "config.yaml").write_text((run / "config.yaml").read_text())
    payload = torch.load(run / "checkpoint.pt", weights_only=True)
    payload["value"]["w"] = torch.zeros(2, 9, 2)
    torch.save(payload, bad / "checkpoint.pt")
    assert main([str(bad)]) == 2
    assert "does not fit" in _one_error_line(capsys)


def test_structural_override_is_refused(run: Path, capsys) -> None:
    assert main([str(run), "--set", "agent.som.rows=5"]) == 2
    assert "agent.som.rows" in _one_error_line(capsys)
    assert main([str(run), "--set", "agents=3"]) == 2
    _one_error_line(capsys)


def test_table_on_another_map_is_refused(table_run: Path, capsys) -> None:
    assert main([str(table_run), "--render", "none", "--set", "env.gridworld.map=open17"]) == 2
    assert "does not fit" in _one_error_line(capsys)
    assert main([str(table_run), "--render", "none"]) == 0  # but its own map is fine


@pytest.mark.parametrize(
    "argv",
    [
        ["/nonexistent/run"],
        ["{run}", "--episodes", "0"],
        ["{run}", "--set", "env.nosuchkey=1"],
        ["{run}", "--set", "env.gridworld.map=nosuchmap"],
        ["{run}", "--render", "webm"],
    ],
)
def test_bad_inputs_exit_2(run: Path, argv: list[str], capsys) -> None:
    assert main([a.format(run=run) for a in argv]) == 2
    _one_error_line(capsys)


@pytest.mark.skipif(importlib.util.find_spec("imageio_ffmpeg") is not None, reason="imageio-ffmpeg installed")
def test_mp4_without_ffmpeg_is_a_clear_error(run: Path, tmp_path: Path, capsys) -> None:
    assert main([str(run), "--render", "mp4", "--out", str(tmp_path / "x.mp4")]) == 2
    assert "imageio-ffmpeg" in _one_error_line(capsys)


def test_agent_images_for_tensorboard(run: Path, tmp_path: Path) -> None:
    from torch.utils.tensorboard import SummaryWriter

    from somtd.run.agents import load_population
    from somtd.run.rollout import greedy_rollout
    from somtd.run.tblog import pictures

    pop = load_population(run).pop
    greedy = greedy_rollout(pop)
    imgs = [pictures(pop, k, greedy) for k in range(pop.num_agents)]
    assert len(imgs) == 2 and all(set(d) == {"value", "neurons"} for d in imgs)
    with SummaryWriter(str(tmp_path)) as w:
        for tag, img in imgs[0].items():
            assert img.dtype == np.uint8 and img.shape[2] == 3
            w.add_image(f"images/{tag}", img, 20, dataformats="HWC")


@pytest.mark.skipif(importlib.util.find_spec("imageio_ffmpeg") is None, reason="imageio-ffmpeg not installed")
def test_mp4_with_ffmpeg(run: Path, tmp_path: Path) -> None:
    import imageio_ffmpeg

    assert main([str(run), "--render", "mp4", "--out", str(tmp_path / "x.mp4")]) == 0
    frames = imageio_ffmpeg.read_frames(str(tmp_path / "x_agent000.mp4"))
    meta = next(frames)
    assert meta["size"][0] % 2 == 0 and sum(1 for _ in frames) == 15  # start + 14 moves on tiny5


def test_evaluations_on_other_settings_do_not_overwrite_each_other(run: Path, tmp_path: Path) -> None:
    """Issue 12: each evaluation writes under RUN_DIR/eval/<overrides>_seed<S>/ (on a copy of the shared run)."""
    import shutil

    mine = tmp_path / "run"
    shutil.copytree(run, mine)
    assert main([str(mine)]) == 0
    assert main([str(mine), "--set", "env.max_steps=30"]) == 0
    assert main([str(mine), "--seed", "7"]) == 0
    written = sorted(p.relative_to(mine / "eval").parts[0] for p in (mine / "eval").rglob("eval_agent000.png"))
    assert written == ["env.max_steps-30_seed1000000", "seed1000000", "seed7"]
    assert not (mine / "eval.png").exists() and not (mine / "eval_agent000.png").exists()


def test_act_takes_a_batch_of_observations(run: Path) -> None:
    """Issue 12: ``act`` takes [M, D] like ``value`` does, and returns actions [M]."""
    import somtd

    agent = somtd.load(run)[0]
    cells = np.array([[0.0, 0.0], [0.0, 0.25], [0.5, 0.5], [1.0, 0.75]], dtype=np.float32)  # [M, D] free cells
    batch = agent.act(cells)
    assert isinstance(batch, np.ndarray) and batch.shape == (4,)
    assert batch.tolist() == [agent.act(c) for c in cells]
    assert agent.value(cells).shape == (4,)


def test_a_lookahead_run_refuses_one_level_scores(tmp_path: Path, train_tiny: Callable[..., Path]) -> None:
    """A run that acts on the model's tree (agent.lookahead_depth > 1): ``q``/``act(next_obs=)`` score one level,
    which is not its policy, so they refuse with one line; ``act(obs)`` is the tree's greedy choice."""
    import somtd
    from somtd.learners.lookahead import tree_scores

    run = train_tiny(tmp_path, "deep", "agent.lookahead_depth=3")
    agents = somtd.load(run)
    a = agents[0]
    nxt = np.array([[0.0, 0.25], [0.25, 0.0], [0.0, 0.0], [0.0, 0.0]], dtype=np.float32)  # [K, D]
    for call in (lambda: a.q(nxt), lambda: a.act(next_obs=nxt)):
        with pytest.raises(ValueError, match=r"agent\.lookahead_depth 3, .*act\(obs\)") as err:
            call()
        assert "\n" not in str(err.value)
    cells = np.array([[0.0, 0.0], [0.0, 0.25], [0.5, 0.5], [1.0, 0.75]], dtype=np.float32)  # [M, D]
    q, valid = tree_scores(agents.pop.learner, agents.env, agents.state_from_obs(cells), 3)  # [A, M, K] x2
    best = torch.where(valid, q, -torch.inf)[0].argmax(-1)  # [M]: the first maximum
    assert a.act(cells).tolist() == best.tolist()
    one = somtd.load(run, ["agent.lookahead_depth=1"])[0]  # the same map acting one level deep scores again
    assert one.q(nxt).shape == (4,) and one.act(next_obs=nxt) == int(np.argmax(one.q(nxt)))


def test_cartpole_lookahead_run_acts_on_a_batch(tmp_path: Path, train_tiny: Callable[..., Path]) -> None:
    """configs/cartpole.yaml (depth 4, each edge held 4 steps): ``act`` on a batch [M, D] equals one observation
    at a time (the classic envs rebuild a batch of states), and the one-level scorers refuse."""
    import somtd

    quick = ("steps=96", "env.max_steps=40", "pretrain.sample=200", "pretrain.epochs=2", "logging.eval_episodes=1")
    run = train_tiny(tmp_path, "cp", *quick, "logging.tensorboard=false", config="cartpole")
    a = somtd.load(run)[0]
    obs = np.random.default_rng(0).uniform(-1, 1, (6, 4)).astype(np.float32)  # [M, D] scaled observations
    batch = a.act(obs)  # [M]
    assert batch.shape == (6,) and batch.tolist() == [a.act(o) for o in obs]
    with pytest.raises(
        ValueError, match=r"act\(next_obs=\.\.\.\) .*agent\.lookahead_depth 4, agent\.lookahead_repeat 4"
    ):
        a.act(next_obs=obs[:2])


def test_loading_a_swept_run_does_not_sweep_again(
    tmp_path: Path, train_tiny: Callable[..., Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    """configs/mountaincar.yaml (value sweeps at the prototypes): ``somtd.load`` restores the swept output weights
    from the checkpoint and runs no sweeps of its own (they would cost the successors' features for nothing)."""
    import somtd
    import somtd.population

    quick = ("steps=16", "pretrain.sample=200", "pretrain.epochs=2", "logging.eval_episodes=1")
    run = train_tiny(
        tmp_path, "mc", *quick, "agent.planning.sweeps=20", "logging.tensorboard=false", config="mountaincar"
    )
    saved = torch.load(run / "checkpoint.pt", weights_only=False)["value"]["v"]  # [A, N]
    assert saved.abs().max() > 1.0  # swept (value_init 0)

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("somtd.load ran the value sweeps")

    monkeypatch.setattr(somtd.population, "sweep_values", refuse)
    agents = somtd.load(run)
    assert agents.config.agent.planning.sweeps == 20  # the run's config, as trained
    assert torch.equal(agents.value_fn.v, saved)
