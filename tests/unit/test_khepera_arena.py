"""Arena files: built-ins load, and every kind of bad file gives one ArenaError naming the file and entry."""

import numpy as np
import pytest

from somtd.envs.khepera.arena import ArenaError, builtin_arenas, clearance_np, load_arena, parse_arena


def test_builtins_load():
    names = builtin_arenas()
    assert {"empty", "office", "cluttered"} <= set(names)
    office = load_arena("office")
    assert office.size == (1.2, 0.8) and len(office.boxes) >= 5 and len(office.circles) >= 2
    assert load_arena("empty").boxes == () and load_arena("empty").circles == ()


def test_load_by_path_and_start_region(tmp_path):
    f = tmp_path / "mine.yaml"
    f.write_text(
        "size: [0.5, 0.4]\n"
        "obstacles:\n"
        "  - {type: box, center: [0.25, 0.2], size: [0.1, 0.05], angle: 45}\n"
        "  - {type: circle, center: [0.1, 0.1], radius: 0.03}\n"
        "start_region: {center: [0.4, 0.2], size: [0.15, 0.3]}\n"
    )
    a = load_arena(f)
    assert a.name == "mine" and a.source == str(f)
    assert a.boxes[0].angle == 45.0 and a.circles[0].radius == 0.03
    assert a.start_bounds == pytest.approx((0.325, 0.05, 0.475, 0.35))


def test_clearance_oracle():
    a = parse_arena("size: [1.0, 1.0]\nobstacles:\n  - {type: circle, center: [0.5, 0.5], radius: 0.1}\n")
    pts = np.array([[0.5, 0.7], [0.05, 0.5], [0.5, 0.55]])  # [3, 2]
    assert clearance_np(a, pts) == pytest.approx([0.1, 0.05, -0.05])


BAD = [
    (
        "size: [1.0, 1.0]\nobstacles:\n  - {type: box, center: [0.5, 0.5], size: [0.1, 0.1]}\n"
        "  - {type: triangle, center: [0.2, 0.2]}\n",
        "obstacles[1].type",
        "unknown obstacle type",
    ),
    ("size: [1.0, 1.0]\nobstacles:\n  - {type: circle, center: [0.5, 0.5]}\n", "obstacles[0].radius", "missing"),
    (
        "size: [1.0, 1.0]\nobstacles:\n  - {type: box, center: [0.5, 0.5], size: [0.1, wide]}\n",
        "obstacles[0].size[1]",
        "expected a number",
    ),
    (
        "size: [1.0, 1.0]\nobstacles:\n  - {type: box, center: [0.5], size: [0.1, 0.1]}\n",
        "obstacles[0].center",
        "two numbers",
    ),
    (
        "size: [1.0, 1.0]\nobstacles:\n  - {type: circle, center: [0.97, 0.5], radius: 0.05}\n",
        "obstacles[0]",
        "outside",
    ),
    (
        "size: [1.0, 1.0]\nobstacles:\n  - {type: box, center: [0.5, 0.5], size: [0.2, 0.2], angle: 45, colour: red}\n",
        "obstacles[0].colour",
        "unknown field",
    ),
    (
        "size: [0.3, 0.3]\nobstacles:\n  - {type: box, center: [0.15, 0.15], size: [0.28, 0.28]}\n",
        "obstacles",
        "no free space",
    ),
    (
        "size: [1.0, 1.0]\nstart_region: {center: [0.5, 0.5], size: [0.04, 0.04]}\n"
        "obstacles:\n  - {type: circle, center: [0.5, 0.5], radius: 0.05}\n",
        "start_region",
        "no free space",
    ),
    ("size: [1.0, -2]\n", "size[1]", "positive"),
    ("obstacles: []\n", "size", "missing"),
    ("size: [1.0, 1.0]\nobstacles: [{type: box, center: [0.5, 0.5], size: [0.1, 0.1]\n", "invalid YAML", ""),
    ("- just\n- a list\n", "expected a mapping", ""),
]


@pytest.mark.parametrize("text,entry,why", BAD)
def test_bad_files_name_file_and_entry(tmp_path, text, entry, why):
    f = tmp_path / "bad_arena.yaml"
    f.write_text(text)
    with pytest.raises(ArenaError) as e:
        load_arena(f)
    msg = str(e.value)
    assert str(f) in msg and entry in msg and why in msg, msg
    assert isinstance(e.value, ValueError)


def test_unknown_name_and_missing_file(tmp_path):
    with pytest.raises(ArenaError, match="unknown arena 'nowhere'.*office"):
        load_arena("nowhere")
    with pytest.raises(ArenaError, match="no such arena file"):
        load_arena(tmp_path / "missing.yaml")
