"""The complete closed loop of Section 3.2 on the 12-state model, nominal or disturbed.

Data flows one way, each stage swappable::

    trajectory -> outer loop -> attitude controller -> saturation
               -> [delay] -> [rotors] -> plant [wind, payload] -> log / metrics

* the trajectory's velocity reference is sampled on the step grid;
* the outer loop (eqs. 56-61) runs every step and gives U1 and the reference
  roll, pitch, yaw;
* the attitude controller runs every ``round(Ts / dt)`` steps (zero-order
  hold in between) on the attitude part of the state (phi, theta, psi, p, q,
  r), the state being known exactly as in the paper;
* u = (U1, U2, U3, U4) is saturated and drives the nonlinear model
  (eqs. 9-19), integrated with RK4 at step ``dt``.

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
  held over step k, entering the drag only (:func:`quadctl.model.wind_derivatives_into`);
* *payload*: from the first step with t_k >= ``payload.time`` the plant's
  mass is m + ``payload.mass`` (inertias unchanged);
* *sensor noise*: the controllers see y = x + sigma n, n standard normal:
  the outer loop sees noisy velocities at each of its calls (every step), the
  attitude controller noisy angles and rates at each of its calls; drawn from
  the run's own noise generator (a :class:`numpy.random.Generator` from the
  run's seed, :func:`quadctl.disturbances.run_streams`), which numba's
  compiled loop and the Python engine advance identically; the draws per step
  are the 3 velocities, then at controller calls the 3 angles and the 3
  rates, each group only when its sigma > 0. (A generator per run rather than
  numba's global ``np.random`` seeded per run: no shared state at all, and
  its ziggurat normals cost 3 ns against 24 ns for the legacy polar method,
  measured here; 9 draws per step.)
* *control delay* of D = delay / dt steps: a ring buffer of the saturated
  commands; the plant receives at step k the saturated command of step
  k - D, and for k < D the **hover command** (m g, 0, 0, 0) of the design
  model, saturated, which a vehicle hovering before t = 0 was receiving;
* *rotors*: :mod:`quadctl.actuators` (allocation with the design b, d;
  speed limits; exact first-order lag; loss of effectiveness; realisation
  with the plant's b, d), after the delay, rotors starting at the speeds of
  the hover command; skipped entirely for the default (ideal) rotors;
* *envelope* (:class:`~quadctl.disturbances.Envelope`, when given): the run
  stops at the first state with |phi| or |theta| beyond ``max_tilt_deg`` or a
  distance to the reference position beyond ``max_position_error``, besides
  the checks of every run (non-finite state, |theta| at the Euler
  singularity).

The log records the command before saturation (``u_cmd``) and the input the
plant receives (``u``: after saturation, delay and rotors).

**One loop.** :func:`run_loop` is the single definition of a flight: the
compiled kernel (:func:`loop_kernel`, one per controller step function,
cached on disk), its uncompiled ``py_func`` for the Python engine, and the
batched engine (:mod:`quadctl.sim.batch`, which calls it for many runs in
parallel) all run it. It logs into arrays of length
n + 1, or of length 0 when not logging, and accumulates the metrics of
:data:`ACC_NAMES` on the fly (O(1) memory per run).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numba.extending import register_jitable

from quadctl._compile import higher_order_kernel, kernel, specialise
from quadctl.actuators import MotorParams, motor_params, motors_step, rotor_speed_commands
from quadctl.controllers.base import AttitudeController
from quadctl.disturbances import Disturbances, Envelope, run_streams
from quadctl.errors import ConfigError
from quadctl.integrate import rk4_step_inplace
from quadctl.model import wind_derivatives_into
from quadctl.outer_loop import OuterLoop, outer_step
from quadctl.params import ModelParams, Saturation
from quadctl.saturation import saturate_into
from quadctl.sim.common import (
    FAILURES,
    STATUS_DIVERGED,
    STATUS_OK,
    RunLog,
    check_timing,
    controller_steps,
    failure_code,
    python_step,
    warm_up,
)
from quadctl.trajectories import Trajectory

RATE_REFERENCES: dict[str, int] = {"zero": 0, "derivative": 1}

#: Failure codes of :func:`run_loop`: those of :func:`quadctl.sim.common.failure_code` and the envelope's.
FAILURE_TILT = 3
FAILURE_POSITION = 4
FAILURE_REASONS: dict[int, str] = {
    **FAILURES,
    FAILURE_TILT: "tilt |phi| or |theta| beyond the envelope's max_tilt_deg",
    FAILURE_POSITION: "distance to the reference position beyond the envelope's max_position_error",
}

#: The metric accumulators of one run, in order (their units follow each name).
ACC_NAMES: tuple[str, ...] = (
    "sum_verr2_x", "sum_verr2_y", "sum_verr2_z",  # (m/s)^2, sum over samples with t_k >= transient_s
    "n_late",                                      # -, number of those samples
    "sum_dist2",                                   # m^2, sum over samples of |p - p_ref|^2
    "max_dist2",                                   # m^2, largest |p - p_ref|^2
    "sum_u2_U1", "sum_u2_U2", "sum_u2_U3", "sum_u2_U4",      # sum over steps of the applied u_i^2
    "peak_U1", "peak_U2", "peak_U3", "peak_U4",              # largest applied |u_i|
    "n_saturated",                                 # -, steps with any command outside its bounds
    "max_tilt",                                    # rad, largest |phi| or |theta| over samples
    "n_samples",                                   # -, number of samples accumulated
    "sum_atterr2",                                 # rad^2, sum over steps with t_k >= transient_s of
                                                   # |(phi, theta, psi)_ref - (phi, theta, psi)|^2
    "n_att",                                       # -, number of those steps
)
ACC_SIZE = len(ACC_NAMES)
# Indices into ACC_NAMES.
_A_VERR, _A_NLATE, _A_DIST2, _A_MAXD2, _A_U2 = 0, 3, 4, 5, 6
_A_PEAK, _A_NSAT, _A_TILT, _A_NSAMP, _A_ATT, _A_NATT = 10, 14, 15, 16, 17, 18


class LoopSetup(NamedTuple):
    """Everything :func:`run_loop` reads besides the controller, outer loop and signals.

    Build it with :func:`loop_setup`. Times in s, angles in rad, lengths in m.
    ``noisy`` False skips the noise; ``delay_steps`` = 0 the delay;
    ``max_tilt`` and ``max_position_error`` are inf without an envelope.
    """

    dt: float
    n_steps: int
    every: int
    rate_mode: int
    plant: ModelParams
    plant_payload: ModelParams
    payload_time: float
    design: ModelParams
    noisy: bool
    noise_angles: float
    noise_rates: float
    noise_velocity: float
    delay_steps: int
    motors: MotorParams
    max_tilt: float
    max_position_error: float
    transient_s: float


def loop_setup(
    plant: ModelParams,
    design: ModelParams,
    dt: float,
    n_steps: int,
    every: int,
    rate_reference: str,
    disturbances: Disturbances,
    envelope: Envelope | None,
    transient_s: float,
) -> LoopSetup:
    """The :class:`LoopSetup` of one flight; ``design`` is the model the outer loop was built on."""
    if rate_reference not in RATE_REFERENCES:
        allowed = ", ".join(RATE_REFERENCES)
        raise ConfigError(f"rate reference {rate_reference!r} is unknown; allowed: {allowed}")
    d = disturbances
    heavier = plant.mass + d.payload.mass
    if not heavier > 0.0:
        raise ConfigError(
            f"payload.mass = {d.payload.mass:g} kg leaves the vehicle of {plant.mass:g} kg with no mass"
        )
    noise = d.sensor_noise
    plant = ModelParams(*(float(v) for v in plant))
    design = ModelParams(*(float(v) for v in design))
    return LoopSetup(
        dt=float(dt),
        n_steps=int(n_steps),
        every=int(every),
        rate_mode=RATE_REFERENCES[rate_reference],
        plant=plant,
        plant_payload=plant._replace(mass=float(heavier)),
        payload_time=float(d.payload.time) if d.payload.mass != 0.0 else math.inf,
        design=design,
        noisy=bool(noise.active),
        noise_angles=float(noise.angles),
        noise_rates=float(noise.rates),
        noise_velocity=float(noise.velocity),
        delay_steps=d.delay_steps(dt),
        motors=motor_params(d.motors, dt),
        max_tilt=math.radians(envelope.max_tilt_deg) if envelope is not None else math.inf,
        max_position_error=float(envelope.max_position_error) if envelope is not None else math.inf,
        transient_s=float(transient_s),
    )


def sample_wind(disturbances: Disturbances, t_grid: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The wind (n+1, 3) in m/s on ``t_grid``, or an empty (0, 3) array without wind."""
    wind = disturbances.wind
    if wind is None:
        return np.zeros((0, 3))
    if not hasattr(wind, "sample"):
        raise ConfigError(f"disturbances.wind must be a wind model with .sample(t_grid, rng), got {wind!r}")
    return checked_wind(wind.sample(t_grid, rng), t_grid, wind)


