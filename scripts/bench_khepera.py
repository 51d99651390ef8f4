"""Benchmark the whole Khepera agent loop: robot-steps/s of SOM TD(0) (physics, batched sensors, 3-action
look-ahead, SOM update) at 1, 16 and 256 worlds, against a reference that reads the sensors with pymunk segment
queries one ray at a time, in the same process.

Usage: .venv/bin/python scripts/bench_khepera.py [--worlds 1 16 256] [--steps 100] [--ref-steps 10] [--quick]

Raw output: full runs write docs/benchmarks/bench_khepera.json (every printed line, the figures, machine info, load
average); ``--json PATH`` elsewhere; quick runs write nothing unless given ``--json``.

The loop is ``somtd.run.loop.train_steps`` on ``configs/khepera_fig6.yaml`` (``--config``; 30x30 SOM, winner
readout, online refinement) with A = 1 agent and E = W worlds. The reference runs the same learner, and replaces
the env's batched work by the straightforward version: the pymunk physics step plus the successor's and the 3
look-ahead poses' readings, each ray a ``segment_query_first``. Its rate is W / (learner time per step +
reference env time per step), both measured here; the learner time is the loop's time outside env.step and
env.model. Rates are by CPU time of this process (robust on a shared machine), and wall clock.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))
import _bench_util as bu  # noqa: E402

from somtd.config import load_config  # noqa: E402
from somtd.population import build_population, solo_configs  # noqa: E402
from somtd.run.loop import initial_loop_state, train_steps  # noqa: E402


class _Timed:
    """Wraps env.step / env.model to accumulate their CPU and wall time, and records what they saw."""

    def __init__(self, env):
        self.env, self.cpu, self.wall, self.seen = env, 0.0, 0.0, []
        self._step, self._model = env.step, env.model
        env.step, env.model = self.step, self.model

    def step(self, state, actions):
        c, w = time.process_time(), time.perf_counter()
        out = self._step(state, actions)
        self.cpu += time.process_time() - c
        self.wall += time.perf_counter() - w
        self.seen.append((state, actions))
        return out

    def model(self, state):
        c, w = time.process_time(), time.perf_counter()
        out = self._model(state)
        self.cpu += time.process_time() - c
        self.wall += time.perf_counter() - w
        return out


def bench(worlds: int, steps: int, ref_steps: int, config: str = "khepera_fig6.yaml") -> dict[str, float]:
    cfg = load_config(
        config, [f"env.num_envs={worlds}", "pretrain.sample=2000", "pretrain.epochs=10", "episodes=1000000"]
    )
    pop = build_population(solo_configs(cfg))
    ls = initial_loop_state(pop)
    train_steps(pop, ls, should_stop=lambda s: s.step >= 20)  # warm-up
    timer = _Timed(pop.env)
    target = ls.step + steps
    c0, w0 = time.process_time(), time.perf_counter()
    train_steps(pop, ls, should_stop=lambda s: s.step >= target)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    env = pop.env
    learner_cpu, learner_wall = (cpu - timer.cpu) / steps, (wall - timer.wall) / steps
    n = min(ref_steps, steps)
    c1, w1 = time.process_time(), time.perf_counter()
    for state, actions in timer.seen[:n]:
        pose0 = state.pose.numpy()  # [A, E, 3]
        pred, _ = env.predict_poses(pose0)  # [A, E, K, 3]
        pose1, _ = env.physics.step(pose0, actions.numpy())  # [A, E, 3]
        for e in range(worlds):
            q = np.concatenate([pose1[0, e][None], pred[0, e]], axis=0)  # [4, 3]
            env.reference_sensor_values(q, agent=0, world=e)
    ref_cpu, ref_wall = (time.process_time() - c1) / n, (time.perf_counter() - w1) / n
    return {
        "loop cpu": worlds * steps / cpu,
        "loop wall": worlds * steps / wall,
        "env share": timer.cpu / cpu,
        "reference cpu": worlds / (learner_cpu + ref_cpu),
        "reference wall": worlds / (learner_wall + ref_wall),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--worlds", type=int, nargs="+", default=[1, 16, 256])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--ref-steps", type=int, default=10)
    ap.add_argument("--quick", action="store_true", help="1 and 16 worlds, 10 steps (smoke run)")
    ap.add_argument(
        "--config",
        default="khepera_fig6.yaml",
        help="the config timed (default khepera_fig6.yaml, issue 17's 30x30 case; khepera.yaml: the driving robot)",
    )
    bu.add_json_arg(ap, "bench_khepera")
    args = ap.parse_args()
    rec = bu.Recorder("bench_khepera", args.json, args.quick)
    if args.quick:
        args.worlds, args.steps, args.ref_steps = [1, 16], 10, 2
    torch.set_num_threads(1)
    som = load_config(args.config).agent.som
    print(
        f"# Khepera agent loop ({args.config}: SOM TD(0), {som.rows}x{som.cols}, office arena), "
        f"torch {torch.__version__}, 1 thread, "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}"
    )
    print("| worlds | loop robot-steps/s (cpu / wall) | env share | reference (cpu / wall) | speed-up (cpu) |")
    print("|---|---|---|---|---|")
    rows = {}
    for w in args.worlds:
        r = rows[w] = bench(w, args.steps, args.ref_steps, args.config)
        print(
            f"| {w} | {r['loop cpu']:,.0f} / {r['loop wall']:,.0f} | {r['env share']:.0%} "
            f"| {r['reference cpu']:,.0f} / {r['reference wall']:,.0f} | {r['loop cpu'] / r['reference cpu']:.1f}x |",
            flush=True,
        )
    rec.add("config", {"file": f"configs/{args.config}", "steps": args.steps, "ref_steps": args.ref_steps})
    rec.add("by_worlds", rows)
    rec.write()
    return 0


if __name__ == "__main__":
    sys.exit(main())
