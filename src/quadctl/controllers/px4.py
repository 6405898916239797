"""A PX4-style cascaded attitude controller: a quaternion P loop on the attitude, a PID loop on the body rates.

The structure is the one of the PX4 autopilot's multicopter attitude and rate controllers (PX4 User Guide,
"Controller Diagrams", multicopter attitude controller), which implement the attitude law of
D. Brescianini, M. Hehn, R. D'Andrea, "Nonlinear quadrocopter attitude control", technical report,
ETH Zurich, 2013: a proportional law on the error quaternion in which the reduced attitude (the thrust
direction, i.e. roll and pitch) is controlled first and the yaw error is weighted down. The attitude
part follows PX4's ``AttitudeControl::update`` (``src/modules/mc_att_control/AttitudeControl/
AttitudeControl.cpp``), the rate part ``RateControl::update`` and ``RateControl::updateIntegral``
(``src/lib/rate_control/rate_control.cpp``); the attitude part was checked step by step against
``AttitudeControl::update`` in PX4's sources (the reduced attitude, its 1e-5 corner case, the yaw
weight's recombination, the canonical error and the gain compensation of ``setProportionalGain``; a
recent PX4 adds a second-order reference model ahead of it, not modelled here). The PX4 parameter each
config field stands for is named in its doc. Equation numbers of the report are not cited because
they could not be checked here.

Conventions: Hamilton quaternions q = (w, x, y, z) of the body-to-inertial rotation, the model's
R = Rz(psi) Ry(theta) Rx(phi) (:func:`quadctl.controllers.geometric.rotation`), which is PX4's convention
too (body to NED, Z down); a (x) b the Hamilton product (b applied first); q* the conjugate; e_z(q) the third
column of R(q), the body z axis in the inertial frame; canonical(q) = q with the sign making its first
non-zero component (normally w) positive.

**Attitude loop (rate setpoint).** q from the measured (phi, theta, psi), q_d from ref[0:3]::

    q_r  = arc(e_z(q), e_z(q_d)) (x) q      reduced desired attitude: q tilted by the shortest rotation
                                           that gives it q_d's z axis (the thrust direction)
    q_m  = canonical(q_r* (x) q_d)          the rest of q_d: a rotation about z by an angle alpha,
                                           q_m = (cos(alpha/2), 0, 0, sin(alpha/2))
    q_d' = q_r (x) (cos(w_y acos q_m,w), 0, 0, sin(w_y asin q_m,z))      the yaw blended, w_y in [0, 1]
    q_e  = q* (x) q_d'                      the error, the rotation from q to q_d', in the body frame
    e_q  = 2 sign(q_e,w) q_e,vec            (rad) 2 sin(angle/2) n, about angle n for small angles
    Omega_sp,i = sat_{Omega_max,i}( k_att,i e_q,i + (R^T R_d Omega_d)_i )            (rad/s)

arc(a, b) is PX4's shortest-arc quaternion from unit vector a to unit vector b
(q ~ (a.b + 1, a x b); a 180 degree turn about an axis perpendicular to a when they are opposite), and,
as in PX4, when its x or y component is within 1e-5 of 1 (a 180 degree tilt about a horizontal axis)
q_r = q_d. With w_y = 1, q_d' = q_d (the full attitude error); with w_y = 0 the yaw error is ignored and
e_q is the tilt error alone (its z component vanishes). The yaw weight scales the yaw angle of the
error, not the tilt: q_e(w_y) = q_e(0) (x) (cos(w_y alpha/2), 0, 0, sin(w_y alpha/2)). As in PX4's
``AttitudeControl::setProportionalGain``, the yaw gain is divided by w_y (when w_y > 1e-4) so that the
configured k_att,z is the small-angle yaw gain: for a pure yaw error alpha, Omega_sp,z =
(k_att,z / w_y) 2 sin(w_y alpha / 2) ~ k_att,z alpha.

The feedforward is the reference's body rate Omega_d = W(eta_d) eta_d'
(:func:`quadctl.controllers.geometric.body_rates`, eta_d' = ref[3:6]), expressed in the current body frame by
R^T R_d. For a yaw-rate reference alone, Omega_d = R_d^T e_Z psi_d' and the term is R^T e_Z psi_d', PX4's
yaw-rate feedforward (``q.inversed().dcm_z() * yawspeed_setpoint``) exactly; PX4 has no feedforward of the
roll and pitch rates and none of the reference's accelerations (ref[6:9], unused here). The limit is
applied after the feedforward, as in PX4 (MC_ROLLRATE_MAX, MC_PITCHRATE_MAX, MC_YAWRATE_MAX).

**Rate loop (body moments).** Per body axis i, e_i = Omega_sp,i - Omega_i (rad/s), at the call period dt::

    M_i  = K_p,i e_i + I_i - K_d,i D_i + K_ff,i Omega_sp,i                         (N m)
    D_i  = omega_c (Omega_i - z_i),   z_{k+1} = a z_k + (1 - a) Omega_i,k,  a = exp(-omega_c dt)
    I_{k+1} = clamp(I_k + K_i,i f_i e'_i dt, -I_lim,i, I_lim,i)
    f_i  = max(0, 1 - (e'_i / e_taper)^2),   e'_i = e_i, but min(e_i, 0) when U_i is at or above its upper
           bound and max(e_i, 0) when at or below its lower bound (anti-windup)

D is the derivative of the *measured* rate (the angular acceleration PX4 differentiates from the gyro), not
of the error, so that a step of the rate setpoint gives no derivative kick; it is low-passed by
omega_c s / (s + omega_c) with omega_c = 2 pi f_c (PX4: IMU_DGYRO_CUTOFF), discretised exactly as
:mod:`quadctl.controllers.pid` discretises its derivative filter (zero-order-hold equivalent); z starts at
the first measured rate, so D = 0 at the first call (PX4 resets its filter to the current sample). With
f_c = 0 D is the backward difference (Omega_k - Omega_{k-1}) / dt. The integrator is forward Euler (the
output at t_k uses I_k), holds the integral *term* (N m, PX4's ``_rate_int``: K_i is applied before the
sum, so a change of K_i does not jump the output) and is clamped to +-I_lim (MC_RR_INT_LIM, ...). f_i is
PX4's I-term factor, which tapers the integration at large rate errors (e_taper = 400 deg/s in PX4;
``int_taper_rate = 0`` disables it). The anti-windup is PX4's rule, with the saturation read differently:
PX4 takes the saturation flags the control allocator last reported; here this call's U = (M_x / L, M_y / L,
M_z) is compared with the saturation bounds the controller is built with (the simulator saturates the same U
afterwards). Without bounds (``saturation=None``) only the clamp acts.

**Output and units.** U2 = M_x / L, U3 = M_y / L, U4 = M_z (N, N, N m; eqs. 12-14 of the paper: the roll
and pitch moments are L U2 and L U3). The gains are *physical*: K_p and K_ff in N m s/rad, K_i in N m/rad,
K_d in N m s^2/rad, I_lim in N m; k_att in 1/s (rad/s of rate setpoint per rad of error), as PX4's
MC_ROLL_P etc. PX4's rate gains are instead normalised (the output is a torque setpoint in [-1, 1] that the
control allocator maps onto the actuators); a PX4 gain times the airframe's full-scale moment is roughly
the physical gain here (how exactly depends on the allocator's scaling, which this model does not have).
The defaults of k_att, w_y, the rate limits, the taper and the cutoff are PX4's
defaults as the author knows them (MC_ROLL_P = MC_PITCH_P = 6.5, MC_YAW_P = 2.8, MC_YAW_WEIGHT = 0.4,
220/220/200 deg/s, 400 deg/s, 30 Hz; not checked against the sources here). The rate-loop gains are chosen
for Table 1's vehicle, whose rotational drag K_d^R = 0.15 N m s/rad is of the order of the P gain (so the
integrator carries a good part of the moment while the vehicle turns): linearised about hover, each axis is
(I_a + K_d) s^3 + (K_d^R + K_p) s^2 + (K_p k_att + K_i) s + K_i k_att = 0 (the D filter neglected), with
poles -46.7, -3.64 +- 0.66j (damping ratio 0.98) in roll and pitch and -55.1, -1.72 +- 0.90j (0.89) in yaw.
Divided by the vehicle's full-scale moments (L 1.5 m g = 1.77 N m in roll and pitch, m g L = 1.18 N m in
yaw) they read P 0.23, I 0.57, D 0.0028 and P 0.34, I 0.59, limits 0.28 and 0.30 in PX4's normalised units,
against PX4's default P 0.15, I 0.2, D 0.003 (roll, pitch) and P 0.2, I 0.1 (yaw), limits 0.3.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba.extending import register_jitable

from quadctl._compile import kernel
from quadctl.config import Group, Tune, param, section
from quadctl.controllers.base import KernelController, sample_time_field
from quadctl.controllers.design_model import saturation_bounds
from quadctl.controllers.geometric import body_rates, relative_transpose, rotation
from quadctl.controllers.registry import register
from quadctl.records import Vec3, Vec4, as_vec3

#: Index of the "first call done" flag in the state (after the integrals I and the filter states z, 3 each).
_STARTED = 6
#: PX4's threshold below which the yaw weight is taken as zero (the yaw gain is then not divided by it).
_YAW_WEIGHT_EPS = 1e-4
#: PX4's test of a 180 degree tilt in ``AttitudeControl::update``: |x| or |y| of the arc within this of 1.
_HALF_TURN_EPS = 1e-5
#: PX4's threshold on |a x b| below which two opposite vectors are treated as antiparallel in the arc.
_PARALLEL_EPS = 1e-5


@section("px4")
class PX4Config:
    """Gains of the PX4-style cascade: the quaternion attitude P loop and the body-rate PID loop.

    Tuples are per body axis (x roll, y pitch, z yaw).
    """

    k_att: tuple[float, ...] = param(
        default=(6.5, 6.5, 2.8), unit="1/s",
        doc="attitude P gain per axis: rate setpoint per rad of the error e_q (PX4 MC_ROLL_P, MC_PITCH_P, "
        "MC_YAW_P; the yaw gain is the small-angle one, divided internally by yaw_weight as PX4 does)",
        gt=0.0, length=3, tune=Tune(0.1, 100.0),
    )
    yaw_weight: float = param(
        default=0.4, unit="-",
        doc="weight w_y of the yaw error against the tilt (reduced attitude) error, in [0, 1]: 1 the full "
        "attitude error, 0 no yaw control (PX4 MC_YAW_WEIGHT)",
        min=0.0, max=1.0,
    )
    max_rate: tuple[float, ...] = param(
        default=(math.radians(220.0), math.radians(220.0), math.radians(200.0)), unit="rad/s",
        doc="limit of the body-rate setpoint per axis, feedforward included (PX4 MC_ROLLRATE_MAX, "
        "MC_PITCHRATE_MAX, MC_YAWRATE_MAX: 220, 220, 200 deg/s)",
        gt=0.0, length=3,
    )
    rate_kp: tuple[float, ...] = param(
        default=(0.4, 0.4, 0.4), unit="N m s/rad",
        doc="rate P gain K_p per axis: moment per rad/s of rate error (PX4 MC_*RATE_P, here physical)",
        min=0.0, length=3, tune=Tune(1e-3, 10.0),
        per_vehicle="inertia",
    )
    rate_ki: tuple[float, ...] = param(
        default=(1.0, 1.0, 0.7), unit="N m/rad",
        doc="rate I gain K_i per axis: moment per rad of integrated rate error (PX4 MC_*RATE_I, here physical)",
        min=0.0, length=3, tune=Tune(1e-4, 10.0),
        per_vehicle="inertia",
    )
    rate_kd: tuple[float, ...] = param(
        default=(0.005, 0.005, 0.0), unit="N m s^2/rad",
        doc="rate D gain K_d per axis, on the measured angular acceleration, not the error (PX4 MC_*RATE_D, "
        "here physical; yaw 0 as in PX4)",
        min=0.0, length=3, tune=Tune(1e-5, 0.1, groups=(Group("roll_pitch", (0, 1)),)),
        per_vehicle="inertia",
    )
    rate_ff: tuple[float, ...] = param(
        default=(0.0, 0.0, 0.0), unit="N m s/rad",
        doc="rate feedforward gain K_ff per axis: moment per rad/s of rate setpoint (PX4 MC_*RATE_FF)",
        min=0.0, length=3,
        per_vehicle="inertia",
    )
    int_lim: tuple[float, ...] = param(
        default=(0.5, 0.5, 0.35), unit="N m",
        doc="bound of the rate integrator's moment per axis (PX4 MC_RR_INT_LIM, MC_PR_INT_LIM, MC_YR_INT_LIM, "
        "here physical)",
        min=0.0, length=3,
        per_vehicle="inertia",
    )
    int_taper_rate: float = param(
        default=math.radians(400.0), unit="rad/s",
        doc="rate error e_taper of PX4's I-term factor max(0, 1 - (e/e_taper)^2), which slows the integration "
        "at large errors (PX4: 400 deg/s, fixed); 0 disables the factor",
        min=0.0,
    )
    d_cutoff: float = param(
        default=30.0, unit="Hz",
        doc="cutoff f_c of the first-order low-pass on the measured angular acceleration of the D term "
        "(PX4 IMU_DGYRO_CUTOFF); 0 for the unfiltered backward difference",
        min=0.0,
    )
    sample_time: float = sample_time_field()


class PX4Params(NamedTuple):
    """What :func:`px4_step` reads.

    ``k_att`` the attitude gains (1/s) with the yaw gain already divided by ``yaw_weight`` (PX4's
    compensation; module docstring); ``max_rate`` (rad/s); the rate gains ``kp``, ``ki``, ``kd``, ``kff`` and
    ``int_lim`` in the units of :class:`PX4Config`; ``taper`` e_taper (rad/s, 0: off); ``filtered`` whether
    the D term is low-passed, ``omega_c`` its cutoff (rad/s) and ``alpha`` = exp(-omega_c dt); ``dt`` the
    call period (s); ``L`` the arm length (m); ``lower``, ``upper`` the bounds of (U2, U3, U4) for the
    anti-windup (+-inf without saturation).
    """

    k_att: Vec3
    yaw_weight: float
    max_rate: Vec3
    kp: Vec3
    ki: Vec3
    kd: Vec3
    kff: Vec3
    int_lim: Vec3
    taper: float
    filtered: bool
    omega_c: float
    alpha: float
    dt: float
    L: float
    lower: Vec3
    upper: Vec3


# --------------------------------------------------------------------------- quaternions
@register_jitable
def euler_quaternion(phi: float, theta: float, psi: float) -> Vec4:
    """The unit quaternion (w, x, y, z) of R = Rz(psi) Ry(theta) Rx(phi) (body to inertial)."""
    cf, sf = np.cos(0.5 * phi), np.sin(0.5 * phi)
    ct, st = np.cos(0.5 * theta), np.sin(0.5 * theta)
    cp, sp = np.cos(0.5 * psi), np.sin(0.5 * psi)
    return (cf * ct * cp + sf * st * sp, sf * ct * cp - cf * st * sp, cf * st * cp + sf * ct * sp,
            cf * ct * sp - sf * st * cp)


@register_jitable
def quat_multiply(a: Vec4, b: Vec4) -> Vec4:
    """The Hamilton product a (x) b (the rotation b, then a)."""
    return (a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
            a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
            a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
            a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0])


@register_jitable
def quat_conjugate(q: Vec4) -> Vec4:
    """q* = (w, -x, -y, -z): the inverse of a unit quaternion."""
    return (q[0], -q[1], -q[2], -q[3])


@register_jitable
def quat_canonical(q: Vec4) -> Vec4:
    """q or -q, whichever has its first non-zero component positive (PX4's ``Quaternion::canonical``)."""
    for i in range(4):
        if q[i] > 0.0:
            return q
        if q[i] < 0.0:
            return (-q[0], -q[1], -q[2], -q[3])
    return q


@register_jitable
def quat_dcm_z(q: Vec4) -> Vec3:
    """The third column of R(q): the body z axis in the inertial frame."""
    w, x, y, z = q
    return (2.0 * (w * y + x * z), 2.0 * (y * z - w * x), w * w - x * x - y * y + z * z)


@register_jitable
def shortest_arc(a: Vec3, b: Vec3) -> Vec4:
    """The unit quaternion of the smallest rotation taking the unit vector a to the unit vector b.

    PX4's ``Quaternion(src, dst)``: q ~ (a.b + |a||b|, a x b); for opposite vectors (|a x b| below 1e-5 and
    a.b < 0) a half turn about an axis perpendicular to a, built from a's smallest-magnitude component.
    """
    c0 = a[1] * b[2] - a[2] * b[1]
    c1 = a[2] * b[0] - a[0] * b[2]
    c2 = a[0] * b[1] - a[1] * b[0]
    dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    if math.sqrt(c0 * c0 + c1 * c1 + c2 * c2) < _PARALLEL_EPS and dot < 0.0:
        m0, m1, m2 = abs(a[0]), abs(a[1]), abs(a[2])
        if m0 < m1:
            if m0 < m2:
                c0, c1, c2 = 0.0, a[2], -a[1]
            else:
                c0, c1, c2 = a[1], -a[0], 0.0
        elif m1 < m2:
            c0, c1, c2 = -a[2], 0.0, a[0]
        else:
            c0, c1, c2 = a[1], -a[0], 0.0
        n = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        w, c0, c1, c2 = 0.0, c0 / n, c1 / n, c2 / n
    else:
        w = dot + math.sqrt((a[0] * a[0] + a[1] * a[1] + a[2] * a[2]) * (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]))
    n = math.sqrt(w * w + c0 * c0 + c1 * c1 + c2 * c2)
    return (w / n, c0 / n, c1 / n, c2 / n)


