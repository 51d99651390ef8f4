"""Arenas for the Khepera simulation: a rectangular desk with border walls and wooden blocks on it.

An arena file is YAML, units metres and degrees, origin at the desk's lower-left corner, x right, y up::

    name: office                      # optional, defaults to the file name
    size: [1.2, 0.8]                  # width, height; the four border walls are implicit
    obstacles:                        # optional
      - {type: box, center: [0.3, 0.2], size: [0.10, 0.05], angle: 30}   # angle optional, default 0
      - {type: circle, center: [0.9, 0.6], radius: 0.04}
    start_region: {center: [0.6, 0.4], size: [0.4, 0.3]}               # optional, default the whole desk

Built-in arenas live in ``somtd/envs/arenas/<name>.yaml`` (packaged); ``load_arena`` takes a built-in name or
a path. Every problem is reported as one ``ArenaError`` naming the file and the entry (``obstacles[2].type``).

``random`` is generated instead (``random_arena``): ``RandomArenaParams.layouts`` desks with random blocks,
tiled side by side into one arena and walled off from each other by 2 cm block walls (``RANDOM_WALL``); a start
pose drawn uniformly over the free space lands in one of them, so every episode sees a random layout. The
layouts depend only on ``RandomArenaParams`` (its ``seed``), never on an agent's seed: a population and its solo
runs see the same arena, and the env's own reset stream decides which layout each episode starts in.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

from somtd.envs.khepera.params import RandomArenaParams
from somtd.rng import uniform

RANDOM = "random"
"""The arena name that generates random layouts (``random_arena``)."""
RANDOM_WALL = 0.02
"""Thickness (metres) of the block walls between the tiled desks of ``random``: no ray or robot crosses them."""
STREAM_ARENA = 9
"""``somtd.rng`` stream of the random layouts (counter = layout index; unused by every other stream)."""
ROBOT_RADIUS_DEFAULT = 0.0275
"""Khepera I body radius in metres (55 mm diameter), used by ``load_arena``'s free-space check."""


class ArenaError(ValueError):
    """An arena file could not be loaded; the message names the file and the offending entry."""


@dataclass(frozen=True)
class Box:
    """A rectangular block: centre (x, y) metres, size (w, h) metres, angle in degrees (counter-clockwise)."""

    center: tuple[float, float]
    size: tuple[float, float]
    angle: float = 0.0

    def corners(self) -> np.ndarray:
        """[4, 2] corners in counter-clockwise order."""
        a = math.radians(self.angle)
        c, s = math.cos(a), math.sin(a)
        hw, hh = self.size[0] / 2.0, self.size[1] / 2.0
        local = np.array([[-hw, -hh], [hw, -hh], [hw, hh], [-hw, hh]])  # [4, 2]
        rot = np.array([[c, -s], [s, c]])  # [2, 2]
        return local @ rot.T + np.asarray(self.center)  # [4, 2]


@dataclass(frozen=True)
class Circle:
    """A round block: centre (x, y) metres, radius metres."""

    center: tuple[float, float]
    radius: float


