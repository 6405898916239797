"""The plant stages of a flight and their metric tables: what the loop integrates, how it judges a sample,
what it accumulates.

A plant is seven functions with the signatures the loop of :mod:`quadctl.sim.pipeline` calls:

* ``VIEW(x)``: the **Euler view** of the plant's state x, the array (12,) (the attitude subsystem's
  (6,)) that everything but the integrator reads (the sensors, hence the controllers and the outer
  loop, the metrics, the envelope, the log): x itself on the Euler plants, its own array filled from
  the quaternion on the rigid bodies (allocated once per call of the loop);
* ``HOLD(k, u, prm, wind)``: the held input of the plant's input u (4,) over step k: the
  :class:`~quadctl.model.HeldInput` (eq. 19's rotor-speed term computed once for the step), or rung 3's
  :class:`~quadctl.plants.aero.RotorInput` (the rotor speeds);
* ``PARAMS(prm, p, phase)``: the record the derivatives read in phase 0 (before the payload step) or 1:
  the :class:`~quadctl.params.ModelParams` ``prm`` itself, or rung 3's
  :class:`~quadctl.plants.aero.AeroParams` of the phase from the plant stage's record ``p``;
* ``DERIVATIVES``: the model the RK4 step integrates with that input held;
* ``AFTER_STEP(x, xe)``: after each RK4 step, the quaternion renormalised and the Euler view xe
  written (a no-op on the Euler plants, whose view is x);
* ``STATE_CHECK(x)``: a non-finite state, and on the Euler plants the Euler singularity
  (:func:`state_failure`), which fail a sample before it enters the metrics;
* ``ENVELOPE_CHECK(xe, samples, fp)``: the envelope, judged on the counted sample's Euler view.

A metric table is three, the accumulators of :mod:`quadctl.metrics` (on the Euler view):

* ``ADD_STEP(steps, t, x, u, u_plant, o, fp)``: the step accumulators;
* ``ADD_SAMPLE(samples, t, k, x, vref, pref, ref9, fp)``: the sample accumulators, with
  sample k of the reference trajectory (``vref``, ``pref``) or the reference angles ``ref9``;
* ``SAMPLES(samples)``: how many samples they count.

(Straight-line functions, each returning one value: a check that returned the code and the
accumulators together, by two paths, measured 15 % of a flight.)

Two subsystems, each on the three rungs of the plant ladder (:mod:`quadctl.plants.ladder`, the
flight's ``fp.rung``; :data:`PLANTS` rung 1, :data:`LADDER` rungs 2 and 3):

* **vehicle**: the 12-state model, eqs. (9)-(19), with the wind of step k in the drag
  (``wind``, m/s); checks tilt and the distance to the reference position (which the
  flight metrics' sample accumulators hold); the flight metrics
  (:data:`quadctl.metrics.flight.FLIGHT_METRICS`). The closed loop of Section 3.2, the
  campaigns and ``quadctl/Tracking-v0``. Rung 2: the 13-state rigid body
  (:mod:`quadctl.plants.rigid_body`); rung 3: that body on the rotor speeds with RotorPy's rotor
  aerodynamics (:mod:`quadctl.plants.aero`).
* **attitude**: the attitude subsystem, eqs. (12)-(17), whose input's U1 is the thrust the
  caller holds in o[0] (the plant's m g: Section 3.1's gyroscopic term); checks tilt; Table
  3's metrics (:data:`quadctl.metrics.attitude.ATTITUDE_METRICS`: the attitude study, the
  tuner), or their L2 integrands alone (``quadctl/Attitude-v0``'s reward, which needs no
  rise time; the whole table measured 40 % of a vehicle's control period). On rungs 2 and 3 it
  integrates the 13-state of the rigid body with its translation held at rest (position and
  velocity zero, still air: rung 3's rotors see the airspeed of the rotation alone).

**Rung 3's rotor speeds** are those of the input the plant receives: w_i = sqrt(|s_i|) with
s = M_bd^-1 u by the plant's b and d (:func:`quadctl.mixer.rotor_speeds_squared`), i.e. the rotors
stage's speeds (:mod:`quadctl.actuators`, always on for rung 3: allocation, limits, lag), a failed
rotor's as sqrt(e) w_i (its thrust and drag torque scaled by its effectiveness e as on rungs 1-2;
its speed-linear terms, rotor drag, flapping and the gyroscopic term, by sqrt(e), as eq. 19 reads
the gyroscopic term on rungs 1-2).

**The Euler view of a rigid body** is ZYX angles of the quaternion
(:func:`quadctl.plants.quaternion.to_euler`) with roll and yaw made continuous from sample to sample
(the multiple of 2 pi nearest the previous sample's value: the view of a yawing flight is rung 1's
integrated yaw, not one wrapped to (-pi, pi]; the first sample's angles are in (-pi, pi]), the
position, velocity and body rates as they are. The state check of a rigid body tests finiteness
alone: it has no singularity; its envelope is rung 1's, |phi| or |theta| of the view beyond
``max_tilt_deg``, with the roll wrapped into [-pi, pi) (so 180 deg disables the tilt envelope).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numba.extending import register_jitable

from quadctl.metrics.attitude import add_angle_errors, add_attitude_sample, add_attitude_step, add_inputs
from quadctl.metrics.flight import add_sample, add_step
from quadctl.mixer import rotor_speeds_squared
from quadctl.model import IPHI, ITHETA, attitude_derivatives_held, derivatives_held, hold, rotational_dynamics
from quadctl.outcome import DISTANCE, NON_FINITE, OK, SINGULARITY, THETA_LIMIT, TILT
from quadctl.params import AeroRecord
from quadctl.plants import aero, quaternion, rigid_body
from quadctl.plants.ladder import AERO, EULER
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
def finite_failure(x, n):  # noqa: ANN001, ANN201
    """:data:`~quadctl.outcome.NON_FINITE` for a state x of n components (a constant) with a non-finite
    entry (the one test of :func:`state_failure`), else OK: the check of a plant without a singularity."""
    total = 0.0
    for i in range(n):
        total += x[i]
    return NON_FINITE if (total - total) != 0.0 else OK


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


# -- what the Euler plants add to the slot: no view, no step, their own parameters ------------------------


@stage
def its_own_view(x):  # noqa: ANN001, ANN201
    """An Euler plant's state is its own Euler view."""
    return x


