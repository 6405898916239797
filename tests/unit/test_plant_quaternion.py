"""Rung 2 of the plant ladder (:mod:`quadctl.plants.rigid_body`) against rung 1 (:mod:`quadctl.model`).

Where the Euler angles are defined the quaternion rigid body is the paper's model: the same derivative
at random states (the Euler rates recovered from the quaternion's rate by differentiating the angles'
extraction, not by eqs. 15-17) and the same RK4 flight, up to RK4's truncation error on two parametrisations
of one motion (O(dt^4), measured on a lap of the helix). Through 90 deg of pitch, where rung 1 is
singular, it follows a closed-form pitch loop; torque-free, it conserves the angular momentum in the
inertial frame and the rotational kinetic energy.
"""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from quadctl.controllers import make_controller
from quadctl.errors import ConfigError
from quadctl.model import HeldInput, derivatives_held, euler_rates_to_body_rates, hold, rotation_body_to_inertial
from quadctl.outer_loop import OuterLoop
from quadctl.params import ModelParams, Vehicle
from quadctl.plants import quaternion as quat
from quadctl.plants import rigid_body as rb
from quadctl.sim.closed_loop import TrackRun, simulate_track
from quadctl.study import load_study
from quadctl.trajectories import AscentHelix

N_STATES = 2000
MAX_PITCH = np.radians(85.0)
DT = 1e-3
STEPS = 2000  # 2 s


@njit(cache=False)
def rung1_held(x, h, prm, out):  # noqa: ANN001, ANN201
    """Rung 1's held kernel, compiled as the flight loop compiles it."""
    derivatives_held(x, h, prm, out)


@njit(cache=False)
def compiled_maps(x12, x13, dx13, out13, out12, dout12):  # noqa: ANN001, ANN201
    """The state and derivative maps compiled by numba (they are the pipeline's, not only Python's)."""
    rb.quaternion_state_into(x12, out13)
    rb.euler_state_into(x13, out12)
    rb.euler_derivative_into(x13, dx13, dout12)
    rb.normalise(out13)


def wrap(a: np.ndarray) -> np.ndarray:
    """Angles in (-pi, pi]."""
    return np.angle(np.exp(1j * np.asarray(a)))


def euler_error(x12: np.ndarray, reference: np.ndarray) -> float:
    """The largest difference of two 12-states, angles compared modulo 2 pi."""
    d = x12 - reference
    d[6:9] = wrap(d[6:9])
    return float(np.abs(d).max())


def random_case(rng: np.random.Generator, prm: ModelParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 12-state with |theta| < 85 deg, an input within the text's bounds (Section 2.2) and a wind (m/s)."""
    x = np.concatenate([rng.uniform(-5.0, 5.0, 6), rng.uniform(-np.pi, np.pi, 3), rng.uniform(-10.0, 10.0, 3)])
    x[7] = rng.uniform(-MAX_PITCH, MAX_PITCH)
    mg = prm.mass * prm.gravity
    u = np.array([rng.uniform(0.0, 3.0 * mg), *rng.uniform(-1.5 * mg, 1.5 * mg, 2),
                  rng.uniform(-mg * prm.arm_length, mg * prm.arm_length)])
    return x, u, rng.uniform(-5.0, 5.0, 3)


def rk4(f, x: np.ndarray, h: HeldInput, prm: ModelParams, dt: float) -> np.ndarray:  # noqa: ANN001
    """One classic RK4 step of the kernel f(x, h, prm, out), the same arithmetic for every rung."""
    k = [np.empty_like(x) for _ in range(4)]
    f(x, h, prm, k[0])
    f(x + 0.5 * dt * k[0], h, prm, k[1])
    f(x + 0.5 * dt * k[1], h, prm, k[2])
    f(x + dt * k[2], h, prm, k[3])
    return x + dt / 6.0 * (k[0] + 2.0 * (k[1] + k[2]) + k[3])


# --- conversions ----------------------------------------------------------------------------------------------


def test_quaternion_rotation_is_eq_1() -> None:
    rng = np.random.default_rng(1)
    for phi, theta, psi in rng.uniform(-np.pi, np.pi, (200, 3)):
        q = np.array(quat.from_euler(phi, theta, psi))
        assert abs(np.linalg.norm(q) - 1.0) < 1e-15
        expected = rotation_body_to_inertial(phi, theta, psi)
        for scale in (1.0, -2.5):  # any norm, either sign: the rotation of q / |q|
            r = np.array(quat.rotation(*(scale * q))).reshape(3, 3)
            np.testing.assert_allclose(r, expected, rtol=0, atol=2e-15)
            np.testing.assert_allclose(quat.body_z(*(scale * q)), expected[:, 2], rtol=0, atol=2e-15)


def test_euler_angles_round_trip() -> None:
    rng = np.random.default_rng(2)
    for _ in range(500):
        angles = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(-MAX_PITCH, MAX_PITCH), rng.uniform(-np.pi, np.pi)])
        q = np.array(quat.from_euler(*angles))
        for scale in (1.0, -0.3, 7.0):
            np.testing.assert_allclose(wrap(np.array(quat.to_euler(*(scale * q))) - angles), 0.0, atol=1e-14)


