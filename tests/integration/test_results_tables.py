"""Every table in docs/results is what scripts/results_tables.py generates from the committed raw JSON.

Nothing is retrained: each ``*raw*.json`` is read, its table regenerated, and compared with the committed
markdown, so a hand edit of a table, or a raw file that no longer matches its table, fails here.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "docs" / "results"


def _tables():
    spec = importlib.util.spec_from_file_location("results_tables", ROOT / "scripts" / "results_tables.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


RAW = _tables().raw_files(RESULTS)


def test_every_results_table_has_raw_json():
    assert RAW, "no raw JSON in docs/results"
    tables = _tables()
    generated = {tables.table_for(p)[0].name for p in RAW}
    committed = {
        p.name
        for p in [*RESULTS.glob("beyond_table*.md"), *(RESULTS / m for m, _ in tables.TABLES.values())]
        if p.is_file()
    }
    assert committed == generated, f"tables without raw JSON: {committed - generated}"


@pytest.mark.parametrize("raw_path", RAW, ids=[p.name for p in RAW])
def test_table_regenerates_from_raw_json(raw_path):
    pytest.importorskip("scipy")  # the p-value columns
    md, text = _tables().table_for(raw_path)
    assert md.read_text() == text, f"{md.name} differs from what {raw_path.name} generates"


@pytest.mark.parametrize("raw_path", RAW, ids=[p.name for p in RAW])
def test_raw_json_reports_held_out_seeds_with_failed_flags(raw_path):
    raw = json.loads(raw_path.read_text())
    meta = raw["meta"]
    assert meta["seed0"] >= 1000, "results are reported on seeds from 1000 (tuning used seeds below 1000)"
    assert meta["script"].startswith("scripts/") and (ROOT / meta["script"]).is_file()
    groups = raw.get("methods") or {**raw.get("grid", {}), **raw.get("khepera", {})} or dict(enumerate(raw["rows"]))
    for name, g in groups.items():
        flags = g["failed"] if "failed" in g else [a["failed"] for a in g["agents"]]
        assert isinstance(flags, list) and len(flags) == meta["seeds"], name
        assert all(isinstance(f, bool) for f in flags), name


@pytest.mark.parametrize("doc", ["gridworld.md", "khepera.md", "beyond.md"])
def test_claims_list_regenerates_from_raw_json(doc):
    # the claims list at the top of each results doc is generated from the raw JSON, never typed
    pytest.importorskip("scipy")
    tables = _tables()
    path = RESULTS / doc
    assert tables.CLAIMS_START in path.read_text(), f"{doc} has no generated claims list"
    assert path.read_text() == tables.doc_with_claims(path), f"{doc}: claims list differs from the raw JSON"
