"""Rung 3 of the plant ladder: rung 2's rigid body driven by four rotors with RotorPy's aerodynamics.

The model is that of RotorPy's ``Multirotor`` (``rotorpy/vehicles/multirotor.py``, RotorPy 3.0,
``compute_body_wrench`` and ``_s_dot_fn``; S. Folk, J. Paulos, V. Kumar, "RotorPy: A Python-based
multirotor simulator with aerodynamics for education and research", arXiv:2306.04485, 2023, Section
II; its equation numbers are not cited because they could not be checked here), written in quadctl's
frames, plus rung 1's own terms (linear drags, eq. 19's gyroscopic moment), which RotorPy does not
have and which its vehicles therefore set to zero.

**State and inputs.** x (13,) is rung 2's (:mod:`quadctl.plants.rigid_body`): position, velocity (m,
m/s, inertial, Z down), quaternion q = (w, x, y, z) scalar first (body to inertial), body rates (rad/s).
The inputs are the four rotor speeds w_i (rad/s) and the inertial wind (m/s), held over a step in a
:class:`RotorInput`. :func:`derivatives_held` takes the w_i as the rotors' speeds; with the motor lag,
:func:`lagged_derivatives_held` integrates x (17,) = (rung 2's 13, w_1..w_4) and the w_i of the input
are the commands, w_i' = (w_cmd,i - w_i) / tau_m (RotorPy's first-order motor model). Speed limits
are not applied here: RotorPy clips its commands before integrating, quadctl's rotors stage does
(:mod:`quadctl.actuators`).

**Forces and moments**, in the body frame (x forward, y right, z down) unless stated, for rotor i at
r_i (m) with spin sign s_i, body airspeed v_B = R(q)^T (R' - V_wind) and local airspeed
v_i = v_B + Delta x r_i::

    thrust          T_i = k_eta w_i^2 + k_h (v_i,x^2 + v_i,y^2)             along -z   (translational lift k_h)
    rotor drag      H_i = -w_i diag(k_d, k_d, k_z) v_i                      (H-force k_d, induced drag k_z)
    parasitic drag  D   = -|v_B| diag(c_Dx, c_Dy, c_Dz) v_B                 at the centre of mass
    rotor moments   M_i = r_i x (-T_i e_z + H_i) + s_i k_m w_i^2 e_z + k_flap w_i (v_i x e_z)   (blade flapping)
    gyroscopic      G   = -I_R Omega (gyro_p_sign q, -gyro_q_sign p, 0),  Omega = sum_i s_i w_i   (eq. 19)

    m R''      = R(q) (sum_i (-T_i e_z + H_i) + D) + m g e_Z - K_d^L (R' - V_wind)
    I Delta'   = sum_i M_i + G - K_d^R Delta - Delta x I Delta
    q'         = 1/2 q (x) (0, Delta)

with I the full inertia tensor (products of inertia allowed, as in RotorPy) and G = -M_gy of :mod:`quadctl.model`
(eqs. 5-8: M_gy = I_R Omega Delta x e_z in the vector reading). With a vehicle's layout (the paper's
'+': rotor 1 ahead, 2 left, 3 behind, 4 right at the arm length L, s = (1, -1, 1, -1); or X: rotor 1
front left, 2 front right, 3 rear right, 4 rear left, s = (-1, 1, -1, 1); :func:`from_model_params`)
and every aerodynamic coefficient zero this is rung 2 with u = M_bd w^2 of eq. (18) and
omega_r = sum_i s_i w_i of eq. (19), both on that layout (:mod:`quadctl.mixer`).

**Map to RotorPy's conventions** (:mod:`quadctl.plants.rotorpy_frames` implements it). RotorPy's
inertial frame has z up and its body frame x forward, y left, z up, thrust along +z of the body;
quadctl's are x, y, z = RotorPy's x, -y, -z in both frames, the rotation P = diag(1, -1, -1) (pi
about x). So, with subscript r for RotorPy:

* position, velocity, wind: X = P x_r, R' = P v_r, V_wind = P wind_r; body rates Delta = P w_r;
* attitude: R(q) = P R_r P, so q = (w_r, x_r, -y_r, -z_r) from RotorPy's scalar-**last**
  q_r = [i, j, k, w] = [x_r, y_r, z_r, w_r];
* rotors: the same numbering (rotor i is RotorPy's r_i), r_i = P r_i,r; spin sign s_i = -d_i of
  RotorPy's ``rotor_directions`` d_i (its yaw moment d_i k_m w_i^2 is about its +z, up); the Crazyflie's
  rotor 1 is front left, 2 front right, 3 rear right, 4 rear left, s = (-1, 1, -1, 1);
* inertia I = P I_r P (I_xy and I_xz change sign, I_yz does not); the diagonal drag and inflow
  matrices are unchanged (P commutes with them); the flapping moment -k_flap w_i (v_i,r x e_z,r)
  becomes +k_flap w_i (v_i x e_z) since P e_z,r = -e_z;
* gravity: RotorPy's weight -m g e_z,r is +m g e_Z; RotorPy fixes g = 9.81 m/s^2.

**Parameters**: :class:`AeroParams` (SI units), each with the name of RotorPy's ``quad_params`` key it maps.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba.extending import register_jitable
from numpy.typing import ArrayLike

from quadctl._compile import kernel
from quadctl.errors import ConfigError
from quadctl.mixer import LAYOUT_GEOMETRY, layout_name
from quadctl.params import GYRO_READINGS, ModelParams
from quadctl.plants import quaternion, rigid_body
from quadctl.plants._checks import vector

#: Names of the lagged state (17,): rung 2's 13, then the four rotor speeds (rad/s).
LAGGED_STATE_NAMES: tuple[str, ...] = (*rigid_body.STATE_NAMES, "w1", "w2", "w3", "w4")

Quad = tuple[float, float, float, float]


class AeroParams(NamedTuple):
    """The parameters rung 3's kernels read (SI units); build it with :func:`aero_params`,
    :func:`from_model_params` or :func:`quadctl.plants.rotorpy_frames.aero_params_from_rotorpy`.

    ``mass`` (kg) [mass], ``gravity`` (m/s^2, along +Z); ``Ixx`` .. ``Iyz`` the entries of the inertia
    tensor about the centre of mass in the body frame (kg m^2) [Ixx, ..., P-mapped], ``Jxx`` .. ``Jyz``
    those of its inverse (1/(kg m^2)); ``thrust_coeff`` k_eta (N s^2/rad^2) [k_eta], ``drag_coeff`` k_m
    the rotor drag-torque coefficient (N m s^2/rad^2) [k_m]; rung 1's ``rotor_inertia`` I_R (kg m^2),
    ``rot_drag`` K_d^R (kg m^2/s), ``lin_drag`` K_d^L (kg/s), ``gyro_p_sign``, ``gyro_q_sign``
    (:data:`quadctl.params.GYRO_READINGS`); ``rotor_x``, ``rotor_y``, ``rotor_z`` the rotors' positions
    (m, body frame) [rotor_pos, P-mapped], ``rotor_dir`` their spin signs s_i [-rotor_directions];
    ``rotor_drag`` k_d (kg/rad, N per rad/s per m/s) [k_d], ``inflow_drag`` k_z (kg/rad) [k_z],
    ``lift_coeff`` k_h (kg/m, N/(m/s)^2) [k_h], ``flap_coeff`` k_flap (kg m/rad, N m per rad/s per m/s)
    [k_flap], ``parasitic_x``, ``_y``, ``_z`` c_D (kg/m, N/(m/s)^2) [c_Dx, c_Dy, c_Dz]; ``motor_tau``
    the motor time constant (s) [tau_m], read by :func:`lagged_derivatives_held` only.
    """

    mass: float
    gravity: float
    Ixx: float
    Iyy: float
    Izz: float
    Ixy: float
    Ixz: float
    Iyz: float
    Jxx: float
    Jyy: float
    Jzz: float
    Jxy: float
    Jxz: float
    Jyz: float
    thrust_coeff: float
    drag_coeff: float
    rotor_inertia: float
    rot_drag: float
    lin_drag: float
    gyro_p_sign: float
    gyro_q_sign: float
    rotor_x: Quad
    rotor_y: Quad
    rotor_z: Quad
    rotor_dir: Quad
    rotor_drag: float
    inflow_drag: float
    lift_coeff: float
    flap_coeff: float
    parasitic_x: float
    parasitic_y: float
    parasitic_z: float
    motor_tau: float


class RotorInput(NamedTuple):
    """What is held over one step: the rotor speeds ``w1`` .. ``w4`` (rad/s; the commands for the lagged
    state) and the inertial wind velocity (``wind_x``, ``wind_y``, ``wind_z``) in m/s, Z down."""

    w1: float
    w2: float
    w3: float
    w4: float
    wind_x: float
    wind_y: float
    wind_z: float


@register_jitable
def hold(w, wind_x, wind_y, wind_z):  # noqa: ANN001, ANN201
    """The :class:`RotorInput` of the rotor speeds w (4,) in rad/s and the wind (m/s) for one step."""
    return RotorInput(w[0], w[1], w[2], w[3], wind_x, wind_y, wind_z)


@register_jitable(inline="always")
def rotor_wrench(w, rx, ry, rz, s, vbx, vby, vbz, p, q, r, prm):  # noqa: ANN001, ANN201
    """Force (N) and moment about the centre of mass (N m) of one rotor, body frame: (Fx, Fy, Fz, Mx, My, Mz).

    Rotor speed w (rad/s) at (rx, ry, rz) (m) with spin sign s, body airspeed (vbx, vby, vbz) (m/s),
    body rates (p, q, r) (rad/s): thrust and translational lift along -z, the H-force and induced drag
    at the hub, their moment r x F, the drag torque s k_m w^2 about z and the flapping moment.
    """
    vx = vbx + q * rz - r * ry
    vy = vby + r * rx - p * rz
    vz = vbz + p * ry - q * rx
    thrust = prm.thrust_coeff * w * w + prm.lift_coeff * (vx * vx + vy * vy)
    fx = -w * prm.rotor_drag * vx
    fy = -w * prm.rotor_drag * vy
    fz = -thrust - w * prm.inflow_drag * vz
    flap = prm.flap_coeff * w
    return (
        fx,
        fy,
        fz,
        ry * fz - rz * fy + flap * vy,
        rz * fx - rx * fz - flap * vx,
        rx * fy - ry * fx + s * prm.drag_coeff * w * w,
    )


@register_jitable(inline="always")
def body_derivatives(x, w1, w2, w3, w4, h, prm, out):  # noqa: ANN001, ANN201
    """The 13 rigid-body entries of dx/dt into ``out[0:13]`` for the rotor speeds w1..w4 (rad/s), the wind
    of ``h`` (:class:`RotorInput`) and the parameters ``prm`` (:class:`AeroParams`)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = quaternion.rotation(x[6], x[7], x[8], x[9])
    ax = x[3] - h.wind_x
    ay = x[4] - h.wind_y
    az = x[5] - h.wind_z
    vbx = r00 * ax + r10 * ay + r20 * az
    vby = r01 * ax + r11 * ay + r21 * az
    vbz = r02 * ax + r12 * ay + r22 * az
    p = x[10]
    q = x[11]
    r = x[12]
    f1 = rotor_wrench(w1, prm.rotor_x[0], prm.rotor_y[0], prm.rotor_z[0], prm.rotor_dir[0], vbx, vby, vbz, p, q, r,
                      prm)
    f2 = rotor_wrench(w2, prm.rotor_x[1], prm.rotor_y[1], prm.rotor_z[1], prm.rotor_dir[1], vbx, vby, vbz, p, q, r,
                      prm)
    f3 = rotor_wrench(w3, prm.rotor_x[2], prm.rotor_y[2], prm.rotor_z[2], prm.rotor_dir[2], vbx, vby, vbz, p, q, r,
                      prm)
    f4 = rotor_wrench(w4, prm.rotor_x[3], prm.rotor_y[3], prm.rotor_z[3], prm.rotor_dir[3], vbx, vby, vbz, p, q, r,
                      prm)
    speed = np.sqrt(vbx * vbx + vby * vby + vbz * vbz)
    fx = f1[0] + f2[0] + f3[0] + f4[0] - speed * prm.parasitic_x * vbx
    fy = f1[1] + f2[1] + f3[1] + f4[1] - speed * prm.parasitic_y * vby
    fz = f1[2] + f2[2] + f3[2] + f4[2] - speed * prm.parasitic_z * vbz
    inv_m = 1.0 / prm.mass  # invariant: computed once per loop by the compiler
    kd_m = prm.lin_drag * inv_m
    out[0] = x[3]
    out[1] = x[4]
    out[2] = x[5]
    out[3] = (r00 * fx + r01 * fy + r02 * fz) * inv_m - kd_m * ax
    out[4] = (r10 * fx + r11 * fy + r12 * fz) * inv_m - kd_m * ay
    out[5] = (r20 * fx + r21 * fy + r22 * fz) * inv_m + prm.gravity - kd_m * az
    out[6], out[7], out[8], out[9] = quaternion.kinematics(x[6], x[7], x[8], x[9], p, q, r)
    gyro = prm.rotor_inertia * (prm.rotor_dir[0] * w1 + prm.rotor_dir[1] * w2 + prm.rotor_dir[2] * w3
                                + prm.rotor_dir[3] * w4)
    lx = prm.Ixx * p + prm.Ixy * q + prm.Ixz * r
    ly = prm.Ixy * p + prm.Iyy * q + prm.Iyz * r
    lz = prm.Ixz * p + prm.Iyz * q + prm.Izz * r
    tx = f1[3] + f2[3] + f3[3] + f4[3] - prm.rot_drag * p - prm.gyro_p_sign * gyro * q - (q * lz - r * ly)
    ty = f1[4] + f2[4] + f3[4] + f4[4] - prm.rot_drag * q + prm.gyro_q_sign * gyro * p - (r * lx - p * lz)
    tz = f1[5] + f2[5] + f3[5] + f4[5] - prm.rot_drag * r - (p * ly - q * lx)
    out[10] = prm.Jxx * tx + prm.Jxy * ty + prm.Jxz * tz
    out[11] = prm.Jxy * tx + prm.Jyy * ty + prm.Jyz * tz
    out[12] = prm.Jxz * tx + prm.Jyz * ty + prm.Jzz * tz


