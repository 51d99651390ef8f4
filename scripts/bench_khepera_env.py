"""Benchmark the batched Khepera env: robot-steps/s of env.step + env.model (the 3-action look-ahead).

Usage: .venv/bin/python scripts/bench_khepera_env.py [--arena office] [--worlds 1 16 256] [--steps 200]

For each world count W (A=1 agent x E=W worlds) it times, with one torch thread:
  step        env.step under a fixed random action sequence (physics + contacts + sensors + auto-reset)
  model       env.model on the same states (kinematics + contacts + sensors for all 3 actions)
  step+model  both per step, the env cost of one step of a model-based learner
  reference   the same sensor work (1 + 3 poses per robot-step) done with pymunk segment queries one ray at a
              time, plus the physics step: what a straightforward implementation costs
and reports robot-steps/s (worlds x steps / seconds).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from somtd.envs.khepera import KheperaEnv, KheperaParams


def bench(arena: str, worlds: int, steps: int, ref_steps: int, params: KheperaParams) -> dict[str, float]:
    env = KheperaEnv(arena, params, num_agents=1, num_envs=worlds, max_steps=50, seeds=torch.tensor([0]))
    gen = torch.Generator().manual_seed(0)
    acts = torch.randint(0, 3, (steps, 1, worlds), generator=gen)  # [T, A, E]
    state, _ = env.reset()
    for i in range(5):  # warm-up
        env.model(state)
        state = env.step(state, acts[i]).state
    states = []
    t0 = time.perf_counter()
    for i in range(steps):
        states.append(state)
        state = env.step(state, acts[i]).state
    t_step = time.perf_counter() - t0
    t0 = time.perf_counter()
    for s in states:
        env.model(s)
    t_model = time.perf_counter() - t0
    # reference: physics step + pymunk ray queries at the successor pose and the 3 model poses
    state = states[0]
    n_ref = min(ref_steps, steps)
    t0 = time.perf_counter()
    for i in range(n_ref):
        pose0 = state.pose.numpy()  # [A, E, 3]
        pred, _ = env.predict_poses(pose0)  # [A, E, K, 3]
        pose1, _ = env.physics.step(pose0, acts[i].numpy())  # [A, E, 3]
        for e in range(worlds):
            q = np.concatenate([pose1[0, e][None], pred[0, e]], axis=0)  # [4, 3]
            env.reference_sensor_values(q, agent=0, world=e)
        state.pose = torch.from_numpy(pose1)
    t_ref = (time.perf_counter() - t0) * steps / n_ref
    rs = worlds * steps
    return {
        "step": rs / t_step,
        "model": rs / t_model,
        "step+model": rs / (t_step + t_model),
        "reference": rs / t_ref,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arena", default="office")
    ap.add_argument("--worlds", type=int, nargs="+", default=[1, 16, 256])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--ref-steps", type=int, default=20, help="steps timed for the (slow) reference")
    args = ap.parse_args()
    torch.set_num_threads(1)
    params = KheperaParams()
    print(f"arena={args.arena} threads=1 steps={args.steps}  (robot-steps/s; higher is better)")
    print(f"{'worlds':>7} {'step':>10} {'model':>10} {'step+model':>11} {'reference':>10} {'speed-up':>9}")
    for w in args.worlds:
        r = bench(args.arena, w, args.steps, args.ref_steps, params)
        print(
            f"{w:>7} {r['step']:>10.0f} {r['model']:>10.0f} {r['step+model']:>11.0f} "
            f"{r['reference']:>10.0f} "
            f"{r['step+model'] / r['reference']:>8.1f}x"
        )


if __name__ == "__main__":
    main()
