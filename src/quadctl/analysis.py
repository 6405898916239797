"""Linear analysis of the attitude controllers at hover: closed-loop poles, gain and phase margins.

**Plant.** The hover linearisation of the attitude subsystem (12)-(17),
x = (phi, theta, psi, p, q, r), u = (U2, U3, U4), as the exact Jacobian
(:func:`quadctl.linearisation.jacobian` with ``attitude=True``, U1 = m g):
eq. (26) plus the rotational drag -K_d^R / I_i on each rate, which (26)
leaves out. At hover the gyroscopic and inertial coupling terms are products
of rates (and of f(u) = 0) and vanish, so the three axes decouple.

**Controllers.** Each law with a linear design is written as a linear system
from the error e = x_ref - x (6) to u (3), at the reference x_ref = 0 of the
attitude study (:func:`linear_law`):

* ``pid`` (eq. 27): per axis Kp e + Ki int(e) + Kd N s/(s + N) e on the
  angle error, two states (integral, filter); with ``derivative = "rate"``
  Kd on the rate error, one state. The clamping anti-windup is inactive
  inside the bounds and the filter's initial state does not enter.
* ``lqr`` (eqs. 28-29): the static gain u = K e.
* ``fl`` (eqs. 36-38): u_i = (I_i / L_i) [c_i + v_i], linearised on the
  controller's design model (32)-(35): c_i becomes the rate term that
  cancels the drag, v_i the effective gains D_eff, P_eff (``gain_reading``).
* ``smc`` (eqs. 43-47): as FL for u_c, and the smoothed sign
  s / sqrt(s^2 + a) of u_d linearised at the surface s = 0 as s / sqrt(a):
  near the surface the law is a static gain, with a rate-loop gain
  K_d L / (I sqrt(a)) (``k_d_placement`` scales it as in the controller).

* any other controller whose output is a function of the state and the
  reference (the geometric law, a plugin's static law): the static gain
  -du/dx at hover by central differences (:func:`numerical_law`).
* any other compiled law with a state of its own (the PX4-style cascade's
  integrators and filters, a plugin's kernel): its step linearised as a
  sampled system by central differences at its hover fixed point,
  z_{k+1} = A_d z_k + B_d e_k, u_k = C_d z_k + D_d e_k, and turned into the
  continuous law whose zero-order-hold discretisation it is (the matrix
  logarithm of [[A_d, B_d], [0, I]], :func:`sampled_law`): exact for a law
  discretised that way (the PID's integrator and filter, checked against
  its analytic law), an approximation of order dt otherwise. A law with a
  pure delay (INDI's finite-differenced rate: an eigenvalue 0 of A_d) has
  no continuous equivalent and is refused, naming it.

The MPC has no linear design (it solves a constrained optimisation at each
call, warm-started from the one before) and is not analysed. FL and SMC use the previous command for f(u); at
hover f = 0 and its derivative multiplies a zero rate, so it drops out.

**The loop.** Broken at the plant input of one axis at a time, the other two
axes closed: L_i(s) is the transfer from a signal injected at U_{i+1} (U2 for
roll) back to the controller's output for that input, with the sign of
negative feedback, so the closed loop of that axis is 1 / (1 + L_i). The
gain margin is the factor by which the loop gain can grow (or, below 1,
shrink) before that axis loses stability, the phase margin the phase lag it
tolerates at the gain crossover |L_i| = 1; both from python-control's
``stability_margins``.

**Time.** A law called at every simulation step is analysed in continuous
time, the design domain of every law. The simulators call it every dt and
hold the output, about a delay of dt / 2, which costs omega_c dt / 2 of phase
at the gain crossover omega_c: reported as ``hold_phase_deg`` for the study's
step (35 deg at 1 ms for the corrected SMC's 1207 rad/s crossover). The
estimate stops holding as omega_c nears the Nyquist frequency pi / dt, where
the sampled loop chatters (``docs/reproduction.md``, "The linear designs at
hover").

**Sampled laws.** A compiled law with a sample time Ts (``sample_time > 0``
in its config) is analysed in discrete time instead, the loop the simulators
fly: the plant discretised with a zero-order hold at Ts (python-control's
``sample_system``), the law at its period (:func:`discrete_law`: the design
laws above discretised with a zero-order hold, which is exactly how the PID
discretises its integrator and filter and trivial for the static laws; any
other compiled law's step linearised at Ts by :func:`sampled_matrices`, so
that INDI's finite difference, refused in continuous time, is analysed
too). The closed-loop poles z are reported as the continuous poles
s = ln(z) / Ts that map to them (1/s; a pole at z = 0, a deadbeat mode, at
ln(:data:`DEADBEAT`) / Ts), stable when |z| < 1; the margins and the Bode
data are those of the discrete loop up to the Nyquist frequency pi / Ts, the
hold included, so there is no ``hold_phase_deg``. A sampled law without a
compiled step (the MPC, a policy) is refused.

**Stacks.** :func:`analyse_stack` closes the whole loop a flight flies on the
12-state model: the plant is the exact hover Jacobian (eqs. 20-26 with drag and
the sign of Y''/phi from eq. 10, :func:`quadctl.linearisation.jacobian`), u =
(U1, ..., U4) about (m g, 0, 0, 0); the stack is the flight loop's reference
stage (the paper's outer loop, eqs. 56-61, with the zero rate reference, or a
stack's own position part, e.g. SE(3)'s ``se3_reference`` on the flat hover
reference) followed by the attitude law's compiled step, called every step dt
at the hover reference (at rest at the origin, yaw 0). Their one-step map, one
sampled law from the 12-state to u with the two parts' states, is linearised
by central differences at its hover fixed point and turned into the continuous
law it discretises with a zero-order hold, as :func:`sampled_law` does
(:func:`linear_stack`). Continuous time, as for every law called at every step:
the outer loop's integrator and filter are discretised exactly that way, a
static stack (SE(3)) is its central differences, the attitude block is the
attitude analysis's law, and the hold's phase is reported per loop. A law with
a sample time is refused (the reference loop runs at every step: a multirate
loop that the one-step map does not describe), as is a Python-only law with a
state of its own (the MPC: its state is not visible), a backward-differenced
rate reference (a pure delay) and a law with a pure delay (INDI). States of the
law that act on nothing at hover with a deadbeat mode (FL's and SMC's previous
command) are dropped. Plant states that the stack does not read and no state
depends on (the positions under the paper's velocity loop) are outside the
loop, each a pole at 0: left out of the poles and the loops and named. Four
loops, each broken at one plant input (U1 thrust, U2 roll, U3 pitch, U4 yaw)
with the other three closed, as above.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from quadctl.controllers.base import AttitudeController, KernelController
from quadctl.controllers.design_model import DesignModelController
from quadctl.controllers.lqr import LQR
from quadctl.errors import ConfigError
from quadctl.extras import require
from quadctl.linearisation import jacobian
from quadctl.model import STATE_NAMES

if TYPE_CHECKING:
    from quadctl.outer_loop import ReferenceLoop

#: The three loops, in input order (roll -> U2, pitch -> U3, yaw -> U4).
AXES: tuple[str, ...] = ("roll", "pitch", "yaw")
#: The four loops of a control stack (:func:`analyse_stack`), in input order (U1 to U4).
STACK_AXES: tuple[str, ...] = ("thrust", *AXES)
#: Real part (1/s) below which a closed-loop pole counts as stable.
STABLE_REAL_PART = -1e-9
#: Points of the Bode plots' frequency grid.
BODE_POINTS = 600
#: A gain margin above this factor (240 dB) is read as none: where the loop's
#: phase only approaches -180 deg asymptotically (a type-2 axis with a filtered
#: derivative), round-off in the state-space loop can put a "phase crossover"
#: at ~1e9 rad/s with |L| ~ 1e-15; no physical loop gain reaches it.
NO_GAIN_MARGIN = 1e12
#: The Bode data of a loop (:class:`AxisLoop`), written with ``curves``.
_CURVES: tuple[str, ...] = ("omega", "magnitude_db", "phase_deg")
#: Units of the reported quantities.
UNITS: dict[str, str] = {
    "poles": "1/s",
    "natural_frequency": "rad/s",
    "damping": "-",
    "gain_margin": "-",
    "gain_margin_db": "dB",
    "phase_margin_deg": "deg",
    "gain_crossover": "rad/s",
    "phase_crossover": "rad/s",
    "hold_phase_deg": "deg",
    "omega": "rad/s",
    "magnitude_db": "dB",
    "phase_deg": "deg",
}


@dataclass(frozen=True)
class LinearLaw:
    """A control law linearised at hover: xc' = a xc + b e, u = c xc + d e, e = x_ref - x.

    Shapes (n, n), (n, 6), (3, n), (3, 6) for n controller states; e in rad and
    rad/s, u in N, N, N m.
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray


