"""Config sections: every table of a file (and every option group built in Python), validated on construction.

A section is a class decorated with :func:`section` (a frozen dataclass): a controller's gains,
the outer loop's, a wind model, a campaign's settings, a distribution. Its fields are floats, ints,
bools, strings, tuples of numbers or lists of names, each declared once with :func:`param`: its
default, unit, meaning and limits (``min``, ``max``, ``gt``, ``choices``, ``length``, ``required``).
Every value is checked when the section is built, from a TOML table (:func:`from_dict`, whose
messages name the table, e.g. ``scenario 'gust'.payload.mass``) or in Python; one cross-field hook,
``check(self, where)``, runs after the fields. Every section registers itself in :data:`SECTIONS`,
which the validation tests walk::

    @section("controllers.pd")
    class PDConfig:
        kp: float = param(default=2.0, unit="N/rad", doc="angle gain", min=0.0)

A field an optimizer may move is declared with ``param(..., tune=Tune(low, high, scale))``: a
scalar field is one dimension; a per-axis tuple is one dimension per axis *group* -- by default
roll and pitch share a value and yaw has its own (:data:`ROLL_PITCH_YAW`), since the vehicle is
symmetric in roll and pitch and its yaw is a different plant (a moment input, a different
inertia). ``sign = -1`` tunes a negative gain (FL's D) by its magnitude, so that a log scale can
be used on it. ``studies`` says on which evaluations of a tuning a field is moved: a position gain
(the outer loop's, a position stack's) only where the vehicle flies a trajectory (``"track"``), an
attitude gain on both. The optimizer's side (the search space in the unit cube) is
:mod:`quadctl.tuning.space`.
"""

from __future__ import annotations

import contextvars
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
    (allowed strings), ``length`` (for tuples: a count, or a tuple of the
    allowed counts, e.g. ``(0, 2)`` for "none or a pair"), ``required`` (a table must
    give it), ``tune`` (a :class:`Tune`: an optimizer may move it) and ``per_vehicle`` (how a gain stated for
    the paper's vehicle follows another, with ``per_vehicle_unless`` = (field, value) where it does not:
    :mod:`quadctl.vehicle_scaling`).
    """
    meta = {"unit": unit, "doc": doc, **limits}
    if isinstance(default, (list, tuple)):
        return dataclasses.field(default=tuple(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _counts(length: int | tuple[int, ...]) -> tuple[int, ...]:
    return length if isinstance(length, tuple) else (length,)


def _lengths(length: int | tuple[int, ...] | None) -> str:
    """'3', '0 or 2', or 'any number of': the allowed counts of a tuple field, in words."""
    if length is None:
        return "any number of"
    return " or ".join(str(n) for n in _counts(length))


def _describe(f: dataclasses.Field, kind: type | str) -> str:
    m = f.metadata
    parts = []
    if kind == "names":
        each = f", each one of {', '.join(repr(c) for c in m['choices'])}" if "choices" in m else ""
        return f"a list of distinct names{each}"
    if "choices" in m:
        return "one of " + ", ".join(repr(c) for c in m["choices"])
    if kind is tuple:
        parts.append(f"a list of {_lengths(m.get('length'))} finite numbers")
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


def _kind(tp: Any) -> type | str:
    """The kind of a field's annotation: float, int, bool, str, tuple (of numbers) or "names" (tuple[str, ...])."""
    text = str(tp).replace(" ", "").replace("typing.", "")
    if text in ("tuple[str,...]", "Tuple[str,...]"):
        return "names"
    origin = typing.get_origin(tp)
    if origin is tuple:
        return tuple
    if tp in (float, int, bool, str):
        return tp
    if isinstance(tp, str):  # postponed annotations
        base = tp.split("[")[0].strip()
        return {"float": float, "int": int, "bool": bool, "str": str, "tuple": tuple}[base]
    raise TypeError(f"unsupported config field type {tp!r}")


