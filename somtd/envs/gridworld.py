"""The gridworld of the paper's section 5.1: maps from ASCII files and a batched, pure-torch env.

Maps
----
A map is a text file, one grid row per line: ``#`` wall, ``.`` free, ``S`` start, ``G`` goal (both free
cells). Lines whose first character is ``;`` are comments and may appear anywhere; trailing whitespace is
ignored, and so are blank lines before the first and after the last row (a blank line *between* rows is an
error). Exactly one ``S`` and one ``G``, all rows the same length, and the goal must be reachable from the
start; every violation raises ``MapError`` naming ``<source>:<line>:<col>`` (1-based file line and column)
where there is one. Built-in maps live in ``somtd/envs/maps/<name>.txt`` (``BUILTIN_MAPS``):

============  =====  =============  ============================================================
name          size   shortest path  structure
============  =====  =============  ============================================================
``paper17``   17x17  52 moves       maze of wall blocks, start (0, 0), goal (16, 16), 166 free cells
``open17``    17x17  32 moves       no walls
``rooms17``   17x17  32 moves       four rooms, one doorway in each arm of the wall cross
``tiny5``     5x5    14 moves       serpentine with a dead end, for fast tests
============  =====  =============  ============================================================

Why 52 and not the paper's 53: corner to corner of a 17x17 grid, every 4-connected path has an even number of
moves (each move changes row + col parity, and the corners have the same parity). The paper's "at least 53
steps" counts the 53 *cells* of the path, the start included; the return of the optimal path under -1 per move
is -52.

Dynamics
--------
Actions: ``0`` up (row - 1), ``1`` right (col + 1), ``2`` down (row + 1), ``3`` left (col - 1) (``ACTIONS``,
``MOVES``). A(s) is the set of moves into free, in-bounds cells (``valid_actions``); the learners only send
those. An invalid action is not an error in the batched env: the agent stays in place, pays -1 and the episode
clock advances (``info["blocked"]`` is True), exactly like the gymnasium env in ``gridworld_gym``. Every move
costs -1, including the move into the goal; the goal is terminal (value 0), so the optimal return is
``-shortest path``. An episode that reaches ``max_steps`` moves without terminating is truncated
(``truncated`` True, ``terminated`` False); terminating on the last allowed move counts as terminated only.
Finished envs restart at ``S`` inside ``step`` (auto-reset by mask). The dynamics are deterministic; ``seeds``
is kept for the protocol (agent ``a``'s results depend only on its own actions). ``model`` predicts every
action's successor cell and ``model_states`` hands those cells out as a state of E*K envs (row ``e * K + k``,
no reset), what a multi-step look-ahead (``agent.lookahead_depth``) feeds back to ``model``.

Observations are the cell coordinates scaled to [0, 1]^2: ``(row / (H - 1), col / (W - 1))`` float32, D = 2;
``state_index`` maps them back to ``row * W + col`` (``num_states = H * W``: 289 for 17x17 as in the paper).
"""

from __future__ import annotations

import importlib.resources
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from somtd.envs.base import EnvBase, ModelPrediction, StepResult

ACTIONS: tuple[str, ...] = ("up", "right", "down", "left")
"""Action names by index."""
MOVES: tuple[tuple[int, int], ...] = ((-1, 0), (0, 1), (1, 0), (0, -1))
"""(d_row, d_col) of each action."""

_CHARS = "#.SG"


def _list_builtin_maps() -> tuple[str, ...]:
    folder = importlib.resources.files("somtd.envs") / "maps"
    return tuple(sorted(p.name[: -len(".txt")] for p in folder.iterdir() if p.name.endswith(".txt")))


BUILTIN_MAPS: tuple[str, ...] = _list_builtin_maps()
"""Names of the maps shipped in ``somtd/envs/maps/`` (sorted)."""


class MapError(ValueError):
    """A map file or map definition is malformed; the message starts with ``<source>[:<line>[:<col>]]:``."""


