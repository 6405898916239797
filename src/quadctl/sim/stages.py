"""The stages of a flight: short compiled functions, one or more per slot of :mod:`quadctl.sim.pipeline`.

A step k over [t_k, t_k + dt) (t_k = k dt) runs the slots in this order::

    sensors -> reference -> [attitude controller] -> saturation -> delay -> rotors
            -> step metrics, log -> disturbance -> plant -> log, checks and sample metrics

and every slot has its active stage and the inlined no-op that a flight without that option
is built with, so that the loop tests no option; where a slot writes an array the next
stages read (the measured state, the delayed command, the rotors' realised input), which
array they read is chosen once per call of the loop (:func:`its_output`, or :func:`its_input`
for a disabled stage, which then copies nothing):

* sensors (:func:`no_measurement`, or :func:`noisy_velocity` and :func:`noisy_attitude`):
  what the outer loop (every step) and the attitude controller (at its calls) measure: the
  state itself, or it plus white noise into ``xm`` (:class:`~quadctl.sim.flight_params.NoiseParams`),
  or an IMU's attitude estimate (:mod:`quadctl.sensors.stage`, which keeps its state in the
  loop state's ``sensed`` and logs its estimate beside the flight's log; :func:`no_sensed_record`
  is that function's no-op for the other sensors);
* reference (:func:`outer_loop_reference`, :func:`outer_loop_rate_reference`,
  :func:`held_reference`): the outer loop (eqs. 56-61, :func:`quadctl.outer_loop.outer_step`)
  gives o = (U1, phi_ref, theta_ref, psi_ref) and the inner loop's reference ``ref9``
  (with zero rate references, or their backward differences, :func:`rate_reference`); or
  both are held as the caller set them (the attitude study's constant reference, an
  environment's action); or a stack's position part gives them from the flat reference
  ``flat`` (:func:`quadctl.stacks.se3.se3_reference`; the others ignore ``flat``);
* attitude controller: its step at its rate and :func:`command_check` (a non-finite
  command fails the flight), or :func:`held_command` with :func:`no_command_check` (the
  command ``u_att`` held as the caller set it);
* :func:`saturate` (Section 2.2); delay (:func:`delay` or :func:`no_delay`); rotors
  (:func:`rotors` or :func:`ideal_rotors`, :mod:`quadctl.actuators`);
* disturbance (:func:`no_disturbance`): a change of the input held over the step, e.g. an
  external moment (the extension point; wind and payload act through the plant);
* the log (:func:`record_step`, :func:`record_state`), which every flight writes: one without
  a log into a one-row sink.

The plants (the held input, the derivatives, the checks) and their metric tables are in
:mod:`quadctl.sim.plants`. Every stage here but the integrator's reads the plant's **Euler view**
(``x`` below): the 12-state (6-state) Euler vector, which on the rigid-body rungs of the plant
ladder the plant stage writes from the quaternion after each step. The arrays a flight keeps from
one call of the loop to the next are one record, :class:`LoopState`, its scratch another,
:class:`Scratch`; its constants are :class:`~quadctl.sim.flight_params.FlightParams`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numba.extending import register_jitable

from quadctl.actuators import motors_step, rotor_speed_commands
from quadctl.model import HeldInput
from quadctl.outcome import CONTROLLER, OK
from quadctl.outer_loop import outer_step
from quadctl.plants.ladder import AERO
from quadctl.sensors.stage import sensed_state

if TYPE_CHECKING:
    from quadctl.sim.flight_params import FlightParams


def stage(func: Callable[..., Any]) -> Callable[..., Any]:
    """Decorator of a stage function: compiled into the loop and inlined there (numba's IR inliner), so
    that a disabled option costs nothing. (A new decorator per function: numba's ``register_jitable``
    consumes its ``inline`` option at the first function a shared decorator wraps.)"""
    return register_jitable(inline="always")(func)


class LoopState(NamedTuple):
    """The arrays of a flight that persist from one call of the loop to the next (:func:`loop_state`).

    ``o`` the outer loop's output (U1, phi_ref, theta_ref, psi_ref), or what the caller holds there;
    ``ref9`` the attitude controller's reference; ``prev`` the previous angle (0:3) and rate (3:6)
    references; ``u_att`` the attitude command (U2, U3, U4), held between calls; ``delay_line``
    (max(D, 1), 4) for a delay of D steps; ``w_rotor`` the rotor speeds (rad/s); ``sensed`` the state of
    the sensors stage (an IMU's biases, its estimator's, :data:`quadctl.sensors.stage.SENSED`). (The loop's scratch,
    :class:`Scratch`, is apart: the loop allocates it, see :func:`quadctl.sim.pipeline.fly_steps`.)
    """

    o: np.ndarray
    ref9: np.ndarray
    prev: np.ndarray
    u_att: np.ndarray
    delay_line: np.ndarray
    w_rotor: np.ndarray
    sensed: np.ndarray


class Scratch(NamedTuple):
    """The loop's own arrays (:func:`scratch`): ``xm`` the measured state (as the plant's Euler view) when
    sensors add noise; ``work`` RK4 scratch (5, n) for the plant's n states; ``u`` the command (4), ``u_sat``
    saturated, ``u_del`` after a delay, ``u_plant`` the rotors' realised input; ``w_cmd`` the rotor-speed
    commands (rad/s)."""

    xm: np.ndarray
    work: np.ndarray
    u: np.ndarray
    u_sat: np.ndarray
    u_del: np.ndarray
    u_plant: np.ndarray
    w_cmd: np.ndarray


@register_jitable
def scratch(x, xe):  # noqa: ANN001, ANN201
    """The loop's :class:`Scratch` for the plant's state x and its Euler view xe (12,) or (6,) (x itself on
    the Euler plants, :mod:`quadctl.sim.plants`), allocated in compiled code."""
    return Scratch(xe.copy(), np.empty((5, x.shape[0])), np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(4),
                   np.zeros(4))


def loop_state(fp: FlightParams) -> LoopState:
    """The :class:`LoopState` at the start of a flight of the :class:`~quadctl.sim.flight_params.FlightParams`
    ``fp``: references and commands zero, delay line and rotors at hover."""
    hover = np.asarray(fp.hover, dtype=np.float64)
    w_rotor = np.zeros(4)
    if fp.motors.active or fp.rung == AERO:
        rotor_speed_commands(hover, fp.design, fp.motors.w_min, fp.motors.w_max, w_rotor)
    return LoopState(np.zeros(4), np.zeros(9), np.zeros(6), np.zeros(3), np.tile(hover, (max(fp.delay_steps, 1), 1)),
                     w_rotor, sensed_state())


# -- where a slot's output is (chosen once per call of the loop) ------------------------------------------


@stage
def its_input(given, own):  # noqa: ANN001, ANN201, ARG001
    """A disabled stage passes its input on: the stages after it read ``given``."""
    return given


@stage
def its_output(given, own):  # noqa: ANN001, ANN201, ARG001
    """An active stage writes its own output: the stages after it read ``own``."""
    return own


# -- sensors ----------------------------------------------------------------------------------------------


@register_jitable
def measure(x, xm, first, sigma, rng):  # noqa: ANN001, ANN201
    """xm[first:first+3] = x[first:first+3] plus white noise of standard deviation sigma (none if 0).

    Drawn from the run's own generator ``rng``; a group with sigma = 0 draws nothing.
    """
    if sigma > 0.0:
        for i in range(first, first + 3):
            xm[i] = x[i] + sigma * rng.standard_normal()
    else:
        for i in range(first, first + 3):
            xm[i] = x[i]


@stage
def no_measurement(x, xm, rng, p, sensed):  # noqa: ANN001, ANN201, ARG001
    """Exact sensors measure nothing: the state is what the controllers read."""


@stage
def noisy_velocity(x, xm, rng, p, sensed):  # noqa: ANN001, ANN201, ARG001
    """The outer loop's velocities (x[3:6]) with white noise of ``p.velocity`` (m/s) at every step."""
    measure(x, xm, 3, p.velocity, rng)


