"""Geometric attitude controller on SO(3) (Lee, Leok, McClamroch 2010), an inner law for the paper's outer loop.

T. Lee, M. Leok, N. H. McClamroch, "Geometric tracking control of a quadrotor UAV on SE(3)",
49th IEEE Conference on Decision and Control, 2010, eqs. (10)-(11) and (16). The attitude R
(body to inertial) and the desired attitude R_d are the rotation matrices of the state's and
the reference's Euler angles in the model's convention, R = Rz(psi) Ry(theta) Rx(phi) (the
T_L of eq. 1; its third column is the thrust direction of eqs. 9-11). With the body rates
Omega = (p, q, r) and J = diag(I_x, I_y, I_z)::

    e_R     = 1/2 (R_d^T R - R^T R_d)^v                                  (rad)
    e_Omega = Omega - R^T R_d Omega_d                                     (rad/s)
    M       = -k_R e_R - k_Omega e_Omega + Omega x J Omega
              - J (Omega^ R^T R_d Omega_d - R^T R_d Omega_d')             (N m)

(^v the inverse of the hat map, per-axis gains k_R, k_Omega: Lee's scalar gains when the three
are equal). The command is U2 = M_x / L, U3 = M_y / L, U4 = M_z (eqs. 12-14: the roll and
pitch moments are L U2 and L U3). The reference's rates ref[3:6] and their derivatives ref[6:9]
are the Euler-angle rates and accelerations of the reference, as the outer loop's rate
reference makes them (zero by default); the desired body rates are
Omega_d = W(eta_d) eta_d' and Omega_d' = W(eta_d) eta_d'' + W'(eta_d, eta_d') eta_d', with W the
map of Euler rates to body rates (the inverse of eqs. 15-17).

The law compensates the rigid body's own gyroscopic term Omega x J Omega, not the rotors'
(eq. 19's) nor the rotational drag of eqs. (12)-(14): with Omega_d = 0 and equal gains the
function V = 1/2 Omega^T J Omega + k_R Psi, Psi = 1/2 tr(I - R_d^T R), decreases on the plant
as dV/dt = -(k_Omega + K_d^R) |Omega|^2 (the rotors' gyroscopic moment is orthogonal to Omega),
up to the saturation: tests/unit/test_geometric.py checks it on the nonlinear model.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba.extending import register_jitable

from quadctl._compile import kernel
from quadctl.config import Tune, param, section
from quadctl.controllers.base import KernelController, sample_time_field
from quadctl.controllers.registry import register
from quadctl.records import Vec3, as_vec3


@section("geometric")
class GeometricConfig:
    """Gains of the geometric attitude controller on SO(3) (Lee et al. 2010, eq. 16)."""

    k_R: tuple[float, ...] = param(
        default=(2.0, 2.0, 1.0), unit="N m/rad",
        doc="attitude gain k_R per body axis (x, y, z): the moment per unit of the attitude error e_R "
        "(with J: a natural frequency of 20, 20 and 10 rad/s about hover)",
        gt=0.0, length=3, tune=Tune(1e-3, 1e2),
        per_vehicle="inertia",
    )
    k_Omega: tuple[float, ...] = param(
        default=(0.17, 0.17, 0.15), unit="N m s/rad",
        doc="angular-velocity gain k_Omega per body axis: the moment per unit of the rate error e_Omega "
        "(with k_R and J alone: a damping ratio of about 0.8 about hover; the rotational drag adds to it)",
        gt=0.0, length=3, tune=Tune(1e-4, 10.0),
        per_vehicle="inertia",
    )
    sample_time: float = sample_time_field()


class GeometricParams(NamedTuple):
    """What :func:`geometric_step` reads: the inertia ``J`` (I_x, I_y, I_z; kg m^2), the arm length ``L`` (m)
    and the gains ``k_R`` (N m/rad) and ``k_Omega`` (N m s/rad) per body axis."""

    J: Vec3
    L: float
    k_R: Vec3
    k_Omega: Vec3


@register_jitable
def rotation(phi: float, theta: float, psi: float) -> tuple[float, ...]:
    """R = Rz(psi) Ry(theta) Rx(phi) (body to inertial), row by row: (R11, R12, R13, R21, ..., R33)."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    return (cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf,
            sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf,
            -st, ct * sf, ct * cf)


@register_jitable
def body_rates(phi: float, theta: float, dphi: float, dtheta: float, dpsi: float) -> tuple[float, float, float]:
    """The body rates (p, q, r) of the Euler rates (phi', theta', psi') at (phi, theta): W(eta) eta'."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    return dphi - st * dpsi, cf * dtheta + sf * ct * dpsi, -sf * dtheta + cf * ct * dpsi


@register_jitable
def body_accelerations(phi: float, theta: float, dphi: float, dtheta: float, dpsi: float, ddphi: float,
                       ddtheta: float, ddpsi: float) -> tuple[float, float, float]:
    """The derivative of :func:`body_rates` along the Euler motion: W(eta) eta'' + W'(eta, eta') eta'."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    return (ddphi - st * ddpsi - ct * dtheta * dpsi,
            cf * ddtheta + sf * ct * ddpsi - sf * dphi * dtheta + (cf * ct * dphi - sf * st * dtheta) * dpsi,
            -sf * ddtheta + cf * ct * ddpsi - cf * dphi * dtheta - (sf * ct * dphi + cf * st * dtheta) * dpsi)


