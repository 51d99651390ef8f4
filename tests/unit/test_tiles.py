"""Tile coding: the active tiles equal a plain-Python tile coder written from the book; V and Q updates."""

from __future__ import annotations

import math

import pytest
import torch

from somtd.values.tiles import TileCoder, TileQ, TileValue, tuple_hash


def book_tiles(x: list[float], tilings: int, per_dim: int) -> list[tuple[int, ...]]:
    """Sutton & Barto (2018) 9.5.4 / tiles3: tiling t is offset by t * (1, 3, 5, ...) / T tile widths.

    ``floats = per_dim * x``; q = floor(f * T); coordinate of tiling t in dimension i = (q_i + t (2i + 1)) // T,
    the tuple led by the tiling number, as tiles3 hashes it.
    """
    q = [math.floor(per_dim * xi * tilings) for xi in x]
    out = []
    for t in range(tilings):
        coords = [t]
        b = t
        for qi in q:
            coords.append((qi + b) // tilings)
            b += 2 * t
        out.append(tuple(coords))
    return out


POINTS = [[0.0, 0.0], [1.0, 1.0], [0.3, 0.7], [0.5, 0.5], [0.123, 0.987], [0.0625, 0.06249], [0.9999, 0.0001]]


@pytest.mark.parametrize("tilings,per_dim", [(8, 8), (4, 3), (1, 5)])
def test_coordinates_equal_the_book(tilings: int, per_dim: int) -> None:
    coder = TileCoder(2, tilings, per_dim, 1 << 20)
    got = coder.coordinates(torch.tensor(POINTS, dtype=torch.float32).double())  # [P, T, 3]
    for p, x in enumerate(POINTS):
        assert [tuple(r) for r in got[p].tolist()] == book_tiles(x, tilings, per_dim)


def test_dense_indices_are_distinct_per_tuple_and_hashed_ones_are_tiles3s() -> None:
    x = torch.rand(200, 3, generator=torch.Generator().manual_seed(0))  # [200, 3]
    dense = TileCoder(3, 4, 4, 1 << 20)
    assert not dense.hashed
    idx, coords = dense.active(x), dense.coordinates(x)  # [200, 4], [200, 4, 4]
    pairs = {}
    for i, c in zip(idx.flatten().tolist(), coords.reshape(-1, 4).tolist(), strict=True):
        assert pairs.setdefault(i, tuple(c)) == tuple(c)  # one index per coordinate tuple
    assert len(set(pairs.values())) == len(pairs)
    hashed = TileCoder(3, 4, 4, 97)
    assert hashed.hashed
    want = [[hash(tuple(t)) % 97 for t in book_tiles(r, 4, 4)] for r in x.double().tolist()]
    assert hashed.active(x).tolist() == want


def test_tuple_hash_is_pythons() -> None:
    rows = torch.randint(0, 1 << 20, (500, 4), generator=torch.Generator().manual_seed(1))  # [500, 4]
    assert tuple_hash(rows).tolist() == [hash(tuple(r)) for r in rows.tolist()]


def test_book_mountain_car_grid_fits_4096() -> None:
    coder = TileCoder(2, 8, 8, 4096)
    assert (coder.ranges, coder.grid, coder.hashed) == ([9, 11], 792, False)


def test_value_update_moves_v_by_alpha_times_error() -> None:
    coder = TileCoder(2, 8, 8, 4096)
    v = TileValue(coder, torch.zeros(2), torch.tensor([0.5, 1.0]))
    obs = torch.tensor([[[0.3, 0.4]], [[0.3, 0.4]]])  # [2, 1, 2]
    err = v.update(obs, torch.full((2, 1), -2.0), torch.ones(2, 1, dtype=torch.bool))  # [2, 1]
    assert err.tolist() == [[-2.0], [-2.0]]
    torch.testing.assert_close(v.value(obs), torch.tensor([[-1.0], [-2.0]]))
    assert v.num_parameters() == 792


def test_q_update_touches_only_the_taken_action() -> None:
    coder = TileCoder(2, 4, 4, 4096)
    q = TileQ(coder, 3, torch.full((1,), -1.0), torch.tensor([1.0]))
    obs = torch.tensor([[[0.2, 0.9]]])  # [1, 1, 2]
    torch.testing.assert_close(q.q_values(obs), torch.full((1, 1, 3), -1.0))
    q.update_q(obs, torch.tensor([[2]]), torch.tensor([[3.0]]), torch.ones(1, 1, dtype=torch.bool))
    torch.testing.assert_close(q.q_values(obs), torch.tensor([[[-1.0, -1.0, 3.0]]]))
    mask = torch.zeros(1, 1, dtype=torch.bool)
    assert q.update_q(obs, torch.tensor([[0]]), torch.tensor([[9.0]]), mask).item() == 0.0
    torch.testing.assert_close(q.value(obs), torch.tensor([[3.0]]))
