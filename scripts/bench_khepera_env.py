"""Benchmark the batched Khepera env: robot-steps/s of env.step + env.model (the 3-action look-ahead).

Usage: .venv/bin/python scripts/bench_khepera_env.py [--arena office] [--worlds 1 16 256] [--steps 200]
                                                      [--policy random|avoid] [--ref-steps 20]

Raw output: full runs write docs/benchmarks/bench_khepera_env.json (every printed line, the figures, machine info, load
average); ``--json PATH`` elsewhere; quick runs write nothing unless given ``--json``.

For each world count W (A=1 agent x E=W worlds), in one process with one torch thread, it times
  step        env.step (physics + contacts + sensors + auto-reset)
  model       env.model on the same states (kinematics + contacts + sensors for all 3 actions)
  step+model  both per step: the env's cost in one step of a model-based learner (model, then step)
  reference   the same work done the straightforward way: the pymunk physics step plus the successor's and
              the 3 look-ahead poses' readings, each ray a pymunk ``segment_query_first`` (one at a time)
and prints robot-steps/s (worlds x steps / seconds), both by CPU time of this process (robust on a shared
machine) and by wall-clock time. ``--policy random`` (uniform actions: robots soon pile up at walls, the
costly case) or ``avoid`` (a hand-made wall avoider: turn when the front sensors see something, like a
trained agent). ``--paired`` also times step+model with the geometry's numpy reference path
(``ArenaGeometry.use_kernels = False``, the kernels' floats), interleaved with the kernel path over ``--repeats``
rounds on the same trajectory, and reports the median of the per-round speed-ups.

Figures: docs/benchmarks/bench_khepera_env.json (the raw output of the last full run) and BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _bench_util as bu  # noqa: E402

from somtd.envs.khepera import KheperaEnv, KheperaParams  # noqa: E402
from somtd.envs.khepera.geometry import ArenaGeometry  # noqa: E402


def _policy(name: str, gen: torch.Generator):
    def random(obs: torch.Tensor) -> torch.Tensor:
        return torch.randint(0, 3, obs.shape[:2], generator=gen)  # [A, E]

    def avoid(obs: torch.Tensor) -> torch.Tensor:
        front = obs[..., 1:5].amax(-1)  # [A, E]
        turn = torch.where(obs[..., 0:2].sum(-1) > obs[..., 4:6].sum(-1), 1, 0)  # [A, E] away from the side
        return torch.where(front > 0.2, turn, 2)  # [A, E]

    return {"random": random, "avoid": avoid}[name]


def bench(
    arena: str, worlds: int, steps: int, ref_steps: int, policy: str, paired: bool = False, repeats: int = 3
) -> dict[str, float]:
    env = KheperaEnv(arena, KheperaParams(), num_agents=1, num_envs=worlds, max_steps=50, seeds=torch.tensor([0]))
    act_fn = _policy(policy, torch.Generator().manual_seed(0))
    state, obs = env.reset()
    for _ in range(30):  # warm-up, and let the robots spread over the arena
        env.model(state)
        res = env.step(state, act_fn(obs))
        state, obs = res.state, res.obs
    states, acts = [], []
    for _ in range(steps):  # a trajectory to time on
        states.append(state)
        acts.append(act_fn(obs))
        env.model(state)
        res = env.step(state, acts[-1])
        state, obs = res.state, res.obs
    out: dict[str, float] = {}
    rs = worlds * steps
    for name in ("step", "model", "step+model"):
        c0, w0 = time.process_time(), time.perf_counter()
        for s, a in zip(states, acts, strict=True):
            if name != "step":
                env.model(s)
            if name != "model":
                env.step(s, a)
        out[name + " cpu"] = rs / (time.process_time() - c0)
        out[name + " wall"] = rs / (time.perf_counter() - w0)
    if paired:  # step+model with the kernels and with the numpy geometry, interleaved per round
        cpu: dict[bool, list[float]] = {True: [], False: []}
        for _ in range(repeats):
            for kernels in (True, False):
                ArenaGeometry.use_kernels = kernels
                try:
                    c0 = time.process_time()
                    for s, a in zip(states, acts, strict=True):
                        env.model(s)
                        env.step(s, a)
                    cpu[kernels].append(time.process_time() - c0)
                finally:
                    ArenaGeometry.use_kernels = True
        out["step+model numpy geometry cpu"] = rs / statistics.median(cpu[False])
        out["kernels over numpy geometry"] = statistics.median(
            n / k for n, k in zip(cpu[False], cpu[True], strict=True)
        )
    n_ref = min(ref_steps, steps)
    c0, w0 = time.process_time(), time.perf_counter()
    for s, a in zip(states[:n_ref], acts[:n_ref], strict=True):
        pose0 = s.pose.numpy()  # [A, E, 3]
        pred, _ = env.predict_poses(pose0)  # [A, E, K, 3]
        pose1, _ = env.physics.step(pose0, a.numpy())  # [A, E, 3]
        for e in range(worlds):
            q = np.concatenate([pose1[0, e][None], pred[0, e]], axis=0)  # [4, 3]
            env.reference_sensor_values(q, agent=0, world=e)
    out["reference cpu"] = worlds * n_ref / (time.process_time() - c0)
    out["reference wall"] = worlds * n_ref / (time.perf_counter() - w0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arena", default="office")
    ap.add_argument("--worlds", type=int, nargs="+", default=[1, 16, 256])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--ref-steps", type=int, default=20, help="steps timed for the (slow) reference")
    ap.add_argument("--policy", choices=["random", "avoid"], default="random")
    ap.add_argument("--paired", action="store_true", help="also step+model with the numpy geometry, interleaved")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved rounds of --paired")
    ap.add_argument("--quick", action="store_true", help="1 and 16 worlds, 20 steps (CI smoke)")
    bu.add_json_arg(ap, "bench_khepera_env")
    args = ap.parse_args()
    if args.quick:
        args.worlds, args.steps, args.ref_steps = [1, 16], 20, 5
    rec = bu.Recorder("bench_khepera_env", args.json, args.quick)
    rows = {}
    torch.set_num_threads(1)
    print(
        f"arena={args.arena} policy={args.policy} threads=1 steps={args.steps}  "
        "(robot-steps/s, by CPU time | wall clock)"
    )
    print(f"{'worlds':>7} {'step':>17} {'model':>17} {'step+model':>17} {'reference':>15} {'speed-up':>9}")
    for w in args.worlds:
        r = rows[w] = bench(args.arena, w, args.steps, args.ref_steps, args.policy, args.paired, args.repeats)
        cells = [f"{r[k + ' cpu']:>8.0f}|{r[k + ' wall']:<8.0f}" for k in ("step", "model", "step+model")]
        ref = f"{r['reference cpu']:>7.0f}|{r['reference wall']:<7.0f}"
        line = f"{w:>7} {cells[0]} {cells[1]} {cells[2]} {ref} {r['step+model cpu'] / r['reference cpu']:>8.1f}x"
        if args.paired:
            line += f"  numpy geometry {r['step+model numpy geometry cpu']:.0f}, kernels "
            line += f"{r['kernels over numpy geometry']:.2f}x (paired)"
        print(line)
    rec.add(
        "config",
        {
            "arena": args.arena,
            "policy": args.policy,
            "steps": args.steps,
            "ref_steps": args.ref_steps,
            "paired": args.paired,
            "repeats": args.repeats if args.paired else 0,
        },
    )
    rec.add("by_worlds", rows)
    rec.write()


if __name__ == "__main__":
    main()
