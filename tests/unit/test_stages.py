"""The stages of the flight loop, each alone on hand-computed cases (quadctl.sim.stages, quadctl.sim.plants).

Each stage is called as the loop calls it, compiled (a small numba wrapper per stage), on inputs
whose result is known by hand: the saturation's bounds, the delay's ring buffer, the noise's draws
(against numpy's own generator), the state and envelope checks at their edges, the backward
differences of the rate reference, the log's columns, the choice of stages; and the metric
accumulators against numpy integrals of a logged run.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit
from oracles import l2_held, l2_state

from quadctl.disturbances import Disturbances, Envelope, Motors, SensorNoise
from quadctl.metrics.attitude import (
    add_attitude_sample,
    add_attitude_step,
    angle_error_integral,
    input_integral,
    zero_attitude_sample_sums,
    zero_attitude_step_sums,
)
from quadctl.metrics.flight import metric_windows
from quadctl.model import hold
from quadctl.outcome import CONTROLLER, DISTANCE, NON_FINITE, OK, SINGULARITY, THETA_LIMIT, TILT
from quadctl.sim import pipeline, plants, stages
from quadctl.sim.attitude import simulate_attitude
from quadctl.sim.flight_params import EnvelopeLimits, NoiseParams, attitude_flight_params, flight_params
from quadctl.sim.pipeline import Setup, Stage
from quadctl.study import load_study

STUDY = load_study("corrected")
PRM = STUDY.vehicle.model_params(STUDY.config.gyro)
SAT = STUDY.vehicle.saturation
DT = 1e-3


def _flight(disturbances: Disturbances = Disturbances(), rate: str = "zero"):  # noqa: ANN202, B008
    return flight_params(PRM, PRM, SAT, DT, 100, 1, rate, disturbances, Envelope(), metric_windows(1.0))


# -- saturation -------------------------------------------------------------------------------------------


@njit
def _saturate(o, u_att, lower, upper):  # noqa: ANN001, ANN202
    u, u_sat = np.zeros(4), np.zeros(4)
    stages.saturate(o, u_att, lower, upper, u, u_sat)
    return u, u_sat


def test_saturation_clips_each_input_to_its_bounds_and_keeps_the_command() -> None:
    lower, upper = (0.0, -2.0, -2.0, -0.5), (10.0, 2.0, 2.0, 0.5)
    o = np.array([12.0, 0.3, 0.3, 0.0])  # U1 above its bound
    u, u_sat = _saturate(o, np.array([-3.0, 2.0, 0.25]), lower, upper)  # below, on, within
    assert u.tolist() == [12.0, -3.0, 2.0, 0.25]
    assert u_sat.tolist() == [10.0, -2.0, 2.0, 0.25]
    _, unbounded = _saturate(np.array([-1e300, 0, 0, 0]), np.zeros(3), (-math.inf, *lower[1:]), upper)
    assert unbounded[0] == -1e300  # the attitude plant's U1: not saturated


# -- delay ------------------------------------------------------------------------------------------------


@njit
def _delayed(commands, delay_line):  # noqa: ANN001, ANN202
    out = np.empty_like(commands)
    u_del = np.zeros(4)
    for k in range(commands.shape[0]):
        stages.delay(k, commands[k], delay_line, u_del)
        out[k] = stages.its_output(commands[k], u_del)
    return out


@njit
def _undelayed(commands):  # noqa: ANN001, ANN202
    out = np.empty_like(commands)
    u_del = np.zeros(4)
    for k in range(commands.shape[0]):
        stages.no_delay(k, commands[k], np.zeros((1, 4)), u_del)
        out[k] = stages.its_input(commands[k], u_del)
    return out


@pytest.mark.parametrize("d", [1, 3])
def test_the_delay_gives_the_command_of_d_steps_before_and_the_hover_command_first(d: int) -> None:
    commands = np.arange(40.0).reshape(10, 4)
    hover = np.array([8.8, 0.0, 0.0, 0.0])
    out = _delayed(commands, np.tile(hover, (d, 1)))
    np.testing.assert_array_equal(out[:d], np.tile(hover, (d, 1)))
    np.testing.assert_array_equal(out[d:], commands[:-d])
    np.testing.assert_array_equal(_undelayed(commands), commands)


def test_the_loop_state_fills_the_delay_line_and_the_rotors_with_hover() -> None:
    fp = _flight(Disturbances(delay=3 * DT, motors=Motors(tau=0.02)))
    st = stages.loop_state(fp)
    np.testing.assert_array_equal(st.delay_line, np.tile(fp.hover, (3, 1)))
    w = st.w_rotor
    thrust = PRM.thrust_coeff * np.sum(w**2)  # the four speeds realise the hover thrust, without moments
    assert thrust == pytest.approx(fp.hover[0], rel=1e-12) and np.ptp(w) == pytest.approx(0.0, abs=1e-9 * w[0])
    assert stages.loop_state(_flight()).delay_line.shape == (1, 4)


# -- sensors ----------------------------------------------------------------------------------------------


@njit
def _sense(x, noise, rng, calls):  # noqa: ANN001, ANN202
    xm = x.copy()
    for _ in range(calls):
        stages.noisy_velocity(x, xm, rng, noise, None)
        stages.noisy_attitude(x, xm, rng, noise, None)
    return xm


def test_noisy_sensors_draw_velocity_then_angles_then_rates_from_the_runs_generator() -> None:
    x = np.arange(12.0)
    noise = NoiseParams(True, 0.01, 0.1, 0.02)
    xm = _sense(x, noise, np.random.default_rng(7), 1)
    n = np.random.default_rng(7).standard_normal(9)  # numpy's own draws, in the loop's order
    np.testing.assert_array_equal(xm[:3], x[:3])  # positions: not measured
    np.testing.assert_array_equal(xm[3:6], x[3:6] + 0.02 * n[:3])
    np.testing.assert_array_equal(xm[6:9], x[6:9] + 0.01 * n[3:6])
    np.testing.assert_array_equal(xm[9:], x[9:] + 0.1 * n[6:])


def test_a_noise_group_with_zero_deviation_draws_nothing() -> None:
    x = np.arange(12.0)
    rng = np.random.default_rng(3)
    xm = _sense(x, NoiseParams(True, 0.0, 0.1, 0.0), rng, 2)
    n = np.random.default_rng(3).standard_normal(7)
    np.testing.assert_array_equal(xm[:9], x[:9])
    np.testing.assert_array_equal(xm[9:], x[9:] + 0.1 * n[3:6])  # the second call's three draws
    assert rng.standard_normal() == n[6]  # six drawn, no more


def test_exact_sensors_let_the_controllers_read_the_state() -> None:
    x, xm = np.arange(12.0), np.zeros(12)
    assert stages.its_input(x, xm) is x and stages.its_output(x, xm) is xm
    stages.no_measurement(x, xm, None, (), None)
    assert not xm.any()


# -- reference --------------------------------------------------------------------------------------------


@njit
def _rates(angles, dt):  # noqa: ANN001, ANN202
    prev, ref9, o = np.zeros(6), np.zeros(9), np.zeros(4)
    out = np.empty((angles.shape[0], 9))
    for k in range(angles.shape[0]):
        o[1:] = angles[k]
        stages.rate_reference(k, dt, o, prev, ref9)
        out[k] = ref9
    return out


def test_the_derivative_rate_reference_is_the_backward_difference_and_its_own() -> None:
    dt = 0.01
    t = np.arange(6) * dt
    angles = np.column_stack([t**2, -3.0 * t, np.zeros_like(t)])
    out = _rates(angles, dt)
    rates = np.diff(angles, axis=0) / dt  # (a_k - a_k-1) / dt for k >= 1
    np.testing.assert_array_equal(out[:, :3], angles)
    np.testing.assert_array_equal(out[0, 3:], 0.0)  # nothing before the first sample
    np.testing.assert_array_equal(out[1:, 3:6], rates)
    np.testing.assert_array_equal(out[1, 6:], 0.0)  # one rate: no difference of rates yet
    np.testing.assert_array_equal(out[2:, 6:], np.diff(rates, axis=0) / dt)
    assert out[3, 6] == pytest.approx(2.0, rel=1e-9) and out[3, 7] == 0.0  # d2/dt2 t^2, of -3t


def test_held_reference_and_command_keep_what_the_caller_set() -> None:
    o, ref9, u_att = np.array([9.0, 0.1, 0.2, 0.3]), np.arange(9.0), np.array([1.0, 2.0, 3.0])
    stages.held_reference(0, 0.0, None, None, None, None, None, o, np.zeros(6), ref9, DT)
    stages.held_command(0.0, np.zeros(6), ref9, (), np.zeros(0), u_att)
    assert o.tolist() == [9.0, 0.1, 0.2, 0.3] and ref9.tolist() == list(range(9)) and u_att.tolist() == [1, 2, 3]
    assert stages.no_command_check(np.full(3, np.nan)) == OK


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_command_that_is_not_finite_is_a_controller_failure(bad: float) -> None:
    assert stages.command_check(np.array([0.0, 1.0, -2.0])) == OK
    assert stages.command_check(np.array([0.0, bad, 1.0])) == CONTROLLER


# -- plants: checks at their edges ------------------------------------------------------------------------


@njit
def _vehicle_state(x):  # noqa: ANN001, ANN202
    return plants.vehicle_state(x)


@njit
def _attitude_state(x):  # noqa: ANN001, ANN202
    return plants.attitude_state(x)


@pytest.mark.parametrize("plant, theta", [("vehicle", 7), ("attitude", 1)])
def test_state_checks_at_their_edges(plant: str, theta: int) -> None:
    check = _vehicle_state if plant == "vehicle" else _attitude_state
    x = np.zeros(12 if plant == "vehicle" else 6)
    assert check(x) == OK
    for bad in (np.nan, np.inf):
        y = x.copy()
        y[-1] = bad
        assert check(y) == NON_FINITE
    y = x.copy()
    y[0], y[1] = 1e308, 1e308  # finite, but diverged beyond what a sum holds
    assert check(y) == NON_FINITE
    y = x.copy()
    y[theta] = -THETA_LIMIT
    assert check(y) == OK
    y[theta] = -np.nextafter(THETA_LIMIT, 2.0)
    assert check(y) == SINGULARITY
    y[0] = np.nan
    assert check(y) == NON_FINITE  # a non-finite state is judged first


@pytest.mark.parametrize("plant, phi", [("vehicle", 6), ("attitude", 0)])
def test_envelope_checks_at_their_edges(plant: str, phi: int) -> None:
    check = plants.PLANTS[plant]["ENVELOPE_CHECK"]
    fp = _flight()._replace(envelope=EnvelopeLimits(0.5, 4.0))
    samples = zero_attitude_sample_sums() if plant == "attitude" else _distance2(0.0)
    x = np.zeros(12 if plant == "vehicle" else 6)
    for i in (phi, phi + 1):
        for sign in (1.0, -1.0):
            y = x.copy()
            y[i] = sign * 0.5
            assert check(y, samples, fp) == OK
            y[i] = sign * np.nextafter(0.5, 1.0)
            assert check(y, samples, fp) == TILT
    if plant == "vehicle":
        assert check(x, _distance2(4.0), fp) == OK
        assert check(x, _distance2(np.nextafter(4.0, 5.0)), fp) == DISTANCE
        y = x.copy()
        y[phi] = 1.0
        assert check(y, _distance2(9.0), fp) == TILT  # tilt is judged first


def _distance2(d2: float):  # noqa: ANN202
    from quadctl.metrics.flight import zero_sample_sums

    return zero_sample_sums()._replace(d2_last=d2)


def test_the_attitude_plants_input_is_held_with_its_own_thrust() -> None:
    u = np.array([7.5, 0.1, -0.2, 0.01])
    h = plants.attitude_hold(0, u, PRM, np.zeros((0, 3)))
    assert h == hold(u, PRM, 0.0, 0.0, 0.0) and h.U1 == 7.5
    wind = np.array([[0.0, 0.0, 0.0], [1.0, -2.0, 0.5]])
    assert plants.vehicle_hold(1, u, PRM, wind)[5:] == (1.0, -2.0, 0.5)


# -- log ----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [12, 6])
def test_the_log_writes_the_state_then_command_input_and_reference_or_into_a_sink(n: int) -> None:
    log = np.full((3, n + 11), np.nan)
    x = np.arange(float(n))
    stages.record_state(log, 2, x)
    stages.record_step(log, 1, x, np.array([1.0, 2, 3, 4]), np.array([5.0, 6, 7, 8]), np.array([0.0, 9, 10, 11]))
    np.testing.assert_array_equal(log[2, :n], x)
    np.testing.assert_array_equal(log[1, n:], np.arange(1.0, 12.0))
    assert np.isnan(log[0]).all() and np.isnan(log[2, n:]).all() and np.isnan(log[1, :n]).all()
    sink = np.full((1, n + 11), np.nan)  # a flight without a log writes every sample into one row
    for k in range(5):
        stages.record_state(sink, k, x + k)
        stages.record_step(sink, k, x, np.full(4, k), np.full(4, -k), np.full(4, 2.0 * k))
    np.testing.assert_array_equal(sink[0], np.r_[x + 4, np.full(4, 4.0), np.full(4, -4.0), np.full(3, 8.0)])


# -- the choice of stages ---------------------------------------------------------------------------------


def test_each_option_chooses_its_stage_at_build_time() -> None:
    from quadctl.errors import ConfigError

    def names(fp, **kw) -> dict[str, str]:  # noqa: ANN001
        return pipeline.build(Setup(kw.pop("plant", "vehicle"), kw.pop("reference", "outer_loop"), None, fp,
                                    **kw)).stages

    nominal = names(_flight())
    assert nominal == {"sensors": "exact", "reference": "outer_loop", "delay": "none", "rotors": "ideal",
                       "disturbance": "none", "plant": "vehicle", "metrics": "flight"}
    disturbed = names(_flight(Disturbances(sensor_noise=SensorNoise(rates=0.1), delay=DT, motors=Motors(tau=0.01)),
                              "derivative"))
    assert disturbed == {**nominal, "sensors": "noisy", "reference": "outer_loop_rate", "delay": "ring",
                         "rotors": "model"}
    fp = attitude_flight_params(PRM, SAT, DT, 10, 1, Envelope())
    attitude = {**nominal, "reference": "held", "plant": "attitude", "metrics": "attitude"}
    assert names(fp, plant="attitude", reference="held") == attitude
    assert names(fp, plant="attitude", reference="held", metrics="l2") == {**attitude, "metrics": "l2"}
    with pytest.raises(ConfigError, match="no stage of slot 'metrics' applies"):
        names(_flight(), metrics="l2")  # the L2 integrands of Table 3 are the attitude plant's


def test_a_stage_is_refused_unless_it_names_a_slot_and_gives_its_functions() -> None:
    from quadctl.errors import ConfigError

    with pytest.raises(ConfigError, match="slot 'actuator' is unknown"):
        Stage("actuator", "x", {})
    with pytest.raises(ConfigError, match="must give the functions DISTURB"):
        Stage("disturbance", "x", {"DELAY": stages.delay})
    with pytest.raises(ConfigError, match="plant must be one of vehicle, attitude"):
        pipeline.choose(Setup("rotorcraft", "held", None, _flight()))


def test_the_l2_metric_table_keeps_the_integrands_of_table_3s_exactly() -> None:
    from quadctl.metrics.attitude import zero_angle_error_sums, zero_input_sums

    rng = np.random.default_rng(1)
    full_s, full_p = zero_attitude_sample_sums(), zero_attitude_step_sums()
    s, p = zero_angle_error_sums(), zero_input_sums()
    fp = attitude_flight_params(PRM, SAT, DT, 10, 1, Envelope())
    ref9 = np.r_[0.1, -0.2, 0.3, np.zeros(6)]
    for k in range(50):
        x, u = rng.normal(size=6), rng.normal(size=4)
        full_s = plants.attitude_sample(full_s, k * DT, k, x, None, None, ref9, fp)
        s = plants.l2_sample(s, k * DT, k, x, None, None, ref9, fp)
        full_p = plants.attitude_step(full_p, k * DT, x, u, u, None, fp)
        p = plants.l2_step(p, k * DT, x, u, u, None, fp)
    assert full_s.errors == s and full_p.inputs == p and plants.l2_samples(s) == plants.attitude_samples(full_s) == 50


# -- metric accumulators against numpy on a logged run ----------------------------------------------------


def test_the_attitude_accumulators_and_their_integrals_equal_numpy_on_a_logged_run() -> None:
    """The accumulators the loop keeps (and the integrals the Attitude-v0 reward sums) over any stretch of a
    logged run equal the trapezoidal rule and the held sum of numpy over the same stretch."""
    from quadctl.controllers import make_controller
    from quadctl.sim.attitude import paper_initial_state

    run = simulate_attitude(make_controller("lqr", PRM, STUDY.controller_config("lqr"), SAT), PRM, SAT,
                            paper_initial_state(), 0.5, DT)
    lower, upper = np.r_[-math.inf, SAT.lower[1:]], np.r_[math.inf, SAT.upper[1:]]
    for a, b in ((0, 500), (120, 130), (37, 401)):
        s, p = zero_attitude_sample_sums(), zero_attitude_step_sums()
        for k in range(a, b + 1):
            s = add_attitude_sample(s, run.t[k], run.x[k], np.zeros(9))
            if k < b:
                cmd, u = np.r_[9.0, run.u_cmd[k]], np.r_[9.0, run.u[k]]
                p = add_attitude_step(p, cmd, u, lower, upper)
        t = run.t[a:b + 1]
        for i in range(3):
            assert angle_error_integral(s.errors, i, DT) == pytest.approx(l2_state(t, run.x[a:b + 1, i]) ** 2,
                                                                         rel=1e-12)
            assert input_integral(p.inputs, i, DT) == pytest.approx(l2_held(t, run.u[a:b + 1, i]) ** 2, rel=1e-12)
