"""Metrics, computed outside the controllers, each declared once (name, unit, meaning, source, window).

* :mod:`quadctl.metrics.table`: the :class:`~quadctl.metrics.table.Metric` declaration;
* :mod:`quadctl.metrics.flight`: the closed-loop flight (track, paper closed loop, campaign rows);
* :mod:`quadctl.metrics.attitude`: the attitude study (Table 3, step metrics);
* :mod:`quadctl.metrics.tracking`: an attitude reference tracked (from the logged flight);
* :mod:`quadctl.metrics.timing`: the controllers' compute time per call.

The simulators' compiled loops accumulate every metric in flight with the
stages of these modules, so a single logged run, a study and a campaign row
are measured by the same code. ``quadctl metrics`` prints the tables;
``docs/metrics.md`` is generated from them.
"""

from __future__ import annotations

from quadctl.metrics.attitude import ATTITUDE_METRICS
from quadctl.metrics.flight import FLIGHT_METRICS
from quadctl.metrics.table import Metric, MetricTable, json_metrics
from quadctl.metrics.timing import compute_time_stats
from quadctl.metrics.tracking import TRACKING_METRICS

#: Every metric table, for docs and the ``quadctl metrics`` command.
TABLES: tuple[MetricTable, ...] = (ATTITUDE_METRICS, TRACKING_METRICS, FLIGHT_METRICS)


def markdown() -> str:
    """docs/metrics.md: every table, generated (never written by hand)."""
    head = [
        "# Metrics",
        "",
        "Generated from the metric tables of `quadctl.metrics` by `quadctl metrics --markdown`; do not edit.",
        "Every output (text tables, JSON, CSV, Parquet, summaries) takes its names and units from these tables.",
        "Samples are the states at t_k = k dt (k = 0..K, K the steps flown); steps the intervals [t_k, t_k+1)",
        "over which the inputs are held. A failed flight's metrics cover it up to the failure. NaN (null in",
        "JSON, empty in CSV) where a metric is undefined (e.g. an empty window).",
        "",
    ]
    return "\n".join(head + [t.markdown() + "\n" for t in TABLES])


def text() -> str:
    """Every table as ``quadctl metrics`` prints it: each metric's name, unit, meaning, source and window."""
    blocks = []
    for table in TABLES:
        rows = [f"  {m.name:<28} [{m.unit}]  {m.doc}; from {m.source}, over {m.window}" for m in table]
        blocks.append("\n".join([table.title, *rows]) + "\n")
    return "\n".join(blocks)


__all__ = ["ATTITUDE_METRICS", "FLIGHT_METRICS", "Metric", "MetricTable", "TABLES", "TRACKING_METRICS",
           "compute_time_stats", "json_metrics", "markdown", "text"]
