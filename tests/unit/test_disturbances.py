"""Disturbance and fault models of the closed loop (issue 5) against their closed forms.

Each expectation is derived here from the model's definition, not read from
the code: the drag law on the airspeed, the exact first-order lag, the mixer
of eq. (18) with one rotor's coefficients scaled, the hover acceleration of a
heavier vehicle, the shift of a transport delay, the statistics of white
noise. The closed-loop tests fly short flights at dt = 1 ms.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from quadctl.actuators import (
    motor_params,
    motors_step,
    realised_inputs,
    rotor_lag,
    rotor_speed_commands,
)
from quadctl.controllers import make_controller
from quadctl.controllers.base import AttitudeController
from quadctl.disturbances import Disturbances, Envelope, Motors, Payload, SensorNoise, run_streams
from quadctl.errors import ConfigError
from quadctl.mixer import mixer_matrix
from quadctl.model import derivatives_held, derivatives_into, hold, hover_input
from quadctl.outer_loop import OuterLoop, OuterLoopConfig
from quadctl.sim.closed_loop import simulate_track
from quadctl.study import load_study
from quadctl.trajectories import from_callable
from quadctl.wind import ConstantWind, DrydenTurbulence

STUDY = load_study("corrected")
PRM = STUDY.vehicle.model_params(STUDY.config.gyro)
SAT = STUDY.vehicle.saturation
LOWER, UPPER = SAT.arrays()
DT = 1e-3
HOVER_W = math.sqrt(PRM.mass * PRM.gravity / (4.0 * PRM.thrust_coeff))  # rad/s, each rotor at hover


def wind_derivatives(x: np.ndarray, u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """dx/dt in the wind w (3,) or (3, N) m/s: the compiled loops' held-input model, run in Python."""
    out = np.empty_like(x)
    derivatives_held(x, hold(u, PRM, w[0], w[1], w[2]), PRM, out)
    return out


def still(name: str = "still"):  # noqa: ANN201
    return from_callable(lambda t: (0.0, 0.0, 0.0), name)


def lqr():  # noqa: ANN201
    return make_controller("lqr", PRM, STUDY.controller_config("lqr"), SAT)


def fly(duration: float, trajectory=None, outer=None, controller=None, **kw):  # noqa: ANN001, ANN201
    """A closed-loop flight of the LQR inner loop (compiled) unless told otherwise."""
    return simulate_track(
        lqr() if controller is None else controller,
        OuterLoop(PRM, STUDY.outer_loop) if outer is None else outer,
        PRM, SAT, still() if trajectory is None else trajectory, duration, DT, **kw,
    )


# --- wind: the drag acts on the airspeed -------------------------------------------------------

state = arrays(np.float64, 12, elements=st.floats(-3.0, 3.0))
wind3 = arrays(np.float64, 3, elements=st.floats(-15.0, 15.0))


@given(state, wind3)
def test_wind_enters_the_drag_only(x: np.ndarray, w: np.ndarray) -> None:
    u = hover_input(PRM) + np.array([0.5, 0.1, -0.1, 0.01])
    still_air = np.empty(12)
    derivatives_into(x, u, PRM, still_air)
    windy = wind_derivatives(x, u, w)
    # the kinematics keep the ground velocity, the rotation does not see the wind
    same = [0, 1, 2, 6, 7, 8, 9, 10, 11]
    np.testing.assert_array_equal(windy[same], still_air[same])
    # m R'' changes by exactly + K_d^L V_wind (linear drag on R' - V_wind)
    force = PRM.mass * (windy[3:6] - still_air[3:6])
    np.testing.assert_allclose(force, PRM.lin_drag * w, rtol=1e-12, atol=1e-12)


@given(state)
def test_zero_wind_is_bit_identical_to_still_air(x: np.ndarray) -> None:
    u = hover_input(PRM) + np.array([0.3, -0.05, 0.02, 0.001])
    a = np.empty(12)
    derivatives_into(x, u, PRM, a)
    assert a.tobytes() == wind_derivatives(x, u, np.zeros(3)).tobytes()


