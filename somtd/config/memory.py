"""An up-front estimate of the memory a config needs, checked before anything is built.

Rough but on the safe side: float32 tensors (agents x envs x neurons x dims, look-aheads, samples, planning
buffers, tables, consolidation solves) times a safety factor of 2 for temporaries, plus the per-agent Python
objects (configs, TensorBoard writers, episode rows) and per-env simulator state.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

from somtd.config.layout import env_kind, uses_som, uses_value
from somtd.config.schema import Config, ConfigError

DEFAULT_MEMORY_FRACTION = 0.5
"""``default_memory_limit`` is this fraction of the machine's RAM (or of the cgroup's limit, when lower)."""

_F = 4  # bytes per float32
_GIB = float(1 << 30)
_OBS_DIM = {"gridworld": 2, "khepera": 8}  # others: 64 (a guess on the safe side)
_ACTIONS = {"gridworld": 4, "khepera": 3}  # others: 16
_ENV_BYTES = {"gridworld": 256, "khepera": 48 << 10}  # per env copy: state (Khepera: a pymunk space)


def _gridworld_cells(name: str) -> int:
    """An upper bound of a gridworld map's cells: its file's size in bytes (4096 when it cannot be found)."""
    p = Path(name)
    if not p.is_file():
        p = Path(__file__).resolve().parents[1] / "envs" / "maps" / f"{name}.txt"
    try:
        return max(p.stat().st_size, 4)
    except OSError:
        return 4096


def _episode_bound(cfg: Config) -> int:
    """Episodes an agent may finish: ``episodes`` or ``steps`` / 8, whichever is smaller.

    A step budget allows at most ``steps`` / 8 episodes if episodes take 8 or more steps (CartPole's shortest).
    """
    bounds = [b for b in (cfg.episodes, -(-cfg.steps // 8) if cfg.steps else 0) if b > 0]
    return min(bounds)


def _neurons(cfg: Config, samples: int) -> int:
    """Neurons of the map: rows x cols, or for an ``auto`` size the largest ``auto_map_size`` can choose."""
    s = cfg.agent.som
    if s.rows and s.cols:
        return s.rows * s.cols
    return max(100, samples, 2 * s.rows * s.cols)


def memory_terms(cfg: Config) -> dict[str, int]:
    """The estimate's parts in bytes, by what needs them (``estimate_memory_bytes`` is their sum)."""
    a, e = cfg.agents, cfg.env.num_envs
    kind = env_kind(cfg.env.name)
    d, k = _OBS_DIM.get(kind, 64), _ACTIONS.get(kind, 16)
    ae = a * e
    terms = {
        "per-agent objects (agents)": a * ((2 << 20) if cfg.logging.tensorboard else (64 << 10)),
        "episode rows (agents x episodes)": a * _episode_bound(cfg) * 256,
        "env copies (agents x env.num_envs)": ae * (_ENV_BYTES.get(kind, 4 << 10) + 2 * (d + k + 8) * _F),
    }
    if not uses_value(cfg):
        return terms
    v = cfg.agent.value
    if v == "som":
        m = _gridworld_cells(cfg.env.gridworld.map) if kind == "gridworld" else cfg.pretrain.sample
        n = _neurons(cfg, m)
        terms["SOM (agents x neurons x dims)"] = 2 * _F * (a * n * (d + k + 2) + n * n)
        terms["look-ahead distances (agents x env.num_envs x actions x neurons)"] = 2 * _F * ae * k * (n + d)
        if uses_som(cfg):
            terms["pre-classification (agents x pretrain.sample x neurons)"] = 2 * _F * a * m * (n + d)
    elif v == "table":
        states = (
            _gridworld_cells(cfg.env.gridworld.map) if kind == "gridworld" else 256 if kind == "khepera" else 1 << 16
        )
        terms["table (agents x states)"] = 2 * _F * a * states * k
    elif v == "tiles":
        t = cfg.agent.tiles
        terms["tiles (agents x tilings x size)"] = 2 * _F * a * t.tilings * t.size * k
    p = cfg.agent.planning
    if p.steps > 0:
        n = _neurons(cfg, cfg.pretrain.sample) if v == "som" else 1
        terms["planning buffer (agents x agent.planning.buffer)"] = 2 * _F * a * p.buffer * (k * (d + 2) + d + 2)
        terms["planning backups (agents x agent.planning.batch x neurons)"] = 2 * _F * a * p.batch * k * (n + d)
    if p.sweeps > 0 and v == "som":  # the successors' soft features, kept over the sweeps (learners.sweeps)
        n = _neurons(cfg, cfg.pretrain.sample)
        terms["value sweeps (agents x neurons x actions x neurons)"] = 2 * _F * a * n * k * (n + d)
    c = cfg.consolidation
    if c.enabled:
        nb = _neurons(cfg, cfg.pretrain.sample) + c.buffer
        terms["consolidation (agents x (neurons + buffer)^2)"] = 2 * _F * a * nb * (nb + d + 2)
    return terms


def estimate_memory_bytes(cfg: Config) -> int:
    """Bytes the run of ``cfg`` needs, roughly and on the safe side (see the module docstring)."""
    return int(sum(memory_terms(cfg).values()))


def _read_int(path: str) -> int | None:
    try:
        text = Path(path).read_text().split()[0]
    except (OSError, IndexError):
        return None
    return int(text) if text.isdigit() else None


def machine_memory_bytes() -> int:
    """RAM of this machine (``/proc/meminfo`` or ``os.sysconf``), capped by a cgroup limit; 0 if unknown."""
    total = 0
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                total = int(line.split()[1]) * 1024
                break
    except (OSError, ValueError, IndexError):
        total = 0
    if total <= 0:
        try:
            total = int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
        except (ValueError, OSError, AttributeError):
            total = 0
    for cg in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        lim = _read_int(cg)
        if lim is not None and 0 < lim < (total or lim + 1):
            total = lim
    return max(total, 0)


def default_memory_limit() -> int:
    """The default ``--max-memory`` in bytes: ``DEFAULT_MEMORY_FRACTION`` of the RAM; 0 (no check) if unknown."""
    return int(DEFAULT_MEMORY_FRACTION * machine_memory_bytes())


def parse_memory_limit(text: str) -> int:
    """A ``--max-memory`` value in bytes: ``8G``/``8GiB``, ``512M``, ``1e9`` (bytes), ``50%`` of RAM, 0 = off.

    Raises:
        ConfigError: ``--max-memory: ...`` for anything else.
    """
    s = text.strip()
    m = re.fullmatch(r"([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*(%|[kKmMgGtT](?:i?[bB])?|[bB])?", s)
    if not m:
        raise ConfigError(f"--max-memory: expected a size such as 8G, 512M or 50%, got {text!r}")
    value, unit = float(m.group(1)), (m.group(2) or "").upper()
    if unit == "%":
        return int(value / 100 * machine_memory_bytes())
    scale = {"": 1, "B": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}[unit[:1] if unit else ""]
    out = value * scale
    if not math.isfinite(out):
        raise ConfigError(f"--max-memory: too large, got {text!r}")
    return int(out)


def check_memory(cfg: Config, limit_bytes: int) -> None:
    """Raise ``ConfigError`` (one line) when ``cfg`` needs more than ``limit_bytes``; ``limit_bytes <= 0`` skips."""
    if limit_bytes <= 0:
        return
    terms = memory_terms(cfg)
    need = sum(terms.values())
    if need > limit_bytes:
        largest = max(terms, key=lambda t: terms[t])
        raise ConfigError(
            f"config needs about {need / _GIB:.1f} GiB (mostly {largest}), above the limit of "
            f"{limit_bytes / _GIB:.1f} GiB (--max-memory)"
        )
