"""Value sweeps at the prototypes (``agent.planning.sweeps``, ``somtd.learners.sweeps``) and ``states_from_obs``.

The batched sweeps against a plain Python loop of the same held backups (soft and winner readouts, MountainCar
and CartPole, terminal successors included), the contraction and its fixed point, the one-line config errors,
population == solo, and one slow learning test of the shipped MountainCar config.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from somtd.config import ConfigError, load_config
from somtd.envs.base import EnvProtocolError
from somtd.envs.classic import Acrobot, CartPole, MountainCar
from somtd.learners.sweeps import sweep_values
from somtd.learners.td0 import TD0Model
from somtd.population import build_population, solo_configs
from somtd.values.som_value import SomValueMap

ROOT = Path(__file__).resolve().parents[2]
QUIET = ["logging.tensorboard=false", "logging.eval_every=0", "logging.image_every=0", "logging.checkpoint_every=0"]
SMALL = [*QUIET, "pretrain.sample=400", "pretrain.epochs=4", "agent.som.rows=8", "agent.som.cols=8"]


def _map(env, w: torch.Tensor, readout: str, gamma: float, repeat: int, width: float = 0.6):
    """A ``TD0Model`` over a ``SomValueMap`` with prototypes ``w`` [A, N, D] on a 1 x N grid."""
    a, n, _ = w.shape  # A, N
    ones = torch.ones(a)  # [A]
    value = SomValueMap(
        w, 1, n, value_init=torch.zeros(a), sigma=ones, eta=ones, eta2=ones, refine=False, readout=readout,
        soft_width=torch.full((a,), width),
    )  # fmt: skip
    gam = torch.full((a,), gamma)  # [A]
    return TD0Model(value, gamma=gam, epsilon=torch.zeros(a), seeds=torch.arange(a), lookahead_repeat=repeat)


def _oracle_edges(env, w: torch.Tensor, gamma: float, repeat: int):
    """Per agent, neuron and action: (hold reward, terminal, observation after the hold), by plain loops."""
    out = []
    for a in range(w.shape[0]):
        rows = []
        for n in range(w.shape[1]):
            acts = []
            for k in range(env.num_actions):
                s = env.states_from_obs(w[a : a + 1, n : n + 1]).s[0, 0]  # [n_state] float64
                ret, disc, done = 0.0, 1.0, False
                for _ in range(repeat):
                    s = env.successor(s, torch.tensor(k))  # [n_state]
                    term = bool(env._terminal(tuple(s.unbind(-1))))
                    ret += disc * float(env._reward(torch.tensor(term)))
                    disc *= gamma
                    if term:
                        done = True
                        break
                acts.append((ret, done, env._observe_s(s).to(torch.float64)))  # obs [D]
            rows.append(acts)
        out.append(rows)
    return out


def _oracle_value(w: torch.Tensor, v: list[float], tau: float, readout: str, x: torch.Tensor) -> float:
    """The readout at ``x`` [D] by its definition (float64): the winner's weight or the normalised Gaussian."""
    d2 = ((w.to(torch.float64) - x) ** 2).sum(-1)  # [N]
    if readout == "winner":
        return v[int(d2.argmin())]
    g = torch.exp(-(d2 - d2.min()) / (2 * tau * tau))  # [N]
    return float((g / g.sum() * torch.tensor(v, dtype=torch.float64)).sum())


def _oracle_sweeps(env, learner, w, gamma, repeat, readout, sweeps) -> tuple[list[list[float]], bool]:
    """``sweeps`` Jacobi sweeps of v_n <- max_k R + gamma^h V(after), by loops; and whether a hold terminated."""
    edges = _oracle_edges(env, w, gamma, repeat)
    taus = learner.value.tau.tolist()  # [A]
    out, any_term = [], False
    for a, rows in enumerate(edges):
        v = [0.0] * w.shape[1]
        for _ in range(sweeps):
            new = []
            for acts in rows:
                q = []
                for ret, done, x in acts:
                    any_term |= done
                    cont = 0.0 if done else _oracle_value(w[a], v, taus[a], readout, x)
                    q.append(ret + gamma**repeat * cont)
                new.append(max(q))
            v = new
        out.append(v)
    return out, any_term