def test_mean_wind_force_on_a_vehicle_held_still_is_the_drag_law() -> None:
    """Hover thrust, level attitude, zero ground speed: the only net force is K_d^L V_wind, so its mean
    over a turbulent series is K_d^L times the mean wind (and K_d^L W for a constant wind W)."""
    x = np.zeros(12)
    u = hover_input(PRM)
    t = np.arange(0.0, 60.0, 0.01)
    steady = (3.0, -2.0, 0.5)
    for model in (ConstantWind(velocity=steady), DrydenTurbulence(mean_wind=steady)):
        w = model.sample(t, np.random.default_rng(3))
        acc = wind_derivatives(np.repeat(x[:, None], t.size, axis=1), u, w.T)[3:6]
        acc[2] -= PRM.gravity - u[0] / PRM.mass  # gravity and hover thrust, which balance to rounding
        force = PRM.mass * acc.mean(axis=1)
        np.testing.assert_allclose(force, PRM.lin_drag * w.mean(axis=0), rtol=1e-12, atol=1e-12)
    assert np.ptp(w[:, 0]) > 1.0  # the turbulent case is not constant
    const = wind_derivatives(x, u, np.array(steady))
    np.testing.assert_allclose(PRM.mass * const[3:6] - [0.0, 0.0, PRM.mass * PRM.gravity - u[0]],
                               PRM.lin_drag * np.array(steady), rtol=1e-12, atol=1e-15)


def test_constant_wind_is_held_against_by_the_integrators() -> None:
    """The outer loop's integral action rejects a steady wind: the vehicle ends back at zero ground speed."""
    run = fly(8.0, disturbances=Disturbances(wind=ConstantWind(velocity=(3.0, 0.0, 0.0))))
    assert run.status == "ok"
    np.testing.assert_allclose(run.x[-1, 3:6], 0.0, atol=5e-3)
    # at rest the wind pushes with K_d^L W along +X; the thrust's horizontal part -sin(theta) U1 cancels it
    # (eq. 9 with phi = psi = 0), i.e. the vehicle pitches up into the wind
    np.testing.assert_allclose(run.u[-2, 0] * math.sin(run.x[-1, 7]), PRM.lin_drag * 3.0, rtol=0.02)


# --- rotors -------------------------------------------------------------------------------------


def test_default_motors_are_ideal_and_skipped() -> None:
    assert not motor_params(Motors(), DT).active
    assert motor_params(Motors(tau=0.02), DT).active
    assert motor_params(Motors(failed_rotor=2, effectiveness=0.5), DT).active
    assert not motor_params(Motors(failed_rotor=2), DT).active  # effectiveness 1: nothing fails


@pytest.mark.parametrize(("tau", "dt"), [(0.05, 1e-3), (0.033, 1e-3), (0.02, 2.5e-4)])
def test_rotor_lag_reaches_63_percent_of_a_step_in_tau(tau: float, dt: float) -> None:
    mp = motor_params(Motors(tau=tau), dt)
    w = np.zeros(4)
    target = np.array([400.0, 500.0, 600.0, 700.0])
    n = tau / dt
    for _ in range(int(round(n))):
        rotor_lag(w, target, mp.alpha)
    # the exact ZOH solution 1 - exp(-t / tau) at t = round(n) dt; at t = tau it is 1 - e^-1 = 63.2 %
    expected = 1.0 - math.exp(-round(n) * dt / tau)
    np.testing.assert_allclose(w / target, expected, rtol=1e-12)
    if abs(n - round(n)) < 1e-9:
        np.testing.assert_allclose(w / target, 1.0 - math.exp(-1.0), rtol=1e-12)


