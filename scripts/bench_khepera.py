"""Benchmark the whole Khepera agent loop: robot-steps/s of SOM TD(0) (physics, batched sensors, 3-action
look-ahead, SOM update) at 1, 16 and 256 worlds, against a reference that reads the sensors with pymunk segment
queries one ray at a time, in the same process.

Usage: .venv/bin/python scripts/bench_khepera.py [--worlds 1 16 256] [--steps 100] [--ref-steps 10] [--repeats R]
       [--paired] [--stages] [--config khepera_fig6.yaml] [--quick]

Raw output: full runs write docs/benchmarks/bench_khepera.json (every printed line, the figures, machine info, load
average); ``--json PATH`` elsewhere; quick runs write nothing unless given ``--json``.

The loop is ``somtd.run.loop.train_steps`` on ``configs/khepera_fig6.yaml`` (``--config``; 30x30 SOM, winner
readout, online refinement) with A = 1 agent and E = W worlds. The reference runs the same learner, and replaces
the env's batched work by the straightforward version: the pymunk physics step plus the successor's and the 3
look-ahead poses' readings, each ray a ``segment_query_first``. Its rate is W / (learner time per step +
reference env time per step), both measured here; the learner time is the loop's time outside env.step and
env.model. Rates are by CPU time of this process (robust on a shared machine), and wall clock.

``--repeats R`` times R segments of ``--steps`` steps per world count and reports the medians. ``--paired`` adds,
interleaved with them on the same population, segments with the geometry's numpy reference path
(``ArenaGeometry.use_kernels = False``: ray casting, clearance, push-out in numpy, the floats of the kernels) and
reports the median of the per-repeat speed-ups. ``--stages`` times the stages of one ``train_steps`` step at the
largest world count (inclusive / exclusive CPU us per robot-step, wrappers around the env, physics, geometry,
learner and SOM calls; the wrappers add ~1 us per robot-step).

``--versus TREE --rounds N`` compares this checkout with another source tree (e.g. ``git archive`` of an older
commit, or of this one with some files swapped back): N rounds, each running this script once per tree in
turn as a fresh subprocess (``--worlds``, ``--steps``, ``--repeats``, ``--config`` as given, no reference), and
reports every round's loop rates and the median of the per-round ratios (this checkout / TREE). A separate
process per tree is the only way to run two versions of one package; alternating them pairs the rounds in time.
"""

from __future__ import annotations

import argparse
import functools
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))
import _bench_util as bu  # noqa: E402

import somtd.envs.khepera.env as kenv  # noqa: E402
import somtd.learners.td0 as td0  # noqa: E402
import somtd.values.som_value as sv  # noqa: E402
from somtd.config import load_config  # noqa: E402
from somtd.envs.khepera.geometry import ArenaGeometry  # noqa: E402
from somtd.envs.khepera.physics import PhysicsWorlds  # noqa: E402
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


def _population(worlds: int, config: str):
    cfg = load_config(
        config, [f"env.num_envs={worlds}", "pretrain.sample=2000", "pretrain.epochs=10", "episodes=1000000"]
    )
    pop = build_population(solo_configs(cfg))
    ls = initial_loop_state(pop)
    train_steps(pop, ls, should_stop=lambda s: s.step >= 20)  # warm-up (and the kernels' compilation)
    return pop, ls


def _segment(pop, ls, timer: _Timed, steps: int, kernels: bool) -> tuple[float, float, float, float]:
    """(CPU s, wall s, env CPU s, env wall s) of ``steps`` loop steps with the geometry kernels on or off."""
    ArenaGeometry.use_kernels = kernels
    try:
        env_cpu0, env_wall0, target = timer.cpu, timer.wall, ls.step + steps
        c0, w0 = time.process_time(), time.perf_counter()
        train_steps(pop, ls, should_stop=lambda s: s.step >= target)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        return cpu, wall, timer.cpu - env_cpu0, timer.wall - env_wall0
    finally:
        ArenaGeometry.use_kernels = True


