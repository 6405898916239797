"""The geometric position and attitude controller on SE(3) (Lee, Leok, McClamroch 2010; Mellinger, Kumar 2011).

T. Lee, M. Leok, N. H. McClamroch, "Geometric tracking control of a quadrotor UAV on SE(3)",
49th IEEE CDC, 2010, eqs. (15)-(16), in the model's frames (inertial Z down, body z down, thrust
along -z: :mod:`quadctl.model`), which are Lee's. With the position x and velocity v (m, m/s),
the attitude R = Rz(psi) Ry(theta) Rx(phi) (body to inertial), the body rates Omega (rad/s),
J = diag(I_x, I_y, I_z), e_3 = (0, 0, 1) and the reference's flat outputs (position x_d and its
derivatives up to snap, yaw psi_d with its rate and acceleration, :data:`FLAT_COLUMNS`)::

    e_x = x - x_d,   e_v = v - x_d'                                      (m, m/s)
    A   = -k_x e_x - k_v e_v - m g e_3 + m x_d''                          (N: the force asked for)
    f   = -A . R e_3                                                      (N, the thrust U1)
    b_3d = -A / |A|,  b_2d = b_3d x b_1c / |b_3d x b_1c|,  b_1d = b_2d x b_3d,
    R_d = [b_1d b_2d b_3d],  b_1c = (cos psi_d, sin psi_d, 0)
    M   = -k_R e_R - k_Omega e_Omega + Omega x J Omega
          - J (Omega^ R^T R_d Omega_d - R^T R_d Omega_d')                 (N m)

with e_R and e_Omega of the SO(3) law (:mod:`quadctl.controllers.geometric`, the same functions)
and per-axis gains (Lee's scalar gains when the three are equal). The desired body rates come
from the flat outputs (Mellinger, Kumar, "Minimum snap trajectory generation and control for
quadrotors", ICRA 2011, section IV): R_d is differentiated along the reference with A' = m x_d'''
and A'' = m x_d'''' (the feedforward; the derivatives of the feedback terms, which would need the
measured acceleration, are left out, as in Mellinger and Kumar), giving
Omega_d^ = R_d^T R_d' and Omega_d' from R_d'' (:func:`desired_frame`).

``feedforward = "yaw_rate"`` selects the simplified form of RotorPy's ``SE3Control``: Omega_d =
(0, 0, psi_d') in the body frame, e_Omega = Omega - Omega_d and no J(...) term. Its attitude gains
multiply the inertia (J k_p,att); with a diagonal J they are per-axis k_R = J k_p,att and
k_Omega = J k_d,att here. RotorPy's frames are z up (world and body): D = diag(1, -1, -1) maps
its vectors to these, R = D R_rotorpy D, psi = -yaw, M = D M_rotorpy, f unchanged
(tests/unit/test_se3.py checks the two laws agree to 1e-9 on random states, references and gains).

**Flown as a stack** (``--controller se3``): the position part runs in the loop's reference slot
(:func:`se3_reference`, in place of the paper's outer loop; :class:`SE3PositionLoop`) and writes the
thrust f and R_d, Omega_d, Omega_d' as the reference of the attitude part, which is the SO(3) law
(:func:`quadctl.controllers.geometric.geometric_step` with this section's k_R and k_Omega): R_d as its
ZYX Euler angles, Omega_d and Omega_d' as Euler-angle rates and accelerations (W^-1, away from
theta_d = +-90 deg), which that step turns back into the same R_d, Omega_d, Omega_d', so the flight
flies eq. (16) exactly (tested against :func:`se3_command`). The reference is the trajectory's flat
outputs (:meth:`quadctl.trajectories.Trajectory.flat`). Flights fly the ``"flat"`` form; the
``"yaw_rate"`` form is RotorPy's, for the comparison. In the attitude study (no position loop) the
stack flies its attitude part alone.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba.extending import register_jitable

from quadctl.config import Tune, param, position_tune, section
from quadctl.controllers.base import KernelController, sample_time_field
from quadctl.controllers.geometric import (
    GeometricParams,
    attitude_error,
    body_accelerations,
    geometric_step,
    relative_transpose,
    rotation,
)
from quadctl.controllers.registry import register
from quadctl.errors import ConfigError
from quadctl.params import ModelParams
from quadctl.records import Vec3, as_vec3, check_record
from quadctl.trajectories import FLAT_COLUMNS

#: Names accepted by :attr:`SE3Config.feedforward`.
FEEDFORWARDS: tuple[str, ...] = ("flat", "yaw_rate")


@section("se3")
class SE3Config:
    """Gains and form of the SE(3) controller (Lee et al. 2010, eqs. 15-16); per-axis gains (X, Y, Z)."""

    k_x: tuple[float, ...] = param(
        default=(4.7, 4.7, 6.0), unit="N/m",
        doc="position gain k_x per inertial axis (with the paper's 0.75 kg: 2.5 rad/s horizontally; tuned "
        "only on a tracking evaluation: the attitude study has no position loop)",
        gt=0.0, length=3, tune=position_tune(0.1, 100.0),
        per_vehicle="mass",
    )
    k_v: tuple[float, ...] = param(
        default=(3.4, 3.4, 4.0), unit="N s/m",
        doc="velocity gain k_v per inertial axis (a damping ratio of about 0.9 with k_x)",
        gt=0.0, length=3, tune=position_tune(0.05, 50.0),
        per_vehicle="mass",
    )
    k_R: tuple[float, ...] = param(
        default=(2.0, 2.0, 1.0), unit="N m/rad", doc="attitude gain k_R per body axis", gt=0.0, length=3,
        tune=Tune(1e-3, 1e2),
        per_vehicle="inertia",
    )
    k_Omega: tuple[float, ...] = param(
        default=(0.17, 0.17, 0.15), unit="N m s/rad", doc="angular-velocity gain k_Omega per body axis", gt=0.0,
        length=3, tune=Tune(1e-4, 10.0),
        per_vehicle="inertia",
    )
    feedforward: str = param(
        default="flat",
        doc="'flat': desired rates and their derivative from the reference's jerk and snap, with Lee's J(...) "
        "term; 'yaw_rate': RotorPy's simplified form, Omega_d = (0, 0, psi_d') and no J(...) term",
        choices=FEEDFORWARDS,
    )
    sample_time: float = sample_time_field()  # the attitude part's; the position part runs at every step


class SE3Params(NamedTuple):
    """What :func:`se3_command` reads: mass (kg), gravity (m/s^2), inertia J (kg m^2), the gains of
    :class:`SE3Config` and ``flat`` (True: the ``"flat"`` feedforward)."""

    mass: float
    gravity: float
    J: Vec3
    k_x: Vec3
    k_v: Vec3
    k_R: Vec3
    k_Omega: Vec3
    flat: bool


def se3_params(prm: ModelParams, config: SE3Config | None = None) -> SE3Params:
    """The record of :func:`se3_command` for the design model ``prm`` and ``config`` (default gains)."""
    c = SE3Config() if config is None else config
    p = SE3Params(float(prm.mass), float(prm.gravity), as_vec3((prm.Ix, prm.Iy, prm.Iz)), as_vec3(c.k_x),
                  as_vec3(c.k_v), as_vec3(c.k_R), as_vec3(c.k_Omega), c.feedforward == "flat")
    check_record(p, "se3")
    return p


# -- 3-vectors as tuples (no allocation in compiled code) -------------------------------------------------
@register_jitable
def _cross(a, b):  # noqa: ANN001, ANN202
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@register_jitable
def _dot(a, b):  # noqa: ANN001, ANN202
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@register_jitable
def _lin(a, s, b, t):  # noqa: ANN001, ANN202
    """s a + t b."""
    return (s * a[0] + t * b[0], s * a[1] + t * b[1], s * a[2] + t * b[2])


@register_jitable
def unit_derivatives(v, dv, ddv):  # noqa: ANN001, ANN201
    """u = v / |v| and its first two time derivatives, from v and its own (3-tuples).

    With n = |v|: n' = u . v', u' = (v' - u n') / n, n'' = u' . v' + u . v'',
    u'' = (v'' - 2 u' n' - u n'') / n.
    """
    n = math.sqrt(_dot(v, v))
    u = (v[0] / n, v[1] / n, v[2] / n)
    dn = _dot(u, dv)
    du = _lin(dv, 1.0 / n, u, -dn / n)
    ddn = _dot(du, dv) + _dot(u, ddv)
    ddu = (
        (ddv[0] - 2.0 * du[0] * dn - u[0] * ddn) / n,
        (ddv[1] - 2.0 * du[1] * dn - u[1] * ddn) / n,
        (ddv[2] - 2.0 * du[2] * dn - u[2] * ddn) / n,
    )
    return u, du, ddu


@register_jitable
def desired_frame(A, dA, ddA, psi, dpsi, ddpsi):  # noqa: ANN001, ANN201
    """R_d (row by row, as :func:`~quadctl.controllers.geometric.rotation`), Omega_d (rad/s) and Omega_d'
    (rad/s^2) in the desired body frame, from the asked force A (N) with its derivatives and the yaw
    reference (rad, rad/s, rad/s^2): the construction of the module docstring differentiated twice.

    Omega_d^ = R_d^T R_d' gives Omega_d = (b_3 . b_2', b_1 . b_3', b_2 . b_1'); its derivative
    Omega_d' = (b_3' . b_2' + b_3 . b_2'', b_1' . b_3' + b_1 . b_3'', b_2' . b_1' + b_2 . b_1'').
    """
    b3, db3, ddb3 = unit_derivatives((-A[0], -A[1], -A[2]), (-dA[0], -dA[1], -dA[2]), (-ddA[0], -ddA[1], -ddA[2]))
    c, s = math.cos(psi), math.sin(psi)
    b1c = (c, s, 0.0)
    db1c = (-s * dpsi, c * dpsi, 0.0)
    ddb1c = (-s * ddpsi - c * dpsi * dpsi, c * ddpsi - s * dpsi * dpsi, 0.0)
    C = _cross(b3, b1c)
    dC = _lin(_cross(db3, b1c), 1.0, _cross(b3, db1c), 1.0)
    ddC = _lin(_lin(_cross(ddb3, b1c), 1.0, _cross(db3, db1c), 2.0), 1.0, _cross(b3, ddb1c), 1.0)
    b2, db2, ddb2 = unit_derivatives(C, dC, ddC)
    b1 = _cross(b2, b3)
    db1 = _lin(_cross(db2, b3), 1.0, _cross(b2, db3), 1.0)
    ddb1 = _lin(_lin(_cross(ddb2, b3), 1.0, _cross(db2, db3), 2.0), 1.0, _cross(b2, ddb3), 1.0)
    Rd = (b1[0], b2[0], b3[0], b1[1], b2[1], b3[1], b1[2], b2[2], b3[2])
    w = (_dot(b3, db2), _dot(b1, db3), _dot(b2, db1))
    dw = (_dot(db3, db2) + _dot(b3, ddb2), _dot(db1, db3) + _dot(b1, ddb3), _dot(db2, db1) + _dot(b2, ddb1))
    return Rd, w, dw


@register_jitable
def asked_force(x, ref, p):  # noqa: ANN001, ANN201
    """A = -k_x e_x - k_v e_v - m g e_3 + m x_d'' (N) and its feedforward derivatives m x_d''', m x_d''''."""
    m = p.mass
    A = (-p.k_x[0] * (x[0] - ref[0]) - p.k_v[0] * (x[3] - ref[3]) + m * ref[6],
         -p.k_x[1] * (x[1] - ref[1]) - p.k_v[1] * (x[4] - ref[4]) + m * ref[7],
         -p.k_x[2] * (x[2] - ref[2]) - p.k_v[2] * (x[5] - ref[5]) + m * (ref[8] - p.gravity))
    return A, (m * ref[9], m * ref[10], m * ref[11]), (m * ref[12], m * ref[13], m * ref[14])


