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
            f"### Khepera ({meta['seeds']} seeds, {ep} episodes of 50 steps, configs/khepera.yaml)",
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
        f"`configs/khepera.yaml` (online refinement sigma 0.1, eta 0.3), {meta['episodes']} episodes. Quantization "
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
    for raw_path in sorted(out.glob("*raw*.json")):
        md, text = table_for(raw_path)
        md.write_text(text)
        print(f"{raw_path.name} -> {md.name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
