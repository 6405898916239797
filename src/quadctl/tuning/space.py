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

On a tracking evaluation (the whole control stack flies a trajectory) a controller that flies under
the paper's outer loop brings that loop's gains as dimensions too, named ``outer_loop.FIELD.GROUP``
(e.g. ``outer_loop.kp.xy``); their values go to the candidate config's ``outer_loop`` table, so that
the paper's stack and a position stack (SE(3), whose position gains are its own fields) are tuned
over the same loops.

The declarations themselves (:class:`~quadctl.config.Tune`, its groups, the dimensions a config
class declares) stand with the config fields in :mod:`quadctl.config`, below the controllers; this
module is the optimizer's side.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from quadctl.config import Dimension, dimensions_of
from quadctl.errors import ConfigError

if TYPE_CHECKING:
    from quadctl.outer_loop import OuterLoopConfig

#: The key of the paper's outer loop's config inside a candidate's config (a tracking evaluation).
OUTER_LOOP = "outer_loop"


def split_outer_loop(config: Mapping[str, Any]) -> tuple[dict[str, Any], OuterLoopConfig | None]:
    """A candidate's config without its ``outer_loop`` table, and that table as the outer loop's config (None
    when the candidate has none: an attitude evaluation, a position stack)."""
    from quadctl.config import from_dict
    from quadctl.outer_loop import OuterLoopConfig

    rest = dict(config)
    outer = rest.pop(OUTER_LOOP, None)
    return rest, None if outer is None else from_dict(OuterLoopConfig, outer, where=OUTER_LOOP)


def _copy(value: Any) -> Any:
    """A config value with its lists (and a nested table's lists) copied."""
    if isinstance(value, Mapping):
        return {k: _copy(v) for k, v in value.items()}
    return list(value) if isinstance(value, (tuple, list)) else value


def _home(config: dict[str, Any], field: str) -> tuple[dict[str, Any], str]:
    """The table of ``config`` a dimension's ``field`` lives in, and the field's name there."""
    table, _, name = field.rpartition(".")
    return (config[table] if table else config), name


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
        out: dict[str, Any] = _copy(base)
        for zi, d in zip(z, self.dimensions, strict=True):
            v = d.tune.value(zi)
            table, name = _home(out, d.field)
            if d.group is None:
                table[name] = v
            else:
                for i in d.group.indices:
                    table[name][i] = v
        return out

    def encode(self, config: Mapping[str, Any]) -> list[float]:
        """The cube point of a config dict (a group takes the mean coordinate of its entries)."""
        z = []
        for d in self.dimensions:
            table, name = _home(dict(config), d.field)
            if d.group is None:
                z.append(d.tune.coordinate(table[name]))
            else:
                cs = [d.tune.coordinate(table[name][i]) for i in d.group.indices]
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
                 bounds: Mapping[str, Sequence[float]] | None = None, where: str = "", study: str = "attitude",
                 outer: type | None = None) -> SearchSpace:
    """The search space of ``controller`` on the evaluation ``study``: the dimensions ``names`` (default every
    one declared for that study), then those of the outer loop's config class ``outer`` (a controller flown
    under the paper's outer loop on a tracking evaluation), as ``outer_loop.FIELD``.

    A name is a field (all its groups) or ``field.group``; ``bounds`` overrides
    a dimension's [low, high] (by the same names; for a negative gain, of its
    magnitude). ConfigError naming ``where.parameters`` or ``where.bounds.NAME``
    for an unknown name, reversed bounds or a log-scale bound <= 0.
    """
    declared = dimensions_of(config_cls, study)
    if outer is not None:
        declared += [Dimension(f"{OUTER_LOOP}.{d.field}", d.group, d.tune) for d in dimensions_of(outer, study)]
    if not declared:
        raise ConfigError(f"{where}: controller {controller!r} declares no parameter tunable on a {study} "
                          "evaluation (param(..., tune=Tune(low, high)) on its Config fields)")
    bounds = dict(bounds or {})
    known = {d.name for d in declared} | {d.field for d in declared}
    for key in [*(names or ()), *bounds]:
        if key not in known:
            hint = (" (the outer loop's gains are tuned on a tracking evaluation, [evaluation] kind = 'track', "
                    "of a controller flown under it)" if key.startswith(f"{OUTER_LOOP}.") else "")
            raise ConfigError(f"{where}: unknown tunable parameter {key!r} of {controller}; "
                              f"allowed: {', '.join(sorted(known))}{hint}")
    chosen = [d for d in declared if names is None or d.name in names or d.field in names]
    return SearchSpace(controller, tuple(_bounded(d, bounds, where) for d in chosen))


__all__ = ["OUTER_LOOP", "SearchSpace", "search_space", "split_outer_loop"]