@register_jitable
def attitude_error(R: tuple[float, ...], Rd: tuple[float, ...]) -> tuple[float, float, float]:
    """e_R = 1/2 (R_d^T R - R^T R_d)^v (rad) of two rotations given row by row (:func:`rotation`).

    With A = R_d^T R (A[i, j] = sum_k R_d[k, i] R[k, j]), R^T R_d = A^T and e_R = 1/2 (A - A^T)^v.
    """
    a21 = Rd[2] * R[1] + Rd[5] * R[4] + Rd[8] * R[7]
    a12 = Rd[1] * R[2] + Rd[4] * R[5] + Rd[7] * R[8]
    a02 = Rd[0] * R[2] + Rd[3] * R[5] + Rd[6] * R[8]
    a20 = Rd[2] * R[0] + Rd[5] * R[3] + Rd[8] * R[6]
    a10 = Rd[1] * R[0] + Rd[4] * R[3] + Rd[7] * R[6]
    a01 = Rd[0] * R[1] + Rd[3] * R[4] + Rd[6] * R[7]
    return 0.5 * (a21 - a12), 0.5 * (a02 - a20), 0.5 * (a10 - a01)


@register_jitable
def relative_transpose(R: tuple[float, ...], Rd: tuple[float, ...], v0: float, v1: float, v2: float
                       ) -> tuple[float, float, float]:
    """R^T R_d v: a vector of the desired body frame in the body frame."""
    w0 = Rd[0] * v0 + Rd[1] * v1 + Rd[2] * v2  # R_d v
    w1 = Rd[3] * v0 + Rd[4] * v1 + Rd[5] * v2
    w2 = Rd[6] * v0 + Rd[7] * v1 + Rd[8] * v2
    return (R[0] * w0 + R[3] * w1 + R[6] * w2, R[1] * w0 + R[4] * w1 + R[7] * w2,
            R[2] * w0 + R[5] * w1 + R[8] * w2)


@kernel
def geometric_step(t, x, ref, params, state, u_out):  # noqa: ANN001, ANN201, ARG001
    """One call of the SO(3) law (module docstring): (U2, U3, U4) in N, N, N m into ``u_out``.

    ``x`` (phi, theta, psi, p, q, r); ``ref`` (9,): reference angles, their rates and accelerations;
    ``params`` a :class:`GeometricParams`; no state.
    """
    R = rotation(x[0], x[1], x[2])
    Rd = rotation(ref[0], ref[1], ref[2])
    e = attitude_error(R, Rd)
    wd = body_rates(ref[0], ref[1], ref[3], ref[4], ref[5])
    dwd = body_accelerations(ref[0], ref[1], ref[3], ref[4], ref[5], ref[6], ref[7], ref[8])
    c = relative_transpose(R, Rd, wd[0], wd[1], wd[2])  # R^T R_d Omega_d
    dc = relative_transpose(R, Rd, dwd[0], dwd[1], dwd[2])  # R^T R_d Omega_d'
    p, q, r = x[3], x[4], x[5]
    J = params.J
    jw0, jw1, jw2 = J[0] * p, J[1] * q, J[2] * r
    gyro = (q * jw2 - r * jw1, r * jw0 - p * jw2, p * jw1 - q * jw0)  # Omega x J Omega
    cross = (q * c[2] - r * c[1], r * c[0] - p * c[2], p * c[1] - q * c[0])  # Omega^ R^T R_d Omega_d
    w = (p, q, r)
    for i in range(3):
        m = (-params.k_R[i] * e[i] - params.k_Omega[i] * (w[i] - c[i]) + gyro[i]
             - J[i] * (cross[i] - dc[i]))
        u_out[i] = m / params.L if i < 2 else m


@register("geometric")
class Geometric(KernelController):
    """The geometric attitude law on SO(3) (Lee et al. 2010): PD on the rotation error e_R and the rate error
    e_Omega, with the rigid body's gyroscopic term and the desired rates' feedforward."""

    Config = GeometricConfig
    _step = geometric_step

    def _kernel_params(self, dt: float) -> GeometricParams:  # noqa: ARG002  (no discretisation)
        prm = self.prm
        return GeometricParams(as_vec3((prm.Ix, prm.Iy, prm.Iz)), float(prm.arm_length), as_vec3(self.config.k_R),
                               as_vec3(self.config.k_Omega))


__all__ = [
    "Geometric",
    "GeometricConfig",
    "GeometricParams",
    "attitude_error",
    "body_accelerations",
    "body_rates",
    "geometric_step",
    "relative_transpose",
    "rotation",
]
