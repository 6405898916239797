"""The IMU and the attitude estimator (quadctl.sensors) against their closed forms.

Every expectation is derived here from the models' definitions: the white noise of density sigma
sampled every T has the standard deviation sigma / sqrt(T); a bias random walk of density sigma_b has
the variance sigma_b^2 t at time t; Mahony's filter linearised about a constant attitude with an exact
accelerometer decays a roll or pitch error as exp(-kp t), a yaw error as exp(-kp k_psi t), and a constant
gyro bias b leaves the steady error b / kp without bias estimation (ki = 0), none with it. Tolerances
come from the sampling distributions (4 standard errors) or from the neglected terms (stated).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from quadctl.campaign.config import scenario_from_table
from quadctl.disturbances import Disturbances, SensorNoise
from quadctl.errors import ConfigError
from quadctl.plants.quaternion import from_euler, rotation, to_euler
from quadctl.sensors.estimators import Estimator, estimator_params, mahony_update
from quadctl.sensors.imu import Imu, draw_biases, imu_params, sample, specific_force
from quadctl.study import load_study

DT = 1e-3
G = 9.81
QUIET = {"gyro_noise_density": 0.0, "gyro_random_walk": 0.0, "gyro_bias_sigma": 0.0, "accel_noise_density": 0.0,
         "accel_random_walk": 0.0, "accel_bias_sigma": 0.0, "heading_noise": 0.0}


@njit(cache=False)
def _draw(x, p, n, rng):  # noqa: ANN001, ANN202
    gb, ab, gyro, accel = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
    draw_biases(p, gb, ab, rng)
    v_prev = x[3:6].copy()
    readings, biases = np.empty((n, 6)), np.empty((n, 6))
    for j in range(n):
        sample(x, v_prev, gb, ab, gyro, accel, p, rng)
        readings[j, :3], readings[j, 3:] = gyro, accel
        biases[j, :3], biases[j, 3:] = gb, ab
    return readings, biases


def _samples(x: np.ndarray, p: object, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """n IMU samples of the constant state x, compiled as the loop runs them: (gyro, accel) readings (n, 6) and
    the biases (n, 6) after each sample."""
    readings, biases = _draw(x, p, n, np.random.default_rng(seed))
    return readings, biases


def _hover() -> np.ndarray:
    x = np.zeros(12)
    x[6:9] = (0.1, -0.2, 0.3)
    x[9:12] = (0.5, -0.3, 0.2)
    return x


@pytest.mark.parametrize("rate", [1000.0, 250.0])
def test_the_white_noise_has_the_deviation_of_its_density(rate: float) -> None:
    imu = Imu(**{**QUIET, "rate": rate, "gyro_noise_density": 3e-4, "accel_noise_density": 4e-3})
    p = imu_params(imu, DT, G)
    x = _hover()
    n = 20000
    readings, _ = _samples(x, p, n, 1)
    period = 1.0 / rate
    exact = np.concatenate([x[9:12], specific_force(x, x[3:6], p)])
    expected = np.array([3e-4] * 3 + [4e-3] * 3) / math.sqrt(period)
    se = expected / math.sqrt(2 * n)  # standard error of a sample standard deviation
    assert np.all(np.abs(readings.std(axis=0, ddof=1) - expected) < 4 * se)
    assert np.all(np.abs(readings.mean(axis=0) - exact) < 4 * expected / math.sqrt(n))


def test_the_bias_random_walk_grows_its_variance_linearly_in_time() -> None:
    imu = Imu(**{**QUIET, "rate": 500.0, "gyro_random_walk": 4e-5, "accel_random_walk": 6e-3})
    p = imu_params(imu, DT, G)
    runs, n = 3000, 400
    final = np.array([_samples(_hover(), p, n, seed)[1][[99, 199, 399]] for seed in range(runs)])
    density = np.array([4e-5] * 3 + [6e-3] * 3)
    for i, j in enumerate((100, 200, 400)):
        expected = density**2 * j * p.period  # sigma_b^2 t at t = j T
        se = expected * math.sqrt(2.0 / (runs - 1))  # standard error of a sample variance
        assert np.all(np.abs(final[:, i].var(axis=0, ddof=1) - expected) < 4 * se), j


def test_the_initial_bias_is_its_constant_part_plus_a_draw_of_its_sigma() -> None:
    imu = Imu(**{**QUIET, "gyro_bias": (0.01, -0.02, 0.0), "gyro_bias_sigma": 0.005, "accel_bias_sigma": 0.2})
    p = imu_params(imu, DT, G)
    draws = np.array([_samples(_hover(), p, 1, seed)[1][0] for seed in range(4000)])
    se_mean = np.array([0.005] * 3 + [0.2] * 3) / math.sqrt(4000)
    assert np.all(np.abs(draws.mean(axis=0) - np.array([0.01, -0.02, 0.0, 0.0, 0.0, 0.0])) < 4 * se_mean)
    assert np.all(np.abs(draws.std(axis=0, ddof=1) / np.array([0.005] * 3 + [0.2] * 3) - 1.0) < 4 / math.sqrt(8000))


def test_the_accelerometer_reads_the_specific_force_in_body_axes() -> None:
    """At rest it reads gravity's reaction, (0, 0, -g) rotated into the body; accelerating, a - g e_Z."""
    p = imu_params(Imu(**QUIET), DT, G)
    x = _hover()
    r = np.array(rotation(*from_euler(*x[6:9]))).reshape(3, 3)
    assert np.allclose(specific_force(x, x[3:6], p), r.T @ [0.0, 0.0, -G], rtol=0, atol=1e-12)
    v_prev = x[3:6] - np.array([0.002, -0.001, 0.003])  # a = (2, -1, 3) m/s^2 over the last step
    assert np.allclose(specific_force(x, v_prev, p), r.T @ [2.0, -1.0, 3.0 - G], rtol=0, atol=1e-9)


