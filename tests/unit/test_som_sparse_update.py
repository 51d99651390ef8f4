"""Oracle tests of the sparse refinement update (``somtd.som.sparse_update``): it equals the dense
``normalised_update`` bit for bit.

Random small maps and populations, several sigmas (the paper's 0.1, where a winner moves itself and its 4
neighbours, wider ones, and one where every neuron is above the ``_H_TINY`` cut, forced through the sparse path),
masked samples, per-agent tables, signed zeros; and ``SomValueMap.update`` with the sparse path against the same
map with it switched off, over several steps of 256 envs.
"""

from __future__ import annotations

import pytest
import torch

import somtd.values.som_value as som_value
from somtd.som import grid_coords, grid_sq_dists
from somtd.som.sparse_update import sparse_refine
from somtd.som.update import _H_TINY
from somtd.values.base import normalised_update

AVX512 = torch.backends.cpu.get_cpu_capability() == "AVX512"


def _bits(t: torch.Tensor) -> torch.Tensor:
    """The float32 bit patterns of t (so -0.0 != +0.0 and equal NaNs compare equal)."""
    return t.contiguous().view(torch.int32)  # [*]


def _table(rows: int, cols: int, sigmas: list[float]) -> torch.Tensor:
    """Gaussian neighbourhood rows cut at _H_TINY, one table per sigma: [U, N, N]."""
    gd = grid_sq_dists(grid_coords(rows, cols))  # [N, N]
    sig = torch.tensor(sigmas).view(-1, 1, 1)  # [U, 1, 1]
    tab = torch.exp(-gd.unsqueeze(0) / (2 * sig * sig))  # [U, N, N]
    return tab.masked_fill(tab.abs() < _H_TINY, 0.0)  # [U, N, N]


def _case(a: int, rows: int, cols: int, d: int, m: int, sigmas: list[float], seed: int):
    """Random prototypes, samples, winners, mask and steps on a rows x cols grid."""
    g = torch.Generator().manual_seed(seed)
    n = rows * cols
    tab = _table(rows, cols, sigmas)  # [U, N, N]
    tidx = torch.randint(len(sigmas), (a,), generator=g)  # [A]
    c = torch.randint(n, (a, m), generator=g)  # [A, M]
    mask = torch.rand(a, m, generator=g) < 0.8  # [A, M]
    x = torch.randn(a, m, d, generator=g) * 2  # [A, M, D]
    w = torch.randn(a, n, d, generator=g)  # [A, N, D]
    step = torch.rand(a, generator=g)  # [A]
    return tab, tidx, c, mask, x, w, step


def _dense(tab, tidx, c, mask, x, w, step) -> torch.Tensor:  # noqa: ANN001
    """Today's dense update: w + normalised_update over the [A, M, N] kernel rows."""
    h = tab[tidx.view(-1, 1), c] * mask.to(torch.float32).unsqueeze(-1)  # [A, M, N]
    return w + normalised_update(h, x, w, step)  # [A, N, D]


@pytest.mark.parametrize(
    ("a", "rows", "cols", "d", "m", "sigmas"),
    [
        (1, 30, 30, 8, 256, [0.1]),  # the Khepera loop: winner and 4 neighbours above the cut
        (1, 30, 30, 8, 256, [0.5]),
        (2, 30, 30, 8, 256, [0.1, 0.7]),  # per-agent tables
        (1, 30, 30, 8, 16, [0.1]),
        (1, 30, 30, 8, 1, [0.1]),
        (3, 8, 8, 8, 40, [0.3]),
        (3, 8, 8, 2, 300, [0.2, 0.7]),  # more samples than one 256-row cascade block
        (2, 16, 8, 4, 100, [0.2, 1.0]),
        (1, 5, 5, 3, 64, [0.4]),
        (1, 30, 30, 16, 256, [0.1]),
        (1, 8, 8, 8, 200, [50.0]),  # every neuron above the cut
        (2, 5, 5, 2, 30, [100.0]),  # every neuron above the cut
    ],
)
@pytest.mark.parametrize("seed", [0, 1])
def test_sparse_equals_dense_bit_for_bit(a, rows, cols, d, m, sigmas, seed):  # noqa: ANN001, PLR0913
    tab, tidx, c, mask, x, w, step = _case(a, rows, cols, d, m, sigmas, seed)
    want = _dense(tab, tidx, c, mask, x, w, step)  # [A, N, D]
    got = w.clone()  # [A, N, D]
    used = sparse_refine(got, x, tab, tidx, c, mask, step, normalised_update, max_density=1.0)
    if AVX512:
        assert used, "the sparse path should serve these sizes on this CPU (probe failed)"
    if used:
        assert torch.equal(_bits(got), _bits(want))
    else:
        assert torch.equal(_bits(got), _bits(w))  # left alone for the caller's dense update


