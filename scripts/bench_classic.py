"""Benchmark the native CartPole env against Gymnasium's own vector envs: env-steps/s, one thread, one process.

Usage: .venv/bin/python scripts/bench_classic.py [--envs 16384] [--sync-envs 256] [--steps 200] [--repeats 7]
                                                   [--device cpu] [--quick] [--json PATH]
       .venv/bin/python scripts/bench_classic.py --loop [--agents 16] [--loop-envs 64] [--loop-steps 100]
                                                   [--pair-reuse] [--pair-explore]
       .venv/bin/python scripts/bench_classic.py --all [--loop-configs 1x1024,16x64] --json PATH
       .venv/bin/python scripts/bench_classic.py --table PATH    (BENCHMARKS.md's tables from a JSON)

Candidates (each steps its envs with uniformly random actions drawn beforehand, auto-reset included):
  native          somtd.envs.classic.CartPole, A=1 x E=--envs, env.step (float64 state, scaled float32 obs,
                  next_obs and obs, auto-reset by mask, counter-based start states): on CPU the fused numba
                  step (``somtd.envs.classic.kernels``)
  native-torch    the same env through the generic torch step (``ClassicControlEnv.step``, what CUDA runs):
                  the same floats bit for bit
  native+model    the same plus env.model(state) before every step (what TD(0) with a model pays per step)
  numpy-vector    gymnasium.make_vec("CartPole-v1", num_envs=--envs, vectorization_mode="vector_entry_point"):
                  Gymnasium's NumPy CartPoleVectorEnv
  sync            gymnasium.make_vec("CartPole-v1", num_envs=--sync-envs, vectorization_mode="sync"):
                  SyncVectorEnv of single envs (a Python loop; timed at a smaller E, its rate per env-step
                  hardly depends on E)
The candidates run interleaved (each repeat times every candidate once, in turn), ratios are paired per repeat
before the median, and times are CPU seconds of this process (robust on a shared machine; the wall-clock
rates are printed too). ``--quick`` is a seconds-long smoke run for CI (small E, few steps).

``--loop`` times the whole SOM-TD(0) training loop instead (``somtd.run.loop.train_steps`` on configs/cartpole_td0.yaml
with A = --agents x E = --loop-envs: env.model look-ahead, soft-readout values of the K successors, epsilon-greedy
act, env.step, the TD(0) update with prototype refinement, episode bookkeeping) in agent-steps/s (A x E env steps
per loop step), after a warm-up, CPU time of this process, median of --repeats. ``--all`` runs the env
comparison and then the loop at each A x E of ``--loop-configs``, with the shipped config and with
``online.refine=true`` (the prototype refinement the config had before issue 14), the shipped config paired
with TD(0)'s soft-feature reuse turned off (``--pair-reuse`` in ``--loop``: the same floats, every V
recomputed) and with the act's torch ops (``q_from``, ``epsilon_greedy``) instead of the fused CPU kernels
(``--pair-explore``: the same actions); ``--loop-set KEY=VALUE`` overrides a key of the ``--loop`` run;
``--threads N`` sets torch's threads (default 1). ``--json PATH`` writes the figures with the machine (CPU, torch,
load average before and after) as raw JSON; ``--table PATH`` prints the markdown tables that BENCHMARKS.md quotes
from such a JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import torch

from somtd.envs.classic import CartPole
from somtd.envs.classic.common import ClassicControlEnv

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench_util import fmt_rate, machine_info, markdown_table  # noqa: E402


def _timed(fn: Callable[[], None]) -> tuple[float, float]:
    """(CPU seconds, wall seconds) of one call of ``fn``."""
    c0, w0 = time.process_time(), time.perf_counter()
    fn()
    return time.process_time() - c0, time.perf_counter() - w0


VARIANTS = {
    "shipped": "as shipped (every fast path on)",
    "reuse-off": "feature reuse off",
    "explore-torch": "act by the torch ops (q, epsilon-greedy, chosen row)",
}
"""The loop variants ``bench_loop`` pairs (the same floats each; only the code path differs)."""


def bench_loop(
    agents: int,
    envs: int,
    steps: int,
    repeats: int,
    device: str,
    sets: tuple[str, ...] = (),
    pair_reuse: bool = False,
    pair_explore: bool = False,
) -> list[dict[str, Any]]:
    """Print and return the SOM-TD(0) CartPole loop's agent-steps/s at A x E (``--loop``), one row per variant.

    ``pair_reuse``: also the same run with TD(0)'s soft-feature reuse turned off (``reusable_features`` False:
    every V recomputed, the same floats); ``pair_explore``: also the same run with the act's torch ops (``q_from``,
    ``epsilon_greedy``, the chosen row's ``index_select``) instead of the fused CPU kernels (``td0._FUSED_EXPLORE``
    off while that run steps: the same actions). The
    variants are interleaved repeat by repeat; each row has the paired ratio of its rate to the shipped rate.
    """
    from somtd.config import load_config
    from somtd.learners import td0
    from somtd.population import build_population, solo_configs
    from somtd.run.loop import initial_loop_state, train_steps

    cfg = load_config(
        "cartpole_td0.yaml", [*sets, f"agents={agents}", f"env.num_envs={envs}", "logging.tensorboard=false"]
    )
    variants = ["shipped", *(["reuse-off"] if pair_reuse else []), *(["explore-torch"] if pair_explore else [])]
    runs = []
    for variant in variants:
        pop = build_population(solo_configs(cfg), device=device)
        if variant == "reuse-off":
            pop.value.reusable_features = lambda e, k: False
        runs.append((pop, initial_loop_state(pop)))

    def timed_run(variant: str, pop: Any, ls: Any) -> tuple[float, float]:
        fused = td0._FUSED_EXPLORE
        td0._FUSED_EXPLORE = variant != "explore-torch"
        try:
            return _timed(lambda: train_steps(pop, ls))
        finally:
            td0._FUSED_EXPLORE = fused

    som, refine = runs[0][0].cfgs[0].agent.som, runs[0][0].cfgs[0].online.refine
    cpu: list[list[float]] = [[] for _ in runs]
    wall: list[list[float]] = [[] for _ in runs]
    for r in range(repeats + 1):  # the first is a warm-up
        for i, (pop, ls) in enumerate(runs):
            pop.steps = ls.agent_steps + steps * envs  # [A]: run exactly `steps` more loop steps
            c, w = timed_run(variants[i], pop, ls)
            if r:
                cpu[i].append(c)
                wall[i].append(w)
    n = agents * envs * steps
    same = all(ls.rows == runs[0][1].rows and torch.equal(pop.value.v, runs[0][0].value.v) for pop, ls in runs)
    print(
        f"SOM-TD(0) CartPole loop (configs/cartpole_td0.yaml {' '.join(sets)}, {som.rows}x{som.cols} map, "
        f"{som.readout} readout, refine {refine}), "
        f"torch {torch.__version__} ({device}), {torch.get_num_threads()} thread(s), A={agents} x E={envs}, "
        f"{steps} steps x {repeats} repeats; variants give the same rows and values: {same}"
    )
    rows = []
    for i, variant in enumerate(variants):
        reused = bool(getattr(runs[i][0].learner, "_next", None) is not None)  # the reuse path ran
        ratio = statistics.median(c0 / c for c0, c in zip(cpu[0], cpu[i], strict=True))  # rate / shipped rate
        print(
            f"{VARIANTS[variant]:<46} agent-steps/s (cpu) {n / statistics.median(cpu[i]):,.0f}   "
            f"(wall) {n / statistics.median(wall[i]):,.0f}   (reused: {reused}; paired rate / shipped {ratio:.2f})"
        )
        paired = {"rate_over_shipped": ratio} if len(variants) > 1 else {}
        rows.append(
            {
                "agents": agents,
                "envs": envs,
                "steps": steps,
                "repeats": repeats,
                "map": f"{som.rows}x{som.cols}",
                "readout": som.readout,
                "refine": bool(refine),
                "sets": list(sets),
                "variant": variant,
                "feature_reuse": reused,
                "fused_explore": variant != "explore-torch",
                "same_results": same,
                **paired,
                "agent_steps_per_s_cpu": n / statistics.median(cpu[i]),
                "agent_steps_per_s_wall": n / statistics.median(wall[i]),
                "cpu_s": cpu[i],
                "wall_s": wall[i],
            }
        )
    return rows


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
    p.add_argument("--all", action="store_true", help="the env comparison, then the loop at each --loop-configs")
    p.add_argument("--loop-configs", default="1x1024,16x64", help="--all: A x E of the loop timings")
    p.add_argument("--loop-set", action="append", default=[], metavar="KEY=VALUE", help="a config override")
    p.add_argument("--pair-reuse", action="store_true", help="--loop: also time TD(0)'s feature reuse off, paired")
    p.add_argument("--pair-explore", action="store_true", help="--loop: also time the torch epsilon-greedy, paired")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    p.add_argument("--json", metavar="PATH", help="write the figures and the machine as raw JSON")
    p.add_argument("--table", metavar="PATH", help="print BENCHMARKS.md's tables from a --json file and exit")
    args = p.parse_args(argv)
    if args.table:
        print(tables(json.loads(Path(args.table).read_text())))
        return
    configs = []
    for item in args.loop_configs.split(","):
        try:
            a, e = (int(v) for v in item.lower().split("x"))
        except ValueError:
            p.exit(2, f"error: --loop-configs: expected AxE items such as 1x1024, got {item!r}\n")
        configs.append((a, e))
    if args.quick:
        args.envs, args.sync_envs, args.steps, args.repeats = 1024, 16, 20, 2
        args.agents, args.loop_envs, args.loop_steps = 2, 8, 10
        configs = [(2, 8)]
    torch.set_num_threads(args.threads)
    out: dict[str, Any] = {"machine": machine_info(), "command": " ".join(sys.argv), "threads": args.threads}
    if args.loop:
        sets = tuple(args.loop_set)
        out["loop"] = bench_loop(
            args.agents,
            args.loop_envs,
            args.loop_steps,
            args.repeats,
            args.device,
            sets,
            args.pair_reuse,
            args.pair_explore,
        )
    else:
        out["env"] = bench_env(args)
        if args.all:
            # the shipped config paired with its feature reuse off and with the torch epsilon-greedy; refinement on
            # (no reuse possible) alone
            out["loop"] = [
                row
                for sets in ((), ("online.refine=true",))
                for a, e in configs
                for row in bench_loop(a, e, args.loop_steps, args.repeats, args.device, sets, not sets, not sets)
            ]
    out["loadavg_after"] = " ".join(f"{x:.2f}" for x in os.getloadavg())
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
        print(f"wrote {args.json}")


def bench_env(args: argparse.Namespace) -> dict[str, Any]:
    """Print and return the env comparison (native, native-torch, native+model, numpy-vector, sync)."""
    dev = torch.device(args.device)
    e, es, n = args.envs, args.sync_envs, args.steps
    gen = torch.Generator().manual_seed(0)
    acts = torch.randint(0, 2, (n, 1, e), generator=gen).to(dev)  # [T, A, E]
    acts_np = np.random.default_rng(0).integers(0, 2, (n, e))  # [T, E]
    acts_sync = np.random.default_rng(1).integers(0, 2, (n, es))  # [T, E_sync]

    native = CartPole(1, e, None, torch.tensor([0]), device=dev)
    box: dict[str, object] = {"native": native.reset()[0], "torch": native.reset()[0], "model": native.reset()[0]}

    def run_native() -> None:
        st = box["native"]
        for i in range(n):
            st = native.step(st, acts[i]).state
        box["native"] = st

    def run_native_torch() -> None:
        st = box["torch"]
        for i in range(n):
            st = ClassicControlEnv.step(native, st, acts[i]).state
        box["torch"] = st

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
        "native-torch": (run_native_torch, e),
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
    res: dict[str, Any] = {
        "gymnasium": gymnasium.__version__,
        "device": str(dev),
        "steps": n,
        "repeats": args.repeats,
        "candidates": {},
    }
    for k, (_, envs) in cands.items():
        rate_c = envs * n / statistics.median(cpu[k])
        rate_w = envs * n / statistics.median(wall[k])
        # paired per repeat: native rate over this candidate's rate
        ratio = statistics.median((e / nc) / (envs / kc) for nc, kc in zip(cpu["native"], cpu[k], strict=True))
        print(f"{k:<14} {envs:>7} {rate_c:>15,.0f} {rate_w:>15,.0f} {ratio:>17.2f}x")
        res["candidates"][k] = {
            "envs": envs,
            "steps_per_s_cpu": rate_c,
            "steps_per_s_wall": rate_w,
            "native_over_it_cpu": ratio,
            "cpu_s": cpu[k],
            "wall_s": wall[k],
        }
    return res


LABELS = {
    "native": "native `step` (fused CPU kernel)",
    "native-torch": "native `step`, torch path (`ClassicControlEnv.step`, what CUDA runs)",
    "native+model": "native `model` + `step`",
    "numpy-vector": "Gymnasium NumPy `CartPoleVectorEnv` (`vector_entry_point`)",
    "sync": "`SyncVectorEnv`",
}


def tables(data: dict[str, Any]) -> str:
    """BENCHMARKS.md's markdown tables (env comparison, loop) from a ``--json`` file's contents."""
    m = data["machine"]
    parts = [
        f"Machine: {m['cpu']}, {m['nproc']} cores, torch {m['torch']}, load average {m['loadavg']} before and "
        f"{data.get('loadavg_after', 'n/a')} after; {data.get('threads', 1)} thread; command `{data['command']}`."
    ]
    if "env" in data:
        env = data["env"]
        rows = [
            [LABELS.get(k, k), f"{c['envs']:,}", fmt_rate(c["steps_per_s_cpu"]), f"{c['native_over_it_cpu']:.2f}x"]
            for k, c in env["candidates"].items()
        ]
        parts.append(
            f"Env-steps/s, gymnasium {env['gymnasium']}, {env['steps']} steps x {env['repeats']} interleaved repeats:"
            "\n\n" + markdown_table(["candidate", "E", "env-steps/s (cpu)", "native / it"], rows)
        )
    if "loop" in data:
        rows = [
            [
                f"{r['agents']} x {r['envs']}",
                f"{r['map']}, {r['readout']}, refine {str(r['refine']).lower()}",
                VARIANTS[r["variant"]] if "variant" in r else "",
                {True: "on", False: "off"}.get(r.get("feature_reuse"), "n/a"),
                fmt_rate(r["agent_steps_per_s_cpu"]),
                f"{r['rate_over_shipped']:.2f}x" if "rate_over_shipped" in r else "",
            ]
            for r in data["loop"]
        ]
        steps = {r["steps"] for r in data["loop"]}
        same = all(r.get("same_results", True) for r in data["loop"])
        parts.append(
            f"SOM-TD(0) CartPole loop, {'/'.join(map(str, sorted(steps)))} loop steps x {data['loop'][0]['repeats']} "
            "repeats after a warm-up (the variants of one A x E interleaved, paired ratio; they end with the same "
            f"episode rows and output weights: {'yes' if same else 'NO'}):\n\n"
            + markdown_table(
                ["A x E", "map", "variant", "feature reuse", "agent-steps/s (cpu)", "rate / shipped (paired)"], rows
            )
        )
    return "\n\n".join(parts)


if __name__ == "__main__":
    main()