@stage
def no_sensed_record(log, k, xm, p, sensed):  # noqa: ANN001, ANN201, ARG001
    """Sensors without a state of their own log nothing beside the flight's log."""


@stage
def noisy_attitude(x, xm, rng, p, sensed):  # noqa: ANN001, ANN201, ARG001
    """The attitude controller's angles, then rates (the last six states), with white noise of ``p.angles``
    (rad) and ``p.rates`` (rad/s), at its calls."""
    first = x.shape[0] - 6
    measure(x, xm, first, p.angles, rng)
    measure(x, xm, first + 3, p.rates, rng)


# -- reference --------------------------------------------------------------------------------------------


@stage
def outer_loop_reference(k, t, xm, vref, flat, oparams, ostate, o, prev, ref9, dt):  # noqa: ANN001, ANN201, ARG001
    """The outer loop's output o from the measured state and row k of the velocity reference; the inner
    loop's reference the angles of o (rad), with zero rate references."""
    outer_step(t, xm, vref[k], oparams, ostate, o)
    for i in range(3):
        ref9[i] = o[1 + i]


@register_jitable
def rate_reference(k, dt, o, prev, ref9):  # noqa: ANN001, ANN201
    """The ``"derivative"`` rate reference of step k: ref9's angles those of o, the backward difference of
    the angle reference as the rate reference (rad/s), its own backward difference as the rate-derivative
    reference (rad/s^2); ``prev`` (6,) holds the previous angle and rate references."""
    for i in range(3):
        ref9[i] = o[1 + i]
    if k > 0:
        for i in range(3):
            rate = (o[1 + i] - prev[i]) / dt
            ref9[6 + i] = (rate - prev[3 + i]) / dt if k > 1 else 0.0
            ref9[3 + i] = rate
            prev[3 + i] = rate
    for i in range(3):
        prev[i] = o[1 + i]


