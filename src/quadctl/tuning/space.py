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

The declarations themselves (:class:`~quadctl.config.Tune`, its groups, the dimensions a config
class declares) stand with the config fields in :mod:`quadctl.config`, below the controllers; this
module is the optimizer's side.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from quadctl.config import Dimension, dimensions_of
from quadctl.errors import ConfigError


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


__all__ = ["SearchSpace", "search_space"]