@register_jitable(inline="always")
def derivatives_held(x, h, prm, out):  # noqa: ANN001, ANN201
    """dx/dt (13,) into ``out`` with the rotors at the speeds of ``h`` (:class:`RotorInput`): no motor lag."""
    body_derivatives(x, h.w1, h.w2, h.w3, h.w4, h, prm, out)


@register_jitable(inline="always")
def lagged_derivatives_held(x, h, prm, out):  # noqa: ANN001, ANN201
    """dx/dt (17,) into ``out`` of the state with rotor speeds x[13:17]; the speeds of ``h`` are their
    commands, w_i' = (w_cmd,i - w_i) / tau_m (``prm.motor_tau`` > 0)."""
    body_derivatives(x, x[13], x[14], x[15], x[16], h, prm, out)
    inv_tau = 1.0 / prm.motor_tau
    out[13] = (h.w1 - x[13]) * inv_tau
    out[14] = (h.w2 - x[14]) * inv_tau
    out[15] = (h.w3 - x[15]) * inv_tau
    out[16] = (h.w4 - x[16]) * inv_tau


def _derivatives_held(x: np.ndarray, h: RotorInput, prm: AeroParams, out: np.ndarray) -> None:
    """The source of :data:`derivatives_held_kernel`."""
    derivatives_held(x, h, prm, out)


