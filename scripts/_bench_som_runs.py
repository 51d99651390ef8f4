"""The SOM workloads of ``bench_som.py``: the shared measures, the common initial codebook and each implementation's
runner (somtd and the peer libraries, imported here where installed).

Split out of ``bench_som.py`` (the 600-line limit of scripts/, ``tests/unit/test_layers.py``); the script sets the
thread counts before it imports this module (and numpy / torch). ``SKIPPED`` names each missing peer and why,
``PEERS`` holds the imported ones, ``IMPLS`` lists the rows the workload tables compare.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from somtd import som as S

SKIPPED: dict[str, str] = {}


def _try_import():
    """Import the peers; record a reason for each one that is missing."""
    peers = {}
    try:
        from minisom import MiniSom

        peers["minisom"] = MiniSom
    except Exception as e:  # noqa: BLE001
        SKIPPED["MiniSom"] = f"import failed: {e!r}"
    try:
        import contextlib
        import io

        with contextlib.redirect_stdout(io.StringIO()):  # xpysom prints a CuPy warning on import
            from xpysom import XPySom
        peers["xpysom"] = XPySom
    except Exception as e:  # noqa: BLE001
        SKIPPED["XPySom"] = f"import failed: {e!r}"
    try:
        from torchsom.core import SOM as TorchSOM

        peers["torchsom"] = TorchSOM
    except Exception as e:  # noqa: BLE001
        SKIPPED["torchsom"] = f"import failed: {e!r}"
    try:
        import somoclu

        if not hasattr(somoclu, "Somoclu"):
            raise ImportError("no Somoclu class")
        peers["somoclu"] = somoclu
    except Exception as e:  # noqa: BLE001
        SKIPPED["somoclu"] = (
            "not installed: `pip install somoclu` fails to build (setup needs numpy at build time; with "
            f"--no-build-isolation it builds a wheel without the compiled library) ({type(e).__name__})"
        )
    return peers


PEERS = _try_import()


# ---------------------------------------------------------------------------------------------------------
# shared helpers


def qe_te(x: np.ndarray, w: np.ndarray, rows: int, cols: int) -> tuple[float, float]:
    """QE (mean Euclidean distance to the BMU) and TE (fraction of samples whose best and second-best units
    are not 8-neighbours), in numpy float64 from the final weights, identical for every implementation."""
    x = np.asarray(x, dtype=np.float64).reshape(len(x), -1)  # [M, D]
    w = np.asarray(w, dtype=np.float64).reshape(rows * cols, -1)  # [N, D]
    r, c = np.divmod(np.arange(rows * cols), cols)  # [N] grid row, [N] grid column
    qe_sum, te_n = 0.0, 0
    for s in range(0, len(x), 512):
        d2 = ((x[s : s + 512, None, :] - w[None, :, :]) ** 2).sum(-1)  # [m, N]
        best = d2.argmin(1)  # [m]
        rng = np.arange(len(best))  # [m]
        qe_sum += np.sqrt(d2[rng, best]).sum()  # scalar from [m]
        d2[rng, best] = np.inf  # [m, N]: the BMU masked out
        second = d2.argmin(1)  # [m]
        cheb = np.maximum(np.abs(r[best] - r[second]), np.abs(c[best] - c[second]))  # [m]
        te_n += int((cheb != 1).sum())  # scalar from [m]
    return qe_sum / len(x), te_n / len(x)


def lin(start: float, end: float, t: float, T: float) -> float:
    """The linear schedule used by every implementation: start at t = 0, end at t = T."""
    return start if T <= 0 else start + (end - start) * min(t / T, 1.0)


def init_codebook(seed: int, n: int, d: int, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """The shared initial codebook [N, D] (float32 values; peers get them as float64 where they need it)."""
    w = S.uniform_init(
        torch.tensor([seed]),
        n,
        torch.as_tensor(low, dtype=torch.float32),  # [D]
        torch.as_tensor(high, dtype=torch.float32),  # [D]
    )  # [1, N, D]
    return w[0].numpy()  # [N, D]


class Cfg:
    def __init__(self, name, rows, cols, epochs, s0, s1, e0, e1):
        self.name, self.rows, self.cols, self.epochs = name, rows, cols, epochs
        self.s0, self.s1, self.e0, self.e1 = s0, s1, e0, e1

    @property
    def n(self) -> int:
        return self.rows * self.cols


# ---------------------------------------------------------------------------------------------------------
# runners: each returns (final weights [N, D] numpy, training seconds)


def offline_kwargs(cfg: Cfg, mode: str, per: str, seeds: list[int]) -> dict:
    """``somtd.som.train_offline``'s schedule and mode keywords for a workload (linear schedules, ``seeds`` [A])."""
    return dict(
        epochs=cfg.epochs,
        sigma_start=cfg.s0,
        sigma_end=cfg.s1,
        eta_start=cfg.e0,
        eta_end=cfg.e1,
        schedule="linear",
        mode=mode,
        per=per,
        seeds=torch.tensor(seeds),  # [A]
    )