def _static(d: np.ndarray) -> LinearLaw:
    return LinearLaw(np.zeros((0, 0)), np.zeros((0, 6)), np.zeros((3, 0)), d)


def _pid_law(ctrl: AttitudeController) -> LinearLaw:
    """Eq. (27) per axis: states (integral, filter) or (integral,) with the rate derivative."""
    c = ctrl.config
    n_per = 1 if c.derivative == "rate" else 2
    a = np.zeros((3 * n_per, 3 * n_per))
    b = np.zeros((3 * n_per, 6))
    cc = np.zeros((3, 3 * n_per))
    d = np.zeros((3, 6))
    for i in range(3):
        k = n_per * i
        b[k, i] = 1.0  # integral of the angle error
        cc[i, k] = c.ki[i]
        d[i, i] = c.kp[i]
        if c.derivative == "rate":
            d[i, 3 + i] = c.kd[i]
        else:  # z' = N (e - z), D = Kd N (e - z)
            a[k + 1, k + 1] = -c.filter_coeff
            b[k + 1, i] = c.filter_coeff
            cc[i, k + 1] = -c.kd[i] * c.filter_coeff
            d[i, i] += c.kd[i] * c.filter_coeff
    return LinearLaw(a, b, cc, d)


def _lqr_law(ctrl: AttitudeController) -> LinearLaw:
    """Eq. (28): u = -K (x - x_ref) = K e."""
    assert isinstance(ctrl, LQR)  # LINEAR_LAWS gives each law its controller, by name
    return _static(np.asarray(ctrl.gain, dtype=float))


def _design_rate_jacobian(ctrl: AttitudeController) -> tuple[np.ndarray, np.ndarray]:
    """(d(p', q', r')/d(p, q, r) of the controller's design model at hover, I_i / L_i per axis)."""
    assert isinstance(ctrl, DesignModelController)  # FL and SMC, whose laws call this
    model = ctrl.design_model()
    a, _ = jacobian(model.prm, attitude=True)
    prm = model.prm
    scale = np.array([prm.Ix / prm.arm_length, prm.Iy / prm.arm_length, prm.Iz])
    return a[3:, 3:], scale


def _fl_law(ctrl: AttitudeController) -> LinearLaw:
    """Eqs. (36)-(38) at hover: u_i = (I_i / L_i) [(A_rr e_rate)_i - D_eff,i e_rate,i + P_eff,i e_i]."""
    a_rr, scale = _design_rate_jacobian(ctrl)
    d_eff, p_eff = ctrl.config.effective_gains()
    d = np.zeros((3, 6))
    d[:, :3] = np.diag(scale * p_eff)
    d[:, 3:] = scale[:, None] * (a_rr - np.diag(d_eff))
    return _static(d)


def _smc_law(ctrl: AttitudeController) -> LinearLaw:
    """Eqs. (43)-(47) at the surface: u_i = (I_i/L_i) [(A_rr e_rate)_i + beta_i e_rate,i] + k_i s_i / sqrt(a)."""
    c = ctrl.config
    a_rr, scale = _design_rate_jacobian(ctrl)
    beta = np.asarray(c.beta, dtype=float)
    k = np.asarray(c.k_d, dtype=float) * (scale if c.k_d_placement == "inside" else 1.0) / math.sqrt(c.a)
    d = np.zeros((3, 6))
    d[:, :3] = np.diag(k * beta)  # s_i = e_rate,i + beta_i e_i
    d[:, 3:] = scale[:, None] * a_rr + np.diag(scale * beta + k)
    return _static(d)


#: The controllers with a linear design, and how each is linearised.
LINEAR_LAWS = {"pid": _pid_law, "lqr": _lqr_law, "fl": _fl_law, "smc": _smc_law}

#: Relative step of the central differences of :func:`numerical_law` (of the state's scale, 1 rad or 1 rad/s).
NUMERICAL_STEP = 1e-6
#: Relative change of the output at a fixed state between :data:`STATIC_CALLS` and twice as many calls beyond
#: which a law is taken to have dynamics of its own (FL's and SMC's previous command, which enters only their
#: gyroscopic term, settles to a fixed point within a few calls; an integrator keeps growing).
STATIC_TOLERANCE = 1e-9
STATIC_CALLS = 50


def _first_command(ctrl: AttitudeController, x: np.ndarray, period: float = 1e-3) -> np.ndarray:
    """The controller's command at state ``x`` (6,) from its reset to ``period`` (s), toward the hover reference 0."""
    ctrl.reset(period)
    return np.asarray(ctrl.command(0.0, x, np.zeros(9)), dtype=float)


def numerical_law(ctrl: AttitudeController) -> LinearLaw:
    """The static law u = D e of a controller whose output is a function of the state and the reference,
    linearised at hover by central differences: D = -du/dx at x = 0 (e = x_ref - x), each call from the
    controller's reset state. A law with a sample time (the MPC) is refused, and a law whose output at a
    fixed state still changes after many calls has
    dynamics of its own (an integrator, a filter, an optimiser's warm start) that a static D leaves
    out: ConfigError, naming it. (tests/unit/test_analysis.py checks D against LQR's, FL's and SMC's
    analytic laws and the geometric law's closed form.)
    """
    if ctrl.sample_time is not None:
        raise ConfigError(
            f"controller {ctrl.name!r} has no linear design to analyse and runs every Ts = {ctrl.sample_time:g} s: a "
            f"sampled law, whose hold a continuous-time analysis leaves out; analysed by design: "
            f"{', '.join(sorted(LINEAR_LAWS))}, numerically: laws called at every step whose output is a function "
            "of the state and reference (a compiled law with a sample time: in discrete time, by analyse)"
        )
    return _numerical_law(ctrl, 1e-3)


