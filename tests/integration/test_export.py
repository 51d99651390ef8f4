"""somtd-export: the npz round-trips, and the numpy-only policy of docs/looking.md agrees with somtd.load."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import somtd
from somtd.cli.export import main
from somtd.run.agents import load

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module", params=["soft", "winner"])
def run(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory, train_tiny: Callable[..., Path]
) -> Path:
    logdir = tmp_path_factory.mktemp(f"export_{request.param}")
    return train_tiny(logdir, "r", f"agent.som.readout={request.param}", "agents=2")


def docs_policy(npz: Path) -> dict:
    """Exec the numpy-only snippet of docs/looking.md (the block after <!-- numpy-policy -->) on ``npz``."""
    text = (REPO / "docs/looking.md").read_text()
    m = re.search(r"<!-- numpy-policy -->\s*```python\n(.*?)```", text, re.S)
    assert m, "docs/looking.md lost its numpy-policy snippet"
    code = m.group(1)
    assert '"policy.npz"' in code and "import torch" not in code and "somtd" not in code
    ns: dict = {}
    exec(compile(code.replace('"policy.npz"', repr(str(npz))), "docs/looking.md", "exec"), ns)
    return ns


def test_npz_round_trip_and_numpy_policy_agree(run: Path, tmp_path: Path) -> None:
    agents = load(run)
    for k in range(2):
        out = tmp_path / f"policy{k}.npz"
        assert main([str(run), "--out", str(out), "--agent", str(k)]) == 0
        p = np.load(out)  # allow_pickle=False: everything is a plain array
        vf = agents.value_fn
        np.testing.assert_array_equal(p["w"], vf.w[k].numpy())
        np.testing.assert_array_equal(p["v"], vf.v[k].numpy())
        assert tuple(p["grid_shape"]) == (4, 4)
        assert str(p["readout"]) == vf.readout
        assert float(p["tau"]) == pytest.approx(float(vf.tau[k]))
        assert float(p["gamma"]) == 1.0
        assert "row" in str(p["obs_meaning"]) and list(p["action_names"]) == ["up", "right", "down", "left"]
        assert int(p["agent"]) == k and int(p["seed"]) == k

        ns = docs_policy(out)
        rng = np.random.default_rng(k)
        obs = rng.uniform(-0.2, 1.2, size=(64, 2))  # [M, 2], also outside the grid
        np.testing.assert_allclose(ns["value"](obs), agents[k].value(obs), rtol=1e-5, atol=1e-5)
        assert ns["value"](obs[0]) == pytest.approx(agents[k].value(obs[0]), abs=1e-5)

        # greedy actions from the env's model agree (up to float32 near-ties) on every free cell
        env = agents.env
        for cell in env.free_cell_indices().tolist():
            if cell == env.goal_index:
                continue
            obs_c = env.cell_obs(np.array(cell)).numpy()
            pred = env.model(env.state_at(np.full((2, 1), cell)))
            nxt, valid = pred.next_obs[k, 0].numpy(), pred.valid[k, 0].numpy()
            term = pred.terminated[k, 0].numpy()
            mine = ns["act"](nxt, reward=-1.0, terminal=term, valid=valid)
            theirs = agents[k].act(obs_c)
            q = agents[k].q(nxt, -1.0, term)
            assert valid[mine] and valid[theirs]
            assert q[mine] == pytest.approx(q[theirs], abs=1e-4), (cell, mine, theirs, q)


def test_somtd_load_is_exported(run: Path) -> None:
    if not hasattr(somtd, "load"):
        pytest.skip("somtd/__init__.py does not export load yet")
    agents = somtd.load(run)
    assert len(agents) == 2 and agents[1].value([0.0, 0.0]) == load(run)[1].value([0.0, 0.0])


def _error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("somtd-export: error: "), err
    return err[0]


def test_export_errors(run: Path, tmp_path: Path, capsys) -> None:
    assert main([str(run), "--out", str(tmp_path / "p.npz"), "--agent", "2"]) == 2
    assert "--agent 2" in _error(capsys)
    assert main([str(run), "--out", str(tmp_path / "p.txt")]) == 2
    assert ".npz" in _error(capsys)
    assert main([str(tmp_path / "nope"), "--out", str(tmp_path / "p.npz")]) == 2
    _error(capsys)
    assert main([str(run)]) == 2  # --out is required
    _error(capsys)


def test_table_runs_do_not_export(tmp_path: Path, capsys, train_tiny: Callable[..., Path]) -> None:
    train_tiny(tmp_path, "t", "agent.value=table")
    assert main([str(tmp_path / "t"), "--out", str(tmp_path / "p.npz")]) == 2
    assert "only SOM value maps" in _error(capsys)
