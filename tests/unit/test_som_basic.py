"""Oracle tests for somtd.som grid, distance, neighbourhood, schedule and init functions.

Each batched function is compared with a plain Python loop (Python floats) written independently of the
library, on tiny hand-made cases with known answers.
"""

from __future__ import annotations

import math

import pytest
import torch

from somtd import rng
from somtd.som import (
    NEIGHBOURHOODS,
    SCHEDULES,
    bubble,
    decay,
    gaussian,
    grid_adjacent,
    grid_adjacent4,
    grid_coords,
    grid_sq_dists,
    mexican_hat,
    neighbourhood,
    sample_init,
    sq_distances,
    two_winners,
    uniform_init,
    winners,
)

# ---------------------------------------------------------------------------------------------------------
# Python oracles


def py_sq_dist(x: list[float], w: list[float]) -> float:
    return sum((xk - wk) ** 2 for xk, wk in zip(x, w, strict=True))


def py_argmin(v: list[float]) -> int:
    best = 0
    for i in range(1, len(v)):
        if v[i] < v[best]:
            best = i
    return best


def py_h(kind: str, d2: float, sigma: float) -> float:
    if kind == "gaussian":
        return math.exp(-d2 / (2 * sigma**2))
    if kind == "bubble":
        return 1.0 if math.sqrt(d2) <= sigma else 0.0
    if kind == "mexican_hat":
        return (1 - d2 / sigma**2) * math.exp(-d2 / (2 * sigma**2))
    raise AssertionError(kind)


# ---------------------------------------------------------------------------------------------------------
# grid


def test_grid_coords_row_major():
    c = grid_coords(2, 3)  # [6, 2]
    assert c.dtype == torch.float32
    assert c.tolist() == [[0, 0], [0, 1], [0, 2], [1, 0], [1, 1], [1, 2]]
    with pytest.raises(ValueError):
        grid_coords(0, 3)


def test_grid_distances_and_adjacency_match_loops():
    rows, cols = 3, 4
    c = grid_coords(rows, cols)  # [12, 2]
    d2 = grid_sq_dists(c)  # [12, 12]
    adj8 = grid_adjacent(c)  # [12, 12]
    adj4 = grid_adjacent4(c)  # [12, 12]
    for i in range(rows * cols):
        ri, ci = divmod(i, cols)
        for j in range(rows * cols):
            rj, cj = divmod(j, cols)
            assert d2[i, j].item() == (ri - rj) ** 2 + (ci - cj) ** 2
            assert adj8[i, j].item() == (max(abs(ri - rj), abs(ci - cj)) == 1)
            assert adj4[i, j].item() == (abs(ri - rj) + abs(ci - cj) == 1)
    # corner 0 has 3 eight-neighbours and 2 four-neighbours; an inner neuron (5) has 8 and 4
    assert adj8[0].sum().item() == 3 and adj8[5].sum().item() == 8
    assert adj4[0].sum().item() == 2 and adj4[5].sum().item() == 4


# ---------------------------------------------------------------------------------------------------------
# distances and winners

# A = 2 maps with different prototypes, N = 3, D = 2, M = 2 inputs each; winners chosen by hand.
W_HAND = [[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], [[2.0, 2.0], [0.0, 0.0], [1.0, 1.0]]]
X_HAND = [[[0.9, 0.1], [0.1, 0.2]], [[1.1, 0.9], [-1.0, 0.0]]]
WIN_HAND = [[1, 0], [2, 1]]
SECOND_HAND = [[0, 2], [0, 2]]


def test_sq_distances_and_winners_hand_case():
    x, w = torch.tensor(X_HAND), torch.tensor(W_HAND)  # [2, 2, 2], [2, 3, 2]
    d = sq_distances(x, w)  # [2, 2, 3]
    for a in range(2):
        for m in range(2):
            for n in range(3):
                assert d[a, m, n].item() == pytest.approx(py_sq_dist(X_HAND[a][m], W_HAND[a][n]), abs=1e-6)
    idx, dist = winners(x, w)  # [2, 2], [2, 2]
    assert idx.dtype == torch.long and idx.tolist() == WIN_HAND
    for a in range(2):
        for m in range(2):
            assert dist[a, m].item() == pytest.approx(py_sq_dist(X_HAND[a][m], W_HAND[a][WIN_HAND[a][m]]), abs=1e-6)
    idx2, dist2 = two_winners(x, w)  # [2, 2, 2], [2, 2, 2]
    assert idx2[..., 0].tolist() == WIN_HAND and idx2[..., 1].tolist() == SECOND_HAND
    assert torch.allclose(dist2[..., 0], dist)


