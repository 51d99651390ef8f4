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

from somtd.viz.common import (
    DPI,
    PATH_COLOUR,
    VALUE_CMAP,
    WALL_COLOUR,
    figure_to_array,
    new_figure,
    png_bytes,
    save_gif,
    save_png,
)
from somtd.viz.grid import (
    cell_values,
    gridworld_images,
    gridworld_neurons_figure,
    gridworld_neurons_image,
    gridworld_path_frames,
    gridworld_value_figure,
    gridworld_value_image,
    obs_to_cells,
    topology_segments,
)
from somtd.viz.khepera import (
    khepera_images,
    khepera_prototypes_figure,
    khepera_prototypes_image,
    khepera_trajectory_figure,
    khepera_trajectory_image,
    robot_glyph_polygons,
)

__all__ = [
    "DPI",
    "PATH_COLOUR",
    "VALUE_CMAP",
    "WALL_COLOUR",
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
