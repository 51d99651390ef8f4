"""The docs/results tables, generated from the raw JSON the reproduce scripts commit.

Each ``*_table`` function takes the parsed raw JSON of one script and returns the markdown it writes, so a
table can be regenerated (and checked, ``tests/integration/test_results_tables.py``) without rerunning
anything. The scripts call these functions; nothing here trains.

Raw JSON layout (every file): ``{"meta": {...}, ...}`` where ``meta`` holds the command, date, torch version,
threads, first seed, seeds and episodes. Per-agent lists are in seed order (seed ``meta.seed0 + k``).
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path
from typing import Any

HELD_OUT = "Seeds {first}-{last} (held out: defaults were tuned on seeds below 1000; agent k uses seed {first} + k)."


def quartiles(xs: list[float]) -> tuple[float, float, float]:
    """Lower quartile, median and upper quartile (inclusive method; one value: itself three times)."""
    if len(xs) == 1:
        return xs[0], xs[0], xs[0]
    q = statistics.quantiles(xs, n=4, method="inclusive")
    return q[0], statistics.median(xs), q[2]


def mwu(a: list[float], b: list[float]) -> float | None:
    """Two-sided Mann-Whitney U p-value; None without scipy or with an empty side."""
    try:
        from scipy.stats import mannwhitneyu
    except ImportError:
        return None
    if not a or not b:
        return None
    return float(mannwhitneyu(a, b, alternative="two-sided").pvalue)


def fmt_p(p: float | None) -> str:
    """A p-value with three significant digits, '-' for none."""
    return "-" if p is None else f"{p:.3g}"


def mean(xs: list[float]) -> float:
    """Arithmetic mean."""
    return sum(xs) / len(xs)


def load(path: str | Path) -> dict[str, Any]:
    """Parse one raw JSON file."""
    return json.loads(Path(path).read_text())


def held_out_line(meta: dict[str, Any]) -> str:
    """The sentence naming the seeds a table reports."""
    first = int(meta["seed0"])
    return HELD_OUT.format(first=first, last=first + int(meta["seeds"]) - 1)


def header(title: str, meta: dict[str, Any]) -> list[str]:
    """Title, the command that wrote the raw JSON, and the seeds."""
    return [
        f"# {title}",
        "",
        f"Generated from `{meta['raw']}` by `{meta['script']}`. Command: `{meta['command']}` ({meta['date']}, "
        f"torch {meta['torch']}, {meta['threads']} thread, {meta['seconds']:.0f} s in all). {held_out_line(meta)}",
        "",
    ]


def make_meta(script: str, raw: str, argv: list[str], seed0: int, seeds: int, **extra: Any) -> dict[str, Any]:
    """The ``meta`` block of a raw JSON file (``seconds`` is filled in when the script ends)."""
    import time

    import torch

    return {
        "script": f"scripts/{script}",
        "raw": raw,
        "command": " ".join(["python", f"scripts/{script}", *argv]),
        "date": time.strftime("%Y-%m-%d"),
        "torch": torch.__version__,
        "threads": 1,
        "seed0": seed0,
        "seeds": seeds,
        "seconds": 0.0,
        **extra,
    }


def failed_count(flags: list[bool]) -> str:
    """'k/n' agents whose values became NaN/inf (they stopped learning there)."""
    return f"{sum(bool(f) for f in flags)}/{len(flags)}"


# ---------------------------------------------------------------------------------------------------- gridworld


def gridworld_eto(agents: list[dict[str, Any]], never: int) -> list[float]:
    """Episodes to optimal per agent, ``never`` for agents that never scored the optimum."""
    return [float(a["episodes_to_optimal"]) if a["episodes_to_optimal"] is not None else float(never) for a in agents]


def gridworld_rows(raw: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Per method the figures of its table row (used by the table and by the docs' claims)."""
    meta = raw["meta"]
    never = int(meta["episodes"]) + 1
    methods = raw["methods"]
    shortest = next(iter(methods.values()))["agents"][0]["shortest_path"]
    table_eto = gridworld_eto(methods["table"]["agents"], never) if "table" in methods else []
    out = {}
    for name, m in methods.items():
        agents = m["agents"]
        eto = gridworld_eto(agents, never)
        q1, med, q3 = quartiles(eto)
        gl = [a["greedy_length"] for a in agents]
        out[name] = {
            "label": m["label"],
            "params": m["params"],
            "n": len(agents),
            "median": med,
            "q1": q1,
            "q3": q3,
            "reached": sum(a["episodes_to_optimal"] is not None for a in agents),
            "greedy_optimal": sum(g == shortest for g in gl),
            "greedy_10": sum(g is not None and g <= shortest * 1.1 for g in gl),
            "failed": sum(bool(a["failed"]) for a in agents),
            "p_table": mwu(eto, table_eto) if name != "table" and table_eto else None,
            "seconds": m["seconds"],
            "shortest": shortest,
        }
    return out


