"""The CasADi twin of the model: the same equations, as symbolic expressions.

The twin is not a second copy of the physics: it evaluates the very functions
of :mod:`quadctl.model` (``translational_dynamics``, ``euler_kinematics``,
``rotational_dynamics``) and :mod:`quadctl.mixer` on CasADi symbols, so the
prediction model of an optimisation-based controller and the simulated plant
cannot drift apart. It also gives exact Jacobians (:mod:`quadctl.linearisation`).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TypeVar

import casadi as ca
import numpy as np

from quadctl.mixer import gyro_rotor_speed
from quadctl.model import euler_kinematics, rotational_dynamics, translational_dynamics
from quadctl.params import ModelParams

#: A CasADi symbol of either kind, one kind per expression: an expression of SX symbols is SX, of MX
#: symbols MX (CasADi does not mix them in one expression).
Sym = TypeVar("Sym", ca.SX, ca.MX)

#: A gyroscopic rotor speed supplied by the caller (rad/s), or None to compute it from u (eq. 19).
Gyro = ca.SX | ca.MX | float | None


@contextmanager
def _numpy_on_casadi() -> Iterator[None]:
    # The model's functions call numpy ufuncs (np.sin, ...), which CasADi
    # dispatches to its own operators on symbols and announces once with a
    # FutureWarning; the expressions built are the same either way.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        yield


def derivatives_expr(x: Sym, u: Sym, prm: ModelParams) -> Sym:
    """dx/dt of the 12-state model (eqs. 9-19) as a CasADi column of 12."""
    with _numpy_on_casadi():
        sphi, cphi, sth, cth = np.sin(x[6]), np.cos(x[6]), np.sin(x[7]), np.cos(x[7])
        spsi, cpsi = np.sin(x[8]), np.cos(x[8])
        omega_r = gyro_rotor_speed(u[0], u[1], u[2], u[3], prm)
        acc = translational_dynamics(x[3], x[4], x[5], sphi, cphi, sth, cth, spsi, cpsi, u[0], prm)
        eul = euler_kinematics(sphi, cphi, sth, cth, x[9], x[10], x[11])
        rot = rotational_dynamics(x[9], x[10], x[11], u[1], u[2], u[3], omega_r, prm)
    return ca.vertcat(x[3], x[4], x[5], *acc, *eul, *rot)


def attitude_gyro_speed_expr(ua: Sym, prm: ModelParams) -> Sym:
    """f(u) of eq. (19) (rad/s) for the attitude inputs ua = (U2, U3, U4), with U1 = m g (Section 3.1)."""
    with _numpy_on_casadi():
        return gyro_rotor_speed(prm.mass * prm.gravity, ua[0], ua[1], ua[2], prm)


def _attitude_rates(xa: Sym, ua: Sym, prm: ModelParams, omega_r: Gyro) -> list[Sym]:
    """(p', q', r') of eqs. (12)-(14); omega_r of eq. (19) from ua with U1 = m g unless given."""
    if omega_r is None:
        omega_r = attitude_gyro_speed_expr(ua, prm)
    return list(rotational_dynamics(xa[3], xa[4], xa[5], ua[0], ua[1], ua[2], omega_r, prm))


def attitude_derivatives_expr(xa: Sym, ua: Sym, prm: ModelParams, omega_r: Gyro = None) -> Sym:
    """dxa/dt of the attitude subsystem (eqs. 12-17, U1 = m g) as a CasADi column of 6.

    ``omega_r`` (rad/s), when given, replaces the gyroscopic rotor speed f(u)
    of eq. (19) that is otherwise computed from ``ua``: a symbol or number held
    by the caller (the MPC's smooth prediction model).
    """
    with _numpy_on_casadi():
        sphi, cphi, sth, cth = np.sin(xa[0]), np.cos(xa[0]), np.sin(xa[1]), np.cos(xa[1])
        eul = euler_kinematics(sphi, cphi, sth, cth, xa[3], xa[4], xa[5])
        rot = _attitude_rates(xa, ua, prm, omega_r)
    return ca.vertcat(*eul, *rot)


def attitude_design_expr(xa: Sym, ua: Sym, prm: ModelParams, omega_r: Gyro = None) -> Sym:
    """The design model of Sections 2.2.3-2.2.5, eqs. (32)-(35), as a CasADi column of 6.

    The attitude subsystem with the Euler rates taken equal to the body rates
    (x_p' = x_{p+3}), the simplification the FL, SMC and MPC designs make.
    ``omega_r`` as in :func:`attitude_derivatives_expr`.
    """
    with _numpy_on_casadi():
        rot = _attitude_rates(xa, ua, prm, omega_r)
    return ca.vertcat(xa[3], xa[4], xa[5], *rot)


def derivatives_function(prm: ModelParams, attitude: bool = False) -> ca.Function:
    """A CasADi ``Function`` f(x, u) -> dx/dt for the full (or attitude) model."""
    n, m = (6, 3) if attitude else (12, 4)
    x = ca.SX.sym("x", n)
    u = ca.SX.sym("u", m)
    xdot = attitude_derivatives_expr(x, u, prm) if attitude else derivatives_expr(x, u, prm)
    return ca.Function("f", [x, u], [xdot], ["x", "u"], ["xdot"])


__all__ = [
    "Sym",
    "attitude_derivatives_expr",
    "attitude_design_expr",
    "attitude_gyro_speed_expr",
    "derivatives_expr",
    "derivatives_function",
]
