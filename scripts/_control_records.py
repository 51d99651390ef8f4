"""The control suite's records (``reproduce_control.py``): the tuning record ``control_tuning.json`` collected from
somtd-sweep directories and its section of control.md, and the merge of raw JSON parts written by separate runs.

Split out of ``reproduce_control.py`` (the 600-line limit of scripts/, ``tests/unit/test_layers.py``).
"""

from __future__ import annotations

import json
import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import Any

TUNING = "control_tuning.json"
"""The tuning sweeps (seeds below 1000), collected from somtd-sweep directories by ``--collect-tuning``."""


def collect_tuning(dirs: list[str]) -> dict[str, Any]:
    """control_tuning.json from somtd-sweep directories: each sweep's command, commit and rows of sweep.csv."""
    import csv

    sweeps = []
    for d in dirs:
        meta = json.loads((Path(d) / "meta.json").read_text())
        with open(Path(d) / "sweep.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        argv = meta["argv"]
        keys = [k for k in rows[0] if "." in k]  # the swept config keys (summary columns have no dot)
        sweeps.append(
            {
                "name": Path(d).name,
                "command": "somtd-sweep " + " ".join(argv),
                "commit": meta.get("git_commit"),
                "config": argv[argv.index("--config") + 1],
                "keys": keys,
                "rows": [
                    {
                        "seed": int(r["seed"]),
                        **{k: r[k] for k in keys},
                        "eval_return100": float(r["eval_return100"]),
                        "return_last100": float(r["return_last100"]) if r["return_last100"] else None,
                        "episodes": int(r["episodes"]),
                    }
                    for r in rows
                ],
            }
        )
    return {"note": "tuning sweeps on seeds below 1000 (eval_return100 over 20 greedy episodes)", "sweeps": sweeps}


def tuning_tables(tuning: dict[str, Any]) -> list[str]:
    """The tuning section of control.md: each sweep's points, best first, with their seeds' evaluations."""
    lines = [
        "## Tuning (seeds below 1000)",
        "",
        f"From `{TUNING}` (somtd-sweep directories collected by `reproduce_control.py --collect-tuning` or "
        "`--add-tuning`). Each sweep ran with `--set logging.eval_episodes=20 --objective eval_return100`; seeds "
        "from 0, or from the `seed=` a sweep fixes (every seed below 1000). "
        "Points best first by the mean of their seeds' `eval_return100`.",
        "",
    ]
    for sw in tuning["sweeps"]:
        groups: dict[tuple[str, ...], list[float]] = {}
        for r in sw["rows"]:
            groups.setdefault(tuple(r[k] for k in sw["keys"]), []).append(r["eval_return100"])
        sets = [a for a in sw["command"].split(" --set ")[1:] if not a.startswith("logging.")]
        fixed = ", ".join(a.split(" ")[0] for a in sets) or "the config as committed then"
        lines += [f"**{sw['name']}** ({sw['config']}; fixed: {fixed}):", ""]
        lines += ["| " + " | ".join(sw["keys"]) + " | eval per seed | mean |", "|" + " --- |" * (len(sw["keys"]) + 2)]
        for point, evs in sorted(groups.items(), key=lambda kv: -statistics.mean(kv[1])):
            per = ", ".join(f"{e:.0f}" for e in evs)
            lines.append("| " + " | ".join(point) + f" | {per} | {statistics.mean(evs):.1f} |")
        lines.append("")
    return lines


def merge_raw(parts: list[dict[str, Any]], notes: Sequence[str] = (), drop: Sequence[str] = ()) -> dict[str, Any]:
    """One raw JSON from ``parts`` (later parts' blocks win), keeping the parts' notes.

    The notes are every part's, in order, a repeated one once, less those beginning with a ``drop`` prefix, then
    the new ``notes`` that are not there already (appended: a rewording replaces a kept note only when that
    note is dropped).
    """
    raw = {"meta": dict(parts[0]["meta"]), "anchors": parts[0]["anchors"], "results": {}}
    raw["meta"]["parts"] = [m for x in parts for m in x["meta"].get("parts", [x["meta"]])]  # flat
    raw["meta"]["command"] = " ; ".join(x["meta"]["command"] for x in parts)
    raw["meta"]["seconds"] = sum(x["meta"]["seconds"] for x in parts)
    for x in parts:
        for task, block in x["results"].items():
            raw["results"].setdefault(task, {}).update(block)
    kept = [n for x in parts for n in x.get("notes", []) if not any(n.startswith(d) for d in drop)]
    raw["notes"] = list(dict.fromkeys([*kept, *notes]))
    return raw
