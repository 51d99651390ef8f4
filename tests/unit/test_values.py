"""Value functions: batched updates equal plain loops (eq. 5, eq. 7, eq. 3) on tiny hand-made cases."""

import math

import pytest
import torch

from somtd.values.base import normalised_update
from somtd.values.som_value import SomValueMap
from somtd.values.table import TableValue


def _grid_index(obs: torch.Tensor) -> torch.Tensor:
    return (obs[..., 0] * 2).round().long() * 3 + (obs[..., 1] * 2).round().long()


def test_table_alpha1_is_eq5_exactly():
    # 3x3 grid, two agents; the update sets V(s) to the target exactly (V_{k+1}(s) := r + V_k(s')).
    t = TableValue(9, _grid_index, value_init=torch.tensor([0.0, -5.0]), alpha=torch.tensor([1.0, 1.0]))
    obs = torch.tensor([[[0.0, 0.5]], [[1.0, 1.0]]])  # [A=2, M=1, D=2] -> states 1 and 8
    td = t.update(obs, torch.tensor([[-3.0], [-7.0]]), torch.ones(2, 1, dtype=torch.bool))
    assert t.v[0, 1] == -3.0 and t.v[1, 8] == -7.0
    assert td.tolist() == [[-3.0], [-2.0]]
    others = t.v.clone()
    others[0, 1] = 0.0
    others[1, 8] = -5.0
    assert torch.equal(others, torch.tensor([[0.0] * 9, [-5.0] * 9]))


def test_table_duplicate_states_take_the_mean_and_mask_blocks():
    t = TableValue(9, _grid_index, value_init=torch.zeros(1), alpha=torch.tensor([0.5]))
    obs = torch.tensor([[[0.0, 0.0], [0.0, 0.0], [0.5, 0.5]]])  # [1, 3, 2]: state 0 twice, state 4
    y = torch.tensor([[-2.0, -4.0, -8.0]])
    t.update(obs, y, torch.tensor([[True, True, False]]))
    # oracle: V(0) += 0.5 * (mean(-2, -4) - 0); V(4) untouched (masked)
    assert t.v[0, 0].item() == pytest.approx(-1.5)
    assert t.v[0, 4].item() == 0.0


def test_normalised_update_equals_loop():
    g = torch.Generator().manual_seed(0)
    k = torch.rand(2, 3, 4, generator=g) * 2  # [A, M, N], sums > 1 on purpose
    tg = torch.randn(2, 3, 5, generator=g)  # [A, M, C]
    cur = torch.randn(2, 4, 5, generator=g)  # [A, N, C]
    step = torch.tensor([0.3, 0.7])
    got = normalised_update(k, tg, cur, step)
    for a in range(2):
        for i in range(4):
            den = sum(k[a, m, i].item() for m in range(3))
            for c in range(5):
                num = sum(k[a, m, i].item() * (tg[a, m, c].item() - cur[a, i, c].item()) for m in range(3))
                assert got[a, i, c].item() == pytest.approx(step[a].item() * num / max(1.0, den), abs=1e-5)


def _som(readout="winner", sigma=1.0, refine=True):
    # 1x3 map on a line, two agents with different prototypes
    w = torch.tensor([[[0.0], [0.5], [1.0]], [[1.0], [0.5], [0.0]]])  # [A=2, N=3, D=1]
    return SomValueMap(
        w,
        1,
        3,
        value_init=torch.tensor([0.0, -1.0]),
        sigma=torch.tensor([sigma, sigma]),
        eta=torch.tensor([0.3, 0.3]),
        eta2=torch.tensor([0.5, 0.5]),
        refine=refine,
        readout=readout,
    )


def test_som_winner_update_is_eq7_and_eq3_for_one_sample():
    som = _som()
    x = torch.tensor([[[0.1]], [[0.1]]])  # [2, 1, 1]: winner 0 for agent 0, neuron 2 for agent 1
    y = torch.tensor([[-4.0], [-2.0]])
    w0, v0 = som.w.clone(), som.v.clone()
    td = som.update(x, y, torch.ones(2, 1, dtype=torch.bool))
    for a, c in ((0, 0), (1, 2)):
        assert td[a, 0].item() == pytest.approx(y[a, 0].item() - v0[a, c].item())
        for i in range(3):
            h = math.exp(-((i - c) ** 2) / 2.0)  # eq. 2, sigma 1
            v_exp = v0[a, i].item() + 0.5 * h * (y[a, 0].item() - v0[a, i].item())  # eq. 7
            w_exp = w0[a, i, 0].item() + 0.3 * h * (0.1 - w0[a, i, 0].item())  # eq. 3
            assert som.v[a, i].item() == pytest.approx(v_exp, abs=1e-6)
            assert som.w[a, i, 0].item() == pytest.approx(w_exp, abs=1e-6)


def test_som_winner_value_is_winner_weight():
    som = _som()
    som.v = torch.tensor([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    x = torch.tensor([[[0.05], [0.6], [0.99]], [[0.05], [0.6], [0.99]]])
    assert som.value(x).tolist() == [[1.0, 2.0, 3.0], [6.0, 5.0, 4.0]]


def test_som_soft_readout_matches_formula_and_masked_update_is_noop():
    som = _som(readout="soft", refine=False)
    som.v = torch.tensor([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    x = torch.tensor([[[0.3]], [[0.3]]])
    got = som.value(x)
    for a in range(2):
        tau = som.tau[a].item()
        ws = [som.w[a, i, 0].item() for i in range(3)]
        g = [math.exp(-((0.3 - wi) ** 2) / (2 * tau * tau)) for wi in ws]
        exp = sum(gi * som.v[a, i].item() for i, gi in enumerate(g)) / sum(g)
        assert got[a, 0].item() == pytest.approx(exp, abs=1e-5)
    before = som.v.clone()
    som.update(x, torch.tensor([[-9.0], [-9.0]]), torch.zeros(2, 1, dtype=torch.bool))
    assert torch.equal(before, som.v)


def test_som_population_equals_solo():
    som = _som()
    solo = SomValueMap(
        som.w[1:].clone(),
        1,
        3,
        value_init=torch.tensor([-1.0]),
        sigma=torch.tensor([1.0]),
        eta=torch.tensor([0.3]),
        eta2=torch.tensor([0.5]),
        refine=True,
        readout="winner",
    )
    x = torch.rand(2, 4, 1, generator=torch.Generator().manual_seed(3))
    y = -torch.rand(2, 4, generator=torch.Generator().manual_seed(4))
    som.update(x, y, torch.ones(2, 4, dtype=torch.bool))
    solo.update(x[1:], y[1:], torch.ones(1, 4, dtype=torch.bool))
    assert torch.equal(som.v[1:], solo.v) and torch.equal(som.w[1:], solo.w)