def _lagged_derivatives_held(x: np.ndarray, h: RotorInput, prm: AeroParams, out: np.ndarray) -> None:
    """The source of :data:`lagged_derivatives_held_kernel`."""
    lagged_derivatives_held(x, h, prm, out)


#: The compiled kernels, for compiled code and the checked wrappers; they trust their arguments.
derivatives_held_kernel = kernel(_derivatives_held)
lagged_derivatives_held_kernel = kernel(_lagged_derivatives_held)


# -- parameters --------------------------------------------------------------------------------------------


def _quad(values: ArrayLike, what: str) -> Quad:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (4,) or not np.all(np.isfinite(arr)):
        raise ConfigError(f"{what} must be 4 finite numbers, one per rotor, got {values!r}")
    return float(arr[0]), float(arr[1]), float(arr[2]), float(arr[3])


def _at_least(value: float, minimum: float, strict: bool, what: str) -> float:
    x = float(value)
    if not np.isfinite(x) or x < minimum or (strict and x == minimum):
        raise ConfigError(f"{what} must be a finite number {'>' if strict else '>='} {minimum:g}, got {value!r}")
    return x


def aero_params(*, mass: float, gravity: float, inertia: ArrayLike, thrust_coeff: float,
                drag_coeff: float, rotor_positions: ArrayLike, rotor_directions: ArrayLike,
                rotor_inertia: float = 0.0, rot_drag: float = 0.0, lin_drag: float = 0.0, gyro: str = "vector",
                rotor_drag: float = 0.0, inflow_drag: float = 0.0, lift_coeff: float = 0.0, flap_coeff: float = 0.0,
                parasitic: ArrayLike = (0.0, 0.0, 0.0), motor_tau: float = 0.0) -> AeroParams:
    """A checked :class:`AeroParams` in quadctl's frames (body x forward, y right, z down), SI units.

    ``inertia`` the symmetric positive-definite 3 x 3 tensor (kg m^2); ``rotor_positions`` (4, 3) in m;
    ``rotor_directions`` the spin signs s_i (+1 or -1: drag torque s_i k_m w_i^2 about body z, down);
    ``gyro`` a reading of :data:`quadctl.params.GYRO_READINGS`; ``parasitic`` (c_Dx, c_Dy, c_Dz). Each
    coefficient as :class:`AeroParams` documents it. ConfigError names the first bad value.
    """
    inertia_m = np.asarray(inertia, dtype=float)
    if inertia_m.shape != (3, 3) or not np.all(np.isfinite(inertia_m)) or not np.array_equal(inertia_m, inertia_m.T) \
            or np.linalg.eigvalsh(inertia_m).min() <= 0.0:
        raise ConfigError(f"inertia must be a symmetric positive-definite 3 x 3 matrix in kg m^2, got {inertia!r}")
    inv = np.linalg.inv(inertia_m)
    inv = 0.5 * (inv + inv.T)  # symmetric to the last bit
    pos = np.asarray(rotor_positions, dtype=float)
    if pos.shape != (4, 3) or not np.all(np.isfinite(pos)):
        raise ConfigError(f"rotor_positions must be 4 rows of (x, y, z) in m, got {rotor_positions!r}")
    dirs = _quad(rotor_directions, "rotor_directions")
    if any(abs(s) != 1.0 for s in dirs):
        raise ConfigError(f"rotor_directions must be +1 or -1 each, got {rotor_directions!r}")
    if gyro not in GYRO_READINGS:
        raise ConfigError(f"gyro sign reading {gyro!r} is unknown; allowed: {', '.join(GYRO_READINGS)}")
    c_d = np.asarray(parasitic, dtype=float)
    if c_d.shape != (3,):
        raise ConfigError(f"parasitic must be (c_Dx, c_Dy, c_Dz) in kg/m, got {parasitic!r}")
    p_sign, q_sign = GYRO_READINGS[gyro]
    return AeroParams(
        mass=_at_least(mass, 0.0, True, "mass (kg)"),
        gravity=_at_least(gravity, 0.0, True, "gravity (m/s^2)"),
        Ixx=float(inertia_m[0, 0]), Iyy=float(inertia_m[1, 1]), Izz=float(inertia_m[2, 2]),
        Ixy=float(inertia_m[0, 1]), Ixz=float(inertia_m[0, 2]), Iyz=float(inertia_m[1, 2]),
        Jxx=float(inv[0, 0]), Jyy=float(inv[1, 1]), Jzz=float(inv[2, 2]),
        Jxy=float(inv[0, 1]), Jxz=float(inv[0, 2]), Jyz=float(inv[1, 2]),
        thrust_coeff=_at_least(thrust_coeff, 0.0, True, "thrust_coeff (N s^2/rad^2)"),
        drag_coeff=_at_least(drag_coeff, 0.0, False, "drag_coeff (N m s^2/rad^2)"),
        rotor_inertia=_at_least(rotor_inertia, 0.0, False, "rotor_inertia (kg m^2)"),
        rot_drag=_at_least(rot_drag, 0.0, False, "rot_drag (kg m^2/s)"),
        lin_drag=_at_least(lin_drag, 0.0, False, "lin_drag (kg/s)"),
        gyro_p_sign=p_sign, gyro_q_sign=q_sign,
        rotor_x=_quad(pos[:, 0], "rotor x positions"), rotor_y=_quad(pos[:, 1], "rotor y positions"),
        rotor_z=_quad(pos[:, 2], "rotor z positions"), rotor_dir=dirs,
        rotor_drag=_at_least(rotor_drag, 0.0, False, "rotor_drag k_d (kg/rad)"),
        inflow_drag=_at_least(inflow_drag, 0.0, False, "inflow_drag k_z (kg/rad)"),
        lift_coeff=_at_least(lift_coeff, 0.0, False, "lift_coeff k_h (kg/m)"),
        flap_coeff=_at_least(flap_coeff, 0.0, False, "flap_coeff k_flap (kg m/rad)"),
        parasitic_x=_at_least(c_d[0], 0.0, False, "parasitic c_Dx (kg/m)"),
        parasitic_y=_at_least(c_d[1], 0.0, False, "parasitic c_Dy (kg/m)"),
        parasitic_z=_at_least(c_d[2], 0.0, False, "parasitic c_Dz (kg/m)"),
        motor_tau=_at_least(motor_tau, 0.0, False, "motor_tau (s)"),
    )


