"""scripts/reproduce_control.py --merge: the merged raw JSON keeps the parts' notes (a new --note is appended)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def rc():
    spec = importlib.util.spec_from_file_location("reproduce_control", ROOT / "scripts" / "reproduce_control.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _part(task: str, block: dict, notes: list[str], command: str) -> dict:
    return {
        "meta": {"command": command, "seconds": 1.5},
        "anchors": {"cartpole": {"goal": 475.0}},
        "results": {task: {"som": block}},
        "notes": notes,
    }


def test_merge_keeps_the_notes_of_every_part(rc) -> None:
    a = _part("cartpole", {"status": "a"}, ["old cartpole note", "shared note"], "run a")
    b = _part("mountaincar", {"status": "b"}, ["shared note", "old mountaincar note"], "run b")
    raw = rc.merge_raw([a, b])
    assert raw["notes"] == ["old cartpole note", "shared note", "old mountaincar note"]
    assert raw["results"] == {"cartpole": {"som": {"status": "a"}}, "mountaincar": {"som": {"status": "b"}}}
    assert raw["meta"]["command"] == "run a ; run b" and raw["meta"]["seconds"] == 3.0


def test_a_new_note_is_appended_once_and_drop_note_rewords(rc) -> None:
    a = _part("cartpole", {"status": "a"}, ["Round 5: cartpole 103 s", "other"], "run a")
    b = _part("cartpole", {"status": "b"}, [], "run b")
    raw = rc.merge_raw([a, b], notes=["other", "new"])
    assert raw["notes"] == ["Round 5: cartpole 103 s", "other", "new"]  # "other" not repeated
    assert raw["results"]["cartpole"]["som"] == {"status": "b"}  # the later part wins
    raw = rc.merge_raw([a, b], notes=["Round 5: cartpole 90 s"], drop=["Round 5: cartpole"])
    assert raw["notes"] == ["other", "Round 5: cartpole 90 s"]


def test_merge_on_the_command_line_keeps_the_committed_notes(rc, tmp_path: Path) -> None:
    """``--merge docs/results /tmp/x``: the committed notes survive without being passed again."""
    committed = json.loads((ROOT / "docs" / "results" / rc.RAW).read_text())
    assert committed["notes"], "the committed raw JSON has notes to keep"
    first, second = tmp_path / "first", tmp_path / "second"
    for d, tasks in ((first, ["cartpole", "acrobot"]), (second, ["mountaincar"])):
        d.mkdir()
        part = {**committed, "results": {t: committed["results"][t] for t in tasks}}
        part["notes"] = committed["notes"] if d == first else ["a note of the second run"]
        (d / rc.RAW).write_text(json.dumps(part))
    out = tmp_path / "out"
    argv = ["--merge", str(first), str(second), "--out", str(out), "--note", "added"]
    assert rc.main(argv) == 0
    merged = json.loads((out / rc.RAW).read_text())
    assert merged["notes"] == [*committed["notes"], "a note of the second run", "added"]
    assert set(merged["results"]) == {"cartpole", "acrobot", "mountaincar"}
    assert "- added" in (out / "control.md").read_text()


def test_note_without_merge_is_refused(rc, tmp_path: Path, capsys) -> None:
    assert rc.main(["--tables-only", "--out", str(tmp_path), "--note", "x"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --note") and "\n" not in err


def test_steps_sets_the_som_budgets_not_the_qsom_one(rc) -> None:
    _, som = rc.method_config("cartpole", "som", 20, 1000, False, steps=20_000)
    assert "steps=20000" in som and "seed=1000" in som and "agents=20" in som
    _, default = rc.method_config("cartpole", "som", 20, 1000, False)
    assert f"steps={rc.TASKS['cartpole']['steps']}" in default
    _, qsom = rc.method_config("cartpole", "qsom", 20, 1000, False, steps=20_000)
    assert f"steps={rc.QSOM_STEPS}" in qsom


def test_bad_steps_is_one_line_exit_2(rc, tmp_path: Path, capsys) -> None:
    assert rc.main(["--steps", "0", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --steps") and "\n" not in err


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (["--seeds", "0"], "--seeds"),
        (["--seed0", "-1"], "--seeds/--seed0"),
        (["--merge", "{missing}"], "--merge"),
        (["--tables-only"], "--tables-only"),
        (["--add-tuning", "{missing}"], "--add-tuning"),
        (["--collect-tuning", "{missing}"], "--collect-tuning"),
    ],
)
def test_bad_arguments_are_one_line_exit_2(rc, tmp_path: Path, capsys, args: list[str], flag: str) -> None:
    """A missing input file or a bad seed count is one line naming the flag, exit 2 (no traceback, no run)."""
    argv = [a.replace("{missing}", str(tmp_path / "missing")) for a in args] + ["--out", str(tmp_path / "out")]
    assert rc.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: {flag}") and "\n" not in err
    assert not (tmp_path / "out" / rc.RAW).exists()
