"""Gridworld maps: built-ins, shortest paths (checked by a BFS written here), parsing and error messages."""

from collections import deque

import numpy as np
import pytest

from somtd.envs.gridworld import BUILTIN_MAPS, GridMap, MapError, load_map, parse_map, shortest_path


def bfs_moves(text: str) -> int | None:
    """Independent BFS over the raw ASCII rows (comments skipped): moves from S to G."""
    rows = [line.rstrip() for line in text.splitlines() if line.strip() and not line.startswith(";")]
    cells = {(r, c): ch for r, row in enumerate(rows) for c, ch in enumerate(row)}
    start = next(p for p, ch in cells.items() if ch == "S")
    dist = {start: 0}
    queue = deque([start])
    while queue:
        p = queue.popleft()
        if cells[p] == "G":
            return dist[p]
        for q in ((p[0] - 1, p[1]), (p[0], p[1] + 1), (p[0] + 1, p[1]), (p[0], p[1] - 1)):
            if cells.get(q, "#") != "#" and q not in dist:
                dist[q] = dist[p] + 1
                queue.append(q)
    return None


def builtin_text(name: str) -> str:
    import importlib.resources

    return (importlib.resources.files("somtd.envs") / "maps" / f"{name}.txt").read_text()


def test_builtin_maps_listed_and_load():
    assert set(BUILTIN_MAPS) >= {"paper17", "open17", "rooms17", "tiny5"}
    for name in BUILTIN_MAPS:
        m = load_map(name)
        assert m.name == name
        assert m.walls.shape == (m.height, m.width) and m.walls.dtype == bool
        assert shortest_path(m) == bfs_moves(builtin_text(name)) == m.shortest_path_length


def test_paper17_is_the_papers_gridworld():
    m = load_map("paper17")
    assert (m.height, m.width) == (17, 17)
    assert m.start == (0, 0) and m.goal == (16, 16)
    assert bfs_moves(builtin_text("paper17")) == 52  # 53 cells counting the start: the paper's "53 steps"
    assert shortest_path(m) == 52
    # every free cell is reachable from the start (no dead pockets in the representative set)
    dist = [[d for d in row] for row in m.distances_to_goal()]
    assert all(dist[r][c] is not None for r, c in m.free_cells())
    assert len(m.free_cells()) == 166


def test_other_17x17_maps():
    assert shortest_path(load_map("open17")) == 32
    assert not load_map("open17").walls.any()
    rooms = load_map("rooms17")
    assert shortest_path(rooms) == 32
    assert rooms.walls[8].sum() == 15 and rooms.walls[:, 8].sum() == 15  # wall cross with 2 doors in each line


def test_tiny_maps_hand_checked():
    # tiny5: right 3, down 2, left 3, down 2, right 4
    assert shortest_path(load_map("tiny5")) == 14
    assert shortest_path(parse_map("SG\n")) == 1
    assert shortest_path(parse_map("S.\n#G\n")) == 2
    assert shortest_path(parse_map("S#G\n...\n")) == 4
    # round the wall: down 2, right 2, up 2, right 1
    assert shortest_path(parse_map("S#.G\n.#..\n....\n")) == 7


def test_parse_comments_blank_lines_and_trailing_space():
    m = parse_map("; a comment\n\nS.  \n; inside\n.G\n\n\n")
    assert (m.height, m.width, m.start, m.goal) == (2, 2, (0, 0), (1, 1))
    assert m == parse_map(m.to_text())
    assert hash(m) == hash(parse_map(m.to_text()))
    assert m.free_cells() == [(0, 0), (0, 1), (1, 0), (1, 1)]


def test_load_map_accepts_a_path(tmp_path):
    path = tmp_path / "corridor.txt"
    path.write_text("S..#\n##.G\n")
    m = load_map(str(path))
    assert m.name == "corridor" and m.source == str(path)
    assert shortest_path(m) == 4
    assert load_map(path) == m


def test_walls_are_read_only():
    m = load_map("tiny5")
    with pytest.raises(ValueError):
        m.walls[0, 0] = True


@pytest.mark.parametrize(
    "text, where, what",
    [
        ("S..\n.x.\n..G\n", ":2:2:", "unknown character 'x' (expected one of # . S G)"),
        ("; header\nS..\n. .\n..G\n", ":3:2:", "unknown character ' '"),
        ("S..\n..\n..G\n", ":2:", "row has 2 cells, expected 3 (the width of line 1)"),
        ("S..\n...\n...#\n..G\n", ":3:", "row has 4 cells, expected 3"),
        ("S..\n.S.\n..G\n", ":2:2:", "second start cell 'S' (the first is at line 1, column 1)"),
        ("S.G\n;c\n..G\n", ":3:3:", "second goal cell 'G' (the first is at line 1, column 3)"),
        ("S.#\n.#.\n#.G\n", ":3:3:", "goal 'G' is unreachable from the start 'S' at line 1, column 1"),
        ("S..\n\n..G\n", ":2:", "blank line inside the map"),
    ],
)
def test_map_errors_name_line_and_column(text, where, what):
    with pytest.raises(MapError) as err:
        parse_map(text, source="m.txt")
    msg = str(err.value)
    assert msg.startswith("m.txt" + where), msg
    assert what in msg, msg


@pytest.mark.parametrize(
    "text, what",
    [
        ("...\n..G\n", "m.txt: no start cell 'S'"),
        ("S..\n...\n", "m.txt: no goal cell 'G'"),
        ("; only a comment\n\n", "m.txt: empty map"),
        ("", "m.txt: empty map"),
    ],
)
def test_map_errors_without_position(text, what):
    with pytest.raises(MapError, match="^" + what):
        parse_map(text, source="m.txt")


def test_map_error_from_file_names_the_path(tmp_path):
    path = tmp_path / "bad.txt"
    path.write_text("S.\n.?G\n")
    with pytest.raises(MapError, match=f"^{path}:2:2: unknown character"):
        load_map(str(path))


def test_missing_map_file():
    with pytest.raises(MapError, match="no-such-map.txt: no such map file.*paper17"):
        load_map("no-such-map.txt")
    assert issubclass(MapError, ValueError)


def test_gridmap_constructor_validates():
    walls = np.zeros((2, 2), dtype=bool)
    with pytest.raises(MapError, match="start and goal"):
        GridMap("x", walls, (0, 0), (0, 0))
    with pytest.raises(MapError, match="outside"):
        GridMap("x", walls, (0, 0), (2, 0))
    walls[0, 1] = walls[1, 0] = True
    with pytest.raises(MapError, match="unreachable"):
        GridMap("x", walls, (0, 0), (1, 1))
