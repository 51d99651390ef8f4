#!/usr/bin/env python
"""Cost of Dyna planning with SOM values (issue 17): SOM TD(0) + planning 4x16 against no planning, paper17.

Both populations are built from ``configs/gridworld.yaml`` (paper17, 10x10 SOM, soft readout by default) with
A agents (seeds 0..A-1) and the same pre-trained map (loaded into both, so pre-training is not timed). Each
repeat advances both by the same number of ``train_steps`` steps, interleaved, and the figure is the median
over repeats of the per-repeat ratio of wall times (planning / none): the cost per step. (Planning changes
what is learned, hence episode lengths; the per-step cost is the like-for-like figure. The issue's goal is
<= 2x.) ``--readout winner`` measures the paper's readout.

Usage: .venv/bin/python scripts/bench_planning.py [--quick] [--agents 20] [--readout soft|winner]

Raw output: full runs write docs/benchmarks/bench_planning.json (every printed line, the figures, machine info, load
average); ``--json PATH`` elsewhere; quick runs write nothing unless given ``--json``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))
import _bench_util as bu  # noqa: E402


def _population(readout: str, agents: int, planning: tuple[int, int] | None, state: dict | None):
    """A population of ``agents`` on paper17 and its loop state; ``state`` is a pre-trained SOM to load."""
    from somtd.config import load_config
    from somtd.population import build_population, solo_configs
    from somtd.run.loop import initial_loop_state

    ov = [f"agents={agents}", "episodes=20000", f"agent.som.readout={readout}"]
    if state is not None:
        ov.append("pretrain.epochs=0")
    if planning is not None:
        ov += [f"agent.planning.steps={planning[0]}", f"agent.planning.batch={planning[1]}"]
    pop = build_population(solo_configs(load_config(ROOT / "configs" / "gridworld.yaml", ov)))
    if state is not None:
        pop.value.load_state_dict(state)
    return pop, initial_loop_state(pop)


def main() -> None:
    """Run the comparison and print the ratio with its command, date and load average."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="few steps and repeats (CI smoke; asserts nothing)")
    ap.add_argument("--agents", type=int, default=20, help="agents (seeds) trained together (default 20)")
    ap.add_argument("--readout", default="soft", choices=("soft", "winner"))
    ap.add_argument("--steps", type=int, default=None, help="train steps per timing (default 400, quick 50)")
    ap.add_argument("--repeats", type=int, default=None, help="timed repeats (default 7, quick 2)")
    bu.add_json_arg(ap, "bench_planning")
    args = ap.parse_args()
    rec = bu.Recorder("bench_planning", args.json, args.quick)
    torch.set_num_threads(1)
    from somtd.run.loop import train_steps

    steps = args.steps or (50 if args.quick else 400)
    repeats = args.repeats or (2 if args.quick else 7)
    base_pop, _ = _population(args.readout, args.agents, None, None)
    state = base_pop.value.state_dict()
    cases = {
        "none": _population(args.readout, args.agents, None, state),
        "planning 4x16": _population(args.readout, args.agents, (4, 16), state),
    }

    def run(name: str) -> float:
        pop, ls = cases[name]
        target = ls.step + steps
        t = time.perf_counter()
        train_steps(pop, ls, should_stop=lambda s: s.step >= target)
        return time.perf_counter() - t

    for name in cases:
        run(name)  # warm-up (and fills the planning buffer)
    times: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(repeats):
        for name in cases:
            times[name].append(run(name))
    ratio = statistics.median(p / n for p, n in zip(times["planning 4x16"], times["none"], strict=True))
    print(
        f"`{' '.join([Path(sys.executable).name, *sys.argv])}` — {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}"
    )
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}, torch {torch.__version__}, 1 thread")
    print(
        f"paper17, {args.readout} readout, A={args.agents} agents, {steps} train steps per timing, {repeats} repeats\n"
    )
    print("| case | seconds per timing (median) | agent-steps/s |")
    print("|---|---:|---:|")
    for name, ts in times.items():
        med = statistics.median(ts)
        print(f"| {name} | {med:.3f} | {args.agents * steps / med:,.0f} |")
    verdict = "MET" if ratio <= 2 else "MISSED"
    print(f"\nplanning / none, paired median: {ratio:.2f}x ({verdict}: goal <= 2x)")
    rec.add(
        "config",
        {"map": "paper17", "readout": args.readout, "agents": args.agents, "steps": steps, "repeats": repeats},
    )
    rec.add("seconds_per_timing", times)
    rec.add("agent_steps_s", {k: args.agents * steps / statistics.median(v) for k, v in times.items()})
    rec.add("ratio_planning_over_none", ratio)
    rec.add("goal", "<= 2x")
    rec.write()


if __name__ == "__main__":
    main()
