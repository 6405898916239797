"""Pieces shared by the simulators: timing checks, the controller's binding to a loop, the run log.

A simulator's loop is one compiled function around a controller step
``step(t, x, ref, params, state, u_out)`` (:mod:`quadctl.controllers.base`).
:func:`bind` gives the step of a controller for an engine:

* ``"compiled"``: the controller's own compiled kernel;
* ``"python"``: :func:`quadctl.sim.python_step.python_step`, which calls
  ``controller.command`` from the compiled loop and times each call;
* ``"auto"``: compiled when the controller has a kernel, else python.

Both run the same loop, so they agree bit for bit (tested). A controller that
raises when it is reset (anything but :class:`~quadctl.errors.QuadctlError`,
which refuses its configuration) is bound with its fault through the Python
step, so that its flight fails at its first call (cause ``controller_failure``,
:mod:`quadctl.sim.python_step`) in every path.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadctl.controllers.base import AttitudeController, ControllerKernel
from quadctl.errors import ConfigError, QuadctlError
from quadctl.integrate import MAX_STEPS
from quadctl.metrics.table import MetricTable, json_metrics
from quadctl.metrics.timing import compute_time_stats
from quadctl.outcome import CONTROLLER, Outcome, outcome
from quadctl.sim.python_step import PythonCaller, calling, python_step

ENGINES: tuple[str, ...] = ("auto", "compiled", "python")



def check_timing(duration: float, dt: float) -> int:
    """Validate the horizon and step (s); the number of steps."""
    for name, v in (("duration", duration), ("dt", dt)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
            raise ConfigError(f"{name} must be a finite number of seconds > 0, got {v!r}")
    if dt > duration:
        raise ConfigError(f"dt = {dt:g} s must not exceed duration = {duration:g} s")
    n = int(round(duration / dt))
    if n > MAX_STEPS:
        raise ConfigError(
            f"duration / dt = {duration:g} s / {dt:g} s is {n:.3g} steps; at most {MAX_STEPS:.3g} per run"
        )
    return n


def controller_steps(controller: AttitudeController, dt: float) -> int:
    """Simulation steps per controller call; its sample time must be a multiple of dt.

    A sample time set by a config field (``pid.sample_time``,
    :meth:`~quadctl.controllers.base.AttitudeController.sample_time_setting`) is refused naming it.
    """
    ts = controller.sample_time
    if ts is None:
        return 1
    setting = controller.sample_time_setting()
    if setting:
        every = int(round(ts / dt))
        if every < 1 or abs(every * dt - ts) > 1e-9 * ts:
            small = "smaller than" if ts < dt else "not a multiple of"
            raise ConfigError(
                f"{setting} = {ts:g} s is {small} the simulation step dt = {dt:g} s; allowed: 0 (every step) or "
                f"a multiple of dt ({dt:g}, {2 * dt:g}, {3 * dt:g}, ... s)"
            )
        return every
    if dt > ts * (1 + 1e-9):
        raise ConfigError(
            f"simulation step dt = {dt:g} s is larger than the {controller.name} sample time Ts = {ts:g} s; "
            f"use dt <= {ts:g} s"
        )
    every = int(round(ts / dt))
    if abs(every * dt - ts) > 1e-9 * ts:
        raise ConfigError(f"the {controller.name} sample time Ts = {ts:g} s is not a multiple of dt = {dt:g} s")
    return every


@dataclass
class Binding:
    """A controller bound to a loop: its step, parameter record and state; ``caller`` for a Python step."""

    step: Callable[..., None]
    params: Any
    state: np.ndarray
    caller: PythonCaller | None


@contextmanager
def bind(controller: AttitudeController, engine: str, period: float) -> Iterator[Binding]:
    """Reset ``controller`` for calls every ``period`` s and bind it for ``engine`` (see the module docstring).

    With the Python step the controller is called once and reset again first,
    so that one-off costs (numba compiling what the controller calls from
    Python) do not enter its per-call compute times. A controller that raises
    there is bound with its fault (module docstring).
    """
    if engine not in ENGINES:
        raise ConfigError(f"engine {engine!r} is unknown; allowed: {', '.join(ENGINES)}")
    fault: Exception | None = None
    try:
        kern = _started(controller, engine, period)
    except QuadctlError:
        raise
    except Exception as exc:  # noqa: BLE001  (a controller fault is a failed flight)
        kern, fault = None, exc
    if kern is not None:
        yield Binding(kern.step, kern.params, kern.state, None)
        return
    with calling(controller, fault) as (caller, params):
        yield Binding(python_step, params, np.zeros(0), caller)


def _started(controller: AttitudeController, engine: str, period: float) -> ControllerKernel | None:
    """Reset ``controller``; its compiled kernel for ``engine``, or None after the Python step's warm-up call."""
    controller.reset(period)
    kern = controller.kernel() if engine != "python" else None
    if engine == "compiled" and kern is None:
        raise ConfigError(f"controller {controller.name!r} has no compiled kernel; use engine='python'")
    if kern is None:
        controller.command(0.0, np.zeros(6), np.zeros(9))
        controller.reset(period)
    return kern