@register_jitable
def se3_moments(R, w, Rd, wd, dwd, p):  # noqa: ANN001, ANN201
    """The moments M (N m) of eq. (16) for the attitude R, body rates w and the desired R_d, Omega_d,
    Omega_d' (desired body frame); with ``p.flat`` False the ``"yaw_rate"`` form (Omega_d in the body frame,
    no J(...) term)."""
    e = attitude_error(R, Rd)
    J = p.J
    jw = (J[0] * w[0], J[1] * w[1], J[2] * w[2])
    gyro = _cross(w, jw)
    if p.flat:
        c = relative_transpose(R, Rd, wd[0], wd[1], wd[2])  # R^T R_d Omega_d
        dc = relative_transpose(R, Rd, dwd[0], dwd[1], dwd[2])  # R^T R_d Omega_d'
        wc = _cross(w, c)
        ff = (J[0] * (wc[0] - dc[0]), J[1] * (wc[1] - dc[1]), J[2] * (wc[2] - dc[2]))
    else:
        c = wd
        ff = (0.0, 0.0, 0.0)
    return (-p.k_R[0] * e[0] - p.k_Omega[0] * (w[0] - c[0]) + gyro[0] - ff[0],
            -p.k_R[1] * e[1] - p.k_Omega[1] * (w[1] - c[1]) + gyro[1] - ff[1],
            -p.k_R[2] * e[2] - p.k_Omega[2] * (w[2] - c[2]) + gyro[2] - ff[2])


