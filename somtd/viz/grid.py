"""Gridworld pictures: the learned value of every cell with the greedy path, the map's neurons in grid space."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from somtd.viz.common import (
    DPI,
    PATH_COLOUR,
    VALUE_CMAP,
    WALL_COLOUR,
    _hex_rgb,
    _numpy,
    labelled_colorbar,
    new_figure,
    rendered,
)

# -- gridworld ---------------------------------------------------------------------------------------------


def obs_to_cells(obs: Any, height: int, width: int) -> np.ndarray:
    """Gridworld observations [..., 2] (``row / (H - 1), col / (W - 1)``) to float (row, col) [..., 2]."""
    o = np.asarray(_numpy(obs), dtype=np.float64)  # [..., 2]
    return o * np.array([max(height - 1, 1), max(width - 1, 1)], dtype=np.float64)  # [..., 2]


def _draw_walls(ax: Any, walls: np.ndarray, colour: str = WALL_COLOUR) -> None:
    h, w = walls.shape
    rgba = np.zeros((h, w, 4))  # [H, W, 4]
    rgba[walls] = (*_hex_rgb(colour), 1.0)
    ax.imshow(rgba, origin="upper", extent=(-0.5, w - 0.5, h - 0.5, -0.5), interpolation="nearest", zorder=2)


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
    labelled_colorbar(fig, im, cax, "V(s)", title=title)
    return fig


gridworld_value_image = rendered(gridworld_value_figure)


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
        labelled_colorbar(fig, sc, cax, "neuron value v")
    else:
        ax.scatter(xy[:, 0], xy[:, 1], c="#1f77b4", s=22, edgecolors="black", linewidths=0.5, zorder=5)
    _draw_path(ax, None, start, goal)
    _grid_axes(ax, h, w)
    if title:
        fig.suptitle(title, fontsize=9)
    return fig


gridworld_neurons_image = rendered(gridworld_neurons_figure)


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