def _bfs_distances(walls: np.ndarray, origin: tuple[int, int]) -> list[list[int | None]]:
    """Breadth-first move counts from ``origin`` to every cell (None: wall or unreachable). Plain Python."""
    h, w = walls.shape
    wall = walls.tolist()  # nested lists of bool
    dist: list[list[int | None]] = [[None] * w for _ in range(h)]
    dist[origin[0]][origin[1]] = 0
    queue = deque([origin])
    while queue:
        r, c = queue.popleft()
        d = dist[r][c] + 1
        for dr, dc in MOVES:
            nr, nc = r + dr, c + dc
            if 0 <= nr < h and 0 <= nc < w and not wall[nr][nc] and dist[nr][nc] is None:
                dist[nr][nc] = d
                queue.append((nr, nc))
    return dist


@dataclass(frozen=True, eq=False)
class GridMap:
    """An immutable gridworld map. ``walls`` is a read-only [H, W] bool numpy array (True = wall).

    Construction validates the map (start/goal in bounds, free, distinct, goal reachable) and raises
    ``MapError``. Equality and hashing compare the layout (walls, start, goal), not the name or source.
    """

    name: str
    walls: np.ndarray
    start: tuple[int, int]
    goal: tuple[int, int]
    source: str = ""
    """Where the map came from (file path or ``<string>``), used in error messages; defaults to ``name``."""
    height: int = field(init=False)
    width: int = field(init=False)

    def __post_init__(self) -> None:
        """Validate the parameters (``ValueError`` naming the field)."""
        walls = np.array(self.walls, dtype=bool, copy=True)  # [H, W]
        src = self.source or self.name
        if walls.ndim != 2 or walls.size == 0:
            raise MapError(f"{src}: walls must be a non-empty 2-D array, got shape {walls.shape}")
        walls.setflags(write=False)
        h, w = walls.shape
        start = (int(self.start[0]), int(self.start[1]))
        goal = (int(self.goal[0]), int(self.goal[1]))
        for label, (r, c) in (("start", start), ("goal", goal)):
            if not (0 <= r < h and 0 <= c < w):
                raise MapError(f"{src}: {label} {(r, c)} is outside the {h}x{w} grid")
            if walls[r, c]:
                raise MapError(f"{src}: {label} {(r, c)} is a wall")
        if start == goal:
            raise MapError(f"{src}: start and goal are the same cell {start}")
        object.__setattr__(self, "walls", walls)
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "goal", goal)
        object.__setattr__(self, "source", src)
        object.__setattr__(self, "height", h)
        object.__setattr__(self, "width", w)
        if _bfs_distances(walls, start)[goal[0]][goal[1]] is None:
            raise MapError(f"{src}: goal {goal} is unreachable from start {start}")

    def __eq__(self, other: object) -> bool:
        """Same layout (walls, start, goal)."""
        if not isinstance(other, GridMap):
            return NotImplemented
        return self.start == other.start and self.goal == other.goal and np.array_equal(self.walls, other.walls)

    def __hash__(self) -> int:
        """Hash of the layout."""
        return hash((self.start, self.goal, self.walls.shape, self.walls.tobytes()))

    def free_cells(self) -> list[tuple[int, int]]:
        """All non-wall cells (start and goal included), row-major."""
        return [(r, c) for r in range(self.height) for c in range(self.width) if not self.walls[r, c]]

    @property
    def shortest_path_length(self) -> int:
        """Moves on a shortest start-to-goal path (the optimal return is minus this)."""
        length = shortest_path(self)
        assert length is not None  # construction guarantees reachability
        return length

    def distances_to_goal(self) -> list[list[int | None]]:
        """[H][W] BFS move counts to the goal (None: wall, or cannot reach it); V*(s) = -distance."""
        return _bfs_distances(self.walls, self.goal)

    def to_text(self) -> str:
        """The map in the file format (no comments); ``parse_map(m.to_text()) == m``."""
        rows = []
        for r in range(self.height):
            row = ["#" if self.walls[r, c] else "." for c in range(self.width)]
            if r == self.start[0]:
                row[self.start[1]] = "S"
            if r == self.goal[0]:
                row[self.goal[1]] = "G"
            rows.append("".join(row))
        return "\n".join(rows) + "\n"


