"""The tracking environment's plant: the closed loop of Section 3.2 below the outer loop, one period per call.

The stages of :func:`quadctl.sim.closed_loop.fly_loop` (:mod:`quadctl.sim.stages`), with
the policy's action in place of the outer loop's output, over the substeps k of one
control period (t_k = k dt, k counted from the episode's start)::

    action -> [attitude controller] -> saturation -> [delay] -> [rotors] -> plant [wind, payload] -> checks

* attitude mode: the action gives o = (U1, phi_ref, theta_ref, psi_ref), held over the
  period; the attitude controller runs every ``fp.every`` steps on the measured attitude
  (its reference the angles of o, rate references zero), its command held in between;
* inputs mode: the action gives (U1, U2, U3, U4) directly, held over the period;
* then as in the closed loop: saturation, control delay, rotors, one RK4 step of eqs.
  (9)-(19) with the wind of step k and the plant of the payload phase; the checks of the
  new sample (non-finite, Euler singularity, envelope: :mod:`quadctl.outcome`) and the
  flight metrics' accumulators (:data:`quadctl.metrics.flight.FLIGHT_METRICS`), carried
  from call to call, so that an episode's metrics are those a flight of the closed loop
  reports.

Sensor noise reaches the attitude controller at its calls (angles, then rates, from the
episode's noise generator); the policy's own measurement is the environment's
observation. One compiled copy per attitude-controller step (cached on disk).
"""

from __future__ import annotations

from typing import Any

from numba.extending import register_jitable

from quadctl._compile import higher_order_kernel, specialise
from quadctl.actuators import motors_step
from quadctl.metrics.flight import add_sample, add_step
from quadctl.outcome import CONTROLLER, OK
from quadctl.sim.stages import advance, command_is_finite, delay, envelope_failure, measure, saturate, state_failure


@register_jitable
def hold_action(st, action, inputs):  # noqa: ANN001, ANN201
    """The period's action into the loop state: o = (U1, angle references) and the references, or, in
    inputs mode, the attitude inputs (U2, U3, U4) themselves with o's angles zero."""
    o = st.o
    for i in range(4):
        o[i] = action[i]
    if inputs:
        for i in range(3):
            st.u_att[i] = action[1 + i]
            o[1 + i] = 0.0
    else:
        for i in range(3):
            st.ref9[i] = action[1 + i]


@register_jitable
def actuate(k, t, fp, st, u_in, prm):  # noqa: ANN001, ANN201
    """Step k's command to the plant's inputs: saturation, then the control delay and the rotors if active."""
    saturate(st.o, st.u_att, fp.lower, fp.upper, st.u, st.u_sat)
    if fp.delay_steps > 0:
        delay(k, st.u_sat, st.delay_line, st.u_del)
    if fp.motors.active:
        motors_step(t, u_in, fp.motors, fp.design, prm, st.w_rotor, st.w_cmd, st.u_plant)


@higher_order_kernel
def track_period(step, cparams, cstate, fp, sig, rng, x, st, k, call_in, action, inputs, substeps, samples, steps):  # noqa: ANN001, ANN201, E501
    """Fly ``substeps`` steps from step k; returns (k, call_in, outcome code, sample sums, step sums).

    ``step``, ``cparams``, ``cstate`` the attitude controller; ``fp`` the flight's
    :class:`~quadctl.sim.flight_params.FlightParams`; ``sig`` its
    :class:`~quadctl.sim.flight_params.Signals`; ``rng`` the noise generator; ``x`` (12,)
    the state and ``st`` the :class:`~quadctl.sim.stages.LoopState`, both updated in place;
    ``call_in`` the steps to the controller's next call; ``action`` (4,) the period's
    command in physical units (module docstring), ``inputs`` True for inputs mode.
    """
    vref, pref, wind = sig
    noisy = fp.noise.active
    meas = st.xm if noisy else x
    xa = meas[6:12]
    delayed = fp.delay_steps > 0
    u_in = st.u_del if delayed else st.u_sat
    u_applied = st.u_plant if fp.motors.active else u_in
    o = st.o
    hold_action(st, action, inputs)
    code = OK
    for _ in range(substeps):
        prm = fp.plant if k < fp.payload_step else fp.plant_payload
        t = k * fp.dt
        if not inputs:
            if call_in == 0:
                call_in = fp.every
                if noisy:
                    measure(x, st.xm, 6, fp.noise.angles, rng)
                    measure(x, st.xm, 9, fp.noise.rates, rng)
                step(t, xa, st.ref9, cparams, cstate, st.u_att)
                if not command_is_finite(st.u_att):
                    code = CONTROLLER
                    break
            call_in -= 1
        actuate(k, t, fp, st, u_in, prm)
        steps = add_step(steps, t, st.u, u_applied, o, x, fp.lower, fp.upper, fp.windows)
        advance(k, x, u_applied, prm, fp.dt, wind, st.work)
        k += 1
        code = state_failure(x)
        if code != OK:
            break
        samples = add_sample(samples, k * fp.dt, x, vref, pref, k, fp.windows)
        code = envelope_failure(x, samples.d2_last, fp.envelope)
        if code != OK:
            break
    return k, call_in, code, samples, steps


#: Placeholder of :func:`_bound_period`: the controller step, bound by :func:`quadctl._compile.specialise`.
STEP: Any = None


def _bound_period(cparams, cstate, fp, sig, rng, x, st, k, call_in, action, inputs, substeps, samples, steps):  # noqa: ANN001, ANN202, E501
    """:func:`track_period` with the controller step ``STEP``."""
    return track_period(STEP, cparams, cstate, fp, sig, rng, x, st, k, call_in, action, inputs, substeps, samples,
                        steps)


def period_kernel(step: Any) -> Any:
    """:func:`track_period` compiled for the attitude controller's step ``step`` (cached on disk)."""
    return specialise(_bound_period, STEP=step)


__all__ = ["period_kernel", "track_period"]