def test_euler_angles_near_the_singularity_rebuild_the_rotation() -> None:
    """At and next to theta = +-90 deg (where phi and psi are ill-conditioned, only phi -+ psi is defined at it)
    the angles returned rebuild the same rotation, and theta is right."""
    rng = np.random.default_rng(7)
    for offset in (0.0, 1e-12, 1e-9, 1e-6, 1e-3):
        for sign in (1.0, -1.0):
            theta = sign * (np.pi / 2 - offset)
            q = quat.from_euler(rng.uniform(-np.pi, np.pi), theta, rng.uniform(-np.pi, np.pi))
            angles = quat.to_euler(*q)
            assert abs(angles[1] - theta) < 1e-8  # theta is accurate to sqrt(eps) at the lock itself
            np.testing.assert_allclose(rotation_body_to_inertial(*angles), np.array(quat.rotation(*q)).reshape(3, 3),
                                       rtol=0, atol=1e-15)


def test_kinematics_preserve_the_norm_and_give_the_euler_rates_of_eq_2() -> None:
    """q' . q = 0, and the Euler rates read from q' are T_R^-1 Delta (T_R of eq. 2), at random attitudes."""
    rng = np.random.default_rng(3)
    for _ in range(500):
        phi, theta, psi = rng.uniform(-np.pi, np.pi), rng.uniform(-MAX_PITCH, MAX_PITCH), rng.uniform(-np.pi, np.pi)
        rates = rng.uniform(-10.0, 10.0, 3)
        q = np.array(quat.from_euler(phi, theta, psi))
        qd = np.array(quat.kinematics(*q, *rates))
        assert abs(q @ qd) < 1e-14
        expected = np.linalg.solve(euler_rates_to_body_rates(phi, theta), rates)
        np.testing.assert_allclose(quat.euler_rates(*q, *qd), expected, rtol=0, atol=1e-11 * np.abs(expected).max())


def test_state_maps_round_trip_and_compile() -> None:
    rng = np.random.default_rng(4)
    for _ in range(100):
        x12 = np.concatenate([rng.uniform(-5.0, 5.0, 6), rng.uniform(-np.pi, np.pi, 3), rng.uniform(-9.0, 9.0, 3)])
        x12[7] = rng.uniform(-MAX_PITCH, MAX_PITCH)
        x13 = rb.quaternion_state(x12)
        assert euler_error(rb.euler_state(x13), x12) < 1e-14
        np.testing.assert_allclose(rb.quaternion_state(rb.euler_state(x13)), x13, atol=1e-15)
        dx13 = rng.normal(size=13)
        scaled = x13.copy()
        scaled[6:10] *= -3.0  # the same attitude
        out13, out12, dout12 = np.empty(13), np.empty(12), np.empty(12)
        compiled_maps(x12, scaled, dx13, out13, out12, dout12)
        np.testing.assert_allclose(out13, x13, atol=1e-15)
        assert euler_error(out12, x12) < 1e-14
        np.testing.assert_allclose(dout12, rb.euler_derivative(scaled, dx13), rtol=1e-14, atol=1e-14)


def test_normalise_scales_the_quaternion_only() -> None:
    x = np.arange(1.0, 14.0)
    rb.normalise(x)
    assert abs(np.linalg.norm(x[6:10]) - 1.0) < 1e-15
    np.testing.assert_array_equal(x[:6], np.arange(1.0, 7.0))
    np.testing.assert_array_equal(x[10:], np.arange(11.0, 14.0))
    np.testing.assert_allclose(x[6:10], np.arange(7.0, 11.0) / np.linalg.norm(np.arange(7.0, 11.0)))


# --- rung 2 equals rung 1 where both are defined ----------------------------------------------------------------


@pytest.mark.parametrize("gyro", ["vector", "printed", "reaction"])
def test_derivative_equals_rung_1_at_random_states(vehicle: Vehicle, gyro: str) -> None:
    """2000 random states, inputs and winds: d/dt of rung 2 mapped to the 12-state is rung 1's, to 1e-9 of its
    largest entry (measured: 2e-15)."""
    prm = vehicle.model_params(gyro=gyro)
    rng = np.random.default_rng(5)
    worst = 0.0
    for _ in range(N_STATES):
        x12, u, wind = random_case(rng, prm)
        h = hold(u, prm, *wind)
        d12 = np.empty(12)
        rung1_held(x12, h, prm, d12)
        x13 = rb.quaternion_state(x12)
        d13 = rb.derivatives(x13, u, prm, wind)
        worst = max(worst, float(np.abs(rb.euler_derivative(x13, d13) - d12).max() / np.abs(d12).max()))
    assert worst < 1e-9, worst