def test_every_neuron_above_the_cut_really_is():
    tab = _table(8, 8, [50.0])  # [1, N, N]
    assert bool((tab > 0).all())


def test_untouched_negative_zero_becomes_positive_as_dense():
    # the dense update adds +0 to a neuron no sample reaches, which turns -0.0 into +0.0; so must the sparse one
    tab, tidx, c, mask, x, w, step = _case(1, 30, 30, 8, 256, [0.1], 3)
    w[0, :, 0] = -0.0  # [N]
    want = _dense(tab, tidx, c, mask, x, w, step)  # [A, N, D]
    got = w.clone()  # [A, N, D]
    if not sparse_refine(got, x, tab, tidx, c, mask, step, normalised_update):
        pytest.skip("sparse path not available at this size on this CPU")
    assert bool((_bits(want[0, :, 0]) == 0).any())  # some untouched neurons exist
    assert torch.equal(_bits(got), _bits(want))


def test_dense_table_and_float64_fall_back():
    tab, tidx, c, mask, x, w, step = _case(1, 8, 8, 4, 50, [50.0], 4)
    got = w.clone()  # [A, N, D]
    assert not sparse_refine(got, x, tab, tidx, c, mask, step, normalised_update)  # dense table: dense is faster
    assert torch.equal(_bits(got), _bits(w))
    w64 = w.double()  # [A, N, D]
    assert not sparse_refine(w64, x.double(), tab.double(), tidx, c, mask, step.double(), normalised_update)


def _value_map(readout: str, sigma: float) -> som_value.SomValueMap:
    g = torch.Generator().manual_seed(5)
    w = torch.rand(1, 900, 8, generator=g)  # [A, N, D]
    one = torch.ones(1)  # [A]
    return som_value.SomValueMap(
        w, 30, 30, value_init=0 * one, sigma=sigma * one, eta=0.1 * one, eta2=0.5 * one, refine=True, readout=readout
    )


@pytest.mark.parametrize(("readout", "sigma"), [("winner", 0.1), ("winner", 0.6), ("soft", 0.1)])
def test_value_map_update_equals_dense(monkeypatch, readout, sigma):  # noqa: ANN001
    g = torch.Generator().manual_seed(6)
    steps = [
        (torch.rand(1, 256, 8, generator=g), torch.randn(1, 256, generator=g), torch.rand(1, 256, generator=g) < 0.9)
        for _ in range(4)
    ]  # 4 x ([A, E, D], [A, E], [A, E])
    calls = []

    def counted(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        calls.append(sparse_refine(*args, **kwargs))
        return calls[-1]

    sparse, dense = _value_map(readout, sigma), _value_map(readout, sigma)
    monkeypatch.setattr(som_value, "sparse_refine", counted)
    for obs, target, mask in steps:
        sparse.update(obs, target, mask)
    monkeypatch.setattr(som_value, "sparse_refine", lambda *args, **kwargs: False)
    for obs, target, mask in steps:
        dense.update(obs, target, mask)
    if AVX512:
        assert all(calls) and len(calls) == 4
    assert torch.equal(_bits(sparse.w), _bits(dense.w))
    assert torch.equal(_bits(sparse.v), _bits(dense.v))
    assert not torch.equal(sparse.w, _value_map(readout, sigma).w)  # the prototypes did move