@dataclass(frozen=True)
class Arena:
    """A desk of ``size`` (width, height) metres with border walls and the listed obstacles."""

    name: str
    size: tuple[float, float]
    boxes: tuple[Box, ...] = ()
    circles: tuple[Circle, ...] = ()
    start_region: tuple[tuple[float, float], tuple[float, float]] | None = None
    """((cx, cy), (w, h)) where episodes start, or None for the whole desk."""
    source: str = "<memory>"
    tiles: tuple[tuple[float, float, float, float], ...] = ()
    """``random``: (xmin, ymin, xmax, ymax) of each tiled desk; empty for a single desk."""

    def tile_of(self, x: float, y: float) -> int:
        """Index of the tiled desk that contains (x, y), or -1 (a single-desk arena: always -1)."""
        for i, (x0, y0, x1, y1) in enumerate(self.tiles):
            if x0 <= x <= x1 and y0 <= y <= y1:
                return i
        return -1

    def tile_arena(self, i: int) -> tuple[Arena, tuple[float, float]]:
        """Desk ``i`` of a tiled arena as an arena of its own (local coordinates) and its offset (x0, y0)."""
        x0, y0, x1, y1 = self.tiles[i]
        boxes = tuple(
            Box((b.center[0] - x0, b.center[1] - y0), b.size, b.angle)
            for b in self.boxes
            if x0 < b.center[0] < x1 and y0 < b.center[1] < y1
        )
        circles = tuple(
            Circle((c.center[0] - x0, c.center[1] - y0), c.radius)
            for c in self.circles
            if x0 < c.center[0] < x1 and y0 < c.center[1] < y1
        )
        return Arena(f"{self.name}[{i}]", (x1 - x0, y1 - y0), boxes, circles, source=self.source), (x0, y0)

    @property
    def start_bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the start region (the whole desk if none is given)."""
        if self.start_region is None:
            return 0.0, 0.0, self.size[0], self.size[1]
        (cx, cy), (w, h) = self.start_region
        return cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0


def builtin_arenas() -> list[str]:
    """Names of the packaged arenas, ``random`` included."""
    root = resources.files("somtd.envs") / "arenas"
    return sorted([RANDOM, *(p.name[: -len(".yaml")] for p in root.iterdir() if p.name.endswith(".yaml"))])


def load_arena(name_or_path: str | Path | Arena, random: RandomArenaParams | None = None) -> Arena:
    """Load a built-in arena by name (``empty``, ``office``, ``cluttered``, ...) or an arena file by path.

    ``random`` generates one (``random_arena`` with ``random``, default ``RandomArenaParams()``).
    """
    if isinstance(name_or_path, Arena):
        return name_or_path
    text_name = str(name_or_path)
    if text_name == RANDOM:
        return random_arena(random if random is not None else RandomArenaParams())
    path = Path(text_name)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.is_file():
            raise ArenaError(f"{text_name}: no such arena file")
        source = str(path)
        text = path.read_text()
        default_name = path.stem
    else:
        res = resources.files("somtd.envs") / "arenas" / f"{text_name}.yaml"
        if not res.is_file():
            raise ArenaError(
                f"unknown arena {text_name!r}: not a built-in ({', '.join(builtin_arenas())}) and not a file"
            )
        source = f"somtd/envs/arenas/{text_name}.yaml"
        text = res.read_text()
        default_name = text_name
    return parse_arena(text, source=source, default_name=default_name)


def _err(source: str, entry: str, msg: str) -> ArenaError:
    return ArenaError(f"{source}: {entry}: {msg}")


def _number(source: str, entry: str, v: Any, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise _err(source, entry, f"expected a number, got {v!r}")
    if positive and v <= 0:
        raise _err(source, entry, f"must be positive, got {v!r}")
    return float(v)


def _pair(source: str, entry: str, v: Any, positive: bool = False) -> tuple[float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise _err(source, entry, f"expected a list of two numbers [x, y], got {v!r}")
    return (_number(source, f"{entry}[0]", v[0], positive), _number(source, f"{entry}[1]", v[1], positive))


def _check_keys(source: str, entry: str, d: dict, required: set[str], optional: set[str]) -> None:
    for key in sorted(required):
        if key not in d:
            raise _err(source, f"{entry}.{key}" if entry else key, "missing")
    unknown = sorted(set(d) - required - optional)
    if unknown:
        where = f"{entry}.{unknown[0]}" if entry else str(unknown[0])
        raise _err(source, where, f"unknown field (allowed: {', '.join(sorted(required | optional))})")


def parse_arena(text: str, source: str = "<string>", default_name: str = "arena") -> Arena:
    """Parse and validate arena YAML text; ``source`` names the file in error messages."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ArenaError(f"{source}: invalid YAML: {e}") from None
    if not isinstance(data, dict):
        got = type(data).__name__
        raise ArenaError(f"{source}: expected a mapping with 'size' and 'obstacles', got {got}")
    _check_keys(source, "", data, {"size"}, {"name", "obstacles", "start_region"})
    name = data.get("name", default_name)
    if not isinstance(name, str):
        raise _err(source, "name", f"expected a string, got {name!r}")
    width, height = _pair(source, "size", data["size"], positive=True)
    obstacles = data.get("obstacles") or []
    if not isinstance(obstacles, list):
        raise _err(source, "obstacles", f"expected a list, got {type(obstacles).__name__}")
    boxes: list[Box] = []
    circles: list[Circle] = []
    eps = 1e-9
    for i, ob in enumerate(obstacles):
        entry = f"obstacles[{i}]"
        if not isinstance(ob, dict):
            raise _err(source, entry, f"expected a mapping with 'type', got {ob!r}")
        if "type" not in ob:
            raise _err(source, f"{entry}.type", "missing (box or circle)")
        kind = ob["type"]
        if kind == "box":
            _check_keys(source, entry, ob, {"type", "center", "size"}, {"angle"})
            box = Box(
                center=_pair(source, f"{entry}.center", ob["center"]),
                size=_pair(source, f"{entry}.size", ob["size"], positive=True),
                angle=_number(source, f"{entry}.angle", ob.get("angle", 0.0)),
            )
            c = box.corners()  # [4, 2]
            if (
                c[:, 0].min() < -eps
                or c[:, 1].min() < -eps
                or c[:, 0].max() > width + eps
                or (c[:, 1].max() > height + eps)
            ):
                raise _err(source, entry, f"box reaches outside the {width} x {height} m arena")
            boxes.append(box)
        elif kind == "circle":
            _check_keys(source, entry, ob, {"type", "center", "radius"}, set())
            circ = Circle(
                center=_pair(source, f"{entry}.center", ob["center"]),
                radius=_number(source, f"{entry}.radius", ob["radius"], positive=True),
            )
            (cx, cy), r = circ.center, circ.radius
            if cx - r < -eps or cy - r < -eps or cx + r > width + eps or cy + r > height + eps:
                raise _err(source, entry, f"circle reaches outside the {width} x {height} m arena")
            circles.append(circ)
        else:
            raise _err(source, f"{entry}.type", f"unknown obstacle type {kind!r} (allowed: box, circle)")
    start = None
    if data.get("start_region") is not None:
        sr = data["start_region"]
        if not isinstance(sr, dict):
            raise _err(source, "start_region", f"expected a mapping with center and size, got {sr!r}")
        _check_keys(source, "start_region", sr, {"center", "size"}, set())
        sc = _pair(source, "start_region.center", sr["center"])
        ss = _pair(source, "start_region.size", sr["size"], positive=True)
        if (
            sc[0] - ss[0] / 2 < -eps
            or sc[1] - ss[1] / 2 < -eps
            or sc[0] + ss[0] / 2 > width + eps
            or (sc[1] + ss[1] / 2 > height + eps)
        ):
            raise _err(source, "start_region", "reaches outside the arena")
        start = (sc, ss)
    arena = Arena(
        name=name,
        size=(width, height),
        boxes=tuple(boxes),
        circles=tuple(circles),
        start_region=start,
        source=source,
    )
    if free_fraction(arena, ROBOT_RADIUS_DEFAULT) <= 0.0:
        where = "start_region" if start is not None else "obstacles"
        raise _err(
            source,
            where,
            f"no free space for the robot (diameter {2000 * ROBOT_RADIUS_DEFAULT:.0f} mm) in the start region",
        )
    return arena


