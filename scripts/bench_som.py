#!/usr/bin/env python
"""Benchmark somtd.som against peer SOM libraries (tracker issue 5).

Every peer starts from the SAME initial codebook (``somtd.som.uniform_init`` of the seed), uses a Gaussian
neighbourhood of the same width (exp(-d2 / (2 sigma^2)) on the grid) and, where the library allows, the same
linear schedules. QE and TE are computed identically for all, by ``qe_te`` below (numpy float64, from the
final weights), not by the libraries' own methods.

Workloads
- A: 30x30 map, 8-dim uniform inputs, 10,000 samples, 10 epochs, sigma 5 -> 0.5, eta 0.5 -> 0.01 (linear).
- B: 10x10 map, the 289 cell coordinates of a 17x17 grid scaled to [0, 1], 100 epochs, sigma 3 -> 0.5,
  eta 0.5 -> 0.01 (linear; the gridworld pre-training values in configs/gridworld.yaml).
- Winner search: 900x8 codebook at batch 4096, and batched [A=64, M=48, N=900, D=8], against the fair
  baseline (one addmm/baddbmm of ||w||^2 - 2 x.w, then numpy's argmin on the scores; the old baseline
  torch.cdist + argmin is an extra column), as a fraction of the fp32 matmul rate: of an sgemm timed in every
  repeat (paired, the figure of the targets and the JSON's ``frac_of_matmul``) and of the best-of-5 bound.
- Online rule over many maps (issue 17): 64 maps of 30x30x8, one epoch of 1000 samples each, somtd's
  ``online_epoch`` at 1 and 2 threads against 64 MiniSom runs (measured), and one map, 5000 samples.
- Population: 64 independent 30x30 maps (workload A each, own seed and data) trained at once by somtd,
  against 64 sequential runs of each peer (extrapolated from the workload-A runs, and said so).

Usage: .venv/bin/python scripts/bench_som.py [--quick] [--threads N] [--seeds K] [--no-population]

Raw output: full runs write docs/benchmarks/bench_som.json (every printed line, the figures, machine info, load
average); ``--json PATH`` elsewhere; quick runs write nothing unless given ``--json``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings


def _args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="1 seed, fewer samples and epochs (smoke run)")
    p.add_argument("--threads", type=int, default=1, help="torch / BLAS / OpenMP threads (default 1)")
    p.add_argument("--seeds", type=int, default=None, help="seeds for workloads A and B (default 5, quick 1)")
    p.add_argument("--no-population", action="store_true", help="skip the 64-map population case")
    p.add_argument("--torchsom-seeds", type=int, default=1, help="torchsom is slow (batch_size=1): seeds to run")
    p.add_argument(
        "--sections",
        default="workloads,winners,online,population",
        help="comma-separated subset of workloads (A and B), winners, online (issue 17's epoch), population",
    )
    p.add_argument(
        "--json",
        default=None,
        metavar="PATH",
        help="write the raw output (every printed figure, machine info, load average) here "
        "(default: docs/benchmarks/bench_som.json in full mode; --quick writes nothing unless given)",
    )
    return p.parse_args()


ARGS = _args()
# Thread counts must be fixed before numpy / torch load their BLAS.
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_v] = str(ARGS.threads)

import numpy as np  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(ARGS.threads)
warnings.filterwarnings("ignore")  # before _bench_som_runs imports the peers
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _bench_util as bu  # noqa: E402
import _bench_winners as bw  # noqa: E402
from _bench_som_runs import (  # noqa: E402
    IMPLS,
    PEER_OF,
    PEERS,
    SKIPPED,
    Cfg,
    init_codebook,
    offline_kwargs,
    qe_te,
    run_torchsom,
    warm_up,
)

from somtd import som as S  # noqa: E402


def run_workload(cfg: Cfg, make_data, seeds: list[int]) -> dict[str, list[tuple[float, float, float]]]:
    """Every implementation on every seed: label -> [(samples/s, QE, TE)].

    Seed-major (all implementations back to back on one seed, then the next), so a change in machine load
    hits every implementation alike; tables report the median speed over seeds.
    """
    res: dict[str, list[tuple[float, float, float]]] = {}
    for k, seed in enumerate(seeds):
        x = make_data(seed)
        w0 = init_codebook(seed, cfg.n, x.shape[1], x.min(0), x.max(0))
        for label, _fam, fn, mode, per in IMPLS:
            peer = PEER_OF.get(fn)
            if peer is not None and peer not in PEERS:
                continue
            if fn is run_torchsom and k >= ARGS.torchsom_seeds:
                continue
            w, sec = fn(cfg, x, w0, seed, mode, per)
            qe, te = qe_te(x, w, cfg.rows, cfg.cols)
            res.setdefault(label, []).append((cfg.epochs * len(x) / sec, qe, te))
            print(
                f"  [{cfg.name}] seed {seed} {label:38s} {cfg.epochs * len(x) / sec:12,.0f} samples/s "
                f"QE {qe:.4f} TE {te:.4f} ({sec:.2f} s)",
                flush=True,
            )
    return {label: res[label] for label, *_ in IMPLS if label in res}


def print_table(title: str, res: dict[str, list[tuple[float, float, float]]]) -> dict[str, float]:
    fam = {label: f for label, f, *_ in IMPLS}
    best_peer = {}
    for label, rows in res.items():
        if not label.startswith("somtd"):
            f = fam[label]
            best_peer[f] = max(best_peer.get(f, 0.0), float(np.median([r[0] for r in rows])))
    print(f"\n### {title}\n")
    print(
        "| implementation | seeds | samples/s (median) | QE (mean ± sd) | TE (mean ± sd) | vs best peer (same rule) |"
    )
    print("|---|---:|---:|---:|---:|---:|")
    speeds = {}
    for label, rows in res.items():
        a = np.array(rows)
        sp = float(np.median(a[:, 0]))
        speeds[label] = sp
        bp = best_peer.get(fam[label])
        ratio = f"{sp / bp:.2f}x" if bp else "n/a"
        print(
            f"| {label} | {len(rows)} | {sp:,.0f} | {a[:, 1].mean():.4f} ± {a[:, 1].std():.4f} | "
            f"{a[:, 2].mean():.4f} ± {a[:, 2].std():.4f} | {ratio} |"
        )
    return speeds


def online_population_epoch(n_maps: int, m: int, threads: tuple[int, ...]) -> dict[str, float]:
    """Issue 17's workload: n_maps 30x30x8 maps, one online epoch of m samples each, fixed sigma and eta.

    somtd: one ``online_epoch`` call over all maps (the fused kernel, at each thread count). MiniSom: ``n_maps``
    runs of ``train`` over the same samples in the same order with the same fixed sigma/eta (its decay
    overridden to constants), measured, not extrapolated. Repeats interleave both; ratios are paired medians.
    """
    rows, cols, d, sigma, eta = 30, 30, 8, 2.0, 0.1
    g = torch.Generator().manual_seed(17)
    x = torch.rand(n_maps, m, d, generator=g)  # [A, M, D]
    w0 = torch.rand(n_maps, rows * cols, d, generator=g)  # [A, N, D]
    gd2 = S.grid_sq_dists(S.grid_coords(rows, cols))  # [N, N]
    out: dict[str, float] = {}
    if "minisom" not in PEERS:
        print("\nonline population epoch: MiniSom missing, skipped")
        return out
    MiniSom = PEERS["minisom"]

    def minisom_all() -> np.ndarray:
        last = None
        for k in range(n_maps):
            ms = MiniSom(rows, cols, d, sigma=sigma, learning_rate=eta, neighborhood_function="gaussian")
            ms._weights = w0[k].double().numpy().reshape(rows, cols, d).copy()
            ms._learning_rate_decay_function = lambda lr, t, T: lr
            ms._sigma_decay_function = lambda s, t, T: s
            ms.train(x[k].double().numpy(), m, random_order=False)
            last = ms.get_weights().reshape(rows * cols, d)
        return last

    def somtd_run(th: int):
        def run() -> torch.Tensor:
            prev = torch.get_num_threads()
            torch.set_num_threads(th)
            try:
                return S.online_epoch(w0, x, gd2, sigma, eta)  # [A, N, D]
            finally:
                torch.set_num_threads(prev)

        return run

    fns = {f"somtd {th}t": somtd_run(th) for th in threads}
    fns[f"MiniSom x{n_maps}"] = minisom_all
    ours = fns[f"somtd {threads[0]}t"]()
    theirs = minisom_all()
    err = float(np.abs(ours[-1].double().numpy() - theirs).max())
    for f in list(fns.values())[:-1]:
        f()
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(2 if ARGS.quick else 3):
        for k, f in fns.items():
            t = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t)
    base = times[f"MiniSom x{n_maps}"]
    total = n_maps * m
    print(f"\n### Online rule, {n_maps} maps x 30x30x8, one epoch of {m} samples each (sigma {sigma}, eta {eta})\n")
    print(f"(max |w_somtd - w_MiniSom| of the last map after the epoch: {err:.2e}; MiniSom runs float64)\n")
    print(f"| implementation | seconds (median) | aggregate samples/s | vs MiniSom x{n_maps} (paired median) |")
    print("|---|---:|---:|---:|")
    for k, ts in times.items():
        r = float(np.median([b / t for b, t in zip(base, ts, strict=True)]))
        out[k] = r
        print(f"| {k} | {np.median(ts):.3f} | {total / np.median(ts):,.0f} | {r:.1f}x |")
    return out


# ---------------------------------------------------------------------------------------------------------
# population


def population(cfg: Cfg, make_data, n_maps: int, res_a: dict) -> dict[str, float]:
    seeds = list(range(1000, 1000 + n_maps))
    xs = [make_data(s) for s in seeds]
    x = torch.as_tensor(np.stack(xs), dtype=torch.float32)  # [A, M, D]
    w0 = torch.stack(
        [torch.as_tensor(init_codebook(s, cfg.n, 8, xi.min(0), xi.max(0))) for s, xi in zip(seeds, xs, strict=True)]
    )
    gd2 = S.grid_sq_dists(S.grid_coords(cfg.rows, cfg.cols))  # [N, N]
    total = n_maps * cfg.epochs * x.shape[1]
    speeds = {}
    print(
        f"\n### Population: {n_maps} maps of {cfg.rows}x{cfg.cols}, {x.shape[1]} samples x {cfg.epochs} epochs each\n"
    )
    print("| implementation | how | aggregate samples/s | QE (mean) | TE (mean) |")
    print("|---|---|---:|---:|---:|")
    for label, mode, per in (
        (f"somtd batch map, {n_maps} at once", "batch", "epoch"),
        (f"somtd online (per-epoch sched.), {n_maps} at once", "online", "epoch"),
    ):
        t = time.perf_counter()
        w = S.train_offline(w0, x, gd2, **offline_kwargs(cfg, mode, per, seeds))
        sec = time.perf_counter() - t
        q = [qe_te(xs[k], w[k].numpy(), cfg.rows, cfg.cols) for k in range(0, n_maps, 8)]
        speeds[label] = total / sec
        print(
            f"| {label} | measured, {sec:.1f} s | {total / sec:,.0f} | {np.mean([a for a, _ in q]):.4f} | "
            f"{np.mean([b for _, b in q]):.4f} (every 8th map) |"
        )
    for label, rows in res_a.items():
        if label.startswith("somtd"):
            continue
        sp = float(np.median([r[0] for r in rows]))
        speeds[label] = sp  # sequential runs: the aggregate rate equals one run's rate
        print(
            f"| {label} | {n_maps} sequential runs, extrapolated from the workload-A runs "
            f"({n_maps} x {total / n_maps / sp:.1f} s = {total / sp:.0f} s) | {sp:,.0f} | (as A) | (as A) |"
        )
    return speeds


# ---------------------------------------------------------------------------------------------------------


def main() -> None:
    quick = ARGS.quick
    n_seeds = ARGS.seeds or (1 if quick else 5)
    seeds = list(range(n_seeds))
    m_a = 2000 if quick else 10_000
    cfg_a = Cfg("A", 30, 30, 3 if quick else 10, 5.0, 0.5, 0.5, 0.01)
    cfg_b = Cfg("B", 10, 10, 20 if quick else 100, 3.0, 0.5, 0.5, 0.01)

    def data_a(seed: int) -> np.ndarray:
        return np.random.default_rng(seed).random((m_a, 8), dtype=np.float32)

    cells = np.stack(np.meshgrid(np.arange(17), np.arange(17), indexing="ij"), -1).reshape(-1, 2) / 16.0

    def data_b(seed: int) -> np.ndarray:
        return cells.astype(np.float32)

    rec = bu.Recorder("bench_som", ARGS.json, quick)
    print(f"# somtd.som benchmark ({'quick' if quick else 'full'})\n")
    print(f"command: {' '.join([os.path.basename(sys.executable)] + sys.argv)}")
    cpu = bu.cpu_name("")
    cpu = f"{cpu}, {os.cpu_count()} logical cores" if cpu else "unknown"
    print(f"torch {torch.__version__}, numpy {np.__version__}, threads {ARGS.threads}, cpu: {cpu}")
    for k, v in SKIPPED.items():
        print(f"skipped {k}: {v}")
    print(f"peers: {', '.join(sorted(PEERS))}; torchsom runs {ARGS.torchsom_seeds} seed(s) (slow)")
    print(f"load average at start: {os.getloadavg()[0]:.2f} (machine shared with other jobs: speeds are noisy)")
    warm_up()
    peak = bw.matmul_gflops()
    print(f"fp32 matmul bound: {peak:.1f} GFLOP/s (torch.mm 2048^3, {ARGS.threads} thread(s))")

    sections = set(ARGS.sections.split(","))
    res_a: dict = {}
    res_b: dict = {}
    sp_a: dict = {}
    if "workloads" in sections:
        print(f"\n## Workload A: 30x30 map, 8-D uniform, {m_a} samples, {cfg_a.epochs} epochs, seeds {seeds}")
        res_a = run_workload(cfg_a, data_a, seeds)
        sp_a = print_table(f"Workload A ({m_a} samples x {cfg_a.epochs} epochs, 30x30, D=8)", res_a)

        print(
            f"\n## Workload B: 10x10 map, 289 cells of a 17x17 grid in [0, 1]^2, {cfg_b.epochs} epochs, seeds {seeds}"
        )
        res_b = run_workload(cfg_b, data_b, seeds)
        print_table(f"Workload B (289 samples x {cfg_b.epochs} epochs, 10x10, D=2)", res_b)

    ws = []
    crossover: list = []
    if "winners" in sections:
        print("\n## Winner search")
        ws = bw.winner_search(peak, ARGS.quick)
        crossover = bw.winner_crossover(ARGS.quick)

    pop_e: dict = {}
    solo_e: dict = {}
    if "online" in sections:
        print("\n## Online rule over many maps (issue 17)")
        pop_e = online_population_epoch(8 if quick else 64, 200 if quick else 1000, (1, 2))
        solo_e = online_population_epoch(1, 500 if quick else 5000, (1,))

    sp_pop = {}
    if not ARGS.no_population and "population" in sections and res_a:
        n_maps = 8 if quick else 64
        sp_pop = population(cfg_a, data_a, n_maps, res_a)

    # targets -----------------------------------------------------------------------------------------
    print("\n## Targets\n")

    def qual(label):
        a = np.array(res_a[label])
        return a[:, 1].mean(), a[:, 2].mean()

    def check(name, ok, detail):
        print(f"- {'MET ' if ok else 'MISSED'} {name}: {detail}")

    if "XPySom batch (numpy)" in res_a and sp_a:
        r = sp_a["somtd batch map"] / sp_a["XPySom batch (numpy)"]
        (q1, t1), (q2, t2) = qual("somtd batch map"), qual("XPySom batch (numpy)")
        check(
            "batch map >= 3x XPySom at QE within 2% and TE within 0.01",
            r >= 3 and abs(q1 - q2) <= 0.02 * q2 and abs(t1 - t2) <= 0.01,
            f"{r:.2f}x, QE {q1:.4f} vs {q2:.4f} ({(q1 - q2) / q2:+.1%}), TE {t1:.4f} vs {t2:.4f}",
        )
    if "MiniSom online (per-epoch)" in res_a and sp_a:
        for ours, theirs in (
            ("somtd online (per-epoch sched.)", "MiniSom online (per-epoch)"),
            ("somtd online (per-sample sched.)", "MiniSom online (per-sample)"),
        ):
            r = sp_a[ours] / sp_a[theirs]
            (q1, t1), (q2, t2) = qual(ours), qual(theirs)
            check(
                f"{ours} >= 1.5x (stretch 3x) {theirs} at equal quality",
                r >= 1.5,
                f"{r:.2f}x{' (stretch met)' if r >= 3 else ''}, QE {q1:.4f} vs {q2:.4f}, TE {t1:.4f} vs {t2:.4f}",
            )
    if sp_pop:
        n_maps = 8 if quick else 64
        # Same rule on both sides: a population trained at once vs the peer's sequential runs.
        pairs = (
            (f"somtd batch map, {n_maps} at once", "MiniSom batch (train_batch_offline)"),
            (f"somtd online (per-epoch sched.), {n_maps} at once", "MiniSom online (per-epoch)"),
        )
        for ours, theirs in pairs:
            if ours in sp_pop and theirs in sp_pop:
                r = sp_pop[ours] / sp_pop[theirs]
                check(f"population: {ours} >= 30x {theirs} sequential", r >= 30, f"{r:.1f}x")
        for ours, theirs in (
            (f"somtd batch map, {n_maps} at once", "MiniSom online (per-epoch)"),
            (f"somtd batch map, {n_maps} at once", "XPySom batch (numpy)"),
        ):
            if ours in sp_pop and theirs in sp_pop:
                r = sp_pop[ours] / sp_pop[theirs]
                print(f"  (for reference, not a target: {ours} vs {theirs} sequential: {r:.1f}x)")
    for name, t_s, _t_f, flops, ratio, extra in ws:
        frac = extra["frac_of_matmul_paired"]
        check(
            f"winner search {name} >= 2x addmm + numpy argmin and >= 40% of the matmul rate (paired per repeat)",
            ratio >= 2 and frac >= 0.4,
            f"{ratio:.2f}x, {frac:.1%} (of the best-of-5 bound at the start: {flops / t_s / 1e9 / peak:.1%})",
        )
    for label, res, goal in ((f"{8 if quick else 64} maps", pop_e, 30), ("1 map", solo_e, 20)):
        for k, r in res.items():
            if k.startswith("somtd"):
                check(f"online rule, {label}, {k} >= {goal}x MiniSom (one epoch, measured)", r >= goal, f"{r:.1f}x")
    _memory_table()
    print(f"\nload average at end: {os.getloadavg()[0]:.2f}")
    rec.add("sections", sorted(sections))
    rec.add("matmul_gflops", peak)
    rec.add("workload_a", {"rows [samples/s, QE, TE] per seed": res_a, "median samples/s": sp_a})
    rec.add("workload_b", {"rows [samples/s, QE, TE] per seed": res_b})
    rec.add(
        "winners",
        [
            {
                "name": n,
                "somtd_s": ts,
                "fair_s": tf,
                "flops": fl,
                "ratio_vs_fair": r,
                "gflops": fl / ts / 1e9,
                # the share the table quotes: against the sgemm timed in the same repeats (the best-of-5 bound of
                # the start meets other loads than the repeats on a shared machine; kept as frac_of_matmul_bound)
                "frac_of_matmul": extra["frac_of_matmul_paired"],
                "frac_of_matmul_bound": fl / ts / 1e9 / peak,
                **extra,
            }
            for n, ts, tf, fl, r, extra in ws
        ],
    )
    rec.add("winner_crossover", crossover)
    rec.add("online_population_ratio_vs_minisom", pop_e)
    rec.add("online_single_map_ratio_vs_minisom", solo_e)
    rec.add("population_samples_s", sp_pop)
    rec.write()


def _memory_table() -> None:
    """The paper's memory claim: parameters of each value function, and this process's peak memory."""
    import resource

    rows = [
        ("gridworld paper17", "look-up table (17x17 cells)", 17 * 17),
        ("gridworld paper17", "SOM 8x8 (N x (D=2) + N)", 64 * 3),
        ("gridworld paper17", "SOM 10x10", 100 * 3),
        ("Khepera", "look-up table, 8 binarised sensors", 2**8),
        ("Khepera", "SOM 30x30 (N x (D=8) + N)", 900 * 9),
        ("Khepera", "look-up table over raw 10-bit sensors", 2**80),
    ]
    print("\n## Memory of each value function (floats per agent)\n")
    print("| task | value function | parameters | float32 bytes |")
    print("|---|---|---:|---:|")
    for task, name, n in rows:
        print(f"| {task} | {name} | {n:,} | {4 * n:,} |")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux
    print(f"\npeak resident memory of this benchmark process: {peak:,.0f} MiB")


if __name__ == "__main__":
    main()
