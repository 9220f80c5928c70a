"""Reading params.yaml: parse the YAML and build the typed tree, one clear message per problem.

:func:`load_params` reads a YAML file and builds the tree; any problem (a malformed file, an unknown
or missing key, a wrong type, a value out of range) raises :class:`ConfigError` with one message
that names the field by its dotted path and shows the offending value.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

import yaml

from quad.config.fields import STATE_NAMES, ConfigError
from quad.config.tree import Params, check_cross_fields

# ----------------------------------------------------------------------------- loading


def load_params(path: str | Path) -> Params:
    """Read and validate a params file. Raises ConfigError naming file, field and value."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read params file ({exc.strerror})") from None
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: malformed YAML: {exc}") from None
    try:
        return params_from_dict(raw)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def params_from_dict(raw: Any) -> Params:
    """Build and validate Params from a plain mapping (the parsed params.yaml)."""
    if not isinstance(raw, dict):
        raise ConfigError(f"top level must be a mapping, got {type(raw).__name__}")
    params = _build(Params, raw, "")
    check_cross_fields(params)
    return params


def q_from_set(params: Params, name: str) -> list[float]:
    """The Q diagonal (eq. 6 order) of a named Q set in mpc.q_sets."""
    if name not in params.mpc.q_sets:
        raise ConfigError(f"mpc.q_sets: no Q set named {name!r} (have {sorted(params.mpc.q_sets)})")
    q = params.mpc.q_sets[name]
    return [float(q[s]) for s in STATE_NAMES]


def _build(cls: type, raw: Any, where: str) -> Any:
    if not isinstance(raw, dict):
        raise ConfigError(f"{where or 'top level'}: expected a mapping, got {raw!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(raw) - set(fields))
    if unknown:
        raise ConfigError(f"{_join(where, unknown[0])}: unknown key (allowed: {', '.join(fields)})")
    values = {}
    for name, field in fields.items():
        key = _join(where, name)
        if name not in raw:
            raise ConfigError(f"{key}: missing")
        values[name] = _leaf(hints[name], field.metadata, raw[name], key)
    return cls(**values)


def _join(where: str, name: str) -> str:
    return f"{where}.{name}" if where else name


def _leaf(tp: Any, meta: Any, value: Any, key: str) -> Any:
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, key)
    origin = get_origin(tp)
    if origin is Literal:
        allowed = get_args(tp)
        if value not in allowed:
            raise ConfigError(f"{key}: {value!r} is not one of {list(allowed)}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if tp is float:
        return _number(value, meta, key, float)
    if tp is int:
        return _number(value, meta, key, int)
    if origin is tuple:
        if not isinstance(value, list) or not value:
            raise ConfigError(f"{key}: expected a non-empty list, got {value!r}")
        if meta.get("length") is not None and len(value) != meta["length"]:
            raise ConfigError(f"{key}: expected {meta['length']} numbers, got {len(value)} ({value!r})")
        if get_args(tp)[0] is str:
            bad = [v for v in value if not isinstance(v, str)]
            if bad:
                raise ConfigError(f"{key}: expected names, got {bad[0]!r}")
            return tuple(value)
        return tuple(_number(v, meta, f"{key}[{i}]", float) for i, v in enumerate(value))
    if origin is dict:
        return _q_sets(value, meta, key)
    raise TypeError(f"unsupported config type {tp} at {key}")  # a bug in this module, not user input


def _number(value: Any, meta: Any, key: str, kind: type) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{key}: expected a {kind.__name__}, got {value!r}")
    if kind is int and not isinstance(value, int):
        raise ConfigError(f"{key}: expected an integer, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"{key}: must be finite, got {value!r}")
    lo, hi, unit = meta.get("lo"), meta.get("hi"), meta.get("unit", "")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ConfigError(f"{key}: {value!r} is outside [{lo}, {hi}] {unit}".rstrip())
    return kind(value)


def _q_sets(value: Any, meta: Any, key: str) -> dict[str, dict[str, float]]:
    if not isinstance(value, dict) or not value:
        raise ConfigError(f"{key}: expected a mapping of named Q sets, got {value!r}")
    out = {}
    for set_name, q in value.items():
        where = f"{key}.{set_name}"
        if not isinstance(q, dict):
            raise ConfigError(f"{where}: expected a mapping from state element to weight, got {q!r}")
        unknown = sorted(set(q) - set(STATE_NAMES))
        if unknown:
            raise ConfigError(f"{where}.{unknown[0]}: unknown state element (allowed: {', '.join(STATE_NAMES)})")
        missing = [s for s in STATE_NAMES if s not in q]
        if missing:
            raise ConfigError(f"{where}.{missing[0]}: missing")
        out[str(set_name)] = {s: float(_number(q[s], meta, f"{where}.{s}", float)) for s in STATE_NAMES}
    return out