@register_jitable
def attitude_error(q: Vec4, qd: Vec4, yaw_weight: float) -> Vec3:
    """The tilt-prioritised attitude error e_q = 2 sign(q_e,w) q_e,vec (rad) of the module docstring.

    ``q`` the attitude, ``qd`` the desired attitude (unit quaternions, body to inertial), ``yaw_weight``
    w_y in [0, 1]; e_q is in the body frame (PX4's ``AttitudeControl::update`` before the gains).
    """
    qr = shortest_arc(quat_dcm_z(q), quat_dcm_z(qd))
    if abs(qr[1]) > 1.0 - _HALF_TURN_EPS or abs(qr[2]) > 1.0 - _HALF_TURN_EPS:
        qr = qd  # a half turn of the thrust axis: the full attitude error (PX4's corner case)
    else:
        qr = quat_multiply(qr, q)  # the reduced desired attitude: q tilted onto q_d's z axis
    qm = quat_canonical(quat_multiply(quat_conjugate(qr), qd))  # the yaw rotation that remains
    mw = min(max(qm[0], -1.0), 1.0)
    mz = min(max(qm[3], -1.0), 1.0)
    qdw = quat_multiply(qr, (math.cos(yaw_weight * math.acos(mw)), 0.0, 0.0, math.sin(yaw_weight * math.asin(mz))))
    qe = quat_canonical(quat_multiply(quat_conjugate(q), qdw))
    return (2.0 * qe[1], 2.0 * qe[2], 2.0 * qe[3])