def test_rotor_speed_limits_clip_the_speeds() -> None:
    w_min, w_max = 200.0, 800.0
    out = np.empty(4)
    # a roll command that asks rotor 4 for a negative squared speed and rotor 2 for more than w_max
    u = np.array([PRM.thrust_coeff * (600.0**2 * 2 + 900.0**2), PRM.thrust_coeff * 900.0**2, 0.0, 0.0])
    s = np.linalg.solve(mixer_matrix(PRM.thrust_coeff, PRM.drag_coeff), u)
    assert s[3] < 0.0 and math.sqrt(s[1]) > w_max
    rotor_speed_commands(u, PRM, w_min, w_max, out)
    expected = np.clip(np.sqrt(np.maximum(s, 0.0)), w_min, w_max)
    np.testing.assert_allclose(out, expected, rtol=1e-12)
    assert out[3] == w_min and out[1] == w_max
    # no limits: the inverse mixer, eq. (18)
    u_ok = mixer_matrix(PRM.thrust_coeff, PRM.drag_coeff) @ (np.array([500.0, 550.0, 600.0, 650.0]) ** 2)
    rotor_speed_commands(u_ok, PRM, 0.0, math.inf, out)
    np.testing.assert_allclose(out, [500.0, 550.0, 600.0, 650.0], rtol=1e-12)


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_loss_of_effectiveness_scales_that_rotors_thrust_and_torque(rotor: int) -> None:
    e = 0.6
    w = np.array([500.0, 550.0, 600.0, 650.0])
    out = np.empty(4)
    realised_inputs(w, PRM.thrust_coeff, PRM.drag_coeff, PRM.layout, rotor - 1, e, out)
    # M_bd(b_i, d_i) of eq. (18): column i of the mixer scaled by e
    scale = np.ones(4)
    scale[rotor - 1] = e
    expected = mixer_matrix(PRM.thrust_coeff, PRM.drag_coeff) @ (scale * w**2)
    np.testing.assert_allclose(out, expected, rtol=1e-12, atol=1e-15)
    # the rotor's thrust b_i w_i^2 is the factor e times the healthy one
    healthy = np.empty(4)
    realised_inputs(w, PRM.thrust_coeff, PRM.drag_coeff, PRM.layout, -1, e, healthy)
    assert healthy[0] - out[0] == pytest.approx((1.0 - e) * PRM.thrust_coeff * w[rotor - 1] ** 2, rel=1e-12)


def test_motor_step_applies_the_fault_from_its_time_on() -> None:
    mp = motor_params(Motors(failed_rotor=3, effectiveness=0.25, failure_time=1.0), DT)
    u = hover_input(PRM)
    w, w_cmd, out = np.full(4, HOVER_W), np.empty(4), np.empty(4)
    motors_step(0.999, u, mp, PRM, PRM, w, w_cmd, out)
    np.testing.assert_allclose(out, u, rtol=1e-12, atol=1e-12)  # healthy: M_bd M_bd^-1 u
    motors_step(1.0, u, mp, PRM, PRM, w, w_cmd, out)
    lost = 0.75 * PRM.thrust_coeff * HOVER_W**2
    np.testing.assert_allclose(out[0], u[0] - lost, rtol=1e-12)
    np.testing.assert_allclose(out[2], lost, rtol=1e-12)  # U3 = b_1 w_1^2 - b_3 w_3^2 no longer balances
    np.testing.assert_allclose(out[3], -0.75 * PRM.drag_coeff * HOVER_W**2, rtol=1e-12)


def test_a_rotor_lag_in_the_closed_loop_delays_the_realised_thrust() -> None:
    """The realised U1 of a lagged rotor set approaches the commanded one like the first-order lag."""
    tau = 0.05
    ideal = fly(0.5, trajectory=from_callable(lambda t: (0.0, 0.0, -1.0), "climb"))
    lagged = fly(0.5, trajectory=from_callable(lambda t: (0.0, 0.0, -1.0), "climb"),
                 disturbances=Disturbances(motors=Motors(tau=tau)))
    assert lagged.status == "ok"
    # the first command is the same (same state at t = 0); its realisation moves 1 - exp(-dt/tau) of the way
    np.testing.assert_array_equal(lagged.u_cmd[0], ideal.u_cmd[0])
    hover = PRM.mass * PRM.gravity
    cmd = min(max(lagged.u_cmd[0, 0], LOWER[0]), UPPER[0])
    w0, w_target = HOVER_W, math.sqrt(cmd / (4 * PRM.thrust_coeff))
    w1 = w0 + (1 - math.exp(-DT / tau)) * (w_target - w0)
    assert lagged.u[0, 0] == pytest.approx(4 * PRM.thrust_coeff * w1**2, rel=1e-12)
    assert hover < lagged.u[0, 0] < cmd


# --- payload ------------------------------------------------------------------------------------


