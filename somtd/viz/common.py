"""Image plumbing shared by the pictures: figures, HWC uint8 arrays, PNG and GIF files, colours."""

from __future__ import annotations

import functools
import io
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from PIL import Image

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


def labelled_colorbar(
    fig: Figure,
    mappable: Any,
    cax: Any,
    label: str,
    tick_size: float = 7,
    label_size: float | None = None,
    title: str | None = None,
    title_size: float = 9,
) -> None:
    """A colour bar for ``mappable`` in axes ``cax`` labelled ``label``; ``title`` (if any) above the figure."""
    cb = fig.colorbar(mappable, cax=cax)
    cb.set_label(label, fontsize=label_size)
    cb.ax.tick_params(labelsize=tick_size)
    if title:
        fig.suptitle(title, fontsize=title_size)


def rendered(figure_fn: Callable[..., Figure]) -> Callable[..., np.ndarray]:
    """The image twin of a figure function: same arguments, returns the figure rendered [H, W, 3] uint8."""

    @functools.wraps(figure_fn)
    def image(*args: Any, **kwargs: Any) -> np.ndarray:
        return figure_to_array(figure_fn(*args, **kwargs))  # [H, W, 3]

    image.__name__ = figure_fn.__name__.replace("_figure", "_image")
    image.__qualname__ = image.__name__
    image.__doc__ = f"``{figure_fn.__name__}`` rendered: [H, W, 3] uint8."
    return image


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


def _numpy(x: Any) -> Any:
    """A torch tensor as numpy (detached, on the CPU); anything else as it is."""
    if hasattr(x, "detach"):
        return x.detach().cpu().numpy()
    return x


def _hex_rgb(colour: str) -> tuple[float, float, float]:
    """A matplotlib colour as an (r, g, b) tuple in [0, 1]."""
    return to_rgb(colour)
