"""Oracle tests of the fused CPU kernels (``somtd.som.kernels``): each equals a plain implementation.

The online kernel against today's torch loop (``_online_loop_torch``, within 1e-5 relative) and against a plain
per-sample Python loop; the winner kernel against the matmul search and a plain loop. Ties, masked samples,
A > 1 maps with different hyperparameters, every neighbourhood, float64. On CUDA (``gpu`` marker) the public
functions take the torch path and must agree with the CPU kernel.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from somtd.som import grid_coords, grid_sq_dists, kernels, online_epoch, online_step, train_offline, winners
from somtd.som.distance import argmin_scores, w_operand, x_operand
from somtd.som.update import _online_loop_torch


def _rel(a: torch.Tensor, b: torch.Tensor) -> float:
    """Largest relative difference (scaled by max(|b|, 1e-3))."""
    return float(((a - b).abs() / b.abs().clamp_min(1e-3)).max())


def _setup(a: int, rows: int, cols: int, d: int, m: int, seed: int = 0, dtype=torch.float32):
    """Random codebooks [A, N, D], samples [A, M, D] and the grid's squared distances [N, N]."""
    g = torch.Generator().manual_seed(seed)
    w = torch.rand(a, rows * cols, d, generator=g, dtype=torch.float64).to(dtype)  # [A, N, D]
    x = torch.rand(a, m, d, generator=g, dtype=torch.float64).to(dtype)  # [A, M, D]
    return w, x, grid_sq_dists(grid_coords(rows, cols))  # [N, N]


def _plain_online(w, x, gd, sig, eta, fn, keep):
    """The rule written as the paper states it, one sample at a time, float64 numpy (the MiniSom-style oracle)."""
    w = w.astype(np.float64).copy()  # [A, N, D]
    for a in range(w.shape[0]):
        for i in range(x.shape[1]):
            if not keep[a, i]:
                continue
            d2 = ((x[a, i] - w[a]) ** 2).sum(-1)  # [N]
            c = int(np.argmin(d2))
            h = eta[a, i] * fn(gd[c].astype(np.float64), sig[a, i])  # [N]
            h[np.abs(h) < 1e-30] = 0.0
            w[a] += h[:, None] * (x[a, i] - w[a])  # [N, D]
    return w


_FNS = {
    "gaussian": lambda d2, s: np.exp(-d2 / (2 * s * s)),
    "bubble": lambda d2, s: (d2 <= s * s).astype(np.float64),
    "mexican_hat": lambda d2, s: (1 - d2 / (s * s)) * np.exp(-d2 / (2 * s * s)),
}


@pytest.mark.parametrize("m", [200, 20])  # table mode (M >= 128) and the per-sample mode
@pytest.mark.parametrize("nb", ["gaussian", "bubble", "mexican_hat"])
def test_online_kernel_equals_torch_loop(m: int, nb: str) -> None:
    """A = 3 maps with different sigma/eta, a mask: the kernel equals today's torch loop within 1e-5."""
    w, x, gd = _setup(3, 6, 7, 3, m)
    sig = torch.tensor([2.0, 1.0, 0.4])  # [A]
    eta = torch.tensor([0.5, 0.2, 0.05]) if nb != "mexican_hat" else torch.tensor([0.1, 0.05, 0.02])  # [A]
    mask = torch.rand(3, m, generator=torch.Generator().manual_seed(3)) > 0.2  # [A, M]
    got = online_epoch(w, x, gd, sig, eta, nb, mask)  # [A, N, D]
    ref = _online_loop_torch(w, x, gd, sig, eta, nb, mask, allow_table=True)  # [A, N, D]
    assert _rel(got, ref) < 1e-5
    assert not torch.equal(got, w)


@pytest.mark.parametrize("nb", ["gaussian", "bubble", "mexican_hat"])
def test_online_kernel_equals_plain_loop(nb: str) -> None:
    """Per-sample sigma/eta [A, M], float64: the kernel equals the plain per-sample loop."""
    w, x, gd = _setup(2, 4, 5, 2, 40, seed=1, dtype=torch.float64)
    sig = torch.linspace(2.0, 0.5, 40, dtype=torch.float64).expand(2, 40).contiguous()  # [A, M]
    eta = torch.linspace(0.5, 0.01, 40, dtype=torch.float64).expand(2, 40) * torch.tensor([[1.0], [0.3]])  # [A, M]
    keep = np.ones((2, 40), bool)
    keep[1, ::3] = False
    got = online_epoch(w, x, gd, sig, eta, nb, torch.from_numpy(keep))  # [A, N, D]
    ref = _plain_online(w.numpy(), x.numpy(), gd.numpy(), sig.numpy(), eta.numpy(), _FNS[nb], keep)  # [A, N, D]
    np.testing.assert_allclose(got.numpy(), ref, rtol=1e-10, atol=1e-12)