def clearance_np(arena: Arena, xy: np.ndarray) -> np.ndarray:
    """Distance from points [M, 2] to the nearest wall or obstacle surface (negative inside), plain numpy [M].

    A direct, uncached computation over all obstacles (the env uses a culled batched version); used for arena
    validation and as an oracle in tests.
    """
    w, h = arena.size
    d = np.minimum(np.minimum(xy[:, 0], w - xy[:, 0]), np.minimum(xy[:, 1], h - xy[:, 1]))  # [M]
    for box in arena.boxes:
        a = math.radians(box.angle)
        c, s = math.cos(a), math.sin(a)
        rel = xy - np.asarray(box.center)  # [M, 2]
        q = np.stack([rel[:, 0] * c + rel[:, 1] * s, -rel[:, 0] * s + rel[:, 1] * c], axis=1)  # [M, 2]
        e = np.abs(q) - np.asarray(box.size) / 2.0  # [M, 2]
        sd = np.linalg.norm(np.maximum(e, 0.0), axis=1) + np.minimum(e.max(axis=1), 0.0)  # [M]
        d = np.minimum(d, sd)  # [M]
    for circ in arena.circles:
        sd = np.linalg.norm(xy - np.asarray(circ.center), axis=1) - circ.radius  # [M]
        d = np.minimum(d, sd)  # [M]
    return d  # [M]