@register_jitable
def se3_command(x, ref, p, out):  # noqa: ANN001, ANN201
    """One call of the SE(3) law (module docstring): (f, M_x, M_y, M_z) in N, N m into ``out`` (4,).

    ``x`` (12,) the state (:mod:`quadctl.model`); ``ref`` (18,) a flat reference sample
    (:data:`FLAT_COLUMNS`); ``p`` an :class:`SE3Params`. Returns nothing; R_d, Omega_d and Omega_d'
    are :func:`desired_frame` of :func:`asked_force`.
    """
    A, dA, ddA = asked_force(x, ref, p)
    Rd, wd, dwd = desired_frame(A, dA, ddA, ref[15], ref[16], ref[17])
    R = rotation(x[6], x[7], x[8])
    out[0] = -(A[0] * R[2] + A[1] * R[5] + A[2] * R[8])  # -A . R e_3
    if not p.flat:
        wd = (0.0, 0.0, ref[16])
    M = se3_moments(R, (x[9], x[10], x[11]), Rd, wd, dwd, p)
    out[1] = M[0]
    out[2] = M[1]
    out[3] = M[2]


@register_jitable
def euler_of(Rd):  # noqa: ANN001, ANN201
    """The ZYX Euler angles (phi, theta, psi) in rad of a rotation given row by row (R = Rz Ry Rx)."""
    return math.atan2(Rd[7], Rd[8]), -math.asin(min(1.0, max(-1.0, Rd[6]))), math.atan2(Rd[3], Rd[0])