def from_model_params(prm: ModelParams, *, rotor_drag: float = 0.0, inflow_drag: float = 0.0,
                      lift_coeff: float = 0.0, flap_coeff: float = 0.0, parasitic: ArrayLike = (0.0, 0.0, 0.0),
                      motor_tau: float = 0.0) -> AeroParams:
    """Rung 3's parameters of a rung-1 vehicle (:meth:`quadctl.params.Vehicle.model_params`): its mass,
    gravity, diagonal inertia, b, d, I_R, drags and gyroscopic reading, the rotor positions (times L) and
    spin signs of its layout (:data:`quadctl.mixer.LAYOUT_GEOMETRY`: '+' of eq. 18, or X), and the
    aerodynamic coefficients given (default zero: rung 2)."""
    readings = {signs: name for name, signs in GYRO_READINGS.items()}
    signs = (prm.gyro_p_sign, prm.gyro_q_sign)
    if signs not in readings:
        raise ConfigError(f"the gyroscopic signs {signs} are not a reading of quadctl.params.GYRO_READINGS")
    geometry = LAYOUT_GEOMETRY[layout_name(prm.layout)]
    return aero_params(
        mass=prm.mass, gravity=prm.gravity, inertia=np.diag([prm.Ix, prm.Iy, prm.Iz]),
        thrust_coeff=prm.thrust_coeff, drag_coeff=prm.drag_coeff,
        rotor_positions=prm.arm_length * np.array(geometry.positions), rotor_directions=geometry.spins,
        rotor_inertia=prm.rotor_inertia, rot_drag=prm.rot_drag, lin_drag=prm.lin_drag, gyro=readings[signs],
        rotor_drag=rotor_drag, inflow_drag=inflow_drag, lift_coeff=lift_coeff, flap_coeff=flap_coeff,
        parasitic=parasitic, motor_tau=motor_tau)