def _numerical_law(ctrl: AttitudeController, period: float) -> LinearLaw:
    """:func:`numerical_law` of the controller reset to ``period`` (s), without the sample-time check."""
    zero = _first_command(ctrl, np.zeros(6), period)
    probe = np.array([0.01, -0.02, 0.015, 0.1, -0.05, 0.08])
    outputs = [_first_command(ctrl, probe, period)]
    outputs += [np.asarray(ctrl.command(0.0, probe, np.zeros(9)), dtype=float) for _ in range(2 * STATIC_CALLS)]
    settled, later = outputs[STATIC_CALLS], outputs[2 * STATIC_CALLS]
    if not np.allclose(settled, later, rtol=STATIC_TOLERANCE,
                       atol=STATIC_TOLERANCE * max(1.0, float(np.abs(settled).max()))):
        raise ConfigError(
            f"controller {ctrl.name!r} has no linear design to analyse and its output changes from one call to the "
            f"next at the same state (a state of its own: {settled.round(6).tolist()} after {STATIC_CALLS} calls, "
            f"{later.round(6).tolist()} after {2 * STATIC_CALLS}); "
            f"only a law whose output is a function of the state and reference is linearised numerically; "
            f"analysed by design: {', '.join(sorted(LINEAR_LAWS))}"
        )
    d = np.zeros((3, 6))
    for j in range(6):
        step = np.zeros(6)
        step[j] = NUMERICAL_STEP
        d[:, j] = -(_first_command(ctrl, step, period) - _first_command(ctrl, -step, period)) / (2.0 * NUMERICAL_STEP)
    if not np.all(np.isfinite(d)) or not np.all(np.isfinite(zero)):
        raise ConfigError(f"controller {ctrl.name!r}: its command at hover is not finite; nothing to linearise")
    return _static(d)


#: Calls at the hover state from reset before :func:`sampled_law` linearises a step: its states settle there.
SETTLE_CALLS = 200
#: The call period (s) at which :func:`sampled_law` samples a law (the study's step).
SAMPLED_DT = 1e-3


def _step_map(step: Any, params: Any, z: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the state after one call, the command) of a compiled step from state ``z`` at state ``x``, reference 0."""
    zz, u = z.copy(), np.zeros(3)
    step(0.0, x, np.zeros(9), params, zz, u)
    return zz, u


def _sampled_differences(
    step: Any, z0: np.ndarray, nx: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A_d, B_d, C_d, D_d, u*) of a sampled law ``step(z, x) -> (z_next, u)`` (fresh arrays each call)
    linearised at hover: called :data:`SETTLE_CALLS` times at x = 0 from ``z0`` to its fixed point z*, then
    central differences there (of the state's scale, at least 1), with e = -x (the reference 0) as the input;
    u* the command at z*, x = 0."""
    z, zero = z0.copy(), np.zeros(nx)
    for _ in range(SETTLE_CALLS):
        z, _u = step(z, zero)
    n = z.size
    settled = np.asarray(step(z, zero)[1], dtype=float)
    nu = settled.size
    jz, ju = np.zeros((n, n + nx)), np.zeros((nu, n + nx))
    for j in range(n + nx):
        h = NUMERICAL_STEP * max(1.0, abs(z[j])) if j < n else NUMERICAL_STEP
        dz, dx = np.zeros(n), np.zeros(nx)
        if j < n:
            dz[j] = h
        else:
            dx[j - n] = h
        zp, up = step(z + dz, zero + dx)
        zm, um = step(z - dz, zero - dx)
        jz[:, j] = (zp - zm) / (2.0 * h)
        ju[:, j] = (np.asarray(up) - np.asarray(um)) / (2.0 * h)
    return jz[:, :n], -jz[:, n:], ju[:, :n], -ju[:, n:], settled


def sampled_matrices(ctrl: AttitudeController, dt: float) -> LinearLaw:
    """The step of a compiled controller called every ``dt`` s, linearised at hover as a sampled system:
    z_{k+1} = a z_k + b e_k, u_k = c z_k + d e_k (a :class:`LinearLaw` whose matrices are A_d, B_d, C_d, D_d).

    The step (:meth:`~quadctl.controllers.base.AttitudeController.kernel`, reset to the period ``dt`` s) is
    called :data:`SETTLE_CALLS` times at x = 0 to its fixed point z*; central differences there give A_d,
    B_d, C_d, D_d (with e = -x); states that neither change with anything nor act on anything (a "started"
    flag, held at 1) are dropped. ConfigError for a controller without a compiled step.
    """
    ctrl.reset(dt)
    kern = ctrl.kernel()
    if kern is None:
        raise ConfigError(f"controller {ctrl.name!r} has no compiled step whose state could be linearised")
    step, params = kern.step, kern.params
    ad, bd, cd, dd, _u = _sampled_differences(lambda z, x: _step_map(step, params, z, x),
                                          np.asarray(kern.state, dtype=float).copy(), 6)
    n = ad.shape[0]
    used = [j for j in range(n) if np.any(bd[j]) or np.any(cd[:, j]) or np.any(np.delete(ad[j], j))
            or np.any(np.delete(ad[:, j], j))]  # a state coupled to nothing (a flag) is dropped
    ad, bd, cd = ad[np.ix_(used, used)], bd[used], cd[:, used]
    if not all(np.all(np.isfinite(m)) for m in (ad, bd, cd, dd)):
        raise ConfigError(f"controller {ctrl.name!r}: its step is not finite about hover; nothing to linearise")
    return LinearLaw(ad, bd, cd, dd)


def sampled_law(ctrl: AttitudeController, dt: float = SAMPLED_DT) -> LinearLaw:
    """The law of a compiled controller with a state of its own, linearised at hover (module docstring).

    Its step called every ``dt`` s linearised as a sampled system (:func:`sampled_matrices`), turned into
    the continuous law whose zero-order-hold discretisation it is, logm([[A_d, B_d], [0, I]]) / dt.
    ConfigError for a controller without a compiled step, or whose A_d has an eigenvalue at 0 or on the
    negative real axis (a pure delay: no continuous equivalent).
    """
    return _continuous_equivalent(sampled_matrices(ctrl, dt), dt, f"controller {ctrl.name!r}")


