"""The plant stages of a flight and their metric tables: what the loop integrates, how it judges a sample,
what it accumulates.

A plant is four functions with the signatures the loop of :mod:`quadctl.sim.pipeline` calls:

* ``HOLD(k, u, prm, wind)``: the :class:`~quadctl.model.HeldInput` of the plant's input u (4,)
  over step k (eq. 19's rotor-speed term computed once for the step);
* ``DERIVATIVES``: the model the RK4 step integrates with that input held;
* ``STATE_CHECK(x)``: a non-finite state or the Euler singularity (:func:`state_failure`),
  which fail a sample before it enters the metrics;
* ``ENVELOPE_CHECK(x, samples, fp)``: the envelope, judged on the counted sample.

A metric table is three, the accumulators of :mod:`quadctl.metrics`:

* ``ADD_STEP(steps, t, x, u, u_plant, o, fp)``: the step accumulators;
* ``ADD_SAMPLE(samples, t, k, x, vref, pref, ref9, fp)``: the sample accumulators, with
  sample k of the reference trajectory (``vref``, ``pref``) or the reference angles ``ref9``;
* ``SAMPLES(samples)``: how many samples they count.

(Straight-line functions, each returning one value: a check that returned the code and the
accumulators together, by two paths, measured 15 % of a flight.)

Two plants:

* **vehicle**: the 12-state model, eqs. (9)-(19), with the wind of step k in the drag
  (``wind``, m/s); checks tilt and the distance to the reference position (which the
  flight metrics' sample accumulators hold); the flight metrics
  (:data:`quadctl.metrics.flight.FLIGHT_METRICS`). The closed loop of Section 3.2, the
  campaigns and ``quadctl/Tracking-v0``.
* **attitude**: the attitude subsystem, eqs. (12)-(17), whose input's U1 is the thrust the
  caller holds in o[0] (the plant's m g: Section 3.1's gyroscopic term); checks tilt; Table
  3's metrics (:data:`quadctl.metrics.attitude.ATTITUDE_METRICS`: the attitude study, the
  tuner), or their L2 integrands alone (``quadctl/Attitude-v0``'s reward, which needs no
  rise time; the whole table measured 40 % of a vehicle's control period).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from numba.extending import register_jitable

from quadctl.metrics.attitude import add_angle_errors, add_attitude_sample, add_attitude_step, add_inputs
from quadctl.metrics.flight import add_sample, add_step
from quadctl.model import IPHI, ITHETA, attitude_derivatives_held, derivatives_held, hold
from quadctl.outcome import DISTANCE, NON_FINITE, OK, SINGULARITY, THETA_LIMIT, TILT
from quadctl.sim.stages import stage

#: Index of phi and of theta in the attitude subsystem's state (phi, theta, psi, p, q, r).
ATT_PHI, ATT_THETA = 0, 1


@register_jitable
def state_failure(x, n, theta):  # noqa: ANN001, ANN201
    """:data:`~quadctl.outcome.NON_FINITE` or :data:`~quadctl.outcome.SINGULARITY` for the state x of n
    components (a constant, so that the sum unrolls) with pitch at index ``theta``, else OK.

    A sum is NaN or infinite when a term is (or when finite terms beyond 1e307 overflow, which is
    divergence too): one test instead of one per state; total - total is 0 exactly when the total is
    finite. Both tests are evaluated and joined without short-circuit (``|``), so that an ok sample
    costs one branch.
    """
    total = 0.0
    for i in range(n):
        total += x[i]
    non_finite = (total - total) != 0.0
    singular = abs(x[theta]) > THETA_LIMIT
    if non_finite | singular:
        return NON_FINITE if non_finite else SINGULARITY
    return OK


@register_jitable
def envelope_failure(x, phi, distance2, env):  # noqa: ANN001, ANN201
    """:data:`~quadctl.outcome.TILT` if |x[phi]| or |x[phi + 1]| (roll, pitch) exceeds ``env.max_tilt``
    (rad), else :data:`~quadctl.outcome.DISTANCE` if the squared distance to the reference position
    ``distance2`` (m^2) exceeds ``env.max_distance2``, else OK.

    The three tests are joined without short-circuit (``|``): an ok sample costs one branch, not three
    (measured 8-10 % of a 20 s closed-loop flight with SMC, against 1 % for this form).
    """
    tilt = (abs(x[phi]) > env.max_tilt) | (abs(x[phi + 1]) > env.max_tilt)
    far = distance2 > env.max_distance2
    if tilt | far:
        return TILT if tilt else DISTANCE
    return OK


# -- vehicle: 12 states, eqs. (9)-(19) --------------------------------------------------------------------


@stage
def vehicle_hold(k, u, prm, wind):  # noqa: ANN001, ANN201
    """The input u (4,) held over step k with the wind of step k (``wind`` (n+1, 3), m/s)."""
    return hold(u, prm, wind[k, 0], wind[k, 1], wind[k, 2])


@stage
def vehicle_state(x):  # noqa: ANN001, ANN201
    """The state checks of the 12-state vehicle."""
    return state_failure(x, 12, ITHETA)


@stage
def vehicle_envelope(x, samples, fp):  # noqa: ANN001, ANN201
    """Tilt beyond the envelope, then the distance to the reference position (from the sample's metrics)."""
    return envelope_failure(x, IPHI, samples.d2_last, fp.envelope)


# -- attitude subsystem: 6 states, eqs. (12)-(17) ---------------------------------------------------------


@stage
def attitude_hold(k, u, prm, wind):  # noqa: ANN001, ANN201, ARG001
    """The input u (4,) held over step k, U1 = u[0] in eq. (19)'s gyroscopic term; still air."""
    return hold(u, prm, 0.0, 0.0, 0.0)


@stage
def attitude_state(x):  # noqa: ANN001, ANN201
    """The state checks of the attitude subsystem."""
    return state_failure(x, 6, ATT_THETA)


@stage
def attitude_envelope(x, samples, fp):  # noqa: ANN001, ANN201, ARG001
    """Tilt beyond the envelope (whose distance is unlimited: the subsystem has no position)."""
    return envelope_failure(x, ATT_PHI, 0.0, fp.envelope)


# -- metric tables ----------------------------------------------------------------------------------------


@stage
def flight_step(steps, t, x, u, u_plant, o, fp):  # noqa: ANN001, ANN201
    """The flight metrics' step accumulators (:func:`quadctl.metrics.flight.add_step`)."""
    return add_step(steps, t, u, u_plant, o, x, fp.lower, fp.upper, fp.windows)


@stage
def flight_sample(samples, t, k, x, vref, pref, ref9, fp):  # noqa: ANN001, ANN201, ARG001
    """The flight metrics' sample accumulators (:func:`quadctl.metrics.flight.add_sample`)."""
    return add_sample(samples, t, x, vref, pref, k, fp.windows)


@stage
def flight_samples(samples):  # noqa: ANN001, ANN201
    """The samples the flight metrics count."""
    return samples.n


@stage
def attitude_step(steps, t, x, u, u_plant, o, fp):  # noqa: ANN001, ANN201, ARG001
    """Table 3's step accumulators of U2, U3, U4 (:func:`quadctl.metrics.attitude.add_attitude_step`)."""
    return add_attitude_step(steps, u, u_plant, fp.lower, fp.upper)


@stage
def attitude_sample(samples, t, k, x, vref, pref, ref9, fp):  # noqa: ANN001, ANN201, ARG001
    """Table 3's sample accumulators against the reference angles ref9[0:3]."""
    return add_attitude_sample(samples, t, x, ref9)


@stage
def attitude_samples(samples):  # noqa: ANN001, ANN201
    """The samples Table 3's accumulators count."""
    return samples.errors.n


@stage
def l2_step(steps, t, x, u, u_plant, o, fp):  # noqa: ANN001, ANN201, ARG001
    """The L2 norms' integrands of the applied U2, U3, U4 (:func:`quadctl.metrics.attitude.add_inputs`)."""
    return add_inputs(steps, u_plant)


@stage
def l2_sample(samples, t, k, x, vref, pref, ref9, fp):  # noqa: ANN001, ANN201, ARG001
    """The L2 norms' integrands of the angle errors (:func:`quadctl.metrics.attitude.add_angle_errors`)."""
    return add_angle_errors(samples, x, ref9)


@stage
def l2_samples(samples):  # noqa: ANN001, ANN201
    """The samples the L2 integrands count."""
    return samples.n


#: The plants by name: the functions the loop's plant slot binds.
PLANTS: dict[str, dict[str, Callable[..., Any]]] = {
    "vehicle": {"HOLD": vehicle_hold, "DERIVATIVES": derivatives_held, "STATE_CHECK": vehicle_state,
                "ENVELOPE_CHECK": vehicle_envelope},
    "attitude": {"HOLD": attitude_hold, "DERIVATIVES": attitude_derivatives_held, "STATE_CHECK": attitude_state,
                 "ENVELOPE_CHECK": attitude_envelope},
}

#: The metric tables by name, with the plant each serves: the functions the loop's metrics slot binds.
METRICS: dict[str, tuple[str, dict[str, Callable[..., Any]]]] = {
    "flight": ("vehicle", {"ADD_STEP": flight_step, "ADD_SAMPLE": flight_sample, "SAMPLES": flight_samples}),
    "attitude": ("attitude", {"ADD_STEP": attitude_step, "ADD_SAMPLE": attitude_sample,
                              "SAMPLES": attitude_samples}),
    "l2": ("attitude", {"ADD_STEP": l2_step, "ADD_SAMPLE": l2_sample, "SAMPLES": l2_samples}),
}

__all__ = [
    "METRICS",
    "PLANTS",
    "attitude_envelope",
    "attitude_hold",
    "attitude_sample",
    "attitude_samples",
    "attitude_state",
    "attitude_step",
    "envelope_failure",
    "flight_sample",
    "flight_samples",
    "flight_step",
    "l2_sample",
    "l2_samples",
    "l2_step",
    "state_failure",
    "vehicle_envelope",
    "vehicle_hold",
    "vehicle_state",
]
