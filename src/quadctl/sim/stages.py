"""The stages of the closed loop of Section 3.2, each a short compiled function with a named record.

Data flow of one step k over [t_k, t_k + dt) (t_k = k dt), in the order
:func:`quadctl.sim.closed_loop.fly_loop` composes them::

    checks -> sensors -> outer loop -> attitude reference -> attitude controller
           -> saturation -> [delay] -> [rotors] -> plant [wind, payload]

* :func:`state_failure`, :func:`envelope_failure`: the checks of sample k;
* :func:`sense`: what the controllers measure (the state, or it plus
  white noise, :class:`~quadctl.sim.flight_params.NoiseParams`);
* the outer loop is :func:`quadctl.outer_loop.outer_step`;
* :func:`attitude_reference`: the inner loop's reference from the outer
  loop's output;
* :func:`actuate`: saturation, control delay (a ring buffer of saturated
  commands; the hover command before the first D steps) and rotors
  (:mod:`quadctl.actuators`), giving the input the plant receives;
* :func:`plant_step`: the held input (eq. 19's rotor-speed term computed
  once per step, the wind of step k) and one RK4 step of the plant, whose
  mass steps up or down at the payload time;
* :func:`record_state`, :func:`record_step`: the log.

The mutable arrays of a flight are one record, :class:`LoopState`; the
constants are :class:`~quadctl.sim.flight_params.FlightParams`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba.extending import register_jitable

from quadctl.actuators import rotor_speed_commands
from quadctl.integrate import rk4_step_inplace
from quadctl.model import derivatives_held, hold
from quadctl.outcome import DISTANCE, NON_FINITE, OK, SINGULARITY, THETA_LIMIT, TILT


class LoopState(NamedTuple):
    """The arrays one closed-loop flight updates in place.

    ``xm`` the measured state (12); ``work`` RK4 scratch (5, 12); ``o`` the
    outer loop's output (U1, phi_ref, theta_ref, psi_ref); ``ref9`` the
    attitude controller's reference; ``prev`` the previous angle (0:3) and
    rate (3:6) references; ``u_att`` the attitude command (U2, U3, U4),
    held between calls; ``u`` the command (4), ``u_sat`` saturated, ``u_del``
    after the delay, ``u_plant`` what the plant receives; ``delay_line``
    (max(D, 1), 4) for a delay of D steps; ``w_rotor``, ``w_cmd`` the rotor speeds and their commands
    (rad/s). Three aliases, chosen once for the flight: ``meas`` what the controllers see (``xm``
    with sensor noise, else the state itself), ``u_in`` the command after the delay stage (``u_del``
    or ``u_sat``), ``u_applied`` what the plant receives (``u_plant`` with rotors, else ``u_in``).
    """

    xm: np.ndarray
    work: np.ndarray
    o: np.ndarray
    ref9: np.ndarray
    prev: np.ndarray
    u_att: np.ndarray
    u: np.ndarray
    u_sat: np.ndarray
    u_del: np.ndarray
    u_plant: np.ndarray
    delay_line: np.ndarray
    w_rotor: np.ndarray
    w_cmd: np.ndarray
    meas: np.ndarray
    u_in: np.ndarray
    u_applied: np.ndarray


@register_jitable
def loop_state(x, fp, log):  # noqa: ANN001, ANN201
    """The :class:`LoopState` at the start of a flight from state x (12,): delay line and rotors at hover,
    sample 0 logged when ``log`` has rows."""
    xm = x.copy()
    u_sat = np.zeros(4)
    u_del = np.zeros(4)
    u_plant = np.zeros(4)
    meas = xm if fp.noise.active else x
    u_in = u_del if fp.delay_steps > 0 else u_sat
    u_applied = u_plant if fp.motors.active else u_in
    st = LoopState(
        xm, np.empty((5, 12)), np.zeros(4), np.zeros(9), np.zeros(6), np.zeros(3), np.zeros(4),
        u_sat, u_del, u_plant, np.empty((max(fp.delay_steps, 1), 4)), np.zeros(4), np.zeros(4), meas, u_in,
        u_applied,
    )
    if log.shape[0] > 0:
        record_state(log, 0, x)
    for j in range(st.delay_line.shape[0]):
        for i in range(4):
            st.delay_line[j, i] = fp.hover[i]
    if fp.motors.active:
        hover = np.empty(4)
        for i in range(4):
            hover[i] = fp.hover[i]
        rotor_speed_commands(hover, fp.design, fp.motors.w_min, fp.motors.w_max, st.w_rotor)
    return st


@register_jitable
def phase_plant(fp, phase):  # noqa: ANN001, ANN201
    """(the plant, the step the phase ends at) of phase 0 (before the payload step) or 1 (after it)."""
    if phase == 0:
        return fp.plant, fp.payload_step
    return fp.plant_payload, fp.n_steps + 1


@register_jitable
def state_failure(x):  # noqa: ANN001, ANN201
    """:data:`~quadctl.outcome.NON_FINITE` or :data:`~quadctl.outcome.SINGULARITY` for state x (12,), else OK.

    A sum is NaN or infinite when a term is (or when finite terms beyond 1e307 overflow, which is
    divergence too): one test instead of twelve.
    """
    total = 0.0
    for i in range(12):
        total += x[i]
    if not np.isfinite(total):
        return NON_FINITE
    if abs(x[7]) > THETA_LIMIT:
        return SINGULARITY
    return OK


@register_jitable
def envelope_failure(x, distance2, env):  # noqa: ANN001, ANN201
    """:data:`~quadctl.outcome.TILT` or :data:`~quadctl.outcome.DISTANCE` if the sample with state x (12,)
    and squared distance to the reference position ``distance2`` (m^2) left the envelope ``env``, else OK."""
    if abs(x[6]) > env.max_tilt or abs(x[7]) > env.max_tilt:
        return TILT
    if distance2 > env.max_distance2:
        return DISTANCE
    return OK


@register_jitable
def measure(x, xm, first, sigma, rng):  # noqa: ANN001, ANN201
    """xm[first:first+3] = x[first:first+3] plus white noise of standard deviation sigma (none if 0).

    The sensors of the noise scenarios: the loop measures the velocities
    (first = 3) at every step, for the outer loop, and the angles (6) and
    rates (9) at the attitude controller's calls, from the run's own
    generator ``rng``; a group with sigma = 0 draws nothing.
    """
    if sigma > 0.0:
        for i in range(first, first + 3):
            xm[i] = x[i] + sigma * rng.standard_normal()
    else:
        for i in range(first, first + 3):
            xm[i] = x[i]


@register_jitable
def attitude_reference(k, dt, o, prev, rate_mode, ref9):  # noqa: ANN001, ANN201
    """The inner loop's reference ref9 from the outer loop's output o = (U1, phi, theta, psi).

    Angles (rad) from o; with ``rate_mode`` 1 ("derivative") the backward
    difference of the angle reference as the rate reference (rad/s) and its
    own backward difference as the rate-derivative reference; 0 otherwise.
    ``prev`` (6,) holds the previous angle and rate references.
    """
    ref9[0] = o[1]
    ref9[1] = o[2]
    ref9[2] = o[3]
    if rate_mode == 1 and k > 0:
        for i in range(3):
            rate = (o[1 + i] - prev[i]) / dt
            ref9[6 + i] = (rate - prev[3 + i]) / dt if k > 1 else 0.0
            ref9[3 + i] = rate
            prev[3 + i] = rate
    for i in range(3):
        prev[i] = o[1 + i]


@register_jitable(inline="always")
def command_is_finite(u):  # noqa: ANN001, ANN201
    """Whether the attitude command (3,) is finite."""
    return np.isfinite(u[0] + u[1] + u[2])


@register_jitable
def saturate(o, u_att, lower, upper, u, u_sat):  # noqa: ANN001, ANN201
    """The command u = (U1 = o[0], u_att) and its saturation u_sat to [lower, upper] (Section 2.2)."""
    u[0] = o[0]
    for i in range(3):
        u[1 + i] = u_att[i]
    for i in range(4):
        u_sat[i] = min(max(u[i], lower[i]), upper[i])


@register_jitable
def delay(k, u_sat, delay_line, u_del):  # noqa: ANN001, ANN201
    """u_del: the saturated command of step k - D, D = len(delay_line) >= 1 steps of control delay.

    A ring buffer of D rows; rows not yet written hold the hover command
    the buffer was filled with. (Without a delay the loop passes u_sat on.)
    """
    j = k % delay_line.shape[0]
    for i in range(4):
        u_del[i] = delay_line[j, i]
        delay_line[j, i] = u_sat[i]


@register_jitable(inline="always")
def advance(k, x, u, prm, dt, wind, work):  # noqa: ANN001, ANN201
    """Advance the plant state x (12,) in place over step k: RK4 of eqs. (9)-(19) for the vehicle
    ``prm`` with u (4,) and the wind of step k (``wind`` (n+1, 3) m/s) held, and eq. (19)'s
    rotor-speed term computed once for the step."""
    rk4_step_inplace(derivatives_held, x, hold(u, prm, wind[k, 0], wind[k, 1], wind[k, 2]), prm, dt, work)


@register_jitable
def record_state(log, k, x):  # noqa: ANN001, ANN201
    """Log the state of sample k into row k of the log (:data:`~quadctl.sim.flight_params.LOG_COLUMNS`)."""
    for i in range(12):
        log[k, i] = x[i]


@register_jitable
def record_step(log, k, u, u_plant, o):  # noqa: ANN001, ANN201
    """Log the command u, the plant's input u_plant and the attitude reference o[1:4] held over step k."""
    for i in range(4):
        log[k, 12 + i] = u[i]
        log[k, 16 + i] = u_plant[i]
    for i in range(3):
        log[k, 20 + i] = o[1 + i]


__all__ = [
    "LoopState",
    "advance",
    "attitude_reference",
    "command_is_finite",
    "delay",
    "envelope_failure",
    "loop_state",
    "measure",
    "phase_plant",
    "record_state",
    "record_step",
    "saturate",
    "state_failure",
]
