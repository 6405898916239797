"""Attitude references beyond regulation: a step, a doublet or a sinusoid on one axis, and how well it was tracked.

The attitude study of Section 3.1 regulates the vehicle from one initial state to a constant
reference. A :class:`AttitudeReference` (the ``[reference]`` table of a study file) makes it a
tracking study instead: the reference of one axis (roll, pitch or yaw, rad) is

* ``step``: 0 before ``start``, ``amplitude`` from ``start`` on;
* ``doublet``: ``amplitude`` over [start, start + width), ``-amplitude`` over
  [start + width, start + 2 width), 0 elsewhere (the flight-test manoeuvre);
* ``sine``: ``amplitude`` sin(w (t - start)) from ``start`` on,

the other axes' 0. Its rates and accelerations are the reference's derivatives (zero for the
step and the doublet, whose jumps have none; the sine's in closed form), the feedforward the laws
that read them (the geometric law, INDI, the PX4 cascade) take. :meth:`AttitudeReference.table`
samples it for the loop (:mod:`quadctl.sim.pipeline`, the ``table`` reference stage), and
:func:`tracking_metrics` measures the response from the logged flight: the RMS tracking error of
the axis, and for a step its rise time (10 to 90 % of the step), overshoot and 2 % settling time
counted from ``start``, for a sine the gain and phase lag of the response at w (a least-squares fit
of the last whole periods).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from quadctl.config import param, section

#: Names accepted by :attr:`AttitudeReference.kind`.
REFERENCE_KINDS: tuple[str, ...] = ("constant", "step", "doublet", "sine")

#: The axes a reference may act on, with their index in the attitude state.
AXES: dict[str, int] = {"roll": 0, "pitch": 1, "yaw": 2}

#: The band of the settling time: within this fraction of the step's size.
SETTLING_BAND = 0.02


@section("reference")
class AttitudeReference:
    """A time-varying attitude reference on one axis (module docstring); ``constant``: the study's own."""

    kind: str = param(default="constant", unit="-", doc="'constant' (regulation), 'step', 'doublet' or 'sine'",
                      choices=REFERENCE_KINDS)
    axis: str = param(default="roll", unit="-", doc="the axis it acts on: 'roll', 'pitch' or 'yaw'",
                      choices=tuple(AXES))
    amplitude: float = param(default=0.0, unit="rad", doc="size of the step, of each half of the doublet, of the sine")
    start: float = param(default=0.5, unit="s", doc="time the reference starts to move", min=0.0)
    width: float = param(default=0.5, unit="s", doc="duration of each half of a doublet", gt=0.0)
    frequency: float = param(default=6.0, unit="rad/s", doc="angular frequency w of a sine", gt=0.0)

    @property
    def active(self) -> bool:
        """Whether it moves (a kind other than 'constant' with a non-zero amplitude)."""
        return self.kind != "constant" and self.amplitude != 0.0

    def table(self, t: np.ndarray) -> np.ndarray:
        """The reference (n, 9) at times t (n,): angles, Euler-angle rates, accelerations (rad, rad/s, rad/s^2)."""
        t = np.asarray(t, dtype=float)
        out = np.zeros((t.size, 9))
        i, a, t0 = AXES[self.axis], self.amplitude, self.start
        on = t >= t0
        if self.kind == "step":
            out[:, i] = np.where(on, a, 0.0)
        elif self.kind == "doublet":
            first = on & (t < t0 + self.width)
            second = (t >= t0 + self.width) & (t < t0 + 2 * self.width)
            out[:, i] = np.where(first, a, 0.0) - np.where(second, a, 0.0)
        elif self.kind == "sine":
            w, s = self.frequency, t - t0
            out[:, i] = np.where(on, a * np.sin(w * s), 0.0)
            out[:, 3 + i] = np.where(on, a * w * np.cos(w * s), 0.0)
            out[:, 6 + i] = np.where(on, -a * w * w * np.sin(w * s), 0.0)
        return out