def _names(value: Any, f: dataclasses.Field, where: str) -> tuple[str, ...]:
    """A list of distinct strings, each among the field's ``choices`` if it declares them; not empty if
    the field is ``required``."""
    choices = f.metadata.get("choices")
    required = f.metadata.get("required")
    if not isinstance(value, (list, tuple)) or (not value and required):
        raise ConfigError(f"{where}: expected a {'non-empty ' if required else ''}list of names, got {value!r}")
    for i, item in enumerate(value):
        if not isinstance(item, str) or (choices is not None and item not in choices):
            allowed = f"one of {', '.join(repr(c) for c in choices)}" if choices else "a string"
            raise ConfigError(f"{where}[{i}]: expected {allowed}, got {item!r}")
        if item in value[:i]:
            raise ConfigError(f"{where}[{i}]: {item!r} is listed twice")
    return tuple(value)


def validate_value(f: dataclasses.Field, value: Any, where: str) -> Any:
    """Check one value against its field declaration; return it normalised (lists become tuples)."""
    kind = _kind(f.type)
    if kind == "names":
        return _names(value, f, where)
    assert isinstance(kind, type)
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
        if not isinstance(value, (list, tuple)) or ("length" in m and len(value) not in _counts(m["length"])):
            raise ConfigError(f"{where}: expected {allowed}, got {value!r}")
        return tuple(_check_number(v, f, f"{where}[{i}]", allowed) for i, v in enumerate(value))
    return _check_number(value, f, where, allowed)


#: Every config section class, in the order they were declared (:func:`section` registers them): the
#: validation tests walk it, so a new section is tested without being listed anywhere.
SECTIONS: list[type] = []

#: The (class, table name) a section is being built for by :func:`from_dict`: its messages name the table
#: the values came from (``scenario 'gust'.payload.mass``) rather than the class's default name.
_BUILDING: contextvars.ContextVar[tuple[type, str] | None] = contextvars.ContextVar("quadctl_section", default=None)


@dataclass_transform(frozen_default=True, field_specifiers=(dataclasses.field, param))
def section(prefix: str | None = None) -> Callable[[type[T]], type[T]]:
    """Class decorator of a config section: a frozen dataclass whose every field is checked on construction.

    Each field is checked against its declaration (:func:`validate_value`:
    type, length, finiteness, range; lists become tuples), then the
    cross-field hook ``check(where)`` runs if the class has one. A bad value
    raises :class:`~quadctl.errors.ConfigError` naming ``where.field``:
    ``where`` is the table the values came from when :func:`from_dict` builds
    the section, else ``prefix`` (the section's usual table, e.g.
    ``"outer_loop"``; by default the class name), whether the config comes
    from a TOML file or is built in Python. The class is added to
    :data:`SECTIONS`.
    """

    def deco(cls: type[T]) -> type[T]:
        name = prefix or cls.__name__

        def __post_init__(self: Any) -> None:
            building = _BUILDING.get()
            where = building[1] if building is not None and building[0] is type(self) else name
            for f in dataclasses.fields(self):
                object.__setattr__(self, f.name, validate_value(f, getattr(self, f.name), f"{where}.{f.name}"))
            check = getattr(self, "check", None)
            if callable(check):
                check(where)

        cls.__post_init__ = __post_init__  # type: ignore[attr-defined]  # before dataclass() builds __init__
        built = dataclasses.dataclass(frozen=True)(cls)
        SECTIONS.append(built)
        return built

    return deco


def is_section(cls: Any) -> bool:
    """Whether ``cls`` is a class made by :func:`section`."""
    return cls in SECTIONS