@register_jitable
def euler_rates(phi, theta, p, q, r):  # noqa: ANN001, ANN201
    """W(eta)^-1 (p, q, r): the Euler-angle rates of the body rates at (phi, theta) (theta != +-90 deg)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct = math.cos(theta)
    w = q * sf + r * cf
    return p + w * math.tan(theta), q * cf - r * sf, w / ct


@register_jitable(inline="always")
def se3_reference(k, t, xm, vref, flat, oparams, ostate, o, prev, ref9, dt):  # noqa: ANN001, ANN201, ARG001
    """The position part of the stack in the loop's reference slot (:mod:`quadctl.sim.pipeline`): from the
    measured state ``xm`` (12,) and row k of the flat reference ``flat`` (:data:`FLAT_COLUMNS`), the thrust
    f (N) into o[0], R_d's Euler angles into o[1:4] and ref9[0:3], and Omega_d, Omega_d' as Euler-angle
    rates and accelerations into ref9[3:6], ref9[6:9]; ``oparams`` an :class:`SE3Params`."""
    ref = flat[k]
    A, dA, ddA = asked_force(xm, ref, oparams)
    Rd, wd, dwd = desired_frame(A, dA, ddA, ref[15], ref[16], ref[17])
    R = rotation(xm[6], xm[7], xm[8])
    o[0] = -(A[0] * R[2] + A[1] * R[5] + A[2] * R[8])
    phi, theta, psi = euler_of(Rd)
    e = euler_rates(phi, theta, wd[0], wd[1], wd[2])
    c = body_accelerations(phi, theta, e[0], e[1], e[2], 0.0, 0.0, 0.0)  # W' eta'
    ea = euler_rates(phi, theta, dwd[0] - c[0], dwd[1] - c[1], dwd[2] - c[2])
    o[1] = phi
    o[2] = theta
    o[3] = psi
    ref9[0] = phi
    ref9[1] = theta
    ref9[2] = psi
    for i in range(3):
        ref9[3 + i] = e[i]
        ref9[6 + i] = ea[i]


class SE3PositionLoop:
    """The position part of the SE(3) stack in place of :class:`quadctl.outer_loop.OuterLoop`: the record
    :func:`se3_reference` reads (``kernel_params``, after :meth:`reset`), no state of its own, the design
    model ``prm`` and the loop's reference kind (``reference = "se3"``)."""

    reference = "se3"

    def __init__(self, prm: ModelParams, config: SE3Config | None = None) -> None:
        self.prm = prm
        self.config = SE3Config() if config is None else config
        self._params: SE3Params | None = None
        self._state = np.zeros(0)

    def reset(self, dt: float) -> None:  # noqa: ARG002  (the law has no discretised state)
        """Build the record; a ``"yaw_rate"`` form is refused (flights fly the ``"flat"`` one)."""
        if self.config.feedforward != "flat":
            raise ConfigError(f"se3.feedforward = {self.config.feedforward!r} is RotorPy's simplified form, kept "
                              "for comparison with its SE3Control; flights fly 'flat'")
        self._params = se3_params(self.prm, self.config)

    @property
    def kernel_params(self) -> SE3Params:
        """The record of :func:`se3_reference` (after :meth:`reset`)."""
        if self._params is None:
            raise RuntimeError("SE3PositionLoop.reset(dt) must be called first")
        return self._params

    @property
    def state(self) -> np.ndarray:
        """No state (an empty array, what the loop passes on)."""
        return self._state