def test_rk4_flight_equals_rung_1(vehicle: Vehicle) -> None:
    """Five 2 s RK4 flights of both rungs at dt = 0.5 ms, the same random input each 10 ms and a wind: the same
    trajectory to 1e-9 (measured: 3e-11; 5e-10 at 1 ms, RK4's truncation error on the two parametrisations,
    see the helix below), angles modulo 2 pi, with rung 2 renormalised after each step."""
    prm = vehicle.model_params()
    rng = np.random.default_rng(6)
    mg = prm.mass * prm.gravity
    dt = 0.5 * DT
    for _ in range(5):
        x12 = np.concatenate([rng.uniform(-1.0, 1.0, 6), rng.uniform(-1.0, 1.0, 3), rng.uniform(-3.0, 3.0, 3)])
        x13 = rb.quaternion_state(x12)
        wind = rng.uniform(-3.0, 3.0, 3)
        worst = pitch = 0.0
        for k in range(2 * STEPS):
            if k % 20 == 0:
                u = np.array([rng.uniform(0.8 * mg, 1.2 * mg), *rng.uniform(-0.5, 0.5, 2), rng.uniform(-0.05, 0.05)])
                h = hold(u, prm, *wind)
            x12 = rk4(rung1_held, x12, h, prm, dt)
            x13 = rk4(rb.derivatives_held_kernel, x13, h, prm, dt)
            rb.normalise(x13)
            worst = max(worst, euler_error(rb.euler_state(x13), x12))
            pitch = max(pitch, abs(x12[7]))
        assert pitch < MAX_PITCH  # the comparison stayed where rung 1 is defined
        assert worst < 1e-9, worst


def replay_on_rung_2(run: TrackRun, prm: ModelParams, dt: float) -> float:
    """The largest difference between rung 1's logged states and rung 2 flown from the same start on the inputs
    the plant received (``run.u``), angles modulo 2 pi."""
    x = rb.quaternion_state(run.x[0])
    worst = 0.0
    for k in range(run.x.shape[0] - 1):
        x = rk4(rb.derivatives_held_kernel, x, hold(run.u[k], prm, 0.0, 0.0, 0.0), prm, dt)
        rb.normalise(x)
        worst = max(worst, euler_error(rb.euler_state(x), run.x[k + 1]))
    return worst


def test_helix_of_rung_1_replayed_on_rung_2() -> None:
    """The paper's closed loop (LQR inner loop, eqs. 56-61 outer loop) flies rung 1 one lap (2 pi s) of the ascent
    helix, trajectory 1; the inputs its plant received, replayed on rung 2, give the same flight to 1e-9 at
    dt = 0.5 ms. What differs is RK4's truncation error on two parametrisations of the same motion: it falls
    as dt^4 (measured over the lap: 1.8e-9 m at 1 ms, 1.1e-10 m at 0.5 ms, a ratio of 16.8)."""
    study = load_study("corrected")
    prm = study.vehicle.model_params(study.config.gyro)
    sat = study.vehicle.saturation
    errors = []
    for dt in (1e-3, 5e-4):
        run = simulate_track(make_controller("lqr", prm, study.controller_config("lqr"), sat),
                             OuterLoop(prm, study.outer_loop), prm, sat, AscentHelix(), 2.0 * np.pi, dt)
        assert run.outcome.status == "ok"
        errors.append(replay_on_rung_2(run, prm, dt))
    assert errors[1] < 1e-9, errors
    assert 12.0 < errors[0] / errors[1] < 20.0, errors  # fourth order: the integrator, not the model


# --- through the singularity --------------------------------------------------------------------------------------


def test_pitch_loop_through_90_degrees(prm: ModelParams) -> None:
    """A constant pitch input from hover, no gyroscopic term: p = r = 0 and q' = (L U3 - K_d^R q) / I_y, so
    theta(t) = q_ss (t - tau (1 - exp(-t / tau))), tau = I_y / K_d^R, and q = (cos theta/2, 0, sin theta/2, 0).
    Two seconds pass 90 deg of pitch (and 180, 270, 360); rung 2 follows the closed form to 1e-9 and keeps
    |q| = 1 to 1e-9 even without renormalisation (measured: 1.5e-10 and 3.5e-11)."""
    prm = prm._replace(rotor_inertia=0.0)
    q_ss = 4.0  # rad/s
    U3 = q_ss * prm.rot_drag / prm.arm_length
    h = hold(np.array([prm.mass * prm.gravity, 0.0, U3, 0.0]), prm, 0.0, 0.0, 0.0)
    tau = prm.Iy / prm.rot_drag
    x = rb.quaternion_state(np.zeros(12))
    worst = drift = 0.0
    for k in range(1, STEPS + 1):
        x = rk4(rb.derivatives_held_kernel, x, h, prm, DT)  # not renormalised
        t = k * DT
        theta = q_ss * (t - tau * (1.0 - np.exp(-t / tau)))
        expected = np.array([np.cos(0.5 * theta), 0.0, np.sin(0.5 * theta), 0.0])
        worst = max(worst, float(np.abs(x[6:10] - expected).max()))
        drift = max(drift, abs(float(np.linalg.norm(x[6:10])) - 1.0))
    assert np.all(np.isfinite(x))
    assert theta > 2.0 * np.pi
    assert worst < 1e-9, worst
    assert drift < 1e-9, drift
    rb.normalise(x)
    assert abs(np.linalg.norm(x[6:10]) - 1.0) < 1e-15


