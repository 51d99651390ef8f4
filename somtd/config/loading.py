"""Strict loading: YAML (numbers in every float() notation, duplicate keys refused), aliases, ``--set``.

Values are coerced strictly (``agent.som.rows: expected int, got 'ten'``). Float keys take any number and any
string that Python's ``float()`` reads (``1e-3``, ``.5``, ``-inf``), and must be finite unless listed in
``NONFINITE_OK`` (none today). Int keys take integers and integral floats (``1e3`` -> 1000; ``2.5`` is refused).
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import math
import re
import types
import typing
from pathlib import Path
from typing import Any

import yaml

from somtd.config.schema import AUTO, AUTO_KEYS, Config, ConfigError

log = logging.getLogger("somtd.config")

ALIASES: dict[str, str] = {
    "env.map": "env.gridworld.map",
    "env.arena": "env.khepera.arena",
    "env.forward_reward": "env.khepera.forward_reward",
    "env.collision_ends_episode": "env.khepera.collision_ends_episode",
    "agent.readout": "agent.som.readout",
    "agent.soft_width": "agent.som.soft_width",
    "agent.table_alpha": "agent.table.alpha",
    "agent.planning_steps": "agent.planning.steps",
    "agent.planning_batch": "agent.planning.batch",
    "agent.planning_buffer": "agent.planning.buffer",
    "agent.planning_lower_only": "agent.planning.lower_only",
}
"""somtd 0.1 key -> its key in the 0.2 layout. The old keys still load, with a one-line deprecation warning."""

NONFINITE_OK: frozenset[str] = frozenset()
"""Float keys that may be ``inf`` / ``-inf`` (none today: every float key must be finite; nan never is)."""

_WARNED: set[str] = set()


# -- YAML -----------------------------------------------------------------------------------------------------

_FLOAT_RE = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
    |[-+]?\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)
_FLOAT_TAG = "tag:yaml.org,2002:float"


class StrictLoader(yaml.SafeLoader):
    """SafeLoader that reads ``1e9``/``1e-3``/``.5`` as floats (YAML 1.2 style) and refuses duplicate keys."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        """A mapping; a key given twice raises ``ConstructorError`` at the second one's line."""
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                dup = key in seen
            except TypeError:  # unhashable key: the base class reports it
                break
            if dup:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping", node.start_mark, f"duplicate key {key!r}", key_node.start_mark
                )
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


