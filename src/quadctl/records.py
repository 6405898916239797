"""Named parameter records: what compiled kernels read, checked against their declaration.

A compiled step (a controller's, the outer loop's, the simulator's) reads its
parameters from a ``NamedTuple`` whose fields are annotated with one of

* ``float``, ``int``, ``bool``;
* a fixed-length tuple of floats, e.g. :data:`Vec3` = ``tuple[float, float, float]``,
  or of such tuples (a matrix, row by row);
* another record (a nested ``NamedTuple``).

Records are values (no arrays): numba passes them by value and reads each
field by name, so nothing can be read out of bounds, and a record can be
pickled, hashed and compared. :func:`check_record` checks a record against
its annotations (types, lengths, finite numbers) before it reaches compiled
code, naming the offending field.
"""

from __future__ import annotations

import functools
import math
import typing
from collections.abc import Callable
from typing import Any

from quadctl.errors import ConfigError

#: Three floats, e.g. one value per axis (roll, pitch, yaw) or per inertial axis (X, Y, Z).
Vec3 = tuple[float, float, float]
#: Four floats, one per input (U1, U2, U3, U4).
Vec4 = tuple[float, float, float, float]
#: Six floats, e.g. one per attitude state (phi, theta, psi, p, q, r).
Vec6 = tuple[float, float, float, float, float, float]


def _is_record_type(tp: Any) -> bool:
    return isinstance(tp, type) and issubclass(tp, tuple) and hasattr(tp, "_fields")


def _check_scalar(value: Any, tp: type, where: str, finite: bool) -> None:
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected True or False, got {value!r}")
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
    elif tp is float:
        if type(value) is not float:
            raise ConfigError(f"{where}: expected a Python float, got {value!r} ({type(value).__name__})")
        if finite and not math.isfinite(value):
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
    else:
        raise TypeError(f"{where}: unsupported record field type {tp!r}")


@functools.cache
def _field_types(cls: type) -> tuple[tuple[str, Any], ...]:
    """(name, annotation) of each field of the record class ``cls``, resolved once per class."""
    hints = typing.get_type_hints(cls)
    return tuple((name, hints[name]) for name in cls._fields)


def _check(value: Any, tp: Any, where: str, finite: bool) -> None:
    if _is_record_type(tp):
        if not isinstance(value, tp):
            raise ConfigError(f"{where}: expected a {tp.__name__} record, got {type(value).__name__}")
        check_record(value, where, finite)
    elif typing.get_origin(tp) is tuple:
        items = typing.get_args(tp)
        if not isinstance(value, tuple) or len(value) != len(items):
            raise ConfigError(f"{where}: expected a tuple of {len(items)}, got {value!r}")
        for i, (v, t) in enumerate(zip(value, items)):
            _check(v, t, f"{where}[{i}]", finite)
    else:
        _check_scalar(value, tp, where, finite)


_PREDICATES: dict[tuple[object, bool], Callable[[object], bool]] = {}


def _valid(tp: object, finite: bool) -> Callable[[object], bool]:
    """A predicate: whether a value is what the annotation ``tp`` declares (built once per annotation)."""
    key = (tp, finite)
    if key not in _PREDICATES:
        _PREDICATES[key] = _predicate(tp, finite)
    return _PREDICATES[key]


def _predicate(tp: object, finite: bool) -> Callable[[object], bool]:
    if _is_record_type(tp):
        cls = typing.cast(type, tp)
        fields = tuple((name, _valid(t, finite)) for name, t in _field_types(cls))
        return lambda v: isinstance(v, cls) and all(ok(getattr(v, name)) for name, ok in fields)
    if typing.get_origin(tp) is tuple:
        items = tuple(_valid(t, finite) for t in typing.get_args(tp))
        return lambda v: isinstance(v, tuple) and len(v) == len(items) and all(map(lambda ok, x: ok(x), items, v))
    if tp is bool:
        return lambda v: isinstance(v, bool)
    if tp is int:
        return lambda v: isinstance(v, int) and not isinstance(v, bool)
    if tp is float:
        return (lambda v: type(v) is float and math.isfinite(v)) if finite else (lambda v: type(v) is float)
    return lambda _: False  # an unsupported annotation: the full check below says so


def check_record(record: Any, where: str = "", finite: bool = False) -> None:
    """Check every field of a parameter record against its annotation (recursively).

    ``where`` prefixes the field names in messages (e.g. ``"pid"``);
    ``finite`` also requires every float to be finite (some records carry
    +-inf on purpose, e.g. unbounded saturation). Raises
    :class:`~quadctl.errors.ConfigError` naming the first offending field.
    (A record that passes costs one call of a predicate built once per record
    class; the field-by-field walk that names the offending field runs only
    for one that fails: a flight's record checks in 20 us, not 250.)
    """
    cls = type(record)
    if not _is_record_type(cls):
        raise ConfigError(f"{where or 'record'}: expected a NamedTuple parameter record, got {cls.__name__}")
    if _valid(cls, finite)(record):
        return
    prefix = f"{where}." if where else ""
    for name, tp in _field_types(cls):
        _check(getattr(record, name), tp, prefix + name, finite)


def as_floats(values: Any) -> tuple[float, ...]:
    """A sequence of numbers as a tuple of Python floats (for record fields)."""
    return tuple(float(v) for v in values)


__all__ = ["Vec3", "Vec4", "Vec6", "as_floats", "check_record"]
