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

# Where each part of a flight's ``sensed`` array starts (compile-time constants of the stage).
_STARTED, _COUNTDOWN, _V_PREV, _Q_HAT, _B_HAT, _GYRO_BIAS, _ACCEL_BIAS = 0, 1, 2, 5, 9, 12, 15
_GYRO, _ACCEL, _HEADING, _ERROR2, _ERROR_MAX, _COUNT = 18, 21, 24, 25, 28, 31
SENSED_SIZE = 32

#: The parts of a flight's ``sensed`` array: started flag, steps to the next IMU sample, the previous
#: velocity (m/s), the estimate q_hat, the bias estimate b_hat (rad/s), the true gyro and accelerometer
#: biases, the held gyro (rad/s) and accelerometer (m/s^2) readings and heading (rad), the sums of squared
#: angle errors (rad^2), the largest |errors| (rad), the steps counted.
SENSED: dict[str, slice] = {
    "started": slice(_STARTED, _STARTED + 1), "countdown": slice(_COUNTDOWN, _COUNTDOWN + 1),
    "v_prev": slice(_V_PREV, _V_PREV + 3), "q_hat": slice(_Q_HAT, _Q_HAT + 4), "b_hat": slice(_B_HAT, _B_HAT + 3),
    "gyro_bias": slice(_GYRO_BIAS, _GYRO_BIAS + 3), "accel_bias": slice(_ACCEL_BIAS, _ACCEL_BIAS + 3),
    "gyro": slice(_GYRO, _GYRO + 3), "accel": slice(_ACCEL, _ACCEL + 3), "heading": slice(_HEADING, _HEADING + 1),
    "error2": slice(_ERROR2, _ERROR2 + 3), "error_max": slice(_ERROR_MAX, _ERROR_MAX + 3),
    "n": slice(_COUNT, _COUNT + 1),
}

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
    draw_biases(p.imu, s[_GYRO_BIAS:_GYRO_BIAS + 3], s[_ACCEL_BIAS:_ACCEL_BIAS + 3], rng)
    q = from_euler(x[6], x[7], x[8])
    for i in range(4):
        s[_Q_HAT + i] = q[i]
    for i in range(3):
        s[_V_PREV + i] = x[3 + i]
        s[_B_HAT + i] = 0.0
    s[_STARTED] = 1.0
    s[_COUNTDOWN] = 0.0


@register_jitable(inline="always")
def imu_velocity(x, xm, rng, p, s):  # noqa: ANN001, ANN201
    """The IMU and the estimator over step k (module docstring): ``xm`` what the controllers read."""
    if s[_STARTED] == 0.0:
        _start(x, s, p, rng)
    v_prev, q_hat, b_hat, gyro, accel = (s[_V_PREV:_V_PREV + 3], s[_Q_HAT:_Q_HAT + 4], s[_B_HAT:_B_HAT + 3],
                                         s[_GYRO:_GYRO + 3], s[_ACCEL:_ACCEL + 3])
    if s[_COUNTDOWN] == 0.0:
        s[_HEADING] = sample(x, v_prev, s[_GYRO_BIAS:_GYRO_BIAS + 3], s[_ACCEL_BIAS:_ACCEL_BIAS + 3], gyro, accel,
                             p.imu, rng)
        aided = p.estimator.aiding / p.imu.dt  # 0: gravity alone, else the measured velocity's acceleration
        reference = ((x[3] - v_prev[0]) * aided, (x[4] - v_prev[1]) * aided,
                     (x[5] - v_prev[2]) * aided - p.imu.gravity)
        mahony_update(q_hat, b_hat, gyro, accel, reference, s[_HEADING], p.imu.period, p.estimator)
        s[_COUNTDOWN] = float(p.imu.period_steps)
    s[_COUNTDOWN] -= 1.0
    for i in range(3):
        v_prev[i] = x[3 + i]
    angles = to_euler(q_hat[0], q_hat[1], q_hat[2], q_hat[3])
    for i in range(6):
        xm[i] = x[i]
    for i in range(3):
        xm[6 + i] = angles[i]
        xm[9 + i] = gyro[i] - b_hat[i]
        e = wrap(angles[i] - x[6 + i])
        s[_ERROR2 + i] += e * e
        s[_ERROR_MAX + i] = max(s[_ERROR_MAX + i], abs(e))
    s[_COUNT] += 1.0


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
        log[row, w + 6 + i] = s[_B_HAT + i]
        log[row, w + 9 + i] = s[_GYRO_BIAS + i]


__all__ = ["ESTIMATE_COLUMNS", "ESTIMATE_WIDTH", "SENSED", "SENSED_SIZE", "SensorParams", "estimate_held",
           "imu_velocity", "record_estimate", "sensed_state", "sensor_params"]
