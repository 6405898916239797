"""Metrics of a closed-loop flight (Section 3.2, campaigns): accumulators, stages, table.

The closed loop (:mod:`quadctl.sim.closed_loop`) calls :func:`add_sample` at
each sample k (the state at t_k = k dt, k = 0..K, K the steps flown) and
:func:`add_step` at each step k (the inputs held over [t_k, t_k+1), k < K);
both return updated, immutable accumulator records (:class:`SampleSums`,
:class:`StepSums`: values the compiler keeps in registers, O(1) memory per
flight). :data:`FLIGHT_METRICS` turns them into the reported metrics. A
failed flight's metrics cover it up to the failure (a non-finite last sample
excluded).

Windows (:class:`MetricWindows`): the whole flight; the samples or steps with
t_k >= ``transient_s`` ("settled"); the event window
[``event_start``, ``event_end``) (e.g. around a gust; none by default).

To add a metric: a field in one of the records, its update in
:func:`add_sample` or :func:`add_step`, and its :class:`Metric` entry below.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba.extending import register_jitable

from quadctl.metrics.table import Metric, MetricTable, rms, rms_columns, run_cost_metrics, where_flown
from quadctl.records import Vec3, Vec4

#: Default time (s) after which the settled metrics count (velocity and attitude errors).
DEFAULT_TRANSIENT_S = 1.0


class MetricWindows(NamedTuple):
    """The windows of the flight metrics, in s: settled from ``transient_s``; the event window."""

    transient_s: float
    event_start: float
    event_end: float


def metric_windows(transient_s: float, event: tuple[float, float] | None = None) -> MetricWindows:
    """The :class:`MetricWindows` of a flight; ``event`` (start, end) in s, or None for no event window."""
    start, end = (math.inf, math.inf) if event is None else (float(event[0]), float(event[1]))
    return MetricWindows(float(transient_s), start, end)


class SampleSums(NamedTuple):
    """Accumulators over the samples (the state at t_k). Velocity error e_v = v_ref - v (m/s);
    distance d = |p - p_ref| (m); tilt = max(|phi|, |theta|) (rad)."""

    n: float  # samples
    n_settled: float  # samples with t_k >= transient_s
    sv: Vec3  # sum of e_v^2 per axis over the settled samples, (m/s)^2
    sv_flight: float  # sum of |e_v|^2 over all samples, (m/s)^2
    ev_max2: float  # largest |e_v|^2 over the settled samples
    n_event: float  # samples in the event window
    event_max2: float  # largest |e_v|^2 in the event window
    sd2: float  # sum of d^2, m^2
    dmax2: float  # largest d^2
    d2_last: float  # d^2 at the last sample
    tilt: float  # largest tilt, rad


class StepSums(NamedTuple):
    """Accumulators over the steps (inputs held over [t_k, t_k+1)). Applied input: what the plant
    received (after saturation, delay, rotors); commanded: the controllers' output before saturation."""

    n: float  # steps
    su: Vec4  # sum of applied u_i^2
    pk: Vec4  # largest |applied u_i|
    pkc: Vec4  # largest |commanded u_i|
    n_sat_any: float  # steps with any command outside its bounds
    n_sat: Vec4  # steps with command i outside its bounds
    sa: float  # sum over the settled steps of |(phi, theta, psi)_ref - (phi, theta, psi)|^2, rad^2
    n_att: float  # settled steps