@stage
def no_after_step(x, xe):  # noqa: ANN001, ANN201, ARG001
    """An Euler plant has no quaternion to renormalise and no view to write."""


@stage
def model_params(prm, p, phase):  # noqa: ANN001, ANN201, ARG001
    """The derivatives read the phase's :class:`~quadctl.params.ModelParams` ``prm`` itself."""
    return prm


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


# -- rigid bodies (rungs 2 and 3): the Euler view of a 13-state ---------------------------------------------

#: 2 pi, the turn the Euler view's roll and yaw are made continuous by.
TWO_PI = 2.0 * np.pi


@register_jitable
def nearest_turn(angle, previous):  # noqa: ANN001, ANN201
    """``angle`` (rad) plus the multiple of 2 pi that brings it nearest ``previous`` (rad)."""
    return angle + TWO_PI * np.floor((previous - angle) / TWO_PI + 0.5)


@register_jitable
def vehicle_view_into(x, xe, first):  # noqa: ANN001, ANN201
    """The 12-state Euler view of the 13-state x into ``xe`` (12,): position, velocity and rates copied, ZYX
    angles of the quaternion, roll and yaw continuous with xe's previous values unless ``first``."""
    for i in range(6):
        xe[i] = x[i]
    phi, theta, psi = quaternion.to_euler(x[6], x[7], x[8], x[9])
    if first:
        xe[6] = phi
        xe[8] = psi
    else:
        xe[6] = nearest_turn(phi, xe[6])
        xe[8] = nearest_turn(psi, xe[8])
    xe[7] = theta
    for i in range(3):
        xe[9 + i] = x[10 + i]