def _filter(angles0: tuple[float, float, float], truth: tuple[float, float, float], estimator: Estimator,
            gyro_bias: tuple[float, float, float], seconds: float, period: float = DT) -> tuple[np.ndarray, np.ndarray]:
    """The filter on a constant attitude ``truth`` with an exact accelerometer and heading and a gyro reading
    only its bias: the estimated angles (n+1, 3) from ``angles0`` and the bias estimate (n+1, 3)."""
    p = estimator_params(estimator)
    r = np.array(rotation(*from_euler(*truth))).reshape(3, 3)
    accel = r.T @ [0.0, 0.0, -G]
    q, b = np.array(from_euler(*angles0)), np.zeros(3)
    n = int(round(seconds / period))
    angles, biases = np.empty((n + 1, 3)), np.empty((n + 1, 3))
    angles[0], biases[0] = angles0, b
    for j in range(n):
        mahony_update(q, b, np.array(gyro_bias), accel, (0.0, 0.0, -G), truth[2], period, p)
        angles[j + 1], biases[j + 1] = to_euler(*q), b
    return angles, biases


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_the_estimate_converges_from_a_wrong_attitude_at_the_rate_of_kp(axis: int) -> None:
    """An error of one angle decays as exp(-kp t) (roll, pitch) or exp(-kp k_psi t) (yaw), the others staying
    zero (level truth; the neglected terms: sin e - e, 4e-4 relative at 0.05 rad, and the per-sample rate,
    (kp T)^2 / 2 per sample; 1 % of the initial error covers them)."""
    kp, k_psi = 2.0, 0.5
    truth = (0.0, 0.0, 0.3)
    e0 = np.zeros(3)
    e0[axis] = 0.05
    angles, _ = _filter(tuple(np.add(truth, e0)), truth, Estimator(kp=kp, ki=0.0, heading_gain=k_psi), (0, 0, 0), 2.0)
    rate = kp * (k_psi if axis == 2 else 1.0)
    for t in (0.25, 0.5, 1.0, 2.0):
        k = int(round(t / DT))
        assert np.all(np.abs((angles[k] - truth) - e0 * math.exp(-rate * t)) < 0.01 * 0.05), t


