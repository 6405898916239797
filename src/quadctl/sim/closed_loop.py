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
* *IMU and estimator* (``disturbances.imu``, :mod:`quadctl.sensors`): the attitude controller
  sees a Mahony filter's estimated angles and the gyroscope's rates less the estimated bias, the
  outer loop the true velocity; the estimator's error joins the metrics
  (:data:`~quadctl.metrics.estimation.ESTIMATOR_METRICS`), its estimate the log;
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

**Plant ladder.** ``plant_model`` (:mod:`quadctl.plants.ladder`) flies the same loop on a rung
beyond the 12-state model: a quaternion rigid body with the same forces, or that body on its rotor
speeds with rotor aerodynamics. Everything above reads the plant's 12-state Euler view
(:mod:`quadctl.sim.plants`), so the log and the metrics are the same on every rung.

**One loop.** A flight is :func:`quadctl.sim.pipeline.fly_steps` built for the
vehicle plant and the outer loop, with the stages of its disturbances chosen once
(:func:`quadctl.sim.pipeline.build`; one compiled copy per controller step and
combination of stages, cached on disk): the loop of a single logged run
(:func:`simulate_track`), of each run of a batch (:mod:`quadctl.sim.batch`) and,
through a Python step, of controllers without a kernel. It logs into an array of
n + 1 rows (or a one-row sink), and accumulates every metric of
:data:`quadctl.metrics.flight.FLIGHT_METRICS` on the fly (O(1) memory).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from quadctl._compile import loaded
from quadctl.controllers.base import AttitudeController
from quadctl.disturbances import IDLE_STREAM, Disturbances, Envelope, check_seed, run_streams
from quadctl.errors import ConfigError
from quadctl.metrics.estimation import ESTIMATOR_METRICS
from quadctl.metrics.flight import (
    DEFAULT_TRANSIENT_S,
    FLIGHT_METRICS,
    FlightSums,
    metric_windows,
    zero_sample_sums,
    zero_step_sums,
)
from quadctl.outer_loop import ReferenceLoop
from quadctl.params import ModelParams, Saturation
from quadctl.plants.ladder import EULER_PLANT, PlantModel
from quadctl.sensors.stage import ESTIMATE_COLUMNS, ESTIMATE_WIDTH
from quadctl.sim.common import Flight, RunLog, bind, check_timing, controller_steps, finish, timed
from quadctl.sim.flight_params import (
    LOG_COLUMNS,
    LOG_WIDTH,
    NO_FLAT,
    FlightParams,
    Signals,
    flat_reference,
    flight_params,
    grid_reference,
    new_log,
    no_log,
    sample_wind,
)
from quadctl.sim.pipeline import Loop, Setup, build
from quadctl.sim.plants import plant_state
from quadctl.sim.stages import LoopState, loop_state
from quadctl.trajectories import Trajectory

#: The defaults of a flight's options, built once (config sections validate on construction).
NO_DISTURBANCES = Disturbances()
DEFAULT_ENVELOPE = Envelope()


def flight_loop(step: object, fp: FlightParams, disturbances: Disturbances | None = None,
                reference: str = "outer_loop") -> Loop:
    """The loop of a flight of the closed loop with the controller step ``step``, built for ``fp``, its
    attitude reference from ``reference`` (the outer loop's kind: :data:`~quadctl.sim.pipeline.REFERENCE_KINDS`)."""
    return build(Setup("vehicle", reference, step, fp, disturbances or NO_DISTURBANCES))  # type: ignore[arg-type]


def fly(
    controller: AttitudeController,
    outer: ReferenceLoop,
    fp: FlightParams,
    signals: Signals,
    x0: np.ndarray,
    rng: np.random.Generator,
    engine: str = "auto",
    log: np.ndarray | None = None,
    disturbances: Disturbances | None = None,
) -> Flight:
    """Reset ``controller`` and ``outer`` and fly one run of the closed loop (:mod:`quadctl.sim.pipeline`).

    ``fp`` the :class:`~quadctl.sim.flight_params.FlightParams`; ``signals`` the
    :class:`~quadctl.sim.flight_params.Signals`; ``x0`` (12,) the initial state; ``rng`` the
    noise generator (drawn from only with sensor noise); ``log`` a log
    (:func:`~quadctl.sim.flight_params.new_log`; None: a sink); ``disturbances`` the
    configuration ``fp`` was built from (for the stages that read it; default: none).
    ``engine``: ``"compiled"``, ``"python"`` or ``"auto"`` (:func:`quadctl.sim.common.bind`). On a
    rigid-body rung (``fp.rung``) the plant starts from the 13-state of ``x0``
    (:func:`quadctl.sim.plants.plant_state`), the flight's ``x`` is the plant's state.
    The controller's reset, the loop's loading (or compiling) and a Python controller's
    warm-up call count as ``setup_time_s``, the loop itself as ``sim_wall_time_s``.
    """
    setup_start = time.perf_counter()
    log = no_log() if log is None else log
    x = plant_state(x0, fp.rung)
    outer.reset(fp.dt)
    with bind(controller, engine, fp.every * fp.dt) as b:
        loop = flight_loop(b.step, fp, disturbances, outer.reference)
        ostate = outer.state

        def run(xs: np.ndarray, k_end: int, cstate: np.ndarray, os: np.ndarray, lg: np.ndarray,
                st: LoopState) -> tuple:
            return loop.kernel(b.params, cstate, outer.kernel_params, os, fp, loop.params, signals, rng, xs,
                               st, lg, 0, k_end, 0, zero_sample_sums(), zero_step_sums())

        if not loaded(loop.kernel):  # load (or compile) the loop with a flight of no steps: setup
            run(x.copy(), 0, b.state.copy(), ostate.copy(), log[:1].copy(), loop_state(fp))
        setup = time.perf_counter() - setup_start
        st = loop_state(fp)
        result, wall = timed(lambda: run(x, fp.n_steps, b.state, ostate, log, st))
        flight = finish(b, controller, result, x, fp.dt, wall, setup, FlightSums, FLIGHT_METRICS)
    if disturbances is not None and disturbances.imu is not None:
        flight.metrics.update(ESTIMATOR_METRICS.compute(st.sensed))
    return flight


