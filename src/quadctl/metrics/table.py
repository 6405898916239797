"""The declaration of a metric, and tables of them.

Every number quadctl reports about a flight is declared once, as a
:class:`Metric`: its name, unit, one line of meaning, the signal it is
computed from and over which window, and the function that computes it
from the accumulators the simulators' compiled loops fill in flight (the
same loop for a single logged run, a study and a campaign row, so every
path gives the same value). Text tables, JSON, CSV and Parquet columns,
summaries and ``docs/metrics.md`` take their names and units from the
tables (:data:`quadctl.metrics.flight.FLIGHT_METRICS`,
:data:`quadctl.metrics.attitude.ATTITUDE_METRICS`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike


@dataclass(frozen=True)
class Metric:
    """One metric: ``value(sums)`` computes it (a float; NaN where undefined) from a flight's accumulators.

    ``source`` names the signal (e.g. "applied input U2: after saturation,
    delay and rotors"), ``window`` the samples or steps it is taken over. ``columns``, if given, computes it
    for many flights at once, bit for bit as ``value`` for each (tested): from their accumulators as columns,
    the same record with an array of one entry per flight in place of each number
    (:meth:`MetricTable.compute_columns`).
    """

    name: str
    unit: str
    doc: str
    source: str
    window: str
    value: Callable[[Any], float]
    columns: Callable[[Any], Any] | None = None


class MetricTable:
    """An ordered table of :class:`Metric` declarations, by name."""

    def __init__(self, title: str, metrics: tuple[Metric, ...]) -> None:
        names = [m.name for m in metrics]
        if len(set(names)) != len(names):
            raise ValueError(f"metric names repeat in {title}: {names}")
        self.title = title
        self.metrics = metrics
        self._by_name = {m.name: m for m in metrics}

    def __iter__(self) -> Iterator[Metric]:
        return iter(self.metrics)

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def __getitem__(self, name: str) -> Metric:
        return self._by_name[name]

    @property
    def names(self) -> tuple[str, ...]:
        """The metric names, in table order."""
        return tuple(m.name for m in self.metrics)

    @property
    def units(self) -> dict[str, str]:
        """Metric name -> unit."""
        return {m.name: m.unit for m in self.metrics}

    def compute(self, sums: Any) -> dict[str, float]:
        """Every metric of the table from one flight's accumulators ``sums``."""
        return {m.name: float(m.value(sums)) for m in self.metrics}

    def compute_columns(self, sums: Any, count: int) -> dict[str, np.ndarray]:
        """Every metric of the table for ``count`` flights at once, an array each, from ``sums``, their
        accumulators as columns (:attr:`Metric.columns`); ValueError naming a metric without that form."""
        values: dict[str, np.ndarray] = {}
        for m in self.metrics:
            if m.columns is None:
                raise ValueError(f"metric {m.name} of {self.title} has no columns form")
            with np.errstate(divide="ignore", invalid="ignore"):
                values[m.name] = np.array(np.broadcast_to(m.columns(sums), (count,)), dtype=float)
        return values

    def markdown(self) -> str:
        """The table as a Markdown section (for docs/metrics.md)."""
        lines = [f"## {self.title}", "", "| metric | unit | meaning | computed from | over |", "|---|---|---|---|---|"]
        def cell(text: str) -> str:
            return text.replace("|", "\\|")

        lines += [
            f"| `{m.name}` | {cell(m.unit)} | {cell(m.doc)} | {cell(m.source)} | {cell(m.window)} |"
            for m in self.metrics
        ]
        return "\n".join(lines)


def run_cost_metrics(what: str) -> tuple[Metric, ...]:
    """The metrics every table ends with: the controller's unconverged solves and the run's times.

    ``what`` names the run ("flight", "run"); the accumulator record must carry
    ``unconverged_solves``, ``sim_wall_time_s`` and ``setup_time_s``.
    """
    return (
        Metric("unconverged_solves", "-", "controller optimisation solves that did not converge (MPC)",
               "the attitude controller's solver statistics", what, lambda f: float(f.unconverged_solves),
               lambda f: f.unconverged_solves),
        Metric("sim_wall_time_s", "s", f"wall time of the {what} itself (the compiled loop; in a batch, its own "
               "call of the loop)", "clock", what, lambda f: f.sim_wall_time_s, lambda f: f.sim_wall_time_s),
        Metric("setup_time_s", "s", f"one-off costs before the {what}: building the controller, loading or "
               "compiling the loop (in a batch, the batch's share)", "clock", f"before the {what}",
               lambda f: f.setup_time_s, lambda f: f.setup_time_s),
    )


def json_value(v: float) -> float | None:
    """A metric value for JSON: None where it is undefined (NaN)."""
    return None if not math.isfinite(v) else v


def json_metrics(values: Mapping[str, float]) -> dict[str, float | None]:
    """A dict of metric values for JSON (NaN and infinities as null)."""
    return {k: json_value(v) for k, v in values.items()}


def rms(total: float, n: float) -> float:
    """sqrt(total / n), NaN for n = 0."""
    return math.sqrt(total / n) if n > 0 else math.nan


def rms_columns(total: ArrayLike, n: ArrayLike) -> np.ndarray:
    """:func:`rms` of each entry of the arrays ``total`` and ``n`` (under ``np.errstate`` of
    :meth:`MetricTable.compute_columns`)."""
    total, n = np.asarray(total, dtype=float), np.asarray(n, dtype=float)
    return np.where(n > 0, np.sqrt(total / n), math.nan)


def where_flown(n: ArrayLike, value: ArrayLike, otherwise: float = math.nan) -> np.ndarray:
    """``value`` where ``n`` > 0, else ``otherwise``, entry by entry: a metric's columns form."""
    return np.where(np.asarray(n) > 0, value, otherwise)


__all__ = ["Metric", "MetricTable", "json_metrics", "json_value", "rms", "rms_columns", "run_cost_metrics",
           "where_flown"]
