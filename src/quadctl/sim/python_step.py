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
If the controller raises, or returns something that is not 3 finite
numbers, or declares a failure (:attr:`~quadctl.controllers.base.AttitudeController.failure`),
the step writes NaN into the command; the loop then stops the flight with
the code :data:`quadctl.outcome.CONTROLLER`, and the simulator re-raises the
exception (a bug or a bad input is an error, not a failed flight) or reports
the failure's reason.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, NamedTuple

import numpy as np
from numba import objmode

from quadctl._compile import gil_kernel

from quadctl.controllers.base import AttitudeController
from quadctl.errors import ConfigError


class PythonStepParams(NamedTuple):
    """The parameter record of :func:`python_step`: the slot of its :class:`PythonCaller`."""

    slot: int


class PythonCaller:
    """Calls ``controller.command`` for :func:`python_step`; keeps the call times and what went wrong."""

    def __init__(self, controller: AttitudeController) -> None:
        self.controller = controller
        self.times: list[float] = []
        self.call_times: list[float] = []
        self.error: BaseException | None = None
        self.failure = ""

    def __call__(self, t: float, x: np.ndarray, ref: np.ndarray, u_out: np.ndarray) -> None:
        start = time.perf_counter()
        try:
            u = self.controller.command(t, x.copy(), ref.copy())
        except BaseException as exc:  # noqa: BLE001  (re-raised by the simulator after the loop stops)
            self.error = exc
            u_out[:] = np.nan
            return
        self.times.append(time.perf_counter() - start)
        self.call_times.append(t)
        u = np.asarray(u, dtype=float)
        if u.shape != (3,):
            self.error = ConfigError(
                f"controller {self.controller.name!r} returned a command of shape {u.shape}, expected (3,)"
            )
            u_out[:] = np.nan
            return
        u_out[:] = u
        self.failure = self.controller.failure
        if self.failure:
            u_out[:] = np.nan

    def detail(self) -> str:
        """The controller's own reason for a failed call ('' if it gave none)."""
        return f"controller failure: {self.failure}" if self.failure else ""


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
def calling(controller: AttitudeController) -> Iterator[tuple[PythonCaller, PythonStepParams]]:
    """Register a :class:`PythonCaller` of ``controller`` for one flight: (caller, the step's params)."""
    caller = PythonCaller(controller)
    slot = next(_SLOTS)
    _CALLERS[slot] = caller
    try:
        yield caller, PythonStepParams(slot)
    finally:
        del _CALLERS[slot]


def raise_caller_error(caller: Any) -> None:
    """Re-raise what a Python controller raised during a flight, if it raised."""
    if caller is not None and caller.error is not None:
        raise caller.error


__all__ = ["PythonCaller", "PythonStepParams", "calling", "python_step", "raise_caller_error"]
