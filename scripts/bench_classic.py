"""Benchmark the native CartPole env against Gymnasium's own vector envs: env-steps/s, one thread, one process.

Usage: .venv/bin/python scripts/bench_classic.py [--envs 16384] [--sync-envs 256] [--steps 200] [--repeats 7]
                                                   [--device cpu] [--quick]

Candidates (each steps its envs with uniformly random actions drawn beforehand, auto-reset included):
  native          somtd.envs.classic.CartPole, A=1 x E=--envs, env.step (float64 state, scaled float32 obs,
                  next_obs and obs, auto-reset by mask, counter-based start states)
  native+model    the same plus env.model(state) before every step (what TD(0) with a model pays per step)
  numpy-vector    gymnasium.make_vec("CartPole-v1", num_envs=--envs, vectorization_mode="vector_entry_point"):
                  Gymnasium's NumPy CartPoleVectorEnv
  sync            gymnasium.make_vec("CartPole-v1", num_envs=--sync-envs, vectorization_mode="sync"):
                  SyncVectorEnv of single envs (a Python loop; timed at a smaller E, its rate per env-step
                  hardly depends on E)
The candidates run interleaved (each repeat times every candidate once, in turn), ratios are paired per repeat
before the median, and times are CPU seconds of this process (robust on a shared machine; the wall-clock
rates are printed too). ``--quick`` is a seconds-long smoke run for CI (small E, few steps).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import gymnasium
import numpy as np
import torch

from somtd.envs.classic import CartPole


def _timed(fn: Callable[[], None]) -> tuple[float, float]:
    """(CPU seconds, wall seconds) of one call of ``fn``."""
    c0, w0 = time.process_time(), time.perf_counter()
    fn()
    return time.process_time() - c0, time.perf_counter() - w0


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--envs", type=int, default=16384, help="E of the native env and the NumPy vector env")
    p.add_argument("--sync-envs", type=int, default=256, help="E of the SyncVectorEnv")
    p.add_argument("--steps", type=int, default=200, help="steps per timing")
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--device", default="cpu")
    p.add_argument("--quick", action="store_true", help="small and short: a smoke test for CI")
    args = p.parse_args(argv)
    if args.quick:
        args.envs, args.sync_envs, args.steps, args.repeats = 1024, 16, 20, 2
    torch.set_num_threads(1)
    dev = torch.device(args.device)
    e, es, n = args.envs, args.sync_envs, args.steps
    gen = torch.Generator().manual_seed(0)
    acts = torch.randint(0, 2, (n, 1, e), generator=gen).to(dev)  # [T, A, E]
    acts_np = np.random.default_rng(0).integers(0, 2, (n, e))  # [T, E]
    acts_sync = np.random.default_rng(1).integers(0, 2, (n, es))  # [T, E_sync]

    native = CartPole(1, e, None, torch.tensor([0]), device=dev)
    box: dict[str, object] = {"native": native.reset()[0], "model": native.reset()[0]}

    def run_native() -> None:
        st = box["native"]
        for i in range(n):
            st = native.step(st, acts[i]).state
        box["native"] = st

    def run_native_model() -> None:
        st = box["model"]
        for i in range(n):
            native.model(st)
            st = native.step(st, acts[i]).state
        box["model"] = st

    vec = gymnasium.make_vec("CartPole-v1", num_envs=e, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)

    def run_vec() -> None:
        for i in range(n):
            vec.step(acts_np[i])

    sync = gymnasium.make_vec("CartPole-v1", num_envs=es, vectorization_mode="sync")
    sync.reset(seed=0)

    def run_sync() -> None:
        for i in range(n):
            sync.step(acts_sync[i])

    def sync_dev() -> None:
        if dev.type == "cuda":
            torch.cuda.synchronize(dev)

    cands: dict[str, tuple[Callable[[], None], int]] = {
        "native": (run_native, e),
        "native+model": (run_native_model, e),
        "numpy-vector": (run_vec, e),
        "sync": (run_sync, es),
    }
    for fn, _ in cands.values():  # warm-up
        fn()
    sync_dev()
    cpu: dict[str, list[float]] = {k: [] for k in cands}
    wall: dict[str, list[float]] = {k: [] for k in cands}
    for _ in range(args.repeats):
        for k, (fn, _) in cands.items():
            c, w = _timed(lambda fn=fn: (fn(), sync_dev()))
            cpu[k].append(c)
            wall[k].append(w)
    print(
        f"CartPole env-steps/s, torch {torch.__version__} ({dev}), gymnasium {gymnasium.__version__}, 1 thread, "
        f"{n} steps x {args.repeats} interleaved repeats"
    )
    print(f"{'candidate':<14} {'E':>7} {'steps/s (cpu)':>15} {'steps/s (wall)':>15} {'native / it (cpu)':>18}")
    for k, (_, envs) in cands.items():
        rate_c = envs * n / statistics.median(cpu[k])
        rate_w = envs * n / statistics.median(wall[k])
        # paired per repeat: native rate over this candidate's rate
        ratio = statistics.median((e / nc) / (envs / kc) for nc, kc in zip(cpu["native"], cpu[k], strict=True))
        print(f"{k:<14} {envs:>7} {rate_c:>15,.0f} {rate_w:>15,.0f} {ratio:>17.2f}x")


if __name__ == "__main__":
    main()