def checked_wind(w: np.ndarray, t_grid: np.ndarray, model: Any) -> np.ndarray:
    """``w`` as a contiguous float array, if it is the finite (len(t_grid), 3) series a wind model must give."""
    w = np.ascontiguousarray(w, dtype=float)
    if w.shape != (t_grid.size, 3) or not np.all(np.isfinite(w)):
        raise ConfigError(f"wind model {type(model).__name__} must give finite ({t_grid.size}, 3) velocities")
    return w


@dataclass(kw_only=True)
class TrackRun(RunLog):
    """The log of one closed-loop flight (:class:`~quadctl.sim.common.RunLog`).

    ``x`` (n+1, 12) states; ``u_cmd`` (n+1, 4) commands (U1..U4) before
    saturation, ``u`` the input the plant received (after saturation, and
    the delay and rotor model when set); ``vref`` (n+1, 3) velocity reference
    (m/s); ``att_ref`` (n+1, 3) the outer loop's roll, pitch, yaw reference
    (rad).
    """

    vref: np.ndarray
    att_ref: np.ndarray


@kernel
def _set_reference(k, dt, o, prev_att, prev_rate, rate_mode, ref9):  # noqa: ANN001, ANN201
    """Inner-loop reference from the outer loop's output o = (U1, phi, theta, psi)."""
    for i in range(3):
        ref9[i] = o[1 + i]
    if rate_mode == 1 and k > 0:
        for i in range(3):
            rate = (o[1 + i] - prev_att[i]) / dt
            ref9[6 + i] = (rate - prev_rate[i]) / dt if k > 1 else 0.0
            ref9[3 + i] = rate
            prev_rate[i] = rate
    for i in range(3):
        prev_att[i] = o[1 + i]


