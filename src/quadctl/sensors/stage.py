"""The sensors stage of an IMU and an attitude estimator (:mod:`quadctl.sim.pipeline`'s ``sensors`` slot).

Every step k (state at t_k), before the outer loop, :func:`imu_velocity`:

1. at a flight's first step draws the IMU's initial biases from the run's generator and aligns the
   estimate with the initial attitude (a filter started at rest on the ground), its bias estimate zero;
2. every ``period_steps`` steps (from k = 0) samples the IMU (:func:`quadctl.sensors.imu.sample`) and
   advances the Mahony filter (:func:`quadctl.sensors.estimators.mahony_update`) over one period; between
   samples the readings are held;
3. writes what the controllers measure, ``xm``: the true position and velocity (the outer loop's
   measurement is unchanged: this stage does not combine with ``sensor_noise``), the estimated angles
   (phi, theta, psi) of q_hat, and the rates the gyroscope reads less the bias estimate;
4. accumulates the estimate's error against the true angles (wrapped), for the estimator's metrics
   (:data:`quadctl.metrics.estimation.ESTIMATOR_METRICS`).

:func:`record_estimate` logs, after the flight log's columns, the estimated attitude state, the bias
estimate and the true gyro bias (:data:`ESTIMATE_COLUMNS`). All of it lives in the flight's own array
``sensed`` of :class:`~quadctl.sim.stages.LoopState` (layout :data:`SENSED`), made per flight, so a
batch's runs share nothing but their read-only records.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba.extending import register_jitable

from quadctl.plants.quaternion import from_euler, to_euler
from quadctl.sensors.estimators import Estimator, EstimatorParams, estimator_params, mahony_update, wrap
from quadctl.sensors.imu import Imu, ImuParams, draw_biases, imu_params, sample

#: The slices of a flight's ``sensed`` array: started flag, steps to the next IMU sample, the previous
#: velocity (m/s), the estimate q_hat, the bias estimate b_hat (rad/s), the true gyro and accelerometer
#: biases, the held gyro (rad/s) and accelerometer (m/s^2) readings and heading (rad), the sums of squared
#: angle errors (rad^2), the largest |errors| (rad), the steps counted.
SENSED: dict[str, slice] = {
    "started": slice(0, 1), "countdown": slice(1, 2), "v_prev": slice(2, 5), "q_hat": slice(5, 9),
    "b_hat": slice(9, 12), "gyro_bias": slice(12, 15), "accel_bias": slice(15, 18), "gyro": slice(18, 21),
    "accel": slice(21, 24), "heading": slice(24, 25), "error2": slice(25, 28), "error_max": slice(28, 31),
    "n": slice(31, 32),
}
SENSED_SIZE = 32

#: The log columns an IMU flight adds after :data:`~quadctl.sim.flight_params.LOG_COLUMNS` (offsets from
#: its width): the estimated angles and rates the controller sees, the bias estimate, the true gyro bias.
ESTIMATE_COLUMNS: dict[str, slice] = {"x_hat": slice(0, 6), "gyro_bias_hat": slice(6, 9), "gyro_bias": slice(9, 12)}
ESTIMATE_WIDTH = 12


class SensorParams(NamedTuple):
    """The stage's record: the IMU's, the estimator's and the log's width without the estimate's columns."""

    imu: ImuParams
    estimator: EstimatorParams
    log_width: int


def sensor_params(imu: Imu, estimator: Estimator, dt: float, gravity: float, log_width: int) -> SensorParams:
    """The :class:`SensorParams` of a flight of step dt (s) under gravity g (m/s^2) with ``imu`` and
    ``estimator``, whose log has ``log_width`` columns before the estimate's."""
    return SensorParams(imu_params(imu, dt, gravity), estimator_params(estimator), int(log_width))


def sensed_state() -> np.ndarray:
    """A flight's ``sensed`` array before its first step (the stage starts it there)."""
    return np.zeros(SENSED_SIZE)


@register_jitable
def _start(x, s, p, rng):  # noqa: ANN001, ANN202
    """The first step: the biases drawn, q_hat the attitude of x, b_hat zero, the first sample due now."""
    draw_biases(p.imu, s[12:15], s[15:18], rng)
    q = from_euler(x[6], x[7], x[8])
    for i in range(4):
        s[5 + i] = q[i]
    for i in range(3):
        s[2 + i] = x[3 + i]
        s[9 + i] = 0.0
    s[0] = 1.0
    s[1] = 0.0


@register_jitable(inline="always")
def imu_velocity(x, xm, rng, p, s):  # noqa: ANN001, ANN201
    """The IMU and the estimator over step k (module docstring): ``xm`` what the controllers read."""
    if s[0] == 0.0:
        _start(x, s, p, rng)
    if s[1] == 0.0:
        s[24] = sample(x, s[2:5], s[12:15], s[15:18], s[18:21], s[21:24], p.imu, rng)
        aided = p.estimator.aiding / p.imu.dt  # 0: gravity alone, else the measured velocity's acceleration
        reference = ((x[3] - s[2]) * aided, (x[4] - s[3]) * aided, (x[5] - s[4]) * aided - p.imu.gravity)
        mahony_update(s[5:9], s[9:12], s[18:21], s[21:24], reference, s[24], p.imu.period, p.estimator)
        s[1] = float(p.imu.period_steps)
    s[1] -= 1.0
    for i in range(3):
        s[2 + i] = x[3 + i]
    angles = to_euler(s[5], s[6], s[7], s[8])
    for i in range(6):
        xm[i] = x[i]
    for i in range(3):
        xm[6 + i] = angles[i]
        xm[9 + i] = s[18 + i] - s[9 + i]
        e = wrap(angles[i] - x[6 + i])
        s[25 + i] += e * e
        s[28 + i] = max(s[28 + i], abs(e))
    s[31] += 1.0


@register_jitable(inline="always")
def estimate_held(x, xm, rng, p, s):  # noqa: ANN001, ANN201, ARG001
    """The attitude controller reads the estimate :func:`imu_velocity` wrote this step."""


@register_jitable(inline="always")
def record_estimate(log, k, xm, p, s):  # noqa: ANN001, ANN201
    """Log, after the flight log's columns, the estimated angles and rates, b_hat and the true gyro bias of
    step k (:data:`ESTIMATE_COLUMNS`; a log without those columns, a sink, gets none)."""
    if log.shape[1] < p.log_width + ESTIMATE_WIDTH:
        return
    row = min(k, log.shape[0] - 1)
    w = p.log_width
    for i in range(6):
        log[row, w + i] = xm[6 + i]
    for i in range(3):
        log[row, w + 6 + i] = s[9 + i]
        log[row, w + 9 + i] = s[12 + i]


__all__ = ["ESTIMATE_COLUMNS", "ESTIMATE_WIDTH", "SENSED", "SENSED_SIZE", "SensorParams", "estimate_held",
           "imu_velocity", "record_estimate", "sensed_state", "sensor_params"]