@register_jitable
def zero_sample_sums() -> SampleSums:
    """Empty sample accumulators."""
    z3 = (0.0, 0.0, 0.0)
    return SampleSums(0.0, 0.0, z3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@register_jitable
def zero_step_sums() -> StepSums:
    """Empty step accumulators."""
    z4 = (0.0, 0.0, 0.0, 0.0)
    return StepSums(0.0, z4, z4, z4, 0.0, z4, 0.0, 0.0)


@register_jitable(inline="always")
def add_sample(s, t, x, vref, pref, k, w):  # noqa: ANN001, ANN201
    """``s`` with sample k at time t (s): state x (12,), row k of the velocity reference vref
    (n+1, 3) m/s and of the reference position pref (n+1, 3) m, windows ``w`` (:class:`MetricWindows`).

    Straight-line code (window membership as 0/1 factors, no branches), inlined into the loop.
    """
    e0 = vref[k, 0] - x[3]
    e1 = vref[k, 1] - x[4]
    e2 = vref[k, 2] - x[5]
    ev2 = e0 * e0 + e1 * e1 + e2 * e2
    settled = (t >= w.transient_s) * 1.0
    event = ((w.event_start <= t) & (t < w.event_end)) * 1.0
    d0 = x[0] - pref[k, 0]
    d1 = x[1] - pref[k, 1]
    d2 = x[2] - pref[k, 2]
    dist2 = d0 * d0 + d1 * d1 + d2 * d2
    return SampleSums(
        n=s.n + 1.0,
        n_settled=s.n_settled + settled,
        sv=(s.sv[0] + settled * (e0 * e0), s.sv[1] + settled * (e1 * e1), s.sv[2] + settled * (e2 * e2)),
        sv_flight=s.sv_flight + ev2,
        ev_max2=max(s.ev_max2, settled * ev2),
        n_event=s.n_event + event,
        event_max2=max(s.event_max2, event * ev2),
        sd2=s.sd2 + dist2,
        dmax2=max(s.dmax2, dist2),
        d2_last=dist2,
        tilt=max(s.tilt, abs(x[6]), abs(x[7])),
    )


@register_jitable(inline="always")
def add_step(s, t, u_cmd, u, o, x, lower, upper, w):  # noqa: ANN001, ANN201
    """``s`` with the step from time t (s): commanded u_cmd (4,) and applied u (4,) inputs, the
    attitude reference o[1:4] (rad, the outer loop's output) over the step against the state x
    (12,) at t, the saturation bounds lower, upper (4,), windows ``w``. Straight-line, inlined."""
    o0 = ((u_cmd[0] < lower[0]) | (u_cmd[0] > upper[0])) * 1.0
    o1 = ((u_cmd[1] < lower[1]) | (u_cmd[1] > upper[1])) * 1.0
    o2 = ((u_cmd[2] < lower[2]) | (u_cmd[2] > upper[2])) * 1.0
    o3 = ((u_cmd[3] < lower[3]) | (u_cmd[3] > upper[3])) * 1.0
    settled = (t >= w.transient_s) * 1.0
    a0 = o[1] - x[6]
    a1 = o[2] - x[7]
    a2 = o[3] - x[8]
    return StepSums(
        n=s.n + 1.0,
        su=(s.su[0] + u[0] * u[0], s.su[1] + u[1] * u[1], s.su[2] + u[2] * u[2], s.su[3] + u[3] * u[3]),
        pk=(max(s.pk[0], abs(u[0])), max(s.pk[1], abs(u[1])), max(s.pk[2], abs(u[2])), max(s.pk[3], abs(u[3]))),
        pkc=(
            max(s.pkc[0], abs(u_cmd[0])),
            max(s.pkc[1], abs(u_cmd[1])),
            max(s.pkc[2], abs(u_cmd[2])),
            max(s.pkc[3], abs(u_cmd[3])),
        ),
        n_sat_any=s.n_sat_any + max(o0, o1, o2, o3),
        n_sat=(s.n_sat[0] + o0, s.n_sat[1] + o1, s.n_sat[2] + o2, s.n_sat[3] + o3),
        sa=s.sa + settled * (a0 * a0 + a1 * a1 + a2 * a2),
        n_att=s.n_att + settled,
    )


#: Numbers in a flight's accumulators laid out as one row (:func:`write_sums`): the sample sums' 13, the step sums' 20.
SUMS_SIZE = 33


@register_jitable
def write_sums(s, t, row):  # noqa: ANN001, ANN201
    """Write the sample sums ``s`` and the step sums ``t`` into ``row`` (:data:`SUMS_SIZE`,), field by field in
    the records' order (tuples flattened): a batch's runs keep their accumulators in one array, read back by
    :func:`sums_of_row`."""
    row[0], row[1], row[2], row[3], row[4] = s.n, s.n_settled, s.sv[0], s.sv[1], s.sv[2]
    row[5], row[6], row[7], row[8], row[9], row[10], row[11], row[12] = (
        s.sv_flight, s.ev_max2, s.n_event, s.event_max2, s.sd2, s.dmax2, s.d2_last, s.tilt)
    row[13] = t.n
    for i in range(4):
        row[14 + i] = t.su[i]
        row[18 + i] = t.pk[i]
        row[22 + i] = t.pkc[i]
        row[27 + i] = t.n_sat[i]
    row[26], row[31], row[32] = t.n_sat_any, t.sa, t.n_att


def sums_of_row(row: list[float]) -> tuple[SampleSums, StepSums]:
    """The accumulators :func:`write_sums` wrote into ``row`` (its values as a list of floats)."""
    sample = SampleSums(row[0], row[1], (row[2], row[3], row[4]), *row[5:13])
    step = StepSums(row[13], (row[14], row[15], row[16], row[17]), (row[18], row[19], row[20], row[21]),
                    (row[22], row[23], row[24], row[25]), row[26], (row[27], row[28], row[29], row[30]), row[31],
                    row[32])
    return sample, step


class FlightSums(NamedTuple):
    """A flight's accumulators and what its metrics need besides: the step ``dt`` (s), the
    steps flown, the controller's unconverged solves, and the wall and setup times (s)."""

    sample: SampleSums
    step: StepSums
    dt: float
    steps: int
    unconverged_solves: int
    sim_wall_time_s: float
    setup_time_s: float


_INPUTS = ("U1", "U2", "U3", "U4")
_INPUT_UNITS = ("N", "N", "N", "N m")
_L2_UNITS = ("N s^0.5", "N s^0.5", "N s^0.5", "N m s^0.5")
_APPLIED = "applied input {}: what the plant received (after saturation, delay, rotors)"
_COMMANDED = "commanded input {}: the outer loop's U1 or the attitude controller's output, before saturation"
_SETTLED = "samples with t >= transient_s"
_SETTLED_STEPS = "steps with t >= transient_s"


def _velocity_axis(i: int) -> Metric:
    axis = "xyz"[i]
    return Metric(
        f"velocity_rms_{axis}", "m/s", f"RMS velocity error along {axis.upper()} after the transient",
        f"velocity error {axis.upper()}'_ref - {axis.upper()}'", _SETTLED,
        lambda f: rms(f.sample.sv[i], f.sample.n_settled), lambda f: rms_columns(f.sample.sv[i], f.sample.n_settled),
    )


def _velocity_rms(f: FlightSums) -> float:
    return math.sqrt(sum(rms(f.sample.sv[i], f.sample.n_settled) ** 2 for i in range(3)))


#: Python's ``x ** 2`` (the C library's pow) of each entry, as :func:`_velocity_rms` squares.
_SQUARE_EACH = np.frompyfunc(lambda x: x**2, 1, 1)


def _velocity_rms_columns(f: FlightSums) -> np.ndarray:
    return np.sqrt(sum(_SQUARE_EACH(rms_columns(f.sample.sv[i], f.sample.n_settled)).astype(float)
                       for i in range(3)))


def _input_metrics(i: int) -> tuple[Metric, ...]:
    n = _INPUTS[i]
    return (
        Metric(
            f"L2_{n}", _L2_UNITS[i], f"L2 norm sqrt(sum_k {n}_k^2 dt) of the applied {n}", _APPLIED.format(n),
            "steps (zero-order hold: exact for the held signal)",
            lambda f: math.sqrt(f.step.su[i] * f.dt), lambda f: np.sqrt(f.step.su[i] * f.dt),
        ),
        Metric(
            f"peak_{n}", _INPUT_UNITS[i], f"largest |{n}| the plant received", _APPLIED.format(n), "steps",
            lambda f: f.step.pk[i] if f.step.n > 0 else math.nan, lambda f: where_flown(f.step.n, f.step.pk[i]),
        ),
        Metric(
            f"peak_cmd_{n}", _INPUT_UNITS[i], f"largest |{n}| commanded (may exceed the bounds)",
            _COMMANDED.format(n), "steps", lambda f: f.step.pkc[i] if f.step.n > 0 else math.nan,
            lambda f: where_flown(f.step.n, f.step.pkc[i]),
        ),
        Metric(
            f"saturated_fraction_{n}", "-", f"share of steps whose commanded {n} was outside its bounds",
            _COMMANDED.format(n), "steps", lambda f: f.step.n_sat[i] / f.step.n if f.step.n > 0 else 0.0,
            lambda f: where_flown(f.step.n, f.step.n_sat[i] / f.step.n, 0.0),
        ),
    )


#: The metrics of a closed-loop flight, in the order of result rows.
FLIGHT_METRICS = MetricTable(
    "Closed-loop flight (quadctl track, paper closed-loop, sweep rows)",
    (
        Metric("t_end", "s", "time reached: the duration, or the time the flight failed", "the step count",
               "flight", lambda f: f.steps * f.dt, lambda f: f.steps * f.dt),
        *(_velocity_axis(i) for i in range(3)),
        Metric("velocity_rms", "m/s", "norm of the three RMS velocity errors after the transient",
               "velocity error v_ref - v", _SETTLED, _velocity_rms, _velocity_rms_columns),
        Metric("velocity_error_max", "m/s", "largest |v_ref - v| after the transient",
               "velocity error v_ref - v", _SETTLED, lambda f: math.sqrt(f.sample.ev_max2)
               if f.sample.n_settled > 0 else math.nan,
               lambda f: where_flown(f.sample.n_settled, np.sqrt(f.sample.ev_max2))),
        Metric("velocity_rms_flight", "m/s", "RMS of |v_ref - v| over the whole flight, the start included",
               "velocity error v_ref - v", "all samples", lambda f: rms(f.sample.sv_flight, f.sample.n),
               lambda f: rms_columns(f.sample.sv_flight, f.sample.n)),
        Metric("velocity_error_max_event", "m/s", "largest |v_ref - v| within the event window (e.g. a gust)",
               "velocity error v_ref - v", "samples with event_start <= t < event_end",
               lambda f: math.sqrt(f.sample.event_max2) if f.sample.n_event > 0 else math.nan,
               lambda f: where_flown(f.sample.n_event, np.sqrt(f.sample.event_max2))),
        Metric("position_error_rms", "m", "RMS distance to the reference position", "distance |p - p_ref|",
               "all samples", lambda f: rms(f.sample.sd2, f.sample.n), lambda f: rms_columns(f.sample.sd2, f.sample.n)),
        Metric("L2_position", "m s^0.5", "L2 norm sqrt(sum_k d_k^2 dt) of the distance to the reference position "
               "(a tracking tuning's L2_x)", "distance |p - p_ref|", "all samples",
               lambda f: math.sqrt(f.sample.sd2 * f.dt) if f.sample.n > 0 else math.nan,
               lambda f: where_flown(f.sample.n, np.sqrt(f.sample.sd2 * f.dt))),
        Metric("position_error_max", "m", "largest distance to the reference position", "distance |p - p_ref|",
               "all samples", lambda f: math.sqrt(f.sample.dmax2) if f.sample.n > 0 else math.nan,
               lambda f: where_flown(f.sample.n, np.sqrt(f.sample.dmax2))),
        Metric("position_error_final", "m", "distance to the reference position at the end",
               "distance |p - p_ref|", "last sample",
               lambda f: math.sqrt(f.sample.d2_last) if f.sample.n > 0 else math.nan,
               lambda f: where_flown(f.sample.n, np.sqrt(f.sample.d2_last))),
        *(m for i in range(4) for m in _input_metrics(i)),
        Metric("saturated_fraction", "-", "share of steps with any commanded input outside its bounds",
               "commanded inputs U1..U4, before saturation", "steps",
               lambda f: f.step.n_sat_any / f.step.n if f.step.n > 0 else 0.0,
               lambda f: where_flown(f.step.n, f.step.n_sat_any / f.step.n, 0.0)),
        Metric("max_tilt_deg", "deg", "largest |phi| or |theta|", "roll and pitch angles", "all samples",
               lambda f: math.degrees(f.sample.tilt), lambda f: np.degrees(f.sample.tilt)),
        Metric("attitude_error_rms_deg", "deg",
               "RMS of |(phi, theta, psi)_ref - (phi, theta, psi)|: how the attitude controller follows the outer loop",
               "the outer loop's attitude reference over step k against the attitude at t_k", _SETTLED_STEPS,
               lambda f: math.degrees(rms(f.step.sa, f.step.n_att)),
               lambda f: np.degrees(rms_columns(f.step.sa, f.step.n_att))),
        *run_cost_metrics("flight"),
    ),
)


__all__ = [
    "DEFAULT_TRANSIENT_S",
    "FLIGHT_METRICS",
    "SUMS_SIZE",
    "FlightSums",
    "MetricWindows",
    "SampleSums",
    "StepSums",
    "add_sample",
    "add_step",
    "metric_windows",
    "sums_of_row",
    "write_sums",
    "zero_sample_sums",
    "zero_step_sums",
]
