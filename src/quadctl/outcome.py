"""The outcome of a flight: ok, or failed with a cause and the time it happened.

One classification for every path (``quadctl track``, ``attitude``, ``paper``,
``sweep`` and the Python API). The simulators' compiled loops stop at the
first sample that fails one of these checks and return its code:

* ``non_finite_state``: a state component is NaN or infinite;
* ``euler_singularity``: |theta| reached 90 deg - 1e-3 rad, where the
  Euler-angle model (eqs. 15-17) is singular;
* ``tilt_envelope``: |phi| or |theta| beyond the envelope's ``max_tilt_deg``;
* ``distance_envelope``: the distance to the reference position beyond the
  envelope's ``max_position_error`` (closed loop only);
* ``controller_failure``: the attitude controller gave a non-finite command,
  or declared that it could not give one (an optimisation that failed under
  its policy: :attr:`quadctl.controllers.base.AttitudeController.failure`).

The default envelope (:class:`quadctl.disturbances.Envelope`: 85 deg, 20 m)
applies to every flight unless the caller passes another, so a flight that
tips over or flies away is failed wherever it is reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: |theta| beyond which the Euler-angle model is taken as singular (rad).
THETA_LIMIT = 0.5 * np.pi - 1e-3

STATUS_OK = "ok"
STATUS_FAILED = "failed"

#: The outcome code of a flight that ended ok (the compiled loops return an integer code).
OK = 0
#: The code of a non-finite state.
NON_FINITE = 1
#: The code of the Euler singularity (|theta| beyond :data:`THETA_LIMIT`).
SINGULARITY = 2
#: The code of a tilt beyond the envelope.
TILT = 3
#: The code of a distance to the reference position beyond the envelope.
DISTANCE = 4
#: The code of an attitude controller that gave no finite command.
CONTROLLER = 5

#: Failure code -> (cause, message).
FAILURES: dict[int, tuple[str, str]] = {
    NON_FINITE: ("non_finite_state", "non-finite state"),
    SINGULARITY: ("euler_singularity", "pitch at the Euler-angle singularity (|theta| -> 90 deg)"),
    TILT: ("tilt_envelope", "tilt |phi| or |theta| beyond the envelope's max_tilt_deg"),
    DISTANCE: ("distance_envelope", "distance to the reference position beyond the envelope's max_position_error"),
    CONTROLLER: ("controller_failure", "the attitude controller gave no finite command"),
}

#: The causes, in code order (for docs and schemas).
CAUSES: tuple[str, ...] = tuple(cause for cause, _ in FAILURES.values())


@dataclass(frozen=True)
class Outcome:
    """How a flight ended: ``status`` "ok" or "failed"; ``cause`` (a key of :data:`CAUSES`, '' if ok),
    ``time`` (s) when it ended, ``reason`` the one-line message ('' if ok)."""

    status: str
    cause: str
    time: float
    reason: str

    @property
    def ok(self) -> bool:
        """True for a flight that ended well."""
        return self.status == STATUS_OK


def outcome(code: int, time: float, detail: str = "") -> Outcome:
    """The :class:`Outcome` of a loop's failure ``code`` at ``time`` (s); ``detail`` replaces the message."""
    if code == OK:
        return Outcome(STATUS_OK, "", float(time), "")
    cause, message = FAILURES[code]
    return Outcome(STATUS_FAILED, cause, float(time), f"{detail or message} at t = {time:.4f} s")


__all__ = [
    "CAUSES",
    "CONTROLLER",
    "DISTANCE",
    "FAILURES",
    "NON_FINITE",
    "OK",
    "Outcome",
    "SINGULARITY",
    "STATUS_FAILED",
    "STATUS_OK",
    "THETA_LIMIT",
    "TILT",
    "outcome",
]