StrictLoader.yaml_implicit_resolvers = {
    ch: [(tag, rx) for tag, rx in resolvers if tag != _FLOAT_TAG]
    for ch, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
StrictLoader.add_implicit_resolver(_FLOAT_TAG, _FLOAT_RE, list("-+0123456789."))


def parse_yaml(text: str) -> Any:
    """Parse YAML text with ``StrictLoader`` (raises ``yaml.YAMLError``)."""
    return yaml.load(text, Loader=StrictLoader)  # noqa: S506 - a SafeLoader subclass


def _yaml_error(where: str, exc: yaml.YAMLError) -> ConfigError:
    mark = getattr(exc, "problem_mark", None)
    at = f":{mark.line + 1}:{mark.column + 1}" if mark is not None else ""
    problem = getattr(exc, "problem", None) or exc.__class__.__name__
    return ConfigError(f"{where}{at}: invalid YAML: {problem}")


def read_yaml(path: str | Path) -> dict[str, Any]:
    """Parse a YAML config file into a dict; errors (duplicate keys included) name the file and line."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: config file not found")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: cannot read config ({exc.__class__.__name__})") from None
    try:
        data = parse_yaml(text)
    except yaml.YAMLError as exc:
        raise _yaml_error(str(p), exc) from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: expected a mapping of sections at the top level")
    return data


# -- aliases --------------------------------------------------------------------------------------------------


def _deprecated(old: str, new: str, where: str) -> None:
    if old in _WARNED:
        return
    _WARNED.add(old)
    log.warning("somtd: config key %s is deprecated, use %s (%s)", old, new, where)


def _pop_path(data: dict[str, Any], path: str) -> tuple[bool, Any]:
    *head, last = path.split(".")
    node: Any = data
    for part in head:
        node = node.get(part) if isinstance(node, dict) else None
    if isinstance(node, dict) and last in node:
        return True, node.pop(last)
    return False, None


def _get_path(data: dict[str, Any], path: str) -> tuple[bool, Any]:
    node: Any = data
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            return False, None
        node = node[part]
    return True, node


def _set_path(data: dict[str, Any], path: str, value: Any) -> None:
    *head, last = path.split(".")
    node = data
    for part in head:
        nxt = node.get(part)
        if nxt is None:
            nxt = node[part] = {}
        if not isinstance(nxt, dict):
            raise ConfigError(f"{part}: expected a mapping (section)")
        node = nxt
    node[last] = value


def is_v01_dump(data: Any) -> bool:
    """Whether ``data`` is a full dict written by somtd 0.1 (its env section holds map, arena and forward_reward)."""
    env = data.get("env") if isinstance(data, dict) else None
    return isinstance(env, dict) and {"map", "arena", "forward_reward"} <= env.keys()


def rename_aliases(data: dict[str, Any], where: str = "config", *, warn: bool = True) -> dict[str, Any]:
    """Move every 0.1 key of ``data`` (``ALIASES``) to its new key, in place; returns ``data``.

    An old key and its new key both set to different values is an error naming both, except in a full 0.1
    dump (``is_v01_dump``), where, as in 0.1, ``env.forward_reward`` and ``env.collision_ends_episode`` win
    over the ``env.khepera`` fields of the same name.
    """
    v01 = is_v01_dump(data)
    for old, new in ALIASES.items():
        found, value = _pop_path(data, old)
        if not found:
            continue
        if warn:
            _deprecated(old, new, where)
        has_new, current = _get_path(data, new)
        if has_new and current != value and not (v01 and old.startswith("env.")):
            raise ConfigError(f"{old}: is an old name of {new}, and both are set ({value!r} and {current!r})")
        _set_path(data, new, value)
    return data


# -- strict coercion ------------------------------------------------------------------------------------------


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _to_float(value: Any, path: str) -> float:
    if isinstance(value, bool):
        raise ConfigError(f"{path}: expected a number, got {value!r}")
    if isinstance(value, str):
        try:
            out = float(value.strip().replace("_", ""))
        except ValueError:
            raise ConfigError(f"{path}: expected a number, got {value!r}") from None
    elif isinstance(value, int | float):
        try:
            out = float(value)
        except OverflowError:
            raise ConfigError(f"{path}: number too large, got {value!r}") from None
    else:
        raise ConfigError(f"{path}: expected a number, got {value!r}")
    if math.isnan(out) or (math.isinf(out) and path not in NONFINITE_OK):
        raise ConfigError(f"{path}: must be finite, got {out}")
    return out


def _coerce(value: Any, tp: Any, path: str) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{path}: expected a mapping (section), got {type(value).__name__}")
        return _build(tp, value, path)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _coerce(value, inner[0], path)
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{path}: expected a list, got {type(value).__name__}")
        (inner,) = {a for a in typing.get_args(tp) if a is not Ellipsis}
        return tuple(_coerce(v, inner, f"{path}[{i}]") for i, v in enumerate(value))
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{path}: expected a mapping, got {type(value).__name__}")
        for k in value:
            if not isinstance(k, str):
                raise ConfigError(f"{path}: keys must be strings, got {k!r}")
        return copy.deepcopy(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if path in AUTO_KEYS and value == "auto":
            return AUTO
        if isinstance(value, float) and math.isfinite(value) and value.is_integer():
            return int(value)  # 1e3 -> 1000
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected int, got {value!r}")
        return value
    if tp is float:
        return _to_float(value, path)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {value!r}")
        return value
    raise ConfigError(f"{path}: unsupported type {_type_name(tp)}")  # pragma: no cover


def _build(cls: type, data: dict[str, Any], path: str) -> Any:
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in data.items():
        sub = f"{path}.{key}" if path else str(key)
        if key not in names:
            raise ConfigError(f"{sub}: unknown key (expected one of {', '.join(sorted(names))})")
        kwargs[key] = _coerce(value, hints[key], sub)
    try:
        obj = cls(**kwargs)
    except (TypeError, ValueError) as exc:  # a section's own __post_init__ checks (e.g. KheperaParams)
        raise ConfigError(f"{path or '<root>'}: {exc}") from None
    if hasattr(obj, "validate"):
        obj.validate(path)
    return obj


def build_config(data: Any, where: str = "config", *, warn: bool = True) -> Config:
    """Build and validate a ``Config`` (not yet canonical) from a nested dict; ``data`` is not modified."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"<root>: expected a mapping of sections, got {type(data).__name__}")
    data = rename_aliases(copy.deepcopy(data), where, warn=warn)
    return _build(Config, data, "")


# -- overrides ------------------------------------------------------------------------------------------------


def apply_override(data: dict[str, Any], assignment: str) -> None:
    """Apply one ``key.path=value`` override to the raw dict in place (value parsed as YAML).

    0.1 keys of ``data`` and of the assignment are renamed to the 0.2 layout first (with a deprecation
    warning), so an override of either name replaces the file's value.
    """
    if "=" not in assignment:
        raise ConfigError(f"--set {assignment}: expected KEY=VALUE, e.g. agent.epsilon=0.05")
    key, raw = assignment.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ConfigError(f"--set {assignment}: bad key {key!r}")
    try:
        value = parse_yaml(raw) if raw.strip() else ""
    except yaml.YAMLError as exc:
        raise ConfigError(f"--set {key}: cannot parse value {raw!r}: {exc.__class__.__name__}") from None
    rename_aliases(data)
    if key in ALIASES:
        _deprecated(key, ALIASES[key], "--set")
        key = ALIASES[key]
    parts = key.split(".")
    node = data
    cls: Any = Config
    for i, part in enumerate(parts):
        names = {f.name: f for f in dataclasses.fields(cls)}
        sub = ".".join(parts[: i + 1])
        if part not in names:
            raise ConfigError(f"{sub}: unknown key (expected one of {', '.join(sorted(names))})")
        tp = typing.get_type_hints(cls)[part]
        if i == len(parts) - 1:
            node[part] = value
        else:
            if not dataclasses.is_dataclass(tp):
                if typing.get_origin(tp) is dict and i == len(parts) - 2:  # env.gym.kwargs.NAME=value
                    nxt = node.setdefault(part, {})
                    if not isinstance(nxt, dict):
                        raise ConfigError(f"{sub}: expected a mapping")
                    nxt[parts[-1]] = value
                    return
                raise ConfigError(f"{sub}: is not a section")
            nxt = node.get(part)
            if nxt is None:
                nxt = node[part] = {}
            if not isinstance(nxt, dict):
                raise ConfigError(f"{sub}: expected a mapping (section)")
            node, cls = nxt, tp


# -- built-in configs -----------------------------------------------------------------------------------------


def builtin_configs() -> dict[str, Path]:
    """The configs shipped inside the package (the repository's top-level ``configs/``), by file name."""
    from importlib.resources import files

    root = Path(str(files("somtd") / "configs"))
    return {p.name: p for p in sorted(root.glob("*.yaml"))} if root.is_dir() else {}


def describe_config(path: Path) -> str:
    """First comment line of a config file: its one-line description."""
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            return line.lstrip("# ").strip()
    return ""


def resolve_config_path(name_or_path: str | Path) -> Path:
    """A path that exists wins; otherwise a built-in config by name (``khepera.yaml`` or ``khepera``)."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    shipped = builtin_configs()
    key = p.name if p.name.endswith(".yaml") else p.name + ".yaml"
    if p.parent == Path(".") and key in shipped:  # bare names only: a path with a directory must exist
        return shipped[key]
    names = ", ".join(shipped) or "none"
    raise ConfigError(f"{name_or_path}: config file not found (built-in configs: {names})")
