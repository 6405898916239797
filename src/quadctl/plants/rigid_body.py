"""Rung 2 of the plant ladder: the paper's forces and moments on a singularity-free rigid body.

State x (13,) = (X, Y, Z, X', Y', Z', qw, qx, qy, qz, p, q, r) in m, m/s, -, rad/s: the position and
velocity in the inertial frame (Z down), the attitude as a quaternion of the body-to-inertial rotation,
**scalar first** (:mod:`quadctl.plants.quaternion`), and the body rates. Inputs and frames are those of
:mod:`quadctl.model` (rung 1), held over a step in its :class:`~quadctl.model.HeldInput`: U1..U4
(eq. 18), eq. (19)'s rotor-speed term omega_r and the wind. The forces and moments are rung 1's, term
for term:

* translation, eqs. (9)-(11): m R'' = m g e_Z - K_d^L (R' - V_wind) - U1 R(q) e_z, thrust along -z of
  the body through the third column of R(q) = T_L (eq. 1);
* rotation, eqs. (12)-(14): :func:`quadctl.model.rotational_dynamics` itself (the gyroscopic term of
  eq. 19 in the reading of ``prm.gyro_p_sign``, ``prm.gyro_q_sign``, the linear rotational drag K_d^R);
* kinematics: q' = 1/2 q (x) (0, p, q, r) in place of eqs. (15)-(17), defined at every attitude.

Where rung 1 is defined (|theta| < pi/2) the two are the same dynamics: :func:`euler_state`,
:func:`quaternion_state` and :func:`euler_derivative` map states and derivatives between them. Their
derivatives agree to rounding; integrated by RK4 their trajectories agree to the difference of the
truncation errors of the two parametrisations, O(dt^4) (tests/unit/test_plant_quaternion.py).

**Renormalisation policy.** The kernels never assume |q| = 1: the rotation they use is R(q / |q|),
and the kinematics keep |q| constant in exact arithmetic. A flight renormalises q after each
integrator step (:func:`normalise`), as RotorPy's ``Multirotor.step`` does; without it |q| drifts by
RK4's truncation error (measured: 3.5e-11 after 2 s of a 4 rad/s pitch loop at dt = 1 ms,
tests/unit/test_plant_quaternion.py).

``derivatives_held`` is the allocation-free kernel (it writes into ``out``) with the signature the
flight loop's plant slot binds (:mod:`quadctl.sim.plants`); :data:`derivatives_held_kernel` is its
compiled copy, :func:`derivatives` the checked Python entry point.
"""

from __future__ import annotations

import numpy as np
from numba.extending import register_jitable

from quadctl._compile import kernel
from quadctl.errors import ConfigError
from quadctl.model import HeldInput, finite_params, hold, rotational_dynamics
from quadctl.params import ModelParams
from quadctl.plants import quaternion
from quadctl.plants._checks import vector

STATE_NAMES: tuple[str, ...] = ("X", "Y", "Z", "Xd", "Yd", "Zd", "qw", "qx", "qy", "qz", "p", "q", "r")
STATE_UNITS: tuple[str, ...] = ("m", "m", "m", "m/s", "m/s", "m/s", "-", "-", "-", "-", "rad/s", "rad/s", "rad/s")

# Indices into the 13-state vector.
IX, IY, IZ, IXD, IYD, IZD, IQW, IQX, IQY, IQZ, IP, IQ, IR = range(13)


@register_jitable(inline="always")
def derivatives_held(x, h, prm, out):  # noqa: ANN001, ANN201
    """dx/dt of the 13-state rigid body into ``out`` for the held input ``h`` (a :class:`HeldInput`).

    The forces and moments of :func:`quadctl.model.derivatives_held`: linear drag on the airspeed
    R' - V_wind, thrust U1 along -z of the body, eqs. (12)-(14) for the body rates. Inlined by numba
    where it is called.
    """
    ezx, ezy, ezz = quaternion.body_z(x[6], x[7], x[8], x[9])
    inv_m = 1.0 / prm.mass  # invariant: computed once per loop by the compiler
    kd_m = prm.lin_drag * inv_m
    thrust = h.U1 * inv_m
    out[0] = x[3]
    out[1] = x[4]
    out[2] = x[5]
    out[3] = -kd_m * (x[3] - h.wind_x) - ezx * thrust
    out[4] = -kd_m * (x[4] - h.wind_y) - ezy * thrust
    out[5] = prm.gravity - kd_m * (x[5] - h.wind_z) - ezz * thrust
    out[6], out[7], out[8], out[9] = quaternion.kinematics(x[6], x[7], x[8], x[9], x[10], x[11], x[12])
    out[10], out[11], out[12] = rotational_dynamics(x[10], x[11], x[12], h.U2, h.U3, h.U4, h.omega_r, prm)


@register_jitable
def normalise(x):  # noqa: ANN001, ANN201
    """Scale the quaternion x[6:10] of a 13-state (or longer) vector to unit norm, in place."""
    s = 1.0 / np.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
    for i in range(6, 10):
        x[i] *= s


