"""Validated configuration dataclasses.

A controller's gains (and any other option group) are a frozen dataclass whose
fields are floats, ints, bools, strings or tuples of floats, each with its
default and a ``metadata={"unit": ..., "doc": ..., "min": ..., "choices": ...}``
declaration. :func:`from_dict` builds one from a parsed TOML table, checking
every value and naming the field in any :class:`~quadctl.errors.ConfigError`.

A field an optimizer may move is declared with ``param(..., tune=Tune(low, high, scale))``: a
scalar field is one dimension; a per-axis tuple is one dimension per axis *group* -- by default
roll and pitch share a value and yaw has its own (:data:`ROLL_PITCH_YAW`), since the vehicle is
symmetric in roll and pitch and its yaw is a different plant (a moment input, a different
inertia). ``sign = -1`` tunes a negative gain (FL's D) by its magnitude, so that a log scale can
be used on it. The optimizer's side (the search space in the unit cube) is
:mod:`quadctl.tuning.space`.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, TypeVar, dataclass_transform

from quadctl.errors import ConfigError

T = TypeVar("T")


def param(*, default: Any, unit: str = "-", doc: str = "", **limits: Any) -> Any:
    """A dataclass field with its default, unit, meaning and limits.

    Keyword-only, so that type checkers read ``default=`` as the field's
    default (``dataclass_transform`` field specifiers). ``limits`` may hold
    ``min`` / ``max`` (inclusive), ``gt`` (exclusive lower bound), ``choices``
    (allowed strings), ``length`` (for tuples), ``required`` (a table must
    give it) and ``tune`` (a :class:`Tune`: an optimizer may move it).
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


# --------------------------------------------------------------------------- tunable fields
SCALES: tuple[str, ...] = ("linear", "log")


@dataclass(frozen=True)
class Group:
    """Entries ``indices`` of a per-axis tuple that share one tuned value, called ``name``."""

    name: str
    indices: tuple[int, ...]


#: Per-axis (roll, pitch, yaw) tuples: roll and pitch tuned together, yaw apart.
ROLL_PITCH_YAW: tuple[Group, ...] = (Group("roll_pitch", (0, 1)), Group("yaw", (2,)))


@dataclass(frozen=True)
class Tune:
    """How an optimizer may move a config field: within [low, high] (the field's unit), on ``scale``.

    ``groups`` (tuple fields only) say which entries share a tuned value
    (entries in no group keep their value); ``sign`` -1 for a field whose
    values are negative (the bounds are then on the magnitude).
    """

    low: float
    high: float
    scale: str = "log"
    groups: tuple[Group, ...] = ROLL_PITCH_YAW
    sign: float = 1.0

    def check(self, where: str) -> None:
        """ConfigError naming ``where`` if the bounds are not finite and ordered, or not positive on a log scale."""
        if self.scale not in SCALES:
            raise ConfigError(f"{where}: scale must be one of {', '.join(SCALES)}, got {self.scale!r}")
        if not (math.isfinite(self.low) and math.isfinite(self.high)):
            raise ConfigError(f"{where}: bounds must be finite numbers, got [{self.low!r}, {self.high!r}]")
        if not self.low < self.high:
            raise ConfigError(f"{where}: bounds [{self.low:g}, {self.high:g}] are reversed or empty; need low < high")
        if self.scale == "log" and self.low <= 0.0:
            raise ConfigError(f"{where}: a log-scale bound must be > 0, got low = {self.low:g}")

    def value(self, z: float) -> float:
        """The field's value at the cube coordinate z (clipped to [0, 1])."""
        z = min(max(float(z), 0.0), 1.0)
        if self.scale == "log":
            mag = math.exp(math.log(self.low) + z * (math.log(self.high) - math.log(self.low)))
        else:
            mag = self.low + z * (self.high - self.low)
        return self.sign * mag

    def coordinate(self, value: float) -> float:
        """The cube coordinate of a value (clipped to [0, 1])."""
        mag = self.sign * float(value)
        if self.scale == "log":
            z = (math.log(max(mag, 1e-300)) - math.log(self.low)) / (math.log(self.high) - math.log(self.low))
        else:
            z = (mag - self.low) / (self.high - self.low)
        return min(max(z, 0.0), 1.0)


@dataclass(frozen=True)
class Dimension:
    """One coordinate of the search space: config ``field``, its ``group`` (None: a scalar field), its bounds."""

    field: str
    group: Group | None
    tune: Tune

    @property
    def name(self) -> str:
        """``field`` or ``field.group`` (e.g. ``kp.roll_pitch``): how a tuning file names it."""
        return self.field if self.group is None else f"{self.field}.{self.group.name}"


def tunable_fields(config_cls: type) -> dict[str, tuple[dataclasses.Field, Tune]]:
    """The fields of a config dataclass declared with ``tune=`` by name, with their :class:`Tune`."""
    if not dataclasses.is_dataclass(config_cls):
        return {}
    return {f.name: (f, f.metadata["tune"]) for f in dataclasses.fields(config_cls)
            if isinstance(f.metadata.get("tune"), Tune)}


def dimensions_of(config_cls: type) -> list[Dimension]:
    """Every declared dimension of a config dataclass, in field order."""
    dims: list[Dimension] = []
    for name, (f, tune) in tunable_fields(config_cls).items():
        if isinstance(f.default, tuple):
            dims += [Dimension(name, g, tune) for g in tune.groups]
        else:
            dims.append(Dimension(name, None, tune))
    return dims


def describe_tunable(config_cls: type) -> list[dict[str, Any]]:
    """The tunable dimensions of a config dataclass, for ``quadctl controllers``: name, bounds, scale."""
    return [{"name": d.name, "field": d.field, "indices": list(d.group.indices) if d.group else None,
             "low": d.tune.sign * d.tune.low if d.tune.sign > 0 else d.tune.sign * d.tune.high,
             "high": d.tune.sign * d.tune.high if d.tune.sign > 0 else d.tune.sign * d.tune.low,
             "scale": d.tune.scale + (" of the magnitude" if d.tune.sign < 0 else "")}
            for d in dimensions_of(config_cls)]



__all__ = [
    "ROLL_PITCH_YAW",
    "SCALES",
    "Dimension",
    "Group",
    "Tune",
    "allowed",
    "check_horizon",
    "describe",
    "from_dict",
    "param",
    "pop_choice",
    "to_dict",
    "describe_tunable",
    "dimensions_of",
    "section",
    "tunable_fields",
    "validate_value",
]