def _continuous_equivalent(sampled: LinearLaw, dt: float, what: str) -> LinearLaw:
    """The continuous law whose zero-order-hold discretisation at ``dt`` (s) is the sampled law ``sampled``:
    logm([[A_d, B_d], [0, I]]) / dt, C and D unchanged (``what`` names the law in errors)."""
    from scipy.linalg import logm

    ad, bd, cd, dd = sampled.a, sampled.b, sampled.c, sampled.d
    eig = np.linalg.eigvals(ad) if ad.size else np.zeros(0)
    bad = eig[(np.abs(eig) < 1e-9) | ((np.abs(eig.imag) < 1e-12) & (eig.real < 0.0))]
    if bad.size:
        raise ConfigError(
            f"{what}: its sampled law at hover has a pure delay or an alternating mode (an "
            f"eigenvalue {complex(bad[0]):.3g} of its state update, e.g. a finite-differenced rate), which no "
            "continuous law discretises to; only laws with continuous-time equivalents are analysed")
    m, nx = ad.shape[0], bd.shape[1]
    if m == 0:
        return sampled
    block = np.zeros((m + nx, m + nx))
    block[:m, :m], block[:m, m:], block[m:, m:] = ad, bd, np.eye(nx)
    log = logm(block) / dt
    if np.max(np.abs(np.imag(log))) > 1e-9 * max(1.0, float(np.max(np.abs(log)))):
        raise ConfigError(f"{what}: its sampled law has no real continuous equivalent")
    log = np.real(log)
    return LinearLaw(log[:m, :m], log[:m, m:], cd, dd)


def linear_law(ctrl: AttitudeController) -> LinearLaw:
    """The law of a built controller linearised at hover: by design (:data:`LINEAR_LAWS`), else numerically,
    a static law of any controller by :func:`numerical_law` (a plugin's included) and a compiled law with a
    state of its own by :func:`sampled_law`; ConfigError for one with dynamics of its own and neither (the MPC,
    a Python law with a state)."""
    law = LINEAR_LAWS.get(ctrl.name)
    if law is not None:
        return law(ctrl)
    if ctrl.sample_time is None:
        ctrl.reset(SAMPLED_DT)
        kern = ctrl.kernel()
        if kern is not None and np.asarray(kern.state).size:
            return sampled_law(ctrl)
    return numerical_law(ctrl)


def zero_order_hold(law: LinearLaw, dt: float) -> LinearLaw:
    """The continuous ``law`` with its input held over each period ``dt`` (s), sampled at the periods' starts:
    A_d = exp(A dt), B_d = int_0^dt exp(A s) ds B (the matrix exponential of [[A, B], [0, 0]] dt), C and D
    unchanged."""
    from scipy.linalg import expm

    n = law.a.shape[0]
    if n == 0:
        return law
    block = np.zeros((n + 6, n + 6))
    block[:n, :n], block[:n, n:] = law.a, law.b
    e = expm(block * dt)
    return LinearLaw(e[:n, :n], e[:n, n:], law.c, law.d)


def discrete_law(ctrl: AttitudeController, ts: float) -> LinearLaw:
    """The law of a compiled controller called every ``ts`` s, linearised at hover as a sampled system
    (z_{k+1} = a z_k + b e_k, u_k = c z_k + d e_k; module docstring, "Sampled laws").

    A law with a design (:data:`LINEAR_LAWS`) is its continuous law with a zero-order hold at ts
    (:func:`zero_order_hold`: the PID's discretisation exactly); any other compiled law its own step at ts,
    :func:`sampled_matrices` with a state of its own, central differences without one. ConfigError for a
    controller without a compiled step (the MPC, a policy)."""
    if not isinstance(ctrl, KernelController):
        raise ConfigError(
            f"controller {ctrl.name!r} has no linear design to analyse and runs every Ts = {ts:g} s without a "
            f"compiled step to linearise as a sampled system; analysed in discrete time: the compiled laws "
            f"with a sample_time (pid, lqr, fl, smc, geometric, indi, px4, a plugin's kernel)"
        )
    law = LINEAR_LAWS.get(ctrl.name)
    if law is not None:
        return zero_order_hold(law(ctrl), ts)
    ctrl.reset(ts)
    if np.asarray(ctrl.kernel().state).size:
        return sampled_matrices(ctrl, ts)
    return _numerical_law(ctrl, ts)


#: The |z| below which :func:`s_poles` reports a sampled loop's pole at this |z| (ln of it / Ts, -36 / Ts): a
#: pole at z = 0 (a deadbeat mode, e.g. INDI's finite difference), or one that double precision cannot tell from it.
DEADBEAT = float(np.finfo(float).eps)
#: Points of the frequency grid (up to the Nyquist frequency) on which a sampled loop's margins are found.
SAMPLED_MARGIN_POINTS = 5000


def s_poles(z: np.ndarray, ts: float) -> np.ndarray:
    """The continuous poles s = ln(z) / ts (1/s) that map to the poles ``z`` of a loop sampled every ``ts`` s
    (principal branch: |Im s| <= pi / ts); a pole at z = 0 at ln(:data:`DEADBEAT`) / ts."""
    z = np.asarray(z, dtype=complex)
    z = np.where(np.abs(z) < DEADBEAT, DEADBEAT, z)
    return np.log(z) / ts


@dataclass(frozen=True)
class AxisLoop:
    """The loop of one axis broken at its plant input (module docstring): margins and Bode data.

    ``omega`` rad/s; ``magnitude_db`` and ``phase_deg`` of L_i(j omega);
    ``gain_margin`` a factor (inf without a phase crossover), ``phase_margin``
    in deg (inf without a gain crossover), crossovers in rad/s (None where
    there is none), ``hold_phase_deg`` the phase a hold of dt / 2 costs at the
    gain crossover.
    """

    axis: str
    omega: np.ndarray
    magnitude_db: np.ndarray
    phase_deg: np.ndarray
    gain_margin: float
    phase_margin: float
    gain_crossover: float | None
    phase_crossover: float | None
    hold_phase_deg: float | None

    @property
    def gain_margin_db(self) -> float:
        """The gain margin in dB (inf without a phase crossover)."""
        return 20.0 * math.log10(self.gain_margin) if math.isfinite(self.gain_margin) else math.inf

    @property
    def phase_at_gain_crossover(self) -> float:
        """arg L_i at the gain crossover, deg: -180 + the phase margin."""
        return -180.0 + self.phase_margin

    def describe(self) -> str:
        """One line: the phase margin at its crossover, the gain margin."""
        pm = (
            "no gain crossover"
            if self.gain_crossover is None
            else (f"PM {self.phase_margin:.1f} deg at {self.gain_crossover:.4g} rad/s")
        )
        gm = (
            "GM inf"
            if self.phase_crossover is None
            else (f"GM {self.gain_margin_db:.1f} dB at {self.phase_crossover:.4g} rad/s")
        )
        return f"{pm}, {gm}"

    def to_json(self, curves: bool = False) -> dict[str, Any]:
        """The margins for JSON (None for an infinite margin or a missing crossover); with ``curves`` the
        Bode data too (``omega``, ``magnitude_db``, ``phase_deg``), so that :meth:`from_json` rebuilds it."""

        def finite(v: float | None) -> float | None:
            return v if v is not None and math.isfinite(v) else None

        out: dict[str, Any] = {
            "gain_margin": finite(self.gain_margin),
            "gain_margin_db": finite(self.gain_margin_db),
            "phase_margin_deg": finite(self.phase_margin),
            "gain_crossover": self.gain_crossover,
            "phase_crossover": self.phase_crossover,
            "hold_phase_deg": self.hold_phase_deg,
        }
        if curves:
            out.update({k: getattr(self, k).tolist() for k in _CURVES})
        return out

    @staticmethod
    def from_json(axis: str, data: dict[str, Any]) -> AxisLoop:
        """The loop of ``axis`` from :meth:`to_json` with ``curves`` (a missing margin read as infinite)."""

        def margin(v: float | None) -> float:
            return math.inf if v is None else float(v)

        def optional(v: float | None) -> float | None:
            return None if v is None else float(v)

        omega, magnitude, phase = (np.asarray(data[k], dtype=float) for k in _CURVES)
        return AxisLoop(axis, omega, magnitude, phase, margin(data["gain_margin"]), margin(data["phase_margin_deg"]),
                        optional(data["gain_crossover"]), optional(data["phase_crossover"]),
                        optional(data["hold_phase_deg"]))