@stage
def outer_loop_rate_reference(k, t, xm, vref, flat, oparams, ostate, o, prev, ref9, dt):  # noqa: ANN001, ANN201, ARG001
    """:func:`outer_loop_reference` with the ``"derivative"`` rate reference (:func:`rate_reference`)."""
    outer_step(t, xm, vref[k], oparams, ostate, o)
    rate_reference(k, dt, o, prev, ref9)


@stage
def table_reference(k, t, xm, vref, flat, oparams, ostate, o, prev, ref9, dt):  # noqa: ANN001, ANN201, ARG001
    """ref9 from row k of the reference table ``flat`` (its first 9 columns: angles, rates, accelerations;
    the attitude study's time-varying reference, :class:`quadctl.references.AttitudeReference`); o held."""
    for i in range(9):
        ref9[i] = flat[k, i]


@stage
def held_reference(k, t, xm, vref, flat, oparams, ostate, o, prev, ref9, dt):  # noqa: ANN001, ANN201, ARG001
    """o and ref9 held as the caller set them (a constant reference, an environment's action)."""


# -- attitude controller ----------------------------------------------------------------------------------


@stage
def command_check(u):  # noqa: ANN001, ANN201
    """:data:`~quadctl.outcome.CONTROLLER` if the attitude command (3,) is not finite, else OK."""
    return OK if np.isfinite(u[0] + u[1] + u[2]) else CONTROLLER


@stage
def held_command(t, x, ref, params, state, u_out):  # noqa: ANN001, ANN201, ARG001
    """No attitude controller: the command u_att is held as the caller set it (an action)."""


@stage
def no_command_check(u):  # noqa: ANN001, ANN201, ARG001
    """A held command is not checked: the plant receives it as it is."""
    return OK


# -- saturation, delay, rotors ----------------------------------------------------------------------------


@stage
def saturate(o, u_att, lower, upper, u, u_sat):  # noqa: ANN001, ANN201
    """The command u = (U1 = o[0], u_att) and its saturation u_sat to [lower, upper] (Section 2.2)."""
    u[0] = o[0]
    for i in range(3):
        u[1 + i] = u_att[i]
    for i in range(4):
        u_sat[i] = min(max(u[i], lower[i]), upper[i])


@stage
def delay(k, u_sat, delay_line, u_del):  # noqa: ANN001, ANN201
    """u_del: the saturated command of step k - D, D = len(delay_line) >= 1 steps of control delay.

    A ring buffer of D rows; rows not yet written hold the hover command the buffer was filled with.
    """
    j = k % delay_line.shape[0]
    for i in range(4):
        u_del[i] = delay_line[j, i]
        delay_line[j, i] = u_sat[i]