@pytest.mark.parametrize("dm", [0.3, -0.2])
def test_payload_changes_the_hover_acceleration_by_the_closed_form(dm: float) -> None:
    """Thrust held at the design hover U1 = m g: from the switch on, Z'' = ((m + dm) g - U1 - K v) / (m + dm).

    The outer loop with zero gains commands U1 = m g and a level attitude, the
    LQR holds it (zero error, zero command); so the vertical speed after the
    switch at t_s is the linear ODE's solution v(t) = (a0 / c)(1 - exp(-c (t - t_s))),
    a0 = g - U1 / (m + dm), c = K_d^L / (m + dm).
    """
    t_s = 0.5
    frozen = OuterLoop(PRM, OuterLoopConfig(kp=(0.0,) * 3, ki=(0.0,) * 3, kd=(0.0,) * 3))
    run = fly(1.5, outer=frozen, disturbances=Disturbances(payload=Payload(time=t_s, mass=dm)))
    assert run.status == "ok"
    u1 = run.u[0, 0]
    assert u1 == pytest.approx(PRM.mass * PRM.gravity, rel=1e-15)
    before = run.t < t_s
    np.testing.assert_allclose(run.x[before, 5], 0.0, atol=1e-12)
    m2 = PRM.mass + dm
    a0 = (m2 * PRM.gravity - u1) / m2
    c = PRM.lin_drag / m2
    after = run.t >= t_s
    v = a0 / c * (1.0 - np.exp(-c * (run.t[after] - t_s)))
    np.testing.assert_allclose(run.x[after, 5], v, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(run.x[:, [3, 4, 6, 7, 8]], 0.0, atol=1e-12)


def test_payload_leaving_no_mass_is_refused() -> None:
    with pytest.raises(ConfigError, match="payload"):
        fly(0.1, disturbances=Disturbances(payload=Payload(time=0.0, mass=-PRM.mass)))


# --- control delay ------------------------------------------------------------------------------


@pytest.mark.parametrize("steps", [1, 7])
def test_delay_shifts_the_applied_command_by_delay_over_dt_steps(steps: int) -> None:
    helix = from_callable(lambda t: (-np.sin(t), np.cos(t), -1.0 + 0 * t), "helix")
    run = fly(1.0, trajectory=helix, disturbances=Disturbances(delay=steps * DT))
    assert run.status == "ok"
    held = np.clip(run.u_cmd[:-1], LOWER, UPPER)
    np.testing.assert_array_equal(run.u[steps:-1], held[: held.shape[0] - steps])
    hover = np.clip([PRM.mass * PRM.gravity, 0.0, 0.0, 0.0], LOWER, UPPER)
    np.testing.assert_array_equal(run.u[:steps], np.tile(hover, (steps, 1)))
    # and the flight differs from the undelayed one
    assert not np.array_equal(run.x, fly(1.0, trajectory=helix).x)


def test_delay_must_be_whole_steps() -> None:
    with pytest.raises(ConfigError, match="whole number of steps"):
        fly(0.1, disturbances=Disturbances(delay=1.5 * DT))


# --- sensor noise -------------------------------------------------------------------------------


class Recorder(AttitudeController):
    """A Python controller that records what it measures and commands a level attitude (LQR-like gains)."""

    name = "recorder"

    def __init__(self) -> None:
        super().__init__(PRM)
        self.seen: list[np.ndarray] = []

    def reset(self, dt: float) -> None:  # noqa: D102, ARG002
        self.seen = []

    def command(self, t: float, x: np.ndarray, ref: np.ndarray) -> np.ndarray:  # noqa: D102, ARG002
        self.seen.append(np.array(x))
        return -np.array([0.5, 0.5, 0.05]) * (x[:3] - ref[:3]) - np.array([0.05, 0.05, 0.01]) * x[3:]


def test_sensor_noise_on_angles_and_rates_has_the_configured_deviation() -> None:
    noise = SensorNoise(angles=0.01, rates=0.2)
    rec = Recorder()
    run = fly(2.0, controller=rec, engine="python", disturbances=Disturbances(sensor_noise=noise), seed=11)
    assert run.status == "ok"
    seen = np.array(rec.seen)
    err = seen - run.x[:-1, 6:12]  # the controller is called at every step, on the state at t_k
    assert abs(err[:, :3].std() / 0.01 - 1.0) < 0.05 and abs(err[:, 3:].std() / 0.2 - 1.0) < 0.05
    assert abs(err.mean(axis=0)).max() < 4 * 0.2 / math.sqrt(err.shape[0])
    # independent across components and steps
    assert abs(np.corrcoef(err[:-1, 0], err[1:, 0])[0, 1]) < 0.1
    assert abs(np.corrcoef(err[:, 0], err[:, 1])[0, 1]) < 0.1
    # the same seed gives the same noise, another seed other noise
    again = Recorder()
    fly(2.0, controller=again, engine="python", disturbances=Disturbances(sensor_noise=noise), seed=11)
    np.testing.assert_array_equal(np.array(again.seen), seen)
    other = Recorder()
    fly(2.0, controller=other, engine="python", disturbances=Disturbances(sensor_noise=noise), seed=12)
    assert not np.allclose(np.array(other.seen)[1:], seen[1:])


def test_velocity_noise_reaches_the_outer_loop_with_the_configured_deviation() -> None:
    """With Kp = 1 and no I, D the outer loop commands a = v_ref - v_meas = -v_meas (still reference),
    which the nonsingular inversion logs as U1 = m |(a1, a2, g - a3)| and the angles; invert it back."""
    sigma = 0.1
    outer = OuterLoop(PRM, OuterLoopConfig(kp=(1.0,) * 3, ki=(0.0,) * 3, kd=(0.0,) * 3))
    run = fly(3.0, outer=outer, disturbances=Disturbances(sensor_noise=SensorNoise(velocity=sigma)), seed=5)
    assert run.status == "ok"
    f = run.u_cmd[:-1, 0] / PRM.mass
    phi, theta = run.att_ref[:-1, 0], run.att_ref[:-1, 1]
    horizontal = f * np.cos(phi)
    a = np.column_stack(
        [-horizontal * np.sin(theta), f * np.sin(phi), PRM.gravity - horizontal * np.cos(theta)]
    )
    err = -a - run.x[:-1, 3:6]
    np.testing.assert_allclose(err.std(axis=0) / sigma, 1.0, atol=0.05)
    assert abs(err.mean(axis=0)).max() < 4 * sigma / math.sqrt(err.shape[0])


def test_compiled_and_python_engines_draw_the_same_noise() -> None:
    """numba draws from a NumPy Generator with NumPy's algorithms, so both engines fly the same noisy run."""
    dist = Disturbances(sensor_noise=SensorNoise(angles=0.005, rates=0.05, velocity=0.05))
    runs = [fly(0.5, engine=e, disturbances=dist, seed=3) for e in ("compiled", "python")]
    np.testing.assert_array_equal(runs[0].x, runs[1].x)
    assert not np.array_equal(runs[0].x, fly(0.5, disturbances=dist, seed=4).x)


def test_run_streams_are_reproducible_and_independent() -> None:
    (w1, n1), (w2, n2), (_w3, n3) = run_streams(7), run_streams(7), run_streams(8)
    a, b, c = n1.standard_normal(5), n2.standard_normal(5), n3.standard_normal(5)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    np.testing.assert_array_equal(w1.standard_normal(5), w2.standard_normal(5))
    assert not np.array_equal(w1.standard_normal(5), n1.standard_normal(5))  # wind and noise streams differ
    with pytest.raises(ConfigError, match="seed"):
        run_streams(-1)


# --- envelope -----------------------------------------------------------------------------------


def test_envelope_failures_name_their_reason_and_time() -> None:
    helix = from_callable(lambda t: (-np.sin(t), np.cos(t), -1.0 + 0 * t), "helix")
    tilt = fly(3.0, trajectory=helix, envelope=Envelope(max_tilt_deg=2.0))
    assert tilt.status == "failed" and "tilt" in tilt.reason
    assert np.rad2deg(np.max(np.abs(tilt.x[-1, 6:8]))) > 2.0 >= np.rad2deg(np.max(np.abs(tilt.x[:-1, 6:8])))
    assert f"t = {tilt.t[-1]:.4f} s" in tilt.reason
    far = fly(3.0, trajectory=helix, envelope=Envelope(max_position_error=0.01))
    assert far.status == "failed" and "position" in far.reason
    dist = np.linalg.norm(far.x[:, :3] - helix.position(far.t), axis=1)
    assert dist[-1] > 0.01 >= dist[:-1].max()
    assert fly(3.0, trajectory=helix, envelope=Envelope()).status == "ok"


def test_a_dead_rotor_is_a_failed_run_not_an_exception() -> None:
    dead = Motors(failed_rotor=1, effectiveness=0.0, failure_time=0.5)
    run = fly(5.0, disturbances=Disturbances(motors=dead), envelope=Envelope())
    assert run.status == "failed" and run.t[-1] < 5.0