def timed(call: Callable[[], Any]) -> tuple[Any, float]:
    """The result of ``call()`` and its wall time (s)."""
    start = time.perf_counter()
    out = call()
    return out, time.perf_counter() - start


@dataclass
class Flight:
    """One flight without its log: steps done, how it ended, the final state, its metrics by name, the
    controller's figures (wall and simulated time of each call of a Python-called controller, its solver
    statistics or None), the accumulators the metrics came from, and what a faulty controller raised
    (None otherwise; its one-line summary is in the outcome's reason)."""

    steps: int
    outcome: Outcome
    x: np.ndarray
    metrics: dict[str, float]
    compute_time_s: np.ndarray
    call_times_s: np.ndarray
    solver: dict[str, Any] | None
    sums: Any
    error: Exception | None = None

    def log_fields(self) -> dict[str, Any]:
        """The fields a :class:`RunLog` takes from its flight."""
        return {"outcome": self.outcome, "metrics": self.metrics, "compute_time_s": self.compute_time_s,
                "call_times_s": self.call_times_s, "solver": self.solver, "error": self.error,
                "plant_state": self.x}


def finish(b: Binding, controller: AttitudeController, result: tuple[Any, ...], x: np.ndarray, dt: float,
           wall: float, setup: float, sums_type: type, table: MetricTable) -> Flight:
    """The :class:`Flight` of a loop's ``result`` (steps, call_in, code, sample sums, step sums).

    Raises again what a Python controller raised that is not an :class:`Exception`
    (Ctrl-C); a controller failure takes the controller's own reason; the
    accumulators ``sums_type(samples, steps, dt, steps done, unconverged solves,
    wall, setup)`` give the metrics of ``table``.
    """
    steps, _, code, samples, step_sums = result
    caller = b.caller
    if caller is not None:
        caller.reraise_interrupt()
    solver = controller.solver_stats()
    detail = caller.detail() if (caller is not None and code == CONTROLLER) else ""
    times = np.array(caller.times) if caller else np.zeros(0)
    call_times = np.array(caller.call_times) if caller else np.zeros(0)
    sums = sums_type(samples, step_sums, dt, int(steps), unconverged(solver), wall, setup)
    return Flight(int(steps), outcome(code, steps * dt, detail), x, table.compute(sums), times, call_times, solver,
                  sums, caller.error if caller is not None and code == CONTROLLER else None)


@dataclass(kw_only=True)
class RunLog:
    """What the log of every simulated run holds; arrays share the time axis ``t`` (s).

    ``x`` the states; ``u_cmd`` the commands held over [t_k, t_k+1) before
    saturation, ``u`` the input the plant received; the last input row
    repeats the one before. ``dt`` the simulation step and
    ``controller_period`` the attitude controller's (s). ``outcome`` how the
    run ended (a failed run keeps everything up to the failure); ``metrics``
    its metrics by name (:mod:`quadctl.metrics`); ``compute_time_s`` the wall
    time of each controller call and ``call_times_s`` the simulated time of
    each (Python-called controllers only); ``solver`` the controller's
    solver statistics (None if it solves nothing); ``error`` what a faulty
    controller raised (None otherwise), for a traceback; ``plant_state`` the
    plant's own state where the run ended (the last row of ``x`` on the paper's
    Euler plant; the 13-state with its quaternion on the rigid-body rungs of
    :mod:`quadctl.plants.ladder`, whose ``x`` is the Euler view).
    """

    t: np.ndarray
    x: np.ndarray
    u_cmd: np.ndarray
    u: np.ndarray
    dt: float
    controller_period: float
    outcome: Outcome
    metrics: dict[str, float]
    compute_time_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    call_times_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    solver: dict[str, Any] | None = None
    error: Exception | None = None
    plant_state: np.ndarray | None = None

    @property
    def status(self) -> str:
        """"ok" or "failed"."""
        return self.outcome.status

    @property
    def reason(self) -> str:
        """Why the run failed, with the time ('' if ok)."""
        return self.outcome.reason

    @property
    def wall_time_s(self) -> float:
        """Wall time of the run itself (s), without setup."""
        return self.metrics["sim_wall_time_s"]

    def summary(self, table: MetricTable) -> dict[str, Any]:
        """How the run ended, its metrics (names and units from ``table``), compute times, solver figures."""
        o = self.outcome
        return {
            "status": o.status,
            "cause": o.cause,
            "reason": o.reason,
            "metrics": json_metrics(self.metrics),
            "units": table.units,
            "compute_time_ms": compute_time_stats(self.compute_time_s, self.call_times_s),
            "solver": self.solver,
        }


def unconverged(solver: dict[str, Any] | None) -> int:
    """The unconverged solves of a controller's solver statistics (0 without a solver)."""
    return int(solver.get("unconverged", 0)) if solver else 0


__all__ = [
    "ENGINES",
    "MAX_STEPS",
    "Binding",
    "Flight",
    "RunLog",
    "finish",
    "bind",
    "check_timing",
    "controller_steps",
    "timed",
    "unconverged",
]