@register("se3")
class SE3(KernelController):
    """The geometric SE(3) controller as a stack: its attitude part (the SO(3) law with k_R, k_Omega) is the
    inner law the loop calls, its position part (:meth:`position_loop`) replaces the paper's outer loop."""

    Config = SE3Config
    _step = geometric_step

    def _kernel_params(self, dt: float) -> GeometricParams:  # noqa: ARG002  (no discretisation)
        prm = self.prm
        return GeometricParams(as_vec3((prm.Ix, prm.Iy, prm.Iz)), float(prm.arm_length), as_vec3(self.config.k_R),
                               as_vec3(self.config.k_Omega))

    def position_loop(self, prm: ModelParams) -> SE3PositionLoop:
        """The stack's position part on the design model ``prm``, with this controller's gains."""
        return SE3PositionLoop(prm, self.config)


def command(x: np.ndarray, ref: np.ndarray, p: SE3Params) -> np.ndarray:
    """(f, M_x, M_y, M_z) in N, N m of :func:`se3_command` for one state and flat reference sample."""
    out = np.zeros(4)
    se3_command(np.asarray(x, float), np.asarray(ref, float), p, out)
    return out


__all__ = [
    "FEEDFORWARDS",
    "FLAT_COLUMNS",
    "SE3",
    "SE3Config",
    "SE3Params",
    "SE3PositionLoop",
    "asked_force",
    "command",
    "desired_frame",
    "euler_of",
    "euler_rates",
    "se3_command",
    "se3_moments",
    "se3_params",
    "se3_reference",
    "unit_derivatives",
]