@register_jitable
def rate_setpoint(x: np.ndarray, ref: np.ndarray, k_att: Vec3, yaw_weight: float, max_rate: Vec3) -> Vec3:
    """The body-rate setpoint Omega_sp (rad/s) of the attitude loop (module docstring).

    ``x`` the measured (phi, theta, psi, ...), ``ref`` the reference (angles, Euler rates, ...); ``k_att``
    the gains as the step uses them (the yaw gain already divided by the yaw weight).
    """
    e = attitude_error(euler_quaternion(x[0], x[1], x[2]), euler_quaternion(ref[0], ref[1], ref[2]), yaw_weight)
    wd = body_rates(ref[0], ref[1], ref[3], ref[4], ref[5])
    ff = relative_transpose(rotation(x[0], x[1], x[2]), rotation(ref[0], ref[1], ref[2]), wd[0], wd[1], wd[2])
    s0 = min(max(k_att[0] * e[0] + ff[0], -max_rate[0]), max_rate[0])
    s1 = min(max(k_att[1] * e[1] + ff[1], -max_rate[1]), max_rate[1])
    s2 = min(max(k_att[2] * e[2] + ff[2], -max_rate[2]), max_rate[2])
    return (s0, s1, s2)


@kernel
def px4_step(t, x, ref, params, state, u_out):  # noqa: ANN001, ANN201, ARG001
    """One call of the cascade (module docstring): (U2, U3, U4) in N, N, N m into ``u_out``.

    ``params`` a :class:`PX4Params`; ``state`` = (I (3,) the integrators' moments in N m, z (3,) the
    low-passed (or previous) measured rates in rad/s, started flag).
    """
    p = params
    if state[_STARTED] == 0.0:
        for i in range(3):
            state[3 + i] = x[3 + i]  # no derivative at the first call
        state[_STARTED] = 1.0
    sp = rate_setpoint(x, ref, p.k_att, p.yaw_weight, p.max_rate)
    for i in range(3):
        w = x[3 + i]
        e = sp[i] - w
        if p.filtered:
            d = p.omega_c * (w - state[3 + i])
            state[3 + i] = p.alpha * state[3 + i] + (1.0 - p.alpha) * w
        else:
            d = (w - state[3 + i]) / p.dt
            state[3 + i] = w
        m = p.kp[i] * e + state[i] - p.kd[i] * d + p.kff[i] * sp[i]
        u = m / p.L if i < 2 else m
        u_out[i] = u
        # anti-windup: do not integrate further into a saturated output (PX4's allocator flags)
        if u >= p.upper[i]:
            e = min(e, 0.0)
        if u <= p.lower[i]:
            e = max(e, 0.0)
        factor = 1.0
        if p.taper > 0.0:
            r = e / p.taper
            factor = max(0.0, 1.0 - r * r)
        integral = state[i] + factor * p.ki[i] * e * p.dt
        if np.isfinite(integral):
            state[i] = min(max(integral, -p.int_lim[i]), p.int_lim[i])


