"""The hover linearisation: exact Jacobian vs finite differences, and vs eqs. (20)-(26).

Finite differences are taken on the compiled kernel :func:`quadctl.model.derivatives`,
which shares no code path with CasADi's differentiation.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from quadctl.linearisation import attitude_linear_model, hover_linearisation_printed, jacobian
from quadctl.model import (
    IP,
    IPHI,
    IQ,
    IR,
    ITHETA,
    IXD,
    IYD,
    IZD,
    attitude_derivatives,
    derivatives,
    hover_input,
    hover_state,
)
from quadctl.params import ModelParams, Vehicle


def central_differences(
    f: Callable[[np.ndarray, np.ndarray], np.ndarray], x0: np.ndarray, u0: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(df/dx, df/du) by central differences with a step scaled to each variable."""

    def step(v: float) -> float:
        return 1e-6 * max(1.0, abs(v))

    fx = f(x0, u0)
    a = np.empty((fx.size, x0.size))
    b = np.empty((fx.size, u0.size))
    for j in range(x0.size):
        h = step(x0[j])
        e = np.zeros_like(x0)
        e[j] = h
        a[:, j] = (f(x0 + e, u0) - f(x0 - e, u0)) / (2 * h)
    for j in range(u0.size):
        h = step(u0[j])
        e = np.zeros_like(u0)
        e[j] = h
        b[:, j] = (f(x0, u0 + e) - f(x0, u0 - e)) / (2 * h)
    return a, b


