"""Attitude references beyond regulation (quadctl.references): their tables, and the tracking a law achieves on
the nonlinear model against the same law's linear closed loop at hover (quadctl.analysis), computed apart."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from quadctl.analysis import linear_law
from quadctl.controllers import make_controller
from quadctl.errors import ConfigError
from quadctl.linearisation import jacobian
from quadctl.references import AttitudeReference, tracking_metrics
from quadctl.sim.attitude import simulate_attitude
from quadctl.study import load_study

STUDY = load_study("corrected")
PRM = STUDY.vehicle.model_params(STUDY.config.gyro)
SAT = STUDY.vehicle.saturation
DT = 1e-3


def test_the_tables_of_a_step_a_doublet_and_a_sine() -> None:
    t = np.array([0.0, 0.49, 0.5, 0.7, 0.99, 1.0, 1.2, 1.5, 2.0])
    step = AttitudeReference(kind="step", axis="pitch", amplitude=0.2, start=0.5).table(t)
    assert np.array_equal(step[:, 1], [0, 0, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2]) and not step[:, [0, 2]].any()
    doublet = AttitudeReference(kind="doublet", axis="roll", amplitude=0.1, start=0.5, width=0.5).table(t)
    assert np.array_equal(doublet[:, 0], [0, 0, 0.1, 0.1, 0.1, -0.1, -0.1, 0, 0])
    sine = AttitudeReference(kind="sine", axis="yaw", amplitude=0.3, start=0.5, frequency=4.0)
    ts = np.linspace(0.6, 2.0, 15)
    h = 1e-6
    f, up, down = sine.table(ts), sine.table(ts + h), sine.table(ts - h)
    assert np.allclose((up[:, 2] - down[:, 2]) / (2 * h), f[:, 5], atol=1e-7)  # the rate is the derivative
    assert np.allclose((up[:, 5] - down[:, 5]) / (2 * h), f[:, 8], atol=1e-6)  # and its acceleration
    assert not AttitudeReference().active and not AttitudeReference(kind="step").active
    with pytest.raises(ConfigError, match="reference.axis"):
        AttitudeReference(axis="heave")


def _linear_response(name: str, reference: AttitudeReference, t: np.ndarray) -> np.ndarray:
    """The angles (n, 3) of the law's linear closed loop at hover (x' = A x + B u, u = C z + D (r - x), z' = a z +
    b (r - x)) driven by the reference's table, from rest, by the exact discretisation at the step of t."""
    ctrl = make_controller(name, PRM, STUDY.controller_config(name), SAT)
    law = linear_law(ctrl)
    a, b = jacobian(PRM, attitude=True)
    n, m = a.shape[0], law.a.shape[0]
    big = np.zeros((n + m, n + m))
    big[:n, :n] = a - b @ law.d
    big[:n, n:] = b @ law.c
    big[n:, :n] = -law.b
    big[n:, n:] = law.a
    inp = np.zeros((n + m, 6))  # the reference enters as the error's r
    inp[:n] = b @ law.d
    inp[n:] = law.b
    dt = t[1] - t[0]
    block = np.zeros((2 * (n + m) + 6, 2 * (n + m) + 6))  # zero-order hold of the reference over each step
    block[: n + m, : n + m] = big
    block[: n + m, n + m : n + m + 6] = inp
    e = expm(block[: n + m + 6, : n + m + 6] * dt)
    phi, gam = e[: n + m, : n + m], e[: n + m, n + m : n + m + 6]
    r = reference.table(t)[:, :6]
    x = np.zeros(n + m)
    out = np.zeros((t.size, 3))
    for k in range(t.size):
        out[k] = x[:3]
        x = phi @ x + gam @ r[k]
    return out


