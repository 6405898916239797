"""The IMU: a gyroscope and an accelerometer with white noise, an initial bias and a bias random walk.

Units, once: angular rates rad/s, specific force m/s^2, time s, noise densities per sqrt(Hz) (the
continuous white noise's one-sided amplitude, as datasheets and Kalibr's IMU noise model give them).
Each axis of each sensor, sampled every T = ``period_steps`` dt seconds (sample j at t_j = j T)::

    y_j = s(t_j) + b_j + (sigma / sqrt(T)) n_j          white noise of density sigma
    b_j = b_{j-1} + (sigma_b sqrt(T)) w_j,  j >= 1      bias random walk of density sigma_b
    b_0 = bias + bias_sigma m                           constant part and turn-on draw per run

with n, w, m independent standard normals (the discrete form of Kalibr's continuous model,
J. Nikolic, "IMU Noise Model", ethz-asl/kalibr wiki), so the white noise's standard deviation is
sigma / sqrt(T) and the bias's variance grows as sigma_b^2 t. The gyroscope measures the body rates
s = (p, q, r); the accelerometer the **specific force** in body axes, s = T_L^T (R'' - g e_Z)
(inertial Z down, eq. 1's T_L): at rest it reads (0, 0, -g) rotated into the body.

**The specific force from the Euler view.** Every rung of the plant ladder hands the stages the
12-state Euler view (position, velocity, angles, rates), not its acceleration, so R'' is the backward
difference of the inertial velocity over the last simulation step, (R'_k - R'_{k-1}) / dt: the
mean acceleration over [t_{k-1}, t_k], which lags the acceleration at t_k by dt / 2 (0.5 ms at the
default step; its error is dt/2 times the jerk, 1e-4 m/s^2 on the default helix) and is zero at a
flight's first sample. It is rotated with the attitude at t_k. A heading sensor (a magnetometer's
heading, or any yaw reference) reads psi + sigma_psi n at the same samples.

**Defaults** are the ADIS16448's, as the RotorS simulator's IMU plugin gives them
(ethz-asl/rotors_simulator, ``rotors_gazebo_plugins/include/rotors_gazebo_plugins/gazebo_imu_plugin.h``,
``kDefaultAdis*``, which other Gazebo IMU plugins copy): gyroscope noise density
2 x 35 / 3600 deg/s/sqrt(Hz) = 3.394e-4 rad/s/sqrt(Hz), random walk 2 x 4 / 3600 deg/s^2/sqrt(Hz)
= 3.879e-5 rad/s^2/sqrt(Hz), turn-on bias sigma 0.5 deg/s = 8.727e-3 rad/s; accelerometer
4e-3 m/s^2/sqrt(Hz), 6e-3 m/s^3/sqrt(Hz), 0.196 m/s^2 (20 mg). (The plugin's bias correlation times
are not modelled: the bias is a pure random walk, as in RotorPy's ``Imu``.) Sample rate 1 kHz; the
heading sensor's noise, 0.5 deg, is an assumption, not a datasheet figure.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from numba.extending import register_jitable

from quadctl.config import param, section
from quadctl.errors import ConfigError
from quadctl.plants.quaternion import from_euler, rotation
from quadctl.records import Vec3, as_floats

#: Relative tolerance on "a sample period is a whole number of simulation steps".
PERIOD_TOLERANCE = 1e-9


@section("imu")
class Imu:
    """An IMU (gyroscope, accelerometer, heading): noise densities, biases and sample rate (module docstring)."""

    rate: float = param(default=1000.0, unit="Hz", doc="sample rate; its period must be a whole number of "
                        "simulation steps", gt=0.0)
    gyro_noise_density: float = param(default=3.394e-4, unit="rad/s/sqrt(Hz)", doc="gyroscope white noise "
                                      "(ADIS16448)", min=0.0)
    gyro_random_walk: float = param(default=3.879e-5, unit="rad/s^2/sqrt(Hz)", doc="gyroscope bias random "
                                    "walk (ADIS16448)", min=0.0)
    gyro_bias: tuple[float, ...] = param(default=(0.0, 0.0, 0.0), unit="rad/s", doc="constant initial gyroscope "
                                         "bias on p, q, r, added to the drawn one", length=3)
    gyro_bias_sigma: float = param(default=8.727e-3, unit="rad/s", doc="standard deviation of the initial "
                                   "gyroscope bias drawn per run and axis (ADIS16448's turn-on bias)", min=0.0)
    accel_noise_density: float = param(default=4e-3, unit="m/s^2/sqrt(Hz)", doc="accelerometer white noise "
                                       "(ADIS16448)", min=0.0)
    accel_random_walk: float = param(default=6e-3, unit="m/s^3/sqrt(Hz)", doc="accelerometer bias random walk "
                                     "(ADIS16448)", min=0.0)
    accel_bias: tuple[float, ...] = param(default=(0.0, 0.0, 0.0), unit="m/s^2", doc="constant initial "
                                          "accelerometer bias on the body axes, added to the drawn one", length=3)
    accel_bias_sigma: float = param(default=0.196, unit="m/s^2", doc="standard deviation of the initial "
                                    "accelerometer bias drawn per run and axis (ADIS16448's turn-on bias)", min=0.0)
    heading_noise: float = param(default=8.727e-3, unit="rad", doc="standard deviation of the heading sensor's "
                                 "white noise per sample (an assumption: 0.5 deg)", min=0.0)

    def period_steps(self, dt: float) -> int:
        """The sample period 1 / rate as a whole number of simulation steps of dt (s); ConfigError otherwise."""
        steps = round(1.0 / (self.rate * dt))
        if steps < 1 or abs(steps * dt * self.rate - 1.0) > PERIOD_TOLERANCE:
            raise ConfigError(f"imu.rate = {self.rate:g} Hz: its period {1.0 / self.rate:g} s is not a whole number "
                              f"of simulation steps of dt = {dt:g} s; allowed: 1 / (k dt), k = 1, 2, 3, ... "
                              f"({1.0 / dt:g}, {0.5 / dt:g}, {1.0 / (3.0 * dt):g} Hz, ...)")
        return int(steps)


class ImuParams(NamedTuple):
    """What the compiled IMU reads: the sample period (steps, and T in s), per sample the white noises'
    standard deviations (sigma / sqrt(T)) and the bias increments' (sigma_b sqrt(T)), the initial biases'
    constant parts and standard deviations, the heading noise (rad), gravity g (m/s^2) and the step dt (s)."""

    period_steps: int
    period: float
    gyro_white: float
    gyro_walk: float
    gyro_bias: Vec3
    gyro_bias_sigma: float
    accel_white: float
    accel_walk: float
    accel_bias: Vec3
    accel_bias_sigma: float
    heading_noise: float
    gravity: float
    dt: float


def imu_params(imu: Imu, dt: float, gravity: float) -> ImuParams:
    """The :class:`ImuParams` of ``imu`` sampled on a flight of step dt (s) under gravity g (m/s^2)."""
    steps = imu.period_steps(dt)
    period = steps * dt
    root = math.sqrt(period)
    return ImuParams(
        steps, float(period), imu.gyro_noise_density / root, imu.gyro_random_walk * root,
        as_floats(imu.gyro_bias), float(imu.gyro_bias_sigma), imu.accel_noise_density / root,  # type: ignore[arg-type]
        imu.accel_random_walk * root, as_floats(imu.accel_bias), float(imu.accel_bias_sigma),  # type: ignore[arg-type]
        float(imu.heading_noise), float(gravity), float(dt),
    )


@register_jitable
def draw_biases(p, gyro_bias, accel_bias, rng):  # noqa: ANN001, ANN201
    """The initial biases b_0 = bias + bias_sigma m into ``gyro_bias``, ``accel_bias`` (3,), drawn from the
    run's generator (gyroscope first; a sensor with bias_sigma = 0 draws nothing)."""
    for i in range(3):
        gyro_bias[i] = p.gyro_bias[i] + (p.gyro_bias_sigma * rng.standard_normal() if p.gyro_bias_sigma > 0.0
                                         else 0.0)
    for i in range(3):
        accel_bias[i] = p.accel_bias[i] + (p.accel_bias_sigma * rng.standard_normal() if p.accel_bias_sigma > 0.0
                                           else 0.0)


