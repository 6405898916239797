"""Attitude quaternions and ZYX Euler angles: conversions, rotation matrix, kinematics.

Convention: q = (w, x, y, z), a Hamilton quaternion with its scalar **first**, of the rotation from the
body frame to the inertial frame, v_I = q (x) (0, v_B) (x) q*, so that R(q) is the T_L of eq. (1) of
the paper, T_L = T_psi T_theta T_phi (yaw psi about Z, pitch theta about the new Y, roll phi about the
new X; inertial Z down, :mod:`quadctl.model`). Body rates Delta = (p, q, r) in rad/s, in the body frame.

Every function takes and returns floats (numba-compiled where it is called from a kernel; plain Python
or numpy arrays elementwise otherwise) and accepts a quaternion of any non-zero norm: R(q), the Euler
angles and their rates are those of q / |q|. Kinematics of body rates::

    q' = 1/2 q (x) (0, p, q, r)

(J. Diebel, "Representing attitude: Euler angles, unit quaternions, and rotation vectors", Stanford
University, 2006; RotorPy's ``quat_dot`` is the same law written scalar last), which keeps |q|
constant in exact arithmetic (the derivative is orthogonal to q).
"""

from __future__ import annotations

import numpy as np
from numba.extending import register_jitable

from quadctl.params import Real


@register_jitable
def from_euler(phi: Real, theta: Real, psi: Real) -> tuple[Real, Real, Real, Real]:
    """The unit quaternion (w, x, y, z) of T_L = T_psi T_theta T_phi, eq. (1); angles in rad.

    q = q_z(psi) (x) q_y(theta) (x) q_x(phi), each q_a(alpha) = (cos(alpha/2), sin(alpha/2) a).
    """
    cf = np.cos(0.5 * phi)
    sf = np.sin(0.5 * phi)
    ct = np.cos(0.5 * theta)
    st = np.sin(0.5 * theta)
    cp = np.cos(0.5 * psi)
    sp = np.sin(0.5 * psi)
    return (
        cf * ct * cp + sf * st * sp,
        sf * ct * cp - cf * st * sp,
        cf * st * cp + sf * ct * sp,
        cf * ct * sp - sf * st * cp,
    )


@register_jitable
def rotation(w: Real, x: Real, y: Real, z: Real) -> tuple[Real, Real, Real, Real, Real, Real, Real, Real, Real]:
    """R(q / |q|) row by row, (R00, R01, R02, R10, ..., R22): v_inertial = R v_body."""
    ww = w * w
    xx = x * x
    yy = y * y
    zz = z * z
    s = 1.0 / (ww + xx + yy + zz)
    s2 = 2.0 * s
    return (
        (ww + xx - yy - zz) * s, (x * y - w * z) * s2, (x * z + w * y) * s2,
        (x * y + w * z) * s2, (ww - xx + yy - zz) * s, (y * z - w * x) * s2,
        (x * z - w * y) * s2, (y * z + w * x) * s2, (ww - xx - yy + zz) * s,
    )


@register_jitable
def body_z(w: Real, x: Real, y: Real, z: Real) -> tuple[Real, Real, Real]:
    """The third column of R(q / |q|): the body z axis in the inertial frame (the direction of -thrust)."""
    s = 1.0 / (w * w + x * x + y * y + z * z)
    s2 = 2.0 * s
    return (x * z + w * y) * s2, (y * z - w * x) * s2, (w * w - x * x - y * y + z * z) * s


@register_jitable
def to_euler(w: Real, x: Real, y: Real, z: Real) -> tuple[Real, Real, Real]:
    """ZYX Euler angles (phi, theta, psi) in rad of q / |q|: phi, psi in (-pi, pi], theta in [-pi/2, pi/2].

    From the entries of n R (n = |q|^2): psi = atan2(R10, R00), theta = atan2(-R20, sqrt(R21^2 + R22^2)),
    and phi from the second row of T_psi^T R = T_theta T_phi, which is (0, cos phi, -sin phi):
    phi = atan2(sin psi R02 - cos psi R12, cos psi R11 - sin psi R01) (= atan2(R21, R22) away from
    gimbal lock). Near theta = +-pi/2, where psi alone is ill-conditioned, phi follows the psi chosen, so
    the three angles always rebuild R(q) to rounding.
    """
    r20 = 2.0 * (x * z - w * y)
    r21 = 2.0 * (y * z + w * x)
    r22 = w * w - x * x - y * y + z * z
    r10 = 2.0 * (x * y + w * z)
    r00 = w * w + x * x - y * y - z * z
    r01 = 2.0 * (x * y - w * z)
    r11 = w * w - x * x + y * y - z * z
    r02 = 2.0 * (x * z + w * y)
    r12 = 2.0 * (y * z - w * x)
    psi = np.arctan2(r10, r00)
    sp = np.sin(psi)
    cp = np.cos(psi)
    return np.arctan2(sp * r02 - cp * r12, cp * r11 - sp * r01), np.arctan2(-r20, np.sqrt(r21 * r21 + r22 * r22)), psi


@register_jitable
def kinematics(w: Real, x: Real, y: Real, z: Real, p: Real, q: Real, r: Real) -> tuple[Real, Real, Real, Real]:
    """q' = 1/2 q (x) (0, p, q, r) (1/s): the quaternion rate of the body rates (p, q, r) in rad/s."""
    return (
        0.5 * (-x * p - y * q - z * r),
        0.5 * (w * p + y * r - z * q),
        0.5 * (w * q + z * p - x * r),
        0.5 * (w * r + x * q - y * p),
    )


@register_jitable
def euler_rates(w: Real, x: Real, y: Real, z: Real, wd: Real, xd: Real, yd: Real, zd: Real
                ) -> tuple[Real, Real, Real]:
    """(phi', theta', psi') in rad/s of a quaternion q moving at q' = (wd, xd, yd, zd): the time derivative
    of :func:`to_euler` along q' (phi = atan2(R21, R22) there), d atan2(a, b) = (b a' - a b') / (a^2 + b^2).
    Singular at theta = +-pi/2.

    An independent route to eqs. (15)-(17): it differentiates the angles' extraction from the
    quaternion, and never uses the body rates.
    """
    r20 = 2.0 * (x * z - w * y)
    r21 = 2.0 * (y * z + w * x)
    r22 = w * w - x * x - y * y + z * z
    r10 = 2.0 * (x * y + w * z)
    r00 = w * w + x * x - y * y - z * z
    d20 = 2.0 * (xd * z + x * zd - wd * y - w * yd)
    d21 = 2.0 * (yd * z + y * zd + wd * x + w * xd)
    d22 = 2.0 * (w * wd - x * xd - y * yd + z * zd)
    d10 = 2.0 * (xd * y + x * yd + wd * z + w * zd)
    d00 = 2.0 * (w * wd + x * xd - y * yd - z * zd)
    c2 = r21 * r21 + r22 * r22  # (n cos theta)^2
    c = np.sqrt(c2)
    cd = (r21 * d21 + r22 * d22) / c
    return (
        (r22 * d21 - r21 * d22) / c2,
        (r20 * cd - c * d20) / (r20 * r20 + c2),
        (r00 * d10 - r10 * d00) / (r10 * r10 + r00 * r00),
    )


__all__ = ["body_z", "euler_rates", "from_euler", "kinematics", "rotation", "to_euler"]