def from_dict(cls: type[T], raw: dict[str, Any] | None, where: str = "", extra_keys: tuple[str, ...] = ()) -> T:
    """Build the section ``cls`` (:func:`section`) from a parsed TOML table ``raw``, validating every entry.

    Missing keys take their defaults, but a field declared ``required=True``
    must be given; unknown keys are an error listing the allowed ones
    (``extra_keys``: keys of the table the caller reads itself, listed as
    allowed). ``where`` names the table in messages (e.g.
    ``"controllers.pid"``; default: the section's own name).
    """
    if not is_section(cls):
        raise TypeError(f"{cls!r} is not a config section (decorate it with quadctl.config.section)")
    raw = dict(raw or {})
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(raw) - set(fields))
    prefix = f"{where}." if where else ""
    if unknown:
        allowed = ", ".join(sorted((*fields, *extra_keys))) or "none (it has no settings)"
        raise ConfigError(f"unknown key {prefix}{unknown[0]}; allowed: {allowed}")
    for name, f in fields.items():
        if f.metadata.get("required") and name not in raw:
            unit = f.metadata.get("unit", "-")
            unit_text = "" if unit in ("-", "") else f", in {unit}"
            raise ConfigError(f"{prefix}{name}: missing; required ({f.metadata.get('doc', '')}{unit_text})")
    token = _BUILDING.set((cls, where)) if where else None
    try:
        return cls(**raw)
    finally:
        if token is not None:
            _BUILDING.reset(token)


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
#: Per-axis (X, Y, Z) tuples of a position loop: the two horizontal axes together, the vertical apart.
HORIZONTAL_VERTICAL: tuple[Group, ...] = (Group("xy", (0, 1)), Group("z", (2,)))
#: The evaluations of a tuning (:mod:`quadctl.tuning.config`): attitude flights from initial states, or
#: trajectories flown by the whole control stack.
STUDIES: tuple[str, ...] = ("attitude", "track")


@dataclass(frozen=True)
class Tune:
    """How an optimizer may move a config field: within [low, high] (the field's unit), on ``scale``.

    ``groups`` (tuple fields only) say which entries share a tuned value
    (entries in no group keep their value); ``sign`` -1 for a field whose
    values are negative (the bounds are then on the magnitude); ``studies`` the
    evaluations (:data:`STUDIES`) on which the field is moved.
    """

    low: float
    high: float
    scale: str = "log"
    groups: tuple[Group, ...] = ROLL_PITCH_YAW
    sign: float = 1.0
    studies: tuple[str, ...] = STUDIES

    def check(self, where: str) -> None:
        """ConfigError naming ``where`` if the bounds are not finite and ordered, or not positive on a log scale."""
        if self.scale not in SCALES:
            raise ConfigError(f"{where}: scale must be one of {', '.join(SCALES)}, got {self.scale!r}")
        if not self.studies or not set(self.studies) <= set(STUDIES):
            raise ConfigError(f"{where}: studies must be some of {', '.join(STUDIES)}, got {self.studies!r}")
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


def position_tune(low: float, high: float) -> Tune:
    """How a tuning moves a position-loop gain (X, Y, Z): within [low, high] on a log scale, X and Y together,
    only on an evaluation that flies trajectories (``"track"``: an attitude flight has no position loop)."""
    return Tune(low, high, groups=HORIZONTAL_VERTICAL, studies=("track",))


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


def dimensions_of(config_cls: type, study: str | None = None) -> list[Dimension]:
    """Every declared dimension of a config dataclass, in field order (with ``study``: those moved on it)."""
    dims: list[Dimension] = []
    for name, (f, tune) in tunable_fields(config_cls).items():
        if study is not None and study not in tune.studies:
            continue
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
             "scale": d.tune.scale + (" of the magnitude" if d.tune.sign < 0 else ""),
             "studies": list(d.tune.studies)}
            for d in dimensions_of(config_cls)]



__all__ = [
    "HORIZONTAL_VERTICAL",
    "ROLL_PITCH_YAW",
    "SCALES",
    "STUDIES",
    "Dimension",
    "Group",
    "Tune",
    "allowed",
    "check_horizon",
    "describe",
    "from_dict",
    "param",
    "pop_choice",
    "position_tune",
    "to_dict",
    "SECTIONS",
    "describe_tunable",
    "is_section",
    "dimensions_of",
    "section",
    "tunable_fields",
    "validate_value",
]