@register_jitable
def _measure(x, xm, first, sigma, rng):  # noqa: ANN001, ANN202
    """xm[first:first+3] = x[first:first+3] plus white noise of standard deviation sigma (none if 0)."""
    if sigma > 0.0:
        for i in range(first, first + 3):
            xm[i] = x[i] + sigma * rng.standard_normal()
    else:
        for i in range(first, first + 3):
            xm[i] = x[i]


@higher_order_kernel
def run_loop(  # noqa: ANN201
    step, cparams, cstate, oparams, ostate, setup, rng,  # noqa: ANN001
    x, vref, pref, wind, lower, upper, acc, xs, ucmd, us, att,  # noqa: ANN001
):
    """Fly one run; returns (steps done, failure code: 0 or a key of :data:`FAILURE_REASONS`).

    ``step(t, x6, ref9, cparams, cstate, u_out)`` the attitude controller,
    ``oparams``/``ostate`` the outer loop's (:func:`quadctl.outer_loop.outer_step`),
    ``setup`` a :class:`LoopSetup`, ``rng`` the run's noise generator (a
    :class:`numpy.random.Generator`, drawn from only when ``setup.noisy``).
    ``x`` (12,) holds the initial state and is advanced in place (the final
    state on return). ``vref`` (>= n+1, 3) the
    velocity reference (m/s); ``pref`` (>= n+1, 3) the reference position (m)
    or (0, 3) for none (no position metrics or envelope); ``wind`` (>= n+1, 3)
    in m/s or (0, 3) for still air; ``lower``/``upper`` (4,) the saturation.
    ``acc`` (:data:`ACC_SIZE`,) receives the metric accumulators over the
    samples 0..steps (a non-finite last sample excluded) and the steps
    0..steps-1. Logs ``xs`` (n+1, 12), ``ucmd``, ``us`` (n+1, 4), ``att``
    (n+1, 3), or all of length 0 for no log; row n of the input logs is left
    to the caller.

    Iteration k checks and measures sample k (the state at t_k), then, if
    k < n, flies step k. The accumulators are local scalars (registers) and
    every feature that is off costs one test per step.
    """
    dt = setup.dt
    n_steps = setup.n_steps
    every = setup.every
    rate_mode = setup.rate_mode
    transient = setup.transient_s
    max_tilt = setup.max_tilt
    max_d2 = setup.max_position_error * setup.max_position_error
    payload_time = setup.payload_time
    sig_a = setup.noise_angles
    sig_r = setup.noise_rates
    sig_v = setup.noise_velocity
    noisy = setup.noisy
    n_delay = setup.delay_steps
    mp = setup.motors
    log = xs.shape[0] > 0
    has_wind = wind.shape[0] > 0
    has_pref = pref.shape[0] > 0
    work = np.empty((5, 12))
    o = np.zeros(4)
    ref9 = np.zeros(9)
    prev_att = np.zeros(3)
    prev_rate = np.zeros(3)
    uatt = np.zeros(3)
    u = np.zeros(4)
    usat = np.zeros(4)
    udel = np.zeros(4)
    uplant = np.zeros(4)
    # What the controllers measure: the state itself, or a noisy copy of it.
    xm = x.copy()
    meas = xm if noisy else x
    xa = meas[6:12]  # the attitude part, a view: the controller sees the current measurement
    # The hover command of the design model, saturated: the delay line's and the rotors' start.
    hover = np.zeros(4)
    hover[0] = setup.design.mass * setup.design.gravity
    saturate_into(hover, lower, upper, hover)
    delay_line = np.empty((max(n_delay, 1), 4))
    for j in range(n_delay):
        for i in range(4):
            delay_line[j, i] = hover[i]
    w_rotor = np.zeros(4)
    w_cmd = np.zeros(4)
    if mp.active:
        rotor_speed_commands(hover, setup.design, mp.w_min, mp.w_max, w_rotor)
    sv0 = sv1 = sv2 = n_late = sum_d2 = peak_d2 = tilt = n_samples = 0.0
    su0 = su1 = su2 = su3 = pk0 = pk1 = pk2 = pk3 = n_sat = 0.0
    s_att = n_att = 0.0
    if log:
        for i in range(12):
            xs[0, i] = x[i]
    k = 0
    code = 0
    while True:
        # --- sample k: checks and metrics
        code = failure_code(x, 7)
        if code != 0:
            break
        if k * dt >= transient:
            e0 = vref[k, 0] - x[3]
            e1 = vref[k, 1] - x[4]
            e2 = vref[k, 2] - x[5]
            sv0 += e0 * e0
            sv1 += e1 * e1
            sv2 += e2 * e2
            n_late += 1.0
        d2 = 0.0
        if has_pref:
            for i in range(3):
                e = x[i] - pref[k, i]
                d2 += e * e
            sum_d2 += d2
            peak_d2 = max(peak_d2, d2)
        tilt = max(tilt, abs(x[6]), abs(x[7]))
        n_samples += 1.0
        if abs(x[6]) > max_tilt or abs(x[7]) > max_tilt:
            code = FAILURE_TILT
            break
        if d2 > max_d2:
            code = FAILURE_POSITION
            break
        if k == n_steps:
            break
        # --- step k over [t_k, t_k + dt)
        t = k * dt
        if noisy:
            _measure(x, xm, 3, sig_v, rng)
        outer_step(t, meas, vref[k], oparams, ostate, o)
        _set_reference(k, dt, o, prev_att, prev_rate, rate_mode, ref9)
        if t >= transient:  # the inner loop's tracking: its reference over step k against sample k
            a0 = o[1] - x[6]
            a1 = o[2] - x[7]
            a2 = o[3] - x[8]
            s_att += a0 * a0 + a1 * a1 + a2 * a2
            n_att += 1.0
        if k % every == 0:
            if noisy:
                _measure(x, xm, 6, sig_a, rng)
                _measure(x, xm, 9, sig_r, rng)
            step(t, xa, ref9, cparams, cstate, uatt)
        u[0] = o[0]
        for i in range(3):
            u[1 + i] = uatt[i]
        saturate_into(u, lower, upper, usat)
        if (u[0] < lower[0] or u[0] > upper[0] or u[1] < lower[1] or u[1] > upper[1]
                or u[2] < lower[2] or u[2] > upper[2] or u[3] < lower[3] or u[3] > upper[3]):
            n_sat += 1.0
        if n_delay > 0:
            j = k % n_delay
            for i in range(4):
                udel[i] = delay_line[j, i]
                delay_line[j, i] = usat[i]
        else:
            for i in range(4):
                udel[i] = usat[i]
        plant = setup.plant_payload if t >= payload_time else setup.plant
        if mp.active:
            motors_step(t, udel, mp, setup.design, plant, w_rotor, w_cmd, uplant)
        else:
            for i in range(4):
                uplant[i] = udel[i]
        su0 += uplant[0] * uplant[0]
        su1 += uplant[1] * uplant[1]
        su2 += uplant[2] * uplant[2]
        su3 += uplant[3] * uplant[3]
        pk0 = max(pk0, abs(uplant[0]))
        pk1 = max(pk1, abs(uplant[1]))
        pk2 = max(pk2, abs(uplant[2]))
        pk3 = max(pk3, abs(uplant[3]))
        if log:
            for i in range(4):  # element loops: no array views in the hot loop
                ucmd[k, i] = u[i]
                us[k, i] = uplant[i]
            for i in range(3):
                att[k, i] = o[1 + i]
        if has_wind:
            air = (plant, (wind[k, 0], wind[k, 1], wind[k, 2]))
        else:
            air = (plant, (0.0, 0.0, 0.0))
        rk4_step_inplace(wind_derivatives_into, x, uplant, air, dt, work)
        k += 1
        if log:
            for i in range(12):
                xs[k, i] = x[i]
    acc[_A_VERR] = sv0
    acc[_A_VERR + 1] = sv1
    acc[_A_VERR + 2] = sv2
    acc[_A_NLATE] = n_late
    acc[_A_DIST2] = sum_d2
    acc[_A_MAXD2] = peak_d2
    acc[_A_U2] = su0
    acc[_A_U2 + 1] = su1
    acc[_A_U2 + 2] = su2
    acc[_A_U2 + 3] = su3
    acc[_A_PEAK] = pk0
    acc[_A_PEAK + 1] = pk1
    acc[_A_PEAK + 2] = pk2
    acc[_A_PEAK + 3] = pk3
    acc[_A_NSAT] = n_sat
    acc[_A_TILT] = tilt
    acc[_A_NSAMP] = n_samples
    acc[_A_ATT] = s_att
    acc[_A_NATT] = n_att
    return k, code


