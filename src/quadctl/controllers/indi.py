"""Incremental nonlinear dynamic inversion (INDI) of the rate dynamics, beyond the paper.

E. J. J. Smeur, Q. P. Chu, G. C. H. E. de Croon, "Adaptive incremental nonlinear dynamic
inversion for attitude control of micro air vehicles", Journal of Guidance, Control, and
Dynamics 39(3), 2016: the INDI rate law and its filtering (section III). The equation numbers of
that paper are not quoted here: they could not be checked against the text.

**Plant seen by the law.** The body-rate dynamics (12)-(14) of :mod:`quadctl.model`, in vector
form with Omega = (p, q, r) (rad/s), J = diag(I_x, I_y, I_z) (kg m^2) and U = (U2, U3, U4)
(N, N, N m)::

    Omega' = J^-1 ( -Omega x J Omega - M_gy(f(u)) - K_d^R Omega ) + G U,
    G      = d Omega' / d U = diag(L / I_x, L / I_y, 1 / I_z)          ((rad/s^2)/N; (rad/s^2)/(N m))

(M_gy the rotors' gyroscopic moment of eq. 19, K_d^R the rotational drag, L the arm length in m).
Around the input U_0 that acts now, a first-order expansion in the input gives the incremental
form (section III)::

    Omega' = Omega'_0 + G (U - U_0)

where Omega'_0 (rad/s^2) is the angular acceleration *measured* under U_0: everything in the
first bracket (the rigid body's and the rotors' gyroscopic terms, the drag, any unmodelled
moment) is read from the measurement instead of from a model. Only G is modelled. (The change
of M_gy with the increment U - U_0, through f(u), is neglected: the derivative of eq. 19's
rotor-speed sum with respect to U is left out of G. Smeur et al. add the rotors' spin-up torque
to the yaw effectiveness, their G2; the plant of eqs. 7 and 14 has no such torque, so it is zero
here. Their adaptive, on-line estimate of G is not implemented: G is fixed from the vehicle's
parameters.)

**Outer part: the virtual control** nu (rad/s^2), a proportional attitude loop around a
proportional rate loop, per body axis i::

    e_R          = 1/2 (R_d^T R - R^T R_d)^v                     (rad)
    c            = R^T R_d Omega_d,   c' = R^T R_d Omega_d' - Omega x c      (rad/s, rad/s^2)
    Omega_ref,i  = -k_eta,i e_R,i + c_i                          (rad/s)
    nu_i         = k_omega,i (Omega_ref,i - Omega_i) + c'_i      (rad/s^2)

e_R is the rotation-matrix attitude error of the geometric law
(:func:`quadctl.controllers.geometric.attitude_error`, Lee et al. 2010; R = Rz(psi) Ry(theta)
Rx(phi) of the state's angles, R_d of the reference's): for R = R_d exp(a n^) it is sin(a) n,
so it is free of the Euler angles' singularity and of their wrap-around. The desired body rates
Omega_d and their derivative Omega_d' are those of the reference's Euler rates ref[3:6] and
accelerations ref[6:9] (:func:`~quadctl.controllers.geometric.body_rates`,
:func:`~quadctl.controllers.geometric.body_accelerations`), expressed in the body frame by
R^T R_d; c' is the derivative of c along the motion (R' = R Omega^), so that the rate reference's
feedforward is exact. The attitude term's own derivative is not fed forward (a cascade of two
proportional loops). About hover, with ideal increments, each axis then obeys
e'' + k_omega e' + k_omega k_eta e = 0: the defaults (k_eta, k_omega) = (10, 40) 1/s (roll, pitch)
and (5, 20) 1/s (yaw) give natural frequencies of 20 and 10 rad/s with a damping ratio of 1, the
frequencies of the geometric law's defaults.

**Inner part: the increment** (section III)::

    U = U_f + G^-1 (nu - Omega'_f)                               (N, N, N m)

with Omega'_f the filtered angular-acceleration estimate and U_f the modelled actuator output
passed through the *same* filter, so that the two are synchronised (section III: the filter's
delay then appears identically in both and cancels in the increment). At the call k, every
period h (s)::

    a_k   = (Omega_k - Omega_{k-1}) / h                          (rad/s^2; 0 at the first call)
    m_k   = m_{k-1} + alpha (sat(U_{k-1}) - m_{k-1}),  alpha = 1 - exp(-h / tau_m)   (N, N, N m)
    Omega'_f = H(a),   U_f = H(m)

a_k is the mean angular acceleration over the last period, and m_k the modelled input that
acted over that same period: the previous command U_{k-1}, clipped to the saturation bounds when
the controller is given them (what the plant received), through the first-order motor model of
:mod:`quadctl.actuators` with the time constant ``motor_tau`` = tau_m (s). tau_m = 0 (the
default: the paper's ideal rotors) gives alpha = 1, m_k = sat(U_{k-1}). The motor model of
:mod:`quadctl.actuators` lags the rotor *speeds*, w' = (w_cmd - w) / tau, with the exact
discretisation alpha = 1 - exp(-dt / tau) used here; for the small speed changes about hover
(U linear in w^2, dU = 2 b w dw) the inputs obey the same first-order lag with the same tau, which
is the model the controller uses: set ``motor_tau`` to the simulated rotors' tau
(:class:`quadctl.disturbances.Motors`) to synchronise the increment with them.

H is a second-order low-pass filter (unit static gain)::

    H(s) = w_f^2 / (s^2 + 2 zeta w_f s + w_f^2),   zeta = 1/sqrt(2) (Butterworth)

with the cutoff w_f = ``filter_cutoff`` (rad/s), discretised exactly for an input held over
each period (zero-order hold; a_k and m_k are both constant over the period they describe, so
the discretisation is exact for both and keeps them synchronised). The default 50 rad/s
(8 Hz) is the default cutoff of the Paparazzi autopilot's INDI stabilisation, the implementation
of Smeur et al.'s law (a second-order Butterworth filter at 8 Hz). ``filter_cutoff = 0`` means no
filter: Omega'_f = a_k, U_f = m_k.

**What the increment cancels.** With ideal actuators, no filter, and an acceleration estimate
equal to the plant's acceleration under the previous input U_0 (the limit h -> 0), the command is::

    U = U_0 + G^-1 (nu - Omega'(U_0))
      <=> M = J nu + Omega x J Omega + M_gy(f(U_0)) + K_d^R Omega     (M = (L U2, L U3, U4), N m)

the nonlinear dynamic inversion (NDI) of the rate dynamics with eq. 19's f(u) at the previous
command: what the feedback linearisation law of :mod:`quadctl.controllers.fl` cancels with its
design model (there on the Euler-rate model, with ``gyro_feedback = "previous"``), but without
a model of the terms it cancels. The filtered law on a plant that is linear in U with constant
other terms d gives, in continuous time, Omega' = nu + (1 - H) d: the reference's path does not
see the filter and d is rejected within the filter's bandwidth. An error in the modelled inertia
misscales G^-1 alone: with lambda the ratio of the true effectiveness to the modelled one, the
same analysis gives Omega' = lambda (nu - H d) / (1 - H + lambda H) + d, which is
nu + (1 - H) d at lambda = 1 and tends to nu where H -> 1 (below the cutoff) whatever lambda
(a plant inertia 30 % high: lambda = 1 / 1.3), while NDI (and FL) scale the
whole of nu by lambda and cancel the gyroscopic terms with the wrong inertia.
tests/unit/test_indi.py checks the NDI identity term by term and flies both laws with the
plant's inertia 30 % off (FL with the gains of the same nominal closed loop): from Section 3.1's
state the flight moved from its own nominal flight by 0.010-0.011 rad RMS with INDI and
0.037-0.038 rad with FL, and Table 3's L2_x changed by 3.4-3.9 % and 15.5-15.7 %.

**Assumptions.** The measured rates are the plant's (no noise; the attitude study's). The
controller runs every period h (its ``reset(dt)``); its command acts over the next period (the
simulators' zero-order hold, no control delay: a delay would desynchronise U_f from the
measurement). U1 is m g (the attitude study); the change of U1 is not part of the increment.

**Measured trade-offs** (Section 3.1's initial state, study saturation, 1 ms). The filter passes
the fast part of the plant's own terms, (1 - H) d, into the closed loop: here the rotational drag
alone is K_d^R / I_x = 29 1/s, and the pitch overshoot is 8.8 % at the default 50 rad/s against
0.8 % without filter (3.0 % at 200 rad/s). With the rotors' lag simulated and ``motor_tau`` set to
it, the increment is synchronised (tested) and the closed rate loop is Omega' = A(nu) + (1 - A H) d
(A the lag), so the lag sits in the rate loop unaided: about hover, s (tau s + 1) + k_omega has the
damping ratio 1 / (2 sqrt(k_omega tau)), 0.35 for the default k_omega = 40 1/s and tau = 0.05 s.
In a hover flight of the whole vehicle (:func:`quadctl.sim.closed_loop.simulate_track`, the
corrected study's outer loop, from a 0.3 rad tilt, rotors with tau = 0.05 s) the RMS attitude
over 3 s was 0.16 rad with ``motor_tau = 0.05`` and 0.11 rad with ``motor_tau = 0``, whose
unsynchronised increment acts as a lead on the lag; gains retuned for the lag are the user's
choice (halving both gains made both settings worse there: the synchronised one lost the vehicle).

The state (:data:`STATE_SIZE` floats, zero after reset): the previous rates (``PREV_RATES``),
the acceleration filter's output and its derivative (``ACC_FILTER``), the modelled actuator
output m (``ACTUATOR``), the actuator filter's output and derivative (``ACT_FILTER``), the
previous command (``PREV_COMMAND``) and a flag set by the first call (``STARTED``): each a slice
or index of the state, per body axis (x, y, z).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import scipy.linalg
from numba.extending import register_jitable

from quadctl._compile import kernel
from quadctl.config import Tune, param, section
from quadctl.controllers.base import KernelController, sample_time_field
from quadctl.controllers.design_model import saturation_bounds
from quadctl.controllers.geometric import attitude_error, body_accelerations, body_rates, relative_transpose, rotation
from quadctl.controllers.registry import register
from quadctl.records import Vec3, as_vec3

#: The damping ratio of the second-order filter H (a Butterworth filter).
FILTER_DAMPING: float = 1.0 / math.sqrt(2.0)

#: Where the step keeps each quantity in its state, per axis (x, y, z): start indices of blocks of three.
PREV_RATES = 0  # Omega_{k-1}, rad/s
ACC_FILTER = 3  # H(a): Omega'_f (rad/s^2) at 3..5, its derivative (rad/s^3) at 6..8
ACTUATOR = 9  # m, the modelled actuator output (N, N, N m)
ACT_FILTER = 12  # H(m): U_f at 12..14, its derivative at 15..17
PREV_COMMAND = 18  # U_{k-1} as commanded (N, N, N m)
STARTED = 21  # 1.0 once the first call has set PREV_RATES
#: The length of the step's state.
STATE_SIZE = 22


@section("indi")
class INDIConfig:
    """Gains, filter and actuator model of the INDI attitude law (Smeur et al. 2016, section III)."""

    k_eta: tuple[float, ...] = param(
        default=(10.0, 10.0, 5.0), unit="1/s",
        doc="attitude gain k_eta per body axis (x, y, z): the body-rate reference per unit of the attitude "
        "error e_R (rad/s per rad)",
        gt=0.0, length=3, tune=Tune(0.1, 200.0),
    )
    k_omega: tuple[float, ...] = param(
        default=(40.0, 40.0, 20.0), unit="1/s",
        doc="rate gain k_omega per body axis: the desired angular acceleration nu per unit of the rate error "
        "(rad/s^2 per rad/s); with k_eta, e'' + k_omega e' + k_omega k_eta e = 0 about hover",
        gt=0.0, length=3, tune=Tune(1.0, 1000.0),
    )
    filter_cutoff: float = param(
        default=50.0, unit="rad/s",
        doc="cutoff w_f of the second-order Butterworth filter H applied to both the finite-differenced rates "
        "and the modelled actuator output (8 Hz: Paparazzi's INDI default); 0: no filter",
        min=0.0, tune=Tune(5.0, 2000.0),
    )
    motor_tau: float = param(
        default=0.0, unit="s",
        doc="time constant of the first-order motor model the increment assumes (alpha = 1 - exp(-dt/tau), "
        "quadctl.actuators); set it to the simulated rotors' tau; 0: ideal actuators (the paper's)",
        min=0.0,
    )
    sample_time: float = sample_time_field()


class LowPass2(NamedTuple):
    """The second-order filter H discretised for one period: ``s_k = A s_{k-1} + B v_k``, output ``s_k[0]``.

    ``s = (y, y')`` (the filtered signal and its derivative, 1/s times its unit); ``a11 .. a22`` the
    rows of A (-, s, 1/s, -), ``b1, b2`` of B (-, 1/s).
    """

    a11: float
    a12: float
    a21: float
    a22: float
    b1: float
    b2: float


class INDIParams(NamedTuple):
    """What :func:`indi_step` reads.

    ``g_inv`` = G^-1 = (I_x / L, I_y / L, I_z) (kg m, kg m, kg m^2); ``k_eta``, ``k_omega`` (1/s) per axis;
    ``dt`` the period (s); ``alpha`` the motor model's 1 - exp(-dt / tau_m) (-); ``lowpass`` the filter H;
    ``lower``, ``upper`` the bounds (N, N, N m) the previous command is clipped to (+-inf when not given).
    """

    g_inv: Vec3
    k_eta: Vec3
    k_omega: Vec3
    dt: float
    alpha: float
    lowpass: LowPass2
    lower: Vec3
    upper: Vec3


def second_order_lowpass(cutoff: float, damping: float, dt: float) -> LowPass2:
    """H(s) = w^2 / (s^2 + 2 zeta w s + w^2) (w = ``cutoff`` rad/s, zeta = ``damping``) for an input held over
    each period ``dt`` (s), as a :class:`LowPass2`: the matrix exponential of the state-space form
    s' = [[0, 1], [-w^2, -2 zeta w]] s + [0, w^2] v. ``cutoff = 0``: no filter (the output is the input)."""
    if cutoff == 0.0:
        return LowPass2(0.0, 0.0, 0.0, 0.0, 1.0, 0.0)
    w = float(cutoff)
    aug = np.zeros((3, 3))
    aug[0, 1] = 1.0
    aug[1, 0], aug[1, 1], aug[1, 2] = -w * w, -2.0 * damping * w, w * w
    e = scipy.linalg.expm(aug * dt)  # [[A_d, B_d], [0, 1]]
    return LowPass2(float(e[0, 0]), float(e[0, 1]), float(e[1, 0]), float(e[1, 1]), float(e[0, 2]), float(e[1, 2]))


def motor_alpha(tau: float, dt: float) -> float:
    """1 - exp(-dt / tau) (-), the exact first-order lag of :mod:`quadctl.actuators`; 1 for ``tau = 0``."""
    return float(-math.expm1(-dt / tau)) if tau > 0.0 else 1.0


@register_jitable
def lowpass_update(f, s, i, v):  # noqa: ANN001, ANN201
    """Advance the filter ``f`` (a :class:`LowPass2`) whose state is ``s[i]`` (output) and ``s[i + 3]``
    (its derivative) by one period with the input ``v``; return the new output."""
    y = f.a11 * s[i] + f.a12 * s[i + 3] + f.b1 * v
    s[i + 3] = f.a21 * s[i] + f.a22 * s[i + 3] + f.b2 * v
    s[i] = y
    return y


@kernel
def indi_step(t, x, ref, params, state, u_out):  # noqa: ANN001, ANN201, ARG001
    """One INDI call (module docstring): (U2, U3, U4) in N, N, N m into ``u_out``.

    ``x`` (phi, theta, psi, p, q, r); ``ref`` (9,): reference angles, their rates and accelerations;
    ``params`` an :class:`INDIParams`; ``state`` (:data:`STATE_SIZE`,) the filters and the previous
    rates and command, updated in place.
    """
    if state[STARTED] == 0.0:  # no previous rate: a zero acceleration estimate
        for i in range(3):
            state[PREV_RATES + i] = x[3 + i]
        state[STARTED] = 1.0
    # the outer part: nu = k_omega (Omega_ref - Omega) + c'
    R = rotation(x[0], x[1], x[2])
    Rd = rotation(ref[0], ref[1], ref[2])
    e = attitude_error(R, Rd)
    wd = body_rates(ref[0], ref[1], ref[3], ref[4], ref[5])
    dwd = body_accelerations(ref[0], ref[1], ref[3], ref[4], ref[5], ref[6], ref[7], ref[8])
    c = relative_transpose(R, Rd, wd[0], wd[1], wd[2])  # R^T R_d Omega_d
    dc = relative_transpose(R, Rd, dwd[0], dwd[1], dwd[2])  # R^T R_d Omega_d'
    p, q, r = x[3], x[4], x[5]
    cross = (q * c[2] - r * c[1], r * c[0] - p * c[2], p * c[1] - q * c[0])  # Omega x c
    f = params.lowpass
    for i in range(3):
        w = x[3 + i]
        # the inner part: the synchronised estimates of the acceleration and of the input behind it
        a = (w - state[PREV_RATES + i]) / params.dt
        dw_f = lowpass_update(f, state, ACC_FILTER + i, a)
        applied = min(max(state[PREV_COMMAND + i], params.lower[i]), params.upper[i])
        state[ACTUATOR + i] += params.alpha * (applied - state[ACTUATOR + i])
        u_f = lowpass_update(f, state, ACT_FILTER + i, state[ACTUATOR + i])
        nu = params.k_omega[i] * (-params.k_eta[i] * e[i] + c[i] - w) + dc[i] - cross[i]
        u_out[i] = u_f + params.g_inv[i] * (nu - dw_f)
        state[PREV_RATES + i] = w
        state[PREV_COMMAND + i] = u_out[i]


@register("indi")
class INDI(KernelController):
    """INDI of the rate dynamics (Smeur et al. 2016): U = U_f + G^-1 (nu - Omega'_f), synchronised filters.

    nu comes from a proportional attitude loop (on the rotation error e_R) around a proportional rate loop; the
    acceleration estimate Omega'_f and the actuator estimate U_f pass through the same second-order filter.
    """

    Config = INDIConfig
    _step = indi_step

    def _kernel_params(self, dt: float) -> INDIParams:
        """The step's record for the call period ``dt`` (s): G^-1 of the vehicle, the filter and motor model
        discretised for ``dt``, the saturation bounds."""
        prm, cfg = self.prm, self.config
        lower, upper = saturation_bounds(self.saturation)
        return INDIParams(
            g_inv=as_vec3((prm.Ix / prm.arm_length, prm.Iy / prm.arm_length, prm.Iz)),
            k_eta=as_vec3(cfg.k_eta),
            k_omega=as_vec3(cfg.k_omega),
            dt=float(dt),
            alpha=motor_alpha(cfg.motor_tau, dt),
            lowpass=second_order_lowpass(cfg.filter_cutoff, FILTER_DAMPING, dt),
            lower=lower,
            upper=upper,
        )

    def _initial_state(self, dt: float) -> np.ndarray:  # noqa: ARG002  (KernelController's interface)
        """Zero filters, rates and command, the first call not yet made: shape (:data:`STATE_SIZE`,)."""
        return np.zeros(STATE_SIZE)


__all__ = [
    "ACC_FILTER",
    "ACTUATOR",
    "ACT_FILTER",
    "FILTER_DAMPING",
    "INDI",
    "INDIConfig",
    "INDIParams",
    "LowPass2",
    "PREV_COMMAND",
    "PREV_RATES",
    "STARTED",
    "STATE_SIZE",
    "indi_step",
    "lowpass_update",
    "motor_alpha",
    "second_order_lowpass",
]