@pytest.mark.parametrize(("gyro", "rotor_momentum"), [("vector", 1.0), ("reaction", -1.0)])
@pytest.mark.parametrize("omega_r", [0.0, 400.0])
def test_torque_free_tumble_conserves_momentum_and_energy(prm_asym_nodrag: ModelParams, gyro: str,
                                                          rotor_momentum: float, omega_r: float) -> None:
    """No moment and no rotational drag, three distinct inertias, a tumble from 90 deg of pitch: the
    angular momentum in the inertial frame, R(q) (I Delta + s I_R omega_r e_z) with the reading's rotor momentum
    sign s, and 1/2 Delta^T I Delta are constant to 1e-9 (relative) over 2 s (measured: 3e-11, 2e-12). eq. (19)'s
    omega_r is held as given: the reading's gyroscopic moment is -Delta x (s I_R omega_r e_z), which does no work."""
    from quadctl.params import GYRO_READINGS

    p_sign, q_sign = GYRO_READINGS[gyro]
    prm = prm_asym_nodrag._replace(gyro_p_sign=p_sign, gyro_q_sign=q_sign)
    inertia = np.diag([prm.Ix, prm.Iy, prm.Iz])
    h = HeldInput(prm.mass * prm.gravity, 0.0, 0.0, 0.0, omega_r, 0.0, 0.0, 0.0)
    x = np.zeros(13)
    x[6:10] = quat.from_euler(0.3, np.pi / 2, 0.1)  # start at the singularity of rung 1
    x[10:13] = (3.0, 5.0, -2.0)

    def invariants(x: np.ndarray) -> tuple[np.ndarray, float]:
        rates = x[10:13]
        body = inertia @ rates + rotor_momentum * prm.rotor_inertia * omega_r * np.array([0.0, 0.0, 1.0])
        return np.array(quat.rotation(*x[6:10])).reshape(3, 3) @ body, 0.5 * rates @ inertia @ rates

    h0, e0 = invariants(x)
    worst_h = worst_e = 0.0
    for _ in range(STEPS):
        x = rk4(rb.derivatives_held_kernel, x, h, prm, DT)
        rb.normalise(x)
        hk, ek = invariants(x)
        worst_h = max(worst_h, float(np.abs(hk - h0).max() / np.linalg.norm(h0)))
        worst_e = max(worst_e, abs(ek - e0) / e0)
    assert np.all(np.isfinite(x))
    assert worst_h < 1e-9, worst_h
    assert worst_e < 1e-9, worst_e


# --- checked entry points -----------------------------------------------------------------------------------------


def test_entry_points_refuse_bad_arguments(prm: ModelParams) -> None:
    x = rb.quaternion_state(np.zeros(12))
    u = np.array([prm.mass * prm.gravity, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(rb.derivatives(x, u, prm), np.zeros(13), atol=1e-12)  # hover
    with pytest.raises(ConfigError, match="13 finite"):
        rb.derivatives(np.zeros(12), u, prm)
    with pytest.raises(ConfigError, match="zero quaternion"):
        rb.derivatives(np.zeros(13), u, prm)
    with pytest.raises(ConfigError, match="input u"):
        rb.derivatives(x, np.array([np.nan, 0, 0, 0]), prm)
    with pytest.raises(ConfigError, match="wind"):
        rb.derivatives(x, u, prm, wind=np.zeros(2))
    with pytest.raises(ConfigError, match="ModelParams"):
        rb.derivatives(x, u, prm._replace(mass=np.inf))
    with pytest.raises(ConfigError, match="12-state"):
        rb.quaternion_state(np.zeros(13))
    vertical = rb.quaternion_state(np.array([0, 0, 0, 0, 0, 0, 0.0, np.pi / 2, 0.0, 0, 0, 0]))
    vertical[6:10] = (np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0)  # exactly 90 deg: cos theta = 0
    with pytest.raises(ConfigError, match="theta"):
        rb.euler_derivative(vertical, np.zeros(13))