def gridworld_table(raw: dict[str, Any]) -> str:
    """``gridworld_table.md`` from ``gridworld_raw.json``."""
    meta = raw["meta"]
    rows = gridworld_rows(raw)
    shortest = next(iter(rows.values()))["shortest"]
    never = int(meta["episodes"]) + 1
    lines = [
        *header("Gridworld (paper17): SOM value maps against the look-up table", meta),
        f"Shortest path: {shortest} moves (53 cells, start included: the paper's '53 steps'); optimal return "
        f"-{shortest}. *Episodes to optimal* is the first training episode whose return is -{shortest}; seeds "
        f"that never got there count as {never} in the median/IQR and the test. *Greedy optimal* counts seeds "
        "whose greedy path after training (no exploration, no learning, ties to the lowest action) has "
        f"{shortest} moves; *within 10%* counts paths of at most {int(shortest * 1.1)} moves. *Failed*: agents "
        "whose values became NaN/inf (they stop learning there).",
        "",
        "| method | params | episodes to optimal: median [IQR] | reached | greedy optimal | greedy within 10% "
        "| p (MWU vs table) | failed | wall time |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows.values():
        n = r["n"]
        lines.append(
            f"| {r['label']} | {r['params']} | {r['median']:g} [{r['q1']:g}, {r['q3']:g}] | {r['reached']}/{n} "
            f"| {r['greedy_optimal']}/{n} | {r['greedy_10']}/{n} | {fmt_p(r['p_table'])} | {r['failed']}/{n} "
            f"| {r['seconds']:.0f} s |"
        )
    lines += [
        "",
        "Parameters per agent: the table holds one value per cell (289 = 17x17, walls included, as in the "
        "paper); a SOM holds N prototypes of D = 2 inputs plus N output weights (N * 3).",
        "",
        "![returns](gridworld.png)",
        "",
        "![returns, winner readout](gridworld_winner.png)",
        "",
    ]
    return "\n".join(lines)


# ------------------------------------------------------------------------------------------------------ khepera


def _iqr(xs: list[float]) -> str:
    q1, med, q3 = quartiles(xs)
    return f"{med:.2f} [{q1:.2f}, {q3:.2f}]"


def khepera_rows(raw: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Per method the figures of its row in ``khepera_table.md``."""
    methods = raw["methods"]
    rand = methods.get("random")
    out = {}
    for name, m in methods.items():
        out[name] = {
            "label": m["label"],
            "params": m["params"],
            "n": len(m["last10"]),
            "first10": mean(m["first10"]),
            "last10": mean(m["last10"]),
            "last10_iqr": _iqr(m["last10"]),
            "p_random": mwu(m["last10"], rand["last10"]) if rand is not None and name != "random" else None,
            "dist10": mean(m["dist10"]),
            "failed": sum(bool(f) for f in m["failed"]),
            "steps_per_s": m["steps"] / m["seconds"],
            "seconds": m["seconds"],
        }
    return out


def khepera_table(raw: dict[str, Any]) -> str:
    """``khepera_table.md`` from ``khepera_raw.json``."""
    meta = raw["meta"]
    lines = [
        *header("Khepera obstacle avoidance: SOM TD(0) against a look-up table and a random policy", meta),
        "Collisions are steps that end in contact (reward -1 each) in a 50-step episode. Columns give the mean "
        "over seeds, then median [IQR] over seeds of each seed's mean per episode; p compares last-10 collisions "
        "with the random policy (Mann-Whitney U, two-sided). *Failed*: agents whose values became NaN/inf. "
        "Every SOM row but the online-pretrain one pre-classifies with the batch map (`pretrain.mode: batch`, "
        "the default of `configs/khepera.yaml`), not the paper's sequential rule.",
        "",
        "| method | params | collisions, first 10 | collisions, last 10 | median [IQR], last 10 | p vs random "
        "| metres per episode, last 10 | failed | robot-steps/s |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in khepera_rows(raw).values():
        lines.append(
            f"| {r['label']} | {r['params']} | {r['first10']:.2f} | {r['last10']:.2f} | {r['last10_iqr']} "
            f"| {fmt_p(r['p_random'])} | {r['dist10']:.3f} | {r['failed']}/{r['n']} | {r['steps_per_s']:,.0f} |"
        )
    lines += [
        "",
        "![collisions](khepera.png)",
        "",
        "![variants](khepera_variants.png)",
        "",
        "![prototypes](khepera_prototypes.png)",
        "",
    ]
    return "\n".join(lines)


# ------------------------------------------------------------------------------------------------------- beyond


def beyond_grid_rows(grid: dict[str, Any], episodes: int) -> list[dict[str, Any]]:
    """One dict per (map, method) of the beyond gridworld part."""
    never = episodes + 1
    out = []
    for r in grid.values():
        e = [float(x) if x is not None else float(never) for x in r["eto"]]
        q1, med, q3 = quartiles(e)
        g = r["greedy"]
        gl = [x for x in g if x is not None]
        out.append(
            {
                **{k: r[k] for k in ("map", "method", "label", "shortest", "seconds")},
                "n": len(e),
                "median": med,
                "q1": q1,
                "q3": q3,
                "reached": sum(x is not None for x in r["eto"]),
                "greedy_optimal": sum(x == r["shortest"] for x in g),
                "greedy_10": sum(x is not None and x <= r["shortest"] * 1.1 for x in g),
                "greedy_median": statistics.median(gl) if gl else None,
                "never_arrive": len(g) - len(gl),
                "failed": sum(bool(f) for f in r["failed"]),
                "v_min": min(r["v_min"]),
                "v_max": max(r["v_max"]),
            }
        )
    return out


def beyond_khepera_rows(kh: dict[str, Any]) -> list[dict[str, Any]]:
    """One dict per (arena, method) of the beyond Khepera part."""
    out = []
    for r in kh.values():
        c = r["collisions_last10"]
        out.append(
            {
                **{k: r[k] for k in ("arena", "method", "label", "seconds")},
                "n": len(c),
                "first10": mean(r["collisions_first10"]),
                "last10": mean(c),
                "last10_median": statistics.median(c),
                "dist10": mean(r["distance_last10"]),
                "failed": sum(bool(f) for f in r["failed"]),
            }
        )
    return out


def beyond_table(raw: dict[str, Any]) -> str:
    """``beyond_table_<tag>.md`` from ``beyond_raw_<tag>.json``."""
    meta = raw["meta"]
    lines = header("Beyond the paper: generated tables", meta)
    if "grid" in raw:
        ep = int(meta["grid_episodes"])
        lines += [
            f"### Gridworld ({meta['seeds']} seeds, {ep} episodes, epsilon 0, value init 0)",
            "",
            "*Episodes to optimal*: first training episode with the optimal return (seeds that never got there "
            f"count as {ep + 1}). *Greedy*: the path after training (no exploration, ties to the lowest action). "
            "*Failed*: agents whose values became NaN/inf. *Output weights*: the smallest and largest output "
            "weight over all agents after training.",
            "",
            "| map | method | episodes to optimal: median [IQR] | reached | greedy optimal | greedy within 10% "
            "| greedy length median | failed | output weights | wall time |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for r in beyond_grid_rows(raw["grid"], ep):
            n = r["n"]
            gmed = "-" if r["greedy_median"] is None else f"{r['greedy_median']:g}"
            lines.append(
                f"| {r['map']} ({r['shortest']}) | {r['label']} | {r['median']:g} [{r['q1']:g}, {r['q3']:g}] "
                f"| {r['reached']}/{n} | {r['greedy_optimal']}/{n} | {r['greedy_10']}/{n} "
                f"| {gmed} ({r['never_arrive']} never arrive) | {r['failed']}/{n} "
                f"| {r['v_min']:.4g} .. {r['v_max']:.4g} | {r['seconds']:.0f} s |"
            )
        lines.append("")
    if "khepera" in raw:
        ep = int(meta["khepera_episodes"])
        lines += [
            f"### Khepera ({meta['seeds']} seeds, {ep} episodes of 50 steps, configs/khepera_fig6.yaml)",
            "",
            "| arena | method | collisions/episode, first 10 | last 10 (mean, median) | metres/episode, last 10 "
            "| failed | wall time |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for r in beyond_khepera_rows(raw["khepera"]):
            lines.append(
                f"| {r['arena']} | {r['label']} | {r['first10']:.2f} | {r['last10']:.2f}, {r['last10_median']:.2f} "
                f"| {r['dist10']:.3f} | {r['failed']}/{r['n']} | {r['seconds']:.0f} s |"
            )
        lines.append("")
    return "\n".join(lines)


# ------------------------------------------------------------------------------------------ consolidation quality


def consolidation_rows(raw: dict[str, Any]) -> list[dict[str, Any]]:
    """One dict per (arena, with/without consolidation): means over seeds."""
    out = []
    for r in raw["rows"]:
        out.append(
            {
                "arena": r["arena"],
                "consolidation": r["consolidation"],
                "n": len(r["collisions_last10"]),
                **{k: mean(r[k]) for k in ("qe_visited", "te_visited", "qe_sample", "te_sample", "collisions_last10")},
                "failed": sum(bool(f) for f in r["failed"]),
            }
        )
    return out


def consolidation_table(raw: dict[str, Any]) -> str:
    """``consolidation_quality.md`` from ``consolidation_quality_raw.json``."""
    meta = raw["meta"]
    lines = [
        *header("Map quality with and without consolidation (Khepera)", meta),
        f"`configs/khepera_fig6.yaml` (online refinement sigma 0.1, eta 0.3), {meta['episodes']} episodes. "
        "Quantization "
        "(QE) and topographic error (TE) of the final map, mean over seeds, on the states visited in the last "
        f"{meta['last']} episodes and on the pre-classification sample; collisions per episode over the last "
        f"{meta['last']} episodes. *Failed*: agents whose values became NaN/inf.",
        "",
        "| arena | consolidation | QE visited | TE visited | QE pre-class. sample | TE sample | collisions, last "
        f"{meta['last']} | failed |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in consolidation_rows(raw):
        lines.append(
            f"| {r['arena']} | {'with' if r['consolidation'] else 'without'} | {r['qe_visited']:.4f} "
            f"| {r['te_visited']:.4f} | {r['qe_sample']:.4f} | {r['te_sample']:.4f} | {r['collisions_last10']:.2f} "
            f"| {r['failed']}/{r['n']} |"
        )
    lines.append("")
    return "\n".join(lines)


TABLES = {
    "gridworld_raw.json": ("gridworld_table.md", gridworld_table),
    "khepera_raw.json": ("khepera_table.md", khepera_table),
    "consolidation_quality_raw.json": ("consolidation_quality.md", consolidation_table),
}
"""Raw JSON file -> (the table it generates, the function); ``beyond_raw_<tag>.json`` -> ``beyond_table_<tag>.md``."""


def raw_files(results: Path) -> list[Path]:
    """The raw JSON files of ``results`` that this module turns into tables (other files are left alone)."""
    return sorted(p for p in results.glob("*.json") if p.name in TABLES or p.name.startswith("beyond_raw"))


def table_for(raw_path: Path) -> tuple[Path, str]:
    """The markdown path and content generated from one raw JSON file of docs/results."""
    raw = load(raw_path)
    if raw_path.name.startswith("beyond_raw"):
        return raw_path.with_name(raw_path.name.replace("beyond_raw", "beyond_table").replace(".json", ".md")), (
            beyond_table(raw)
        )
    md, fn = TABLES[raw_path.name]
    return raw_path.with_name(md), fn(raw)


def main(argv: list[str] | None = None) -> int:
    """Regenerate every table of a results directory from its raw JSON (default docs/results)."""
    import sys

    args = sys.argv[1:] if argv is None else argv
    out = Path(args[0]) if args else Path(__file__).resolve().parents[1] / "docs" / "results"
    for raw_path in raw_files(out):
        md, text = table_for(raw_path)
        md.write_text(text)
        print(f"{raw_path.name} -> {md.name}")
    for name in CLAIMS:
        doc = out / name
        if doc.is_file() and CLAIMS_START in doc.read_text():
            doc.write_text(doc_with_claims(doc))
            print(f"claims -> {name}")
    return 0


# ------------------------------------------------------------------------------------------------ claims blocks
# The claims list at the top of gridworld.md, khepera.md and beyond.md: generated here from the raw JSON, so
# every number in it comes from a committed raw file; ``update_claims`` rewrites the block between the markers.

CLAIMS_START = "<!-- claims: generated by scripts/results_tables.py from the raw JSON; do not edit by hand -->"
CLAIMS_END = "<!-- /claims -->"


def _p(p: float | None) -> str:
    return "p n/a" if p is None else f"p = {p:.2g}"


def _faster_verdict(som_med: float, table_med: float, p: float | None) -> str:
    if p is not None and p < 0.05:
        return "reproduced" if som_med < table_med else "not reproduced (slower than the table)"
    return "not reproduced (no significant difference)"


def gridworld_claims(results: Path) -> list[str]:
    """Claims of section 5.1 against ``gridworld_raw.json``."""
    rows = gridworld_rows(load(results / "gridworld_raw.json"))
    t, w10, s10, w8, s8 = (rows[k] for k in ("table", "som10_winner", "som10", "som8_winner", "som8"))
    n = t["n"]

    def eto(r: dict[str, Any]) -> str:
        return f"median {r['median']:g} [IQR {r['q1']:g}-{r['q3']:g}], reached {r['reached']}/{r['n']}"

    def path30(r: dict[str, Any]) -> str:
        if r["greedy_optimal"] < r["n"] / 2:
            return f"not reproduced (greedy path optimal on {r['greedy_optimal']}/{r['n']})"
        return "better" if r["median"] < 25 else ("reproduced" if r["median"] <= 35 else "not reproduced (slower)")

    def mem(r: dict[str, Any]) -> str:
        return "reproduced" if r["params"] < t["params"] else f"not reproduced ({r['params']} > {t['params']})"

    sp = t["shortest"]
    return [
        "| claim (section 5.1, figure 3) | paper | ours, the paper's method (winner readout) | ours, best method "
        "(soft readout) | verdict |",
        "| --- | --- | --- | --- | --- |",
        f"| the 10x10 SOM finds the optimal path in fewer episodes than the 289-entry table | figure 3, no number "
        f"| 10x10: {w10['median']:g} vs table {t['median']:g} episodes (medians), {_p(w10['p_table'])} "
        f"| 10x10: {s10['median']:g} vs table {t['median']:g}, {_p(s10['p_table'])} "
        f"| paper's method: {_faster_verdict(w10['median'], t['median'], w10['p_table'])}; soft readout: "
        f"{_faster_verdict(s10['median'], t['median'], s10['p_table'])} |",
        f"| after about 30 episodes the 10x10 SOM found the cheapest path | ~30 episodes | first optimal episode "
        f"{eto(w10)}; greedy path after training optimal on {w10['greedy_optimal']}/{n} | {eto(s10)}; greedy "
        f"optimal {s10['greedy_optimal']}/{n} | paper's method: {path30(w10)}; soft readout: {path30(s10)} |",
        f"| the 8x8 SOM learns the path (shown in figure 3) | curve, no number | {eto(w8)}; greedy optimal "
        f"{w8['greedy_optimal']}/{n} | {eto(s8)}; greedy optimal {s8['greedy_optimal']}/{n}, within 10% "
        f"{s8['greedy_10']}/{n} | paper's method: {path30(w8)}; soft readout: {path30(s8)} |",
        f"| the optimal return is -53 ('at least 53 steps') | -53 | -{sp}: {sp} moves through {sp + 1} cells "
        f"| same | reproduced (the paper counts cells, we count moves) |",
        f"| SOMs use less memory than the table | 64 / 100 neurons vs 289 entries | 8x8: {w8['params']} floats, "
        f"10x10: {w10['params']} floats (prototypes + output weights) vs {t['params']} | same sizes "
        f"| 8x8: {mem(w8)}; 10x10: {mem(w10)} |",
        f"| (failed agents: values NaN/inf) | - | {w10['failed'] + w8['failed']}/{2 * n} "
        f"| {s10['failed'] + s8['failed']}/{2 * n} (table {t['failed']}/{n}) | - |",
    ]


def khepera_claims(results: Path) -> list[str]:
    """Claims of section 5.2 against ``khepera_raw.json``."""
    rows = khepera_rows(load(results / "khepera_raw.json"))
    paper, rand = rows["som_online_pretrain"], rows["random"]
    soms = [r for k, r in rows.items() if k not in ("random", "table")]
    best = min(soms, key=lambda r: r["last10"])
    other = "best method"
    if best is paper:  # the paper's method is the best: compare with the default config instead
        best, other = rows["som"], "the default config"

    def fall(r: dict[str, Any]) -> str:
        return (
            f"{r['first10']:.2f} -> {r['last10']:.2f} collisions per episode (first vs last 10 of 100 episodes), "
            f"median {r['last10_iqr']}"
        )

    def fall_verdict(r: dict[str, Any]) -> str:
        if r["last10"] < 0.5 * r["first10"] and r["p_random"] is not None and r["p_random"] < 0.05:
            return "reproduced"
        return "not reproduced"

    def vs_random(r: dict[str, Any]) -> str:
        share = r["last10"] / rand["last10"]
        return f"{r['last10']:.2f} vs random {rand['last10']:.2f} ({share:.1%}), {_p(r['p_random'])}"

    def rand_verdict(r: dict[str, Any]) -> str:
        return "reproduced" if r["p_random"] is not None and r["p_random"] < 0.05 else "not reproduced"

    n = paper["n"]
    return [
        "| claim (section 5.2, figure 6) | paper | ours, the paper's method (winner readout, sequential "
        f"pre-classification) | ours, {other} ({best['label']}) | verdict |",
        "| --- | --- | --- | --- | --- |",
        f"| collisions fall during learning ('significantly less' after 45 episodes) | one robot, figure 6 "
        f"| {fall(paper)} | {fall(best)} | paper's method: {fall_verdict(paper)}; {other}: {fall_verdict(best)} |",
        f"| the robot learned to avoid obstacles in a huge state space (8 sensors) | qualitative "
        f"| last 10 episodes: {vs_random(paper)} | {vs_random(best)} | paper's method: {rand_verdict(paper)}; "
        f"{other}: {rand_verdict(best)} |",
        f"| (failed agents: values NaN/inf) | - | {paper['failed']}/{n} | {best['failed']}/{best['n']} | - |",
    ]


def beyond_claims(results: Path) -> list[str]:
    """Claims of section 6 against the beyond and consolidation-quality raw JSON."""
    kh = {
        (r["arena"], r["method"]): r for r in beyond_khepera_rows(load(results / "beyond_raw_khepera.json")["khepera"])
    }
    cq = {
        (r["arena"], r["consolidation"]): r
        for r in consolidation_rows(load(results / "consolidation_quality_raw.json"))
    }
    qo, so = kh[("office", "qsom")], kh[("office", "som")]
    best = min((kh[("office", m)] for m in ("som", "som_plan", "som_consol")), key=lambda r: r["last10"])
    q_better = qo["last10"] < so["last10"]
    arenas = sorted({a for a, _ in cq})
    spec = " ".join(
        f"{a}: TE {cq[(a, False)]['te_visited']:.3f} on visited states vs {cq[(a, False)]['te_sample']:.3f} on "
        "the pre-classification sample;"
        for a in arenas
    )
    spec_ok = all(cq[(a, False)]["te_visited"] > cq[(a, False)]["te_sample"] for a in arenas)
    rem = " ".join(
        f"{a}: TE visited {cq[(a, False)]['te_visited']:.3f} -> {cq[(a, True)]['te_visited']:.3f}, collisions "
        f"{cq[(a, False)]['collisions_last10']:.2f} -> {cq[(a, True)]['collisions_last10']:.2f};"
        for a in arenas
    )
    without = " ".join(f"{a}: {cq[(a, False)]['collisions_last10']:.2f} collisions;" for a in arenas)
    topo_ok = all(cq[(a, True)]["te_visited"] < cq[(a, False)]["te_visited"] for a in arenas)
    col_ok = all(cq[(a, True)]["collisions_last10"] <= cq[(a, False)]["collisions_last10"] for a in arenas)
    return [
        "| claim (section 6) | paper | ours, the paper's method (as we built it) | ours, best method | verdict |",
        "| --- | --- | --- | --- | --- |",
        "| Q-learning with the modified SOM 'yields better results' than the model-based SOM | a belief, not "
        f"measured | Q-SOM (no model), office: {qo['first10']:.2f} -> {qo['last10']:.2f} collisions/episode (first "
        f"vs last 10 of 60 episodes, {qo['n']} seeds); SOM TD(0) with the model: {so['first10']:.2f} -> "
        f"{so['last10']:.2f} | {best['label']}: {best['first10']:.2f} -> {best['last10']:.2f} "
        f"| {'reproduced' if q_better else 'not reproduced (model-free, but worse than the model-based SOM)'} |",
        "| online relearning with a small neighbourhood makes the map too specific (generalisation reduced) "
        f"| qualitative | online refinement sigma 0.1, eta 0.3 (no consolidation): {spec} | - "
        f"| {'reproduced' if spec_ok else 'not reproduced'} |",
        "| an offline REM phase over stored critical patterns gives a better topological representation "
        f"| proposed, not built | dynamic neurons + consolidation: {rem} | no consolidation: {without} "
        f"| topology: {'reproduced' if topo_ok else 'not reproduced'}; collisions: "
        f"{'no worse' if col_ok else 'worse than without'} |",
    ]


CLAIMS = {"gridworld.md": gridworld_claims, "khepera.md": khepera_claims, "beyond.md": beyond_claims}
"""Results doc -> the function that writes its claims block."""


def claims_block(doc: Path) -> str:
    """The generated claims block (markers included) of one results doc."""
    return "\n".join([CLAIMS_START, *CLAIMS[doc.name](doc.parent), CLAIMS_END])


def doc_with_claims(doc: Path) -> str:
    """The doc's text with its claims block replaced by the generated one."""
    text = doc.read_text()
    a, b = text.index(CLAIMS_START), text.index(CLAIMS_END) + len(CLAIMS_END)
    return text[:a] + claims_block(doc) + text[b:]


if __name__ == "__main__":
    raise SystemExit(main())