@dataclass(frozen=True)
class LoopAnalysis:
    """Closed-loop poles (1/s, plant and controller states) and the three axis loops of one controller.

    ``preset`` and ``vehicle`` name what was analysed; ``dt`` (s) is the call period the hold phase is for;
    ``sample_time`` (s) the period of a law analysed in discrete time (None: in continuous time), whose
    ``poles`` are then the s = ln(z) / Ts of the sampled loop's poles z (module docstring).

    A control stack's analysis (:func:`analyse_stack`) has ``stack`` the loop that gives the attitude law its
    reference (``"outer_loop"``, ``"se3"``), four loops (:data:`STACK_AXES`, U1 to U4) and ``unregulated`` the
    plant states that the stack does not read and nothing depends on (a velocity loop's positions), each a
    pole at 0 outside the loop, left out of ``poles``.
    """

    controller: str
    preset: str
    vehicle: str
    poles: np.ndarray
    axes: tuple[AxisLoop, ...]
    dt: float | None
    sample_time: float | None = None
    stack: str | None = None
    unregulated: tuple[str, ...] = ()

    @property
    def stable(self) -> bool:
        """Whether every closed-loop pole has a negative real part."""
        return bool(np.all(self.poles.real < STABLE_REAL_PART))

    def to_json(self, curves: bool = False) -> dict[str, Any]:
        """Poles (with natural frequency and damping) and per-axis margins, with units; with ``curves``
        each loop's Bode data (what ``quadctl analyze --out`` writes, :meth:`from_json` reads)."""
        poles = []
        for p in self.poles:
            wn = float(abs(p))
            poles.append(
                {
                    "re": float(p.real),
                    "im": float(p.imag),
                    "natural_frequency": wn,
                    "damping": -float(p.real) / wn if wn > 0 else None,
                }
            )
        out: dict[str, Any] = {
            "controller": self.controller,
            "preset": self.preset,
            "vehicle": self.vehicle,
            "plant": "hover Jacobian of the attitude model (12)-(17), U1 = m g"
            + ("" if self.sample_time is None else f", zero-order hold at Ts = {self.sample_time:g} s"),
            "loop": "broken at the plant input of one axis, the other two closed; negative feedback"
            + ("" if self.sample_time is None else "; sampled, poles s = ln(z) / Ts"),
            "dt": self.dt,
            "sample_time": self.sample_time,
            "stable": self.stable,
            "poles": poles,
            "axes": {loop.axis: loop.to_json(curves) for loop in self.axes},
            "units": UNITS,
        }
        if self.stack is not None:
            out.update({
                "plant": "exact hover Jacobian of the 12-state model (1)-(19) (eqs. 20-26 with drag), "
                "u0 = (m g, 0, 0, 0)",
                "loop": "the whole stack (its reference loop and attitude law) closed; broken at one plant input "
                "(U1 thrust, U2 roll, U3 pitch, U4 yaw), the other three closed; negative feedback",
                "stack": self.stack,
                "unregulated": list(self.unregulated),
            })
        return out

    @staticmethod
    def from_json(data: dict[str, Any]) -> LoopAnalysis:
        """The analysis written by :meth:`to_json` with ``curves``; KeyError, TypeError or ValueError where
        ``data`` is not such an object."""
        poles = np.array([complex(float(p["re"]), float(p["im"])) for p in data["poles"]], dtype=complex)
        stack = data.get("stack")
        loops = tuple(AxisLoop.from_json(axis, data["axes"][axis]) for axis in (AXES if stack is None else STACK_AXES))
        dt, ts = data["dt"], data.get("sample_time")
        return LoopAnalysis(str(data["controller"]), str(data["preset"]), str(data["vehicle"]), poles, loops,
                            None if dt is None else float(dt), None if ts is None else float(ts),
                            None if stack is None else str(stack), tuple(str(v) for v in data.get("unregulated", ())))

    def format(self) -> str:
        """The analysis as text: poles, then one row of margins per axis."""
        ts = self.sample_time
        sampled = "" if ts is None else f", s = ln(z) / Ts of the loop sampled at Ts = {ts:g} s"
        lines = [f"closed-loop poles [1/s{sampled}] ({'stable' if self.stable else 'NOT asymptotically stable'}):"]
        for p in sorted(self.poles, key=lambda z: (z.real, z.imag)):
            wn = abs(p)
            damping = f"{-p.real / wn:.3f}" if wn > 0 else "-"
            lines.append(
                f"  {p.real:>12.5g} {p.imag:>+12.5g}j   omega_n {wn:>10.4g} rad/s   damping {damping}"
            )
        head = (
            f"{'axis':<7}{'gain margin dB':>16}{'phase cross. rad/s':>20}{'phase margin deg':>18}"
            f"{'gain cross. rad/s':>19}{'hold phase deg':>16}"
        )
        if self.unregulated:
            lines.append(f"  (and a pole at 0 for each of {', '.join(self.unregulated)}: plant states the stack does "
                         "not read, outside the loop)")
        lines += [
            "loops broken at the plant input (U2 roll, U3 pitch, U4 yaw), the other axes closed:"
            if self.stack is None else
            "loops broken at the plant input (U1 thrust, U2 roll, U3 pitch, U4 yaw), the other inputs closed:",
            head,
            "-" * len(head),
        ]

        def num(v: float | None, spec: str) -> str:
            return "-" if v is None else ("inf" if not math.isfinite(v) else format(v, spec))

        for loop in self.axes:
            lines.append(
                f"{loop.axis:<7}{num(loop.gain_margin_db, '.2f'):>16}{num(loop.phase_crossover, '.4g'):>20}"
                f"{num(loop.phase_margin, '.2f'):>18}{num(loop.gain_crossover, '.4g'):>19}"
                f"{num(loop.hold_phase_deg, '.2f'):>16}"
            )
        return "\n".join(lines)