@dataclass(kw_only=True)
class TrackRun(RunLog):
    """The log of one closed-loop flight (:class:`~quadctl.sim.common.RunLog`).

    ``x`` (n+1, 12) states; ``u_cmd``, ``u`` (n+1, 4) commands before
    saturation and the input the plant received (after saturation, delay
    and rotors); ``vref`` (n+1, 3) the velocity reference (m/s), ``pref``
    (n+1, 3) the reference position (m), both read-only (shared with the
    other flights of the trajectory on the same grid:
    :func:`~quadctl.sim.flight_params.grid_reference`); ``att_ref`` (n+1, 3)
    the outer loop's roll, pitch, yaw reference (rad); ``estimate`` a flight with an IMU's estimate
    (:data:`~quadctl.sensors.stage.ESTIMATE_COLUMNS`: ``x_hat`` (n+1, 6) the estimated angles and the
    rates the controller saw, ``gyro_bias_hat`` and ``gyro_bias`` (n+1, 3) the bias estimate and the true
    gyro bias, rad/s), None without one.
    """

    vref: np.ndarray
    pref: np.ndarray
    att_ref: np.ndarray
    estimate: dict[str, np.ndarray] | None = None


def simulate_track(
    controller: AttitudeController,
    outer: ReferenceLoop,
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
    plant_model: PlantModel | None = None,
) -> TrackRun:
    """Fly ``trajectory`` for ``duration`` s at step ``dt`` s from ``x0`` (default: hover at the origin).

    ``prm`` are the plant's parameters; ``controller`` and ``outer`` carry the
    design model they were built on (the allocation and hover command use
    ``outer.prm``). ``disturbances`` (default: none) as in the module
    docstring; ``envelope`` (default :class:`~quadctl.disturbances.Envelope`,
    85 deg and 20 m); ``seed`` (integer >= 0) drives the wind and the sensor
    noise; ``transient_s`` and ``event`` (start, end) are the metric windows
    (s, :mod:`quadctl.metrics.flight`); ``plant_model`` the rung of the plant
    ladder flown (:class:`~quadctl.plants.ladder.PlantModel`; default the paper's
    Euler model): the log's ``x`` is the 12-state Euler vector on every rung,
    the run's ``plant_state`` the plant's own final state.
    """
    n = check_timing(duration, dt)
    every = controller_steps(controller, dt)
    x0 = np.zeros(12) if x0 is None else np.asarray(x0, dtype=float)
    if x0.shape != (12,) or not np.all(np.isfinite(x0)):
        raise ConfigError(f"initial state must be 12 finite numbers, got {x0!r}")
    vref, pref = grid_reference(trajectory, dt, n)
    dist = NO_DISTURBANCES if disturbances is None else disturbances
    fp = flight_params(prm, outer.prm, saturation, dt, n, every, rate_reference, dist,
                       DEFAULT_ENVELOPE if envelope is None else envelope, metric_windows(transient_s, event),
                       EULER_PLANT if plant_model is None else plant_model)
    if dist.wind is None and not fp.noise.active and dist.imu is None:  # a flight that draws nothing
        check_seed(seed)
        wind_rng = noise_rng = IDLE_STREAM
    else:
        wind_rng, noise_rng = run_streams(seed)
    t_grid = np.arange(n + 1) * dt
    flat = flat_reference(trajectory, dt, n) if outer.reference == "se3" else NO_FLAT
    signals = Signals(vref, pref, sample_wind(dist, t_grid, wind_rng), flat)
    log = new_log(n, ESTIMATE_WIDTH if dist.imu is not None else 0)
    flight = fly(controller, outer, fp, signals, x0, noise_rng, engine, log, dist)
    reached = flight.steps
    # The inputs of the last sample repeat the one before (none for a flight that ended at its start).
    log[reached, 12:] = log[reached - 1, 12:] if reached > 0 else np.nan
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
        estimate=None if dist.imu is None else {name: log[:end, LOG_WIDTH + cols.start:LOG_WIDTH + cols.stop]
                                                for name, cols in ESTIMATE_COLUMNS.items()},
        dt=dt,
        controller_period=every * dt,
        **flight.log_fields(),
    )


__all__ = [
    "Flight",
    "TrackRun",
    "flight_loop",
    "fly",
    "simulate_track",
]