@pytest.mark.parametrize("name", ["lqr", "fl"])
def test_a_small_step_is_tracked_as_the_linear_closed_loop_predicts(name: str) -> None:
    """A 0.02 rad roll step (small: the linear regime, no saturation) flown on the nonlinear model: its rise
    time, overshoot and RMS error equal the linear closed loop's at hover to 2 %, and its settling time to
    a few steps."""
    ref = AttitudeReference(kind="step", axis="roll", amplitude=0.02, start=0.2)
    ctrl = make_controller(name, PRM, STUDY.controller_config(name), SAT)
    run = simulate_attitude(ctrl, PRM, SAT, np.zeros(6), 2.0, DT, reference=ref)
    assert run.status == "ok" and run.ref_table is not None and run.ref_table[-1, 0] == 0.02
    flown = tracking_metrics(ref, run.t, run.x[:, :3])
    linear = tracking_metrics(ref, run.t, _linear_response(name, ref, run.t))
    assert flown["rise_time_s"] == pytest.approx(linear["rise_time_s"], rel=0.02)
    assert flown["rms_error"] == pytest.approx(linear["rms_error"], rel=0.02)
    assert flown["overshoot_pct"] == pytest.approx(linear["overshoot_pct"], abs=0.5)
    assert abs(flown["settling_time_s"] - linear["settling_time_s"]) <= 5 * DT


def test_a_sine_is_followed_with_the_gain_and_lag_of_the_closed_loop_frequency_response() -> None:
    """A 0.02 rad pitch sine at 8 rad/s: the fitted gain and phase lag of the flown response equal the
    linear closed loop's frequency response there, T(j w) from the pitch reference to the pitch angle (rate
    reference included), to 1 % and 1 deg."""
    w = 8.0
    ref = AttitudeReference(kind="sine", axis="pitch", amplitude=0.02, start=0.0, frequency=w)
    ctrl = make_controller("lqr", PRM, STUDY.controller_config("lqr"), SAT)
    run = simulate_attitude(ctrl, PRM, SAT, np.zeros(6), 6.0, DT, reference=ref)
    flown = tracking_metrics(ref, run.t, run.x[:, :3])
    law = linear_law(ctrl)
    a, b = jacobian(PRM, attitude=True)
    closed = a - b @ law.d
    r = np.zeros(6, dtype=complex)
    r[1], r[4] = 1.0, 1j * w  # the angle reference and its rate reference
    x = np.linalg.solve(1j * w * np.eye(6) - closed, b @ law.d @ r)
    assert flown["gain"] == pytest.approx(abs(x[1]), rel=0.01)
    assert flown["phase_lag_deg"] == pytest.approx(-math.degrees(np.angle(x[1])), abs=1.0)


def test_a_tuning_evaluation_set_tracks_its_reference() -> None:
    """A tuning file's [evaluation] reference fields reach every candidate's flights: a task's score equals the
    mean of simulate_attitude's L2_x tracking the same reference from the same states (and differs from the
    regulation's), so candidates are tuned on tracking it."""
    from quadctl.tuning.config import InitialStates
    from quadctl.tuning.evaluate import Plant, Task, evaluate_task

    ev = InitialStates(states=2, duration=1.5, dt=0.002, reference_kind="doublet", reference_axis="pitch",
                       reference_amplitude=0.2, reference_start=0.3, reference_width=0.4)
    assert ev.reference() == AttitudeReference(kind="doublet", axis="pitch", amplitude=0.2, start=0.3, width=0.4)
    assert InitialStates().reference() is None
    states = ((0.0, 0.0, 0.0, 0.0, 0.0, 0.0), (0.1, -0.1, 0.0, 0.5, 0.0, 0.0))
    plant = Plant(STUDY.vehicle, STUDY.config.gyro, STUDY.envelope)
    config = STUDY.controller_config("smc")
    tracked = evaluate_task(Task("smc", config, states, ev.duration, ev.dt, plant, reference=ev.reference()))
    regulated = evaluate_task(Task("smc", config, states, ev.duration, ev.dt, plant))
    ctrl = make_controller("smc", PRM, config, SAT)
    direct = [simulate_attitude(ctrl, PRM, SAT, np.array(s), ev.duration, ev.dt, reference=ev.reference())
              .metrics["L2_x"] for s in states]
    assert tracked.failed == 0 and tracked.L2_x == pytest.approx(float(np.mean(direct)), rel=1e-12)
    assert tracked.L2_x > regulated.L2_x + 1e-3


def test_a_flight_that_ends_before_its_step_has_no_step_metrics() -> None:
    """Nothing after the start: every step metric is undefined (NaN), not a settling time of 0."""
    ref = AttitudeReference(kind="step", axis="roll", amplitude=0.2, start=0.5)
    t = np.linspace(0.0, 0.3, 31)
    out = tracking_metrics(ref, t, np.zeros((31, 3)))
    assert all(math.isnan(out[k]) for k in ("rms_error", "rise_time_s", "overshoot_pct", "settling_time_s")), out