@register_jitable
def attitude_view_into(x, xe, first):  # noqa: ANN001, ANN201
    """The attitude subsystem's 6-state Euler view (phi, theta, psi, p, q, r) of the 13-state x into ``xe`` (6,),
    roll and yaw continuous as in :func:`vehicle_view_into`."""
    phi, theta, psi = quaternion.to_euler(x[6], x[7], x[8], x[9])
    if first:
        xe[0] = phi
        xe[2] = psi
    else:
        xe[0] = nearest_turn(phi, xe[0])
        xe[2] = nearest_turn(psi, xe[2])
    xe[1] = theta
    for i in range(3):
        xe[3 + i] = x[10 + i]


@stage
def vehicle_view(x):  # noqa: ANN001, ANN201
    """The 12-state Euler view of the 13-state x, in an array of its own."""
    xe = np.empty(12)
    vehicle_view_into(x, xe, True)
    return xe


@stage
def vehicle_after_step(x, xe):  # noqa: ANN001, ANN201
    """The quaternion renormalised (:func:`quadctl.plants.rigid_body.normalise`), then the view xe written."""
    rigid_body.normalise(x)
    vehicle_view_into(x, xe, False)


@stage
def attitude_view(x):  # noqa: ANN001, ANN201
    """The attitude subsystem's 6-state Euler view of the 13-state x, in an array of its own."""
    xe = np.empty(6)
    attitude_view_into(x, xe, True)
    return xe


@stage
def attitude_after_step(x, xe):  # noqa: ANN001, ANN201
    """The quaternion renormalised, then the attitude view xe written."""
    rigid_body.normalise(x)
    attitude_view_into(x, xe, False)


@register_jitable
def wrapped(angle):  # noqa: ANN001, ANN201
    """``angle`` (rad) wrapped into [-pi, pi)."""
    return angle - TWO_PI * np.floor((angle + np.pi) / TWO_PI)


@register_jitable
def body_envelope_failure(x, phi, distance2, env):  # noqa: ANN001, ANN201
    """:func:`envelope_failure` with the roll x[phi] wrapped into [-pi, pi) (a rigid body's view has a
    continuous roll: one that rolls over is judged on its tilt, not on its turns)."""
    tilt = (abs(wrapped(x[phi])) > env.max_tilt) | (abs(x[phi + 1]) > env.max_tilt)
    far = distance2 > env.max_distance2
    if tilt | far:
        return TILT if tilt else DISTANCE
    return OK


@stage
def vehicle_body_envelope(x, samples, fp):  # noqa: ANN001, ANN201
    """:func:`vehicle_envelope` of a rigid body's view (:func:`body_envelope_failure`)."""
    return body_envelope_failure(x, IPHI, samples.d2_last, fp.envelope)


@stage
def attitude_body_envelope(x, samples, fp):  # noqa: ANN001, ANN201, ARG001
    """:func:`attitude_envelope` of a rigid body's view (:func:`body_envelope_failure`)."""
    return body_envelope_failure(x, ATT_PHI, 0.0, fp.envelope)


@stage
def body_state(x):  # noqa: ANN001, ANN201
    """The state check of a rigid body (13 states): finiteness alone."""
    return finite_failure(x, 13)


@register_jitable(inline="always")
def attitude_body_derivatives(x, h, prm, out):  # noqa: ANN001, ANN201
    """dx/dt (13,) of the attitude subsystem on rung 2: position and velocity at rest, the quaternion's
    kinematics and eqs. (12)-(14) (:func:`quadctl.model.rotational_dynamics`) for the held input h."""
    for i in range(6):
        out[i] = 0.0
    out[6], out[7], out[8], out[9] = quaternion.kinematics(x[6], x[7], x[8], x[9], x[10], x[11], x[12])
    out[10], out[11], out[12] = rotational_dynamics(x[10], x[11], x[12], h.U2, h.U3, h.U4, h.omega_r, prm)