@register("px4")
class PX4(KernelController):
    """A PX4-style cascade: a tilt-prioritised quaternion P attitude loop (Brescianini et al. 2013) giving a
    body-rate setpoint, and a rate PID with the derivative on the measurement and anti-windup."""

    Config = PX4Config
    _step = px4_step

    def _kernel_params(self, dt: float) -> PX4Params:
        """The gains (the yaw gain compensated for the yaw weight), the filter over the period dt (s), the
        arm length and the saturation bounds."""
        c: PX4Config = self.config
        k_att = as_vec3(c.k_att)
        if c.yaw_weight > _YAW_WEIGHT_EPS:
            k_att = (k_att[0], k_att[1], k_att[2] / float(c.yaw_weight))
        omega_c = 2.0 * math.pi * float(c.d_cutoff)
        lower, upper = saturation_bounds(self.saturation)
        return PX4Params(
            k_att=k_att,
            yaw_weight=float(c.yaw_weight),
            max_rate=as_vec3(c.max_rate),
            kp=as_vec3(c.rate_kp),
            ki=as_vec3(c.rate_ki),
            kd=as_vec3(c.rate_kd),
            kff=as_vec3(c.rate_ff),
            int_lim=as_vec3(c.int_lim),
            taper=float(c.int_taper_rate),
            filtered=omega_c > 0.0,
            omega_c=omega_c,
            alpha=math.exp(-omega_c * dt),
            dt=float(dt),
            L=float(self.prm.arm_length),
            lower=lower,
            upper=upper,
        )

    def _initial_state(self, dt: float) -> np.ndarray:  # noqa: ARG002  (KernelController's interface)
        """Zero integrators, filter states set at the first call: shape (7,)."""
        return np.zeros(_STARTED + 1)


__all__ = [
    "PX4",
    "PX4Config",
    "PX4Params",
    "attitude_error",
    "euler_quaternion",
    "px4_step",
    "quat_canonical",
    "quat_conjugate",
    "quat_dcm_z",
    "quat_multiply",
    "rate_setpoint",
    "shortest_arc",
]
