"""Benchmark raw output (issue 18): the recorder keeps every printed line, and BENCHMARKS.md's issue-17 table
is the one ``scripts/bench_tables.py`` generates from the committed JSON."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))

import _bench_util as bu  # noqa: E402
import bench_tables  # noqa: E402


def test_recorder_writes_printed_lines_results_and_load(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    rec = bu.Recorder("bench_x", str(tmp_path / "x.json"), quick=False)
    print("ratio 2.50x")
    rec.add("ratio", 2.5)
    rec.add("rows", {1: (3.0, 4)})
    assert rec.write() == tmp_path / "x.json"
    doc = json.loads((tmp_path / "x.json").read_text())
    assert doc["stdout"] == ["ratio 2.50x"]
    assert doc["results"] == {"ratio": 2.5, "rows": {"1": [3.0, 4]}}
    assert doc["script"] == "scripts/bench_x.py" and doc["loadavg_start"] and doc["machine"]["nproc"]
    assert "ratio 2.50x" in capsys.readouterr().out  # still printed
    quick = bu.Recorder("bench_x", None, quick=True)
    assert quick.write() is None  # quick mode writes nothing unless asked


def test_issue17_table_is_generated_from_the_committed_json() -> None:
    rows = bench_tables.issue17_rows(ROOT / "docs" / "benchmarks")
    assert rows, "no raw output committed under docs/benchmarks"
    text = (ROOT / "BENCHMARKS.md").read_text()
    for r in rows:
        assert "| " + " | ".join(r) + " |" in text, f"BENCHMARKS.md lacks the generated row for {r[0]!r}"


@pytest.mark.parametrize("name", ["khepera_loop", "khepera_env", "sweep"])
def test_section_tables_are_generated_from_the_committed_json(name: str) -> None:
    fn = {
        "khepera_loop": bench_tables.khepera_loop_table,
        "khepera_env": bench_tables.khepera_env_table,
        "sweep": bench_tables.sweep_table,
    }[name]
    lines = fn(ROOT / "docs" / "benchmarks")
    assert lines, f"no raw output for {name} committed under docs/benchmarks"
    text = (ROOT / "BENCHMARKS.md").read_text()
    assert "\n".join(lines) in text, f"BENCHMARKS.md lacks the generated {name} table"
