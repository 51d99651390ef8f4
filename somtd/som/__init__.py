"""Pure-torch self-organising map maths, batched over A independent maps (no RL knowledge here).

- ``grid``: neuron coordinates, squared grid distances, adjacency.
- ``distance``: squared distances (eq. 1) and best-matching units.
- ``neighbourhood``: h(d2; sigma) functions (eq. 2) and the ``NEIGHBOURHOODS`` registry.
- ``schedules``: sigma / eta decay and the ``SCHEDULES`` registry.
- ``init``: codebook initialisation from per-agent seeds.
- ``update``: the online rule (eq. 3), the batch map, offline training.
- ``kernels``: the fused numba CPU kernels behind the online rule and small-D winner search.
- ``quality``: quantization / topographic error, U-matrix, neighbour spacing.
"""

from somtd.som.distance import row_argmin, sq_distances, sq_norms, two_winners, winners
from somtd.som.grid import grid_adjacent, grid_adjacent4, grid_coords, grid_sq_dists
from somtd.som.init import sample_indices, sample_init, uniform_init
from somtd.som.neighbourhood import (
    NEIGHBOURHOODS,
    bubble,
    gaussian,
    get_neighbourhood,
    mexican_hat,
    neighbourhood,
)
from somtd.som.quality import (
    mean_neighbour_spacing,
    neighbour_pairs,
    quantization_error,
    topographic_error,
    u_matrix,
)
from somtd.som.schedules import SCHEDULES, decay, exponential, get_schedule, inverse, linear, progress
from somtd.som.update import (
    batch_map_epoch,
    epoch_order,
    online_epoch,
    online_step,
    train_offline,
)

__all__ = [
    "NEIGHBOURHOODS",
    "SCHEDULES",
    "batch_map_epoch",
    "bubble",
    "decay",
    "epoch_order",
    "exponential",
    "gaussian",
    "get_neighbourhood",
    "get_schedule",
    "grid_adjacent",
    "grid_adjacent4",
    "grid_coords",
    "grid_sq_dists",
    "inverse",
    "linear",
    "mean_neighbour_spacing",
    "mexican_hat",
    "neighbour_pairs",
    "neighbourhood",
    "online_epoch",
    "online_step",
    "progress",
    "quantization_error",
    "row_argmin",
    "sample_indices",
    "sample_init",
    "sq_distances",
    "sq_norms",
    "topographic_error",
    "train_offline",
    "two_winners",
    "u_matrix",
    "uniform_init",
    "winners",
]