def bench(
    worlds: int, steps: int, ref_steps: int, config: str = "khepera_fig6.yaml", repeats: int = 1, paired: bool = False
) -> dict[str, float]:
    pop, ls = _population(worlds, config)
    if paired:
        _segment(pop, ls, _Timed(pop.env), 5, kernels=False)  # warm-up of the numpy path
    timer = _Timed(pop.env)
    cpu, wall, env_cpu, env_wall, np_cpu = [], [], [], [], []
    for _ in range(repeats):
        c, w, e, ew = _segment(pop, ls, timer, steps, kernels=True)
        cpu.append(c)
        wall.append(w)
        env_cpu.append(e)
        env_wall.append(ew)
        if paired:
            np_cpu.append(_segment(pop, ls, timer, steps, kernels=False)[0])
    env = pop.env
    timer.seen = timer.seen[: steps * (1 + paired)]  # the first segment's states (and its numpy twin's)
    med = statistics.median
    learner_cpu = med((c - e) / steps for c, e in zip(cpu, env_cpu, strict=True))
    learner_wall = med((w - e) / steps for w, e in zip(wall, env_wall, strict=True))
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
    out = {
        "loop cpu": worlds * steps / med(cpu),
        "loop wall": worlds * steps / med(wall),
        "env share": med(e / c for e, c in zip(env_cpu, cpu, strict=True)),
        "reference cpu": worlds / (learner_cpu + ref_cpu),
        "reference wall": worlds / (learner_wall + ref_wall),
        "repeats": repeats,
    }
    if paired:
        out["numpy geometry cpu"] = worlds * steps / med(np_cpu)
        out["kernels over numpy geometry"] = med(n_ / k for n_, k in zip(np_cpu, cpu, strict=True))
    return out


def stages(worlds: int, steps: int, config: str) -> dict[str, dict[str, float]]:
    """Inclusive / exclusive CPU us per robot-step of the loop's stages (one wrapper per call, nesting tracked)."""
    incl: dict[str, float] = {}
    excl: dict[str, float] = {}
    calls: dict[str, int] = {}
    stack: list[float] = []
    undo = []

    def wrap(owner, name: str, label: str) -> None:
        f = getattr(owner, name)

        @functools.wraps(f)
        def g(*a, **k):
            t0 = time.process_time()
            stack.append(0.0)
            try:
                return f(*a, **k)
            finally:
                dt = time.process_time() - t0
                child = stack.pop()
                incl[label] = incl.get(label, 0.0) + dt
                excl[label] = excl.get(label, 0.0) + dt - child
                calls[label] = calls.get(label, 0) + 1
                if stack:
                    stack[-1] += dt

        undo.append((owner, name, owner.__dict__[name] if name in owner.__dict__ else None))
        setattr(owner, name, g)

    for n in ("model", "step", "_predict", "reset_worlds", "_out"):
        wrap(kenv.KheperaEnv, n, f"env.{n}")
    for n in ("sensor_values", "clearance", "push_out"):
        wrap(ArenaGeometry, n, f"geometry.{n}")
    wrap(PhysicsWorlds, "step", "physics.step")
    for n in ("act", "learn", "score", "targets"):
        wrap(td0.TD0Model, n, f"td0.{n}")
    wrap(td0, "epsilon_greedy", "td0.epsilon_greedy")
    for n in ("features", "update", "_h_rows", "winner_index", "winners_taken"):
        wrap(sv.SomValueMap, n, f"som.{n}")
    wrap(sv, "normalised_update", "som.normalised_update")
    wrap(sv, "winners", "som.winners")
    try:
        pop, ls = _population(worlds, config)
        for d in (incl, excl, calls):
            d.clear()
        target = ls.step + steps
        stack.append(0.0)
        c0 = time.process_time()
        train_steps(pop, ls, should_stop=lambda s: s.step >= target)
        total = time.process_time() - c0
    finally:
        for owner, name, orig in reversed(undo):
            if orig is None:
                delattr(owner, name)
            else:
                setattr(owner, name, orig)
    per = 1e6 / (steps * worlds)
    out = {k: {"calls": calls[k], "incl us": incl[k] * per, "excl us": excl[k] * per} for k in incl}
    out["loop (not wrapped)"] = {"calls": 0, "incl us": (total - stack[0]) * per, "excl us": (total - stack[0]) * per}
    out["total"] = {"calls": steps, "incl us": total * per, "excl us": 0.0}
    return out