def test_online_kernel_ties_go_to_lowest_index() -> None:
    """Duplicate prototypes: the lowest index wins and moves, as in the torch loop."""
    w = torch.zeros(1, 9, 2)  # [A, N, D]  every prototype equal: neuron 0 wins every sample
    x = torch.tensor([[[1.0, 1.0]]])  # [A, M, D]
    gd = grid_sq_dists(grid_coords(3, 3))  # [N, N]
    got = online_epoch(w, x, gd, 0.3, 0.5)  # [A, N, D]
    ref = _online_loop_torch(w, x, gd, 0.3, 0.5, "gaussian", None, allow_table=True)  # [A, N, D]
    torch.testing.assert_close(got, ref, rtol=1e-5, atol=0.0)  # per-sample mode: exp rounds in float64
    assert got[0, 0].tolist() == [0.5, 0.5]


def test_online_kernel_population_member_equals_solo() -> None:
    """Map k of a population equals its solo run bit for bit (each map is computed alone)."""
    w, x, gd = _setup(5, 5, 5, 3, 150, seed=2)
    sig, eta = torch.tensor([2.0, 1.5, 1.0, 0.7, 0.5]), torch.tensor([0.5, 0.4, 0.3, 0.2, 0.1])  # [A], [A]
    pop = online_epoch(w, x, gd, sig, eta)  # [A, N, D]
    for k in range(5):
        solo = online_epoch(w[k : k + 1], x[k : k + 1], gd, float(sig[k]), float(eta[k]))  # [1, N, D]
        assert torch.equal(pop[k : k + 1], solo)


def test_online_step_is_one_epoch_iteration() -> None:
    """online_step with a mask equals the torch loop's step and leaves masked maps unchanged."""
    w, x, gd = _setup(3, 4, 4, 2, 1, seed=4)
    mask = torch.tensor([True, False, True])  # [A]
    got = online_step(w, x[:, 0], gd, torch.tensor([1.0, 1.0, 0.5]), 0.3, mask=mask)  # [A, N, D]
    ref = _online_loop_torch(w, x, gd, torch.tensor([1.0, 1.0, 0.5]), 0.3, "gaussian", mask.unsqueeze(-1), False)
    assert _rel(got, ref) < 1e-6
    assert torch.equal(got[1], w[1])


def test_train_offline_kernel_matches_torch_over_epochs() -> None:
    """Several shuffled epochs through the kernel stay within 1e-5 of the torch loop (no drift)."""
    w, x, gd = _setup(2, 6, 6, 2, 150, seed=5)
    seeds = torch.tensor([3, 4])  # [A]
    kw = dict(epochs=5, sigma_start=3.0, sigma_end=0.5, eta_start=0.5, eta_end=0.01, seeds=seeds)
    got = train_offline(w, x, gd, **kw)  # [A, N, D]
    import somtd.som.update as upd

    orig = upd._online_loop
    upd._online_loop = _online_loop_torch
    try:
        ref = train_offline(w, x, gd, **kw)  # [A, N, D]
    finally:
        upd._online_loop = orig
    assert _rel(got, ref) < 1e-5


@pytest.mark.parametrize("shape", [(1, 300, 900, 8), (3, 17, 50, 2), (2, 9, 70, 16), (1, 1, 1, 3), (4, 5, 3, 1)])
def test_winner_kernel_equals_matmul_search_and_plain_loop(shape: tuple[int, int, int, int]) -> None:
    """Same indices as the matmul search (and a plain float64 loop), distances within float rounding."""
    a, m, n, d = shape
    g = torch.Generator().manual_seed(7)
    x, w = torch.rand(a, m, d, generator=g), torch.rand(a, n, d, generator=g)  # [A, M, D], [A, N, D]
    idx, dist = winners(x, w)  # [A, M], [A, M]
    ref_idx, _ = argmin_scores(x_operand(x), w_operand(w), values=False)  # [A, M]
    plain = ((x.double().unsqueeze(2) - w.double().unsqueeze(1)) ** 2).sum(-1)  # [A, M, N]
    assert torch.equal(idx, ref_idx)
    assert torch.equal(idx, plain.argmin(-1))
    torch.testing.assert_close(dist.double(), plain.amin(-1), rtol=1e-5, atol=1e-5)


