"""The 512-bit winner search (``somtd/som/_winner_wide.py``) against the unrolled kernels it replaces.

Where it runs (AVX-512F host) it must give the unrolled kernels' indices **and** values bit for bit, every
padded dimension, both dtypes, M not a multiple of the lanes; ties go to the lowest index; a missing CPU feature
or a numba CPU override falls back to the unrolled kernels.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest
import torch

from somtd.som import _winner_wide, kernels, winners

needs_avx512 = pytest.mark.skipif(not _winner_wide.AVAILABLE, reason="the 512-bit path needs AVX-512F")


def _unrolled(x: torch.Tensor, w: torch.Tensor, monkeypatch: pytest.MonkeyPatch) -> tuple[torch.Tensor, torch.Tensor]:
    """``winners`` through the unrolled kernels (the 512-bit path switched off)."""
    with monkeypatch.context() as mp:
        mp.setattr(_winner_wide, "AVAILABLE", False)
        return winners(x, w)  # [A, M], [A, M]


@needs_avx512
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("d", [1, 2, 3, 4, 5, 8, 9, 16])
def test_wide_equals_unrolled_bit_for_bit(d: int, dtype: torch.dtype, monkeypatch: pytest.MonkeyPatch) -> None:
    """Random codebooks, M on both sides of the vector and block sizes, N from 1 up: same indices and values."""
    g = torch.Generator().manual_seed(100 + d)
    for a, m, n in ((1, 5, 1), (2, 17, 3), (3, 40, 65), (1, 129, 900), (2, 8, 257)):
        x = torch.randn(a, m, d, generator=g).to(dtype)  # [A, M, D]
        w = torch.randn(a, n, d, generator=g).to(dtype)  # [A, N, D]
        idx, val = winners(x, w)  # [A, M], [A, M]
        ref_idx, ref_val = _unrolled(x, w, monkeypatch)  # [A, M], [A, M]
        assert torch.equal(idx, ref_idx)
        assert val.dtype == dtype
        np.testing.assert_array_equal(val.numpy().view(np.uint8), ref_val.numpy().view(np.uint8))


@needs_avx512
@pytest.mark.parametrize("d", [2, 7, 16])
def test_wide_exact_ties_go_to_lowest_index(d: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Integer-valued data (exact scores, many ties, duplicated prototypes): the first index of the minimum."""
    rng = np.random.default_rng(d)
    x = rng.integers(0, 3, (2, 37, d)).astype(np.float32)  # [A, M, D]
    w = rng.integers(0, 2, (2, 70, d)).astype(np.float32)  # [A, N, D]
    w[:, 35:] = w[:, :35]  # every prototype twice: the second copy must never win
    idx, _ = winners(torch.from_numpy(x), torch.from_numpy(w))  # [A, M]
    d2 = ((x[:, :, None, :].astype(np.float64) - w[:, None, :, :]) ** 2).sum(-1)  # [A, M, N]
    np.testing.assert_array_equal(idx.numpy(), d2.argmin(-1))
    assert idx.max() < 35
    assert torch.equal(idx, _unrolled(torch.from_numpy(x), torch.from_numpy(w), monkeypatch)[0])


@needs_avx512
def test_wide_serves_every_sample_count_and_precomputed_norms(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every CPU call with D <= SMALL_D takes the 512-bit kernel (a spy sees it), from 0 samples per map on, with
    the unrolled kernels' results; a given w_sq is used as is."""
    g = torch.Generator().manual_seed(3)
    w = torch.rand(2, 30, 8, generator=g)  # [A, N, D]
    calls = []
    real = _winner_wide.winners_torch

    def spy(*args):
        calls.append(args[0].shape[1])
        return real(*args)

    monkeypatch.setattr(_winner_wide, "winners_torch", spy)
    for m in (0, 1, 4, 5):
        x = torch.rand(2, m, 8, generator=g)  # [A, M, D]
        idx, val = winners(x, w)  # [A, M], [A, M]
        assert idx.shape == val.shape == (2, m)
        ref_idx, ref_val = _unrolled(x, w, monkeypatch)  # [A, M], [A, M]
        assert torch.equal(idx, ref_idx) and torch.equal(val, ref_val)
    assert calls == [0, 1, 4, 5]
    x = torch.rand(2, 20, 8, generator=g)  # [A, M, D]
    w_sq = (w * w).sum(-1) + 1.0  # [A, N]  deliberately not ||w||^2
    idx, _ = winners(x, w, w_sq)  # [A, M]
    monkeypatch.setattr(_winner_wide, "AVAILABLE", False)
    assert torch.equal(idx, winners(x, w, w_sq)[0])


def test_available_needs_host_cpu_and_avx512(monkeypatch: pytest.MonkeyPatch) -> None:
    """A numba CPU override (another target) or a host without AVX-512F turns the path off."""
    monkeypatch.setattr(numba.config, "CPU_NAME", "generic")
    assert not _winner_wide.available()
    monkeypatch.setattr(numba.config, "CPU_NAME", None)
    monkeypatch.setattr(_winner_wide.llvm_binding, "get_host_cpu_features", lambda: {"avx2": True})
    assert not _winner_wide.available()
    monkeypatch.setattr(_winner_wide.llvm_binding, "get_host_cpu_features", lambda: {"avx512f": True})
    assert _winner_wide.available() is (numba.config.CPU_FEATURES is None)


def test_fallback_without_avx512_matches_plain_search(monkeypatch: pytest.MonkeyPatch) -> None:
    """With the path off, winners still equals a plain float64 search (the unrolled kernels serve it)."""
    monkeypatch.setattr(_winner_wide, "AVAILABLE", False)
    g = torch.Generator().manual_seed(4)
    x, w = torch.rand(3, 50, 6, generator=g), torch.rand(3, 200, 6, generator=g)  # [A, M, D], [A, N, D]
    plain = ((x.double().unsqueeze(2) - w.double().unsqueeze(1)) ** 2).sum(-1)  # [A, M, N]
    assert torch.equal(winners(x, w)[0], plain.argmin(-1))
    assert kernels.padded_dim(6) == 8


@needs_avx512
def test_wide_nan_sample_stays_in_range(monkeypatch: pytest.MonkeyPatch) -> None:
    """NaN inputs are unsupported, as in the unrolled kernels, but bounded: a NaN sample gets an index in range
    and leaves the other samples of its vector unchanged."""
    g = torch.Generator().manual_seed(5)
    x, w = torch.rand(1, 20, 8, generator=g), torch.rand(1, 50, 8, generator=g)  # [A, M, D], [A, N, D]
    x[0, 3, 2] = float("nan")
    idx, _ = winners(x, w)  # [A, M]
    assert 0 <= int(idx[0, 3]) < 50
    keep = torch.arange(20) != 3  # [M]
    assert torch.equal(idx[:, keep], _unrolled(x, w, monkeypatch)[0][:, keep])