@register_jitable
def quaternion_state_into(x12, out):  # noqa: ANN001, ANN201
    """The 13-state of the 12-state x12 (:mod:`quadctl.model`) into ``out`` (13,): the same position,
    velocity and body rates, the unit quaternion of (phi, theta, psi)."""
    for i in range(6):
        out[i] = x12[i]
    out[6], out[7], out[8], out[9] = quaternion.from_euler(x12[6], x12[7], x12[8])
    for i in range(3):
        out[10 + i] = x12[9 + i]


@register_jitable
def euler_state_into(x, out):  # noqa: ANN001, ANN201
    """The 12-state of the 13-state x into ``out`` (12,): ZYX Euler angles of q, psi in (-pi, pi]."""
    for i in range(6):
        out[i] = x[i]
    out[6], out[7], out[8] = quaternion.to_euler(x[6], x[7], x[8], x[9])
    for i in range(3):
        out[9 + i] = x[10 + i]


@register_jitable
def euler_derivative_into(x, dx, out):  # noqa: ANN001, ANN201
    """The 12-state derivative of the 13-state derivative dx at x into ``out`` (12,).

    The Euler-angle rates from the quaternion's rate (:func:`quadctl.plants.quaternion.euler_rates`,
    singular at theta = +-pi/2); the other entries are shared.
    """
    for i in range(6):
        out[i] = dx[i]
    out[6], out[7], out[8] = quaternion.euler_rates(x[6], x[7], x[8], x[9], dx[6], dx[7], dx[8], dx[9])
    for i in range(3):
        out[9 + i] = dx[10 + i]


def _derivatives_held(x: np.ndarray, h: HeldInput, prm: ModelParams, out: np.ndarray) -> None:
    """The source of :data:`derivatives_held_kernel`: :func:`derivatives_held`, not inlined."""
    derivatives_held(x, h, prm, out)


#: :func:`derivatives_held` compiled, for compiled code and the checked wrapper; it trusts its arguments.
derivatives_held_kernel = kernel(_derivatives_held)


def attitude_quaternion(x: np.ndarray, what: str = "the 13-state") -> np.ndarray:
    """``x`` checked as a 13-state (finite, with a quaternion of non-zero norm): a float64 array (13,)."""
    xa = vector(x, 13, what)
    if not np.dot(xa[6:10], xa[6:10]) > 0.0:
        raise ConfigError(f"{what} has a zero quaternion x[6:10]; a rotation needs |q| > 0")
    return xa


def derivatives(x: np.ndarray, u: np.ndarray, prm: ModelParams, wind: np.ndarray | None = None) -> np.ndarray:
    """dx/dt (13,) of the 13-state rigid body at x (13,) for the inputs u = (U1, U2, U3, U4) (N, N, N, N m)
    and the inertial wind (3,) in m/s (None: still air); eq. (19)'s omega_r from u
    (:func:`quadctl.model.hold`). Every argument is checked (ConfigError) before the compiled kernel runs.
    """
    prm = finite_params(prm)
    xa = attitude_quaternion(x)
    ua = vector(u, 4, "the input u")
    wa = np.zeros(3) if wind is None else vector(wind, 3, "the wind")
    out = np.empty(13)
    derivatives_held_kernel(xa, hold(ua, prm, float(wa[0]), float(wa[1]), float(wa[2])), prm, out)
    return out


def quaternion_state(x12: np.ndarray) -> np.ndarray:
    """The 13-state (13,) of a 12-state (12,) of :mod:`quadctl.model` (checked)."""
    out = np.empty(13)
    quaternion_state_into(vector(x12, 12, "the 12-state"), out)
    return out


def euler_state(x: np.ndarray) -> np.ndarray:
    """The 12-state (12,) of a 13-state (13,) (checked): ZYX Euler angles, psi in (-pi, pi]."""
    out = np.empty(12)
    euler_state_into(attitude_quaternion(x), out)
    return out


def euler_derivative(x: np.ndarray, dx: np.ndarray) -> np.ndarray:
    """The 12-state derivative (12,) of the 13-state derivative dx (13,) at the 13-state x (checked);
    ConfigError at |theta| = pi/2, where the Euler rates do not exist."""
    xa = attitude_quaternion(x)
    r = quaternion.rotation(xa[6], xa[7], xa[8], xa[9])
    if r[7] * r[7] + r[8] * r[8] == 0.0:  # (cos theta)^2
        raise ConfigError("the Euler-angle rates do not exist at theta = +-pi/2")
    out = np.empty(12)
    euler_derivative_into(xa, vector(dx, 13, "the 13-state derivative"), out)
    return out


__all__ = [
    "IP",
    "IQ",
    "IQW",
    "IQX",
    "IQY",
    "IQZ",
    "IR",
    "IX",
    "IXD",
    "IY",
    "IYD",
    "IZ",
    "IZD",
    "STATE_NAMES",
    "STATE_UNITS",
    "attitude_quaternion",
    "derivatives",
    "derivatives_held",
    "derivatives_held_kernel",
    "euler_derivative",
    "euler_derivative_into",
    "euler_state",
    "euler_state_into",
    "normalise",
    "quaternion_state",
    "quaternion_state_into",
]