def _frequency_grid(values: list[float | None], nyquist: float | None = None) -> np.ndarray:
    """Log-spaced rad/s from a decade below the smallest to a decade above the largest of ``values`` (> 0;
    None and non-finite ones left out); with ``nyquist`` (rad/s, a sampled loop) up to it at most."""
    v = [x for x in values if x is not None and math.isfinite(x) and x > 0]
    if nyquist is not None:
        v = [x for x in v if x < nyquist]
    lo, hi = (min(v), max(v)) if v else (1.0, 1.0)
    if nyquist is None:
        return np.logspace(math.floor(math.log10(lo)) - 1, math.ceil(math.log10(hi)) + 1, BODE_POINTS)
    lo = min(lo, nyquist / 10.0)
    return np.logspace(math.floor(math.log10(lo)) - 1, math.log10(nyquist), BODE_POINTS)


def analyse(
    ctrl: AttitudeController, preset: str = "", vehicle: str = "", dt: float | None = None
) -> LoopAnalysis:
    """Poles and margins of ``ctrl`` on the hover linearisation of its plant parameters ``ctrl.prm``.

    ``preset`` and ``vehicle`` are recorded; ``dt`` (s), the simulation step and the call
    period of a law called at every step, gives each loop's ``hold_phase_deg``. A compiled law
    with a sample time is analysed in discrete time at it (module docstring), which must be a
    multiple of ``dt`` when ``dt`` is given (ConfigError naming its config field otherwise, as the
    simulators refuse it).
    """
    ct = require("control", "the linear analysis (quadctl analyze)")
    ts = ctrl.sample_time
    if ts is not None:
        if dt is not None:
            from quadctl.sim.common import controller_steps

            controller_steps(ctrl, dt)
        law = discrete_law(ctrl, ts)
        dt = ts
    else:
        law = linear_law(ctrl)
    try:
        with np.errstate(over="raise"):
            return _analyse(ct, ctrl, law, preset, vehicle, dt, ts)
    except (np.linalg.LinAlgError, FloatingPointError) as exc:
        raise _beyond_double(ctrl, law, exc) from None


def _beyond_double(ctrl: AttitudeController, law: LinearLaw, exc: Exception) -> ConfigError:
    """The error of an analysis that overflows double precision: gains far beyond any physical loop's."""
    largest = max((float(np.max(np.abs(m))) for m in (law.c, law.d) if m.size), default=0.0)
    return ConfigError(
        f"{ctrl.name}: the linear analysis at hover overflows double precision with these gains (the largest entry "
        f"of the linearised law is {largest:.3g}; {type(exc).__name__}: {exc}); analyse gains of a physical size"
    )


def _analyse(
    ct: ModuleType, ctrl: AttitudeController, law: LinearLaw, preset: str, vehicle: str, dt: float | None,
    ts: float | None = None,
) -> LoopAnalysis:
    """:func:`analyse` of the linearised ``law`` (``ct`` python-control; with ``ts`` a law sampled every ``ts``
    s, on the plant with a zero-order hold at ts), raising FloatingPointError on an overflow and LinAlgError
    (numpy's, python-control's) on the non-finite numbers one leads to."""
    a, b = jacobian(ctrl.prm, attitude=True)
    return _loop_analysis(ct, ctrl.name, a, b, law, AXES, preset, vehicle, dt, ts)


def _loop_analysis(
    ct: ModuleType, name: str, a: np.ndarray, b: np.ndarray, law: LinearLaw, axes: tuple[str, ...], preset: str,
    vehicle: str, dt: float | None, ts: float | None = None, stack: str | None = None,
    unregulated: tuple[str, ...] = (),
) -> LoopAnalysis:
    """The poles and loops of the plant x' = a x + b u (its state measured) under ``law`` (e = -x), each loop
    broken at one plant input (named by ``axes``, in input order) with the others closed (:func:`_analyse`)."""
    n, m = b.shape
    plant = ct.ss(a, b, np.eye(n), np.zeros((n, m)))
    if ts is None:
        gain = ct.ss(law.a, law.b, law.c, law.d)
    else:
        plant = ct.sample_system(plant, ts, method="zoh")
        gain = ct.ss(law.a, law.b, law.c, law.d, ts)
    poles = np.asarray(ct.feedback(plant, gain).poles(), dtype=complex)
    if ts is not None:
        poles = s_poles(poles, ts)
    if not np.all(np.isfinite(poles)):
        raise np.linalg.LinAlgError("closed-loop poles are not finite")
    forward = -(gain * plant)  # from the plant input to the controller output, with the loop's sign
    loops = []
    for i, axis in enumerate(axes):
        others = np.diag([0.0 if j == i else 1.0 for j in range(m)])
        loop = -ct.feedback(forward, others, sign=1)[i, i]
        with np.errstate(invalid="ignore", divide="ignore"):
            try:
                gm, pm, _, wpc, wgc, _ = ct.stability_margins(loop if ts is None else _sampled_response(ct, loop, ts,
                                                                                                       poles))
            except IndexError as exc:  # python-control's margins of a loop whose polynomials lost every digit
                raise np.linalg.LinAlgError(f"stability_margins: {exc}") from None
        if ts is not None:
            gm, wpc = _nyquist_crossing(loop, ts, float(gm), float(wpc))
        wgc_v = float(wgc) if np.isfinite(wgc) else None
        if np.isfinite(gm) and gm > NO_GAIN_MARGIN:
            gm, wpc = math.inf, math.nan
        wpc_v = float(wpc) if np.isfinite(wpc) else None
        nyquist = None if ts is None else math.pi / ts
        omega = _frequency_grid([*np.abs(poles[np.abs(poles) > 1e-9]), wgc_v, wpc_v], nyquist)
        # L_i(j omega), of a sampled loop L_i(exp(j omega Ts))
        response = np.squeeze(loop(1j * omega if ts is None else np.exp(1j * omega * ts)))
        phase = np.rad2deg(np.unwrap(np.angle(response)))
        phase -= 360.0 * math.ceil((phase[0] - 90.0) / 360.0)  # low-frequency phase in (-270, 90] deg
        hold = None if dt is None or wgc_v is None or ts is not None else math.degrees(wgc_v * dt / 2.0)
        loops.append(
            AxisLoop(
                axis,
                omega,
                20.0 * np.log10(np.abs(response)),
                phase,
                float(gm),
                float(pm),
                wgc_v,
                wpc_v,
                hold,
            )
        )
    return LoopAnalysis(name, preset, vehicle, poles, tuple(loops), dt, ts, stack, unregulated)


def _nyquist_crossing(loop: Any, ts: float, gm: float, wpc: float) -> tuple[float, float]:
    """The gain margin and its frequency of a loop sampled every ``ts`` s with the Nyquist frequency pi / ts
    counted: there z = -1 and L(-1) is real, so a negative L(-1) is a phase crossover (the grid of
    :func:`_sampled_response` stops short of it; a loop of relative degree one with its hold crosses -180 deg
    exactly there)."""
    at_nyquist = complex(np.squeeze(loop(-1.0)))
    if at_nyquist.real < 0.0 and abs(at_nyquist.imag) <= 1e-9 * abs(at_nyquist):
        margin = 1.0 / abs(at_nyquist)
        if not np.isfinite(gm) or margin < gm:
            return margin, math.pi / ts
    return gm, wpc