@dataclass
class Flight:
    """The outcome of one :func:`run_loop` call: steps done, failure code, final state, metric accumulators.

    ``compute_time_s`` holds the wall time of each controller call (Python
    engine only); ``wall_time_s`` the loop's wall time (s).
    """

    steps: int
    code: int
    x: np.ndarray
    acc: np.ndarray
    compute_time_s: np.ndarray
    wall_time_s: float


def no_log() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The length-0 log arrays (states, commands, inputs, attitude reference) of a run that does not log."""
    return np.zeros((0, 12)), np.zeros((0, 4)), np.zeros((0, 4)), np.zeros((0, 3))


#: Placeholder of :func:`_bound_loop`: the controller step, bound by :func:`loop_kernel`.
STEP: Any = None


def _bound_loop(  # noqa: ANN202
    cparams, cstate, oparams, ostate, setup, rng, x, vref, pref, wind, lower, upper, acc, xs, ucmd, us, att,  # noqa: ANN001
):
    """:func:`run_loop` with the controller step ``STEP``."""
    return run_loop(
        STEP, cparams, cstate, oparams, ostate, setup, rng, x, vref, pref, wind, lower, upper, acc, xs, ucmd, us, att
    )


def loop_kernel(step: Any) -> Any:
    """:func:`run_loop` compiled for the controller step ``step``: ``loop_kernel(step)(*args) == run_loop(step, *args)``.

    Compiled once per step function and cached on disk (numba does not
    cache a function that takes another as an argument).
    """
    return specialise(_bound_loop, STEP=step)


def fly(
    controller: AttitudeController,
    outer: OuterLoop,
    setup: LoopSetup,
    x0: np.ndarray,
    vref: np.ndarray,
    pref: np.ndarray,
    wind: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    rng: np.random.Generator,
    engine: str = "auto",
    logs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> Flight:
    """Reset ``controller`` and ``outer`` and fly one run of :func:`run_loop` (arrays as documented there).

    ``engine``: ``"compiled"`` (the controller's kernel), ``"python"`` (the
    loop's py_func calling ``controller.command``, timed per call) or
    ``"auto"`` (compiled when the controller has a kernel).
    """
    if engine not in ("auto", "compiled", "python"):
        raise ConfigError(f"engine {engine!r} is unknown; allowed: auto, compiled, python")
    period = setup.every * setup.dt
    controller.reset(period)
    outer.reset(setup.dt)
    kern = controller.kernel() if engine != "python" else None
    if engine == "compiled" and kern is None:
        raise ConfigError(f"controller {controller.name!r} has no compiled kernel; use engine='python'")
    logs = no_log() if logs is None else logs
    x = np.array(x0, dtype=float)
    acc = np.zeros(ACC_SIZE)
    times = np.zeros(0)
    start = time.perf_counter()
    if kern is not None:
        steps, code = loop_kernel(kern.step)(
            kern.params, kern.state, outer.kernel_params, outer.state, setup, rng,
            x, vref, pref, wind, lower, upper, acc, *logs,
        )
    else:
        warm_up(controller, x[6:12], np.zeros(9), period)
        step, calls = python_step(controller)
        start = time.perf_counter()
        steps, code = run_loop.py_func(
            step, (), np.zeros(0), outer.kernel_params, outer.state, setup, rng,
            x, vref, pref, wind, lower, upper, acc, *logs,
        )
        times = np.array(calls)
    return Flight(steps, code, x, acc, times, time.perf_counter() - start)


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
) -> TrackRun:
    """Fly ``trajectory`` for ``duration`` s at step ``dt`` s from ``x0`` (default: hover at the origin).

    ``prm`` are the plant's parameters; ``controller`` and ``outer`` carry the
    design model they were built on (the allocation and hover command use
    ``outer.prm``). ``disturbances`` (default: none) and ``envelope`` (default:
    none, only the divergence checks) as in the module docstring; ``seed``
    (integer >= 0) drives the wind and the sensor noise.
    """
    n = check_timing(duration, dt)
    every = controller_steps(controller, dt)
    x0 = np.zeros(12) if x0 is None else np.asarray(x0, dtype=float)
    if x0.shape != (12,) or not np.all(np.isfinite(x0)):
        raise ConfigError(f"initial state must be 12 finite numbers, got {x0!r}")
    t_grid = np.arange(n + 1) * dt
    vref = np.ascontiguousarray(trajectory.velocity(t_grid), dtype=float)
    if vref.shape != (n + 1, 3) or not np.all(np.isfinite(vref)):
        raise ConfigError(f"trajectory {trajectory.name!r} must give finite (n, 3) velocities")
    dist = Disturbances() if disturbances is None else disturbances
    wind_rng, noise_rng = run_streams(seed)
    wind = sample_wind(dist, t_grid, wind_rng)
    pref = np.zeros((0, 3))
    if envelope is not None:
        pref = np.ascontiguousarray(trajectory.position(t_grid), dtype=float)
    # no metrics are read from a logged run's accumulators, hence no transient (0 s)
    setup = loop_setup(prm, outer.prm, dt, n, every, rate_reference, dist, envelope, 0.0)
    lower, upper = saturation.arrays()
    xs = np.full((n + 1, 12), np.nan)
    ucmd = np.full((n + 1, 4), np.nan)
    us = np.full((n + 1, 4), np.nan)
    att = np.full((n + 1, 3), np.nan)
    logs = (xs, ucmd, us, att)
    flight = fly(controller, outer, setup, x0, vref, pref, wind, lower, upper, noise_rng, engine, logs)
    reached, code = flight.steps, flight.code
    if reached > 0:
        for arr in (ucmd, us, att):
            arr[reached] = arr[reached - 1]
    end = reached + 1
    return TrackRun(
        t=t_grid[:end],
        x=xs[:end],
        u_cmd=ucmd[:end],
        u=us[:end],
        vref=vref[:end],
        att_ref=att[:end],
        dt=dt,
        controller_period=every * dt,
        status=STATUS_OK if code == 0 else STATUS_DIVERGED,
        reason="" if code == 0 else failure_reason(code, reached * dt),
        compute_time_s=flight.compute_time_s,
        wall_time_s=flight.wall_time_s,
    )


def failure_reason(code: int, t: float) -> str:
    """The message of failure ``code`` at time t (s)."""
    return f"{FAILURE_REASONS[code]} at t = {t:.4f} s"


__all__ = [
    "ACC_NAMES",
    "ACC_SIZE",
    "FAILURE_POSITION",
    "FAILURE_REASONS",
    "FAILURE_TILT",
    "Flight",
    "LoopSetup",
    "RATE_REFERENCES",
    "TrackRun",
    "checked_wind",
    "failure_reason",
    "fly",
    "loop_kernel",
    "loop_setup",
    "no_log",
    "run_loop",
    "sample_wind",
    "simulate_track",
]
