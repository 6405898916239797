"""Metrics of an attitude reference tracked (:class:`quadctl.references.AttitudeReference`): the table.

:func:`quadctl.references.tracking_metrics` measures them from a logged attitude flight (the angles at
the samples): the RMS error of the reference's axis, a step's rise time, overshoot and settling time,
a sine's gain and phase lag; each is defined for one kind of reference only. :data:`TRACKING_METRICS`
declares them (``quadctl attitude`` with a ``[reference]`` prints them, an attitude campaign's rows
carry them); its ``value`` functions read the dict that function returns, NaN where it has no entry
(a metric of another kind of reference, or no moving reference at all).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

from quadctl.metrics.table import Metric, MetricTable

_AXIS = "angle of the reference's axis - its reference"


def _entry(name: str) -> Callable[[Mapping[str, float]], float]:
    return lambda measured: measured.get(name, math.nan)


#: The reference-tracking metrics, in output order.
TRACKING_METRICS = MetricTable(
    "Reference tracking (quadctl attitude with a [reference], attitude campaigns)",
    (
        Metric("rms_error", "rad", "RMS tracking error of the reference's axis (any moving reference)", _AXIS,
               "samples from the reference's start", _entry("rms_error")),
        Metric("rise_time_s", "s", "step: time from 10 % to 90 % of the step", "the axis's angle / the step",
               "samples from the step", _entry("rise_time_s")),
        Metric("overshoot_pct", "%", "step: largest excursion past the step, in % of the step",
               "the axis's angle / the step", "samples from the step", _entry("overshoot_pct")),
        Metric("settling_time_s", "s", "step: time from the step after which the angle stays within 2 % of it "
               "(NaN: not settled)", "the axis's angle / the step", "samples from the step",
               _entry("settling_time_s")),
        Metric("gain", "-", "sine: amplitude of the response at the sine's frequency / the sine's",
               "the axis's angle / the amplitude (least-squares fit)", "the last whole periods (1 or 2)",
               _entry("gain")),
        Metric("phase_lag_deg", "deg", "sine: phase lag of the response at the sine's frequency",
               "the axis's angle (least-squares fit)", "the last whole periods (1 or 2)", _entry("phase_lag_deg")),
    ),
)

__all__ = ["TRACKING_METRICS"]
