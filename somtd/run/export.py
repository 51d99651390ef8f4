"""``somtd-export``: one agent's SOM value map as a numpy ``.npz``, for a robot or any program without torch.

    somtd-export RUN_DIR --out policy.npz [--agent K]

The archive holds (``docs/looking.md`` shows the dozen lines of numpy that use it):

=================  ===============  ==========================================================================
key                shape / type     meaning
=================  ===============  ==========================================================================
``w``              [N, D] float32   prototypes (neuron n at map row n // cols, column n % cols)
``v``              [N] float32      output weights: the learned value of each neuron
``grid_shape``     [2] int64        (rows, cols) of the map
``readout``        str              ``winner``: V = v[nearest prototype]; ``soft``: V = sum_n g_n v_n with
                                    g = softmax(-|x - w_n|^2 / (2 tau^2))
``tau``            float32          soft readout width (input-space units; unused by ``winner``)
``gamma``          float32          discount of the look-ahead argmax_a r + gamma * V(next_a)
``model_reward``   bool             whether the look-ahead adds the predicted reward r (training did)
``obs_meaning``    str              what the D observation features are
``action_names``   [K] str          actions by index, where the env names them
``env``            str              env name and map / arena trained on
``agent``, ``seed``  int            which agent of the run, and its seed
``format``         int              archive version (``EXPORT_FORMAT``)
=================  ===============  ==========================================================================

Look-up tables are not exported (their index is the env's own discretisation). Errors: one line
``somtd-export: error: ...``, exit 2.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

import somtd
from somtd.run.agents import LoadedRun, load_population
from somtd.run.evaluate import setting
from somtd.run.rundir import lock_holder

EXPORT_FORMAT = 1


class ExportError(Exception):
    """Bad input to somtd-export: one line, exit 2."""


def policy_arrays(loaded: LoadedRun, agent: int = 0) -> dict[str, Any]:
    """The npz contents of agent ``agent`` of a loaded run."""
    pop, cfg = loaded.pop, loaded.trained_config
    value = pop.value
    if value is None or not hasattr(value, "w"):
        kind = "the random policy" if value is None else f"agent.value={cfg.agent.value}"
        raise ExportError(f"{loaded.run_dir}: only SOM value maps export, this run used {kind}")
    if not 0 <= agent < pop.num_agents:
        raise ExportError(f"--agent {agent}: the run has agents 0..{pop.num_agents - 1}")
    name = cfg.env.name
    where = f" {setting(cfg)}" if setting(cfg) else ""
    meaning = pop.env.obs_meaning or f"the {pop.env.obs_dim} observation features of {name}"
    actions = tuple(pop.env.action_names)
    return {
        "w": value.w[agent].detach().cpu().numpy().astype(np.float32),  # [N, D]
        "v": value.v[agent].detach().cpu().numpy().astype(np.float32),  # [N]
        "grid_shape": np.array([value.rows, value.cols], dtype=np.int64),
        "readout": np.array(value.readout),
        "tau": np.float32(float(value.tau[agent])),
        "gamma": np.float32(float(pop.learner.gamma[agent])),
        "model_reward": np.bool_(cfg.agent.model_reward),
        "obs_meaning": np.array(meaning),
        "action_names": np.array(list(actions), dtype=str),
        "env": np.array(f"{name}{where}"),
        "agent": np.int64(agent),
        "seed": np.int64(int(pop.seeds[agent])),
        "somtd_version": np.array(somtd.__version__),
        "format": np.int64(EXPORT_FORMAT),
    }


def export(run_dir: str | Path, out: str | Path, agent: int = 0, allow_import: bool = False) -> Path:
    """Write agent ``agent`` of ``run_dir`` to ``out`` (.npz); returns the path.

    A ``module:Class`` env needs ``allow_import``; while a run trains in ``run_dir``, ``out`` must lie outside it.
    """
    out = Path(out)
    if out.suffix != ".npz":
        raise ExportError(f"--out {out}: expected a .npz file")
    if out.is_dir():
        raise ExportError(f"--out {out}: is a directory; expected a .npz file")
    holder = lock_holder(Path(run_dir))
    if holder is not None and out.resolve().is_relative_to(Path(run_dir).resolve()):
        raise ExportError(
            f"{run_dir} is in use by a training run (pid {holder or 'unknown'}): pass --out outside the run directory"
        )
    loaded = load_population(run_dir, allow_import=allow_import)
    arrays = policy_arrays(loaded, agent)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(out, **arrays)
    return out
