"""Reading params.yaml: parse the YAML and build the typed tree, one clear message per problem.

:func:`load_params` reads a YAML file (strictly: quad.config.yaml_strict) and builds the tree; any
problem (a malformed, binary or oversized file, an alias, a duplicate key, an unknown or missing
key, a wrong type, a value out of range) raises :class:`ConfigError` with one line that names the
file and the field by its dotted path and shows at most a short excerpt of the offending value.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

from quad.config.fields import STATE_NAMES, ConfigError, short
from quad.config.tree import Params, check_cross_fields
from quad.config.yaml_strict import MAX_BYTES, parse_yaml
from quad.store.io import InputFileError, read_input_bytes

# ----------------------------------------------------------------------------- loading


def load_params(path: str | Path) -> Params:
    """Read and validate a params file. Raises ConfigError naming file, field and value."""
    path = Path(path)
    try:  # a regular file of at most MAX_BYTES, checked before it is opened: a FIFO never blocks
        data = read_input_bytes(path, what="params file", max_bytes=MAX_BYTES)
    except InputFileError as exc:
        raise ConfigError(str(exc)) from None
    try:
        raw = parse_yaml(data)
        if raw is None:
            raise ConfigError("empty params file")
        return params_from_dict(raw)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def params_from_dict(raw: Any) -> Params:
    """Build and validate Params from a plain mapping (the parsed params.yaml)."""
    if not isinstance(raw, dict):
        raise ConfigError(f"top level must be a mapping, got {type(raw).__name__} {short(raw)}")
    params = _build(Params, raw, "")
    from quad.robot.srbd import resolved  # the robot's figures (quad.robot imports quad.config)

    params = resolved(params)
    check_cross_fields(params)
    return params


def q_from_set(params: Params, name: str) -> list[float]:
    """The Q diagonal (eq. 6 order) of a named Q set in mpc.q_sets."""
    if name not in params.mpc.q_sets:
        raise ConfigError(f"mpc.q_sets: no Q set named {short(name)} (have {short(sorted(params.mpc.q_sets), 120)})")
    q = params.mpc.q_sets[name]
    return [float(q[s]) for s in STATE_NAMES]


def _build(cls: type, raw: Any, where: str) -> Any:
    if not isinstance(raw, dict):
        raise ConfigError(f"{where or 'top level'}: expected a mapping, got {short(raw)}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted((k for k in raw if k not in fields), key=str)
    if unknown:
        raise ConfigError(f"{_join(where, short(unknown[0], quote=False))}: unknown key "
                          f"(allowed: {', '.join(fields)})")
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
    if origin in (types.UnionType, typing.Union):      # X | None: null allowed (a figure derived elsewhere)
        if value is None:
            return None
        (inner,) = (a for a in get_args(tp) if a is not type(None))
        return _leaf(inner, meta, value, key)
    if origin is Literal:
        allowed = get_args(tp)
        if value not in allowed:
            raise ConfigError(f"{key}: {short(value)} is not one of {list(allowed)}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {short(value)}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {short(value)}")
        return value
    if tp is float:
        return _number(value, meta, key, float)
    if tp is int:
        return _number(value, meta, key, int)
    if origin is tuple:
        if not isinstance(value, list) or not value:
            raise ConfigError(f"{key}: expected a non-empty list, got {short(value)}")
        if meta.get("length") is not None and len(value) != meta["length"]:
            raise ConfigError(f"{key}: expected {meta['length']} numbers, got {len(value)} ({short(value)})")
        if get_args(tp)[0] is str:
            bad = [v for v in value if not isinstance(v, str)]
            if bad:
                raise ConfigError(f"{key}: expected names, got {short(bad[0])}")
            return tuple(value)
        return tuple(_number(v, meta, f"{key}[{i}]", float) for i, v in enumerate(value))
    if origin is dict:
        return _q_sets(value, meta, key)
    raise TypeError(f"unsupported config type {tp} at {key}")  # a bug in this module, not user input


_KIND_NAMES = {float: "a float", int: "an integer"}
"""How a type error names the number it expected."""


def _number(value: Any, meta: Any, key: str, kind: type) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{key}: expected {_KIND_NAMES[kind]}, got {short(value)}")
    if kind is int and not isinstance(value, int):
        raise ConfigError(f"{key}: expected an integer, got {short(value)}")
    lo, hi, unit = meta.get("lo"), meta.get("hi"), meta.get("unit", "")
    try:
        finite = math.isfinite(value)
    except OverflowError:                          # an integer beyond float range
        raise ConfigError(f"{key}: {short(value)} is outside [{lo}, {hi}] {unit}".rstrip()) from None
    if not finite:
        raise ConfigError(f"{key}: must be finite, got {short(value)}")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ConfigError(f"{key}: {short(value)} is outside [{lo}, {hi}] {unit}".rstrip())
    return kind(value)


def _q_sets(value: Any, meta: Any, key: str) -> dict[str, dict[str, float]]:
    if not isinstance(value, dict) or not value:
        raise ConfigError(f"{key}: expected a mapping of named Q sets, got {short(value)}")
    out = {}
    for set_name, q in value.items():
        if not isinstance(set_name, str):
            raise ConfigError(f"{key}: a Q set's name must be a string, got {short(set_name)}")
        where = f"{key}.{short(set_name, quote=False)}"
        if not isinstance(q, dict):
            raise ConfigError(f"{where}: expected a mapping from state element to weight, got {short(q)}")
        unknown = sorted((k for k in q if k not in STATE_NAMES), key=str)
        if unknown:
            raise ConfigError(f"{where}.{short(unknown[0], quote=False)}: unknown state element "
                              f"(allowed: {', '.join(STATE_NAMES)})")
        missing = [s for s in STATE_NAMES if s not in q]
        if missing:
            raise ConfigError(f"{where}.{missing[0]}: missing")
        out[str(set_name)] = {s: float(_number(q[s], meta, f"{where}.{s}", float)) for s in STATE_NAMES}
    return out