def test_distances_random_against_float64_loop():
    g = torch.Generator().manual_seed(0)
    x = torch.randn(3, 7, 4, generator=g)  # [A, M, D]
    w = torch.randn(3, 5, 4, generator=g)  # [A, N, D]
    d = sq_distances(x, w)  # [3, 7, 5]
    xl, wl = x.double().tolist(), w.double().tolist()
    for a in range(3):
        for m in range(7):
            row = [py_sq_dist(xl[a][m], wl[a][n]) for n in range(5)]
            assert d[a, m].tolist() == pytest.approx(row, abs=1e-5)
            order = sorted(range(5), key=lambda n, row=row: row[n])
            assert winners(x, w)[0][a, m].item() == py_argmin(row)
            assert two_winners(x, w)[0][a, m].tolist() == order[:2]
    # precomputed ||w||^2 and chunked search give the same answers
    w_sq = (w * w).sum(-1)  # [3, 5]
    assert torch.equal(sq_distances(x, w, w_sq), d)
    i1, v1 = winners(x, w)
    i2, v2 = winners(x, w, w_sq, chunk=2)
    assert torch.equal(i1, i2) and torch.equal(v1, v2)
    j1, u1 = two_winners(x, w)
    j2, u2 = two_winners(x, w, chunk=3)
    assert torch.equal(j1, j2) and torch.equal(u1, u2)


def test_winner_ties_go_to_lowest_index_and_distances_clamped():
    w = torch.tensor([[[1.0, 1.0], [0.0, 0.0], [0.0, 0.0], [1.0, 1.0]]])  # [1, 4, 2] duplicates
    x = torch.tensor([[[0.0, 0.0], [1.0, 1.0], [0.5, 0.5]]])  # [1, 3, 2]; last one ties all four
    idx, dist = winners(x, w)  # [1, 3]
    assert idx.tolist() == [[1, 0, 0]]
    assert (dist >= 0).all()
    big = torch.full((1, 1, 3), 1000.0)  # [1, 1, 3]
    assert (sq_distances(big, big + 1e-4) >= 0).all()  # cancellation never goes negative


# ---------------------------------------------------------------------------------------------------------
# neighbourhoods


@pytest.mark.parametrize("kind", ["gaussian", "bubble", "mexican_hat"])
def test_neighbourhood_functions_match_formula(kind):
    fn = {"gaussian": gaussian, "bubble": bubble, "mexican_hat": mexican_hat}[kind]
    assert NEIGHBOURHOODS[kind] is fn
    d2 = torch.tensor([0.0, 1.0, 2.0, 4.0, 5.0, 9.0])  # [6]
    for sigma in (0.7, 1.5, 2.0):
        got = fn(d2, sigma)  # [6]
        assert got[0].item() == 1.0
        assert got.tolist() == pytest.approx([py_h(kind, v, sigma) for v in d2.tolist()], abs=1e-6)
    assert NEIGHBOURHOODS["bubble"](torch.tensor([4.0, 4.01]), 2.0).tolist() == [1.0, 0.0]


@pytest.mark.parametrize("kind", ["gaussian", "bubble", "mexican_hat"])
def test_neighbourhood_per_map_and_per_sample_sigma(kind):
    rows, cols = 2, 3
    d2 = grid_sq_dists(grid_coords(rows, cols))  # [6, 6]
    win = torch.tensor([[0, 4, 5], [2, 2, 3]])  # [A=2, M=3]
    s_map = [0.8, 1.7]
    s_smp = [[0.5, 1.0, 2.0], [1.5, 0.9, 3.0]]
    cases = {
        "float": (1.3, lambda a, m: 1.3),
        "per_map": (torch.tensor(s_map), lambda a, m: s_map[a]),
        "per_sample": (torch.tensor(s_smp), lambda a, m: s_smp[a][m]),
    }
    for sigma, s_of in cases.values():
        h = neighbourhood(kind, d2, win, sigma)  # [2, 3, 6]
        assert h.shape == (2, 3, 6)
        for a in range(2):
            for m in range(3):
                c = win[a, m].item()
                rc, cc = divmod(c, cols)
                want = []
                for i in range(rows * cols):
                    ri, ci = divmod(i, cols)
                    want.append(py_h(kind, (ri - rc) ** 2 + (ci - cc) ** 2, s_of(a, m)))
                assert h[a, m].tolist() == pytest.approx(want, abs=1e-6)


def test_neighbourhood_unknown_name_lists_valid_names():
    d2 = grid_sq_dists(grid_coords(2, 2))  # [4, 4]
    with pytest.raises(ValueError, match="gaussian"):
        neighbourhood("triangle", d2, torch.zeros(1, 1, dtype=torch.long), 1.0)
    with pytest.raises(ValueError):
        neighbourhood("gaussian", d2, torch.zeros(2, 3, dtype=torch.long), torch.ones(3))  # wrong A


# ---------------------------------------------------------------------------------------------------------
# schedules