def _prototypes(kind: str) -> tuple[object, torch.Tensor]:
    """An env of 2 agents and prototypes [2, 6, D] whose holds reach terminal states."""
    if kind == "mountaincar":
        env = MountainCar(2, 1, None, torch.tensor([0, 1]))
        phys = [[-0.5, 0.0], [0.47, 0.02], [0.49, 0.001], [-1.2, -0.01], [0.3, 0.06], [0.48, 0.03]]
    else:
        env = CartPole(2, 1, None, torch.tensor([0, 1]))
        phys = [[0.0, 0.0, 0.0, 0.0], [2.35, 1.5, 0.05, 0.3], [0.1, -0.2, -0.19, -1.2]]
        phys += [[-2.3, -2.0, 0.0, 0.5], [0.0, 0.3, 0.2, 0.9], [1.0, 0.0, 0.01, -0.1]]
    s = torch.tensor(phys, dtype=torch.float64)  # [N, n]
    w0 = env._observe_s(s)  # [N, D]
    w1 = (w0 + 0.01 * torch.arange(w0.shape[1])).clamp(0, 1)  # [N, D]: agent 1's map differs a little
    return env, torch.stack((w0, w1))  # [A, N, D]


@pytest.mark.parametrize("kind", ["mountaincar", "cartpole"])
@pytest.mark.parametrize("readout", ["soft", "winner"])
@pytest.mark.parametrize(("gamma", "repeat"), [(1.0, 1), (0.9, 3)])
def test_the_batched_sweeps_are_the_plain_loop(kind, readout, gamma, repeat):
    env, w = _prototypes(kind)
    learner = _map(env, w, readout, gamma, repeat)
    rep = sweep_values(learner, env, 4, 1e-12)
    assert rep.sweeps.tolist() == [4, 4]
    want, any_term = _oracle_sweeps(env, learner, w, gamma, repeat, readout, 4)
    assert any_term  # a terminal successor is cut in the oracle ...
    torch.testing.assert_close(
        learner.value.v.to(torch.float64), torch.tensor(want, dtype=torch.float64), atol=1e-4, rtol=1e-5
    )
    assert learner.value.v.abs().max() > 0.5  # ... and the values moved


def test_the_sweep_is_a_contraction_and_stops_at_its_fixed_point():
    env, w = _prototypes("mountaincar")
    gamma, repeat = 0.9, 2
    learner = _map(env, w, "soft", gamma, repeat)
    value = learner.value
    g = torch.Generator().manual_seed(3)
    v1 = torch.randn(value.v.shape, generator=g) * 10  # [A, N]
    v2 = torch.randn(value.v.shape, generator=g) * 10  # [A, N]
    outs = []
    for v in (v1, v2):
        value.v.copy_(v)
        sweep_values(learner, env, 1, 1e-12)
        outs.append(value.v.clone())  # [A, N]
    lip = ((outs[0] - outs[1]).abs().amax(-1) / (v1 - v2).abs().amax(-1)).tolist()  # [A]
    assert max(lip) <= gamma**repeat + 1e-5  # ||T v1 - T v2|| <= gamma^h ||v1 - v2||
    fixed = []
    for v in (v1, v2):  # from either start to the same fixed point, within the tolerance's bound
        value.v.copy_(v)
        rep = sweep_values(learner, env, 10_000, 1e-5)
        assert bool((rep.residual < 1e-5).all()) and int(rep.sweeps.max()) < 10_000
        fixed.append(value.v.clone())
    bound = 2 * 1e-5 * gamma**repeat / (1 - gamma**repeat) + 1e-5
    assert (fixed[0] - fixed[1]).abs().max() <= bound
    value.v.copy_(fixed[0])
    assert int(sweep_values(learner, env, 10, 1e-5).sweeps.max()) == 1  # already there: one sweep, no change


def test_each_agent_stops_on_its_own():
    env, w = _prototypes("mountaincar")
    learner = _map(env, w, "soft", 0.9, 2)
    learner.value.v[1] = -30.0  # agent 1 starts far from its fixed point
    rep = sweep_values(learner, env, 10_000, 1e-4)
    assert rep.sweeps[0] != rep.sweeps[1]
    solo = _map(env, w[1:], "soft", 0.9, 2)
    solo.value.v[0] = -30.0
    rep1 = sweep_values(solo, MountainCar(1, 1, None, torch.tensor([1])), 10_000, 1e-4)
    assert rep1.sweeps.item() == rep.sweeps[1].item()
    assert torch.equal(solo.value.v[0], learner.value.v[1])