def finite_aero_params(prm: object) -> AeroParams:
    """``prm`` if it is an :class:`AeroParams` of finite numbers with a positive mass; ConfigError otherwise."""
    if not isinstance(prm, AeroParams):
        raise ConfigError(f"prm must be AeroParams (quadctl.plants.aero.aero_params), got {type(prm).__name__}")
    values = np.array([v for field in prm for v in (field if isinstance(field, tuple) else (field,))], dtype=float)
    if not np.all(np.isfinite(values)) or not prm.mass > 0.0:
        raise ConfigError(f"prm must hold finite numbers and a positive mass, got {prm!r}")
    return prm


# -- checked entry points ----------------------------------------------------------------------------------


def _held(w: object, wind: object) -> RotorInput:
    wa = vector(w, 4, "the rotor speeds w (rad/s)")
    va = np.zeros(3) if wind is None else vector(wind, 3, "the wind (m/s)")
    return hold(wa, float(va[0]), float(va[1]), float(va[2]))


def derivatives(x: np.ndarray, w: np.ndarray, prm: AeroParams, wind: np.ndarray | None = None) -> np.ndarray:
    """dx/dt (13,) at the 13-state x with the rotors at the speeds w (4,) in rad/s and the inertial wind
    (3,) in m/s (None: still air); no motor lag. Checked (ConfigError) before the compiled kernel runs."""
    prm = finite_aero_params(prm)
    xa = rigid_body.attitude_quaternion(x)
    out = np.empty(13)
    derivatives_held_kernel(xa, _held(w, wind), prm, out)
    return out


