"""Benchmark the native CartPole env against Gymnasium's own vector envs: env-steps/s, one thread, one process.

Usage: .venv/bin/python scripts/bench_classic.py [--envs 16384] [--sync-envs 256] [--steps 200] [--repeats 7]
                                                   [--device cpu] [--quick]
       .venv/bin/python scripts/bench_classic.py --loop [--agents 16] [--loop-envs 64] [--loop-steps 100]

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

``--loop`` times the whole SOM-TD(0) training loop instead (``somtd.run.loop.train_steps`` on configs/cartpole.yaml
with A = --agents x E = --loop-envs: env.model look-ahead, soft-readout values of the K successors, epsilon-greedy
act, env.step, the TD(0) update with prototype refinement, episode bookkeeping) in agent-steps/s (A x E env steps
per loop step), after a warm-up, CPU time of this process, median of --repeats.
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


def bench_loop(agents: int, envs: int, steps: int, repeats: int, device: str) -> None:
    """Print the SOM-TD(0) CartPole loop's agent-steps/s at A x E (``--loop``)."""
    from somtd.config import load_config
    from somtd.population import build_population, solo_configs
    from somtd.run.loop import initial_loop_state, train_steps

    sets = [f"agents={agents}", f"env.num_envs={envs}", "logging.tensorboard=false"]
    cfg = load_config("cartpole.yaml", sets)
    pop = build_population(solo_configs(cfg), device=device)
    ls = initial_loop_state(pop)
    som = pop.cfgs[0].agent.som
    cpu: list[float] = []
    wall: list[float] = []
    for r in range(repeats + 1):  # the first is a warm-up
        pop.steps = ls.agent_steps + steps * envs  # [A]: run exactly `steps` more loop steps
        c, w = _timed(lambda: train_steps(pop, ls))
        if r:
            cpu.append(c)
            wall.append(w)
    n = agents * envs * steps
    print(
        f"SOM-TD(0) CartPole loop (configs/cartpole.yaml, {som.rows}x{som.cols} map, soft readout, refine), "
        f"torch {torch.__version__} ({device}), {torch.get_num_threads()} thread(s), A={agents} x E={envs}, "
        f"{steps} steps x {repeats} repeats"
    )
    print(f"agent-steps/s (cpu) {n / statistics.median(cpu):,.0f}   (wall) {n / statistics.median(wall):,.0f}")


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--envs", type=int, default=16384, help="E of the native env and the NumPy vector env")
    p.add_argument("--sync-envs", type=int, default=256, help="E of the SyncVectorEnv")
    p.add_argument("--steps", type=int, default=200, help="steps per timing")
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--device", default="cpu")
    p.add_argument("--quick", action="store_true", help="small and short: a smoke test for CI")
    p.add_argument("--loop", action="store_true", help="time the whole SOM-TD(0) loop on CartPole instead")
    p.add_argument("--agents", type=int, default=16, help="--loop: A")
    p.add_argument("--loop-envs", type=int, default=64, help="--loop: E per agent")
    p.add_argument("--loop-steps", type=int, default=100, help="--loop: loop steps per timing")
    args = p.parse_args(argv)
    if args.quick:
        args.envs, args.sync_envs, args.steps, args.repeats = 1024, 16, 20, 2
    torch.set_num_threads(1)
    if args.loop:
        if args.quick:
            args.agents, args.loop_envs, args.loop_steps = 2, 8, 10
        bench_loop(args.agents, args.loop_envs, args.loop_steps, args.repeats, args.device)
        return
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
