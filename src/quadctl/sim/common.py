"""Pieces shared by the closed-loop simulators: timing checks, divergence, the Python engine.

A simulator's loop is one compiled function over a controller step
``step(t, x, ref, params, state, u_out)``. The ``"python"`` engine runs the
same loop uncompiled (its ``py_func``) with :func:`python_step`, a step that
calls any :class:`~quadctl.controllers.base.AttitudeController` and times each
call; so both engines share one definition of the loop.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from quadctl._compile import kernel
from quadctl.controllers.base import AttitudeController
from quadctl.errors import ConfigError

#: |theta| beyond which the Euler-angle model is taken as singular (rad).
THETA_LIMIT = 0.5 * np.pi - 1e-3

STATUS_OK = "ok"
STATUS_DIVERGED = "diverged"


@dataclass(kw_only=True)
class RunLog:
    """What the log of every simulated run holds; arrays share the time axis ``t`` (s).

    ``x`` the states; ``u_cmd`` the commands held over [t_k, t_k+1) before
    saturation, ``u`` the input the plant received; the last input row
    repeats the one before. ``dt`` the simulation step and
    ``controller_period`` the attitude controller's (s). ``status`` is
    ``"ok"`` or a failure with a ``reason`` naming it and its time; a failed
    run keeps everything up to the failure. ``compute_time_s`` holds the
    wall time of each controller call (Python engine only), ``wall_time_s``
    that of the whole loop.
    """

    t: np.ndarray
    x: np.ndarray
    u_cmd: np.ndarray
    u: np.ndarray
    dt: float
    controller_period: float
    status: str = STATUS_OK
    reason: str = ""
    compute_time_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    wall_time_s: float = 0.0


def controller_steps(controller: AttitudeController, dt: float) -> int:
    """Simulation steps per controller call; its sample time must be a multiple of dt."""
    ts = controller.sample_time
    if ts is None:
        return 1
    if dt > ts * (1 + 1e-9):
        raise ConfigError(
            f"simulation step dt = {dt:g} s is larger than the {controller.name} sample time Ts = {ts:g} s; "
            f"use dt <= {ts:g} s"
        )
    every = int(round(ts / dt))
    if abs(every * dt - ts) > 1e-9 * ts:
        raise ConfigError(f"the {controller.name} sample time Ts = {ts:g} s is not a multiple of dt = {dt:g} s")
    return every


def check_timing(duration: float, dt: float) -> int:
    """Validate the horizon and step (s); the number of steps."""
    for name, v in (("duration", duration), ("dt", dt)):
        if not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
            raise ConfigError(f"{name} must be a finite number of seconds > 0, got {v!r}")
    if dt > duration:
        raise ConfigError(f"dt = {dt:g} s must not exceed duration = {duration:g} s")
    return int(round(duration / dt))


@kernel
def failure_code(x, i_theta):  # noqa: ANN001, ANN201
    """0 if the state x is valid, 1 if non-finite, 2 if x[i_theta] is at the Euler singularity."""
    for i in range(x.shape[0]):
        if not np.isfinite(x[i]):
            return 1
    if abs(x[i_theta]) > THETA_LIMIT:
        return 2
    return 0


#: The message of each non-zero :func:`failure_code`.
FAILURES = {1: "non-finite state", 2: "pitch at the Euler-angle singularity (|theta| -> 90 deg)"}


def python_step(controller: AttitudeController) -> tuple[Callable[..., None], list[float]]:
    """A loop step that calls ``controller.command`` and records its wall time per call (s)."""
    times: list[float] = []
    clock = time.perf_counter

    def step(t, x, ref, params, state, u_out):  # noqa: ANN001, ANN202, ARG001
        t0 = clock()
        u = controller.command(t, x.copy(), ref.copy())
        times.append(clock() - t0)
        u = np.asarray(u, dtype=float)
        if u.shape != (3,):
            raise ConfigError(f"controller {controller.name!r} returned shape {u.shape}, expected (3,)")
        u_out[:] = u

    return step, times


def warm_up(controller: AttitudeController, x: np.ndarray, ref: np.ndarray, period: float) -> None:
    """Call the controller once and reset it, so that one-off costs (numba compiling
    the step for Python calls) do not enter the per-call compute times. The first
    timed call is still a cold start of the controller's own algorithm."""
    controller.command(0.0, x.copy(), ref.copy())
    controller.reset(period)




__all__ = [
    "FAILURES",
    "STATUS_DIVERGED",
    "STATUS_OK",
    "RunLog",
    "THETA_LIMIT",
    "check_timing",
    "controller_steps",
    "failure_code",
    "python_step",
    "warm_up",
]