def shortest_path(grid_map: GridMap) -> int | None:
    """Breadth-first number of moves from start to goal, None if unreachable. Plain Python."""
    return _bfs_distances(grid_map.walls, grid_map.start)[grid_map.goal[0]][grid_map.goal[1]]


def parse_map(text: str, name: str = "<string>", source: str | None = None) -> GridMap:
    """Parse the ASCII map format (see the module docstring); ``source`` prefixes error messages."""
    src = source if source is not None else name
    rows: list[str] = []
    row_lines: list[int] = []  # 1-based file line of each row
    blank_after_rows: int | None = None  # first blank line seen after the map started
    for lineno, raw in enumerate(text.splitlines(), start=1):
        if raw.startswith(";"):
            continue
        line = raw.rstrip()
        if not line:
            if rows and blank_after_rows is None:
                blank_after_rows = lineno
            continue
        if blank_after_rows is not None:
            raise MapError(f"{src}:{blank_after_rows}: blank line inside the map (rows must be contiguous)")
        rows.append(line)
        row_lines.append(lineno)
    if not rows:
        raise MapError(f"{src}: empty map (no rows)")

    width = len(rows[0])
    start: tuple[int, int] | None = None
    goal: tuple[int, int] | None = None
    walls = np.zeros((len(rows), width), dtype=bool)  # [H, W]
    for r, (row, lineno) in enumerate(zip(rows, row_lines, strict=True)):
        for c, ch in enumerate(row):
            if ch not in _CHARS:
                raise MapError(f"{src}:{lineno}:{c + 1}: unknown character {ch!r} (expected one of {' '.join(_CHARS)})")
        if len(row) != width:
            raise MapError(
                f"{src}:{lineno}: row has {len(row)} cells, expected {width} (the width of line {row_lines[0]})"
            )
        for c, ch in enumerate(row):
            if ch == "#":
                walls[r, c] = True
            elif ch in "SG":
                first = start if ch == "S" else goal
                if first is not None:
                    what = "start" if ch == "S" else "goal"
                    raise MapError(
                        f"{src}:{lineno}:{c + 1}: second {what} cell {ch!r} "
                        f"(the first is at line {row_lines[first[0]]}, column {first[1] + 1})"
                    )
                if ch == "S":
                    start = (r, c)
                else:
                    goal = (r, c)
    if start is None:
        raise MapError(f"{src}: no start cell 'S'")
    if goal is None:
        raise MapError(f"{src}: no goal cell 'G'")
    if _bfs_distances(walls, start)[goal[0]][goal[1]] is None:
        raise MapError(
            f"{src}:{row_lines[goal[0]]}:{goal[1] + 1}: goal 'G' is unreachable from the start 'S' "
            f"at line {row_lines[start[0]]}, column {start[1] + 1}"
        )
    return GridMap(name=name, walls=walls, start=start, goal=goal, source=src)


def load_map(name_or_path: str | Path) -> GridMap:
    """A built-in map by name (``BUILTIN_MAPS``), otherwise a map file by path (name = file stem)."""
    key = str(name_or_path)
    if key in BUILTIN_MAPS:
        resource = importlib.resources.files("somtd.envs") / "maps" / f"{key}.txt"
        return parse_map(resource.read_text(encoding="utf-8"), name=key, source=f"maps/{key}.txt")
    path = Path(name_or_path)
    if not path.is_file():
        raise MapError(f"{key}: no such map file, and not a built-in map (built-ins: {', '.join(BUILTIN_MAPS)})")
    return parse_map(path.read_text(encoding="utf-8"), name=path.stem, source=str(path))