def _sampled_response(ct: ModuleType, loop: Any, ts: float, poles: np.ndarray) -> Any:
    """The frequency response of a loop sampled every ``ts`` s on a dense grid below the Nyquist frequency, for
    its margins: python-control's polynomial margins of a discrete loop lose their digits on the loops here
    (the other axes' cancelling poles and zeros near z = 1), where the response itself does not."""
    nyquist = math.pi / ts
    fast = np.abs(poles[(np.abs(poles) > 1e-9) & (np.abs(poles) < nyquist)])
    lo = min(float(fast.min()) if fast.size else 1.0, nyquist / 10.0) / 100.0
    omega = np.logspace(math.log10(lo), math.log10(nyquist), SAMPLED_MARGIN_POINTS + 1)[:-1]
    return ct.frd(loop, omega, smooth=True)


def analyse_study(controller: str, preset: str, config_file: str | Path | None = None) -> LoopAnalysis:
    """:func:`analyse` of a controller as a study builds it (preset, then ``config_file``), at its step (a law
    with a sample time: at its sample time, a multiple of the step)."""
    from quadctl.controllers import make_controller
    from quadctl.study import load_study

    study = load_study(preset, config_file)
    prm = study.vehicle.model_params(study.config.gyro)
    ctrl = make_controller(controller, prm, study.controller_config(controller), study.vehicle.saturation)
    return analyse(ctrl, preset, study.vehicle.name, study.config.dt)


# -- control stacks: the reference loop and the attitude law, on the 12-state model ----------------------

#: Relative tolerance on the stack's settled command at hover against the hover input (m g, 0, 0, 0).
HOVER_TOLERANCE = 1e-6


@dataclass(frozen=True)
class LinearStack:
    """A control stack and the 12-state plant linearised at hover (module docstring, "Stacks").

    ``a`` (12, 12), ``b`` (12, 4) the plant's hover Jacobian (u = (U1, ..., U4) about (m g, 0, 0, 0));
    ``law`` the stack's continuous law on e = -x (12,) to u (4,): shapes (n, n), (n, 12), (4, n), (4, 12);
    ``sampled`` its one-step map at ``dt`` (A_d, B_d, C_d, D_d), which ``law`` discretises with a
    zero-order hold; ``states`` names the n law states (``<part>[i]``: the reference loop's state i, e.g.
    ``outer_loop[0]``, then the attitude law's, ``lqr[2]``); ``unregulated`` the plant states (indices)
    that the stack does not read and no state's derivative depends on (a velocity loop's positions).
    """

    controller: str
    reference: str
    a: np.ndarray
    b: np.ndarray
    law: LinearLaw
    sampled: LinearLaw
    states: tuple[str, ...]
    unregulated: tuple[int, ...]
    dt: float

    def closed_loop(self) -> np.ndarray:
        """The closed loop's matrix on (x (12), the law's states (n)): [[a - b D, b C], [-B, A]] (e = -x)."""
        law = self.law
        return np.block([[self.a - self.b @ law.d, self.b @ law.c], [-law.b, law.a]])


def _reference_stage(kind: str) -> Any:
    """The flight loop's reference stage (:mod:`quadctl.sim.stages`) of a loop's reference kind, with the
    zero rate reference (ConfigError for a kind this analysis does not know)."""
    from quadctl.sim.stages import outer_loop_reference
    from quadctl.stacks.se3 import se3_reference

    stages = {"outer_loop": outer_loop_reference, "se3": se3_reference}
    if kind not in stages:
        raise ConfigError(f"a stack whose reference loop is {kind!r} is not analysed; analysed: "
                          f"{', '.join(stages)}")
    return stages[kind]


def _attitude_step(ctrl: AttitudeController, dt: float) -> tuple[Any, Any, np.ndarray]:
    """(step, params, state) of the attitude law as the flight loop calls it every ``dt`` s: its compiled step,
    or a static Python law's command as a step without state; ConfigError for a law with a sample time (a
    multirate stack) or a Python law with a state (the MPC), naming why."""
    compiled = type(ctrl).kernel is not AttitudeController.kernel
    kern = None
    if compiled:
        ctrl.reset(dt)
        kern = ctrl.kernel()
    if kern is None:
        ts = ctrl.sample_time
        why = "" if ts is None else f"runs every Ts = {ts:g} s"
        if ts is None:
            try:
                numerical_law(ctrl)
            except ConfigError:
                why = "has a state of its own (its output changes from one call to the next at the same state)"
        if why:
            raise ConfigError(
                f"the stack of controller {ctrl.name!r} cannot be linearised: its attitude law is a Python-only law "
                f"(no compiled step) that {why}, whose state the stack's one-step map can neither see nor set (the "
                "MPC's warm-started constrained solve, a policy's); stacks analysed: those of the compiled laws "
                "called at every step (pid, lqr, fl, smc, geometric, px4, se3, a plugin's kernel) and of static "
                "Python laws")

        def python_step(t: float, x: np.ndarray, ref: np.ndarray, params: Any, state: np.ndarray,  # noqa: ARG001
                        u: np.ndarray) -> None:
            u[:] = ctrl.command(t, x, ref)

        ctrl.reset(dt)
        return python_step, None, np.zeros(0)
    ts = ctrl.sample_time
    if ts is not None:
        setting = ctrl.sample_time_setting() or "its sample_time"
        raise ConfigError(
            f"the stack of controller {ctrl.name!r} cannot be linearised: the attitude law runs every Ts = {ts:g} "
            f"s while the reference loop runs at every step dt = {dt:g} s, a multirate loop that the stack's "
            f"one-step map at dt does not describe; analyse the attitude law alone (quadctl analyze without "
            f"--stack: in discrete time at Ts) or its stack with {setting} = 0")
    return kern.step, kern.params, np.asarray(kern.state, dtype=float).copy()


