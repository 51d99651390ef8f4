"""Pictures of what was learned: arrays in, RGB images (``[H, W, 3]`` uint8 numpy, HWC) out.

Pure rendering with matplotlib's Agg canvas (no display needed, no pyplot global state). Every
``*_image`` function returns an HWC uint8 array, ready for
``SummaryWriter.add_image(tag, img, step, dataformats="HWC")`` and for ``save_png(img, path)``; the matching
``*_figure`` function returns the matplotlib ``Figure`` for further styling.

Gridworld (observations are ``(row / (H - 1), col / (W - 1))``):

- ``gridworld_value_image``: learned value of every free cell as a heatmap, walls black, greedy path on it;
- ``gridworld_neurons_image``: the map's prototypes in grid space, 4-neighbour topology links, over the walls.

Khepera (observations are the 8 IR readings / 1023):

- ``khepera_trajectory_image``: top-down view of an episode on the arena, collisions marked;
- ``khepera_prototypes_image``: every neuron drawn as a small robot, its 8 sensor activations as wedges at the
  sensor angles, its body coloured by learned value, on the map's rows x cols layout (the paper's figure 5).

Convenience wrappers that compute the inputs from a batched env and value function (duck-typed: anything with
``value(obs [A, M, D]) -> [A, M]`` and, for prototypes, ``w`` [A, N, D], ``rows``, ``cols``):
``cell_values``, ``gridworld_images``, ``khepera_images``.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PatchCollection, PolyCollection
from matplotlib.colors import Normalize, to_rgb
from matplotlib.figure import Figure
from matplotlib.patches import Circle as CirclePatch
from matplotlib.patches import Polygon, Rectangle
from PIL import Image

from somtd.envs.khepera import robot
from somtd.envs.khepera.params import KheperaParams

DPI = 80
"""Default resolution: the images stay a few hundred pixels wide (PNGs well under 100 KB)."""

VALUE_CMAP = "viridis"
WALL_COLOUR = "#202020"
PATH_COLOUR = "#ff3b30"

_BODY_RADIUS = KheperaParams().body_radius  # Khepera I is 55 mm across


# -- image plumbing ----------------------------------------------------------------------------------------


def new_figure(width: float = 4.0, height: float = 4.0, dpi: int = DPI) -> Figure:
    """A figure on its own Agg canvas (no pyplot)."""
    fig = Figure(figsize=(width, height), dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def figure_to_array(fig: Figure) -> np.ndarray:
    """Render ``fig`` to an RGB image [H, W, 3] uint8."""
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()  # [H, W, 3]


def save_png(image: np.ndarray | Figure, path: str | Path, max_bytes: int | None = 100_000) -> Path:
    """Write an HWC uint8 image (or a figure) as an optimised PNG; returns the path.

    An RGB encoding larger than ``max_bytes`` is written as a 256-colour palette PNG instead (None: never).
    """
    arr = figure_to_array(image) if isinstance(image, Figure) else np.asarray(image)  # [H, W, 3]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(png_bytes(arr, max_bytes))
    return path


def png_bytes(image: np.ndarray, max_bytes: int | None = None) -> bytes:
    """The PNG encoding of an HWC uint8 image (palette-quantised if the RGB one exceeds ``max_bytes``)."""
    img = Image.fromarray(np.asarray(image).astype(np.uint8))
    buf = io.BytesIO()
    img.save(buf, format="PNG", optimize=True)
    if max_bytes is not None and buf.tell() > max_bytes:
        buf = io.BytesIO()
        img.quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(
            buf, format="PNG", optimize=True
        )
    return buf.getvalue()


def save_gif(frames: Sequence[np.ndarray], path: str | Path, fps: float = 10.0) -> Path:
    """Write HWC uint8 frames as a looping GIF (PIL)."""
    if not frames:
        raise ValueError("no frames to write")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    imgs = [Image.fromarray(np.asarray(f).astype(np.uint8)) for f in frames]
    imgs[0].save(path, format="GIF", save_all=True, append_images=imgs[1:], duration=max(1, int(1000 / fps)), loop=0)
    return path


# -- gridworld ---------------------------------------------------------------------------------------------


def obs_to_cells(obs: Any, height: int, width: int) -> np.ndarray:
    """Gridworld observations [..., 2] (``row / (H - 1), col / (W - 1)``) to float (row, col) [..., 2]."""
    o = np.asarray(_numpy(obs), dtype=np.float64)  # [..., 2]
    return o * np.array([max(height - 1, 1), max(width - 1, 1)], dtype=np.float64)  # [..., 2]


def _numpy(x: Any) -> Any:
    if hasattr(x, "detach"):
        return x.detach().cpu().numpy()
    return x


def _draw_walls(ax: Any, walls: np.ndarray, colour: str = WALL_COLOUR) -> None:
    h, w = walls.shape
    rgba = np.zeros((h, w, 4))  # [H, W, 4]
    rgba[walls] = (*_hex_rgb(colour), 1.0)
    ax.imshow(rgba, origin="upper", extent=(-0.5, w - 0.5, h - 0.5, -0.5), interpolation="nearest", zorder=2)


def _hex_rgb(colour: str) -> tuple[float, float, float]:
    return to_rgb(colour)


def _grid_axes(ax: Any, h: int, w: int) -> None:
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def _draw_path(ax: Any, path_rc: np.ndarray | None, start: Any, goal: Any) -> None:
    if path_rc is not None and len(path_rc):
        p = np.asarray(path_rc, dtype=np.float64).reshape(-1, 2)  # [L, 2]
        ax.plot(p[:, 1], p[:, 0], color=PATH_COLOUR, lw=2.0, zorder=5, solid_capstyle="round")
        ax.plot(p[-1, 1], p[-1, 0], "o", color=PATH_COLOUR, ms=4, zorder=6)
    if start is not None:
        ax.plot(start[1], start[0], "s", mfc="white", mec="black", ms=10, zorder=7)
        ax.annotate("S", (start[1], start[0]), ha="center", va="center", fontsize=7, fontweight="bold", zorder=8)
    if goal is not None:
        ax.plot(goal[1], goal[0], "*", mfc="gold", mec="black", ms=12, zorder=7)


def _grid_figure(h: int, w: int, title: str | None, dpi: int, colorbar: bool = True) -> tuple[Figure, Any, Any]:
    """Figure, grid axes (equal aspect, about 3.2 inches across) and colour-bar axes, laid out in inches."""
    aw = 3.2 if w >= h else 3.2 * w / h  # axes width, inches
    ah = aw * h / w  # axes height
    left, bottom, top = 0.08, 0.08, 0.32 if title else 0.08
    right = 0.95 if colorbar else 0.08
    fw, fh = left + aw + right, bottom + ah + top
    fig = new_figure(fw, fh, dpi=dpi)
    ax = fig.add_axes((left / fw, bottom / fh, aw / fw, ah / fh))
    cax = (
        fig.add_axes(((left + aw + 0.12) / fw, (bottom + 0.1 * ah) / fh, 0.14 / fw, 0.8 * ah / fh))
        if colorbar
        else None
    )
    return fig, ax, cax


def gridworld_value_figure(
    walls: np.ndarray,
    values: np.ndarray,
    path: np.ndarray | None = None,
    start: tuple[int, int] | None = None,
    goal: tuple[int, int] | None = None,
    title: str | None = None,
    dpi: int = DPI,
) -> Figure:
    """Heatmap of ``values`` [H, W] (NaN or walls hidden) with walls, path, start and goal.

    The walls are ``walls`` [H, W] bool; the path ``path`` [L, 2] in (row, col) cell units is drawn on top,
    with a start square and a goal star.
    """
    walls = np.asarray(walls, dtype=bool)  # [H, W]
    vals = np.array(_numpy(values), dtype=np.float64)  # [H, W]
    if vals.shape != walls.shape:
        raise ValueError(f"values have shape {vals.shape}, walls {walls.shape}")
    vals[walls] = np.nan
    h, w = walls.shape
    fig, ax, cax = _grid_figure(h, w, title, dpi)
    finite = vals[np.isfinite(vals)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if hi <= lo:
        hi = lo + 1e-6
    im = ax.imshow(
        np.ma.masked_invalid(vals),
        origin="upper",
        cmap=VALUE_CMAP,
        vmin=lo,
        vmax=hi,
        extent=(-0.5, w - 0.5, h - 0.5, -0.5),
        interpolation="nearest",
        zorder=1,
    )
    _draw_walls(ax, walls)
    _draw_path(ax, path, start, goal)
    _grid_axes(ax, h, w)
    cb = fig.colorbar(im, cax=cax)
    cb.set_label("V(s)")
    cb.ax.tick_params(labelsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    return fig


def gridworld_value_image(
    walls: np.ndarray,
    values: np.ndarray,
    path: np.ndarray | None = None,
    start: tuple[int, int] | None = None,
    goal: tuple[int, int] | None = None,
    title: str | None = None,
    dpi: int = DPI,
) -> np.ndarray:
    """``gridworld_value_figure`` rendered: [H, W, 3] uint8."""
    return figure_to_array(gridworld_value_figure(walls, values, path, start, goal, title, dpi))


def topology_segments(points: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """Line segments [L, 2, P] between 4-neighbour neurons of a rows x cols map, for points [N, P].

    Neuron n is at row n // cols, column n % cols; L = rows * (cols - 1) + (rows - 1) * cols.
    """
    p = np.asarray(points, dtype=np.float64).reshape(rows, cols, -1)  # [R, C, P]
    horiz = np.stack((p[:, :-1], p[:, 1:]), axis=2).reshape(-1, 2, p.shape[-1])  # [R*(C-1), 2, P]
    vert = np.stack((p[:-1], p[1:]), axis=2).reshape(-1, 2, p.shape[-1])  # [(R-1)*C, 2, P]
    return np.concatenate((horiz, vert), axis=0)  # [L, 2, P]


def gridworld_neurons_figure(
    walls: np.ndarray,
    prototypes: np.ndarray,
    rows: int,
    cols: int,
    neuron_values: np.ndarray | None = None,
    path: np.ndarray | None = None,
    start: tuple[int, int] | None = None,
    goal: tuple[int, int] | None = None,
    title: str | None = None,
    dpi: int = DPI,
) -> Figure:
    """The map in grid space: prototypes and their 4-neighbour links over the walls.

    ``prototypes`` [N, 2] are in observation space (scaled to cells with the walls' shape), with 4-neighbour
    links between them, drawn over the walls; neurons are coloured by ``neuron_values`` [N] if given.
    ``path`` [L, 2] (row, col) is drawn faintly underneath.
    """
    walls = np.asarray(walls, dtype=bool)  # [H, W]
    h, w = walls.shape
    rc = obs_to_cells(prototypes, h, w).reshape(-1, 2)  # [N, 2]
    if rc.shape[0] != rows * cols:
        raise ValueError(f"{rc.shape[0]} prototypes for a {rows}x{cols} map")
    fig, ax, cax = _grid_figure(h, w, title, dpi, colorbar=neuron_values is not None)
    ax.set_facecolor("#f4f4f4")
    _draw_walls(ax, walls, colour="#9a9a9a")
    if path is not None and len(path):
        p = np.asarray(path, dtype=np.float64).reshape(-1, 2)  # [L, 2]
        ax.plot(p[:, 1], p[:, 0], color=PATH_COLOUR, lw=1.2, alpha=0.5, zorder=3)
    xy = rc[:, ::-1]  # [N, 2] (x = col, y = row)
    segs = topology_segments(xy, rows, cols)  # [L, 2, 2]
    ax.add_collection(LineCollection(segs, colors="#303030", linewidths=0.9, zorder=4))
    if neuron_values is not None:
        nv = np.asarray(_numpy(neuron_values), dtype=np.float64).reshape(-1)  # [N]
        sc = ax.scatter(xy[:, 0], xy[:, 1], c=nv, cmap=VALUE_CMAP, s=22, edgecolors="black", linewidths=0.5, zorder=5)
        cb = fig.colorbar(sc, cax=cax)
        cb.set_label("neuron value v")
        cb.ax.tick_params(labelsize=7)
    else:
        ax.scatter(xy[:, 0], xy[:, 1], c="#1f77b4", s=22, edgecolors="black", linewidths=0.5, zorder=5)
    _draw_path(ax, None, start, goal)
    _grid_axes(ax, h, w)
    if title:
        fig.suptitle(title, fontsize=9)
    return fig


def gridworld_neurons_image(
    walls: np.ndarray,
    prototypes: np.ndarray,
    rows: int,
    cols: int,
    neuron_values: np.ndarray | None = None,
    path: np.ndarray | None = None,
    start: tuple[int, int] | None = None,
    goal: tuple[int, int] | None = None,
    title: str | None = None,
    dpi: int = DPI,
) -> np.ndarray:
    """``gridworld_neurons_figure`` rendered: [H, W, 3] uint8."""
    fig = gridworld_neurons_figure(walls, prototypes, rows, cols, neuron_values, path, start, goal, title, dpi)
    return figure_to_array(fig)


def gridworld_path_frames(
    walls: np.ndarray, values: np.ndarray, path: np.ndarray, cell_px: int = 12
) -> list[np.ndarray]:
    """Animation frames [H', W', 3] uint8 of an agent walking ``path`` [L, 2] (row, col) over the value heatmap.

    A cheap numpy raster (one ``cell_px`` square per cell), one frame per position.
    """
    walls = np.asarray(walls, dtype=bool)  # [H, W]
    vals = np.array(_numpy(values), dtype=np.float64)  # [H, W]
    finite = vals[~walls & np.isfinite(vals)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    norm = (vals - lo) / max(hi - lo, 1e-9)  # [H, W]
    rgb = (colormaps[VALUE_CMAP](np.nan_to_num(norm))[..., :3] * 255).astype(np.uint8)  # [H, W, 3]
    rgb[walls] = (32, 32, 32)
    base = np.repeat(np.repeat(rgb, cell_px, axis=0), cell_px, axis=1)  # [H*px, W*px, 3]
    cells = np.rint(np.asarray(path, dtype=np.float64).reshape(-1, 2)).astype(int)  # [L, 2]
    frames = []
    trail = base.copy()
    m = max(1, cell_px // 4)
    for r, c in cells:
        y0, x0 = r * cell_px, c * cell_px
        trail[y0 + m : y0 + cell_px - m, x0 + m : x0 + cell_px - m] = (255, 150, 140)
        f = trail.copy()
        f[y0 + 1 : y0 + cell_px - 1, x0 + 1 : x0 + cell_px - 1] = (255, 59, 48)
        frames.append(f)
    return frames


# -- Khepera -----------------------------------------------------------------------------------------------


def _draw_arena(ax: Any, arena: Any) -> None:
    """Desk outline, boxes and circles of a ``somtd.envs.khepera.Arena``.

    Duck-typed: ``size``, ``boxes`` with ``corners()``, ``circles`` with ``center`` and ``radius``.
    """
    w, h = arena.size
    ax.add_patch(Rectangle((0, 0), w, h, fill=True, fc="#fbf7ee", ec="#303030", lw=2.0, zorder=0))
    polys = [Polygon(np.asarray(b.corners()), closed=True) for b in getattr(arena, "boxes", ())]
    polys += [CirclePatch(tuple(c.center), c.radius) for c in getattr(arena, "circles", ())]
    if polys:
        ax.add_collection(PatchCollection(polys, facecolor="#a0785a", edgecolor="#5a3e2b", lw=0.8, zorder=1))
    region = getattr(arena, "start_region", None)
    if region is not None:
        (cx, cy), (rw, rh) = region
        ax.add_patch(Rectangle((cx - rw / 2, cy - rh / 2), rw, rh, fill=False, ec="#7aa0c8", ls=":", lw=0.8))
    ax.set_xlim(-0.02 * w, 1.02 * w)
    ax.set_ylim(-0.02 * h, 1.02 * h)
    ax.set_aspect("equal")
    ax.tick_params(labelsize=7)


def khepera_trajectory_figure(
    arena: Any,
    poses: np.ndarray,
    collisions: np.ndarray | None = None,
    body_radius: float = _BODY_RADIUS,
    title: str | None = None,
    dpi: int = DPI,
) -> Figure:
    """Top-down view of one episode: the path, the robot at start and end, and collisions.

    ``poses`` [T, 3] (x, y, heading; metres, radians, the arena's local frame) are drawn as a path, the robot
    at start (hollow) and end (filled, with a heading tick), and the steps in ``collisions`` [T] bool are
    marked with red crosses.
    """
    p = np.asarray(_numpy(poses), dtype=np.float64).reshape(-1, 3)  # [T, 3]
    w, h = arena.size
    fig = new_figure(5.0, 5.0 * h / w + 0.5, dpi=dpi)
    ax = fig.add_axes((0.08, 0.08, 0.9, 0.8 if title else 0.88))
    _draw_arena(ax, arena)
    ax.plot(p[:, 0], p[:, 1], color="#1f77b4", lw=1.2, zorder=3)
    for pose, filled in ((p[0], False), (p[-1], True)):
        ax.add_patch(
            CirclePatch((pose[0], pose[1]), body_radius, fill=filled, fc="#1f77b4", ec="#0b3d66", alpha=0.8, zorder=4)
        )
        ax.plot(
            [pose[0], pose[0] + body_radius * math.cos(pose[2])],
            [pose[1], pose[1] + body_radius * math.sin(pose[2])],
            color="white" if filled else "#0b3d66",
            lw=1.5,
            zorder=5,
        )
    n_col = 0
    if collisions is not None:
        c = np.asarray(_numpy(collisions), dtype=bool).reshape(-1)  # [T]
        c = c[: len(p)]
        n_col = int(c.sum())
        if n_col:
            ax.plot(p[: len(c)][c, 0], p[: len(c)][c, 1], "x", color="#d62728", ms=6, mew=1.5, zorder=6)
    ax.set_title(f"{title + ': ' if title else ''}{len(p) - 1} steps, {n_col} collisions", fontsize=9)
    return fig


def khepera_trajectory_image(
    arena: Any,
    poses: np.ndarray,
    collisions: np.ndarray | None = None,
    body_radius: float = _BODY_RADIUS,
    title: str | None = None,
    dpi: int = DPI,
) -> np.ndarray:
    """``khepera_trajectory_figure`` rendered: [H, W, 3] uint8."""
    return figure_to_array(khepera_trajectory_figure(arena, poses, collisions, body_radius, title, dpi))


def _sensor_layout() -> tuple[np.ndarray, np.ndarray, float]:
    """Sensor positions [8, 2] (forward, left; metres), directions [8] (radians) and body radius, from the env."""
    pos = np.asarray(robot.SENSOR_POSITIONS_WEBOTS, dtype=np.float64)  # [8, 2]
    ang = np.radians(np.asarray(robot.SENSOR_DIRECTIONS_DEG, dtype=np.float64))  # [8]
    return pos, ang, _BODY_RADIUS


def robot_glyph_polygons(
    activations: np.ndarray,
    centres: np.ndarray,
    radius: float,
    wedge_length: float,
    wedge_half_angle: float = math.radians(12.0),
    sensor_positions: np.ndarray | None = None,
    sensor_angles: np.ndarray | None = None,
) -> np.ndarray:
    """Sensor wedges [N, S, 3, 2] (triangles) for N robots at ``centres`` [N, 2] facing up (+y).

    Wedge s starts at the sensor's position on the body and points along its direction, with length
    ``wedge_length * activation`` (``activations`` [N, S] in [0, 1]).
    """
    if sensor_positions is None or sensor_angles is None:
        sensor_positions, sensor_angles, body = _sensor_layout()
    else:
        body = float(np.abs(sensor_positions).max())
    act = np.clip(np.asarray(activations, dtype=np.float64), 0.0, 1.0)  # [N, S]
    # body frame (x forward, y left) -> picture (x right, y up) with forward = up: (fx, ly) -> (-ly, fx)
    origin = np.stack((-sensor_positions[:, 1], sensor_positions[:, 0]), axis=-1) * (radius / body)  # [S, 2]
    base = sensor_angles + math.pi / 2  # [S] picture angle of each sensor direction
    length = wedge_length * act  # [N, S]
    tris = np.zeros((*act.shape, 3, 2))  # [N, S, 3, 2]
    tris[..., 0, :] = origin
    for j, da in enumerate((-wedge_half_angle, wedge_half_angle)):
        d = np.stack((np.cos(base + da), np.sin(base + da)), axis=-1)  # [S, 2]
        tris[..., j + 1, :] = origin + length[..., None] * d  # [N, S, 2]
    return tris + np.asarray(centres, dtype=np.float64)[:, None, None, :]  # [N, S, 3, 2]


def khepera_prototypes_figure(
    prototypes: np.ndarray,
    neuron_values: np.ndarray,
    rows: int,
    cols: int,
    title: str | None = None,
    dpi: int = DPI,
    cell_inches: float | None = None,
) -> Figure:
    """The paper's figure 5: each neuron of the rows x cols map drawn as a Khepera seen from above, facing up.

    Neuron n is at row n // cols, column n % cols, row 0 on top. The 8 sensor activations of its prototype
    ``prototypes`` [N, 8] (readings / 1023, in [0, 1]) are wedges at the sensor positions and angles (long =
    obstacle close); the body is coloured by the neuron's learned value ``neuron_values`` [N].
    """
    w = np.asarray(_numpy(prototypes), dtype=np.float64).reshape(rows * cols, -1)  # [N, 8]
    v = np.asarray(_numpy(neuron_values), dtype=np.float64).reshape(-1)  # [N]
    if v.shape[0] != rows * cols:
        raise ValueError(f"{v.shape[0]} values for a {rows}x{cols} map")
    n = rows * cols
    idx = np.arange(n)
    centres = np.stack((idx % cols, -(idx // cols)), axis=-1).astype(np.float64)  # [N, 2]
    radius, wedge = 0.17, 0.33  # body radius and full wedge length, in map-cell units
    if cell_inches is None:  # at least 0.3 in (24 px at 80 dpi) per neuron, so a 30x30 map stays readable
        cell_inches = min(0.5, max(0.3, 6.0 / max(rows, cols)))
    width = cols * cell_inches + 1.5  # inches: the map, then the colourbar with its ticks and label
    fig = new_figure(width, rows * cell_inches + (0.5 if title else 0.2), dpi=dpi)
    ax = fig.add_axes((0.02, 0.02, 1 - 1.4 / width - 0.02, 0.92 if title else 0.96))
    lo, hi = float(v.min()), float(v.max())
    norm = Normalize(vmin=lo, vmax=hi if hi > lo else lo + 1e-6)
    bodies = PatchCollection(
        [CirclePatch(tuple(c), radius) for c in centres],
        cmap=VALUE_CMAP,
        norm=norm,
        edgecolor="black",
        linewidths=0.0 if n > 400 else 0.3,
        zorder=2,
    )
    bodies.set_array(v)
    ax.add_collection(bodies)
    # each sensor: a faint full-range wedge (where it looks) and a red one as long as its reading
    # (big maps: no faint wedges and no anti-aliasing, which keeps the PNG small)
    big = n > 400
    if not big:
        full = robot_glyph_polygons(np.ones_like(w), centres, radius, wedge_length=wedge)  # [N, S, 3, 2]
        ax.add_collection(PolyCollection(full.reshape(-1, 3, 2), facecolors="#e6e6e6", edgecolors="none", zorder=1))
    tris = robot_glyph_polygons(w, centres, radius, wedge_length=wedge)  # [N, S, 3, 2]
    ax.add_collection(
        PolyCollection(tris.reshape(-1, 3, 2), facecolors="#d62728", edgecolors="none", antialiased=not big, zorder=3)
    )
    # a heading tick so forward is readable even when every reading is 0
    ax.add_collection(
        LineCollection(np.stack((centres, centres + [0, radius]), axis=1), colors="white", linewidths=0.6, zorder=4)
    )
    ax.set_xlim(-0.6, cols - 0.4)
    ax.set_ylim(-(rows - 1) - 0.6, 0.6)
    ax.set_aspect("equal")
    ax.axis("off")
    cax = fig.add_axes((1 - 1.2 / width, 0.15, 0.2 / width, 0.7))
    cb = fig.colorbar(bodies, cax=cax)
    cb.set_label("neuron value v", fontsize=10)
    cb.ax.tick_params(labelsize=9)
    if title:
        fig.suptitle(title, fontsize=11)
    return fig


def khepera_prototypes_image(
    prototypes: np.ndarray,
    neuron_values: np.ndarray,
    rows: int,
    cols: int,
    title: str | None = None,
    dpi: int = DPI,
    cell_inches: float | None = None,
) -> np.ndarray:
    """``khepera_prototypes_figure`` rendered: [H, W, 3] uint8."""
    return figure_to_array(khepera_prototypes_figure(prototypes, neuron_values, rows, cols, title, dpi, cell_inches))


# -- convenience: straight from a population's env and value function --------------------------------------


def cell_values(env: Any, value: Any) -> np.ndarray:
    """Learned V of every gridworld cell for every agent, [A, H, W] float (NaN on walls).

    ``env`` is a ``somtd.envs.gridworld.GridWorld``; ``value`` anything with
    ``value(obs [A, M, D]) -> [A, M]``.
    """
    import torch

    cells = torch.arange(env.num_states, device=env.device)  # [S]
    obs = env.cell_obs(cells).unsqueeze(0).expand(env.num_agents, -1, -1).contiguous()  # [A, S, D]
    with torch.no_grad():
        v = value.value(obs).detach().cpu().numpy().astype(np.float64)  # [A, S]
    v = v.reshape(env.num_agents, env.height, env.width)  # [A, H, W]
    v[:, np.asarray(env.grid_map.walls)] = np.nan
    return v


def gridworld_images(
    env: Any, value: Any, agent: int = 0, path_obs: Any = None, title: str | None = None
) -> dict[str, np.ndarray]:
    """TensorBoard-ready pictures of agent ``agent``: ``{"value": heatmap + path, "neurons": map in grid space}``.

    ``neurons`` is only there for a SOM value map, i.e. when ``value`` has prototypes ``w``.

    ``path_obs`` is the greedy path as observations [L, 2] (``train.greedy_rollout(pop)["path"][agent]``).
    """
    gm = env.grid_map
    walls = np.asarray(gm.walls)  # [H, W]
    path = obs_to_cells(path_obs, gm.height, gm.width) if path_obs is not None else None  # [L, 2]
    out = {"value": gridworld_value_image(walls, cell_values(env, value)[agent], path, gm.start, gm.goal, title)}
    if hasattr(value, "w") and value.w.shape[-1] == 2:
        w = value.w[agent].detach().cpu().numpy()  # [N, 2]
        v = value.v[agent].detach().cpu().numpy()  # [N]
        out["neurons"] = gridworld_neurons_image(walls, w, value.rows, value.cols, v, path, gm.start, gm.goal, title)
    return out


def khepera_images(
    env: Any,
    value: Any,
    agent: int = 0,
    poses: Any = None,
    collisions: Any = None,
    title: str | None = None,
) -> dict[str, np.ndarray]:
    """TensorBoard-ready pictures of agent ``agent`` on a ``KheperaEnv``.

    ``{"prototypes": figure 5}`` (SOM value maps) and, with ``poses`` [T, 3] (and ``collisions`` [T]) of an
    episode, ``{"trajectory": ...}``.
    """
    out: dict[str, np.ndarray] = {}
    if hasattr(value, "w"):
        out["prototypes"] = khepera_prototypes_image(
            value.w[agent].detach().cpu().numpy(),
            value.v[agent].detach().cpu().numpy(),
            value.rows,
            value.cols,
            title,
        )
    if poses is not None:
        radius = env.params.body_radius
        out["trajectory"] = khepera_trajectory_image(env.arena, poses, collisions, radius, title)
    return out


__all__ = [
    "cell_values",
    "figure_to_array",
    "gridworld_images",
    "gridworld_neurons_figure",
    "gridworld_neurons_image",
    "gridworld_path_frames",
    "gridworld_value_figure",
    "gridworld_value_image",
    "khepera_images",
    "khepera_prototypes_figure",
    "khepera_prototypes_image",
    "khepera_trajectory_figure",
    "khepera_trajectory_image",
    "new_figure",
    "obs_to_cells",
    "png_bytes",
    "robot_glyph_polygons",
    "save_gif",
    "save_png",
    "topology_segments",
]
