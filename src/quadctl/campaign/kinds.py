"""The kinds of campaign (``campaign.kind``): what each run flies, and the columns of its result row.

* ``"track"`` (the default): the closed loop of Section 3.2, outer velocity loop around the
  attitude controller along a trajectory (:mod:`quadctl.campaign.runs`, flown by
  :func:`quadctl.sim.batch.simulate_batch`); a row's metrics are the flight table,
  :data:`quadctl.metrics.flight.FLIGHT_METRICS` (:data:`quadctl.sim.spec.RESULT_COLUMNS`).
* ``"attitude"``: the attitude loop of Section 3.1 from an initial attitude state, tracking an
  attitude reference and rejecting a body torque (:mod:`quadctl.campaign.attitude`, flown by
  :func:`quadctl.sim.attitude.simulate_attitude`); a row's metrics are the attitude study's table,
  :data:`quadctl.metrics.attitude.ATTITUDE_METRICS`, then the reference-tracking metrics,
  :data:`quadctl.metrics.tracking.TRACKING_METRICS`.

Every row starts with the outcome (:data:`quadctl.sim.spec.OUTCOME_COLUMNS`). A metric both kinds
have (``t_end``, ``max_tilt_deg``, the peaks of U2..U4, ...) has the same unit in both tables (checked
here), so one map of units, :data:`RESULT_UNITS`, serves the summaries of either kind.
"""

from __future__ import annotations

from quadctl.metrics.attitude import ATTITUDE_METRICS
from quadctl.metrics.estimation import ESTIMATOR_METRICS
from quadctl.metrics.flight import FLIGHT_METRICS
from quadctl.metrics.table import Metric
from quadctl.metrics.tracking import TRACKING_METRICS
from quadctl.sim.spec import OUTCOME_COLUMNS, RESULT_COLUMNS

#: The campaign kinds, the default first.
KINDS: tuple[str, ...] = ("track", "attitude")
DEFAULT_KIND = KINDS[0]

#: The result columns of each kind's rows (after the identifiers and the sampled parameters).
KIND_COLUMNS: dict[str, tuple[str, ...]] = {
    "track": RESULT_COLUMNS,
    "attitude": (*OUTCOME_COLUMNS, *ATTITUDE_METRICS.names, *TRACKING_METRICS.names),
}

#: The default of ``campaign.metrics`` for each kind: what the summaries tabulate and plot.
KIND_METRICS: dict[str, tuple[str, ...]] = {
    "track": ("velocity_rms", "position_error_rms", "position_error_max", "attitude_error_rms_deg", "max_tilt_deg",
              "saturated_fraction"),
    "attitude": ("L2_x", "L2_u", "rms_error", "max_tilt_deg", "saturated_fraction"),
}


def _units() -> dict[str, str]:
    units: dict[str, str] = {}
    for table in (FLIGHT_METRICS, ATTITUDE_METRICS, TRACKING_METRICS, ESTIMATOR_METRICS):
        for name, unit in table.units.items():
            if units.setdefault(name, unit) != unit:
                raise ValueError(f"metric {name!r} has the unit {units[name]!r} in one table and {unit!r} in another")
    return units


#: The unit of every numeric result column of any kind, from the metric tables.
RESULT_UNITS: dict[str, str] = _units()


def metric_of(kind: str, name: str) -> Metric:
    """The declared metric ``name`` of a ``kind`` campaign's rows (its unit and meaning): the flight table's for
    a track campaign, the attitude study's or the tracking table's for an attitude one; KeyError for another."""
    tables = (FLIGHT_METRICS,) if kind == "track" else (ATTITUDE_METRICS, TRACKING_METRICS)
    for table in tables:
        if name in table.names:
            return table[name]
    raise KeyError(name)


def numeric_results(kind: str) -> tuple[str, ...]:
    """The numeric result columns of ``kind``'s rows: the allowed values of its ``campaign.metrics``."""
    return tuple(c for c in KIND_COLUMNS[kind] if c not in OUTCOME_COLUMNS)


__all__ = ["DEFAULT_KIND", "KINDS", "KIND_COLUMNS", "KIND_METRICS", "RESULT_UNITS", "metric_of", "numeric_results"]
