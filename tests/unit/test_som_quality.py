"""Oracle tests for somtd.som.quality: quantization error, topographic error, U-matrix, neighbour spacing."""

from __future__ import annotations

import math

import pytest
import torch

from somtd.som import (
    grid_coords,
    mean_neighbour_spacing,
    neighbour_pairs,
    quantization_error,
    topographic_error,
    u_matrix,
)


def py_dist(u: list[float], v: list[float]) -> float:
    return math.sqrt(sum((a - b) ** 2 for a, b in zip(u, v, strict=True)))


def _rand(shape, seed):
    return torch.rand(*shape, generator=torch.Generator().manual_seed(seed))


def test_quantization_and_topographic_error_hand_case():
    # 1x3 grid, a chain 0 - 1 - 2 (0 and 2 are not neighbours). Map 0 has prototypes at x = 0, 1, 5: every
    # input's two best units are neighbours (0.4 -> 0, 1; 2.9 -> 1 (d 1.9), 2 (d 2.1); 0.6 -> 1, 0).
    # Map 1 has them at 0, 5, 1: 0.4 -> 0, 2 (error); 2.9 -> 2, 1 (fine); 0.6 -> 2, 0 (error).
    coords = grid_coords(1, 3)  # [3, 2]
    w = torch.tensor([[[0.0], [1.0], [5.0]], [[0.0], [5.0], [1.0]]])  # [2, 3, 1]
    x = torch.tensor([[[0.4], [2.9], [0.6]], [[0.4], [2.9], [0.6]]])  # [2, 3, 1]
    qe = quantization_error(x, w)  # [2]
    assert qe.tolist() == pytest.approx([(0.4 + 1.9 + 0.4) / 3] * 2, abs=1e-6)
    te = topographic_error(x, w, coords)  # [2]
    assert te.tolist() == pytest.approx([0.0, 2 / 3], abs=1e-6)
    mask = torch.tensor([[True, True, False], [False, True, False]])  # [2, 3]
    assert quantization_error(x, w, mask).tolist() == pytest.approx([(0.4 + 1.9) / 2, 1.9], abs=1e-6)
    assert topographic_error(x, w, coords, mask).tolist() == pytest.approx([0.0, 0.0], abs=1e-6)


def test_quality_random_against_loops():
    rows, cols = 3, 4
    coords = grid_coords(rows, cols)  # [12, 2]
    w = _rand((2, 12, 3), 0)  # [A, N, D]
    x = _rand((2, 20, 3), 1)  # [A, M, D]
    qe = quantization_error(x, w)  # [2]
    te = topographic_error(x, w, coords)  # [2]
    wl, xl = w.double().tolist(), x.double().tolist()
    for a in range(2):
        total, errors = 0.0, 0
        for xm in xl[a]:
            d = sorted((py_dist(xm, wi), i) for i, wi in enumerate(wl[a]))
            total += d[0][0]
            (r0, c0), (r1, c1) = divmod(d[0][1], cols), divmod(d[1][1], cols)
            errors += max(abs(r0 - r1), abs(c0 - c1)) != 1
        assert qe[a].item() == pytest.approx(total / 20, abs=1e-6)
        assert te[a].item() == pytest.approx(errors / 20, abs=1e-6)


def test_u_matrix_and_spacing_against_loops():
    rows, cols = 3, 4
    coords = grid_coords(rows, cols)  # [12, 2]
    w = _rand((2, 12, 2), 2)  # [A, N, D]
    um = u_matrix(w, rows, cols)  # [2, 3, 4]
    sp = mean_neighbour_spacing(w, coords)  # [2]
    wl = w.double().tolist()
    for a in range(2):
        pair_d = []
        for r in range(rows):
            for c in range(cols):
                ds = []
                for dr in (-1, 0, 1):
                    for dc in (-1, 0, 1):
                        rr, cc = r + dr, c + dc
                        if (dr, dc) != (0, 0) and 0 <= rr < rows and 0 <= cc < cols:
                            ds.append(py_dist(wl[a][r * cols + c], wl[a][rr * cols + cc]))
                assert um[a, r, c].item() == pytest.approx(sum(ds) / len(ds), abs=1e-6)
                if c + 1 < cols:
                    pair_d.append(py_dist(wl[a][r * cols + c], wl[a][r * cols + c + 1]))
                if r + 1 < rows:
                    pair_d.append(py_dist(wl[a][r * cols + c], wl[a][(r + 1) * cols + c]))
        assert len(pair_d) == 17  # 3 * 3 horizontal + 2 * 4 vertical pairs, each once
        assert sp[a].item() == pytest.approx(sum(pair_d) / len(pair_d), abs=1e-6)
    pairs = neighbour_pairs(coords)  # [17, 2]
    assert pairs.shape == (17, 2)
    assert torch.equal(mean_neighbour_spacing(w, coords, pairs), sp)
    # a regular unit lattice has spacing exactly 1 and a flat U-matrix
    lattice = coords.unsqueeze(0)  # [1, 12, 2]
    assert mean_neighbour_spacing(lattice, coords).item() == pytest.approx(1.0)
    assert u_matrix(lattice, rows, cols)[0, 1, 1].item() == pytest.approx((4 + 4 * math.sqrt(2)) / 8)
    assert mean_neighbour_spacing(w[:, :1], grid_coords(1, 1)).tolist() == [0.0, 0.0]
