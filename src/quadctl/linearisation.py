"""The hover linearisation, eqs. (20)-(26): as printed, and as the exact Jacobian.

:func:`hover_linearisation_printed` transcribes eqs. (20)-(25) in the state
ordering of the 12-state model (Euler rates taken equal to body rates, as the
paper assumes at hover). :func:`jacobian` differentiates the nonlinear model
exactly (CasADi). They differ in two ways, pinned by the tests and explained in
``docs/model.md``:

* drag: (20)-(25) leave out -K_d^L/m on X', Y', Z' and -K_d^R/I on p, q, r;
* the sign of Y''/phi: (21) prints -g, while eq. (10) with thrust along -z
  gives +g (positive roll tilts the thrust towards +Y in a Z-down frame).
"""

from __future__ import annotations

import numpy as np

from quadctl.model import IP, IPHI, IQ, IR, ITHETA, IXD, IYD, IZD, hover_input, hover_state
from quadctl.params import ModelParams


def hover_linearisation_printed(prm: ModelParams) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of eqs. (20)-(25) as printed, for the 12-state x and u = (U1, ..., U4).

    Shapes (12, 12) and (12, 4); deviations from hover (x = 0, u = (m g, 0, 0, 0)).
    """
    a = np.zeros((12, 12))
    b = np.zeros((12, 4))
    for i in range(3):  # positions integrate velocities
        a[i, i + 3] = 1.0
    for i in range(3):  # Euler rates = body rates at hover
        a[IPHI + i, IP + i] = 1.0
    a[IXD, ITHETA] = -prm.gravity  # (20) X'' = -theta g
    a[IYD, IPHI] = -prm.gravity  # (21) Y'' = -phi g, as printed
    b[IZD, 0] = -1.0 / prm.mass  # (22) Z'' = g - U1/m
    b[IP, 1] = prm.arm_length / prm.Ix  # (23)
    b[IQ, 2] = prm.arm_length / prm.Iy  # (24)
    b[IR, 3] = 1.0 / prm.Iz  # (25)
    return a, b


def attitude_linear_model(prm: ModelParams) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of eq. (26): x = (phi, theta, psi, phi', theta', psi'), u = (U2, U3, U4).

    A = [[0, I], [0, 0]], B = [[0], [diag(L/Ix, L/Iy, 1/Iz)]] (READING-NOTES).
    """
    a = np.zeros((6, 6))
    a[:3, 3:] = np.eye(3)
    b = np.zeros((6, 3))
    b[3:, :] = np.diag([prm.arm_length / prm.Ix, prm.arm_length / prm.Iy, 1.0 / prm.Iz])
    return a, b


def jacobian(
    prm: ModelParams,
    x0: np.ndarray | None = None,
    u0: np.ndarray | None = None,
    attitude: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Exact (A, B) = (df/dx, df/du) of the nonlinear model at (x0, u0).

    Defaults to hover. With ``attitude=True`` the attitude subsystem (6 states,
    u = (U2, U3, U4), U1 = m g). Note that at hover f(u) has a kink-free
    neighbourhood (all w_i^2 = m g / 4b > 0), so the Jacobian is well defined.
    """
    n, m = (6, 3) if attitude else (12, 4)
    if x0 is None:
        x0 = hover_state()[6:] if attitude else hover_state()
    if u0 is None:
        u0 = np.zeros(3) if attitude else hover_input(prm)
    import casadi as ca  # CasADi only where a Jacobian is taken (the LQR's design model needs none)

    from quadctl.symbolic import attitude_derivatives_expr, derivatives_expr

    x = ca.SX.sym("x", n)
    u = ca.SX.sym("u", m)
    f = attitude_derivatives_expr(x, u, prm) if attitude else derivatives_expr(x, u, prm)
    jac = ca.Function("hover_jacobian", [x, u], [ca.jacobian(f, x), ca.jacobian(f, u)])
    a, b = jac(np.asarray(x0, float), np.asarray(u0, float))
    return np.array(a), np.array(b)


__all__ = ["attitude_linear_model", "hover_linearisation_printed", "jacobian"]

