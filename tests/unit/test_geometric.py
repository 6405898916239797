"""The geometric attitude law on SO(3) (quadctl.controllers.geometric) against closed forms and its Lyapunov function.

The rotation matrices are checked against scipy's (an independent implementation of the
Euler-angle convention), the attitude error against the rotation between the two attitudes
(for R = R_d exp(theta n^), e_R = sin(theta) n), the body-rate map against the inverse of the
plant's own kinematics (eqs. 15-17) and its derivative against finite differences, and the
closed loop on the nonlinear attitude model against the function that Lee et al.'s proof
makes decrease.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quadctl.controllers import make_controller
from quadctl.controllers.geometric import (
    attitude_error,
    body_accelerations,
    body_rates,
    geometric_step,
    rotation,
)
from quadctl.model import euler_kinematics
from quadctl.params import Saturation
from quadctl.sim.attitude import simulate_attitude
from quadctl.study import load_study

STUDY = load_study("corrected")
PRM = STUDY.vehicle.model_params(STUDY.config.gyro)
RNG = np.random.default_rng(11)


def _angles(n: int) -> np.ndarray:
    return RNG.uniform([-1.4, -1.4, -3.1], [1.4, 1.4, 3.1], size=(n, 3))


def _matrix(eta: np.ndarray) -> np.ndarray:
    return np.array(rotation(*eta)).reshape(3, 3)


def test_the_rotation_is_scipys_intrinsic_zyx() -> None:
    for phi, theta, psi in _angles(200):
        expected = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()
        np.testing.assert_allclose(_matrix(np.array([phi, theta, psi])), expected, atol=1e-14)


def test_the_attitude_error_is_the_sine_of_the_rotation_between_the_attitudes() -> None:
    for eta_d in _angles(200):
        Rd = _matrix(eta_d)
        n = RNG.normal(size=3)
        n /= np.linalg.norm(n)
        angle = RNG.uniform(0.0, np.pi)
        R = Rd @ Rotation.from_rotvec(angle * n).as_matrix()
        e = attitude_error(tuple(R.ravel()), tuple(Rd.ravel()))
        np.testing.assert_allclose(e, np.sin(angle) * n, atol=1e-12)
    assert attitude_error(tuple(np.eye(3).ravel()), tuple(np.eye(3).ravel())) == (0.0, 0.0, 0.0)


def test_body_rates_invert_the_plants_euler_kinematics_and_their_derivative_is_exact() -> None:
    for phi, theta, _ in _angles(100):
        rates = RNG.normal(size=3)
        p, q, r = body_rates(phi, theta, *rates)
        back = euler_kinematics(np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta), p, q, r)
        np.testing.assert_allclose(back, rates, rtol=1e-12, atol=1e-12)
        # along eta(t) = eta + eta' t + eta'' t^2 / 2, d/dt W(eta) eta' by central differences
        acc = RNG.normal(size=3)
        h = 1e-6

        def w(t: float, eta: np.ndarray, rates: np.ndarray, acc: np.ndarray) -> np.ndarray:
            e = eta + rates[:2] * t + 0.5 * acc[:2] * t * t
            return np.array(body_rates(e[0], e[1], *(rates + acc * t)))

        eta = np.array([phi, theta])
        numeric = (w(h, eta, rates, acc) - w(-h, eta, rates, acc)) / (2 * h)
        np.testing.assert_allclose(body_accelerations(phi, theta, *rates, *acc), numeric, rtol=1e-6, atol=1e-7)


def test_the_moment_is_lees_law_term_by_term() -> None:
    """At random states and references: M = -k_R e_R - k_W e_W + W x J W - J (W^ R^T R_d W_d - R^T R_d W_d'),
    built here with scipy's rotations and numpy's cross product; U2, U3 = M_x / L, M_y / L, U4 = M_z."""
    c = make_controller("geometric", PRM, None, None)
    c.reset(1e-3)
    J = np.array([PRM.Ix, PRM.Iy, PRM.Iz])
    kR, kW = np.array(c.config.k_R), np.array(c.config.k_Omega)
    for _ in range(200):
        x = np.r_[_angles(1)[0], RNG.normal(size=3) * 5]
        ref = np.r_[_angles(1)[0], RNG.normal(size=3), RNG.normal(size=3) * 10]
        R = Rotation.from_euler("ZYX", x[2::-1]).as_matrix()
        Rd = Rotation.from_euler("ZYX", ref[2::-1]).as_matrix()
        e_R = 0.5 * np.array([(Rd.T @ R - R.T @ Rd)[2, 1], (Rd.T @ R - R.T @ Rd)[0, 2], (Rd.T @ R - R.T @ Rd)[1, 0]])
        wd = np.array(body_rates(ref[0], ref[1], *ref[3:6]))
        dwd = np.array(body_accelerations(ref[0], ref[1], *ref[3:6], *ref[6:9]))
        w = x[3:6]
        m = -kR * e_R - kW * (w - R.T @ Rd @ wd) + np.cross(w, J * w) - J * (np.cross(w, R.T @ Rd @ wd)
                                                                            - R.T @ Rd @ dwd)
        np.testing.assert_allclose(c.command(0.0, x, ref), [m[0] / PRM.arm_length, m[1] / PRM.arm_length, m[2]],
                                   rtol=1e-10, atol=1e-12)


def test_the_compiled_step_is_the_python_command() -> None:
    c = make_controller("geometric", PRM, None, None)
    c.reset(1e-3)
    k = c.kernel()
    x, ref = np.r_[0.3, -0.2, 1.0, 2.0, -1.0, 0.5], np.r_[0.1, 0.05, -0.4, 0.2, 0.0, 0.1, 0.0, 1.0, 0.0]
    out = np.zeros(3)
    geometric_step.py_func(0.0, x, ref, k.params, k.state, out)
    np.testing.assert_array_equal(c.command(0.0, x, ref), out)


@pytest.mark.parametrize("eta0", [(1.2, -0.9, 2.5), (0.35, 0.35, 0.35)])
def test_lees_function_decreases_on_the_nonlinear_model(eta0: tuple[float, float, float]) -> None:
    """Equal gains, a constant reference, saturation far away: V = 1/2 W^T J W + k_R Psi, Psi = 1/2 tr(I - R_d^T R),
    decreases at every step of the RK4 flight of eqs. (12)-(17) (rotor gyroscopics and drag included, which
    the law does not cancel: the first is orthogonal to W, the second dissipates) and the attitude converges.
    (Every gyroscopic moment is orthogonal to W, so this does not test the law's W x J W term; the term-by-term
    test does.)"""
    k_R, k_W = 1.0, 0.12
    config = {"k_R": [k_R] * 3, "k_Omega": [k_W] * 3}
    from quadctl.controllers.registry import controller_class

    cls = controller_class("geometric")
    c = cls(PRM, cls.Config(**{k: tuple(v) for k, v in config.items()}), None)
    wide = Saturation((-1e9,) * 4, (1e9,) * 4)
    ref = np.r_[0.2, -0.1, 0.5, np.zeros(6)]
    run = simulate_attitude(c, PRM, wide, np.r_[eta0, 4.0, -3.0, 2.0], 4.0, 1e-3, ref=ref)
    assert run.outcome.ok, run.outcome
    Rd = _matrix(ref[:3])
    J = np.array([PRM.Ix, PRM.Iy, PRM.Iz])
    V = np.array([0.5 * (J * s[3:6]) @ s[3:6] + k_R * 0.5 * np.trace(np.eye(3) - Rd.T @ _matrix(s[:3]))
                  for s in run.x])
    assert np.all(np.diff(V) <= 1e-12 * V[0]), np.max(np.diff(V))
    assert V[-1] < 1e-6 * V[0]
    np.testing.assert_allclose(run.x[-1, :3], ref[:3], atol=1e-3)
