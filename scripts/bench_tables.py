#!/usr/bin/env python
"""The issue-17, Khepera-loop, Khepera-env and sweep tables of BENCHMARKS.md, from the raw output (docs/benchmarks).

Each row names the JSON file (and the command that wrote it, recorded inside); nothing here is typed by hand.
Usage: .venv/bin/python scripts/bench_tables.py [--table issue17|khepera_loop|khepera_env|sweep] [--dir docs/benchmarks]
(prints Markdown)
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _load(d: Path, name: str) -> dict | None:
    p = d / f"{name}.json"
    return json.loads(p.read_text()) if p.exists() else None


def _src(doc: dict, name: str) -> str:
    cmd = doc["command"].replace(".venv/bin/python ", "")
    return f"`{cmd}` -> `docs/benchmarks/{name}.json` ({doc['machine']['date']}, load {doc['loadavg_start']})"


def _verdict(ok: bool) -> str:
    return "**met**" if ok else "**not met**"


def issue17_rows(d: Path) -> list[list[str]]:
    """Rows (workload, source, measured, goal, verdict) of every issue-17 figure whose JSON exists."""
    rows: list[list[str]] = []
    core = _load(d, "bench_core")
    if core is not None:
        w = core["results"]["by_threads"].get("1", {}).get("winners")
        if w:
            ok = w["ratio"] >= 2 and w["frac"] >= 0.4
            rows.append(
                [
                    "winner search 900x8, batch 4096, 1 thread, vs addmm + numpy argmin",
                    _src(core, "bench_core"),
                    f"**{w['ratio']:.2f}x**; {w['frac']:.1%} of the sgemm rate of the same run "
                    f"({w['sgemm']:.0f} GFLOP/s; fair baseline {w['frac_fair']:.1%}); {w['searches_s'] / 1e6:.2f}M "
                    f"searches/s",
                    ">= 2x and >= 40% of sgemm",
                    _verdict(ok) + ("" if ok else f" ({'ratio met, ' if w['ratio'] >= 2 else ''}sgemm share not)"),
                ]
            )
        v = core["results"]["by_threads"].get("1", {}).get("env")
        if v:
            rows.append(
                [
                    "gridworld env, E = 16384, vs SyncVectorEnv x lean env",
                    _src(core, "bench_core"),
                    f"**{v['ratio']:.0f}x** replayed actions, {v['ratio_choose']:.0f}x with the choice in the loop; "
                    f"old baseline {v['ratio_old']:.0f}x / {v['ratio_choose_old']:.0f}x",
                    ">= 50x",
                    _verdict(v["ratio"] >= 50),
                ]
            )
    som = _load(d, "bench_som")
    if som is not None:
        for w in som["results"].get("winners", []):
            rows.append(
                [
                    f"winner search {w['name']}, 1 thread, vs addmm + numpy argmin",
                    _src(som, "bench_som"),
                    f"{w['ratio_vs_fair']:.2f}x, {w['frac_of_matmul']:.1%} of the matmul rate",
                    ">= 2x, >= 40%" if "4096" in w["name"] else "(not a goal)",
                    _verdict(w["ratio_vs_fair"] >= 2 and w["frac_of_matmul"] >= 0.4) if "4096" in w["name"] else "",
                ]
            )
        for key, label, goal in (
            ("online_population_ratio_vs_minisom", "64 maps x 30x30x8 online rule, one epoch, vs MiniSom x64", 30),
            ("online_single_map_ratio_vs_minisom", "single 30x30 map online rule vs MiniSom", 20),
        ):
            r = {k: v for k, v in som["results"].get(key, {}).items() if k.startswith("somtd")}
            if r:
                one = r.get("somtd 1t")
                rows.append(
                    [
                        label,
                        _src(som, "bench_som"),
                        ", ".join(f"{k.split()[1].replace('t', ' thread(s)')}: **{v:.1f}x**" for k, v in r.items()),
                        f">= {goal}x on 1 core",
                        _verdict(one is not None and one >= goal),
                    ]
                )
    for name, label in (("bench_planning", "soft readout"), ("bench_planning_winner", "winner readout")):
        doc = _load(d, name)
        if doc is not None:
            r = doc["results"]
            c = r["config"]
            rows.append(
                [
                    f"SOM TD(0) + planning 4x16 vs none, paper17, {label}, A = {c['agents']}",
                    _src(doc, name),
                    f"**{r['ratio_planning_over_none']:.2f}x** per step ({c['steps']} steps x {c['repeats']} "
                    "interleaved repeats)",
                    "<= 2x",
                    _verdict(r["ratio_planning_over_none"] <= 2),
                ]
            )
    for name, goal in (("bench_khepera", True), ("bench_khepera_driving", False)):
        kh = _load(d, name)
        r = None if kh is None else kh["results"]["by_worlds"].get("256")
        if r:
            kh_config = kh["results"].get("config", {}).get("file", "configs/khepera.yaml")
            paired = (
                f"; geometry kernels {r['kernels over numpy geometry']:.2f}x its numpy path (paired)"
                if "kernels over numpy geometry" in r
                else ""
            )
            rows.append(
                [
                    f"Khepera full loop, 256 worlds (`{kh_config}`)"
                    if goal
                    else f"same, the driving robot (`{kh_config}`)",
                    _src(kh, name),
                    f"**{r['loop cpu'] / 1e3:.1f}k robot-steps/s** by CPU time ({r['loop wall'] / 1e3:.1f}k wall), "
                    f"env share {r['env share']:.0%}, {r['loop cpu'] / r['reference cpu']:.1f}x the reference{paired}",
                    ">= 100k robot-steps/s" if goal else "(reported, not a goal)",
                    _verdict(r["loop cpu"] >= 100e3) if goal else "",
                ]
            )
    for name, what in (
        ("bench_khepera_versus", "this round's env kernels vs the env before them"),
        ("bench_khepera_versus_learner", "the winner readout's learner and loop kernels vs the tree before them"),
        ("bench_khepera_versus_learner_driving", "the driving robot (`configs/khepera.yaml`), the same vs that tree"),
    ):
        vs = _load(d, name)
        if vs is None:
            continue
        v = vs["results"]["versus"]
        for w, ratio in v["median ratio this / versus (loop cpu)"].items():
            rows.append(
                [
                    f"Khepera full loop, {w} worlds, {what}",
                    _src(vs, name),
                    f"**{ratio:.2f}x** (median of {v['rounds']} alternating whole runs per tree)",
                    "(progress toward the 100k goal)",
                    "",
                ]
            )
    return rows


def khepera_loop_table(d: Path) -> list[str] | None:
    """The whole-loop table (issue 3 / 17) from bench_khepera.json (+ the driving robot's file), or None."""
    doc = _load(d, "bench_khepera")
    if doc is None:
        return None
    c = doc["results"]["config"]
    rows = doc["results"]["by_worlds"]
    paired = any("numpy geometry cpu" in r for r in rows.values())
    head = "| worlds | loop robot-steps/s (CPU / wall) | env share of the loop | reference (CPU / wall) | speed-up |"
    if paired:
        head += " numpy geometry (CPU) | kernels / numpy geometry (paired) |"
    out = [
        f"{_src(doc, 'bench_khepera')}; `{c['file']}`, {c['steps']} steps x {c.get('repeats', 1)} repeats "
        "(medians), robot-steps/s by CPU time / wall clock:",
        "",
        head + " target |",
        "|---" * (head.count("|")) + "|",
    ]
    for w, r in rows.items():
        cells = [
            w,
            f"{r['loop cpu']:,.0f} / {r['loop wall']:,.0f}",
            f"{r['env share']:.0%}",
            f"{r['reference cpu']:,.0f} / {r['reference wall']:,.0f}",
            f"{r['loop cpu'] / r['reference cpu']:.1f}x",
        ]
        if paired:
            cells += [f"{r['numpy geometry cpu']:,.0f}", f"{r['kernels over numpy geometry']:.2f}x"]
        cells.append(">= 100k/s (issue 17)" if w == "256" else "")
        out.append("| " + " | ".join(cells) + " |")
    drv = _load(d, "bench_khepera_driving")
    if drv is not None:
        for w, r in drv["results"]["by_worlds"].items():
            out += [
                "",
                f"The driving robot: {_src(drv, 'bench_khepera_driving')}; "
                f"`{drv['results']['config']['file']}` at {w} worlds: **{r['loop cpu']:,.0f}** robot-steps/s by CPU "
                f"time ({r['loop wall']:,.0f} wall), env share {r['env share']:.0%}, "
                f"{r['loop cpu'] / r['reference cpu']:.1f}x the reference"
                + (
                    f"; numpy geometry {r['numpy geometry cpu']:,.0f}, kernels {r['kernels over numpy geometry']:.2f}x "
                    "(paired)."
                    if "numpy geometry cpu" in r
                    else "."
                ),
            ]
    st = doc["results"].get("stages")
    if st is not None:
        out += [
            "",
            f"Where a robot-step goes at {st['worlds']} worlds (`--stages`, same run; CPU us per robot-step, "
            "inclusive of the calls below a stage / exclusive):",
            "",
            "| stage | calls | inclusive | exclusive |",
            "|---|---|---|---|",
        ]
        for k, v in sorted(st["us_per_robot_step"].items(), key=lambda kv: -kv[1]["incl us"]):
            out.append(f"| {k} | {v['calls']} | {v['incl us']:.2f} | {v['excl us']:.2f} |")
    return out


def khepera_env_table(d: Path) -> list[str] | None:
    """The env-alone table (issue 3) from bench_khepera_env.json, or None."""
    doc = _load(d, "bench_khepera_env")
    if doc is None:
        return None
    c = doc["results"]["config"]
    out = [
        f"{_src(doc, 'bench_khepera_env')}; arena {c['arena']}, policy {c['policy']}, {c['steps']} steps "
        f"({c['ref_steps']} for the reference), robot-steps/s by CPU time / wall clock:",
        "",
        "| worlds | step | model | step+model | reference (segment queries) | speed-up (cpu) |",
        "|---|---|---|---|---|---|",
    ]
    paired = bool(c.get("paired"))
    if paired:
        out[2] += " step+model, numpy geometry | kernels / numpy geometry (paired) |"
        out[3] += "---|---|"
    for w, r in doc["results"]["by_worlds"].items():
        cells = [f"{r[k + ' cpu']:,.0f} / {r[k + ' wall']:,.0f}" for k in ("step", "model", "step+model", "reference")]
        line = f"| {w} | " + " | ".join(cells) + f" | {r['step+model cpu'] / r['reference cpu']:.1f}x |"
        if paired:
            line += f" {r['step+model numpy geometry cpu']:,.0f} | {r['kernels over numpy geometry']:.2f}x |"
        out.append(line)
    return out


def sweep_table(d: Path) -> list[str] | None:
    """The population-vs-sequential sweep table (issue 4) from bench_sweep.json, or None."""
    doc = _load(d, "bench_sweep")
    if doc is None:
        return None
    p, o = doc["results"]["population"], doc["results"]["optuna"]
    out = [
        f"{_src(doc, 'bench_sweep')}; {p['members']} members, {p['episodes']} episodes in all, the same members "
        f"both ways (identical episodes: {p['same_episodes']}):",
        "",
        "| | wall time | episodes/s |",
        "|---|---|---|",
        f"| one population of {p['members']} members | {p['population_s']:.2f} s | "
        f"{p['episodes'] / p['population_s']:,.0f} |",
        f"| the members one after another, same process | {p['sequential_s']:.2f} s | "
        f"{p['episodes'] / p['sequential_s']:,.0f} |",
        f"| speed-up | **{p['speedup']:.1f}x** (target >= 20x) | |",
        "",
        f"Optuna {o['optuna']} per trial (TPE, 2 parameters, {o['trials']} trials): "
        + "; ".join(f"{k.replace(' ms/trial', '')} {v:.1f} ms" for k, v in o.items() if k.endswith("ms/trial"))
        + ".",
    ]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dir", default=str(ROOT / "docs" / "benchmarks"))
    ap.add_argument("--table", default="issue17", choices=("issue17", "khepera_loop", "khepera_env", "sweep"))
    args = ap.parse_args()
    if args.table != "issue17":
        tables = {"khepera_loop": khepera_loop_table, "khepera_env": khepera_env_table, "sweep": sweep_table}
        lines = tables[args.table](Path(args.dir))
        if lines is None:
            print(f"no raw output for {args.table} under {args.dir}", file=sys.stderr)
            return 2
        print("\n".join(lines))
        return 0
    rows = issue17_rows(Path(args.dir))
    if not rows:
        print(f"no raw output under {args.dir}", file=sys.stderr)
        return 2
    print("| workload (issue 17 goal) | command -> raw output | measured | goal | verdict |")
    print("|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