def transition_tables(grid_map: GridMap) -> tuple[list[list[int]], list[list[bool]]]:
    """Plain-Python ``(next_cell, valid)``, each [H*W][4].

    The cell index after each action (the same cell when the move is blocked) and whether the move is
    allowed. Wall cells map to themselves with no valid
    move.
    """
    h, w = grid_map.height, grid_map.width
    walls = grid_map.walls.tolist()
    next_cell: list[list[int]] = []
    valid: list[list[bool]] = []
    for r in range(h):
        for c in range(w):
            nxt, ok = [], []
            for dr, dc in MOVES:
                nr, nc = r + dr, c + dc
                allowed = not walls[r][c] and 0 <= nr < h and 0 <= nc < w and not walls[nr][nc]
                nxt.append(nr * w + nc if allowed else r * w + c)
                ok.append(allowed)
            next_cell.append(nxt)
            valid.append(ok)
    return next_cell, valid


@dataclass
class GridState:
    """Batched gridworld state.

    ``cell`` is the flat cell index ``row * W + col``; use ``GridWorld.positions`` for (row, col) and
    ``GridWorld.state_at`` to build a state at given cells.
    """

    cell: torch.Tensor
    """[A, E] long: current cell (never the goal: finished envs are already reset)."""
    t: torch.Tensor
    """[A, E] long: moves taken in the current episode."""


