"""Validated configuration dataclasses.

A controller's gains (and any other option group) are a frozen dataclass whose
fields are floats, ints, bools, strings or tuples of floats, each with its
default and a ``metadata={"unit": ..., "doc": ..., "min": ..., "choices": ...}``
declaration. :func:`from_dict` builds one from a parsed TOML table, checking
every value and naming the field in any :class:`~quadctl.errors.ConfigError`.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Callable, Iterable
from typing import Any, TypeVar, dataclass_transform

from quadctl.errors import ConfigError

T = TypeVar("T")


def param(default: Any, unit: str = "-", doc: str = "", **limits: Any) -> Any:
    """A dataclass field with its unit, meaning and limits.

    ``limits`` may hold ``min`` / ``max`` (inclusive), ``gt`` (exclusive lower
    bound), ``choices`` (allowed strings) and ``length`` (for tuples).
    """
    meta = {"unit": unit, "doc": doc, **limits}
    if isinstance(default, (list, tuple)):
        return dataclasses.field(default=tuple(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _describe(f: dataclasses.Field, kind: type) -> str:
    m = f.metadata
    parts = []
    if "choices" in m:
        return "one of " + ", ".join(repr(c) for c in m["choices"])
    if kind is tuple:
        parts.append(f"a list of {m.get('length', 'any number of')} finite numbers")
    elif kind is bool:
        return "true or false"
    elif kind is int:
        parts.append("an integer")
    elif kind is str:
        return "a string"
    else:
        parts.append("a finite number")
    if "gt" in m:
        parts.append(f"> {m['gt']:g}")
    if "min" in m:
        parts.append(f">= {m['min']:g}")
    if "max" in m:
        parts.append(f"<= {m['max']:g}")
    unit = m.get("unit", "-")
    return " ".join(parts) + (f" ({unit})" if unit not in ("-", "") else "")


def _check_number(x: Any, f: dataclasses.Field, where: str, allowed: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(float(x)):
        raise ConfigError(f"{where}: expected {allowed}, got {x!r}")
    m = f.metadata
    v = float(x)
    if ("gt" in m and not v > m["gt"]) or ("min" in m and v < m["min"]) or ("max" in m and v > m["max"]):
        raise ConfigError(f"{where}: expected {allowed}, got {x!r}")
    return v


def _kind(tp: Any) -> type:
    origin = typing.get_origin(tp)
    if origin is tuple:
        return tuple
    if tp in (float, int, bool, str):
        return tp
    if isinstance(tp, str):  # postponed annotations
        base = tp.split("[")[0].strip()
        return {"float": float, "int": int, "bool": bool, "str": str, "tuple": tuple}[base]
    raise TypeError(f"unsupported config field type {tp!r}")


def validate_value(f: dataclasses.Field, value: Any, where: str) -> Any:
    """Check one value against its field declaration; return it normalised."""
    kind = _kind(f.type)
    allowed = _describe(f, kind)
    m = f.metadata
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected {allowed}, got {value!r}")
        return value
    if kind is str:
        if not isinstance(value, str) or ("choices" in m and value not in m["choices"]):
            raise ConfigError(f"{where}: expected {allowed}, got {value!r}")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected {allowed}, got {value!r}")
        _check_number(value, f, where, allowed)
        return value
    if kind is tuple:
        if not isinstance(value, (list, tuple)) or ("length" in m and len(value) != m["length"]):
            raise ConfigError(f"{where}: expected {allowed}, got {value!r}")
        return tuple(_check_number(v, f, f"{where}[{i}]", allowed) for i, v in enumerate(value))
    return _check_number(value, f, where, allowed)


@dataclass_transform(frozen_default=True, field_specifiers=(dataclasses.field, param))
def section(prefix: str | None = None) -> Callable[[type[T]], type[T]]:
    """Class decorator of a config section: a frozen dataclass whose every field is checked on construction.

    Each field is checked against its declaration (:func:`validate_value`:
    type, length, finiteness, range; lists become tuples), then the
    cross-field ``check()`` runs if the class has one. A bad value raises
    :class:`~quadctl.errors.ConfigError` naming ``prefix.field`` (prefix: the
    config's name, e.g. its TOML table; by default its class name), whether
    the config comes from a TOML file or is built in Python.
    """

    def deco(cls: type[T]) -> type[T]:
        name = prefix or cls.__name__

        def __post_init__(self: Any) -> None:
            for f in dataclasses.fields(self):
                object.__setattr__(self, f.name, validate_value(f, getattr(self, f.name), f"{name}.{f.name}"))
            check = getattr(self, "check", None)
            if callable(check):
                check()

        cls.__post_init__ = __post_init__  # type: ignore[attr-defined]  # before dataclass() builds __init__
        return dataclasses.dataclass(frozen=True)(cls)

    return deco


def from_dict(cls: type[T], raw: dict[str, Any] | None, where: str = "") -> T:
    """Build the config dataclass ``cls`` from ``raw``, validating every entry.

    Missing keys take their defaults; unknown keys are an error listing the
    allowed ones. ``where`` prefixes field names in messages (e.g. ``"pid"``).
    """
    raw = dict(raw or {})
    names = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(raw) - set(names))
    prefix = f"{where}." if where else ""
    if unknown:
        allowed = ", ".join(sorted(names)) or "none (it has no settings)"
        raise ConfigError(f"unknown key {prefix}{unknown[0]}; allowed: {allowed}")
    values = {k: validate_value(names[k], v, f"{prefix}{k}") for k, v in raw.items()}
    obj = cls(**values)
    check = getattr(obj, "check", None)
    if callable(check):
        check()
    return obj


def check_horizon(table: str, duration: float, dt: float) -> None:
    """The check of a config with a horizon: ``table.dt`` must not exceed ``table.duration`` (s)."""
    if dt > duration:
        raise ConfigError(f"{table}.dt = {dt:g} s must not exceed {table}.duration = {duration:g} s")


def pop_choice(table: dict[str, Any], key: str, choices: Iterable[str], where: str) -> str:
    """Remove and return ``table[key]``, the name of a table's kind (e.g. ``type``): one of ``choices``.

    ConfigError naming ``where.key`` when it is missing or not one of them.
    """
    names = tuple(choices)
    allowed_names = ", ".join(repr(c) for c in names)
    if key not in table:
        raise ConfigError(f"{where}.{key}: missing; expected one of {allowed_names}")
    value = table.pop(key)
    if value not in names:
        raise ConfigError(f"{where}.{key}: expected one of {allowed_names}, got {value!r}")
    return value


def allowed(f: dataclasses.Field) -> str:
    """What a config field accepts, in words ('a list of 3 finite numbers >= 0 (N/rad)')."""
    return _describe(f, _kind(f.type))


def describe(cls: type) -> list[tuple[str, Any, str, str]]:
    """(name, default, unit, doc) of each field of a config dataclass, for docs and --help."""
    return [
        (f.name, f.default, f.metadata.get("unit", "-"), f.metadata.get("doc", ""))
        for f in dataclasses.fields(cls)
    ]


def to_dict(obj: Any) -> dict[str, Any]:
    """A config dataclass as a plain dict (tuples as lists), for JSON and TOML."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(obj).items()}


__all__ = [
    "allowed",
    "check_horizon",
    "describe",
    "from_dict",
    "param",
    "pop_choice",
    "to_dict",
    "validate_value",
    "section",
]