@pytest.mark.parametrize("cls", [MountainCar, CartPole, Acrobot])
def test_states_from_obs_is_state_from_obs_row_by_row(cls):
    env = cls(2, 1, None, torch.tensor([0, 1]))
    obs = torch.rand(2, 5, env.obs_dim, generator=torch.Generator().manual_seed(1))  # [A, M, D]
    if cls is Acrobot:  # (cos, sin) pairs on the circle
        obs = env.representative_states(5)  # [A, M, D]
    batched = env.states_from_obs(obs)
    assert batched.s.shape == (2, 5, env.state_dim) and env.supports("states_from_obs")
    for a in range(2):
        for m in range(5):
            one = env.state_from_obs(obs[a, m])  # [A, 1]: every agent alike
            assert torch.equal(batched.s[a, m], one.s[0, 0])
    torch.testing.assert_close(env.observe(batched), obs, atol=1e-6, rtol=0)


def test_sweeps_in_a_population_equal_solo_runs():
    sets = [*SMALL, "agent.planning.sweeps=500", "agent.lookahead_repeat=3", "steps=8", "seed=5"]
    pop = build_population(solo_configs(load_config("mountaincar.yaml", [*sets, "agents=3"])))
    assert pop.value.v.abs().amax(-1).min() > 1.0  # swept (value_init is 0)
    for k in range(3):
        solo = build_population(solo_configs(load_config("mountaincar.yaml", [*sets, f"seed={5 + k}"])))
        assert torch.equal(solo.value.w[0], pop.value.w[k])
        assert torch.equal(solo.value.v[0], pop.value.v[k])


def test_sweeps_off_leaves_the_map_and_the_written_config_as_they_were():
    from somtd.config import config_to_dict

    sets = [*SMALL, "steps=8", "agents=2", "agent.value_init=-3"]
    cfg = load_config("mountaincar.yaml", [*sets, "agent.planning.sweeps=0"])  # the shipped config sweeps
    off = build_population(solo_configs(cfg))
    assert bool((off.value.v == -3).all())  # value_init, untouched
    assert "planning" not in config_to_dict(cfg)["agent"]  # no agent.planning section without steps or sweeps
    on = build_population(solo_configs(load_config("mountaincar.yaml", [*sets, "agent.planning.sweeps=3"])))
    assert torch.equal(on.value.w, off.value.w) and not torch.equal(on.value.v, off.value.v)


@pytest.mark.parametrize(
    ("sets", "key"),
    [
        (["agent.planning.sweeps=-1"], "agent.planning.sweeps: must be in"),
        (["agent.planning.sweeps=10", "agent.planning.sweep_tol=0"], "agent.planning.sweep_tol: must be > 0"),
        (["agent.planning.sweeps=10", "agent.learner=qlearning"], "agent.planning.sweeps: sweeps need agent.learner"),
        (["agent.planning.sweeps=10", "agent.value=table"], "agent.planning.sweeps: sweeps need agent.value: som"),
        (["agent.planning.sweeps=10", "agent.model_reward=false"], "agent.planning.sweeps: sweeps need agent.model"),
    ],
)
def test_bad_sweep_settings_are_one_line_config_errors(sets, key):
    with pytest.raises(ConfigError) as exc:
        load_config("mountaincar.yaml", [*SMALL, *sets])
    assert str(exc.value).startswith(key) and "\n" not in str(exc.value)


def test_an_env_without_states_from_obs_is_refused_naming_the_key():
    cfg = load_config("gridworld.yaml", [*QUIET, "agent.planning.sweeps=10", "episodes=1"])
    with pytest.raises(EnvProtocolError, match=r"^agent\.planning\.sweeps: needs an env with states_from_obs"):
        build_population(solo_configs(cfg))