# -- rung 3: the rotors' speeds and aerodynamics ------------------------------------------------------------


@register_jitable
def rotor_input(u, prm, wind_x, wind_y, wind_z):  # noqa: ANN001, ANN201
    """The :class:`~quadctl.plants.aero.RotorInput` of the plant's input u (4,): rotor speeds sqrt(|s_i|)
    (rad/s) of s = M_bd^-1 u with the plant's b, d (``prm``), and the wind (m/s). The rotors stage makes
    u = M_bd w^2, so s_i = w_i^2 >= 0 but for rounding, where |s_i| reads as eq. (19)'s f(u) does (a rotor
    at rest gets rung 2's speed to the last bit, not a speed of sqrt(rounding) apart)."""
    s1, s2, s3, s4 = rotor_speeds_squared(u[0], u[1], u[2], u[3], prm)
    return aero.RotorInput(np.sqrt(np.abs(s1)), np.sqrt(np.abs(s2)), np.sqrt(np.abs(s3)), np.sqrt(np.abs(s4)),
                           wind_x, wind_y, wind_z)


@stage
def aero_hold(k, u, prm, wind):  # noqa: ANN001, ANN201
    """The rotor speeds of the input u (4,) held over step k, with the wind of step k (m/s)."""
    return rotor_input(u, prm, wind[k, 0], wind[k, 1], wind[k, 2])


@stage
def attitude_aero_hold(k, u, prm, wind):  # noqa: ANN001, ANN201, ARG001
    """The rotor speeds of the input u (4,) (U1 = u[0], the plant's m g) held over step k; still air."""
    return rotor_input(u, prm, 0.0, 0.0, 0.0)


@stage
def aero_params(prm, p, phase):  # noqa: ANN001, ANN201, ARG001
    """Rung 3's :class:`~quadctl.plants.aero.AeroParams` of the phase: ``p`` = (before, after the payload step)."""
    return p[0] if phase == 0 else p[1]


@register_jitable(inline="always")
def attitude_aero_derivatives(x, h, prm, out):  # noqa: ANN001, ANN201
    """dx/dt (13,) of the attitude subsystem on rung 3: rung 3's rotation (:func:`quadctl.plants.aero.body_derivatives`)
    with the body at rest (zero position and velocity derivatives, hence zero airspeed but the rotation's)."""
    aero.body_derivatives(x, h.w1, h.w2, h.w3, h.w4, h, prm, out)
    for i in range(6):
        out[i] = 0.0


def aero_pair(fp: Any) -> tuple[aero.AeroParams, aero.AeroParams]:
    """The plant stage's record of rung 3: the :class:`~quadctl.plants.aero.AeroParams` of the flight's plant
    before and after its payload step (:func:`quadctl.plants.aero.from_model_params`, its layout's geometry, with the
    flight's coefficients ``fp.aero``)."""
    c: AeroRecord = fp.aero

    def of(prm: Any) -> aero.AeroParams:
        return aero.from_model_params(prm, rotor_drag=c.rotor_drag, inflow_drag=c.inflow_drag,
                                      lift_coeff=c.lift_coeff, flap_coeff=c.flap_coeff,
                                      parasitic=(c.parasitic_x, c.parasitic_y, c.parasitic_z))

    return of(fp.plant), of(fp.plant_payload)


# -- states: the plant's of an Euler state, the Euler view of the plant's -----------------------------------


def plant_state(x0: Any, rung: int) -> np.ndarray:
    """The plant's initial state (a new float array) of the Euler state x0: the vehicle's (12,) or the attitude
    subsystem's (6,); on rungs 2 and 3 the 13-state with the unit quaternion of x0's angles (at rest for
    the attitude subsystem)."""
    x = np.array(x0, dtype=float)
    if rung == EULER:
        return x
    out = np.zeros(13)
    if x.shape == (12,):
        rigid_body.quaternion_state_into(x, out)
    else:
        out[6:10] = quaternion.from_euler(x[0], x[1], x[2])
        out[10:13] = x[3:6]
    return out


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