def run_somtd(cfg: Cfg, x: np.ndarray, w0: np.ndarray, seed: int, mode: str, per: str = "epoch"):
    gd2 = S.grid_sq_dists(S.grid_coords(cfg.rows, cfg.cols))  # [N, N]
    xt = torch.as_tensor(x, dtype=torch.float32).unsqueeze(0)  # [1, M, D]
    wt = torch.as_tensor(w0, dtype=torch.float32).unsqueeze(0)  # [1, N, D]
    kw = offline_kwargs(cfg, mode, per, [seed])
    t = time.perf_counter()
    w = S.train_offline(wt, xt, gd2, **kw)
    return w[0].numpy(), time.perf_counter() - t


def run_minisom(cfg: Cfg, x: np.ndarray, w0: np.ndarray, seed: int, mode: str, per: str = "epoch"):
    MiniSom = PEERS["minisom"]
    m = MiniSom(
        cfg.rows,
        cfg.cols,
        x.shape[1],
        sigma=cfg.s0,
        learning_rate=cfg.e0,
        neighborhood_function="gaussian",
        random_seed=seed,
    )
    m._weights = w0.astype(np.float64).reshape(cfg.rows, cfg.cols, -1).copy()  # [rows, cols, D]
    xd = x.astype(np.float64)  # [M, D]
    M, E = len(x), cfg.epochs
    if mode == "batch":
        # train_batch_offline blends w = (1 - lr) w + lr * batch_map(w): lr = 1 is Kohonen's batch map.
        m._learning_rate_decay_function = lambda lr, t, T: 1.0
        m._sigma_decay_function = lambda s, t, T: lin(cfg.s0, cfg.s1, t, T - 1)
        t = time.perf_counter()
        m.train_batch_offline(xd, E)
    else:
        # the same linear decays over MiniSom's (t, T): per epoch t = epoch, T = epochs, the order one shuffle
        # repeated every epoch (MiniSom's choice); per sample t = iteration, T = epochs * M, the order a shuffle of
        # the multiset of epochs copies
        m._learning_rate_decay_function = lambda lr, t, T: lin(cfg.e0, cfg.e1, t, T - 1)
        m._sigma_decay_function = lambda s, t, T: lin(cfg.s0, cfg.s1, t, T - 1)
        per_epoch = per == "epoch"
        t = time.perf_counter()
        m.train(xd, E if per_epoch else E * M, random_order=True, use_epochs=per_epoch)
    return m.get_weights().reshape(cfg.n, -1), time.perf_counter() - t  # [N, D]