def test_somtd_train_exits_2_with_one_line_on_a_bad_sweep_key(tmp_path):
    cmd = [sys.executable, "-m", "somtd.cli.train", "--config", "mountaincar.yaml", "--logdir", str(tmp_path)]
    cmd += ["--set", "agent.planning.sweeps=-3"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "agent.planning.sweeps" in lines[0] and not any(tmp_path.iterdir())


def test_the_swept_keys_round_trip_through_config_yaml():
    from somtd.config import config_from_dict, config_to_dict

    cfg = load_config("mountaincar.yaml", ["agent.planning.sweeps=7", "agent.planning.sweep_tol=0.01"])
    d = config_to_dict(cfg)
    assert d["agent"]["planning"]["sweeps"] == 7 and math.isclose(d["agent"]["planning"]["sweep_tol"], 0.01)
    assert config_from_dict(d) == cfg


def _eval_means(pop) -> list[float]:
    """Mean evaluation return per agent (the evaluation protocol, ``logging.eval_episodes`` greedy episodes)."""
    from somtd.run.rollout import evaluation_episodes

    return [float(x) for x in evaluation_episodes(pop).ret.mean(axis=-1)]


@pytest.mark.slow
def test_the_shipped_mountaincar_sweeps_climb_before_any_learning():
    """configs/mountaincar.yaml at 8 env steps (one loop step: the swept map, nothing learned yet), seeds 0-2.

    Measured (2026-12-15, this setting, 10 greedy episodes; docs/control.md, "Value sweeps at the prototypes"):
    -109.8, -96.5, -110.8 (mean -105.7); the same maps without sweeps (agent.planning.sweeps=0): -200.0 x 3,
    which this test rejects. The held-out seeds after the full 40,000 steps: median -100.4, 20/20 >= -110.
    """
    sets = ["logging.tensorboard=false", "logging.checkpoint_every=0", "seed=0", "steps=8", "agents=3"]
    sets += ["logging.eval_episodes=10"]
    pop = build_population(solo_configs(load_config("mountaincar.yaml", sets)))
    means = _eval_means(pop)
    assert sum(means) / 3 > -109 and min(means) > -114 and max(means) > -100, means
    off = build_population(solo_configs(load_config("mountaincar.yaml", [*sets, "agent.planning.sweeps=0"])))
    assert max(_eval_means(off)) < -150  # the unswept map (value_init 0 everywhere) never finds the goal


def test_long_sweeps_report_progress_and_the_same_weights(monkeypatch):
    """A sweep that runs on calls ``progress`` (sweeps done, the largest change still moving); results unchanged."""
    import somtd.learners.sweeps as sweeps_mod

    env, w = _prototypes("mountaincar")
    quiet, loud = _map(env, w, "soft", 0.9, 2), _map(env, w, "soft", 0.9, 2)
    rep = sweep_values(quiet, env, 50, 1e-4)
    monkeypatch.setattr(sweeps_mod, "PROGRESS_SECONDS", 0.0)
    seen: list[tuple[int, float]] = []
    rep2 = sweep_values(loud, env, 50, 1e-4, progress=lambda done, change: seen.append((done, change)))
    assert torch.equal(quiet.value.v, loud.value.v) and torch.equal(rep.sweeps, rep2.sweeps)
    last = int(rep.sweeps.max())  # the sweep that stopped the last agent reports nothing
    assert [d for d, _ in seen] == list(range(1, last))
    assert all(c >= 1e-4 for _, c in seen)  # a change still above the tolerance
    assert seen[-1][1] < seen[0][1]  # the contraction shrinks it


def test_a_long_sweep_in_a_run_prints_a_progress_line(monkeypatch, capsys):
    import somtd.learners.sweeps as sweeps_mod

    monkeypatch.setattr(sweeps_mod, "PROGRESS_SECONDS", 0.0)
    sets = [*SMALL, "agent.planning.sweeps=5", "agent.planning.sweep_tol=1e-9", "steps=8"]
    build_population(solo_configs(load_config("mountaincar.yaml", sets)))
    lines = capsys.readouterr().err.splitlines()
    assert lines[0].startswith("value sweeps: 1 of at most 5, max |dv| ") and lines[0].endswith("(tol 1e-09)")
    assert [int(s.split()[2]) for s in lines] == [1, 2, 3, 4, 5]  # every sweep (none met the tolerance)
