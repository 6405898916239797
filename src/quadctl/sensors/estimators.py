"""The attitude estimator the controller sees: Mahony's nonlinear complementary filter on the quaternion.

R. Mahony, T. Hamel, J.-M. Pflimlin, "Nonlinear complementary filters on the special orthogonal
group", IEEE Trans. Automatic Control 53(5), 1203-1218, 2008 (the "explicit complementary filter
with bias correction", their eqs. 32-34 with vector measurements). The estimate q_hat (scalar first,
body to inertial, :mod:`quadctl.plants.quaternion`) and the gyro-bias estimate b_hat advance at each
IMU sample (period T) from the gyroscope y_g, the accelerometer y_a and the heading y_psi::

    v     = y_a / |y_a|,   v_hat = R(q_hat)^T f / |f|         measured and predicted specific force
                                                          directions in body axes, f = -g e_Z
    w_mes = v x v_hat + k_psi wrap(y_psi - psi_hat) R(q_hat)^T e_Z
    Omega = y_g - b_hat + kp w_mes
    q_hat <- q_hat (x) exp(Omega T / 2)                   exact for Omega held over the sample
    b_hat <- b_hat - ki w_mes T

With ``aiding = "none"`` (Mahony's filter as published) the accelerometer is taken as the direction of
gravity, f = -g e_Z: exact at rest and at constant velocity, wrong by the tilt of the acceleration in a
turn (the filter's low-frequency trust in it pulls the estimate towards the specific force's direction,
which on a quadrotor is near the thrust axis). With ``aiding = "velocity"`` f = a - g e_Z, a the
backward difference of the velocity the outer loop measures (as GPS-aided attitude filters compensate
the centripetal acceleration): the accelerometer's direction is then predicted in a turn too. The gains set
where the filter hands over from the gyroscope (kp, rad/s) and how fast it learns the bias (ki).
Linearised about a constant attitude with an exact accelerometer, a roll or pitch error decays as
exp(-kp t) with ki = 0, and a constant gyro bias b leaves the steady error b / kp; with ki > 0 the
error obeys e'' + kp e' + ki e = 0 and goes to zero. **Yaw** is not observed by the accelerometer: the
heading sensor's term (weight k_psi, ``heading_gain``) corrects it, its error decaying as
exp(-kp k_psi t); with ``heading_gain = 0`` yaw is the gyroscope's integral and drifts with its bias.

Defaults kp = 1 rad/s (the filter trusts the gyroscope above about 0.16 Hz), ki = 0.3 rad/s^2 (the
error's poles at -0.5 +- 0.22j 1/s), k_psi = 1 (yaw corrected as fast as roll and pitch): quadctl's
choice, not values taken from the paper.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from numba.extending import register_jitable

from quadctl.config import param, section
from quadctl.plants.quaternion import kinematics, rotation

#: The accelerometer references of :attr:`Estimator.aiding`, by name -> code (read by the stage).
AIDING_CODES: dict[str, int] = {"none": 0, "velocity": 1}
AIDINGS: tuple[str, ...] = tuple(AIDING_CODES)


@section("estimator")
class Estimator:
    """The gains of the Mahony filter and its accelerometer reference (module docstring)."""

    aiding: str = param(default="none", unit="-", doc="the specific force the accelerometer is compared with: "
                        "'none', gravity alone (Mahony et al.); 'velocity', gravity plus the acceleration of the "
                        "measured velocity", choices=AIDINGS)
    kp: float = param(default=1.0, unit="rad/s", doc="proportional gain on the vector measurements' error: the "
                      "crossover from the gyroscope to the accelerometer", gt=0.0)
    ki: float = param(default=0.3, unit="rad/s^2", doc="integral gain: how fast the gyro bias is learnt; 0: no "
                      "bias estimation", min=0.0)
    heading_gain: float = param(default=1.0, unit="-", doc="weight of the heading sensor's yaw error against the "
                                "accelerometer's; 0: yaw from the gyroscope alone (it drifts)", min=0.0)


class EstimatorParams(NamedTuple):
    """What the compiled filter reads: the aiding's code (:data:`AIDING_CODES`), kp (rad/s), ki (rad/s^2), the
    heading's weight k_psi."""

    aiding: int
    kp: float
    ki: float
    heading_gain: float