def test_winner_kernel_ties_and_float64() -> None:
    """Exact ties go to the lowest index; float64 codebooks use the same kernel."""
    w = torch.tensor([[[1.0, 0.0], [0.0, 1.0], [1.0, 0.0], [0.0, 1.0]]], dtype=torch.float64)  # [A, N, D]
    x = torch.tensor([[[0.5, 0.5], [1.0, 0.0], [0.0, 1.0], [2.0, 0.0]]], dtype=torch.float64)  # [A, M, D]
    idx, dist = winners(x, w)  # [A, M], [A, M]
    assert idx.tolist() == [[0, 0, 1, 0]]
    assert dist.dtype == torch.float64
    torch.testing.assert_close(dist, torch.tensor([[0.5, 0.0, 0.0, 1.0]], dtype=torch.float64))


def test_winner_kernel_negative_scores_and_large_d_fallback() -> None:
    """Scores ||w||^2 - 2 x.w below zero rank correctly; D above SMALL_D takes the matmul path."""
    g = torch.Generator().manual_seed(8)
    x, w = 5 + torch.rand(2, 30, 4, generator=g), 5 + torch.rand(2, 40, 4, generator=g)  # [A, M, D], [A, N, D]
    idx, _ = winners(x, w)  # [A, M]
    assert torch.equal(idx, torch.cdist(x.double(), w.double()).argmin(-1))
    d = kernels.SMALL_D + 1
    x, w = torch.rand(1, 10, d, generator=g), torch.rand(1, 20, d, generator=g)  # [A, M, D], [A, N, D]
    assert torch.equal(winners(x, w)[0], torch.cdist(x.double(), w.double()).argmin(-1))


def test_winner_kernels_file_is_generated() -> None:
    """The committed unrolled kernels equal the generator's output (edit _winner_gen.py, then rerun it)."""
    from somtd.som import _winner_gen

    assert _winner_gen.TARGET.read_text() == _winner_gen.source()


def _plain_winners(x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """First index of the smallest squared distance, one sample and one neuron at a time (float64)."""
    a, m, _ = x.shape
    out = np.zeros((a, m), dtype=np.int64)  # [A, M]
    for i in range(a):
        for j in range(m):
            best = np.inf
            for k in range(w.shape[1]):
                d2 = float(((x[i, j].astype(np.float64) - w[i, k]) ** 2).sum())
                if d2 < best:
                    best, out[i, j] = d2, k
    return out


@pytest.mark.parametrize("d", list(range(1, kernels.SMALL_D + 1)))
def test_winner_kernel_random_ties_every_dimension(d: int) -> None:
    """Integer-valued data (exact scores, many exact ties) at every D <= SMALL_D, N across the neuron-block
    edges and M not a multiple of the samples in flight: the winner is the plain loop's lowest index."""
    rng = np.random.default_rng(d)
    for n, m in ((1, 3), (63, 5), (64, 6), (65, 7), (129, 9), (257, 2)):
        x = rng.integers(0, 3, (2, m, d)).astype(np.float32)  # [A, M, D]
        w = rng.integers(0, 3, (2, n, d)).astype(np.float32)  # [A, N, D]
        idx, dist = winners(torch.from_numpy(x), torch.from_numpy(w))  # [A, M], [A, M]
        ref = _plain_winners(x, w)  # [A, M]
        np.testing.assert_array_equal(idx.numpy(), ref)
        want = ((x - np.take_along_axis(w, ref[..., None], 1)) ** 2).sum(-1)  # [A, M]
        np.testing.assert_array_equal(dist.numpy(), want)


def test_kernel_thread_count_does_not_change_results() -> None:
    """Two threads (parallel over maps) give the same bits as one."""
    w, x, gd = _setup(4, 5, 5, 3, 140, seed=9)
    prev = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        one = online_epoch(w, x, gd, 1.0, 0.3), winners(x, w)[0]
        torch.set_num_threads(2)
        two = online_epoch(w, x, gd, 1.0, 0.3), winners(x, w)[0]
    finally:
        torch.set_num_threads(prev)
    assert torch.equal(one[0], two[0]) and torch.equal(one[1], two[1])


def test_gpu_path_agrees_with_cpu_kernel(device: str) -> None:
    """On CUDA online_epoch and winners take the torch path; they agree with the CPU kernel."""
    w, x, gd = _setup(3, 6, 6, 3, 160, seed=10)
    cpu = online_epoch(w, x, gd, torch.tensor([2.0, 1.0, 0.5]), 0.3)  # [A, N, D]
    dev = online_epoch(w.to(device), x.to(device), gd.to(device), torch.tensor([2.0, 1.0, 0.5]).to(device), 0.3)
    assert _rel(dev.cpu(), cpu) < 1e-4
    assert torch.equal(winners(x.to(device), w.to(device))[0].cpu(), winners(x, w)[0])
