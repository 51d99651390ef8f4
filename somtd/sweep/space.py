"""The sweep's space: ``--grid`` and ``--search`` parsing on the config's key walker, and the config of a point.

``key_type`` is the one place in ``somtd.sweep`` that walks the config dataclasses (``typing.get_type_hints``
from ``somtd.config.Config``); every swept key is checked through it. A point of the space (``params``, key ->
value) becomes a member's config through ``member_config``: the base raw dict (0.1 keys renamed) with the keys
set, validated by ``somtd.config.config_from_dict``.

Swept keys may be given in the 0.1 layout (``agent.readout``, ``env.map``, ``agent.planning_steps``, ...):
``canonical_key`` maps them through ``somtd.config.ALIASES`` to their 0.2 key, with the deprecation warning
``--set`` prints, so ``sweep.csv``, the Optuna parameters and ``best.yaml`` hold only 0.2 keys.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import logging
import math
import typing
from dataclasses import dataclass
from typing import Any

import yaml

from somtd.config import ALIASES, Config, ConfigError, config_from_dict, rename_aliases

log = logging.getLogger("somtd.config")

FORBIDDEN_KEYS = {"seed": "use --seeds K (seed_j = seed + j)", "agents": "use --seeds K"}
"""Keys a sweep may not vary, and what to use instead."""


class SweepError(Exception):
    """Bad sweep input: reported as one ``somtd-sweep: error: ...`` line, exit 2."""


_WARNED: set[str] = set()


def canonical_key(key: str, flag: str = "sweep") -> str:
    """The 0.2 key of a swept key: each 0.1 key (``ALIASES``) of ``key`` or of linked ``a+b`` renamed.

    ``agent.readout`` -> ``agent.som.readout``, ``agent.som.rows+agent.som.cols`` unchanged. An old key
    logs the one-line deprecation warning (once per key and process), naming ``flag``.
    """
    parts = []
    for part in key.split("+"):
        one = part.strip()
        new = ALIASES.get(one)
        if new is not None:
            if one not in _WARNED:
                _WARNED.add(one)
                log.warning("somtd: config key %s is deprecated, use %s (%s)", one, new, flag)
            one = new
        parts.append(one)
    return "+".join(parts)


def key_type(key: str) -> Any:
    """The Python type of a config key path (``agent.som.rows`` -> int).

    Args:
        key: a dotted key of ``Config``, e.g. ``online.sigma``.

    Returns:
        The dataclass field type of the key.

    Raises:
        ConfigError: naming a bad or unknown key, a section given as a key, or a key used as a section.
    """
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise ConfigError(f"{key!r}: bad key")
    cls: Any = Config
    for i, part in enumerate(parts):
        names = {f.name for f in dataclasses.fields(cls)}
        sub = ".".join(parts[: i + 1])
        if part not in names:
            raise ConfigError(f"{sub}: unknown key (expected one of {', '.join(sorted(names))})")
        tp = typing.get_type_hints(cls)[part]
        if i == len(parts) - 1:
            if dataclasses.is_dataclass(tp):
                raise ConfigError(f"{sub}: is a section, not a key")
            return tp
        if not dataclasses.is_dataclass(tp):
            raise ConfigError(f"{sub}: is not a section")
        cls = tp
    raise AssertionError  # pragma: no cover


def check_key(flag: str, spec: str, key: str) -> Any:
    """Check a swept key and return its type; ``a+b`` links keys of one type that take the same value.

    Args:
        flag: where the key came from, for the message (``--grid``, ``sweep.search``, ...).
        spec: the whole specification, for the message.
        key: the key, or linked keys ``a+b`` (square maps: ``agent.som.rows+agent.som.cols``).

    Returns:
        The type of the key (of every linked key).

    Raises:
        SweepError: an unknown or forbidden key, or linked keys of different types.
    """
    types = []
    for part in key.split("+"):
        try:
            types.append(key_type(part.strip()))
        except ConfigError as exc:
            raise SweepError(f"{flag} {spec}: {exc}") from None
        if part.strip() in FORBIDDEN_KEYS:
            raise SweepError(f"{flag} {spec}: {part} cannot be swept; {FORBIDDEN_KEYS[part.strip()]}")
    if len(set(types)) != 1:
        raise SweepError(f"{flag} {spec}: linked keys {key} have different types")
    return types[0]


def _yaml_value(flag: str, spec: str, key: str, raw: str) -> Any:
    try:
        return yaml.safe_load(raw)
    except yaml.YAMLError:
        raise SweepError(f"{flag} {spec}: {key}: cannot parse value {raw!r}") from None


def parse_grid(spec: str) -> tuple[str, list[Any]]:
    """Parse ``KEY=V1,V2,...`` into (key, values); values are YAML scalars, as with ``--set``.

    Raises:
        SweepError: a bad key, an empty or repeated value, or a value YAML cannot parse.
    """
    if "=" not in spec:
        raise SweepError(f"--grid {spec}: expected KEY=V1,V2,..., e.g. online.sigma=0.25,0.5")
    key, raw = (s.strip() for s in spec.split("=", 1))
    key = canonical_key(key, "--grid")
    check_key("--grid", spec, key)
    parts = [p.strip() for p in raw.split(",")]
    if not raw or any(p == "" for p in parts):
        raise SweepError(f"--grid {spec}: {key}: expected comma-separated values, e.g. {key}=1,2")
    values = [_yaml_value("--grid", spec, key, p) for p in parts]
    if len(set(map(repr, values))) != len(values):
        raise SweepError(f"--grid {spec}: {key}: repeated value")
    return key, values


@dataclass(frozen=True)
class SearchDim:
    """One ``--search`` dimension: a float or int range (optionally log-uniform) or a categorical choice."""

    key: str
    """The swept key (or linked keys ``a+b``)."""
    kind: str  # "float" | "int" | "categorical"
    """``float``, ``int`` or ``categorical``."""
    low: float | int | None = None
    """Lower bound of a range."""
    high: float | int | None = None
    """Upper bound of a range."""
    log: bool = False
    """Log-uniform range."""
    choices: tuple[Any, ...] = ()
    """The choices of a categorical dimension."""

    def corners(self) -> list[Any]:
        """The values that bound the dimension (both range ends, or every choice), checked up front."""
        return [self.low, self.high] if self.kind != "categorical" else list(self.choices)


def parse_search(spec: str) -> SearchDim:
    """Parse ``KEY=LOW:HIGH[:log]`` (int keys suggest ints) or ``KEY=A,B,C`` (categorical).

    Raises:
        SweepError: a bad key, malformed or non-numeric bounds, LOW >= HIGH, or a log range from LOW <= 0.
    """
    if "=" not in spec:
        raise SweepError(f"--search {spec}: expected KEY=LOW:HIGH[:log], e.g. online.eta2=0.05:1:log")
    key, raw = (s.strip() for s in spec.split("=", 1))
    key = canonical_key(key, "--search")
    tp = check_key("--search", spec, key)
    if ":" not in raw:
        parts = [p.strip() for p in raw.split(",")]
        if len(parts) < 2 or any(p == "" for p in parts):
            raise SweepError(f"--search {spec}: {key}: expected LOW:HIGH[:log] or a list of choices A,B")
        return SearchDim(key, "categorical", choices=tuple(_yaml_value("--search", spec, key, p) for p in parts))
    parts = [p.strip() for p in raw.split(":")]
    log = False
    if len(parts) == 3 and parts[2] == "log":
        log = True
        parts = parts[:2]
    if len(parts) != 2 or not all(parts):
        raise SweepError(f"--search {spec}: {key}: expected LOW:HIGH or LOW:HIGH:log")
    if tp not in (int, float):
        raise SweepError(f"--search {spec}: {key} is not numeric; give choices instead, e.g. {key}=A,B")
    bounds = [_yaml_value("--search", spec, key, p) for p in parts]
    for b in bounds:
        if isinstance(b, bool) or not isinstance(b, int | float) or not math.isfinite(b):
            raise SweepError(f"--search {spec}: {key}: bound {b!r} is not a finite number")
        if tp is int and not float(b).is_integer():
            raise SweepError(f"--search {spec}: {key} is an integer key; bound {b!r} is not an integer")
    low, high = bounds
    if not low < high:
        raise SweepError(f"--search {spec}: {key}: need LOW < HIGH, got {low}:{high}")
    if log and low <= 0:
        raise SweepError(f"--search {spec}: {key}: a log range needs LOW > 0, got {low}")
    if tp is int:
        return SearchDim(key, "int", int(low), int(high), log)
    return SearchDim(key, "float", float(low), float(high), log)


def section_space(sec: dict[str, Any]) -> tuple[list[tuple[str, list[Any]]], list[SearchDim]]:
    """The space of a base YAML's ``sweep:`` section.

    Its ``grid:`` maps key -> list of values, its ``search:`` key -> ``"LOW:HIGH[:log]"`` or a list of choices.

    Returns:
        (grid, search dims), each empty where the section has none.

    Raises:
        SweepError: a bad key, or a grid entry that is not a non-empty list.
    """
    grid, dims = [], []
    for key, values in (sec.get("grid") or {}).items():
        new = canonical_key(str(key), "sweep.grid")
        check_key("sweep.grid", str(key), new)
        if not isinstance(values, list) or not values:
            raise SweepError(f"sweep.grid.{key}: expected a list of values, e.g. [0.25, 0.5]")
        grid.append((new, values))
    for key, spec in (sec.get("search") or {}).items():
        if isinstance(spec, list):  # categorical: a list of choices
            new = canonical_key(str(key), "sweep.search")
            check_key("sweep.search", str(key), new)
            dims.append(SearchDim(new, "categorical", choices=tuple(spec)))
        else:  # "LOW:HIGH[:log]"
            dims.append(parse_search(f"{key}={spec}"))
    return grid, dims


def set_key(data: dict[str, Any], key: str, value: Any) -> None:
    """Set ``a.b.c`` (or each of linked ``a.b+a.c``) in a raw config dict in place (keys checked before)."""
    for one in key.split("+"):
        *parents, last = one.strip().split(".")
        node = data
        for p in parents:
            nxt = node.get(p)
            if not isinstance(nxt, dict):
                nxt = node[p] = {}
            node = nxt
        node[last] = value


def member_config(base: dict[str, Any], params: dict[str, Any], seed_index: int = 0, *, warn: bool = False) -> Config:
    """The base raw config with ``params`` set, validated, as a one-agent config with seed + seed_index.

    The base's 0.1 keys are renamed first (``rename_aliases``; ``warn`` prints their deprecation warnings), so
    a base in the old layout and a swept 0.2 key do not conflict; ``params`` keys may be 0.1 keys too.

    Raises:
        ConfigError: a value the config does not accept.
    """
    data = rename_aliases(copy.deepcopy(base), "base config", warn=warn)
    for k, v in params.items():
        set_key(data, canonical_key(k), v)
    cfg = config_from_dict(data)
    return dataclasses.replace(cfg, seed=cfg.seed + seed_index, agents=1)


def expand_grid(grid: list[tuple[str, list[Any]]]) -> list[dict[str, Any]]:
    """Cartesian product of the grid, first key slowest: [{key: value, ...}, ...]."""
    keys = [k for k, _ in grid]
    return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(v for _, v in grid))]


__all__ = [
    "FORBIDDEN_KEYS",
    "SearchDim",
    "SweepError",
    "canonical_key",
    "check_key",
    "expand_grid",
    "key_type",
    "member_config",
    "parse_grid",
    "parse_search",
    "section_space",
    "set_key",
]
