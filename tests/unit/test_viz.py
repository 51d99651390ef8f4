"""somtd.viz: every picture is an HWC uint8 image of the expected size with content; geometry oracles."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch

from somtd import viz
from somtd.envs.gridworld import GridWorld, load_map


def _has_content(img: np.ndarray) -> None:
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert 100 < img.shape[0] < 1200 and 100 < img.shape[1] < 1200
    flat = img.reshape(-1, 3)
    assert len(np.unique(flat, axis=0)) > 20  # not blank, not a flat fill
    assert flat.std() > 10
    assert len(viz.png_bytes(img, max_bytes=100_000)) < 100_000


@pytest.fixture(scope="module")
def paper17() -> GridWorld:
    return GridWorld(load_map("paper17"), 1, 1, 100, torch.zeros(1, dtype=torch.int64))


def test_gridworld_value_image(paper17: GridWorld, tmp_path: Path) -> None:
    gm = paper17.grid_map
    values = -np.nan_to_num(np.array(gm.distances_to_goal(), dtype=float), nan=0.0)  # [H, W] V* as a test input
    path = np.array([[0, 0], [0, 1], [0, 2], [0, 3], [1, 3]], dtype=float)
    img = viz.gridworld_value_image(gm.walls, values, path, gm.start, gm.goal, title="V*")
    _has_content(img)
    assert abs(img.shape[1] / img.shape[0] - 1.25) < 0.3  # square grid plus colour bar
    # walls are drawn dark: the top-left corner cell (0, 4) is a wall in paper17
    assert gm.walls[0, 4]
    # the same picture without a title or path still renders; a shape mismatch is an error
    _has_content(viz.gridworld_value_image(gm.walls, values))
    with pytest.raises(ValueError):
        viz.gridworld_value_image(gm.walls, values[:-1])
    out = viz.save_png(img, tmp_path / "v.png")
    from PIL import Image

    with Image.open(out) as im:
        assert im.size == (img.shape[1], img.shape[0])


def test_cell_values_and_gridworld_images(paper17: GridWorld) -> None:
    class Linear:  # V(obs) = -(row + col), any object with value(obs [A, M, D]) -> [A, M]
        w = torch.rand(1, 12, 2)  # [A, N, D]
        v = torch.linspace(-5, 0, 12).unsqueeze(0)  # [A, N]
        rows, cols = 3, 4

        def value(self, obs: torch.Tensor) -> torch.Tensor:
            return -obs.sum(-1)

    vals = viz.cell_values(paper17, Linear())  # [A, H, W]
    assert vals.shape == (1, 17, 17)
    assert np.isnan(vals[0][paper17.grid_map.walls]).all()
    assert vals[0, 0, 0] == 0.0 and vals[0, 16, 16] == pytest.approx(-2.0)
    imgs = viz.gridworld_images(paper17, Linear(), 0, path_obs=[[0.0, 0.0], [0.0, 1 / 16]])
    assert set(imgs) == {"value", "neurons"}
    for img in imgs.values():
        _has_content(img)


def test_topology_segments_match_a_loop() -> None:
    rows, cols = 3, 4
    pts = np.random.default_rng(0).random((rows * cols, 2))
    segs = viz.topology_segments(pts, rows, cols)
    expected = []
    for r in range(rows):
        for c in range(cols):
            n = r * cols + c
            if c + 1 < cols:
                expected.append((n, n + 1))
            if r + 1 < rows:
                expected.append((n, n + cols))
    assert segs.shape == (len(expected), 2, 2) == (rows * (cols - 1) + (rows - 1) * cols, 2, 2)

    def nearest(p: np.ndarray) -> int:
        return int(np.argmin(((pts - p) ** 2).sum(1)))

    got = {tuple(sorted((nearest(s[0]), nearest(s[1])))) for s in segs}
    assert got == set(expected)


def test_gridworld_neurons_image(paper17: GridWorld) -> None:
    gm = paper17.grid_map
    rows, cols = 5, 6
    w = np.random.default_rng(1).random((rows * cols, 2))
    _has_content(viz.gridworld_neurons_image(gm.walls, w, rows, cols, np.linspace(-50, 0, 30), title="map"))
    _has_content(viz.gridworld_neurons_image(gm.walls, w, rows, cols))  # no values: no colour bar
    with pytest.raises(ValueError):
        viz.gridworld_neurons_image(gm.walls, w, 4, 4)


def test_gridworld_path_frames_and_gif(paper17: GridWorld, tmp_path: Path) -> None:
    gm = paper17.grid_map
    vals = np.zeros((17, 17))
    frames = viz.gridworld_path_frames(gm.walls, vals, [[0, 0], [1, 0], [2, 0]], cell_px=10)
    assert len(frames) == 3 and frames[0].shape == (170, 170, 3)
    assert not np.array_equal(frames[0], frames[2])
    from PIL import Image

    with Image.open(viz.save_gif(frames, tmp_path / "a.gif")) as im:
        assert im.n_frames == 3


@dataclass(frozen=True)
class _Box:
    center: tuple[float, float]
    size: tuple[float, float]

    def corners(self) -> np.ndarray:
        (cx, cy), (w, h) = self.center, self.size
        return np.array([[cx - w / 2, cy - h / 2], [cx + w / 2, cy - h / 2], [cx + w / 2, cy + h / 2],
                         [cx - w / 2, cy + h / 2]])  # fmt: skip


@dataclass(frozen=True)
class _Circle:
    center: tuple[float, float]
    radius: float


@dataclass(frozen=True)
class _Arena:  # duck-typed like somtd.envs.khepera.Arena
    size: tuple[float, float] = (1.2, 0.8)
    boxes: tuple = (_Box((0.5, 0.4), (0.1, 0.3)),)
    circles: tuple = (_Circle((0.9, 0.6), 0.04),)
    start_region: tuple | None = None


def test_khepera_trajectory_image() -> None:
    t = np.linspace(0, 2 * math.pi, 60)
    poses = np.stack((0.6 + 0.3 * np.cos(t), 0.4 + 0.2 * np.sin(t), t + math.pi / 2), axis=-1)  # [T, 3]
    hits = np.zeros(60, dtype=bool)
    hits[[10, 30]] = True
    fig = viz.khepera_trajectory_figure(_Arena(), poses, hits)
    assert "2 collisions" in fig.axes[0].get_title() and "59 steps" in fig.axes[0].get_title()
    img = viz.khepera_trajectory_image(_Arena(), torch.as_tensor(poses), hits)
    _has_content(img)
    assert img.shape[1] > img.shape[0]  # a 1.2 x 0.8 desk is wider than tall


def test_robot_glyph_geometry() -> None:
    act = np.zeros((2, 8))
    act[1, 2] = 1.0  # neuron 1: front-left sensor fully on
    tris = viz.robot_glyph_polygons(act, np.array([[0.0, 0.0], [5.0, 0.0]]), radius=0.2, wedge_length=0.5)
    assert tris.shape == (2, 8, 3, 2)
    # zero activation: degenerate wedges (all three corners at the sensor's position)
    assert np.allclose(tris[0, :, 1], tris[0, :, 0]) and np.allclose(tris[0, :, 2], tris[0, :, 0])
    # sensor 2 (front left, 0 degrees) starts left of centre at the front and points up (+y), 0.5 long
    apex = tris[1, 2, 0] - [5.0, 0.0]
    assert apex[0] < 0 and apex[1] > 0.15
    tip = (tris[1, 2, 1] + tris[1, 2, 2]) / 2 - tris[1, 2, 0]
    assert tip[0] == pytest.approx(0.0, abs=1e-9) and tip[1] == pytest.approx(0.5 * math.cos(math.radians(12)))
    # sensors 6 and 7 (back) point down
    back = (tris[:, 6:, 1] + tris[:, 6:, 2]) / 2 - tris[:, 6:, 0]
    assert (back[..., 1] <= 0).all()


@pytest.mark.parametrize("rows,cols", [(3, 4), (30, 30)])
def test_khepera_prototypes_image(rows: int, cols: int) -> None:
    rng = np.random.default_rng(2)
    w = rng.random((rows * cols, 8)) ** 3  # mostly small readings, like free space
    v = -rng.random(rows * cols)
    img = viz.khepera_prototypes_image(w, v, rows, cols, title="fig 5")
    _has_content(img)
    with pytest.raises(ValueError):
        viz.khepera_prototypes_image(w, v[:-1], rows, cols)


def test_images_go_into_tensorboard(tmp_path: Path, paper17: GridWorld) -> None:
    from torch.utils.tensorboard import SummaryWriter

    gm = paper17.grid_map
    img = viz.gridworld_value_image(gm.walls, np.zeros((17, 17)), None, gm.start, gm.goal)
    with SummaryWriter(str(tmp_path)) as w:
        w.add_image("value", img, 0, dataformats="HWC")
    assert any(p.name.startswith("events.out.tfevents") for p in tmp_path.iterdir())


def test_30x30_prototype_picture_is_readable_at_default_size():
    """Issue 12: the paper's 30x30 map got 16 px per neuron; now at least 24, with room for the colourbar label."""
    rng = np.random.default_rng(0)
    img = viz.khepera_prototypes_image(rng.random((900, 8)), -rng.random(900), 30, 30, "agent 0")
    assert img.shape[0] >= 24 * 30 and img.shape[1] >= 24 * 30 + 80
