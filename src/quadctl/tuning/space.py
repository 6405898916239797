"""The search space of a tuning: which config fields an optimizer may move, within which bounds.

A controller's config dataclass declares a field tunable with
``param(..., tune=Tune(low, high, scale))``. A scalar field is one
dimension; a per-axis tuple is one dimension per axis *group* -- by default
roll and pitch share a value and yaw has its own (:data:`ROLL_PITCH_YAW`),
since the vehicle is symmetric in roll and pitch and its yaw is a different
plant (a moment input, a different inertia). ``sign = -1`` tunes a negative
gain (FL's D) by its magnitude, so that a log scale can be used on it.

The optimizer works in the unit cube: coordinate z in [0, 1] of a dimension
is the value ``low + z (high - low)`` (linear) or ``low (high/low)^z`` (log),
times the sign. :class:`SearchSpace` maps points of the cube to controller
config dicts (:meth:`SearchSpace.values`) and back (:meth:`SearchSpace.encode`).

This module imports nothing heavy: the controllers import :class:`Tune` from it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from quadctl.errors import ConfigError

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


@dataclass(frozen=True)
class SearchSpace:
    """The dimensions an optimizer moves for one controller (a subset of its declared ones)."""

    controller: str
    dimensions: tuple[Dimension, ...]

    @property
    def names(self) -> list[str]:
        """The dimensions' names, in order."""
        return [d.name for d in self.dimensions]

    def values(self, z: Sequence[float], base: Mapping[str, Any]) -> dict[str, Any]:
        """The controller config (a dict) at cube point ``z``: ``base`` with each dimension's field set."""
        out = {k: list(v) if isinstance(v, (tuple, list)) else v for k, v in base.items()}
        for zi, d in zip(z, self.dimensions, strict=True):
            v = d.tune.value(zi)
            if d.group is None:
                out[d.field] = v
            else:
                for i in d.group.indices:
                    out[d.field][i] = v
        return out

    def encode(self, config: Mapping[str, Any]) -> list[float]:
        """The cube point of a config dict (a group takes the mean coordinate of its entries)."""
        z = []
        for d in self.dimensions:
            if d.group is None:
                z.append(d.tune.coordinate(config[d.field]))
            else:
                cs = [d.tune.coordinate(config[d.field][i]) for i in d.group.indices]
                z.append(sum(cs) / len(cs))
        return z


def _bounded(d: Dimension, bounds: Mapping[str, Any], where: str) -> Dimension:
    """``d`` with its [low, high] from ``bounds`` (by its name, else its field's), checked."""
    label = d.name if d.name in bounds else d.field
    override = bounds.get(label)
    if override is None:
        return d
    ok = isinstance(override, (list, tuple)) and len(override) == 2 and all(
        isinstance(b, (int, float)) and not isinstance(b, bool) for b in override)
    if not ok:
        raise ConfigError(f"{where}.bounds.{label}: expected [low, high], got {override!r}")
    tune = dataclasses.replace(d.tune, low=float(override[0]), high=float(override[1]))
    tune.check(f"{where}.bounds.{label}")
    return Dimension(d.field, d.group, tune)


def search_space(controller: str, config_cls: type, names: Sequence[str] | None = None,
                 bounds: Mapping[str, Sequence[float]] | None = None, where: str = "") -> SearchSpace:
    """The search space of ``controller``: the dimensions ``names`` (default every declared one).

    A name is a field (all its groups) or ``field.group``; ``bounds`` overrides
    a dimension's [low, high] (by the same names; for a negative gain, of its
    magnitude). ConfigError naming ``where.parameters`` or ``where.bounds.NAME``
    for an unknown name, reversed bounds or a log-scale bound <= 0.
    """
    declared = dimensions_of(config_cls)
    if not declared:
        raise ConfigError(f"{where}: controller {controller!r} declares no tunable parameter "
                          "(param(..., tune=Tune(low, high)) on its Config fields)")
    bounds = dict(bounds or {})
    known = {d.name for d in declared} | {d.field for d in declared}
    for key in [*(names or ()), *bounds]:
        if key not in known:
            raise ConfigError(f"{where}: unknown tunable parameter {key!r} of {controller}; "
                              f"allowed: {', '.join(sorted(known))}")
    chosen = [d for d in declared if names is None or d.name in names or d.field in names]
    return SearchSpace(controller, tuple(_bounded(d, bounds, where) for d in chosen))


__all__ = [
    "ROLL_PITCH_YAW",
    "SCALES",
    "Dimension",
    "Group",
    "SearchSpace",
    "Tune",
    "describe_tunable",
    "dimensions_of",
    "search_space",
    "tunable_fields",
]
