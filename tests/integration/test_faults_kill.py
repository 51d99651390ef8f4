"""Kill injection (issue 11): somtd-train SIGKILLed at random steps and at every stage of a checkpoint write,
resumed each time, ends with the episodes.csv and summary.json of an uninterrupted run (gridworld and Khepera).

Children are forked from one server process (``somtd.cli.faultserver.ForkServer``: torch imported once), so a kill
and its resume cost the run's own time, not an interpreter start.
"""

from __future__ import annotations

import random
from pathlib import Path

import pytest
import torch

from somtd.cli.faultserver import ForkServer
from somtd.run.faults import write_points

REPO = Path(__file__).resolve().parents[2]
sys_path = str(REPO / "tests")

GRID = (
    "env.gridworld.map=tiny5",
    "episodes=12",
    "agent.som.rows=4",
    "agent.som.cols=4",
    "pretrain.epochs=5",
    "agent.epsilon=0.2",
    "logging.checkpoint_every=2",
    "logging.tensorboard=false",
)
KHEPERA = (
    "episodes=4",
    "env.max_steps=15",
    "agent.som.rows=4",
    "agent.som.cols=4",
    "pretrain.sample=200",
    "pretrain.epochs=5",
    "agent.epsilon=0.3",
    "logging.checkpoint_every=1",
    "logging.tensorboard=false",
)


def argv(config: str, overrides: tuple[str, ...], logdir: Path, name: str) -> list[str]:
    """somtd-train arguments of a tiny run."""
    out = ["--config", str(REPO / "configs" / f"{config}.yaml"), "--quiet", "--logdir", str(logdir), "--run-name", name]
    for o in overrides:
        out += ["--set", o]
    return out


def faults(rng: random.Random, steps: int) -> list[str]:
    """Random steps plus every stage of the checkpoint and episodes.csv writes (periodic ones: @2 and later)."""
    stages = [f"{p}@{rng.randint(1, 2)}" for p in write_points("checkpoint.pt") + write_points("episodes.csv")]
    stages.insert(0, "checkpoint.pt:opened@1")  # the episode-0 checkpoint: killed before training began
    stages += [f"step@{rng.randint(1, steps // 4)}" for _ in range(3)]
    stages += [f"{p}@1" for p in write_points("summary.json")[:2]]
    rng.shuffle(stages)
    return stages


@pytest.fixture(scope="module")
def server():
    """One fork server for the module."""
    s = ForkServer()
    yield s
    s.close()


@pytest.mark.parametrize(("config", "overrides", "steps"), [("gridworld", GRID, 150), ("khepera", KHEPERA, 60)])
def test_resume_after_kills_is_bit_for_bit(server, tmp_path: Path, config: str, overrides, steps: int) -> None:
    ref = tmp_path / "ref"
    assert server.run(argv(config, overrides, tmp_path, "ref")) == 0
    rng = random.Random(11)
    run = tmp_path / "killed"
    killed = 0
    started = False
    for fault in faults(rng, steps):
        cmd = ["--resume", str(run), "--quiet"] if started else argv(config, overrides, tmp_path, "killed")
        rc = server.run(cmd, fault)
        started = started or (run / "config.yaml").is_file()
        assert rc in (-9, 0), (fault, rc)
        killed += rc == -9
        if rc == 0:
            break
    assert killed >= 10, killed  # most faults hit (a point past the end of a run is not reached)
    cmd = ["--resume", str(run), "--quiet"] if started else argv(config, overrides, tmp_path, "killed")
    assert server.run(cmd) == 0
    assert (run / "episodes.csv").read_text() == (ref / "episodes.csv").read_text()
    assert (run / "summary.json").read_text() == (ref / "summary.json").read_text()


def test_checkpoint_is_one_instant(server, tmp_path: Path) -> None:
    """The periodic checkpoint's observations are those of its env state (the old one mixed two steps)."""
    from somtd.envs.gridworld import GridWorld  # noqa: F401 - the env the run used

    rc = server.run(argv("gridworld", GRID, tmp_path, "r"), "episodes.csv:opened@3")  # after the 2nd checkpoint
    assert rc == -9
    payload = torch.load(tmp_path / "r" / "checkpoint.pt", weights_only=True)
    lp = payload["loop"]
    assert int(lp["episodes_done"].min()) >= 2
    from somtd.run.agents import load_population

    pop = load_population(tmp_path / "r").pop
    state = pop.env.set_state(lp["env_state"], pop.env.reset()[0])
    assert torch.equal(pop.env.observe(state), lp["obs"])
    # episodes.csv matches the checkpoint's rows once resumed, even though the kill came between the two writes
    assert server.run(["--resume", str(tmp_path / "r"), "--quiet"], "step@1") == -9
    lines = (tmp_path / "r" / "episodes.csv").read_text().splitlines()[1:]
    assert len(lines) == len(lp["rows"])