def py_schedule(kind: str, s: float, e: float, t: float, T: float) -> float:
    f = 0.0 if T <= 0 else min(max(t / T, 0.0), 1.0)
    if kind == "linear":
        return s + (e - s) * f
    if kind == "exponential":
        return s * (e / s) ** f
    return s / (1 + (s / e - 1) * f)


@pytest.mark.parametrize("kind", ["linear", "exponential", "inverse"])
def test_schedules_hit_start_and_end(kind):
    assert kind in SCHEDULES
    s, e, T = 5.0, 0.5, 9
    assert decay(kind, s, e, 0, T) == s
    assert decay(kind, s, e, T, T) == e
    for t in range(T + 1):
        assert decay(kind, s, e, t, T) == pytest.approx(py_schedule(kind, s, e, t, T), rel=1e-12)
    assert decay(kind, s, e, T + 5, T) == e  # stays at end past T
    assert decay(kind, s, e, 3, 0) == s  # T <= 0: no decay
    assert isinstance(decay(kind, s, e, 3, T), float)
    # per-agent tensors [A] and tensor steps broadcast; endpoints exact in float32
    st = torch.tensor([5.0, 2.0, 0.3])  # [A]
    en = torch.tensor([0.5, 0.01, 0.3])  # [A]
    assert torch.equal(decay(kind, st, en, 0, T), st)
    assert torch.equal(decay(kind, st, en, T, T), en)
    mid = decay(kind, st, en, 4, T)  # [A]
    assert mid.tolist() == pytest.approx(
        [py_schedule(kind, a, b, 4, T) for a, b in zip(st.tolist(), en.tolist(), strict=True)], rel=1e-5
    )
    steps = torch.arange(T + 1)  # [T+1]
    grid = decay(kind, st.unsqueeze(-1), en.unsqueeze(-1), steps.unsqueeze(0), T)  # [A, T+1]
    assert grid.shape == (3, T + 1) and grid.dtype == torch.float32
    assert torch.equal(grid[:, 0], st) and torch.equal(grid[:, -1], en)
    assert torch.equal(decay(kind, s, e, torch.tensor([0, 3]), 0), torch.tensor([s, s]))


def test_schedules_unknown_name():
    with pytest.raises(ValueError, match="linear"):
        decay("cosine", 1.0, 0.1, 0, 10)


# ---------------------------------------------------------------------------------------------------------
# initialisation


def test_uniform_init_box_and_per_agent_independence():
    seeds = torch.tensor([3, 11, 12345678901], dtype=torch.int64)  # [A]
    low = torch.tensor([[0.0, -1.0], [2.0, 2.0], [-5.0, 0.0]])  # [A, D]
    high = torch.tensor([[1.0, 1.0], [3.0, 2.5], [5.0, 0.1]])  # [A, D]
    w = uniform_init(seeds, 7, low, high)  # [3, 7, 2]
    assert w.shape == (3, 7, 2) and w.dtype == torch.float32
    assert (w >= low.unsqueeze(1)).all() and (w < high.unsqueeze(1)).all()
    u = rng.uniform(seeds, rng.STREAM_SOM_INIT, 0, (7, 2))  # [3, 7, 2]
    assert torch.allclose(w, low.unsqueeze(1) + (high - low).unsqueeze(1) * u)
    for a in range(3):  # agent a alone gets the same codebook
        solo = uniform_init(seeds[a : a + 1], 7, low[a], high[a])  # [1, 7, 2]
        assert torch.equal(solo[0], w[a])
    shared = uniform_init(seeds, 4, torch.zeros(2), torch.ones(2))  # [3, 4, 2]
    assert not torch.equal(shared[0], shared[1])
    assert torch.equal(shared, uniform_init(seeds, 4, torch.zeros(2), torch.ones(2)))


def test_sample_init_draws_distinct_data_rows():
    seeds = torch.tensor([0, 1], dtype=torch.int64)  # [A]
    x = torch.arange(2 * 10 * 3, dtype=torch.float32).view(2, 10, 3)  # [A, M, D], all rows distinct
    w = sample_init(seeds, x, 6)  # [2, 6, 3]
    for a in range(2):
        rows = [tuple(r) for r in x[a].tolist()]
        got = [tuple(r) for r in w[a].tolist()]
        assert all(r in rows for r in got) and len(set(got)) == 6
        assert torch.equal(sample_init(seeds[a : a + 1], x[a : a + 1], 6)[0], w[a])
    mask = torch.zeros(2, 10, dtype=torch.bool)  # [A, M]
    mask[:, 2:5] = True
    wm = sample_init(seeds, x, 5, mask)  # [2, 5, 3]; more prototypes than valid rows: cycles
    for a in range(2):
        valid = [tuple(r) for r in x[a, 2:5].tolist()]
        got = [tuple(r) for r in wm[a].tolist()]
        assert all(r in valid for r in got) and set(got) == set(valid)
    assert torch.equal(w, sample_init(seeds, x, 6))