def test_a_constant_gyro_bias_leaves_the_error_b_over_kp_without_bias_estimation() -> None:
    kp, k_psi = 1.5, 2.0
    b = np.array([0.01, -0.02, 0.006])
    truth = (0.0, 0.0, -0.4)
    angles, biases = _filter(truth, truth, Estimator(kp=kp, ki=0.0, heading_gain=k_psi), tuple(b), 10.0)
    expected = b / np.array([kp, kp, kp * k_psi])  # the estimate leads the truth by b / kp
    assert np.allclose(angles[-1] - truth, expected, rtol=0.01, atol=0)
    assert np.all(biases[-1] == 0.0)


def test_the_integral_gain_learns_the_gyro_bias() -> None:
    """With ki > 0 the error obeys e'' + kp e' + ki e = 0: after 30 s (kp = 1, ki = 0.3: decay 0.5/s) the
    error and the bias estimate's error are below 1e-6 of the bias."""
    b = np.array([0.01, -0.02, 0.006])
    truth = (0.0, 0.0, 0.2)
    angles, biases = _filter(truth, truth, Estimator(kp=1.0, ki=0.3, heading_gain=1.0), tuple(b), 30.0,
                             period=4e-3)
    assert np.all(np.abs(angles[-1] - truth) < 1e-6 * np.abs(b).max())
    assert np.allclose(biases[-1], b, rtol=0, atol=1e-6 * np.abs(b).max())


# -- configuration --------------------------------------------------------------------------------------

_PRM = load_study("corrected").vehicle.model_params("vector")


def _scenario(**tables: object) -> Disturbances:
    return scenario_from_table({"name": "s", **tables}, "scenario 's'", DT, 5.0, _PRM).disturbances


@pytest.mark.parametrize(("table", "message"), [
    ({"imu": {"rate": 300.0}}, r"scenario 's'\.imu\.rate = 300 Hz: its period .* not a whole number of simulation "
                               r"steps of dt = 0\.001 s"),
    ({"imu": {"gyro_noise_density": -1.0}}, r"scenario 's'\.imu\.gyro_noise_density: .*>= 0"),
    ({"imu": {"gyro_bias": [0.1, 0.2]}}, r"scenario 's'\.imu\.gyro_bias: .*3"),
    ({"imu": {"gyro_rate": 1.0}}, r"unknown key scenario 's'\.imu\.gyro_rate; allowed: accel_bias"),
    ({"imu": {}, "estimator": {"kp": 0.0}}, r"scenario 's'\.estimator\.kp: .*> 0"),
    ({"imu": {}, "estimator": {"ki": -0.1}}, r"scenario 's'\.estimator\.ki: .*>= 0"),
    ({"imu": {}, "estimator": {"aiding": "gps"}}, r"scenario 's'\.estimator\.aiding: .*'none', 'velocity'"),
    ({"estimator": {"kp": 2.0}}, r"scenario 's'\.estimator: its gains act on an IMU's readings; give "
                                 r"scenario 's'\.imu too"),
    ({"imu": {}, "sensor_noise": {"angles": 0.01}}, r"scenario 's'\.imu: not with sensor_noise"),
])
def test_a_bad_sensor_table_is_one_error_naming_its_field(table: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        _scenario(**table)


def test_a_scenario_with_an_imu_table_flies_the_default_imu_and_estimator() -> None:
    d = _scenario(imu={}, estimator={"ki": 0.0})
    assert d.imu == Imu() and d.estimator == Estimator(ki=0.0)
    assert _scenario().imu is None


def test_the_python_api_refuses_what_the_files_refuse() -> None:
    with pytest.raises(ConfigError, match="imu and sensor_noise: give one"):
        Disturbances(imu=Imu(), sensor_noise=SensorNoise(rates=0.1))
    with pytest.raises(ConfigError, match="estimator: its gains act on an IMU's readings"):
        Disturbances(estimator=Estimator(kp=3.0))
    with pytest.raises(ConfigError, match=r"imu\.heading_noise: .*>= 0"):
        Imu(heading_noise=-1.0)
    with pytest.raises(ConfigError, match=r"imu\.rate = 1500 Hz"):
        imu_params(Imu(rate=1500.0), DT, G)