def stack_step(ctrl: AttitudeController, loop: ReferenceLoop, dt: float, rate_reference: str = "zero"
               ) -> tuple[Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]], np.ndarray]:
    """(one_step, z0): the stack of ``ctrl`` under ``loop`` as the flight loop calls it every ``dt`` s at the hover
    reference (at rest at the origin, yaw 0), as one pure function of its state z (the reference loop's, then
    the attitude law's) and the plant's 12-state x: ``one_step(z, x) -> (z_next, (U1, U2, U3, U4))``, fresh
    arrays each call; z0 its state at the start of a flight. ConfigError for a stack that cannot be stepped so
    (:func:`linear_stack`)."""
    if rate_reference != "zero":
        raise ConfigError(
            f"track.rate_reference = {rate_reference!r} differentiates the outer loop's angle reference by a "
            "backward difference over one step, a pure delay that no continuous law discretises to; the stack "
            "is analysed with the 'zero' rate reference")
    reference = _reference_stage(loop.reference)
    step, cparams, cstate = _attitude_step(ctrl, dt)
    loop.reset(dt)
    oparams = loop.kernel_params
    ostate = np.asarray(loop.state, dtype=float).copy()
    no = ostate.size
    from quadctl.trajectories import FLAT_COLUMNS

    vref, flat = np.zeros((1, 3)), np.zeros((1, len(FLAT_COLUMNS)))  # the hover reference: at rest, yaw 0

    def one_step(z: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        os, cs = z[:no].copy(), z[no:].copy()
        o, ref9, prev, u_att = np.zeros(4), np.zeros(9), np.zeros(6), np.zeros(3)
        xm = np.array(x, dtype=float)  # the hover state is x = 0
        reference(0, 0.0, xm, vref, flat, oparams, os, o, prev, ref9, dt)
        step(0.0, xm[6:].copy(), ref9, cparams, cs, u_att)
        return np.concatenate([os, cs]), np.concatenate([o[:1], u_att])

    return one_step, np.concatenate([ostate, cstate])


def linear_stack(ctrl: AttitudeController, loop: ReferenceLoop, dt: float, rate_reference: str = "zero"
                 ) -> LinearStack:
    """The stack of ``ctrl`` under ``loop`` (:func:`quadctl.outer_loop.outer_loop_for`: the paper's outer loop,
    or a stack's own position part) and the 12-state plant ``ctrl.prm``, linearised at hover (module
    docstring, "Stacks"): its one-step map (:func:`stack_step`) as one sampled law from the 12-state to
    (U1, ..., U4) (:func:`_sampled_differences`), turned into the continuous law it discretises. ConfigError
    for a stack that cannot be linearised, naming why."""
    one_step, z0 = stack_step(ctrl, loop, dt, rate_reference)
    no = np.asarray(loop.state).size
    ad, bd, cd, dd, settled = _sampled_differences(one_step, z0, 12)
    names = [f"{loop.reference}[{i}]" for i in range(no)] + [f"{ctrl.name}[{i}]" for i in range(z0.size - no)]
    prm = ctrl.prm
    hover = np.array([prm.mass * prm.gravity, 0.0, 0.0, 0.0])
    if not (np.all(np.isfinite(settled)) and np.abs(settled - hover).max() <= HOVER_TOLERANCE * hover[0]):
        raise ConfigError(f"the stack of controller {ctrl.name!r} does not hold hover: its command at the hover "
                          f"state is {settled.round(9).tolist()}, not (m g, 0, 0, 0) = {hover.round(9).tolist()}")
    # A state that acts on nothing leaves the stack's law unchanged, its mode A_d[j, j] its own: dropped when
    # nothing acts on it either (a flag, as sampled_matrices does) or when that mode has no continuous
    # equivalent (FL's and SMC's previous command, u_k itself, whose effect is a product with a zero rate at
    # hover: a deadbeat mode); one after another. (A filter that acts on nothing at hover stays, as in analyse.)
    keep = list(range(ad.shape[0]))
    while True:
        idle = [j for j in keep if not np.any(cd[:, j]) and not np.any(ad[[i for i in keep if i != j], j])
                and (ad[j, j] <= 1e-9 or (not np.any(bd[j]) and not np.any(ad[j, [i for i in keep if i != j]])))]
        if not idle:
            break
        keep = [j for j in keep if j not in idle]
    ad, bd, cd = ad[np.ix_(keep, keep)], bd[keep], cd[:, keep]
    if not all(np.all(np.isfinite(m)) for m in (ad, bd, cd, dd)):
        raise ConfigError(f"the stack of controller {ctrl.name!r}: its step is not finite about hover")
    sampled = LinearLaw(ad, bd, cd, dd)
    law = _continuous_equivalent(sampled, dt, f"the stack of controller {ctrl.name!r}")
    a, b = jacobian(prm)
    free = tuple(j for j in range(12) if not np.any(a[:, j]) and not np.any(bd[:, j]) and not np.any(dd[:, j]))
    return LinearStack(ctrl.name, loop.reference, a, b, law, sampled, tuple(names[j] for j in keep), free, dt)


def analyse_stack(ctrl: AttitudeController, loop: ReferenceLoop, preset: str = "", vehicle: str = "",
                  dt: float = SAMPLED_DT, rate_reference: str = "zero") -> LoopAnalysis:
    """Poles and margins of the whole stack of ``ctrl`` under ``loop`` on the 12-state plant ``ctrl.prm`` at
    hover (:func:`linear_stack`; module docstring, "Stacks"): four loops (:data:`STACK_AXES`), each broken at
    one plant input with the other three closed, and the hold phase of ``dt`` (s), the step the stack runs
    at. The plant states the stack does not read and nothing depends on are left out of the loop, named in
    ``unregulated``. ConfigError for a stack that cannot be linearised, naming why."""
    ct = require("control", "the linear analysis (quadctl analyze)")
    stack = linear_stack(ctrl, loop, dt, rate_reference)
    keep = [j for j in range(12) if j not in stack.unregulated]
    law = stack.law
    law = LinearLaw(law.a, law.b[:, keep], law.c, law.d[:, keep])
    try:
        with np.errstate(over="raise"):
            return _loop_analysis(ct, ctrl.name, stack.a[np.ix_(keep, keep)], stack.b[keep], law, STACK_AXES, preset,
                                  vehicle, dt, None, stack.reference, tuple(STATE_NAMES[j] for j in stack.unregulated))
    except (np.linalg.LinAlgError, FloatingPointError) as exc:
        raise _beyond_double(ctrl, law, exc) from None


def analyse_study_stack(controller: str, preset: str, config_file: str | Path | None = None) -> LoopAnalysis:
    """:func:`analyse_stack` of a controller's stack as a study's flights fly it (preset, then ``config_file``):
    under the loop :func:`quadctl.outer_loop.outer_loop_for` gives it (the study's ``[outer_loop]``, or the
    stack's own position part), at the flights' step ``track.dt`` and rate reference."""
    from quadctl.controllers import make_controller
    from quadctl.outer_loop import outer_loop_for
    from quadctl.study import load_study

    study = load_study(preset, config_file)
    prm = study.vehicle.model_params(study.config.gyro)
    ctrl = make_controller(controller, prm, study.controller_config(controller), study.vehicle.saturation)
    loop = outer_loop_for(ctrl, prm, study.outer_loop)
    return analyse_stack(ctrl, loop, preset, study.vehicle.name, study.track.dt, study.track.rate_reference)

__all__ = [
    "AXES",
    "LINEAR_LAWS",
    "UNITS",
    "AxisLoop",
    "DEADBEAT",
    "HOVER_TOLERANCE",
    "LinearLaw",
    "LinearStack",
    "LoopAnalysis",
    "STACK_AXES",
    "analyse",
    "analyse_stack",
    "analyse_study",
    "analyse_study_stack",
    "discrete_law",
    "linear_law",
    "linear_stack",
    "numerical_law",
    "s_poles",
    "sampled_law",
    "sampled_matrices",
    "stack_step",
    "zero_order_hold",
]
