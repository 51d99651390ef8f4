"""Oracle tests for somtd.som.update: the online rule (eq. 3), the batch map and offline training.

The oracles are plain Python loops over maps, samples, neurons and input dims, in Python floats (float64).
"""

from __future__ import annotations

import math

import pytest
import torch

from somtd.som import (
    batch_map_epoch,
    decay,
    epoch_order,
    grid_coords,
    grid_sq_dists,
    online_epoch,
    online_step,
    quantization_error,
    topographic_error,
    train_offline,
    uniform_init,
)
from somtd.som import update as upd

# ---------------------------------------------------------------------------------------------------------
# Python oracles


def py_h(kind: str, d2: float, sigma: float) -> float:
    if kind == "gaussian":
        return math.exp(-d2 / (2 * sigma * sigma))
    if kind == "bubble":
        return 1.0 if d2 <= sigma * sigma else 0.0
    return (1 - d2 / (sigma * sigma)) * math.exp(-d2 / (2 * sigma * sigma))


def py_grid_d2(i: int, j: int, cols: int) -> float:
    ri, ci = divmod(i, cols)
    rj, cj = divmod(j, cols)
    return float((ri - rj) ** 2 + (ci - cj) ** 2)


def py_winner(x: list[float], w: list[list[float]]) -> int:
    d = [sum((xk - wk) ** 2 for xk, wk in zip(x, wi, strict=True)) for wi in w]
    return min(range(len(d)), key=lambda i: (d[i], i))


def py_online_sample(w, x, sigma, eta, kind, cols):
    """One step of eq. 3 on one map (lists), in place; returns the winner."""
    c = py_winner(x, w)
    for i, wi in enumerate(w):
        h = py_h(kind, py_grid_d2(c, i, cols), sigma)
        for k in range(len(wi)):
            wi[k] += eta * h * (x[k] - wi[k])
    return c


def py_batch_map(w, xs, sigmas, weights, kind, cols):
    """One batch-map epoch on one map: sigmas / weights per sample; returns the new codebook."""
    wins = [py_winner(x, w) for x in xs]
    out = []
    for i, wi in enumerate(w):
        num = [0.0] * len(wi)
        den = 0.0
        for x, c, s, q in zip(xs, wins, sigmas, weights, strict=True):
            h = py_h(kind, py_grid_d2(c, i, cols), s) * q
            den += h
            for k in range(len(wi)):
                num[k] += h * x[k]
        out.append([v / den for v in num] if den > 0 else list(wi))
    return out


def _rand(shape, seed):
    return torch.rand(*shape, generator=torch.Generator().manual_seed(seed))


ROWS, COLS = 2, 3  # N = 6
GD2 = grid_sq_dists(grid_coords(ROWS, COLS))  # [6, 6]


# ---------------------------------------------------------------------------------------------------------
# online rule


