"""The nonlinear Newton-Euler quadrotor model, eqs. (1)-(19) of the paper.

Frames and conventions (stated once for the whole package):

* Inertial frame OXYZ with Z pointing **down**: gravity enters Z'' with +g and
  a climb has Z' < 0. Body frame oxyz, x forward, y right, z down.
* Attitude by Euler angles ZYX (yaw psi about Z, then pitch theta about the
  new Y, then roll phi about the new X); T_L = T_psi T_theta T_phi (eq. 1)
  maps body vectors to the inertial frame.
* Thrust U1 acts along -z of the body. Body rates Delta = (p, q, r) in rad/s.
* Positive roll (right side down) accelerates towards +Y, positive pitch (nose
  up) towards -X.

State x (12,) = (X, Y, Z, X', Y', Z', phi, theta, psi, p, q, r) in m, m/s,
rad, rad/s; inputs u (4,) = (U1, U2, U3, U4) in N, N, N, N m (eq. 18).

The attitude subsystem of Section 3.1, eqs. (12)-(17), has state
xa (6,) = (phi, theta, psi, p, q, r) and inputs ua (3,) = (U2, U3, U4), with
U1 = m g in the gyroscopic term.

``derivatives_into`` and ``attitude_derivatives_into`` (and ``derivatives``,
``attitude_derivatives``, ``derivatives_batch``) check their arguments and run
numba kernels compiled from plain functions (``*_kernel``, for compiled code,
which trust theirs); ``*_numpy`` run the same source uncompiled. Each accepts
one state or a batch laid out as x of shape (12, N) and u of shape (4, N). The
simulators integrate :func:`derivatives_held` and
:func:`attitude_derivatives_held`, which take a :class:`HeldInput`: what is
held over a step (the inputs, eq. 19's rotor-speed term, the wind), computed
once per step by :func:`hold` or :func:`attitude_hold`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba.extending import register_jitable

from quadctl._compile import kernel
from quadctl.errors import ConfigError
from quadctl.mixer import gyro_rotor_speed
from quadctl.params import ModelParams, Real

STATE_NAMES: tuple[str, ...] = ("X", "Y", "Z", "Xd", "Yd", "Zd", "phi", "theta", "psi", "p", "q", "r")
STATE_UNITS: tuple[str, ...] = ("m", "m", "m", "m/s", "m/s", "m/s", "rad", "rad", "rad", "rad/s", "rad/s", "rad/s")
ATTITUDE_STATE_NAMES: tuple[str, ...] = ("phi", "theta", "psi", "p", "q", "r")

# Indices into the 12-state vector.
IX, IY, IZ, IXD, IYD, IZD, IPHI, ITHETA, IPSI, IP, IQ, IR = range(12)

@register_jitable
def rotational_dynamics(
    p: Real, q: Real, r: Real, U2: Real, U3: Real, U4: Real, omega_r: Real, prm: ModelParams
) -> tuple[Real, Real, Real]:
    """Body angular accelerations (p', q', r') in rad/s^2, eqs. (12)-(14).

    From the vector form (5)-(8), I Delta' = -Delta x (I Delta) - M_gy
    - K_d^R Delta + M, with M_gy = I_R omega_r Delta x e_z and
    omega_r = w1 - w2 + w3 - w4 (eq. 19). Delta x e_z = (q, -p, 0), so the
    gyroscopic term is -I_R omega_r q / I_x in p' and +I_R omega_r p / I_y in
    q'; eq. (13) prints the latter with a minus sign. ``prm.gyro_p_sign`` and
    ``prm.gyro_q_sign`` select the reading (:data:`quadctl.params.GYRO_READINGS`).
    """
    Ix = prm.Ix
    Iy = prm.Iy
    Iz = prm.Iz
    IR = prm.rotor_inertia
    kd = prm.rot_drag
    L = prm.arm_length
    # Reciprocals of parameters: invariant, so the compiler computes them once per loop, not per evaluation.
    inv_ix = 1.0 / Ix
    inv_iy = 1.0 / Iy
    inv_iz = 1.0 / Iz
    pd = ((Iy - Iz) * q * r - prm.gyro_p_sign * IR * q * omega_r - kd * p + L * U2) * inv_ix
    qd = ((Iz - Ix) * p * r + prm.gyro_q_sign * IR * p * omega_r - kd * q + L * U3) * inv_iy
    rd = ((Ix - Iy) * p * q - kd * r + U4) * inv_iz
    return pd, qd, rd


@register_jitable
def euler_kinematics(
    sphi: Real, cphi: Real, sth: Real, cth: Real, p: Real, q: Real, r: Real
) -> tuple[Real, Real, Real]:
    """Euler-angle rates (phi', theta', psi') from body rates, eqs. (15)-(17).

    The inverse of T_R in eq. (2), singular at theta = +-pi/2. Takes the sines
    and cosines of phi and theta, which the caller shares with eqs. (9)-(11).
    """
    sec = 1.0 / cth
    return (
        p + (sphi * q + cphi * r) * sth * sec,
        cphi * q - sphi * r,
        (sphi * q + cphi * r) * sec,
    )


@register_jitable
def translational_dynamics(
    Xd: Real, Yd: Real, Zd: Real, sphi: Real, cphi: Real, sth: Real, cth: Real, spsi: Real, cpsi: Real, U1: Real,
    prm: ModelParams,
) -> tuple[Real, Real, Real]:
    """Inertial accelerations (X'', Y'', Z'') in m/s^2, eqs. (9)-(11).

    m R'' = m g e_Z - K_d^L R' - T_L (0, 0, U1): thrust along -z of the body,
    through the third column of T_L (eq. 1). Takes the sines and cosines of
    phi, theta, psi.
    """
    inv_m = 1.0 / prm.mass  # invariant: computed once per loop by the compiler
    kd_m = prm.lin_drag * inv_m
    thrust = U1 * inv_m
    Xdd = -kd_m * Xd - (spsi * sphi + cpsi * sth * cphi) * thrust
    Ydd = -kd_m * Yd - (sth * spsi * cphi - sphi * cpsi) * thrust
    Zdd = prm.gravity - kd_m * Zd - cth * cphi * thrust
    return Xdd, Ydd, Zdd


class HeldInput(NamedTuple):
    """What is held over one integration step (zero-order hold), computed once per step.

    The inputs u = (U1, U2, U3, U4) in N, N, N, N m; ``omega_r`` = f(u) of
    eq. (19) in rad/s (four square roots of the mixer inverse: evaluated
    once per step, not in each RK4 stage, since u is held); the inertial
    wind velocity (``wind_x``, ``wind_y``, ``wind_z``) in m/s, Z down.
    """

    U1: float
    U2: float
    U3: float
    U4: float
    omega_r: float
    wind_x: float
    wind_y: float
    wind_z: float


@register_jitable
def hold(u: np.ndarray, prm: ModelParams, wind_x: float, wind_y: float, wind_z: float) -> HeldInput:
    """The :class:`HeldInput` of inputs u (4,) with the wind (m/s) for one step of the 12-state model."""
    U1 = u[0]
    U2 = u[1]
    U3 = u[2]
    U4 = u[3]
    return HeldInput(U1, U2, U3, U4, gyro_rotor_speed(U1, U2, U3, U4, prm), wind_x, wind_y, wind_z)


@register_jitable
def attitude_hold(ua: np.ndarray, prm: ModelParams) -> HeldInput:
    """The :class:`HeldInput` of the attitude subsystem: ua = (U2, U3, U4), U1 = m g (Section 3.1), still air."""
    U1 = prm.mass * prm.gravity
    U2 = ua[0]
    U3 = ua[1]
    U4 = ua[2]
    return HeldInput(U1, U2, U3, U4, gyro_rotor_speed(U1, U2, U3, U4, prm), 0.0, 0.0, 0.0)


@register_jitable(inline="always")
def derivatives_held(x: np.ndarray, h: HeldInput, prm: ModelParams, out: np.ndarray) -> None:
    """dx/dt of eqs. (9)-(19) into ``out`` for the held input ``h`` (a :class:`HeldInput`).

    The translational drag acts on the airspeed R' - V_wind (eqs. 9-11 with
    the wind): :func:`translational_dynamics` receives the airspeed in place
    of R', which it only uses in the drag, while the kinematics X' = R' keep
    the ground velocity; the rotational part (12)-(17) is unchanged. With
    V_wind = 0 the airspeed R' - 0 is R' to the last bit. Inlined by numba
    where it is called (an array-passing call costs reference counting on
    every evaluation). Source of the wind term: the linear drag of eqs.
    (9)-(11) applied to the air-relative velocity, the usual way wind enters
    multirotor drag models (R. Mahony, V. Kumar, P. Corke, "Multirotor aerial
    vehicles: modeling, estimation, and control of quadrotor", IEEE Robotics &
    Automation Magazine 19(3), 2012).
    """
    sphi = np.sin(x[6])
    cphi = np.cos(x[6])
    sth = np.sin(x[7])
    cth = np.cos(x[7])
    spsi = np.sin(x[8])
    cpsi = np.cos(x[8])
    out[0] = x[3]
    out[1] = x[4]
    out[2] = x[5]
    out[3], out[4], out[5] = translational_dynamics(
        x[3] - h.wind_x, x[4] - h.wind_y, x[5] - h.wind_z, sphi, cphi, sth, cth, spsi, cpsi, h.U1, prm
    )
    out[6], out[7], out[8] = euler_kinematics(sphi, cphi, sth, cth, x[9], x[10], x[11])
    out[9], out[10], out[11] = rotational_dynamics(x[9], x[10], x[11], h.U2, h.U3, h.U4, h.omega_r, prm)


@register_jitable(inline="always")
def attitude_derivatives_held(xa: np.ndarray, h: HeldInput, prm: ModelParams, out: np.ndarray) -> None:
    """dxa/dt of the attitude subsystem, eqs. (12)-(17), into ``out`` for the held input ``h``."""
    sphi = np.sin(xa[0])
    cphi = np.cos(xa[0])
    sth = np.sin(xa[1])
    cth = np.cos(xa[1])
    out[0], out[1], out[2] = euler_kinematics(sphi, cphi, sth, cth, xa[3], xa[4], xa[5])
    out[3], out[4], out[5] = rotational_dynamics(xa[3], xa[4], xa[5], h.U2, h.U3, h.U4, h.omega_r, prm)


def _derivatives_into(x: np.ndarray, u: np.ndarray, prm: ModelParams, out: np.ndarray) -> None:
    """Write dx/dt of the 12-state model in still air, eqs. (9)-(19), into ``out``.

    x (12,) or (12, N), u (4,) or (4, N), out like x; f(u) of eq. (19) is
    computed from u at each call. The source of :data:`derivatives_into_kernel`.
    """
    derivatives_held(x, hold(u, prm, 0.0, 0.0, 0.0), prm, out)


def _attitude_derivatives_into(xa: np.ndarray, ua: np.ndarray, prm: ModelParams, out: np.ndarray) -> None:
    """Write dxa/dt of the attitude subsystem, eqs. (12)-(17), into ``out``.

    xa = (phi, theta, psi, p, q, r) of shape (6,) or (6, N); ua = (U2, U3, U4);
    U1 = m g in the gyroscopic term (Section 3.1).
    """
    attitude_derivatives_held(xa, attitude_hold(ua, prm), prm, out)


def _derivatives_batch(x: np.ndarray, u: np.ndarray, prm: ModelParams) -> np.ndarray:
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        derivatives_into_kernel(x[i], u[i], prm, out[i])
    return out


#: The compiled model kernels, for compiled code (:mod:`quadctl.integrate` binds them into its loops).
#: They trust their arguments: wrong shapes read and write past the arrays. From Python, call
#: :func:`derivatives_into`, :func:`attitude_derivatives_into`, :func:`derivatives`, ..., which check.
derivatives_into_kernel = kernel(_derivatives_into)
attitude_derivatives_into_kernel = kernel(_attitude_derivatives_into)
derivatives_batch_kernel = kernel(_derivatives_batch)


def finite_params(prm: object) -> ModelParams:
    """``prm`` if it is a :class:`ModelParams` of finite numbers; ConfigError otherwise."""
    if not isinstance(prm, ModelParams) or not all(np.isfinite(v) for v in prm):
        raise ConfigError(f"prm must be ModelParams of finite numbers (Vehicle.model_params()), got {prm!r}")
    return prm


def _array(a: object, what: str, rows: int, columns: int | None, finite: bool = True) -> np.ndarray:
    """``a`` as a float64 array of shape (rows,) or (rows, columns) (columns None: either form, any N)."""
    arr = np.asarray(a, dtype=float) if not isinstance(a, np.ndarray) or a.dtype != np.float64 else a
    ok = arr.shape == (rows,) if columns is None and arr.ndim == 1 else (
        arr.ndim == 2 and arr.shape[0] == rows and (columns is None or arr.shape[1] == columns))
    if not ok or (finite and not np.all(np.isfinite(arr))):
        form = f"({rows},) or ({rows}, N)" if columns is None else f"({rows}, {columns})"
        raise ConfigError(f"{what} must be finite numbers of shape {form}, got shape {arr.shape}")
    return arr


def _checked(x: object, u: object, prm: object, nx: int, nu: int, what: str) -> tuple[np.ndarray, np.ndarray]:
    finite_params(prm)
    xa = _array(x, f"the {what} state", nx, None)
    ua = _array(u, f"the {what} input", nu, None if xa.ndim == 1 else xa.shape[1])
    if ua.ndim != xa.ndim:
        raise ConfigError(f"the {what} input must be ({nu},) for a state ({nx},), ({nu}, N) for ({nx}, N)")
    return xa, ua


def _checked_out(out: object, like: np.ndarray) -> np.ndarray:
    if not isinstance(out, np.ndarray) or out.dtype != np.float64 or out.shape != like.shape \
            or not out.flags.writeable:
        raise ConfigError(f"out must be a writeable float64 array of the state's shape {like.shape}")
    return out


def derivatives_into(x: np.ndarray, u: np.ndarray, prm: ModelParams, out: np.ndarray) -> None:
    """Write dx/dt of the 12-state model in still air, eqs. (9)-(19), into ``out``.

    x (12,) or (12, N), u (4,) or (4, N), out a float64 array like x; f(u)
    of eq. (19) from u. Every argument is checked (ConfigError) before the
    compiled kernel runs.
    """
    xa, ua = _checked(x, u, prm, 12, 4, "12-state")
    derivatives_into_kernel(xa, ua, prm, _checked_out(out, xa))


def attitude_derivatives_into(xa: np.ndarray, ua: np.ndarray, prm: ModelParams, out: np.ndarray) -> None:
    """Write dxa/dt of the attitude subsystem, eqs. (12)-(17), into ``out``.

    xa = (phi, theta, psi, p, q, r) of shape (6,) or (6, N); ua = (U2, U3, U4)
    (3,) or (3, N); U1 = m g in the gyroscopic term (Section 3.1). Checked.
    """
    x, u = _checked(xa, ua, prm, 6, 3, "attitude")
    attitude_derivatives_into_kernel(x, u, prm, _checked_out(out, x))


def derivatives(x: np.ndarray, u: np.ndarray, prm: ModelParams) -> np.ndarray:
    """dx/dt of the 12-state model; x (12,) or (12, N), u (4,) or (4, N). Checked."""
    xa, ua = _checked(x, u, prm, 12, 4, "12-state")
    out = np.empty_like(xa)
    derivatives_into_kernel(xa, ua, prm, out)
    return out


def attitude_derivatives(xa: np.ndarray, ua: np.ndarray, prm: ModelParams) -> np.ndarray:
    """dxa/dt of the attitude subsystem; xa (6,) or (6, N), ua (3,) or (3, N). Checked."""
    x, u = _checked(xa, ua, prm, 6, 3, "attitude")
    out = np.empty_like(x)
    attitude_derivatives_into_kernel(x, u, prm, out)
    return out


def derivatives_batch(x: np.ndarray, u: np.ndarray, prm: ModelParams) -> np.ndarray:
    """dx/dt for a batch of runs: x (N, 12), u (N, 4) -> (N, 12), one compiled loop. Checked."""
    finite_params(prm)
    xa = _array(x, "the batch of states", x.shape[0] if np.ndim(x) == 2 else -1, 12)
    ua = _array(u, "the batch of inputs", xa.shape[0], 4)
    return derivatives_batch_kernel(np.ascontiguousarray(xa), np.ascontiguousarray(ua), prm)


def derivatives_numpy(x: np.ndarray, u: np.ndarray, prm: ModelParams) -> np.ndarray:
    """dx/dt of the 12-state model in plain numpy (the same source, uncompiled); x (12,) or (12, N)."""
    out = np.empty_like(x)
    _derivatives_into(x, u, prm, out)
    return out


def attitude_derivatives_numpy(xa: np.ndarray, ua: np.ndarray, prm: ModelParams) -> np.ndarray:
    """dxa/dt of the attitude subsystem in plain numpy; xa (6,) or (6, N)."""
    out = np.empty_like(xa)
    _attitude_derivatives_into(xa, ua, prm, out)
    return out


def rotation_body_to_inertial(phi: float, theta: float, psi: float) -> np.ndarray:
    """T_L of eq. (1), shape (3, 3): v_inertial = T_L @ v_body (ZYX Euler angles)."""
    cph, sph = np.cos(phi), np.sin(phi)
    cth, sth = np.cos(theta), np.sin(theta)
    cps, sps = np.cos(psi), np.sin(psi)
    t_psi = np.array([[cps, -sps, 0.0], [sps, cps, 0.0], [0.0, 0.0, 1.0]])
    t_theta = np.array([[cth, 0.0, sth], [0.0, 1.0, 0.0], [-sth, 0.0, cth]])
    t_phi = np.array([[1.0, 0.0, 0.0], [0.0, cph, -sph], [0.0, sph, cph]])
    return t_psi @ t_theta @ t_phi


def euler_rates_to_body_rates(phi: float, theta: float) -> np.ndarray:
    """T_R of eq. (2), shape (3, 3): (p, q, r) = T_R @ (phi', theta', psi')."""
    return np.array(
        [
            [1.0, 0.0, -np.sin(theta)],
            [0.0, np.cos(phi), np.cos(theta) * np.sin(phi)],
            [0.0, -np.sin(phi), np.cos(theta) * np.cos(phi)],
        ]
    )


def hover_state() -> np.ndarray:
    """The hover equilibrium state: all zeros (12,)."""
    return np.zeros(12)


def hover_input(prm: ModelParams) -> np.ndarray:
    """The hover equilibrium input (m g, 0, 0, 0)."""
    return np.array([prm.mass * prm.gravity, 0.0, 0.0, 0.0])


__all__ = [
    "ATTITUDE_STATE_NAMES",
    "STATE_NAMES",
    "STATE_UNITS",
    "attitude_derivatives",
    "attitude_derivatives_numpy",
    "derivatives",
    "derivatives_batch",
    "derivatives_into",
    "derivatives_into_kernel",
    "derivatives_numpy",
    "finite_params",
    "attitude_derivatives_into",
    "attitude_derivatives_into_kernel",
    "derivatives_batch_kernel",
    "euler_kinematics",
    "euler_rates_to_body_rates",
    "hover_input",
    "hover_state",
    "rotation_body_to_inertial",
    "rotational_dynamics",
    "translational_dynamics",
    "HeldInput",
    "attitude_derivatives_held",
    "attitude_hold",
    "derivatives_held",
    "hold",
]
