"""A compiled controller step that calls a Python attitude controller: one loop for every controller.

The simulators' loops are compiled around a controller step
``step(t, x, ref, params, state, u_out)``. A controller with a compiled
kernel gives its own; any other (the MPC, a user's Python class) is called
through :func:`python_step`, a compiled step that leaves compiled code for
the one call (numba's ``objmode``, about 1.5 us per call) and hands
``controller.command`` the state and reference. So the plant, the outer loop,
the saturation, the disturbances and the metrics of a Python controller's
flight run compiled between its calls, in the very loop the compiled
controllers use.

The step finds its controller through :class:`PythonCaller`, registered
under an integer slot for the duration of a flight (:func:`calling`). The
caller times each call (wall time, s) and records the call's simulated time.

**Controller faults are failed flights.** If the controller raises (any
:class:`Exception`), returns something that is not 3 finite numbers (a
string, another shape, NaN), or declares a failure
(:attr:`~quadctl.controllers.base.AttitudeController.failure`), the step
writes NaN into the command; the loop then stops the flight with the code
:data:`quadctl.outcome.CONTROLLER`, and the flight's reason says what
happened (:meth:`PythonCaller.detail`: the exception's type and first line,
or what was returned); the exception itself is kept on the flight
(:attr:`PythonCaller.error`) for a traceback. A controller that raised when
it was reset is bound with its fault (``calling(controller, fault)``) and
fails at its first call. Only what is not an :class:`Exception` (Ctrl-C,
``SystemExit``) is raised again once the loop has stopped.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import NamedTuple

import numpy as np
from numba import objmode

from quadctl._compile import gil_kernel
from quadctl.controllers.base import AttitudeController
from quadctl.errors import ConfigError


class PythonStepParams(NamedTuple):
    """The parameter record of :func:`python_step`: the slot of its :class:`PythonCaller`."""

    slot: int


def summary(exc: BaseException) -> str:
    """An exception's one-line summary: its type and the first line of its message."""
    lines = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {lines[0]}" if lines else type(exc).__name__


class PythonCaller:
    """Calls ``controller.command`` for :func:`python_step`; keeps the call times and what went wrong.

    ``fault`` an exception the controller raised before the flight (at reset): every call fails.
    """

    def __init__(self, controller: AttitudeController, fault: Exception | None = None) -> None:
        self.controller = controller
        self.times: list[float] = []
        self.call_times: list[float] = []
        #: What the controller raised (or why its output was refused), kept for a traceback.
        self.error: Exception | None = fault
        #: Why the flight's last call failed, for its reason ('' if no call failed).
        self.failure = f"controller {controller.name!r} raised {summary(fault)} when reset" if fault else ""
        #: What must not be swallowed (Ctrl-C, SystemExit): raised again after the loop stops.
        self.interrupt: BaseException | None = None

    def __call__(self, t: float, x: np.ndarray, ref: np.ndarray, u_out: np.ndarray) -> None:
        """Write the controller's command at time t (s) for state x (6,) and reference ref (9,) into
        ``u_out`` (3,), or NaN if it fails (module docstring)."""
        u_out[:] = np.nan
        if self.failure:
            return
        start = time.perf_counter()
        try:
            u = self.controller.command(t, x.copy(), ref.copy())
        except Exception as exc:  # noqa: BLE001  (a controller fault is a failed flight: module docstring)
            self.error = exc
            self.failure = f"controller {self.controller.name!r} raised {summary(exc)}"
            return
        except BaseException as exc:  # noqa: BLE001  (raised again by the simulator after the loop stops)
            self.interrupt = exc
            return
        self.times.append(time.perf_counter() - start)
        self.call_times.append(t)
        if self.controller.failure:  # a failure it declares (and the NaN it returns with it)
            self.failure = f"controller failure: {self.controller.failure}"
            return
        command = self._command(u)
        if command is not None:
            u_out[:] = command

    def _command(self, u: object) -> np.ndarray | None:
        """``u`` as 3 finite floats, or None with the failure said (and an error kept for a traceback)."""
        try:
            command = np.asarray(u, dtype=float)
        except (TypeError, ValueError) as exc:
            self.error = exc
            command = None
        if command is not None and command.shape == (3,) and np.all(np.isfinite(command)):
            return command
        shown = repr(u) if command is None or command.size <= 6 else f"an array of shape {command.shape}"
        self.failure = f"controller {self.controller.name!r} returned {shown[:80]}, not 3 finite numbers"
        if self.error is None and (command is None or command.shape != (3,)):
            self.error = ConfigError(self.failure)
        return None

    def detail(self) -> str:
        """Why the flight's controller failed ('' if none of its calls did)."""
        return self.failure

    def reraise_interrupt(self) -> None:
        """Raise again what the controller raised that is not an :class:`Exception` (Ctrl-C, SystemExit)."""
        if self.interrupt is not None:
            raise self.interrupt


_CALLERS: dict[int, PythonCaller] = {}
_SLOTS = itertools.count(1)


def _call(slot: int, t: float, x: np.ndarray, ref: np.ndarray, u_out: np.ndarray) -> None:
    _CALLERS[slot](t, x, ref, u_out)


@gil_kernel
def python_step(t, x, ref, params, state, u_out):  # noqa: ANN001, ANN201, ARG001
    """The controller step of a Python controller: calls its :class:`PythonCaller` (``params.slot``)."""
    with objmode():
        _call(params.slot, t, x, ref, u_out)


@contextmanager
def calling(
    controller: AttitudeController, fault: Exception | None = None
) -> Iterator[tuple[PythonCaller, PythonStepParams]]:
    """Register a :class:`PythonCaller` of ``controller`` (that raised ``fault`` at reset, if given) for
    one flight: (caller, the step's params)."""
    caller = PythonCaller(controller, fault)
    slot = next(_SLOTS)
    _CALLERS[slot] = caller
    try:
        yield caller, PythonStepParams(slot)
    finally:
        del _CALLERS[slot]


__all__ = ["PythonCaller", "PythonStepParams", "calling", "python_step", "summary"]