def test_online_step_hand_case_known_winner_and_update():
    # A = 2 maps on a 2x3 grid; map 0's input sits next to neuron 5, map 1's next to neuron 0.
    w = torch.tensor(
        [
            [[0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [0.0, 1.0], [0.5, 1.0], [1.0, 1.0]],
            [[1.0, 1.0], [2.0, 1.0], [3.0, 1.0], [1.0, 2.0], [2.0, 2.0], [3.0, 2.0]],
        ]
    )  # [2, 6, 2]
    x = torch.tensor([[0.9, 0.8], [1.2, 0.7]])  # [2, 2]
    sigma, eta = torch.tensor([1.0, 0.5]), torch.tensor([0.5, 0.25])  # [A], [A]
    new = online_step(w, x, GD2, sigma, eta)  # [2, 6, 2]
    # map 0: winner 5 moves by eta: 1.0 + 0.5 * (0.9 - 1.0) = 0.95; neuron 0 (grid d2 = 1 + 4 = 5)
    # moves by 0.5 * exp(-5 / 2) * (0.9 - 0) in dim 0.
    assert new[0, 5].tolist() == pytest.approx([0.95, 0.9], abs=1e-6)
    assert new[0, 0, 0].item() == pytest.approx(0.5 * math.exp(-2.5) * 0.9, abs=1e-6)
    # map 1: winner 0: 1.0 + 0.25 * 0.2 = 1.05; neuron 1 (d2 = 1, sigma 0.5): 2 + 0.25 * exp(-2) * (1.2 - 2)
    assert new[1, 0].tolist() == pytest.approx([1.05, 1.0 + 0.25 * -0.3], abs=1e-6)
    assert new[1, 1, 0].item() == pytest.approx(2.0 + 0.25 * math.exp(-2.0) * -0.8, abs=1e-6)
    assert torch.equal(w[0, 5], torch.tensor([1.0, 1.0]))  # inputs untouched


@pytest.mark.parametrize("kind", ["gaussian", "bubble", "mexican_hat"])
def test_online_step_matches_oracle_with_mask(kind):
    w = _rand((3, 6, 4), 1)  # [A, N, D]
    x = _rand((3, 4), 2)  # [A, D]
    sig, eta = [0.7, 1.3, 2.0], [0.5, 0.1, 0.9]
    mask = torch.tensor([True, False, True])  # [A]
    new = online_step(w, x, GD2, torch.tensor(sig), torch.tensor(eta), kind, mask)  # [3, 6, 4]
    wl, xl = w.double().tolist(), x.double().tolist()
    for a in range(3):
        if mask[a]:
            py_online_sample(wl[a], xl[a], sig[a], eta[a], kind, COLS)
            assert new[a].tolist() == [pytest.approx(r, abs=1e-6) for r in wl[a]]
        else:
            assert torch.equal(new[a], w[a])  # masked map bit-for-bit unchanged
    # a float sigma / eta is the same as a constant tensor
    assert torch.equal(online_step(w, x, GD2, 1.3, 0.1), online_step(w, x, GD2, torch.full((3,), 1.3), 0.1))


@pytest.mark.parametrize("kind", ["gaussian", "bubble", "mexican_hat"])
def test_online_epoch_sequential_oracle_per_sample_values_and_mask(kind):
    a_, m_ = 2, 9
    w = _rand((a_, 6, 3), 3)  # [A, N, D]
    x = _rand((a_, m_, 3), 4)  # [A, M, D]
    sig = 0.5 + 2 * _rand((a_, m_), 5)  # [A, M] per-sample widths
    eta = 0.8 * _rand((a_, m_), 6)  # [A, M]
    mask = _rand((a_, m_), 7) > 0.3  # [A, M]
    new = online_epoch(w, x, GD2, sig, eta, kind, mask)  # [A, N, D]
    wl, xl = w.double().tolist(), x.double().tolist()
    for a in range(a_):
        for m in range(m_):
            if mask[a, m]:
                py_online_sample(wl[a], xl[a][m], sig[a, m].item(), eta[a, m].item(), kind, COLS)
        assert new[a].tolist() == [pytest.approx(r, abs=1e-5) for r in wl[a]]


@pytest.mark.parametrize("kind", ["gaussian", "bubble"])
def test_online_epoch_long_table_path_matches_oracle(kind):
    # M >= 128 with per-map sigma / eta tabulates eta * h once: compare with the oracle and the per-step path.
    a_, m_ = 2, 150
    assert m_ >= upd._TABLE_MIN_M
    w = _rand((a_, 6, 2), 8)  # [A, N, D]
    x = _rand((a_, m_, 2), 9)  # [A, M, D]
    sig, eta = torch.tensor([1.5, 0.8]), torch.tensor([0.2, 0.05])  # [A]
    mask = _rand((a_, m_), 10) > 0.2  # [A, M]
    new = online_epoch(w, x, GD2, sig, eta, kind, mask)  # [A, N, D]
    wl, xl = w.double().tolist(), x.double().tolist()
    for a in range(a_):
        for m in range(m_):
            if mask[a, m]:
                py_online_sample(wl[a], xl[a][m], sig[a].item(), eta[a].item(), kind, COLS)
        assert new[a].tolist() == [pytest.approx(r, abs=1e-5) for r in wl[a]]
    per_step = online_epoch(w, x, GD2, sig.unsqueeze(-1).expand(a_, m_), eta.unsqueeze(-1).expand(a_, m_), kind, mask)
    torch.testing.assert_close(new, per_step, rtol=1e-6, atol=1e-6)


def test_online_epoch_equals_online_step_loop_exactly():
    w = _rand((3, 6, 3), 11)  # [A, N, D]
    x = _rand((3, 20, 3), 12)  # [A, M, D]
    sig, eta = torch.tensor([0.6, 1.0, 2.5]), torch.tensor([0.3, 0.6, 0.1])  # [A]
    mask = _rand((3, 20), 13) > 0.25  # [A, M]
    ref = w
    for m in range(20):
        ref = online_step(ref, x[:, m], GD2, sig, eta, "gaussian", mask[:, m])  # [A, N, D]
    assert torch.equal(online_epoch(w, x, GD2, sig, eta, "gaussian", mask), ref)


def test_online_tiny_weights_are_flushed_not_subnormal():
    # sigma 0.3 on a 2x3 grid: the far corner gets h = exp(-5 / 0.18) ~ 1e-12 (kept) and further neurons of a
    # bigger grid would underflow; no step weight in (0, 1e-30) may reach the weights.
    gd2 = grid_sq_dists(grid_coords(8, 8))  # [64, 64]
    w = torch.zeros(1, 64, 1)  # [A, N, D]
    x = torch.ones(1, 1, 1)  # [A, M, D]
    new = online_epoch(w, x, gd2, 0.3, 1.0)  # [1, 64, 1]
    moved = new[new != 0].abs()  # [k]
    assert moved.min().item() >= 1e-30
    assert new[0, 0, 0].item() == 1.0


# ---------------------------------------------------------------------------------------------------------
# batch map


@pytest.mark.parametrize("onehot", [False, True])
@pytest.mark.parametrize("kind", ["gaussian", "bubble"])
def test_batch_map_epoch_matches_oracle(kind, onehot, monkeypatch):
    if onehot:  # the CUDA code path (one-hot matmul), exercised on CPU
        orig = upd._winner_sums
        monkeypatch.setattr(upd, "_winner_sums", lambda *a, **k: orig(*a, **k, onehot=True))
    a_, m_ = 2, 7
    w = _rand((a_, 6, 2), 14)  # [A, N, D]
    x = _rand((a_, m_, 2), 15) * 0.5  # [A, M, D]: data in one corner, so some neurons win nothing
    mask = _rand((a_, m_), 16) > 0.3  # [A, M]
    sig = [0.9, 0.5]  # bubble with sigma < 1: a neuron's weight only comes from samples it wins itself
    new = batch_map_epoch(w, x, GD2, torch.tensor(sig), kind, mask)  # [A, N, D]
    wl, xl = w.double().tolist(), x.double().tolist()
    kept = 0
    for a in range(a_):
        q = [1.0 if mask[a, m] else 0.0 for m in range(m_)]
        want = py_batch_map(wl[a], xl[a], [sig[a]] * m_, q, kind, COLS)
        assert new[a].tolist() == [pytest.approx(r, abs=1e-6) for r in want]
        kept += sum(torch.equal(new[a, i], w[a, i]) for i in range(6))
    if kind == "bubble":
        assert kept > 0  # neurons with zero total weight keep their weights (bit for bit)
    # per-sample sigma [A, M] path
    sig_s = 0.5 + _rand((a_, m_), 17)  # [A, M]
    new_s = batch_map_epoch(w, x, GD2, sig_s, kind, mask)  # [A, N, D]
    for a in range(a_):
        q = [1.0 if mask[a, m] else 0.0 for m in range(m_)]
        want = py_batch_map(wl[a], xl[a], sig_s[a].double().tolist(), q, kind, COLS)
        assert new_s[a].tolist() == [pytest.approx(r, abs=1e-6) for r in want]
    # float sigma equals a constant [A] tensor; no mask equals an all-True mask
    torch.testing.assert_close(
        batch_map_epoch(w, x, GD2, 0.9, kind), batch_map_epoch(w, x, GD2, torch.full((2,), 0.9), kind)
    )
    torch.testing.assert_close(
        batch_map_epoch(w, x, GD2, 0.9, kind),
        batch_map_epoch(w, x, GD2, 0.9, kind, torch.ones(a_, m_, dtype=torch.bool)),
    )


# ---------------------------------------------------------------------------------------------------------
# offline training


def test_train_offline_online_equals_manual_online_step_loop():
    # per-epoch schedule, shuffled order: train_offline is exactly a loop of online_step over shuffled data.
    seeds = torch.tensor([5, 6], dtype=torch.int64)  # [A]
    w = _rand((2, 6, 2), 18)  # [A, N, D]
    x = _rand((2, 12, 2), 19)  # [A, M, D]
    mask = _rand((2, 12), 20) > 0.2  # [A, M]
    s0, s1, e0, e1 = torch.tensor([2.0, 1.0]), torch.tensor([0.5, 0.3]), 0.5, 0.05
    got = train_offline(
        w, x, GD2, epochs=3, sigma_start=s0, sigma_end=s1, eta_start=e0, eta_end=e1,
        schedule="exponential", seeds=seeds, mask=mask,
    )  # fmt: skip
    ref = w
    for e in range(3):
        order = epoch_order(seeds, e, 12)  # [A, M]
        assert sorted(order[0].tolist()) == list(range(12))
        sig = decay("exponential", s0, s1, e, 2)  # [A]
        eta = decay("exponential", e0, e1, e, 2)  # float
        for m in range(12):
            xm = x[torch.arange(2), order[:, m]]  # [A, D]
            ref = online_step(ref, xm, GD2, sig, eta, "gaussian", mask[torch.arange(2), order[:, m]])  # [A, N, D]
    assert torch.equal(got, ref)


def test_train_offline_per_sample_schedule_matches_oracle():
    w = _rand((1, 6, 2), 21)  # [A, N, D]
    x = _rand((1, 5, 2), 22)  # [A, M, D]
    got = train_offline(
        w,
        x,
        GD2,
        epochs=2,
        sigma_start=2.0,
        sigma_end=0.5,
        eta_start=0.6,
        eta_end=0.1,
        schedule="linear",
        per="sample",
    )  # [1, 6, 2]
    wl, xl = w.double().tolist()[0], x.double().tolist()[0]
    T = 2 * 5 - 1
    for e in range(2):
        for m in range(5):
            t = e * 5 + m
            py_online_sample(wl, xl[m], 2.0 + (0.5 - 2.0) * t / T, 0.6 + (0.1 - 0.6) * t / T, "gaussian", COLS)
    assert got[0].tolist() == [pytest.approx(r, abs=1e-5) for r in wl]


def test_train_offline_batch_equals_manual_epochs_and_ignores_eta():
    w = _rand((2, 6, 2), 23)  # [A, N, D]
    x = _rand((2, 10, 2), 24)  # [A, M, D]
    got = train_offline(w, x, GD2, epochs=4, sigma_start=2.0, sigma_end=0.5, mode="batch", schedule="inverse")
    ref = w
    for e in range(4):
        ref = batch_map_epoch(ref, x, GD2, decay("inverse", 2.0, 0.5, e, 3))  # [A, N, D]
    assert torch.equal(got, ref)
    got_eta = train_offline(
        w,
        x,
        GD2,
        epochs=4,
        sigma_start=2.0,
        sigma_end=0.5,
        eta_start=9.0,
        eta_end=9.0,
        mode="batch",
        schedule="inverse",
    )
    assert torch.equal(got, got_eta)


@pytest.mark.parametrize("d", [1, 3])
@pytest.mark.parametrize("mode", ["online", "batch"])
@pytest.mark.parametrize("per", ["epoch", "sample"])
def test_per_agent_hyperparameters_equal_solo_runs(mode, per, d):
    # Agent a of a population with [A] hyperparameters equals a solo run with its floats, bit for bit
    # (D = 1 covers the K = 1 matmul, which the library pads because its CPU result depends on A).
    a_ = 3
    seeds = torch.tensor([1, 2, 3], dtype=torch.int64)  # [A]
    w = _rand((a_, 6, d), 25)  # [A, N, D]
    x = _rand((a_, 140, d), 26)  # [A, M, D]; long enough for the online table path
    s0, s1 = torch.tensor([3.0, 1.5, 0.8]), torch.tensor([0.5, 0.2, 0.8])  # [A]
    e0, e1 = torch.tensor([0.5, 0.3, 0.1]), torch.tensor([0.01, 0.1, 0.1])  # [A]
    kw = {"epochs": 3, "mode": mode, "per": per}
    pop = train_offline(w, x, GD2, sigma_start=s0, sigma_end=s1, eta_start=e0, eta_end=e1, seeds=seeds, **kw)
    for a in range(a_):
        solo = train_offline(
            w[a : a + 1], x[a : a + 1], GD2, sigma_start=s0[a].item(), sigma_end=s1[a].item(),
            eta_start=e0[a].item(), eta_end=e1[a].item(), seeds=seeds[a : a + 1], **kw,
        )  # fmt: skip
        assert torch.equal(pop[a : a + 1], solo)  # bit for bit


@pytest.mark.parametrize("mode", ["online", "batch"])
def test_train_offline_deterministic(mode):
    seeds = torch.tensor([7, 8], dtype=torch.int64)  # [A]
    x = _rand((2, 50, 2), 27)  # [A, M, D]
    w = uniform_init(seeds, 6, torch.zeros(2), torch.ones(2))  # [A, N, D]
    kw = {"epochs": 3, "sigma_start": 2.0, "sigma_end": 0.5, "eta_start": 0.5, "eta_end": 0.05, "mode": mode}
    a = train_offline(w, x, GD2, seeds=seeds, **kw)
    b = train_offline(w.clone(), x.clone(), GD2, seeds=seeds.clone(), **kw)
    assert torch.equal(a, b)
    assert not torch.equal(epoch_order(seeds, 0, 50), epoch_order(seeds, 1, 50))


def test_train_offline_rejects_bad_arguments():
    w, x = _rand((1, 6, 2), 28), _rand((1, 4, 2), 29)
    kw = {"epochs": 1, "sigma_start": 1.0, "sigma_end": 0.5, "eta_start": 0.1, "eta_end": 0.1}
    for bad in ({"mode": "stochastic"}, {"per": "step"}, {"schedule": "cosine"}, {"neighbourhood": "cone"}):
        with pytest.raises(ValueError):
            train_offline(w, x, GD2, **kw, **bad)
    with pytest.raises(ValueError):
        train_offline(w, x, GD2, epochs=1, sigma_start=1.0, sigma_end=0.5)  # online needs eta


@pytest.mark.parametrize("mode", ["online", "batch"])
def test_learning_5x5_map_on_uniform_square(mode):
    # 25 prototypes on the unit square: an ideal 5x5 tiling has QE = 0.0765 (mean distance to a cell centre).
    coords = grid_coords(5, 5)  # [25, 2]
    gd2 = grid_sq_dists(coords)  # [25, 25]
    seeds = torch.tensor([0, 1], dtype=torch.int64)  # [A]
    x = torch.rand(2, 500, 2, generator=torch.Generator().manual_seed(30))  # [A, M, D]
    w0 = uniform_init(seeds, 25, torch.full((2,), 0.45), torch.full((2,), 0.55))  # [A, N, D]
    w = train_offline(
        w0,
        x,
        gd2,
        epochs=20,
        sigma_start=2.0,
        sigma_end=0.5,
        eta_start=0.5,
        eta_end=0.02,
        mode=mode,
        seeds=seeds,
    )  # [A, N, D]
    qe = quantization_error(x, w)  # [A]
    te = topographic_error(x, w, coords)  # [A]
    assert (quantization_error(x, w0) > 0.3).all()
    # measured: online QE 0.078-0.079, TE 0; batch QE 0.082, TE 0.06-0.10 (batch maps fold more at sigma 0.5)
    assert (qe < 0.09).all(), qe
    assert (te < (0.02 if mode == "online" else 0.15)).all(), te


@pytest.mark.parametrize("per", ["epoch", "sample"])
def test_online_map_groups_do_not_change_results(per, monkeypatch):
    # Large populations run the online loop in groups of maps (cache-sized buffers, same table decision as a
    # solo map); grouping must not change a single bit.
    seeds = torch.tensor([1, 2, 3, 4, 5], dtype=torch.int64)  # [A]
    w = _rand((5, 6, 2), 31)  # [A, N, D]
    x = _rand((5, 130, 2), 32)  # [A, M, D]
    mask = _rand((5, 130), 33) > 0.1  # [A, M]
    kw = {"epochs": 2, "sigma_start": torch.tensor([2.0, 1.0, 1.5, 0.7, 1.2]), "sigma_end": 0.3,
          "eta_start": 0.5, "eta_end": 0.05, "per": per, "seeds": seeds, "mask": mask}  # fmt: skip
    whole = train_offline(w, x, GD2, **kw)
    monkeypatch.setattr(upd, "_GROUP_ELEMS", 2 * 6 * 2)  # groups of 2 maps: 2, 2, 1
    assert upd._online_group(6, 2) == 2
    assert torch.equal(train_offline(w, x, GD2, **kw), whole)