def test_hover_jacobian_matches_finite_differences(prm: ModelParams) -> None:
    a, b = jacobian(prm)
    a_fd, b_fd = central_differences(lambda x, u: derivatives(x, u, prm), hover_state(), hover_input(prm))
    np.testing.assert_allclose(a, a_fd, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(b, b_fd, rtol=1e-7, atol=1e-7)


def test_attitude_jacobian_matches_finite_differences(prm: ModelParams) -> None:
    a, b = jacobian(prm, attitude=True)
    a_fd, b_fd = central_differences(lambda x, u: attitude_derivatives(x, u, prm), np.zeros(6), np.zeros(3))
    np.testing.assert_allclose(a, a_fd, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(b, b_fd, rtol=1e-7, atol=1e-7)


@pytest.mark.parametrize("gyro", ["vector", "printed"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_jacobian_off_hover_matches_finite_differences(vehicle: Vehicle, gyro: str, seed: int) -> None:
    """Away from hover (tumbling, rotors unequal) the gyroscopic and Euler couplings enter."""
    p = vehicle.model_params(gyro=gyro)
    rng = np.random.default_rng(seed)
    x0 = rng.uniform(-1.0, 1.0, 12)
    x0[9:] *= 5.0
    w2 = rng.uniform(400.0, 900.0, 4) ** 2  # realisable: sqrt(|.|) of eq. (19) is smooth here
    bb, dd = p.thrust_coeff, p.drag_coeff
    u0 = np.array(
        [bb * w2.sum(), bb * (w2[1] - w2[3]), bb * (w2[0] - w2[2]), dd * (w2[0] - w2[1] + w2[2] - w2[3])]
    )
    a, b = jacobian(p, x0, u0)
    a_fd, b_fd = central_differences(lambda x, u: derivatives(x, u, p), x0, u0)
    np.testing.assert_allclose(a, a_fd, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(b, b_fd, rtol=1e-6, atol=1e-5)
    assert np.abs(b[IP:, 0]).max() > 0  # U1 enters p', q' through f(u) when rates are nonzero


def expected_hover_jacobian(prm: ModelParams) -> tuple[np.ndarray, np.ndarray]:
    """The hover Jacobian of (9)-(17) worked out by hand.

    X'' = -(s_psi s_phi + c_psi s_theta c_phi) U1/m - K X'/m  ->  dX''/dtheta = -U1/m = -g
    Y'' = -(s_theta s_psi c_phi - s_phi c_psi) U1/m - K Y'/m  ->  dY''/dphi = +U1/m = +g
    Z'' = g - c_theta c_phi U1/m - K Z'/m                     ->  dZ''/dU1 = -1/m
    p' = (L U2 - K_R p)/Ix, ... (the gyroscopic and Euler terms are products of rates).
    """
    m, g, k, kr, L = prm.mass, prm.gravity, prm.lin_drag, prm.rot_drag, prm.arm_length
    ii = np.array([prm.Ix, prm.Iy, prm.Iz])
    a = np.zeros((12, 12))
    b = np.zeros((12, 4))
    a[0:3, 3:6] = np.eye(3)
    a[3:6, 3:6] = -k / m * np.eye(3)
    a[IXD, ITHETA] = -g
    a[IYD, IPHI] = +g
    a[6:9, 9:12] = np.eye(3)
    a[9:12, 9:12] = np.diag(-kr / ii)
    b[IZD, 0] = -1.0 / m
    b[IP, 1] = L / prm.Ix
    b[IQ, 2] = L / prm.Iy
    b[IR, 3] = 1.0 / prm.Iz
    return a, b


def test_hover_jacobian_by_hand(prm: ModelParams) -> None:
    a, b = jacobian(prm)
    a_hand, b_hand = expected_hover_jacobian(prm)
    np.testing.assert_allclose(a, a_hand, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b, b_hand, rtol=1e-12, atol=1e-12)


def test_jacobian_vs_printed_linearisation(prm: ModelParams) -> None:
    """Eqs. (20)-(25) differ from the exact Jacobian in exactly two ways:

    * the drags: A[3,3], A[4,4], A[5,5] = -K_d^L/m and A[9,9], A[10,10], A[11,11] = -K_d^R/I
      (the hover assumption "external forces neglectable" drops them);
    * A[4,6] = dY''/dphi: +g from eq. (10) (thrust along -z, Z down: positive roll tilts
      the thrust towards +Y), -g as printed in eq. (21).
    B is the same.
    """
    a, b = jacobian(prm)
    a_p, b_p = hover_linearisation_printed(prm)
    np.testing.assert_allclose(b, b_p, rtol=1e-12, atol=1e-12)
    diff = a - a_p
    differing = {tuple(map(int, ij)) for ij in np.argwhere(np.abs(diff) > 1e-9)}
    drag_lin = {(3, 3), (4, 4), (5, 5)}
    drag_rot = {(9, 9), (10, 10), (11, 11)}
    assert differing == drag_lin | drag_rot | {(IYD, IPHI)}
    for i, j in drag_lin:
        assert diff[i, j] == pytest.approx(-prm.lin_drag / prm.mass, rel=1e-12)
    for (i, j), inertia in zip(sorted(drag_rot), (prm.Ix, prm.Iy, prm.Iz), strict=True):
        assert diff[i, j] == pytest.approx(-prm.rot_drag / inertia, rel=1e-12)
    assert a[IYD, IPHI] == pytest.approx(prm.gravity, rel=1e-12)
    assert a_p[IYD, IPHI] == pytest.approx(-prm.gravity, rel=1e-12)
    assert a[IXD, ITHETA] == pytest.approx(-prm.gravity, rel=1e-12)  # (20) agrees on X''/theta
    assert a_p[IXD, ITHETA] == a[IXD, ITHETA]


def test_printed_linearisation_drag_free_differs_only_in_roll_sign(prm: ModelParams) -> None:
    """With K_d^L = K_d^R = 0 the only disagreement left is the sign of Y''/phi."""
    p = prm._replace(rot_drag=0.0, lin_drag=0.0)
    a, b = jacobian(p)
    a_p, b_p = hover_linearisation_printed(p)
    diff = a - a_p
    assert {tuple(map(int, ij)) for ij in np.argwhere(np.abs(diff) > 1e-12)} == {(IYD, IPHI)}
    assert diff[IYD, IPHI] == pytest.approx(2 * p.gravity, rel=1e-12)
    np.testing.assert_array_equal(b, b_p)


def test_attitude_jacobian_vs_eq26(prm: ModelParams) -> None:
    """Eq. (26) is the attitude Jacobian without the rate drag -K_d^R/I on the diagonal."""
    a, b = jacobian(prm, attitude=True)
    a26, b26 = attitude_linear_model(prm)
    np.testing.assert_allclose(b, b26, rtol=1e-12, atol=1e-12)
    diff = a - a26
    assert {tuple(map(int, ij)) for ij in np.argwhere(np.abs(diff) > 1e-12)} == {(3, 3), (4, 4), (5, 5)}
    ii = np.array([prm.Ix, prm.Iy, prm.Iz])
    np.testing.assert_allclose(np.diag(diff)[3:], -prm.rot_drag / ii, rtol=1e-12)
    a0, b0 = jacobian(prm._replace(rot_drag=0.0), attitude=True)
    np.testing.assert_allclose(a0, a26, atol=1e-12)
    np.testing.assert_allclose(b0, b26, atol=1e-12)


def test_attitude_jacobian_is_block_of_full_jacobian(prm: ModelParams) -> None:
    a, b = jacobian(prm)
    a6, b6 = jacobian(prm, attitude=True)
    np.testing.assert_allclose(a6, a[6:, 6:], atol=1e-14)
    np.testing.assert_allclose(b6, b[6:, 1:], atol=1e-14)
    np.testing.assert_array_equal(a[6:, :6], 0.0)  # attitude does not depend on position/velocity


def test_printed_model_is_unstable_with_poles_at_origin(prm: ModelParams) -> None:
    """Section 2.2: the linearised model (20)-(25) has all its poles at the origin."""
    a_p, _ = hover_linearisation_printed(prm)
    np.testing.assert_allclose(np.linalg.eigvals(a_p), 0.0, atol=1e-3)  # Jordan chains: eps^(1/4)
    # With drag, the velocity and rate modes become stable: -K/m and -K_R/I.
    eig = np.sort(np.linalg.eigvals(jacobian(prm)[0]).real)
    expected = np.sort(np.concatenate([np.zeros(6), np.full(3, -prm.lin_drag / prm.mass),
                                       -prm.rot_drag / np.array([prm.Ix, prm.Iy, prm.Iz])]))
    np.testing.assert_allclose(eig, expected, atol=1e-3)