def run_xpysom(cfg: Cfg, x: np.ndarray, w0: np.ndarray, seed: int, mode: str = "batch", per: str = "epoch"):
    XPySom = PEERS["xpysom"]
    # decay 'linear' is v0 + (vN - v0) * t / (epochs - 1): the same schedule; std_coeff = 1 makes its Gaussian
    # exp(-d2 / (2 (std_coeff sigma)^2)) the same width. xp=numpy (no CuPy); eta cancels in its batch map.
    m = XPySom(
        cfg.rows,
        cfg.cols,
        x.shape[1],
        sigma=cfg.s0,
        sigmaN=cfg.s1,
        learning_rate=cfg.e0,
        learning_rateN=cfg.e1,
        decay_function="linear",
        neighborhood_function="gaussian",
        std_coeff=1.0,
        random_seed=seed,
        xp=np,
    )
    m._weights = w0.astype(np.float32).reshape(cfg.rows, cfg.cols, -1).copy()  # [rows, cols, D]
    t = time.perf_counter()
    m.train(x.astype(np.float32), cfg.epochs)  # x [M, D]
    return np.asarray(m._weights).reshape(cfg.n, -1), time.perf_counter() - t  # [N, D]


def run_torchsom(cfg: Cfg, x: np.ndarray, w0: np.ndarray, seed: int, mode: str = "online", per: str = "epoch"):
    TorchSOM = PEERS["torchsom"]
    # batch_size=1 makes its mini-batch rule w += lr/B sum_b h_b (x_b - w) the online rule (eq. 3). Its fit()
    # also computes QE and TE of every batch (library behaviour, included in the time). Schedules: its
    # precomputed per-epoch tensors are replaced by the linear ones.
    m = TorchSOM(
        x=cfg.rows,
        y=cfg.cols,
        num_features=x.shape[1],
        epochs=cfg.epochs,
        batch_size=1,
        sigma=cfg.s0,
        learning_rate=cfg.e0,
        neighborhood_function="gaussian",
        device="cpu",
        search_backend="torch",
        random_seed=seed,
    )
    T = cfg.epochs - 1
    m.lr_schedule = torch.tensor([lin(cfg.e0, cfg.e1, e, T) for e in range(cfg.epochs)])  # [epochs]
    m.sigma_schedule = torch.tensor([lin(cfg.s0, cfg.s1, e, T) for e in range(cfg.epochs)])  # [epochs]
    with torch.no_grad():
        m.weights.data.copy_(torch.as_tensor(w0, dtype=torch.float32).view(cfg.rows, cfg.cols, -1))  # [rows, cols, D]
    torch.manual_seed(seed)
    t = time.perf_counter()
    m.fit(torch.as_tensor(x, dtype=torch.float32), verbose=False)  # x [M, D]
    return m.weights.detach().numpy().reshape(cfg.n, -1), time.perf_counter() - t  # [N, D]


# (label, family, runner, mode, per); family groups the rows that compete (same update rule).
IMPLS = [
    ("somtd online (per-epoch sched.)", "online", run_somtd, "online", "epoch"),
    ("somtd online (per-sample sched.)", "online", run_somtd, "online", "sample"),
    ("somtd batch map", "batch", run_somtd, "batch", "epoch"),
    ("MiniSom online (per-epoch)", "online", run_minisom, "online", "epoch"),
    ("MiniSom online (per-sample)", "online", run_minisom, "online", "sample"),
    ("MiniSom batch (train_batch_offline)", "batch", run_minisom, "batch", "epoch"),
    ("XPySom batch (numpy)", "batch", run_xpysom, "batch", "epoch"),
    ("torchsom online (batch_size=1)", "online", run_torchsom, "online", "epoch"),
]
PEER_OF = {run_minisom: "minisom", run_xpysom: "xpysom", run_torchsom: "torchsom"}


def warm_up():
    """One tiny run of each somtd path so one-time costs (allocator, kernels) are not timed."""
    cfg = Cfg("warm", 5, 5, 2, 2.0, 0.5, 0.5, 0.1)
    x = np.random.default_rng(0).random((300, 3), dtype=np.float32)  # [M, D]
    w0 = init_codebook(0, cfg.n, 3, np.zeros(3), np.ones(3))  # [N, D]
    for mode, per in (("online", "epoch"), ("online", "sample"), ("batch", "epoch")):
        run_somtd(cfg, x, w0, 0, mode, per)