def lagged_derivatives(x: np.ndarray, w_cmd: np.ndarray, prm: AeroParams, wind: np.ndarray | None = None
                       ) -> np.ndarray:
    """dx/dt (17,) of the state with motor lag, x (17,) = (13-state, rotor speeds in rad/s), for the rotor
    speed commands w_cmd (4,) and the wind (3,) in m/s (None: still air); needs ``prm.motor_tau`` > 0.
    Checked (ConfigError) before the compiled kernel runs."""
    prm = finite_aero_params(prm)
    if not prm.motor_tau > 0.0:
        raise ConfigError(f"the motor lag needs motor_tau > 0 s, got {prm.motor_tau!r}")
    xa = vector(x, 17, "the lagged state")
    rigid_body.attitude_quaternion(xa[:13])
    out = np.empty(17)
    lagged_derivatives_held_kernel(xa, _held(w_cmd, wind), prm, out)
    return out


__all__ = [
    "LAGGED_STATE_NAMES",
    "AeroParams",
    "RotorInput",
    "aero_params",
    "body_derivatives",
    "derivatives",
    "derivatives_held",
    "derivatives_held_kernel",
    "finite_aero_params",
    "from_model_params",
    "hold",
    "lagged_derivatives",
    "lagged_derivatives_held",
    "lagged_derivatives_held_kernel",
    "rotor_wrench",
]
