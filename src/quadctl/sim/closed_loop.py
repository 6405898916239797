"""The complete closed loop of Section 3.2 on the 12-state model, nominal or disturbed.

Data flows one way, each stage a small compiled function of :mod:`quadctl.sim.stages`::

    trajectory -> outer loop -> attitude controller -> saturation
               -> [delay] -> [rotors] -> plant [wind, payload] -> log / metrics

* the trajectory's velocity reference is sampled on the step grid;
* the outer loop (eqs. 56-61) runs every step and gives U1 and the reference
  roll, pitch, yaw;
* the attitude controller runs every ``round(Ts / dt)`` steps (zero-order
  hold in between) on the attitude part of the measured state (phi, theta,
  psi, p, q, r), exact as in the paper unless sensor noise is set;
* u = (U1, U2, U3, U4) is saturated and drives the nonlinear model
  (eqs. 9-19), integrated with RK4 at step ``dt``, the input (and with it
  eq. 19's rotor-speed term) held over the step.

The inner loop's rate reference is a stated choice (READING-NOTES): ``"zero"``
(default, a pure attitude regulator around the moving angle reference) or
``"derivative"`` (the backward difference of the angle reference, in rad/s,
used as body-rate reference; its own backward difference is the rate-derivative
reference).

**Disturbances** (:class:`quadctl.disturbances.Disturbances`; every default
leaves the loop above bit for bit as it is), step k covering [t_k, t_k + dt),
t_k = k dt:

* *parameter uncertainty*: the plant integrates with its own
  :class:`~quadctl.params.ModelParams`, the controllers and the outer loop
  were built on the design ones;
* *wind*: V_w sampled beforehand on the grid (``wind.sample(t_grid, rng)``,
  rng from the run's seed, :func:`quadctl.disturbances.run_streams`), V_w(t_k)
  held over step k, entering the drag only;
* *payload*: from the first step with t_k >= ``payload.time`` the plant's
  mass is m + ``payload.mass`` (inertias unchanged);
* *sensor noise*: the controllers see y = x + sigma n, n standard normal:
  the outer loop sees noisy velocities at each of its calls (every step), the
  attitude controller noisy angles and rates at each of its calls; drawn from
  the run's own noise generator (a :class:`numpy.random.Generator` from the
  run's seed), the draws per step being the 3 velocities, then at controller
  calls the 3 angles and the 3 rates, each group only when its sigma > 0;
* *control delay* of D = delay / dt steps: the plant receives at step k the
  saturated command of step k - D, and for k < D the **hover command**
  (m g, 0, 0, 0) of the design model, saturated;
* *rotors*: :mod:`quadctl.actuators` (allocation with the design b, d;
  speed limits; exact first-order lag; loss of effectiveness; realisation
  with the plant's b, d), after the delay, rotors starting at the speeds of
  the hover command; skipped for the default (ideal) rotors.

**Outcome** (:mod:`quadctl.outcome`): the flight stops at the first sample
with a non-finite state, |theta| at the Euler singularity, or outside the
envelope (:class:`~quadctl.disturbances.Envelope`, by default 85 deg of tilt
and 20 m from the reference position), or at a controller call that gives no
finite command.

**One loop.** :func:`fly_loop` is the single definition of a flight: one
compiled copy per controller step function (cached on disk), called for a
single logged run (:func:`simulate_track`), for each run of a batch
(:mod:`quadctl.sim.batch`) and, through a Python step, for controllers
without a kernel. It logs into arrays of length n + 1, or of length 0 when
not logging, and accumulates every metric of
:data:`quadctl.metrics.flight.FLIGHT_METRICS` on the fly (O(1) memory).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadctl._compile import higher_order_kernel
from quadctl.controllers.base import AttitudeController
from quadctl.disturbances import Disturbances, Envelope, run_streams
from quadctl.errors import ConfigError
from quadctl.metrics.flight import DEFAULT_TRANSIENT_S, FLIGHT_METRICS, FlightSums, add_sample, add_step
from quadctl.metrics.flight import metric_windows
from quadctl.metrics.flight import zero_sample_sums, zero_step_sums
from quadctl.outcome import CONTROLLER, OK
from quadctl.outer_loop import OuterLoop, outer_step
from quadctl.params import ModelParams, Saturation
from quadctl.sim.common import Flight, RunLog, bind, check_timing, controller_steps, finish, loop_for, timed
from quadctl.sim.flight_params import (
    LOG_COLUMNS,
    FlightParams,
    Signals,
    flight_params,
    new_log,
    no_log,
    reference_signals,
    sample_wind,
)
from quadctl.actuators import motors_step
from quadctl.sim.stages import (
    advance,
    attitude_reference,
    command_is_finite,
    delay,
    envelope_failure,
    loop_state,
    measure,
    phase_plant,
    record_state,
    record_step,
    saturate,
    state_failure,
)
from quadctl.trajectories import Trajectory

@higher_order_kernel
def fly_loop(step, cparams, cstate, oparams, ostate, fp, sig, rng, x, log):  # noqa: ANN001, ANN201
    """Fly one run; returns (steps done, outcome code, sample sums, step sums).

    ``step`` the attitude controller's step with its record ``cparams`` and
    state ``cstate``; ``oparams``, ``ostate`` the outer loop's
    (:func:`quadctl.outer_loop.outer_step`); ``fp`` the
    :class:`~quadctl.sim.flight_params.FlightParams`; ``sig`` the
    :class:`~quadctl.sim.flight_params.Signals`; ``rng`` the run's noise
    generator (drawn from only with sensor noise); ``x`` (12,) the initial
    state, advanced in place (the final state on return); ``log`` a
    log (:func:`~quadctl.sim.flight_params.new_log`; length 0: none).

    Iteration k checks sample k (the state at t_k) and adds it to the
    metrics, then, if k < n, flies step k. The flight runs in two phases,
    before and after the payload step, so that each phase integrates one
    plant whose parameters the compiler keeps loop-invariant (a plant chosen
    per step costs 30 % of the flight).
    """
    st = loop_state(x, fp, log)
    xm, work, o, ref9, prev, u_att, u, u_sat, u_del, u_plant, delay_line, w_rotor, w_cmd = st[:13]
    meas, u_in, u_applied = st.meas, st.u_in, st.u_applied
    xa = meas[6:12]
    vref, pref, wind = sig
    samples = zero_sample_sums()
    steps = zero_step_sums()
    logging = log.shape[0] > 0
    noisy = fp.noise.active
    k = 0
    code = OK
    call_in = 0  # steps to the attitude controller's next call
    done = False
    for phase in range(2):  # before and after the payload step: each phase's plant is loop-invariant
        prm, k_end = phase_plant(fp, phase)
        while k < k_end:
            code = state_failure(x)
            if code == OK:
                t = k * fp.dt
                samples = add_sample(samples, t, x, vref, pref, k, fp.windows)
                code = envelope_failure(x, samples.d2_last, fp.envelope)
            done = code != OK or k == fp.n_steps
            if done:
                break
            if noisy:
                measure(x, xm, 3, fp.noise.velocity, rng)
            outer_step(t, meas, vref[k], oparams, ostate, o)
            attitude_reference(k, fp.dt, o, prev, fp.rate_mode, ref9)
            if call_in == 0:
                call_in = fp.every
                if noisy:
                    measure(x, xm, 6, fp.noise.angles, rng)
                    measure(x, xm, 9, fp.noise.rates, rng)
                step(t, xa, ref9, cparams, cstate, u_att)
                if not command_is_finite(u_att):
                    code = CONTROLLER
                    done = True
                    break
            call_in -= 1
            saturate(o, u_att, fp.lower, fp.upper, u, u_sat)
            if fp.delay_steps > 0:
                delay(k, u_sat, delay_line, u_del)
            if fp.motors.active:
                motors_step(t, u_in, fp.motors, fp.design, prm, w_rotor, w_cmd, u_plant)
            steps = add_step(steps, t, u, u_applied, o, x, fp.lower, fp.upper, fp.windows)
            if logging:
                record_step(log, k, u, u_applied, o)
            advance(k, x, u_applied, prm, fp.dt, wind, work)
            k += 1
            if logging:
                record_state(log, k, x)
        if done:
            break
    return k, code, samples, steps


#: Placeholder of :func:`_bound_loop`: the controller step, bound by :func:`quadctl.sim.common.loop_for`.
STEP: Any = None


def _bound_loop(cparams, cstate, oparams, ostate, fp, sig, rng, x, log):  # noqa: ANN001, ANN202
    """:func:`fly_loop` with the controller step ``STEP``."""
    return fly_loop(STEP, cparams, cstate, oparams, ostate, fp, sig, rng, x, log)


def loop_kernel(step: Any) -> Any:
    """:func:`fly_loop` compiled for the controller step ``step`` (once per step function; cached on disk)."""
    return loop_for(_bound_loop, step)


def fly(
    controller: AttitudeController,
    outer: OuterLoop,
    fp: FlightParams,
    signals: Signals,
    x0: np.ndarray,
    rng: np.random.Generator,
    engine: str = "auto",
    log: np.ndarray | None = None,
) -> Flight:
    """Reset ``controller`` and ``outer`` and fly one run of :func:`fly_loop` (arguments as there).

    ``engine``: ``"compiled"``, ``"python"`` or ``"auto"``
    (:func:`quadctl.sim.common.bind`). The controller's reset, the loop's
    loading (or compiling) and a Python controller's warm-up call count as
    ``setup_time_s``, the loop itself as ``sim_wall_time_s``.
    """
    setup_start = time.perf_counter()
    log = no_log() if log is None else log
    x = np.array(x0, dtype=float)
    outer.reset(fp.dt)
    with bind(controller, engine, fp.every * fp.dt) as b:
        kernel = loop_kernel(b.step)
        ostate = outer.state
        # A flight of no steps loads (or compiles) the loop without running the controller.
        kernel(b.params, b.state.copy(), outer.kernel_params, ostate.copy(), fp._replace(n_steps=0), signals, rng,
               x.copy(), no_log())
        setup = time.perf_counter() - setup_start
        result, wall = timed(lambda: kernel(b.params, b.state, outer.kernel_params, ostate, fp, signals, rng, x, log))
        return finish(b, controller, result, x, fp.dt, wall, setup, FlightSums, FLIGHT_METRICS)


@dataclass(kw_only=True)
class TrackRun(RunLog):
    """The log of one closed-loop flight (:class:`~quadctl.sim.common.RunLog`).

    ``x`` (n+1, 12) states; ``u_cmd``, ``u`` (n+1, 4) commands before
    saturation and the input the plant received (after saturation, delay
    and rotors); ``vref`` (n+1, 3) the velocity reference (m/s), ``pref``
    (n+1, 3) the reference position (m); ``att_ref`` (n+1, 3) the outer
    loop's roll, pitch, yaw reference (rad).
    """

    vref: np.ndarray
    pref: np.ndarray
    att_ref: np.ndarray


def simulate_track(
    controller: AttitudeController,
    outer: OuterLoop,
    prm: ModelParams,
    saturation: Saturation,
    trajectory: Trajectory,
    duration: float,
    dt: float,
    x0: np.ndarray | None = None,
    rate_reference: str = "zero",
    engine: str = "auto",
    disturbances: Disturbances | None = None,
    envelope: Envelope | None = None,
    seed: int = 0,
    transient_s: float = DEFAULT_TRANSIENT_S,
    event: tuple[float, float] | None = None,
) -> TrackRun:
    """Fly ``trajectory`` for ``duration`` s at step ``dt`` s from ``x0`` (default: hover at the origin).

    ``prm`` are the plant's parameters; ``controller`` and ``outer`` carry the
    design model they were built on (the allocation and hover command use
    ``outer.prm``). ``disturbances`` (default: none) as in the module
    docstring; ``envelope`` (default :class:`~quadctl.disturbances.Envelope`,
    85 deg and 20 m); ``seed`` (integer >= 0) drives the wind and the sensor
    noise; ``transient_s`` and ``event`` (start, end) are the metric windows
    (s, :mod:`quadctl.metrics.flight`).
    """
    n = check_timing(duration, dt)
    every = controller_steps(controller, dt)
    x0 = np.zeros(12) if x0 is None else np.asarray(x0, dtype=float)
    if x0.shape != (12,) or not np.all(np.isfinite(x0)):
        raise ConfigError(f"initial state must be 12 finite numbers, got {x0!r}")
    t_grid = np.arange(n + 1) * dt
    vref, pref = reference_signals(trajectory, t_grid)
    dist = Disturbances() if disturbances is None else disturbances
    wind_rng, noise_rng = run_streams(seed)
    signals = Signals(vref, pref, sample_wind(dist, t_grid, wind_rng))
    fp = flight_params(prm, outer.prm, saturation, dt, n, every, rate_reference, dist,
                       Envelope() if envelope is None else envelope, metric_windows(transient_s, event))
    log = new_log(n)
    flight = fly(controller, outer, fp, signals, x0, noise_rng, engine, log)
    reached = flight.steps
    if reached > 0:
        log[reached, 12:] = log[reached - 1, 12:]  # the inputs of the last sample repeat the one before
    end = reached + 1
    logged = {name: log[:end, cols] for name, cols in LOG_COLUMNS.items()}
    return TrackRun(
        t=t_grid[:end],
        x=logged["x"],
        u_cmd=logged["u_cmd"],
        u=logged["u"],
        vref=vref[:end],
        pref=pref[:end],
        att_ref=logged["att_ref"],
        dt=dt,
        controller_period=every * dt,
        **flight.log_fields(),
    )


__all__ = [
    "Flight",
    "TrackRun",
    "fly",
    "fly_loop",
    "loop_kernel",
    "simulate_track",
]