def free_fraction(arena: Arena, robot_radius: float, margin: float = 0.0, resolution: float = 0.005) -> float:
    """Fraction of a regular grid of start-region points where the robot (plus ``margin``) fits."""
    x0, y0, x1, y1 = arena.start_bounds
    xs = np.arange(x0 + resolution / 2, x1, resolution)  # [Gx]
    ys = np.arange(y0 + resolution / 2, y1, resolution)  # [Gy]
    if len(xs) == 0 or len(ys) == 0:
        xs, ys = np.array([(x0 + x1) / 2]), np.array([(y0 + y1) / 2])  # [1], [1]
    gx, gy = np.meshgrid(xs, ys, indexing="ij")  # [Gx, Gy]
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)  # [M, 2]
    ok = clearance_np(arena, pts) >= robot_radius + margin  # [M]
    return float(ok.mean())


@functools.lru_cache(maxsize=16)
def random_arena(spec: RandomArenaParams) -> Arena:
    """The ``random`` arena of ``spec``: ``spec.layouts`` desks with random blocks, tiled and walled off.

    Desk l (row-major on a square-ish grid) has ``spec.obstacles`` blocks drawn from ``somtd.rng`` (seed
    ``spec.seed``, stream ``STREAM_ARENA``, counter l): each a box (sides uniform in [min_size, max_size],
    angle uniform in [0, 180) degrees) or a circle (diameter uniform in the same range) with probability one
    half, centred uniformly where it fits inside the desk. Blocks may touch or overlap each other (a corner
    or a dead end); a desk without room for the robot is an ``ArenaError``.
    """
    try:
        spec.check()
    except ValueError as exc:
        raise ArenaError(f"random: {exc}") from None
    w, h = (float(v) for v in spec.size)
    t = RANDOM_WALL
    cols = math.ceil(math.sqrt(spec.layouts))
    rows = math.ceil(spec.layouts / cols)
    width, height = cols * w + (cols - 1) * t, rows * h + (rows - 1) * t
    boxes: list[Box] = []
    circles: list[Circle] = []
    for c in range(1, cols):  # walls between the desks, full height / width
        boxes.append(Box((c * (w + t) - t / 2, height / 2), (t, height)))
    for r in range(1, rows):
        boxes.append(Box((width / 2, r * (h + t) - t / 2), (width, t)))
    tiles = []
    lo, hi = spec.min_size, spec.max_size
    for layout in range(spec.layouts):
        x0, y0 = (layout % cols) * (w + t), (layout // cols) * (h + t)
        tiles.append((x0, y0, x0 + w, y0 + h))
        seeds = torch.tensor([spec.seed], dtype=torch.int64)  # [1]
        u = uniform(seeds, STREAM_ARENA, layout, (max(spec.obstacles, 1), 6))[0].double().numpy()  # [O, 6]
        for k in range(spec.obstacles):
            kind, ux, uy, us, ut, ua = (float(v) for v in u[k])
            if kind < 0.5:
                bw, bh = lo + (hi - lo) * us, lo + (hi - lo) * ut
                reach = 0.5 * math.hypot(bw, bh)  # bounding circle: the box fits at any angle
                cx, cy = x0 + reach + (w - 2 * reach) * ux, y0 + reach + (h - 2 * reach) * uy
                boxes.append(Box((cx, cy), (bw, bh), 180.0 * ua))
            else:
                rad = 0.5 * (lo + (hi - lo) * us)
                cx, cy = x0 + rad + (w - 2 * rad) * ux, y0 + rad + (h - 2 * rad) * uy
                circles.append(Circle((cx, cy), rad))
    source = f"random(seed={spec.seed}, layouts={spec.layouts}, obstacles={spec.obstacles})"
    arena = Arena(RANDOM, (width, height), tuple(boxes), tuple(circles), None, source, tuple(tiles))
    for i in range(len(tiles)):
        if free_fraction(arena.tile_arena(i)[0], ROBOT_RADIUS_DEFAULT, margin=0.005) <= 0.0:
            raise ArenaError(f"random: layout {i} leaves no free space for the robot; use fewer or smaller obstacles")
    return arena