def estimator_params(estimator: Estimator) -> EstimatorParams:
    """The :class:`EstimatorParams` of ``estimator``."""
    return EstimatorParams(AIDING_CODES[estimator.aiding], float(estimator.kp), float(estimator.ki),
                           float(estimator.heading_gain))


@register_jitable
def wrap(angle):  # noqa: ANN001, ANN201
    """angle (rad) wrapped into [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@register_jitable
def mahony_update(q, b, gyro, accel, reference, heading, period, p):  # noqa: ANN001, ANN201
    """One sample of the filter: q (4,) and b (3,) advanced in place over ``period`` (s) from the gyroscope
    ``gyro`` (3,) rad/s, the accelerometer ``accel`` (3,) m/s^2, the inertial specific force it is compared
    with, ``reference`` (3,) m/s^2 (-g e_Z, or the aided a - g e_Z), and the heading (rad); ``p`` the
    :class:`EstimatorParams`. A zero accelerometer reading or reference (free fall) corrects nothing."""
    r = rotation(q[0], q[1], q[2], q[3])
    n = math.sqrt(accel[0] * accel[0] + accel[1] * accel[1] + accel[2] * accel[2])
    m = math.sqrt(reference[0] * reference[0] + reference[1] * reference[1] + reference[2] * reference[2])
    e0 = e1 = e2 = 0.0
    if n > 0.0 and m > 0.0:
        v0, v1, v2 = accel[0] / n, accel[1] / n, accel[2] / n
        f0, f1, f2 = reference[0] / m, reference[1] / m, reference[2] / m
        h0 = r[0] * f0 + r[3] * f1 + r[6] * f2  # R^T f
        h1 = r[1] * f0 + r[4] * f1 + r[7] * f2
        h2 = r[2] * f0 + r[5] * f1 + r[8] * f2
        e0, e1, e2 = v1 * h2 - v2 * h1, v2 * h0 - v0 * h2, v0 * h1 - v1 * h0
    yaw = p.heading_gain * wrap(heading - math.atan2(r[3], r[0]))
    e0 += yaw * r[6]
    e1 += yaw * r[7]
    e2 += yaw * r[8]
    w0 = gyro[0] - b[0] + p.kp * e0
    w1 = gyro[1] - b[1] + p.kp * e1
    w2 = gyro[2] - b[2] + p.kp * e2
    rotate(q, w0, w1, w2, period)
    b[0] -= p.ki * e0 * period
    b[1] -= p.ki * e1 * period
    b[2] -= p.ki * e2 * period


@register_jitable
def rotate(q, w0, w1, w2, period):  # noqa: ANN001, ANN201
    """q <- q (x) exp(Omega T / 2), normalised: the body rates Omega (rad/s) held over T = ``period`` (s).

    exp(Omega T / 2) = (cos(a/2), sin(a/2) Omega / |Omega|), a = |Omega| T, and q (x) (0, u) = 2 q' of the
    kinematics at rates u (:func:`quadctl.plants.quaternion.kinematics`)."""
    rate = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    if rate == 0.0:
        return
    half = 0.5 * rate * period
    c = math.cos(half)
    s = 2.0 * math.sin(half) / rate
    d = kinematics(q[0], q[1], q[2], q[3], w0, w1, w2)
    q0, q1, q2, q3 = c * q[0] + s * d[0], c * q[1] + s * d[1], c * q[2] + s * d[2], c * q[3] + s * d[3]
    norm = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    q[0], q[1], q[2], q[3] = q0 / norm, q1 / norm, q2 / norm, q3 / norm


__all__ = ["AIDINGS", "AIDING_CODES", "Estimator", "EstimatorParams", "estimator_params", "mahony_update", "rotate",
           "wrap"]
