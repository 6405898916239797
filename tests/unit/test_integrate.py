"""Classic RK4 with zero-order-hold input: agreement with an adaptive reference
integrator, observed order of convergence, and consistency of its entry points."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from quadctl.integrate import rk4_final, rk4_open_loop, rk4_step, rk4_step_batch, rk4_step_inplace
from quadctl.model import (
    attitude_derivatives,
    attitude_derivatives_into,
    derivatives,
    derivatives_into,
    derivatives_into_kernel,
)
from quadctl.params import ModelParams, Vehicle

# A tumbling, translating state (rates of several rad/s) and a constant realisable input.
X0 = np.array([0.5, -0.3, -2.0, 1.0, -0.5, 0.3, 0.4, -0.3, 0.7, 6.0, -4.0, 3.0])


def constant_input(prm: ModelParams) -> np.ndarray:
    return np.array([1.1 * prm.mass * prm.gravity, 0.5, -0.3, 0.05])


def reference(prm: ModelParams, x0: np.ndarray, u: np.ndarray, t_end: float) -> np.ndarray:
    sol = solve_ivp(
        lambda _t, x: derivatives(x, u, prm), (0.0, t_end), x0, method="DOP853", rtol=1e-12, atol=1e-12
    )
    assert sol.success
    return sol.y[:, -1]


def rk4_by_hand(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, dt: float) -> np.ndarray:
    """The textbook RK4 step, written independently of quadctl.integrate."""
    k1 = f(x)
    k2 = f(x + dt / 2 * k1)
    k3 = f(x + dt / 2 * k2)
    k4 = f(x + dt * k3)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


@pytest.mark.parametrize("gyro", ["vector", "printed"])
def test_rk4_agrees_with_dop853(vehicle: Vehicle, gyro: str) -> None:
    prm = vehicle.model_params(gyro=gyro)
    u = constant_input(prm)
    ref = reference(prm, X0, u, 1.0)
    dt = 1e-3
    xf = rk4_final(derivatives_into, X0, u, prm, dt, 1000)
    # RK4 global error ~ C dt^4; with rates ~7 rad/s and the rate drag K_R/I ~ 29 1/s,
    # (29 * 1e-3)^4 ~ 7e-7 relative per unit time is a generous bound.
    np.testing.assert_allclose(xf, ref, rtol=0, atol=1e-7)


def test_rk4_fourth_order_convergence(prm: ModelParams) -> None:
    u = constant_input(prm)
    ref = reference(prm, X0, u, 1.0)
    errors = []
    for dt in (0.01, 0.005, 0.0025):
        xf = rk4_final(derivatives_into, X0, u, prm, dt, int(round(1.0 / dt)))
        errors.append(np.abs(xf - ref).max())
    assert errors[-1] > 1e-9, "errors must stay well above the reference's own error"
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 3.7) & (orders < 4.3)), orders


def test_rk4_step_is_textbook_rk4(prm: ModelParams) -> None:
    u = constant_input(prm)
    dt = 0.01
    expected = rk4_by_hand(lambda x: derivatives(x, u, prm), X0, dt)
    np.testing.assert_allclose(rk4_step(derivatives_into, X0, u, prm, dt), expected, rtol=1e-14, atol=1e-14)
    x = X0.copy()
    rk4_step_inplace(derivatives_into_kernel, x, u, prm, dt, np.empty((5, 12)))
    np.testing.assert_allclose(x, expected, rtol=1e-14, atol=1e-14)


def test_rk4_step_attitude_kernel(prm: ModelParams) -> None:
    ua = np.array([0.3, -0.2, 0.01])
    xa = X0[6:].copy()
    expected = rk4_by_hand(lambda x: attitude_derivatives(x, ua, prm), xa, 0.005)
    got = rk4_step(attitude_derivatives_into, xa, ua, prm, 0.005)
    np.testing.assert_allclose(got, expected, rtol=1e-14, atol=1e-14)


def test_rk4_step_does_not_modify_input(prm: ModelParams) -> None:
    x = X0.copy()
    rk4_step(derivatives_into, x, constant_input(prm), prm, 0.01)
    np.testing.assert_array_equal(x, X0)


def test_open_loop_log_and_final_agree(prm: ModelParams) -> None:
    u = constant_input(prm)
    xs = rk4_open_loop(derivatives_into, X0, u, prm, 0.01, 50)
    assert xs.shape == (51, 12)
    np.testing.assert_array_equal(xs[0], X0)
    np.testing.assert_array_equal(xs[-1], rk4_final(derivatives_into, X0, u, prm, 0.01, 50))
    x = X0.copy()
    for k in range(1, 51):
        x = rk4_step(derivatives_into, x, u, prm, 0.01)
        np.testing.assert_array_equal(xs[k], x)


def test_rk4_step_batch_equals_individual_runs(prm: ModelParams) -> None:
    rng = np.random.default_rng(7)
    n = 8
    x = X0 + rng.normal(0.0, 0.2, (n, 12))
    u = constant_input(prm) + rng.normal(0.0, 0.05, (n, 4))
    expected = np.array([rk4_step(derivatives_into, x[i], u[i], prm, 0.01) for i in range(n)])
    rk4_step_batch(derivatives_into, x, u, prm, 0.01, np.empty((5, 12)))
    np.testing.assert_array_equal(x, expected)


def test_rk4_exact_on_uniformly_accelerated_motion(prm: ModelParams) -> None:
    """RK4 integrates motion polynomial in t of degree <= 4 exactly; under constant thrust
    with no drag and no rotation the motion is quadratic: Z = Z0 + Z'0 t + (g - U1/m) t^2 / 2."""
    p = prm._replace(lin_drag=0.0, rot_drag=0.0)
    x0 = np.zeros(12)
    x0[5] = -2.0
    u = np.array([0.5 * p.mass * p.gravity, 0.0, 0.0, 0.0])
    t = 1.3
    xf = rk4_final(derivatives_into, x0, u, p, t / 13, 13)
    assert xf[5] == pytest.approx(-2.0 + 0.5 * p.gravity * t, rel=1e-13)
    assert xf[2] == pytest.approx(-2.0 * t + 0.25 * p.gravity * t**2, rel=1e-13)
