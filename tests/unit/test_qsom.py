"""Q-SOM and model-free Q-learning (tracker issue 7): oracle tests of the batched update, wiring, learning."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch

from somtd.config import ConfigError, load_config
from somtd.learners.qlearning import QLearning
from somtd.population import build_population, solo_configs
from somtd.run.loop import initial_loop_state, train_steps
from somtd.run.rollout import greedy_rollout
from somtd.values.base import ActionValueFunction
from somtd.values.qsom import QSomMap

CONFIGS = Path(__file__).resolve().parents[2] / "configs"  # not the working directory's


def _tiny_map(readout: str, refine: bool = False) -> QSomMap:
    w = torch.tensor(
        [[[0.0, 0.0], [0.0, 1.0], [1.0, 0.0], [1.0, 1.0]], [[0.1, 0.0], [0.0, 0.9], [0.8, 0.1], [1.0, 1.0]]]
    )  # [A=2, N=4, D=2]
    qm = QSomMap(
        w,
        2,
        2,
        num_actions=3,
        value_init=torch.tensor([0.0, -1.0]),
        sigma=torch.tensor([0.5, 1.0]),
        eta=torch.tensor([0.3, 0.1]),
        eta2=torch.tensor([0.5, 1.0]),
        refine=refine,
        readout=readout,
        soft_width=torch.tensor([0.6, 1.0]),
    )
    qm.q += torch.arange(24, dtype=torch.float32).view(2, 4, 3) * 0.1  # [A, N, K] distinct values
    return qm


def _loop_update(qm: QSomMap, obs, act, y, mask):
    """Plain-Python reference of update_q: per agent, per (neuron, action) sums over the samples."""
    a_n, n_n, k_n = qm.q.shape
    q = qm.q.tolist()
    w = qm.w.tolist()
    coords = qm.coords.tolist()
    tau = qm.tau.tolist()
    new_q = [[row[:] for row in q[a]] for a in range(a_n)]
    new_w = [[row[:] for row in w[a]] for a in range(a_n)]
    errs = []
    for a in range(a_n):
        d2 = [[sum((obs[a][m][j] - w[a][i][j]) ** 2 for j in range(2)) for i in range(n_n)] for m in range(len(obs[a]))]
        kern, before = [], []
        for m in range(len(obs[a])):
            c = min(range(n_n), key=lambda i: d2[m][i])
            hm = [
                math.exp(-sum((coords[c][j] - coords[i][j]) ** 2 for j in range(2)) / (2 * float(qm.sigma[a]) ** 2))
                for i in range(n_n)
            ]
            if qm.readout == "winner":
                kern.append(hm)
                before.append(q[a][c][act[a][m]])
            else:
                z = [-d2[m][i] / (2 * tau[a] ** 2) for i in range(n_n)]
                mx = max(z)
                e = [math.exp(zi - mx) for zi in z]
                g = [ei / sum(e) for ei in e]
                kern.append(g)
                before.append(sum(g[i] * q[a][i][act[a][m]] for i in range(n_n)))
            kern[-1] = [x * (1.0 if mask[a][m] else 0.0) for x in kern[-1]]
            if qm.refine:
                kern[-1] = (kern[-1], [x * (1.0 if mask[a][m] else 0.0) for x in hm])
        for i in range(n_n):
            for k in range(k_n):
                num = den = 0.0
                for m in range(len(obs[a])):
                    km = kern[m][0] if qm.refine else kern[m]
                    if act[a][m] != k:
                        continue
                    pull = y[a][m] - (q[a][i][k] if qm.readout == "winner" else before[m])
                    num += km[i] * pull
                    den += km[i]
                new_q[a][i][k] += float(qm.eta2[a]) * num / max(1.0, den)
        if qm.refine:
            for i in range(n_n):
                den = sum(kern[m][1][i] for m in range(len(obs[a])))
                for j in range(2):
                    num = sum(kern[m][1][i] * (obs[a][m][j] - w[a][i][j]) for m in range(len(obs[a])))
                    new_w[a][i][j] += float(qm.eta[a]) * num / max(1.0, den)
        errs.append([y[a][m] - before[m] if mask[a][m] else 0.0 for m in range(len(obs[a]))])
    return new_q, new_w, errs


@pytest.mark.parametrize("readout,refine", [("winner", False), ("soft", False), ("winner", True), ("soft", True)])
def test_batched_q_update_equals_loop(readout, refine):
    qm = _tiny_map(readout, refine)
    obs = [[[0.1, 0.1], [0.05, 0.0], [0.9, 0.8]], [[0.2, 0.9], [0.7, 0.2], [0.2, 0.8]]]  # [A=2, M=3, D=2]
    act = [[0, 0, 2], [1, 2, 1]]
    y = [[-1.0, -2.0, 0.5], [-3.0, 1.0, -0.5]]
    mask = [[True, True, True], [True, False, True]]
    ref_q, ref_w, ref_err = _loop_update(qm, obs, act, y, mask)
    err = qm.update_q(torch.tensor(obs), torch.tensor(act), torch.tensor(y), torch.tensor(mask))
    torch.testing.assert_close(qm.q, torch.tensor(ref_q), atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(qm.w, torch.tensor(ref_w), atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(err, torch.tensor(ref_err), atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(qm.v, qm.q.amax(dim=-1))  # [A, N]


def test_q_values_readouts():
    qm = _tiny_map("winner")
    q = qm.q_values(torch.tensor([[[0.9, 0.95]], [[0.1, 0.0]]]))  # [A, 1, K]
    torch.testing.assert_close(q[0, 0], qm.q[0, 3])
    torch.testing.assert_close(q[1, 0], qm.q[1, 0])
    soft = _tiny_map("soft")
    qs = soft.q_values(torch.tensor([[[0.5, 0.5]], [[0.5, 0.5]]]))  # [A, 1, K]
    assert bool((qs[0, 0] <= soft.q[0].amax(dim=0)).all()) and bool((qs[0, 0] >= soft.q[0].amin(dim=0)).all())
    torch.testing.assert_close(soft.value(torch.tensor([[[0.5, 0.5]], [[0.5, 0.5]]])), qs.amax(dim=-1))
    # an action-value function: it learns through update_q only
    assert isinstance(soft, ActionValueFunction) and not hasattr(soft, "update")


def test_qsom_state_dict_roundtrip():
    qm = _tiny_map("soft")
    other = _tiny_map("soft")
    other.q.zero_()
    other.load_state_dict(qm.state_dict())
    torch.testing.assert_close(other.q, qm.q)
    torch.testing.assert_close(other.v, qm.q.amax(dim=-1))
    assert qm.num_parameters() == 4 * 2 + 4 * 3


def test_config_validation():
    cfg = load_config(CONFIGS / "gridworld.yaml", ["agent.learner=qlearning"])
    assert cfg.agent.learner == "qlearning"
    # Q-learning on a look-up table is allowed since issue 13 (a [S, K] table of action values)
    assert load_config(CONFIGS / "gridworld_table.yaml", ["agent.learner=qlearning"]).agent.value == "table"
    with pytest.raises(ConfigError, match="agent.learner"):
        load_config(CONFIGS / "gridworld.yaml", ["agent.learner=dqn"])


class _NoModel:
    """Wraps an env and fails on any call to ``model``: the Q-learner must not need one."""

    def __init__(self, env):
        self._env = env

    def model(self, state):
        raise AssertionError("Q-learning called env.model()")

    def __getattr__(self, name):
        return getattr(self._env, name)


def _qpop(cfg_path: str, overrides: list[str]):
    cfg = load_config(cfg_path, ["agent.learner=qlearning", "logging.tensorboard=false", *overrides])
    pop = build_population(solo_configs(cfg))
    pop.env = _NoModel(pop.env)
    return cfg, pop


def test_successor_mask_gridworld():
    _, pop = _qpop(CONFIGS / "gridworld.yaml", ["agents=1", "pretrain.epochs=1"])
    env = pop.env
    fn = env.valid_actions_obs
    assert env.supports("valid_actions_obs")
    cells = torch.tensor([[0, 1, 18]])  # [A, E]
    torch.testing.assert_close(fn(env.cell_obs(cells)), env.cell_valid(cells))


def test_qlearning_never_uses_the_model_and_is_deterministic():
    def run():
        _, pop = _qpop(CONFIGS / "gridworld.yaml", ["agents=3", "episodes=3", "env.num_envs=2", "agent.epsilon=0.1"])
        assert isinstance(pop.learner, QLearning)
        ls = train_steps(pop, initial_loop_state(pop))
        return pop.value.q.clone(), [r[:5] for r in ls.rows]

    q1, rows1 = run()
    q2, rows2 = run()
    assert torch.equal(q1, q2) and rows1 == rows2


@pytest.mark.slow
def test_qsom_learns_paper17_without_a_model():
    """Budget: 80 episodes, 4 seeds, 10x10 soft Q-SOM (configs/gridworld.yaml + learner qlearning); the greedy path
    must be within 10% of the 52-move optimum on at least 3 of 4 seeds (measured: optimal on 4/4, first optimal
    training episode ~50).
    """
    _, pop = _qpop(CONFIGS / "gridworld.yaml", ["agents=4", "episodes=80"])
    train_steps(pop, initial_loop_state(pop))
    pop.env = pop.env._env  # the rollout builds its own env; nothing left to guard
    lengths = greedy_rollout(pop).greedy_lengths()
    ok = sum(n is not None and n <= 57 for n in lengths)
    assert ok >= 3, lengths


@pytest.mark.slow
def test_qsom_khepera_collides_less_than_random():
    common = [
        "agents=2",
        "episodes=30",
        "pretrain.sample=1000",
        "pretrain.epochs=20",
        "agent.som.rows=15",
        "agent.som.cols=15",
        "logging.tensorboard=false",
    ]
    cfg_r = load_config(CONFIGS / "khepera_fig6.yaml", ["agent.learner=random", *common])
    rand = build_population(solo_configs(cfg_r))
    ls_r = train_steps(rand, initial_loop_state(rand))
    _, pop = _qpop(CONFIGS / "khepera_fig6.yaml", common)
    ls_q = train_steps(pop, initial_loop_state(pop))

    def last(rows):
        late = [r.collisions for r in rows if r.episode > 20]
        return sum(late) / max(1, len(late))

    assert last(ls_q.rows) < 0.5 * last(ls_r.rows), (last(ls_q.rows), last(ls_r.rows))