def _crossing(t: np.ndarray, y: np.ndarray, level: float) -> float:
    """The first time y reaches ``level`` (linear interpolation between samples; NaN if never)."""
    above = np.nonzero(y >= level)[0]
    if above.size == 0:
        return math.nan
    k = int(above[0])
    if k == 0:
        return float(t[0])
    y0, y1 = y[k - 1], y[k]
    return float(t[k - 1] + (level - y0) / (y1 - y0) * (t[k] - t[k - 1]))


def tracking_metrics(reference: AttitudeReference, t: np.ndarray, angles: np.ndarray) -> dict[str, float]:
    """How the logged ``angles`` (n, 3; rad) at times ``t`` (n,; s) tracked ``reference``: ``rms_error`` (rad,
    the axis's, from ``start`` on); for a step ``rise_time_s`` (10-90 %), ``overshoot_pct`` and
    ``settling_time_s`` (into +-2 % of the step for good), from ``start``; for a sine ``gain`` and
    ``phase_lag_deg`` of the axis's response at its frequency (a fit of a sin + b cos + c over the last
    whole periods, at least one). NaN where undefined."""
    i = AXES[reference.axis]
    ref = reference.table(t)[:, i]
    y = np.asarray(angles, dtype=float)[:, i]
    after = t >= reference.start
    out: dict[str, float] = {"rms_error": float(np.sqrt(np.mean((y[after] - ref[after]) ** 2))) if after.any()
                             else math.nan}
    a = reference.amplitude
    if reference.kind == "step" and a != 0.0 and not after.any():  # a flight that ended before the step
        out["rise_time_s"] = out["overshoot_pct"] = out["settling_time_s"] = math.nan
    elif reference.kind == "step" and a != 0.0:
        s = np.sign(a)
        ts, ys = t[after] - reference.start, s * y[after] / abs(a)  # the response as a fraction of the step
        out["rise_time_s"] = _crossing(ts, ys, 0.9) - _crossing(ts, ys, 0.1)
        out["overshoot_pct"] = max(0.0, 100.0 * (float(np.max(ys)) - 1.0)) if ys.size else math.nan
        outside = np.nonzero(np.abs(ys - 1.0) > SETTLING_BAND)[0]
        out["settling_time_s"] = (math.nan if outside.size and outside[-1] == ys.size - 1
                                  else float(ts[outside[-1] + 1]) if outside.size else 0.0)
    elif reference.kind == "sine" and a != 0.0:
        w = reference.frequency
        period = 2 * math.pi / w
        whole = math.floor((t[-1] - reference.start) / period)
        if whole >= 1:
            fit = t >= t[-1] - (whole if whole < 3 else 2) * period
            s = t[fit] - reference.start
            basis = np.column_stack([np.sin(w * s), np.cos(w * s), np.ones_like(s)])
            (ca, cb, _), *_ = np.linalg.lstsq(basis, y[fit] / a, rcond=None)  # y / a = g sin(w s - lag) + c
            out["gain"] = float(math.hypot(ca, cb))
            out["phase_lag_deg"] = float(-math.degrees(math.atan2(cb, ca)))
        else:
            out["gain"] = out["phase_lag_deg"] = math.nan
    return out


def describe(reference: AttitudeReference) -> str:
    """One line naming the reference, for printouts."""
    if not reference.active:
        return "constant reference (regulation)"
    extra: dict[str, Any] = {"doublet": f", width {reference.width:g} s",
                             "sine": f", w {reference.frequency:g} rad/s"}
    return (f"{reference.kind} of {reference.amplitude:g} rad on {reference.axis} from {reference.start:g} s"
            f"{extra.get(reference.kind, '')}")


__all__ = ["AXES", "REFERENCE_KINDS", "SETTLING_BAND", "AttitudeReference", "describe", "tracking_metrics"]