class GridWorld(EnvBase):
    """Batched gridworld (``somtd.envs.base.EnvBase``): A agents x E envs, stepped by a few tensor gathers.

    ``step`` and ``model`` index precomputed [H*W*4] next-cell / valid tables, so their cost is independent of
    the map. ``StepResult.info`` holds ``t`` [A, E] long (the episode's move count after this move and before
    any reset, so for finished envs it is the episode length and minus the return) and ``blocked`` [A, E] bool
    (the action was not in A(s); the agent stayed put).
    """

    kind = "gridworld"
    action_names = ACTIONS
    deterministic = True
    obs_meaning = "(row / (H - 1), col / (W - 1)) of the agent's cell, H x W the map size; rows grow downward"
    num_actions = 4
    obs_dim = 2

    def __init__(
        self,
        grid_map: GridMap,
        num_agents: int,
        num_envs: int,
        max_steps: int,
        seeds: torch.Tensor,
        device: str | torch.device = "cpu",
    ) -> None:
        """Build it; the arguments are described in the class docstring."""
        if num_agents < 1 or num_envs < 1 or max_steps < 1:
            raise ValueError(f"need num_agents, num_envs, max_steps >= 1, got {num_agents}, {num_envs}, {max_steps}")
        seeds = torch.as_tensor(seeds, dtype=torch.int64, device=device)  # [A]
        if seeds.shape != (num_agents,):
            raise ValueError(f"seeds must have shape [{num_agents}], got {list(seeds.shape)}")
        self.grid_map = grid_map
        self.num_agents = num_agents
        self.num_envs = num_envs
        self.max_steps = max_steps
        self.seeds = seeds  # [A]
        self.device = torch.device(device)
        self.height, self.width = grid_map.height, grid_map.width
        self.num_states = self.height * self.width
        self.start_index = grid_map.start[0] * self.width + grid_map.start[1]
        self.goal_index = grid_map.goal[0] * self.width + grid_map.goal[1]
        self.shortest_path_length = grid_map.shortest_path_length

        next_cell, valid = transition_tables(grid_map)
        self._next = torch.tensor(next_cell, dtype=torch.int64, device=self.device)  # [S, K]
        self._valid = torch.tensor(valid, dtype=torch.bool, device=self.device)  # [S, K]
        self._next_flat = self._next.reshape(-1)  # [S*K]
        self._valid_flat = self._valid.reshape(-1)  # [S*K]
        rs, cs = max(self.height - 1, 1), max(self.width - 1, 1)
        coords = [(r / rs, c / cs) for r in range(self.height) for c in range(self.width)]
        self._obs = torch.tensor(coords, dtype=torch.float32, device=self.device)  # [S, D]
        self._free = torch.tensor(
            [r * self.width + c for r, c in grid_map.free_cells()], dtype=torch.int64, device=self.device
        )  # [M]
        self._scale = torch.tensor([rs, cs], dtype=torch.float32, device=self.device)  # [D]
        self._hi = torch.tensor([self.height - 1, self.width - 1], dtype=torch.int64, device=self.device)  # [D]

    # --- state helpers --------------------------------------------------------------------------------------

    def state_at(self, cells: torch.Tensor, t: torch.Tensor | None = None) -> GridState:
        """A state at the given flat cells [A, E] long (``t`` defaults to 0)."""
        cells = torch.as_tensor(cells, dtype=torch.int64, device=self.device)  # [A, E]
        if t is None:
            t = torch.zeros_like(cells)  # [A, E]
        return GridState(cell=cells, t=torch.as_tensor(t, dtype=torch.int64, device=self.device))

    def positions(self, state: GridState) -> torch.Tensor:
        """[A, E, 2] long (row, col) of the current cells."""
        return torch.stack((state.cell // self.width, state.cell % self.width), dim=-1)  # [A, E, 2]

    def cell_obs(self, cells: torch.Tensor) -> torch.Tensor:
        """Observations [..., D] of flat cell indices [...]."""
        return self._obs[cells]  # [..., D]

    def cell_valid(self, cells: torch.Tensor) -> torch.Tensor:
        """A(s) masks [..., K] bool of flat cell indices [...]."""
        return self._valid[cells]  # [..., K]

    # --- EnvBase --------------------------------------------------------------------------------------------

    def reset(self) -> tuple[GridState, torch.Tensor]:
        """Reset; see the class docstring."""
        cell = torch.full((self.num_agents, self.num_envs), self.start_index, dtype=torch.int64, device=self.device)
        state = GridState(cell=cell, t=torch.zeros_like(cell))  # [A, E], [A, E]
        return state, self._obs[cell]  # [A, E, D]

    def step(self, state: GridState, actions: torch.Tensor) -> StepResult:
        """Move every env by ``actions`` [A, E] long in {0, 1, 2, 3} (not range-checked: hot path)."""
        flat = state.cell * self.num_actions + actions  # [A, E]
        nxt = self._next_flat[flat]  # [A, E]
        blocked = ~self._valid_flat[flat]  # [A, E]
        t = state.t + 1  # [A, E]
        terminated = nxt == self.goal_index  # [A, E]
        truncated = (t >= self.max_steps) & ~terminated  # [A, E]
        done = terminated | truncated  # [A, E]
        cell = torch.where(done, self.start_index, nxt)  # [A, E]
        return StepResult(
            state=GridState(cell=cell, t=torch.where(done, 0, t)),  # [A, E], [A, E]
            obs=self._obs[cell],  # [A, E, D]
            next_obs=self._obs[nxt],  # [A, E, D]
            reward=torch.full(nxt.shape, -1.0, dtype=torch.float32, device=self.device),  # [A, E]
            terminated=terminated,
            truncated=truncated,
            info={"t": t, "blocked": blocked},
        )

    def valid_actions(self, state: GridState) -> torch.Tensor:
        """[A, E, K] bool mask of the actions allowed in ``state``."""
        return self._valid[state.cell]  # [A, E, K]

    def model(self, state: GridState) -> ModelPrediction:
        """Look-ahead for all 4 actions; an invalid action predicts staying put at -1 (what ``step`` does)."""
        nxt = self._next[state.cell]  # [A, E, K]
        return ModelPrediction(
            next_obs=self._obs[nxt],  # [A, E, K, D]
            reward=torch.full(nxt.shape, -1.0, dtype=torch.float32, device=self.device),  # [A, E, K]
            terminated=nxt == self.goal_index,  # [A, E, K]
            valid=self._valid[state.cell],  # [A, E, K]
        )

    def model_states(self, state: GridState) -> GridState:
        """``model``'s successor cells as one state of E*K envs per agent (row ``e * K + k``, action ``k``).

        No reset (a goal successor stays on the goal); each env's move count ``t`` is repeated K times.
        """
        a, e = state.cell.shape  # A, E
        k = self.num_actions  # K
        nxt = self._next[state.cell]  # [A, E, K]
        return GridState(cell=nxt.reshape(a, e * k), t=state.t.repeat_interleave(k, dim=1))  # [A, E*K] each

    def model_step(self, state: GridState, actions: torch.Tensor) -> tuple[ModelPrediction, GridState]:
        """The successor of each env under its own action ``actions`` [A, E] long: ([A, E, 1(, D)], state [A, E]).

        ``model``'s column and ``model_states``' row for that action; no reset, each env's ``t`` kept.
        """
        act = actions.unsqueeze(-1)  # [A, E, 1]
        nxt = self._next[state.cell].gather(-1, act)  # [A, E, 1]
        pred = ModelPrediction(
            next_obs=self._obs[nxt],  # [A, E, 1, D]
            reward=torch.full(nxt.shape, -1.0, dtype=torch.float32, device=self.device),  # [A, E, 1]
            terminated=nxt == self.goal_index,  # [A, E, 1]
            valid=self._valid[state.cell].gather(-1, act),  # [A, E, 1]
        )
        return pred, GridState(cell=nxt.squeeze(-1), t=state.t)  # [A, E] each

    def valid_actions_obs(self, obs: torch.Tensor) -> torch.Tensor:
        """A(s) masks [..., K] bool of the cells that observations [..., D] show."""
        return self.cell_valid(self.state_index(obs))  # [..., K]

    def observe(self, state: GridState) -> torch.Tensor:
        """Observations [A, E, D] of the state's cells."""
        return self.cell_obs(state.cell)  # [A, E, D]

    def state_from_obs(self, obs: torch.Tensor) -> GridState:
        """A state [A, M] (every agent in the same M cells) at the cells nearest to ``obs`` [M, D] (or [D]).

        Raises ``ValueError`` naming the first observation whose cell is a wall.
        """
        o = torch.as_tensor(obs, dtype=torch.float32, device=self.device).reshape(-1, self.obs_dim)  # [M, D]
        cells = self.state_index(o)  # [M]
        wall = torch.from_numpy(np.array(self.grid_map.walls, dtype=bool).reshape(-1))[cells.cpu()]  # [M] bool
        if bool(wall.any()):
            i = int(wall.nonzero()[0, 0])
            raise ValueError(f"observation {o[i].tolist()} is a wall cell")
        return self.state_at(cells.view(1, -1).expand(self.num_agents, -1).contiguous())  # [A, M]

    def state_index(self, obs: torch.Tensor) -> torch.Tensor:
        """Nearest cell ``row * W + col`` [...] long of observations [..., 2] (clamped into the grid)."""
        rc = torch.round(obs * self._scale).long()  # [..., D]
        rc = torch.minimum(rc.clamp_min(0), self._hi)  # [..., D]
        return rc[..., 0] * self.width + rc[..., 1]  # [...]

    def representative_states(self, count: int) -> torch.Tensor:
        """All free cells (start and goal included, row-major) per agent: [A, M, D]; ignores ``count``."""
        obs = self._obs[self._free]  # [M, D]
        return obs.unsqueeze(0).expand(self.num_agents, -1, -1).clone()  # [A, M, D]

    # --- extras ---------------------------------------------------------------------------------------------

    def free_cell_indices(self) -> torch.Tensor:
        """[M] long flat indices of the free cells, row-major (the order of ``representative_states``)."""
        return self._free.clone()  # [M]

    def optimal_values(self) -> torch.Tensor:
        """[S] float32 V*(s) = -(moves to the goal) under the optimal policy.

        0 at the goal, NaN for walls and cells that cannot reach the goal. Index with ``state_index`` to score a learnt
        value function.
        """
        dist = self.grid_map.distances_to_goal()
        flat = [float("nan") if d is None else -float(d) for row in dist for d in row]
        return torch.tensor(flat, dtype=torch.float32, device=self.device)  # [S]
