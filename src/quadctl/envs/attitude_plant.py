"""The attitude environments' plant: N vehicles flown over one control period, in one compiled call.

For each vehicle, each substep k of the period (t_k = k dt, k counted from the episode's
start) does what the attitude study's loop (:func:`quadctl.sim.attitude.attitude_loop`)
does after a controller call, with the scenario's stages of the closed loop
(:mod:`quadctl.sim.stages`)::

    command (U1 = m g, U2, U3, U4) held -> [delay] -> [rotors] -> RK4 of eqs. (12)-(17) -> checks

* the command: U1 = m g (the plant's; with rotors the design model's hover thrust, which
  the allocation knows), U2-U4 the period's action as saturated inputs (N, N, N m), held
  over the period (zero-order hold);
* control delay: :func:`quadctl.sim.stages.delay` (the plant receives the command of
  step k - D, the hover command for k < D);
* rotors: :func:`quadctl.actuators.motors_step` (allocation with the design model, lag,
  speed limits, loss of effectiveness, realisation with the plant's coefficients);
* plant: eq. (19)'s rotor-speed term from the input held over the step, then one RK4
  step of eqs. (12)-(17) (:func:`quadctl.model.attitude_derivatives_held`) for the
  vehicle's own parameters. With ideal rotors the held input is that of
  :func:`quadctl.model.attitude_hold`, U1 = m g of the plant: the attitude study's plant
  to the last bit;
* checks of the new sample: :func:`quadctl.sim.attitude.attitude_failure`
  (:mod:`quadctl.outcome`: non-finite, Euler singularity, tilt beyond the envelope);
  a failed vehicle stops where it failed, with its outcome code;
* the L2 integrands of Table 3 over the period (:mod:`quadctl.envs.reward`): the
  integral of each angle error squared (rad^2 s) by the trapezoidal rule over the
  samples, and of each input squared (N^2 s, U4: N^2 m^2 s) as the plant received it,
  held over each step: summed over an episode's periods, the squares of the metrics
  ``L2_x_*`` and ``L2_u_*`` of :data:`quadctl.metrics.attitude.ATTITUDE_METRICS`.

The kernel flies vehicles ``lo`` to ``hi`` (exclusive) and releases the GIL, so a pool
of threads flies disjoint ranges of one fleet at once (:mod:`quadctl.envs.fleet`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba.extending import register_jitable
from numba.np.unsafe.ndarray import to_fixed_tuple

from quadctl._compile import kernel
from quadctl.actuators import MotorParams, motors_step
from quadctl.integrate import rk4_step_inplace
from quadctl.model import attitude_derivatives_held, hold
from quadctl.outcome import NON_FINITE, OK, SINGULARITY
from quadctl.params import ModelParams
from quadctl.records import Vec4
from quadctl.sim.attitude import attitude_failure
from quadctl.sim.stages import delay

#: Numbers in one row of :attr:`FleetArrays.plant`: the fields of :class:`~quadctl.params.ModelParams`, in order.
MODEL_PARAMS_SIZE = len(ModelParams._fields)


class PlantParams(NamedTuple):
    """What every vehicle of a fleet shares: step dt (s), substeps per period, largest tilt (rad),
    control delay in steps, the design model's hover command (U1..U4, saturated; N, N m), the
    design model (the rotors' allocation) and the rotor model."""

    dt: float
    substeps: int
    max_tilt: float
    delay_steps: int
    hover: Vec4
    design: ModelParams  # type: ignore[valid-type]
    motors: MotorParams


class FleetArrays(NamedTuple):
    """The arrays of N vehicles, one row each, updated in place by :func:`fly_period`.

    ``x`` (N, 6) attitude states; ``ref`` (N, 3) angle references (rad); ``u`` (N, 3) the
    period's saturated command (U2, U3, U4); ``plant`` (N, :data:`MODEL_PARAMS_SIZE`) each
    vehicle's :class:`~quadctl.params.ModelParams` as numbers; ``step`` (N,) steps flown in
    the episode; ``code`` (N,) the outcome code (:mod:`quadctl.outcome`); ``delay_line``
    (N, max(D, 1), 4); ``rotor_speed`` (N, 4) rad/s; ``integrals`` (N, 6) the period's
    integrals of the angle errors squared (phi, theta, psi) then of the inputs squared
    (U2, U3, U4).
    """

    x: np.ndarray
    ref: np.ndarray
    u: np.ndarray
    plant: np.ndarray
    step: np.ndarray
    code: np.ndarray
    delay_line: np.ndarray
    rotor_speed: np.ndarray
    integrals: np.ndarray


@register_jitable(inline="always")
def _error_squared(x, ref, axis):  # noqa: ANN001, ANN202
    e = x[axis] - ref[axis]
    return e * e


@register_jitable
def fly_vehicle(i, pp, fa, work, u_cmd, u_del, u_plant, w_cmd):  # noqa: ANN001, ANN201
    """Fly vehicle i over one period (module docstring); ``work``, ``u_*``, ``w_cmd`` are scratch.

    With ideal rotors the held input is :func:`quadctl.model.hold` of (m g, U2, U3, U4) with
    the plant's m, which is :func:`quadctl.model.attitude_hold` of (U2, U3, U4) value for value.
    """
    prm = ModelParams(*to_fixed_tuple(fa.plant[i], MODEL_PARAMS_SIZE))
    x = fa.x[i]
    ref = fa.ref[i]
    delay_line = fa.delay_line[i]
    rotor_speed = fa.rotor_speed[i]
    dt = pp.dt
    motors = pp.motors.active
    delayed = pp.delay_steps > 0
    u_cmd[0] = pp.hover[0] if motors else prm.mass * prm.gravity
    for m in range(3):
        u_cmd[1 + m] = fa.u[i, m]
    u_in = u_del if delayed else u_cmd
    ix0 = ix1 = ix2 = iu0 = iu1 = iu2 = 0.0
    e0 = _error_squared(x, ref, 0)
    e1 = _error_squared(x, ref, 1)
    e2 = _error_squared(x, ref, 2)
    k = fa.step[i]
    code = OK
    for _ in range(pp.substeps):
        if delayed:
            delay(k, u_cmd, delay_line, u_del)
            u_del[0] = u_cmd[0]  # U1 is the constant m g, not a delayed command
        if motors:
            motors_step(k * dt, u_in, pp.motors, pp.design, prm, rotor_speed, w_cmd, u_plant)
            h = hold(u_plant, prm, 0.0, 0.0, 0.0)
        else:
            h = hold(u_in, prm, 0.0, 0.0, 0.0)
        iu0 += h.U2 * h.U2 * dt
        iu1 += h.U3 * h.U3 * dt
        iu2 += h.U4 * h.U4 * dt
        rk4_step_inplace(attitude_derivatives_held, x, h, prm, dt, work)
        k += 1
        code = attitude_failure(x, pp.max_tilt)
        if code == NON_FINITE or code == SINGULARITY:
            break
        n0 = _error_squared(x, ref, 0)
        n1 = _error_squared(x, ref, 1)
        n2 = _error_squared(x, ref, 2)
        ix0 += 0.5 * dt * (e0 + n0)
        ix1 += 0.5 * dt * (e1 + n1)
        ix2 += 0.5 * dt * (e2 + n2)
        e0, e1, e2 = n0, n1, n2
        if code != OK:
            break
    fa.step[i] = k
    fa.code[i] = code
    fa.integrals[i, 0] = ix0
    fa.integrals[i, 1] = ix1
    fa.integrals[i, 2] = ix2
    fa.integrals[i, 3] = iu0
    fa.integrals[i, 4] = iu1
    fa.integrals[i, 5] = iu2


@kernel
def fly_period(lo, hi, pp, fa):  # noqa: ANN001, ANN201
    """Fly vehicles lo..hi-1 of the fleet ``fa`` (:class:`FleetArrays`) over one period of ``pp``."""
    work = np.empty((5, 6))
    u_cmd = np.empty(4)
    u_del = np.empty(4)
    u_plant = np.empty(4)
    w_cmd = np.empty(4)
    for i in range(lo, hi):
        fly_vehicle(i, pp, fa, work, u_cmd, u_del, u_plant, w_cmd)


__all__ = ["MODEL_PARAMS_SIZE", "FleetArrays", "PlantParams", "fly_period", "fly_vehicle"]