def versus(tree: str, rounds: int, args: argparse.Namespace) -> dict:
    """Rounds of (this checkout, ``tree``) subprocess runs; per round the loop rates and their ratio."""
    runs: dict[str, list[dict]] = {"this": [], "versus": []}
    flags = ["--config", args.config, "--steps", str(args.steps), "--repeats", str(args.repeats), "--ref-steps", "1"]
    flags += ["--worlds", *map(str, args.worlds)]
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(rounds):
            for name, root in (("this", ROOT), ("versus", Path(tree).resolve())):
                out = Path(tmp) / f"{name}{i}.json"
                cmd = [sys.executable, str(root / "scripts" / "bench_khepera.py"), *flags, "--json", str(out)]
                subprocess.run(cmd, cwd=root, check=True, stdout=subprocess.DEVNULL)
                doc = json.loads(out.read_text())
                runs[name].append({"loadavg": doc["loadavg_start"], "by_worlds": doc["results"]["by_worlds"]})
    ratios = {
        w: statistics.median(
            a["by_worlds"][w]["loop cpu"] / b["by_worlds"][w]["loop cpu"]
            for a, b in zip(runs["this"], runs["versus"], strict=True)
        )
        for w in runs["this"][0]["by_worlds"]
    }
    return {"tree": tree, "rounds": rounds, "runs": runs, "median ratio this / versus (loop cpu)": ratios}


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
    ap.add_argument("--repeats", type=int, default=1, help="timed segments per world count (medians reported)")
    ap.add_argument("--paired", action="store_true", help="interleave segments with the numpy geometry path")
    ap.add_argument("--stages", action="store_true", help="stage timer at the largest world count")
    ap.add_argument("--versus", metavar="TREE", help="alternate whole runs with another source tree (see above)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds of --versus")
    bu.add_json_arg(ap, "bench_khepera")
    args = ap.parse_args()
    rec = bu.Recorder("bench_khepera", args.json, args.quick)
    if args.quick:
        args.worlds, args.steps, args.ref_steps, args.repeats = [1, 16], 10, 2, 1
    torch.set_num_threads(1)
    if args.versus:
        v = versus(args.versus, args.rounds, args)
        print(f"# this checkout vs {args.versus}: {args.config}, {args.steps} steps x {args.repeats} repeats per run")
        print("| round | worlds | this (cpu robot-steps/s) | versus | ratio | load at start (this / versus) |")
        print("|---|---|---|---|---|---|")
        for i, (a, b) in enumerate(zip(v["runs"]["this"], v["runs"]["versus"], strict=True)):
            for w in a["by_worlds"]:
                ra, rb = a["by_worlds"][w]["loop cpu"], b["by_worlds"][w]["loop cpu"]
                print(f"| {i} | {w} | {ra:,.0f} | {rb:,.0f} | {ra / rb:.2f}x | {a['loadavg']} / {b['loadavg']} |")
        for w, r in v["median ratio this / versus (loop cpu)"].items():
            print(f"median ratio at {w} worlds: {r:.2f}x")
        rec.add("versus", v)
        rec.write()
        return 0
    som = load_config(args.config).agent.som
    print(
        f"# Khepera agent loop ({args.config}: SOM TD(0), {som.rows}x{som.cols}, office arena), "
        f"torch {torch.__version__}, 1 thread, {args.steps} steps x {args.repeats} repeats, "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}"
    )
    head = "| worlds | loop robot-steps/s (cpu / wall) | env share | reference (cpu / wall) | speed-up (cpu) |"
    if args.paired:
        head += " numpy geometry (cpu) | kernels / numpy (paired) |"
    print(head)
    print("|---" * (head.count("|") - 1) + "|")
    rows = {}
    for w in args.worlds:
        r = rows[w] = bench(w, args.steps, args.ref_steps, args.config, args.repeats, args.paired)
        line = (
            f"| {w} | {r['loop cpu']:,.0f} / {r['loop wall']:,.0f} | {r['env share']:.0%} "
            f"| {r['reference cpu']:,.0f} / {r['reference wall']:,.0f} | {r['loop cpu'] / r['reference cpu']:.1f}x |"
        )
        if args.paired:
            line += f" {r['numpy geometry cpu']:,.0f} | {r['kernels over numpy geometry']:.2f}x |"
        print(line, flush=True)
    rec.add(
        "config",
        {
            "file": f"configs/{args.config}",
            "steps": args.steps,
            "ref_steps": args.ref_steps,
            "repeats": args.repeats,
            "paired": args.paired,
        },
    )
    rec.add("by_worlds", rows)
    if args.stages:
        w = max(args.worlds)
        st = stages(w, args.steps, args.config)
        print(f"\n# stages of one train_steps step at {w} worlds, CPU us per robot-step (inclusive / exclusive)")
        print("| stage | calls | inclusive | exclusive |")
        print("|---|---|---|---|")
        for k, v in sorted(st.items(), key=lambda kv: -kv[1]["incl us"]):
            print(f"| {k} | {v['calls']} | {v['incl us']:.2f} | {v['excl us']:.2f} |")
        rec.add("stages", {"worlds": w, "us_per_robot_step": st})
    rec.write()
    return 0


if __name__ == "__main__":
    sys.exit(main())
