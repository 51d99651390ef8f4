"""Khepera pictures: an episode's trajectory on the arena, and the prototypes as small robots (figure 5)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from matplotlib.collections import LineCollection, PatchCollection, PolyCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Circle as CirclePatch
from matplotlib.patches import Polygon, Rectangle

from somtd.envs.khepera import robot
from somtd.viz.common import (
    _BODY_RADIUS,
    DPI,
    VALUE_CMAP,
    _numpy,
    labelled_colorbar,
    new_figure,
    rendered,
)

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


khepera_trajectory_image = rendered(khepera_trajectory_figure)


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
    labelled_colorbar(fig, bodies, cax, "neuron value v", 9, 10, title, 11)
    return fig


khepera_prototypes_image = rendered(khepera_prototypes_figure)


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