@register_jitable
def walk(bias, sigma, rng):  # noqa: ANN001, ANN201
    """One sample's random-walk step of the bias (3,): b += sigma w (nothing drawn if sigma = 0)."""
    if sigma > 0.0:
        for i in range(3):
            bias[i] += sigma * rng.standard_normal()


@register_jitable
def noisy(value, sigma, rng):  # noqa: ANN001, ANN201
    """value plus white noise of standard deviation sigma (nothing drawn if sigma = 0)."""
    return value + sigma * rng.standard_normal() if sigma > 0.0 else value


@register_jitable
def specific_force(x, v_prev, p):  # noqa: ANN001, ANN201
    """The specific force in body axes (m/s^2) of the Euler view x (12,): T_L^T ((R'_k - R'_{k-1}) / dt - g e_Z),
    the backward difference of the inertial velocity x[3:6] against ``v_prev`` (3,)."""
    w, qx, qy, qz = from_euler(x[6], x[7], x[8])
    r = rotation(w, qx, qy, qz)
    f0 = (x[3] - v_prev[0]) / p.dt
    f1 = (x[4] - v_prev[1]) / p.dt
    f2 = (x[5] - v_prev[2]) / p.dt - p.gravity
    return (r[0] * f0 + r[3] * f1 + r[6] * f2, r[1] * f0 + r[4] * f1 + r[7] * f2, r[2] * f0 + r[5] * f1 + r[8] * f2)


@register_jitable
def sample(x, v_prev, gyro_bias, accel_bias, gyro, accel, p, rng):  # noqa: ANN001, ANN201
    """One IMU sample of the Euler view x (12,): the biases walk (gyroscope, then accelerometer), then the
    gyroscope (p, q, r) and the accelerometer into ``gyro``, ``accel`` (3,) with their biases and white noise;
    returns the heading psi + noise (rad). Draws, in order: 3 + 3 bias steps, 3 + 3 white noises, 1 heading
    (each group only when its sigma > 0)."""
    walk(gyro_bias, p.gyro_walk, rng)
    walk(accel_bias, p.accel_walk, rng)
    f = specific_force(x, v_prev, p)
    for i in range(3):
        gyro[i] = noisy(x[9 + i] + gyro_bias[i], p.gyro_white, rng)
    for i in range(3):
        accel[i] = noisy(f[i] + accel_bias[i], p.accel_white, rng)
    return noisy(x[8], p.heading_noise, rng)


__all__ = ["Imu", "ImuParams", "PERIOD_TOLERANCE", "draw_biases", "imu_params", "noisy", "sample",
           "specific_force", "walk"]
