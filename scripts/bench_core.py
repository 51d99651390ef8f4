"""Core benchmarks of somtd, each against a baseline run in the same process (figures for BENCHMARKS.md).

Usage:
    .venv/bin/python scripts/bench_core.py                 # full run, torch threads 1 and 2
    .venv/bin/python scripts/bench_core.py --threads 1     # one thread count
    .venv/bin/python scripts/bench_core.py --quick         # CI smoke: small sizes, a few seconds, no asserts

Raw output: full runs write docs/benchmarks/bench_core.json (every printed line, the figures, machine info, load
average); ``--json PATH`` elsewhere; quick runs write nothing unless given ``--json``.

Sections (every figure is the median of ``--repeats`` timings after warm-up; baselines and candidates run
interleaved, repeat by repeat, and ratios are the median of the per-repeat ratios, so load drift on a shared
machine hits both sides of a ratio alike):

1. ``winners``: best-matching-unit searches/s of ``somtd.som.winners`` for a 30x30 map of 8-D prototypes
   (N = 900, D = 8, A = 1) at batch M = 4096, against the fair baseline (one ``addmm`` of ||w||^2 - 2 x.w and
   numpy's argmin on the same scores); extra columns: the addmm alone and the old ``torch.cdist(x, w).argmin``
   baseline (torch's CPU argmin is 5-30x slower than numpy's). Effective GFLOP/s (the matmul form costs
   2 M N D FLOPs) as a fraction of a large sgemm measured in the same run.
2. ``env``: gridworld env-steps/s of the batched torch ``GridWorld`` (A = 1, E = 16384) against
   ``gymnasium.vector.SyncVectorEnv`` over ``LeanGridEnv`` (the fair baseline: a successor table, no action
   mask or info dict per step; 1024 envs, so it finishes in seconds), with the old baseline, the
   plain-Python ``GridWorldEnv`` that builds a mask and an info dict per step, as an extra column; rates are
   per env-step, so the ratio compares different batch sizes (each at a size it is used
   at). Random *valid* actions are recorded in an untimed pass and replayed (the dynamics are deterministic,
   so the replay visits the same states); ``step+choose`` also draws the valid action inside the loop.
3. ``train``: SOM-TD agent-steps/s of ``somtd.run.loop.train_steps`` (act + env step + TD(0) update +
   bookkeeping) for A x E = 1024 (A=1,E=1024; A=64,E=16; A=1024,E=1), readouts ``soft`` and ``winner`` of
   ``configs/gridworld.yaml`` (paper17, 10x10 SOM) and the look-up table of ``configs/gridworld_table.yaml``.
   The SOM is pre-trained once per shape as the config says; the other readout and the other thread counts
   load that map through ``value.load_state_dict`` (pre-training does not depend on the readout), so every
   row starts from the same map. One config is profiled (torch.profiler and cProfile, top 5 of each).

Nothing here asserts anything about speed; the targets (>= 2x the fair winner baseline, >= 50x the lean env) are
printed.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _bench_util as bu  # noqa: E402
from _bench_grid_env import LeanGridEnv, record_valid_actions  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


@dataclass
class Sizes:
    m: int = 4096  # winner-search batch
    n_side: int = 30  # map side (N = n_side^2)
    d: int = 8
    sgemm: int = 2048
    envs: int = 16384
    env_steps: int = 100
    sync_envs: int = 1024
    sync_steps: int = 40
    shapes: tuple[tuple[int, int], ...] = ((1, 1024), (64, 16), (1024, 1))
    train_steps: int = 40
    train_warmup_steps: int = 10
    train_min_steps: int = 5  # steps per timing at least ...
    train_budget_s: float = 0.4  # ... and otherwise about this long per timing
    pretrain_epochs: int | None = None  # None: the config's
    warmup: int = 2
    repeats: int = 7
    profile_steps: int = 30


QUICK = Sizes(
    m=512,
    n_side=30,
    d=8,
    sgemm=512,
    envs=1024,
    env_steps=20,
    sync_envs=32,
    sync_steps=10,
    shapes=((1, 64), (8, 8), (64, 1)),
    train_steps=3,
    train_warmup_steps=2,
    train_min_steps=2,
    pretrain_epochs=2,
    warmup=1,
    repeats=2,
    profile_steps=3,
)


# -- 1. winner search ----------------------------------------------------------------------------------------


def bench_winners(sz: Sizes) -> dict[str, Any]:
    """``winners`` against the fair baseline (one addmm of ||w||^2 - 2 x.w, numpy argmin) and, as extra
    columns, the old ``torch.cdist`` + argmin baseline and the addmm alone (the matmul part of the search)."""
    from somtd.som import winners

    n = sz.n_side * sz.n_side
    g = torch.Generator().manual_seed(0)
    x = torch.rand(1, sz.m, sz.d, generator=g)  # [A, M, D]
    w = torch.rand(1, n, sz.d, generator=g)  # [A, N, D]
    x2, w2 = x[0], w[0]  # [M, D], [N, D]
    w_sq = (w2 * w2).sum(-1)  # [N]
    score = torch.empty(sz.m, n)  # [M, N]

    def cand() -> torch.Tensor:
        return winners(x, w)[0]  # [A, M]

    def fair() -> np.ndarray:
        # what a competent user writes: the expanded form as one addmm, numpy's SIMD argmin on the scores
        torch.addmm(w_sq, x2, w2.T, beta=1.0, alpha=-2.0, out=score)  # [M, N]  ||w||^2 - 2 x.w
        return np.argmin(score.numpy(), axis=-1)  # [M]

    def matmul() -> torch.Tensor:
        return torch.addmm(w_sq, x2, w2.T, beta=1.0, alpha=-2.0, out=score)  # [M, N]

    def base() -> torch.Tensor:
        return torch.cdist(x, w).argmin(dim=-1)  # [A, M]

    agree = float((cand()[0].numpy() == fair()).mean())
    agree_cdist = float((cand() == base()).float().mean())
    # ~20 ms per timing at full size keeps the clock resolution and scheduler ticks out of the figure
    number = max(1, int(0.02 / max(bu.clock(cand, 3), 1e-6)))
    t = bu.interleaved(
        {"winners": cand, "addmm+np.argmin": fair, "addmm": matmul, "cdist+argmin": base},
        sz.warmup,
        sz.repeats,
        number,
    )
    gflops_peak = bu.sgemm_gflops(sz.sgemm, sz.warmup, sz.repeats)
    flops = 2.0 * sz.m * n * sz.d
    tw, tf, tb = bu.median(t["winners"]), bu.median(t["addmm+np.argmin"]), bu.median(t["cdist+argmin"])
    return {
        "searches_s": sz.m / tw,
        "fair_s": sz.m / tf,
        "cdist_s": sz.m / tb,
        "ratio": bu.paired_ratio(t["addmm+np.argmin"], t["winners"]),
        "ratio_cdist": bu.paired_ratio(t["cdist+argmin"], t["winners"]),
        "ratio_matmul": bu.paired_ratio(t["addmm"], t["winners"]),
        "gflops": flops / tw / 1e9,
        "sgemm": gflops_peak,
        "frac": flops / tw / 1e9 / gflops_peak,
        "frac_fair": flops / tf / 1e9 / gflops_peak,
        "agree": agree,
        "agree_cdist": agree_cdist,
        "ms": tw * 1e3,
        "spread": bu.spread(t["winners"]),
        "n": n,
    }


# -- 2. gridworld env ----------------------------------------------------------------------------------------


def bench_env(sz: Sizes) -> dict[str, Any]:
    import gymnasium

    from somtd.envs.gridworld import GridWorld, load_map
    from somtd.envs.gridworld_gym import GridWorldEnv

    gmap = load_map("paper17")
    max_steps = 1000
    env = GridWorld(gmap, 1, sz.envs, max_steps, seeds=torch.zeros(1, dtype=torch.int64))
    acts = record_valid_actions(env, sz.env_steps, seed=0)  # [T, A, E]
    u_all = torch.rand((sz.env_steps, 1, sz.envs, 4), generator=torch.Generator().manual_seed(1))  # [T, A, E, K]

    def batched() -> None:
        state, _ = env.reset()
        for i in range(sz.env_steps):
            state = env.step(state, acts[i]).state

    def batched_choose() -> None:
        state, _ = env.reset()
        for i in range(sz.env_steps):
            a = torch.where(env.valid_actions(state), u_all[i], -1.0).argmax(dim=-1)  # [A, E]
            state = env.step(state, a).state

    ns = sz.sync_envs
    sync_steps = min(sz.sync_steps, sz.env_steps)
    sync_acts = acts[:sync_steps, 0, :ns].numpy()  # [T, E'] the same valid actions as the first E' envs
    venv = gymnasium.vector.SyncVectorEnv(
        [lambda: GridWorldEnv(gmap, max_episode_steps=max_steps) for _ in range(ns)],
        autoreset_mode=gymnasium.vector.AutoresetMode.SAME_STEP,
    )
    lean = gymnasium.vector.SyncVectorEnv(
        [lambda: LeanGridEnv(gmap, max_steps) for _ in range(ns)],
        autoreset_mode=gymnasium.vector.AutoresetMode.SAME_STEP,
    )
    last: dict[str, np.ndarray] = {}

    def sync() -> None:
        obs, _ = venv.reset(seed=0)
        for i in range(sync_steps):
            obs, *_ = venv.step(sync_acts[i])
        last["obs"] = obs

    def sync_lean() -> None:
        obs, _ = lean.reset(seed=0)
        for i in range(sync_steps):
            obs, *_ = lean.step(sync_acts[i])
        last["lean"] = obs

    t = bu.interleaved(
        {"batched": batched, "choose": batched_choose, "lean": sync_lean, "sync": sync}, sz.warmup, sz.repeats
    )
    # sanity (not speed): the replay drove SyncVectorEnv through the same cells as the batched env
    state, _ = env.reset()
    for i in range(sync_steps):
        state = env.step(state, acts[i]).state
    same = bool(np.allclose(env.cell_obs(state.cell)[0, :ns].numpy(), last["obs"]))
    same = same and bool(np.allclose(last["lean"], last["obs"]))
    venv.close()
    lean.close()
    rb = sz.envs * sz.env_steps / bu.median(t["batched"])
    rc = sz.envs * sz.env_steps / bu.median(t["choose"])
    rs = ns * sync_steps / bu.median(t["sync"])
    rl = ns * sync_steps / bu.median(t["lean"])

    def paired(cand: str, base: str) -> float:
        """Median per-repeat ratio of per-env-step rates."""
        return bu.median(
            [(sz.envs * sz.env_steps / b) / (ns * sync_steps / s) for b, s in zip(t[cand], t[base], strict=True)]
        )

    return {
        "batched": rb,
        "choose": rc,
        "sync": rs,
        "lean": rl,
        "ratio": paired("batched", "lean"),
        "ratio_choose": paired("choose", "lean"),
        "ratio_old": paired("batched", "sync"),
        "ratio_choose_old": paired("choose", "sync"),
        "same": same,
        "spread": bu.spread(t["batched"]),
        "sync_steps": sync_steps,
    }


# -- 3. SOM-TD training loop ---------------------------------------------------------------------------------

KINDS = ("soft", "winner", "table")


def _config(kind: str, a: int, e: int, pretrain_epochs: int | None) -> Any:
    from somtd.config import load_config

    ov = [f"agents={a}", f"env.num_envs={e}", "episodes=4000"]  # enough; the config caps episode-row memory
    if kind == "table":
        return load_config(ROOT / "configs" / "gridworld_table.yaml", ov)
    ov.append(f"agent.som.readout={kind}")
    if pretrain_epochs is not None:
        ov.append(f"pretrain.epochs={pretrain_epochs}")
    return load_config(ROOT / "configs" / "gridworld.yaml", ov)


class TrainCase:
    """One population and its loop state; ``run(n)`` advances it by n steps of ``train_steps``."""

    def __init__(self, kind: str, a: int, e: int, som_state: dict[str, torch.Tensor] | None, sz: Sizes):
        from somtd.population import build_population, solo_configs
        from somtd.run.loop import initial_loop_state

        self.kind, self.a, self.e = kind, a, e
        t0 = time.perf_counter()
        epochs = 0 if (kind != "table" and som_state is not None) else sz.pretrain_epochs
        self.pop = build_population(solo_configs(_config(kind, a, e, epochs)))
        if kind != "table" and som_state is not None:
            self.pop.value.load_state_dict(som_state)
        self.build_s = time.perf_counter() - t0
        self.ls = initial_loop_state(self.pop)

    def run(self, n: int) -> None:
        from somtd.run.loop import train_steps

        target = self.ls.step + n
        train_steps(self.pop, self.ls, should_stop=lambda s: s.step >= target)
        if self.ls.step != target:
            raise RuntimeError(f"train_steps stopped at step {self.ls.step}, expected {target}")

    @property
    def name(self) -> str:
        return f"A={self.a},E={self.e},{self.kind}"


def pretrained_maps(sz: Sizes) -> dict[tuple[int, int], tuple[dict[str, torch.Tensor], float]]:
    """Per shape, the phase-1 SOM state (w, v, tau) as the config builds it, and the build seconds."""
    out = {}
    for a, e in sz.shapes:
        case = TrainCase("soft", a, e, None, sz)
        out[(a, e)] = (case.pop.value.state_dict(), case.build_s)
    return out


def bench_train(sz: Sizes, maps: dict) -> list[dict[str, Any]]:
    cases = [TrainCase(k, a, e, maps[(a, e)][0] if k != "table" else None, sz) for a, e in sz.shapes for k in KINDS]
    steps = {}
    for c in cases:
        c.run(sz.train_warmup_steps)
        # steps per timing: up to sz.train_steps, fewer when a step is slow (two threads on a loaded 2-core
        # machine can be 30x slower), so one timing stays near sz.train_budget_s
        per_step = bu.clock(lambda c=c: c.run(1), 2)
        steps[c.name] = max(sz.train_min_steps, min(sz.train_steps, int(sz.train_budget_s / max(per_step, 1e-9))))
    fns = {c.name: (lambda c=c: c.run(steps[c.name])) for c in cases}
    t = bu.interleaved(fns, 0, sz.repeats)
    rows = []
    for c in cases:
        n = steps[c.name]
        med = bu.median(t[c.name])
        rows.append(
            {
                "name": c.name,
                "a": c.a,
                "e": c.e,
                "kind": c.kind,
                "rate": c.a * c.e * n / med,
                "steps": n,
                "ms_step": med / n * 1e3,
                "spread": bu.spread(t[c.name]),
                "episodes": len(c.ls.rows),
            }
        )
    return rows


def profile_case(sz: Sizes, maps: dict, kind: str, a: int, e: int, top: int = 5) -> str:
    from torch.profiler import ProfilerActivity, profile

    case = TrainCase(kind, a, e, maps[(a, e)][0] if kind != "table" else None, sz)
    case.run(sz.train_warmup_steps)
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        case.run(sz.profile_steps)
    ev = sorted(prof.key_averages(), key=lambda x: x.self_cpu_time_total, reverse=True)
    total = sum(x.self_cpu_time_total for x in ev) or 1.0
    out = [
        f"profile {case.name}, {sz.profile_steps} steps, torch threads {torch.get_num_threads()}",
        f"  torch.profiler, top {top} ops by self CPU time:",
    ]
    for x in ev[:top]:
        out.append(
            f"    {x.key:<28} {x.self_cpu_time_total / 1e3:9.2f} ms"
            f"  {100 * x.self_cpu_time_total / total:5.1f}%"
            f"  {x.count:6d} calls"
        )
    pr = cProfile.Profile()
    pr.enable()
    case.run(sz.profile_steps)
    pr.disable()
    st = pstats.Stats(pr)
    tot = st.total_tt or 1.0  # type: ignore[attr-defined]
    items = sorted(st.stats.items(), key=lambda kv: kv[1][2], reverse=True)  # type: ignore[attr-defined]
    out.append(f"  cProfile, top {top} functions by own time (total {tot * 1e3:.1f} ms):")
    for (file, line, fn), (_cc, nc, tt, _ct, _callers) in items[:top]:
        where = f"{Path(file).name}:{line}({fn})" if file != "~" else fn
        out.append(f"    {where:<52} {tt * 1e3:9.2f} ms  {100 * tt / tot:5.1f}%  {nc:6d} calls")
    cum = sorted(((k, v) for k, v in st.stats.items() if "somtd" in k[0]), key=lambda kv: kv[1][3], reverse=True)  # type: ignore[attr-defined]
    out.append(f"  cProfile, top {top} somtd functions by cumulative time:")
    for (file, line, fn), (_cc, nc, _tt, ct, _callers) in cum[:top]:
        rel = Path(file).resolve()
        rel_s = str(rel.relative_to(ROOT)) if rel.is_relative_to(ROOT) else rel.name
        out.append(
            f"    {rel_s}:{line}({fn})".ljust(56) + f" {ct * 1e3:9.2f} ms  {100 * ct / tot:5.1f}%  {nc:6d} calls"
        )
    return "\n".join(out)


# -- main ----------------------------------------------------------------------------------------------------


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", default="1,2", help="comma-separated torch thread counts (default 1,2)")
    ap.add_argument("--quick", action="store_true", help="tiny sizes, a few seconds (CI smoke; no speed asserts)")
    ap.add_argument("--repeats", type=int, default=None, help="timed repeats per figure (median reported)")
    ap.add_argument("--sections", default="winners,env,train", help="subset of winners,env,train")
    ap.add_argument(
        "--pretrain-epochs",
        type=int,
        default=None,
        help="override pretrain.epochs of the SOM (default: the config's; A=1024 takes ~30-60 s)",
    )
    ap.add_argument("--profile", default="soft:1:1024", help="kind:A:E of the profiled train case ('' = none)")
    bu.add_json_arg(ap, "bench_core")
    args = ap.parse_args()
    rec = bu.Recorder("bench_core", args.json, args.quick)
    sz = QUICK if args.quick else Sizes()
    if args.repeats is not None:
        sz.repeats = args.repeats
    if args.pretrain_epochs is not None:
        sz.pretrain_epochs = args.pretrain_epochs
    threads = [int(t) for t in args.threads.split(",") if t.strip()]
    sections = {s.strip() for s in args.sections.split(",") if s.strip()}
    info = bu.machine_info()
    cmd = " ".join([".venv/bin/python", "scripts/bench_core.py", *sys.argv[1:]])
    print(f"# somtd core benchmarks{' (QUICK: smoke sizes, figures not meaningful)' if args.quick else ''}")
    print(f"command: {cmd}")
    print(
        f"date: {info['date']}  torch {info['torch']}  python {info['python']}  nproc {info['nproc']}  "
        f"cpu: {info['cpu']}  loadavg at start: {info['loadavg']}"
    )
    print(f"threads: {threads}  repeats: {sz.repeats} (median; baselines interleaved per repeat)")
    t_start = time.perf_counter()

    maps: dict = {}
    if "train" in sections:
        torch.set_num_threads(1)
        maps = pretrained_maps(sz)
        for (a, e), (_, secs) in maps.items():
            print(f"phase-1 SOM pre-training A={a},E={e}: {secs:.2f} s (untimed setup)")

    res: dict[int, dict[str, Any]] = {}
    for th in threads:
        torch.set_num_threads(th)
        r: dict[str, Any] = {}
        print(f"\n## torch threads = {th}  (loadavg {bu.machine_info()['loadavg']})")
        if "winners" in sections:
            w = r["winners"] = bench_winners(sz)
            print(
                f"winners  N={w['n']} D={sz.d} M={sz.m}: {bu.fmt_rate(w['searches_s'])} searches/s "
                f"({w['ms']:.3f} ms/batch, spread {w['spread']:.0%}) | "
                f"addmm+np.argmin (fair baseline) {bu.fmt_rate(w['fair_s'])}/s -> {w['ratio']:.2f}x (target >= 2x) | "
                f"addmm alone {w['ratio_matmul']:.2f}x | old baseline cdist+argmin {bu.fmt_rate(w['cdist_s'])}/s -> "
                f"{w['ratio_cdist']:.2f}x | {w['gflops']:.1f} GFLOP/s = {w['frac']:.1%} of sgemm "
                f"{sz.sgemm}^3 {w['sgemm']:.1f} GFLOP/s (target >= 40%; fair baseline {w['frac_fair']:.1%}) | "
                f"same winners as the fair baseline: {w['agree']:.2%}, as cdist: {w['agree_cdist']:.2%}"
            )
        if "env" in sections:
            v = r["env"] = bench_env(sz)
            print(
                f"env      GridWorld E={sz.envs}: {bu.fmt_rate(v['batched'])} env-steps/s "
                f"(replayed valid actions, "
                f"spread {v['spread']:.0%}), {bu.fmt_rate(v['choose'])}/s with the choice in the loop | "
                f"SyncVectorEnv x lean env E={sz.sync_envs} (fair baseline): {bu.fmt_rate(v['lean'])}/s -> "
                f"{v['ratio']:.0f}x ({v['ratio_choose']:.0f}x with choice; target >= 50x; per env-step rates at "
                f"different E) | old baseline SyncVectorEnv x GridWorldEnv {bu.fmt_rate(v['sync'])}/s -> "
                f"{v['ratio_old']:.0f}x ({v['ratio_choose_old']:.0f}x) | "
                f"trajectories agree: {v['same']}"
            )
        if "train" in sections:
            rows = r["train"] = bench_train(sz, maps)
            for row in rows:
                print(
                    f"train    {row['name']:<22} {bu.fmt_rate(row['rate']):>7} agent-steps/s  "
                    f"{row['ms_step']:8.3f} ms/step  spread {row['spread']:.0%}  "
                    f"({row['steps']} steps/timing, "
                    f"{row['episodes']} episodes done)"
                )
        res[th] = r
    if "train" in sections and args.profile:
        kind, a, e = args.profile.split(":")
        if args.quick:
            a, e = str(sz.shapes[0][0]), str(sz.shapes[0][1])
        torch.set_num_threads(threads[0])
        print()
        print(profile_case(sz, maps, kind, int(a), int(e)))

    # -- summary -------------------------------------------------------------------------------------------
    print("\n## Best thread count (higher is better)")
    if len(threads) > 1:
        keys: list[tuple[str, Any]] = []
        if "winners" in sections:
            keys.append(("winners searches/s", lambda r: r["winners"]["searches_s"]))
        if "env" in sections:
            keys.append(("GridWorld env-steps/s", lambda r: r["env"]["batched"]))
        if "train" in sections:
            for i, row in enumerate(res[threads[0]]["train"]):
                keys.append((f"train {row['name']}", lambda r, i=i: r["train"][i]["rate"]))
        for label, fn in keys:
            vals = {th: fn(res[th]) for th in threads}
            best = max(vals, key=vals.get)  # type: ignore[arg-type]
            print(
                f"  {label:<34} "
                + "  ".join(f"{th}t {bu.fmt_rate(v)}" for th, v in vals.items())
                + f"  -> best {best} thread(s) ({vals[best] / min(vals.values()):.2f}x)"
            )
    else:
        print("  (one thread count measured)")

    print("\n## Markdown for BENCHMARKS.md\n")
    print(
        f"`{cmd}` — {info['date']}, torch {info['torch']}, nproc {info['nproc']} ({info['cpu']}), "
        f"loadavg at start {info['loadavg']}{', QUICK sizes' if args.quick else ''}\n"
    )
    rows_md = []
    for th in threads:
        r = res[th]
        if "winners" in r:
            w = r["winners"]
            rows_md.append(
                [
                    f"winner search N={w['n']} D={sz.d} M={sz.m}",
                    th,
                    f"{bu.fmt_rate(w['searches_s'])}/s",
                    f"addmm + numpy argmin {bu.fmt_rate(w['fair_s'])}/s",
                    f"{w['ratio']:.2f}x",
                    ">= 2x, >= 40% of sgemm",
                    f"{w['frac']:.1%} of sgemm {w['sgemm']:.0f} GFLOP/s; old cdist+argmin {w['ratio_cdist']:.2f}x",
                ]
            )
        if "env" in r:
            v = r["env"]
            rows_md.append(
                [
                    f"GridWorld env-steps E={sz.envs}",
                    th,
                    f"{bu.fmt_rate(v['batched'])}/s",
                    f"SyncVectorEnv x lean env E={sz.sync_envs} {bu.fmt_rate(v['lean'])}/s",
                    f"{v['ratio']:.0f}x",
                    ">= 50x",
                    f"{v['ratio_choose']:.0f}x with action choice in loop; old GridWorldEnv baseline "
                    f"{v['ratio_old']:.0f}x",
                ]
            )
        for row in r.get("train", []):
            rows_md.append(
                [
                    f"SOM-TD train_steps {row['name']}",
                    th,
                    f"{bu.fmt_rate(row['rate'])}/s",
                    "",
                    "",
                    "",
                    f"{row['ms_step']:.2f} ms/step",
                ]
            )
    print(bu.markdown_table(["benchmark", "threads", "rate", "baseline", "ratio", "target", "note"], rows_md))
    print(f"\n(total {time.perf_counter() - t_start:.1f} s)")
    rec.add("sizes", asdict(sz))
    rec.add("sections", sorted(sections))
    rec.add("by_threads", res)
    rec.write()


if __name__ == "__main__":
    main()
