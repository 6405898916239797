"""The attitude environments' plant: N vehicles flown over one control period, in one compiled call.

Each vehicle's period is the flight loop of :mod:`quadctl.sim.pipeline` built for the attitude
plant (:mod:`quadctl.sim.plants`: eqs. (12)-(17), Table 3's metrics) with the command held
(no attitude controller: the policy's action) and the scenario's delay and rotor stages: the
very stages of the attitude study's loop (:func:`quadctl.sim.attitude.simulate_attitude`)::

    command (U1, U2, U3, U4) held -> saturation -> [delay] -> [rotors] -> RK4 of eqs. (12)-(17) -> checks

* the command: U1 the vehicle's hover thrust (the plant's m g: Section 3.1's gyroscopic term;
  with rotors, the design model's hover thrust, which the allocation knows), U2-U4 the
  period's action as saturated inputs (N, N, N m), held over the period (zero-order hold);
* control delay: the plant receives the command of step k - D (for k < D the hover command,
  whose U1 is the vehicle's thrust: U1 is constant, so it is never delayed);
* rotors: :func:`quadctl.actuators.motors_step` (allocation with the design model, lag,
  speed limits, loss of effectiveness, realisation with the plant's coefficients);
* checks of each new sample (:mod:`quadctl.outcome`: non-finite, Euler singularity, tilt
  beyond the envelope); a failed vehicle stops where it failed, with its outcome code;
* the L2 integrands of Table 3 over the period (:mod:`quadctl.envs.reward`): the metrics'
  own accumulators (:func:`quadctl.metrics.attitude.add_angle_errors`, ``add_inputs``; the loop's
  ``"l2"`` metric table) over the period's samples and steps, and their integrals
  (:func:`quadctl.metrics.attitude.angle_error_integral`, ``input_integral``): summed over an
  episode's periods, the squares of the metrics ``L2_x_*`` and ``L2_u_*`` of
  :data:`quadctl.metrics.attitude.ATTITUDE_METRICS`.

The kernel flies vehicles ``lo`` to ``hi`` (exclusive) and releases the GIL, so a pool of
threads flies disjoint ranges of one fleet at once (:mod:`quadctl.envs.fleet`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numba.np.unsafe.ndarray import to_fixed_tuple

from quadctl._compile import specialise
from quadctl.metrics.attitude import angle_error_integral, input_integral, zero_angle_error_sums, zero_input_sums
from quadctl.params import ModelParams
from quadctl.sim.flight_params import FlightParams, Signals, with_plant
from quadctl.sim.pipeline import Setup, build
from quadctl.sim.stages import LoopState, scratch

#: Numbers in one row of :attr:`FleetArrays.plant`: the fields of :class:`~quadctl.params.ModelParams`, in order.
MODEL_PARAMS_SIZE = len(ModelParams._fields)


class FleetArrays(NamedTuple):
    """The arrays of N vehicles, one row each, updated in place by the fleet's kernel.

    ``x`` (N, 6) attitude states ((N, 13) on rungs 2 and 3: the plant's own, :mod:`quadctl.sim.plants`);
    ``o`` (N, 4) the held (U1, 0, 0, 0), U1 the vehicle's thrust (N);
    ``ref`` (N, 9) the reference (angles in rad, then zero rates and rate derivatives); ``u`` (N, 3)
    the period's saturated command (U2, U3, U4); ``plant`` (N, :data:`MODEL_PARAMS_SIZE`) each
    vehicle's :class:`~quadctl.params.ModelParams` as numbers; ``step`` (N,) steps flown in the
    episode; ``code`` (N,) the outcome code (:mod:`quadctl.outcome`); ``delay_line`` (N, max(D, 1), 4);
    ``rotor_speed`` (N, 4) rad/s; ``integrals`` (N, 6) the period's integrals of the angle errors
    squared (phi, theta, psi) then of the inputs squared (U2, U3, U4).
    """

    x: np.ndarray
    o: np.ndarray
    ref: np.ndarray
    u: np.ndarray
    plant: np.ndarray
    step: np.ndarray
    code: np.ndarray
    delay_line: np.ndarray
    rotor_speed: np.ndarray
    integrals: np.ndarray


#: The flight loop of one vehicle's period, bound by :func:`fleet_kernel`.
RUN: Any = None


def _fly_fleet(lo, hi, fp, sp, fa, substeps, rng):  # noqa: ANN001, ANN202
    """Fly vehicles lo..hi-1 of the fleet ``fa`` (:class:`FleetArrays`) over one period of ``substeps``."""
    signals = Signals(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 18)))
    prev = np.zeros(6)
    log = np.zeros((1, 17))  # a sink: the vehicles keep no log
    own = scratch(fa.x[0], fa.x[0, :6])  # the Euler view (6,): the state itself on rung 1
    for i in range(lo, hi):
        vehicle = with_plant(fp, ModelParams(*to_fixed_tuple(fa.plant[i], MODEL_PARAMS_SIZE)))
        st = LoopState(fa.o[i], fa.ref[i], prev, fa.u[i], fa.delay_line[i], fa.rotor_speed[i], prev[:0])
        k = fa.step[i]
        # Fresh accumulators: the loop counts the period's first sample, then its substeps.
        k, _, code, samples, steps = RUN((), prev[:0], (), prev[:0], vehicle, sp, signals, rng, fa.x[i], st, log,
                                         k, k + substeps, 0, zero_angle_error_sums(), zero_input_sums(), own)
        fa.step[i] = k
        fa.code[i] = code
        for m in range(3):
            fa.integrals[i, m] = angle_error_integral(samples, m, fp.dt)
            fa.integrals[i, 3 + m] = input_integral(steps, m, fp.dt)


def fleet_kernel(fp: FlightParams) -> tuple[Any, Any]:
    """(the fleet's kernel ``kernel(lo, hi, fp, sp, fa, substeps, rng)``, its stages' records ``sp``) for
    the flight record ``fp`` of the task (its plant is each vehicle's own)."""
    loop = build(Setup("attitude", "held", None, fp, metrics="l2", inline=True))
    return specialise(_fly_fleet, RUN=loop.kernel), loop.params


__all__ = ["MODEL_PARAMS_SIZE", "FleetArrays", "fleet_kernel"]
