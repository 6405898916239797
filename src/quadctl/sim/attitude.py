"""The attitude study's closed loop (Section 3.1): attitude controller -> saturation -> plant.

The plant is the nonlinear attitude subsystem, eqs. (12)-(17), with the
gyroscopic term at U1 = m g (eq. 19's rotor-speed term computed once per
step, the input being held), integrated by RK4 at step ``dt`` (s). The
controller runs every ``round(Ts / dt)`` steps (its sample time Ts, or every
step when it has none) and its command is held in between (zero-order hold).

One compiled loop (:func:`attitude_loop`, one copy per controller step,
cached on disk) serves every controller: its own kernel, or the Python step
that calls ``command`` and times each call (:func:`quadctl.sim.common.bind`).
The run stops at the first sample with a non-finite state, |theta| at the
Euler singularity or a tilt beyond the envelope (:class:`~quadctl.disturbances.Envelope`,
85 deg by default), or at a call that gives no finite command
(:mod:`quadctl.outcome`). Every metric of
:data:`quadctl.metrics.attitude.ATTITUDE_METRICS` is accumulated in the loop.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numba.extending import register_jitable

from quadctl._compile import higher_order_kernel
from quadctl.controllers.base import AttitudeController, KernelController
from quadctl.disturbances import Envelope
from quadctl.errors import ConfigError
from quadctl.integrate import rk4_step_inplace
from quadctl.metrics.attitude import (
    ATTITUDE_METRICS,
    AttitudeSums,
    add_attitude_sample,
    add_attitude_step,
    zero_attitude_sample_sums,
    zero_attitude_step_sums,
)
from quadctl.model import attitude_derivatives_held, attitude_hold
from quadctl.outcome import CONTROLLER, NON_FINITE, OK, SINGULARITY, THETA_LIMIT, TILT
from quadctl.params import ModelParams, Saturation
from quadctl.records import Vec3, as_floats, check_record
from quadctl.sim.common import Flight, RunLog, bind, check_timing, controller_steps, finish, loop_for, timed


class AttitudeParams(NamedTuple):
    """The constants of one attitude run: step (s), steps, steps per controller call, the plant,
    the bounds of (U2, U3, U4) (N, N, N m) and the largest tilt (rad)."""

    dt: float
    n_steps: int
    every: int
    plant: ModelParams  # type: ignore[valid-type]
    lower: Vec3
    upper: Vec3
    max_tilt: float


class AttitudeLog(NamedTuple):
    """The log of an attitude run, each of length n+1 or 0: states (6), commands (3), inputs (3)."""

    x: np.ndarray
    u_cmd: np.ndarray
    u: np.ndarray


@register_jitable
def attitude_failure(x, max_tilt):  # noqa: ANN001, ANN201
    """The outcome code of the attitude sample x (6,): non-finite, singular, beyond the tilt, or OK."""
    for i in range(6):
        if not np.isfinite(x[i]):
            return NON_FINITE
    if abs(x[1]) > THETA_LIMIT:
        return SINGULARITY
    if abs(x[0]) > max_tilt or abs(x[1]) > max_tilt:
        return TILT
    return OK


@register_jitable
def _saturate(u, ap, out):  # noqa: ANN001, ANN202
    for i in range(3):
        out[i] = min(max(u[i], ap.lower[i]), ap.upper[i])


@higher_order_kernel
def attitude_loop(step, cparams, cstate, ap, x, ref, log):  # noqa: ANN001, ANN201
    """Fly one attitude run; returns (steps done, outcome code, sample sums, step sums).

    ``ap`` an :class:`AttitudeParams`; ``x`` (6,) the initial state, advanced
    in place; ``ref`` (9,) the constant reference; ``log`` an
    :class:`AttitudeLog` (length 0: none).
    """
    work = np.empty((5, 6))
    u = np.zeros(3)
    usat = np.zeros(3)
    samples = zero_attitude_sample_sums()
    steps = zero_attitude_step_sums()
    logging = log.x.shape[0] > 0
    k = 0
    code = OK
    while True:
        if logging:
            for i in range(6):
                log.x[k, i] = x[i]
        code = attitude_failure(x, ap.max_tilt)
        if code == NON_FINITE or code == SINGULARITY:
            break
        samples = add_attitude_sample(samples, k * ap.dt, x, ref)
        if code != OK or k == ap.n_steps:
            break
        if k % ap.every == 0:
            step(k * ap.dt, x, ref, cparams, cstate, u)
            if not np.isfinite(u[0] + u[1] + u[2]):
                code = CONTROLLER
                break
            _saturate(u, ap, usat)
        steps = add_attitude_step(steps, u, usat, ap.lower, ap.upper)
        if logging:
            for i in range(3):
                log.u_cmd[k, i] = u[i]
                log.u[k, i] = usat[i]
        rk4_step_inplace(attitude_derivatives_held, x, attitude_hold(usat, ap.plant), ap.plant, ap.dt, work)
        k += 1
    return k, code, samples, steps


#: Placeholder of :func:`_bound_loop`: the controller step, bound by :func:`quadctl.sim.common.loop_for`.
STEP: Any = None


def _bound_loop(cparams, cstate, ap, x, ref, log):  # noqa: ANN001, ANN202
    """:func:`attitude_loop` with the controller step ``STEP``."""
    return attitude_loop(STEP, cparams, cstate, ap, x, ref, log)


@dataclass(kw_only=True)
class AttitudeRun(RunLog):
    """The log of one attitude run (:class:`~quadctl.sim.common.RunLog`).

    ``x`` (n+1, 6) states; ``u_cmd`` (n+1, 3) controller output (U2, U3, U4);
    ``u`` (n+1, 3) the same after saturation; ``ref`` (9,) the constant
    reference.
    """

    ref: np.ndarray


def attitude_params(
    prm: ModelParams, saturation: Saturation, dt: float, n_steps: int, every: int, envelope: Envelope
) -> AttitudeParams:
    """The :class:`AttitudeParams` of a run, checked."""
    ap = AttitudeParams(
        float(dt), int(n_steps), int(every), ModelParams(*as_floats(prm)), as_floats(saturation.lower[1:]),
        as_floats(saturation.upper[1:]), math.radians(envelope.max_tilt_deg),
    )
    check_record(ap, "attitude")
    return ap


def _vector(value: Any, size: int, what: str) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (size,) or not np.all(np.isfinite(v)):
        raise ConfigError(f"{what} must be {size} finite numbers, got {value!r}")
    return v


def _run(controller: AttitudeController, ap: AttitudeParams, x0: np.ndarray, ref: np.ndarray, engine: str,
         log: AttitudeLog) -> Flight:
    setup_start = time.perf_counter()
    x = x0.copy()
    with bind(controller, engine, ap.every * ap.dt) as b:
        kernel = loop_for(_bound_loop, b.step)
        kernel(b.params, b.state.copy(), ap._replace(n_steps=0), x.copy(), ref, _no_log())  # load or compile
        setup = time.perf_counter() - setup_start
        result, wall = timed(lambda: kernel(b.params, b.state, ap, x, ref, log))
        return finish(b, controller, result, x, ap.dt, wall, setup, AttitudeSums, ATTITUDE_METRICS)


def _no_log() -> AttitudeLog:
    return AttitudeLog(np.zeros((0, 6)), np.zeros((0, 3)), np.zeros((0, 3)))


def simulate_attitude(
    controller: AttitudeController,
    prm: ModelParams,
    saturation: Saturation,
    x0: np.ndarray,
    duration: float,
    dt: float,
    ref: np.ndarray | None = None,
    engine: str = "auto",
    envelope: Envelope | None = None,
) -> AttitudeRun:
    """Run the attitude study's loop from ``x0`` (6,) for ``duration`` s at step ``dt`` s, logged.

    ``ref`` (9,) defaults to zero (regulation, Section 3.1). ``engine`` is
    ``"compiled"``, ``"python"`` or ``"auto"`` (:func:`quadctl.sim.common.bind`);
    ``envelope`` (default :class:`~quadctl.disturbances.Envelope`) sets the tilt limit.
    """
    n = check_timing(duration, dt)
    every = controller_steps(controller, dt)
    x0 = _vector(x0, 6, "initial attitude state")
    r = np.zeros(9) if ref is None else _vector(ref, 9, "attitude reference")
    ap = attitude_params(prm, saturation, dt, n, every, Envelope() if envelope is None else envelope)
    log = AttitudeLog(np.full((n + 1, 6), np.nan), np.full((n + 1, 3), np.nan), np.full((n + 1, 3), np.nan))
    flight = _run(controller, ap, x0, r, engine, log)
    reached = flight.steps
    if reached > 0:
        log.u_cmd[reached] = log.u_cmd[reached - 1]
        log.u[reached] = log.u[reached - 1]
    end = reached + 1
    return AttitudeRun(
        t=np.arange(end) * dt,
        x=log.x[:end],
        u_cmd=log.u_cmd[:end],
        u=log.u[:end],
        ref=r,
        dt=dt,
        controller_period=every * dt,
        **flight.log_fields(),
    )


def simulate_attitude_batch(
    make: Any,
    prm: ModelParams,
    saturation: Saturation,
    x0s: Sequence[np.ndarray],
    duration: float,
    dt: float,
    engine: str = "auto",
    envelope: Envelope | None = None,
    threads: int | None = None,
) -> list[Flight]:
    """The attitude study from each initial state of ``x0s`` (each (6,)), unlogged, on ``threads`` threads.

    ``make()`` builds a fresh controller for a run (controllers carry state).
    Compiled controllers run in parallel (the loop releases the GIL); the
    results are those of :func:`simulate_attitude` for each state.
    """
    from quadctl.sim.batch import default_threads

    n = check_timing(duration, dt)
    env = Envelope() if envelope is None else envelope
    states = [_vector(x0, 6, "initial attitude state") for x0 in x0s]
    first = make()
    every = controller_steps(first, dt)
    ap = attitude_params(prm, saturation, dt, n, every, env)
    controllers = [first] + [make() for _ in states[1:]]

    def one(i: int) -> Flight:
        return _run(controllers[i], ap, states[i], np.zeros(9), engine, _no_log())

    compiled = isinstance(first, KernelController) or engine == "compiled"  # kernel() needs reset() first
    workers = (threads or default_threads()) if compiled else 1
    if workers <= 1 or len(states) <= 1:
        return [one(i) for i in range(len(states))]
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(one, range(len(states))))


def paper_initial_state() -> np.ndarray:
    """Section 3.1: roll, pitch, yaw 20 deg; p, q, r 10 rad/s."""
    return np.array([np.deg2rad(20.0)] * 3 + [10.0] * 3)


__all__ = [
    "AttitudeLog",
    "AttitudeParams",
    "AttitudeRun",
    "attitude_loop",
    "attitude_params",
    "paper_initial_state",
    "simulate_attitude",
    "simulate_attitude_batch",
]