#: The plants of rung 1 by subsystem: the functions the loop's plant slot binds.
PLANTS: dict[str, dict[str, Callable[..., Any]]] = {
    "vehicle": {"VIEW": its_own_view, "HOLD": vehicle_hold, "PARAMS": model_params, "DERIVATIVES": derivatives_held,
                "AFTER_STEP": no_after_step, "STATE_CHECK": vehicle_state, "ENVELOPE_CHECK": vehicle_envelope},
    "attitude": {"VIEW": its_own_view, "HOLD": attitude_hold, "PARAMS": model_params,
                 "DERIVATIVES": attitude_derivatives_held, "AFTER_STEP": no_after_step, "STATE_CHECK": attitude_state,
                 "ENVELOPE_CHECK": attitude_envelope},
}

#: The plants of rungs 2 and 3 by (subsystem, rung name).
LADDER: dict[tuple[str, str], dict[str, Callable[..., Any]]] = {
    ("vehicle", "rigid_body"): {**PLANTS["vehicle"], "VIEW": vehicle_view, "DERIVATIVES": rigid_body.derivatives_held,
                                "AFTER_STEP": vehicle_after_step, "STATE_CHECK": body_state,
                                "ENVELOPE_CHECK": vehicle_body_envelope},
    ("vehicle", "aero"): {**PLANTS["vehicle"], "VIEW": vehicle_view, "HOLD": aero_hold, "PARAMS": aero_params,
                          "DERIVATIVES": aero.derivatives_held, "AFTER_STEP": vehicle_after_step,
                          "STATE_CHECK": body_state, "ENVELOPE_CHECK": vehicle_body_envelope},
    ("attitude", "rigid_body"): {**PLANTS["attitude"], "VIEW": attitude_view, "DERIVATIVES": attitude_body_derivatives,
                                 "AFTER_STEP": attitude_after_step, "STATE_CHECK": body_state,
                                 "ENVELOPE_CHECK": attitude_body_envelope},
    ("attitude", "aero"): {**PLANTS["attitude"], "VIEW": attitude_view, "HOLD": attitude_aero_hold,
                           "PARAMS": aero_params, "DERIVATIVES": attitude_aero_derivatives,
                           "AFTER_STEP": attitude_after_step, "STATE_CHECK": body_state,
                           "ENVELOPE_CHECK": attitude_body_envelope},
}

#: Which rung needs the rotors stage whatever the flight's motors (the aerodynamics act on rotor speeds).
ROTORS_ALWAYS: frozenset[int] = frozenset({AERO})

#: The metric tables by name, with the plant each serves: the functions the loop's metrics slot binds.
METRICS: dict[str, tuple[str, dict[str, Callable[..., Any]]]] = {
    "flight": ("vehicle", {"ADD_STEP": flight_step, "ADD_SAMPLE": flight_sample, "SAMPLES": flight_samples}),
    "attitude": ("attitude", {"ADD_STEP": attitude_step, "ADD_SAMPLE": attitude_sample,
                              "SAMPLES": attitude_samples}),
    "l2": ("attitude", {"ADD_STEP": l2_step, "ADD_SAMPLE": l2_sample, "SAMPLES": l2_samples}),
}

__all__ = [
    "LADDER",
    "METRICS",
    "PLANTS",
    "ROTORS_ALWAYS",
    "TWO_PI",
    "aero_hold",
    "aero_pair",
    "aero_params",
    "attitude_aero_derivatives",
    "attitude_aero_hold",
    "attitude_after_step",
    "attitude_body_derivatives",
    "attitude_body_envelope",
    "attitude_view",
    "attitude_view_into",
    "body_envelope_failure",
    "body_state",
    "finite_failure",
    "its_own_view",
    "model_params",
    "nearest_turn",
    "no_after_step",
    "plant_state",
    "rotor_input",
    "vehicle_after_step",
    "vehicle_body_envelope",
    "wrapped",
    "vehicle_view",
    "vehicle_view_into",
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
