"""Behaviour freeze (issue 10): short runs of the configs shipped before the top-floor reorganisation, and of
each learner / value option, reproduce the recordings in ``tests/golden/recorded/`` bit for bit.

A commit that changes numerics or defaults on purpose regenerates them (``python tests/golden/record.py``) and
says why in its message.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

GOLDEN = Path(__file__).resolve().parents[1] / "golden"
sys.path.insert(0, str(GOLDEN))

from cases import CASES  # noqa: E402
from record import run_case  # noqa: E402


@pytest.mark.parametrize("name", sorted(CASES))
def test_recording_reproduced_bit_for_bit(name: str, tmp_path: Path) -> None:
    csv_text, agents = run_case(name, tmp_path)
    assert csv_text == (GOLDEN / "recorded" / f"{name}.csv").read_text()
    assert agents == json.loads((GOLDEN / "recorded" / f"{name}.json").read_text())