@stage
def no_delay(k, u_sat, delay_line, u_del):  # noqa: ANN001, ANN201, ARG001
    """No control delay."""


@stage
def rotors(t, u_in, prm, w_rotor, w_cmd, u_plant, p):  # noqa: ANN001, ANN201
    """The rotor model of :mod:`quadctl.actuators` at time t (s): command u_in -> realised input u_plant;
    ``p`` is (:class:`~quadctl.actuators.MotorParams`, the design model of the allocation)."""
    motors_step(t, u_in, p[0], p[1], prm, w_rotor, w_cmd, u_plant)


@stage
def ideal_rotors(t, u_in, prm, w_rotor, w_cmd, u_plant, p):  # noqa: ANN001, ANN201, ARG001
    """The paper's ideal rotors."""


# -- disturbance ------------------------------------------------------------------------------------------


@stage
def no_disturbance(k, t, x, h, p):  # noqa: ANN001, ANN201, ARG001
    """The held input h (:class:`~quadctl.model.HeldInput`) as the plant stage made it."""
    return h


class TorqueParams(NamedTuple):
    """What :func:`torque_disturbance` reads: ``sine`` (else a step), the moment per axis as input increments
    (M_x / L, M_y / L in N, M_z in N m), ``start`` (s) and the angular frequency ``omega`` (rad/s)."""

    sine: bool
    du2: float
    du3: float
    du4: float
    start: float
    omega: float


def torque_params(torque: Any, arm_length: float) -> TorqueParams:
    """The record of a :class:`~quadctl.disturbances.Torque` on a vehicle of arm length L (m)."""
    mx, my, mz = (float(a) for a in torque.amplitude)
    return TorqueParams(torque.kind == "sine", mx / arm_length, my / arm_length, mz, float(torque.start),
                        float(torque.frequency))


@stage
def torque_disturbance(k, t, x, h, p):  # noqa: ANN001, ANN201, ARG001
    """The held input with the external body moment (:class:`~quadctl.disturbances.Torque`) of the step at t
    added to U2, U3 (as M / L) and U4; the rotors' gyroscopic speed ``omega_r`` stays theirs."""
    if t < p.start:
        return h
    f = math.sin(p.omega * (t - p.start)) if p.sine else 1.0
    return HeldInput(h.U1, h.U2 + f * p.du2, h.U3 + f * p.du3, h.U4 + f * p.du4, h.omega_r, h.wind_x, h.wind_y,
                     h.wind_z)


# -- log --------------------------------------------------------------------------------------------------


@stage
def record_state(log, k, x):  # noqa: ANN001, ANN201
    """Log the state of sample k into row k (its first len(x) columns); a one-row log is a sink (row 0)."""
    row = min(k, log.shape[0] - 1)
    for i in range(x.shape[0]):
        log[row, i] = x[i]


@stage
def record_step(log, k, x, u, u_plant, o):  # noqa: ANN001, ANN201
    """Log, after the state's columns, the command u, the plant's input u_plant and the attitude
    reference o[1:4] held over step k (a one-row log: a sink)."""
    row = min(k, log.shape[0] - 1)
    n = x.shape[0]
    for i in range(4):
        log[row, n + i] = u[i]
        log[row, n + 4 + i] = u_plant[i]
    for i in range(3):
        log[row, n + 8 + i] = o[1 + i]


__all__ = [
    "LoopState",
    "Scratch",
    "command_check",
    "delay",
    "held_command",
    "held_reference",
    "table_reference",
    "torque_disturbance",
    "torque_params",
    "TorqueParams",
    "ideal_rotors",
    "its_input",
    "its_output",
    "loop_state",
    "measure",
    "no_command_check",
    "no_delay",
    "no_disturbance",
    "no_measurement",
    "no_sensed_record",
    "noisy_attitude",
    "noisy_velocity",
    "outer_loop_rate_reference",
    "outer_loop_reference",
    "rate_reference",
    "record_state",
    "record_step",
    "rotors",
    "saturate",
    "scratch",
    "stage",
]
