"""Metrics of an attitude estimator in the loop (flights with an IMU, :mod:`quadctl.sensors`).

The sensors stage (:mod:`quadctl.sensors.stage`) accumulates, at every step k of a flight, the error
of the estimated angles against the true ones, e = wrap(angle_hat - angle) per axis (rad, wrapped into
[-pi, pi)), into its ``sensed`` array: the sums of e^2 and the largest |e|. These metrics are computed
from that array. A flight without an IMU has none of them: its metric table, its result row and a
campaign's schema stay the flight table's (:data:`quadctl.metrics.flight.FLIGHT_METRICS`).
"""

from __future__ import annotations

import math

import numpy as np

from quadctl.metrics.table import Metric, MetricTable, rms
from quadctl.sensors.stage import SENSED

_AXES = ("roll", "pitch", "yaw")
_SOURCE = "estimated against true {} angle, wrapped"
_WINDOW = "steps (the estimate the step's controllers saw)"


def _sums(s: np.ndarray, name: str) -> np.ndarray:
    return s[SENSED[name]]


def _count(s: np.ndarray) -> float:
    return float(_sums(s, "n")[0])


def _axis(i: int) -> tuple[Metric, ...]:
    axis = _AXES[i]
    return (
        Metric(f"estimate_error_rms_{axis}_deg", "deg", f"RMS error of the estimated {axis} angle",
               _SOURCE.format(axis), _WINDOW, lambda s: math.degrees(rms(_sums(s, "error2")[i], _count(s)))),
        Metric(f"estimate_error_max_{axis}_deg", "deg", f"largest |error| of the estimated {axis} angle",
               _SOURCE.format(axis), _WINDOW,
               lambda s: math.degrees(_sums(s, "error_max")[i]) if _count(s) > 0 else math.nan),
    )


#: The estimator's metrics, in the order of result rows (after the flight table's).
ESTIMATOR_METRICS = MetricTable(
    "Attitude estimator (flights with an IMU)",
    (
        Metric("estimate_error_rms_deg", "deg", "RMS of the estimated attitude's error |(e_phi, e_theta, e_psi)|",
               _SOURCE.format("roll, pitch and yaw"), _WINDOW,
               lambda s: math.degrees(rms(float(np.sum(_sums(s, "error2"))), _count(s)))),
        Metric("estimate_error_max_deg", "deg", "largest error of an estimated angle (roll, pitch or yaw)",
               _SOURCE.format("roll, pitch and yaw"), _WINDOW,
               lambda s: math.degrees(float(np.max(_sums(s, "error_max")))) if _count(s) > 0 else math.nan),
        *(m for i in range(3) for m in _axis(i)),
    ),
)


__all__ = ["ESTIMATOR_METRICS"]
