"""Metrics of the attitude study (Section 3.1, Table 3): accumulators, stages, table.

The loop of the attitude plant (:mod:`quadctl.sim.plants`: the attitude study,
the tuner, ``quadctl/Attitude-v0``) calls :func:`add_attitude_sample` at each
sample (the state at t_k = k dt) and :func:`add_attitude_step` at each step (the
inputs held over [t_k, t_k+1)). :data:`ATTITUDE_METRICS` turns the accumulators
into the reported metrics; :func:`angle_error_integral` and :func:`input_integral`
are the integrals under the L2 norms (the attitude environments' reward sums them
over each control period):

* L2 norms, sqrt(integral of s(t)^2 dt): of the angle errors with the
  trapezoidal rule over the samples; of the inputs, held over each step
  (zero-order hold), as the exact sum of u_k^2 dt. L2_x (Table 3) sums the
  three angles' norms, L2_u the three inputs' (U2, U3, U4) norms of the
  input the plant received (after saturation).
* Per axis, for the regulation from the initial error e0 = angle(0) - ref:
  rise time (first time |e| <= 10 % |e0| minus first time |e| <= 90 % |e0|),
  2 % settling time (the time after which |e| stays within 2 % of |e0|; NaN
  if it does not settle within the run), overshoot (largest excursion past
  the reference on the far side, in % of |e0|). NaN for an axis with e0 = 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

from numba.extending import register_jitable

from quadctl.metrics.table import Metric, MetricTable, run_cost_metrics
from quadctl.records import Vec3


class AngleErrorSums(NamedTuple):
    """The integrand of the L2 norms of the angle errors over the samples; e = (phi, theta, psi) - reference
    (rad)."""

    n: float  # samples
    se: Vec3  # sum of e^2 over the samples
    se_first: Vec3  # e^2 at the first sample
    se_last: Vec3  # e^2 at the last sample


class InputSums(NamedTuple):
    """The integrand of the L2 norms of the applied inputs (U2, U3, U4) over the steps."""

    n: float  # steps
    su: Vec3  # sum of applied u_i^2


class AttitudeSampleSums(NamedTuple):
    """Accumulators over the samples; e = (phi, theta, psi) - reference (rad)."""

    errors: AngleErrorSums  # the L2 norms' integrands
    t_last: float  # time of the last sample, s
    e0: Vec3  # the initial error
    t90: Vec3  # first time |e| <= 0.9 |e0| (inf: never), s
    t10: Vec3  # first time |e| <= 0.1 |e0|
    t_out: Vec3  # last time |e| > 0.02 |e0| (-inf: never)
    far: Vec3  # largest -sign(e0) e (past the reference)
    tilt: float  # largest |phi| or |theta|, rad


class AttitudeStepSums(NamedTuple):
    """Accumulators over the steps: applied (after saturation) and commanded inputs (U2, U3, U4)."""

    inputs: InputSums  # the L2 norms' integrands
    pk: Vec3  # largest |applied u_i|
    pkc: Vec3  # largest |commanded u_i|
    n_sat_any: float  # steps with any command outside its bounds
    n_sat: Vec3  # steps with command i outside its bounds


@register_jitable
def zero_angle_error_sums() -> AngleErrorSums:
    """Empty angle-error accumulators."""
    z = (0.0, 0.0, 0.0)
    return AngleErrorSums(0.0, z, z, z)


@register_jitable
def zero_input_sums() -> InputSums:
    """Empty input accumulators."""
    return InputSums(0.0, (0.0, 0.0, 0.0))


@register_jitable
def zero_attitude_sample_sums() -> AttitudeSampleSums:
    """Empty sample accumulators."""
    z = (0.0, 0.0, 0.0)
    inf = (math.inf, math.inf, math.inf)
    return AttitudeSampleSums(zero_angle_error_sums(), 0.0, z, inf, inf, (-math.inf, -math.inf, -math.inf), z, 0.0)


@register_jitable
def zero_attitude_step_sums() -> AttitudeStepSums:
    """Empty step accumulators."""
    z = (0.0, 0.0, 0.0)
    return AttitudeStepSums(zero_input_sums(), z, z, 0.0, z)


@register_jitable
def _axis(s, i, t, e):  # noqa: ANN001, ANN202
    """The per-axis accumulators of axis i with the error e at time t: (e0, t90, t10, t_out, far)."""
    first = s.errors.n == 0.0
    e0 = e if first else s.e0[i]
    mag = abs(e)
    ref = abs(e0)
    t90 = t if (mag <= 0.9 * ref and t < s.t90[i]) else s.t90[i]
    t10 = t if (mag <= 0.1 * ref and t < s.t10[i]) else s.t10[i]
    t_out = t if mag > 0.02 * ref else s.t_out[i]
    sign = 1.0 if e0 > 0.0 else (-1.0 if e0 < 0.0 else 0.0)
    far = 0.0 if first else max(s.far[i], -sign * e)
    return e0, t90, t10, t_out, far


@register_jitable
def add_angle_errors(s, x, ref):  # noqa: ANN001, ANN201
    """``s`` (:class:`AngleErrorSums`) with the sample of state x (6,) against the reference ref (>= 3,), rad."""
    e0 = x[0] - ref[0]
    e1 = x[1] - ref[1]
    e2 = x[2] - ref[2]
    sq = (e0 * e0, e1 * e1, e2 * e2)
    return AngleErrorSums(
        n=s.n + 1.0,
        se=(s.se[0] + sq[0], s.se[1] + sq[1], s.se[2] + sq[2]),
        se_first=sq if s.n == 0.0 else s.se_first,
        se_last=sq,
    )


@register_jitable
def add_attitude_sample(s, t, x, ref):  # noqa: ANN001, ANN201
    """``s`` with the sample at time t (s): state x (6,), reference ref (>= 3,) in rad."""
    a0 = _axis(s, 0, t, x[0] - ref[0])
    a1 = _axis(s, 1, t, x[1] - ref[1])
    a2 = _axis(s, 2, t, x[2] - ref[2])
    return AttitudeSampleSums(
        errors=add_angle_errors(s.errors, x, ref),
        t_last=t,
        e0=(a0[0], a1[0], a2[0]),
        t90=(a0[1], a1[1], a2[1]),
        t10=(a0[2], a1[2], a2[2]),
        t_out=(a0[3], a1[3], a2[3]),
        far=(a0[4], a1[4], a2[4]),
        tilt=max(s.tilt, abs(x[0]), abs(x[1])),
    )


@register_jitable
def _out(u, lower, upper, i):  # noqa: ANN001, ANN202
    return 1.0 if (u[i] < lower[i] or u[i] > upper[i]) else 0.0


@register_jitable
def add_inputs(s, u):  # noqa: ANN001, ANN201
    """``s`` (:class:`InputSums`) with one step of the applied inputs u (4,) = (U1, U2, U3, U4)."""
    return InputSums(s.n + 1.0, (s.su[0] + u[1] * u[1], s.su[1] + u[2] * u[2], s.su[2] + u[3] * u[3]))


@register_jitable
def add_attitude_step(s, u_cmd, u, lower, upper):  # noqa: ANN001, ANN201
    """``s`` with one step: commanded u_cmd (4,) and applied u (4,) inputs (U1, U2, U3, U4), bounds
    lower, upper (4,); the accumulators are those of U2, U3, U4."""
    o0 = _out(u_cmd, lower, upper, 1)
    o1 = _out(u_cmd, lower, upper, 2)
    o2 = _out(u_cmd, lower, upper, 3)
    return AttitudeStepSums(
        inputs=add_inputs(s.inputs, u),
        pk=(max(s.pk[0], abs(u[1])), max(s.pk[1], abs(u[2])), max(s.pk[2], abs(u[3]))),
        pkc=(max(s.pkc[0], abs(u_cmd[1])), max(s.pkc[1], abs(u_cmd[2])), max(s.pkc[2], abs(u_cmd[3]))),
        n_sat_any=s.n_sat_any + max(o0, o1, o2),
        n_sat=(s.n_sat[0] + o0, s.n_sat[1] + o1, s.n_sat[2] + o2),
    )


@register_jitable
def angle_error_integral(s, i, dt):  # noqa: ANN001, ANN201
    """The integral of angle i's error squared (rad^2 s) over the samples of ``s`` (an
    :class:`AngleErrorSums`), by the trapezoidal rule at step dt (s): L2_x_i squared."""
    return max(s.se[i] - 0.5 * (s.se_first[i] + s.se_last[i]), 0.0) * dt


@register_jitable
def input_integral(s, i, dt):  # noqa: ANN001, ANN201
    """The integral of input i's (U2, U3, U4) square (N^2 s, U4: N^2 m^2 s) over the steps of ``s`` (an
    :class:`InputSums`), each held over dt (s): L2_u_i squared."""
    return s.su[i] * dt


class AttitudeSums(NamedTuple):
    """An attitude run's accumulators, its step ``dt`` (s) and steps flown, unconverged solves, times (s)."""

    sample: AttitudeSampleSums
    step: AttitudeStepSums
    dt: float
    steps: int
    unconverged_solves: int
    sim_wall_time_s: float
    setup_time_s: float


ANGLES = ("phi", "theta", "psi")
INPUTS = ("U2", "U3", "U4")
_INPUT_UNITS = ("N", "N", "N m")
_L2U_UNITS = ("N s^0.5", "N s^0.5", "N m s^0.5")


class L2Sums(NamedTuple):
    """The accumulators of the L2 norms alone (:data:`L2_METRICS`): the angle errors' and the applied
    inputs' integrands, the step ``dt`` (s) and steps flown, unconverged solves, times (s)."""

    sample: AngleErrorSums
    step: InputSums
    dt: float
    steps: int
    unconverged_solves: int
    sim_wall_time_s: float
    setup_time_s: float


def l2_angle(errors: AngleErrorSums, i: int, dt: float) -> float:
    """The L2 norm of angle i's error (rad s^0.5) from its accumulators at step dt (s); NaN with no sample."""
    return math.sqrt(angle_error_integral(errors, i, dt)) if errors.n > 0 else math.nan


def l2_input(inputs: InputSums, i: int, dt: float) -> float:
    """The L2 norm of input i (U2, U3, U4; N s^0.5, U4 N m s^0.5) from its accumulators at step dt (s)."""
    return math.sqrt(input_integral(inputs, i, dt))


def _l2_angle(a: AttitudeSums, i: int) -> float:
    return l2_angle(a.sample.errors, i, a.dt)


def _l2_input(a: AttitudeSums, i: int) -> float:
    return l2_input(a.step.inputs, i, a.dt)


def _table3(l2_x: Callable[[Any], float], l2_u: Callable[[Any], float]) -> tuple[Metric, Metric]:
    """Table 3's two metrics, L2_x and L2_u, computed by ``l2_x(sums)`` and ``l2_u(sums)``."""
    return (
        Metric("L2_x", "rad s^0.5", "Table 3: sum over phi, theta, psi of the L2 norms of the angle errors",
               "angle errors (phi, theta, psi) - reference", "samples (trapezoidal rule)", l2_x),
        Metric("L2_u", "N s^0.5 (U4: N m s^0.5)", "Table 3: sum over U2, U3, U4 of the L2 norms of the inputs",
               "applied inputs U2, U3, U4 (after saturation)", "steps (zero-order hold)", l2_u),
    )


def _t_end(what: str) -> Metric:
    return Metric("t_end", "s", f"time reached: the duration, or the time the {what} failed", "the step count",
                  what, lambda a: a.steps * a.dt)


def _rise(a: AttitudeSums, i: int) -> float:
    s = a.sample
    if s.e0[i] == 0.0 or not math.isfinite(s.t10[i]) or not math.isfinite(s.t90[i]):
        return math.nan
    return s.t10[i] - s.t90[i]


def _settling(a: AttitudeSums, i: int) -> float:
    s = a.sample
    if s.e0[i] == 0.0:
        return math.nan
    if s.t_out[i] == -math.inf:
        return 0.0
    if s.t_out[i] >= s.t_last:
        return math.nan  # not settled within the run
    return s.t_out[i] + a.dt


def _overshoot(a: AttitudeSums, i: int) -> float:
    s = a.sample
    if s.e0[i] == 0.0:
        return math.nan
    return max(0.0, s.far[i]) / abs(s.e0[i]) * 100.0


def _per_axis(i: int) -> tuple[Metric, ...]:
    ang = ANGLES[i]
    err = f"angle error {ang} - {ang}_ref"
    return (
        Metric(f"L2_x_{ang}", "rad s^0.5", f"L2 norm of the {ang} error", err, "samples (trapezoidal rule)",
               lambda a: _l2_angle(a, i)),
        Metric(f"rise_time_s_{ang}", "s", f"time from 90 % to 10 % of the initial {ang} error", err, "samples",
               lambda a: _rise(a, i)),
        Metric(f"settling_time_s_{ang}", "s", f"time after which the {ang} error stays within 2 % of its "
               "initial value (NaN: not settled)", err, "samples", lambda a: _settling(a, i)),
        Metric(f"overshoot_pct_{ang}", "%", f"largest {ang} excursion past the reference, in % of the "
               "initial error", err, "samples", lambda a: _overshoot(a, i)),
    )


def _per_input(i: int) -> tuple[Metric, ...]:
    n = INPUTS[i]
    applied = f"applied input {n} (after saturation)"
    commanded = f"commanded input {n} (the controller's output, before saturation)"
    return (
        Metric(f"L2_u_{n}", _L2U_UNITS[i], f"L2 norm of the applied {n}", applied,
               "steps (zero-order hold)", lambda a: _l2_input(a, i)),
        Metric(f"peak_{n}", _INPUT_UNITS[i], f"largest |{n}| the plant received", applied, "steps",
               lambda a: a.step.pk[i] if a.step.inputs.n > 0 else math.nan),
        Metric(f"peak_cmd_{n}", _INPUT_UNITS[i], f"largest |{n}| commanded (may exceed the bounds)", commanded,
               "steps", lambda a: a.step.pkc[i] if a.step.inputs.n > 0 else math.nan),
        Metric(f"saturated_fraction_{n}", "-", f"share of steps whose commanded {n} was outside its bounds",
               commanded, "steps", lambda a: a.step.n_sat[i] / a.step.inputs.n if a.step.inputs.n > 0 else 0.0),
    )


#: The metrics of an attitude-study run (Table 3 and the step metrics), in output order.
ATTITUDE_METRICS = MetricTable(
    "Attitude study (quadctl attitude, paper table3)",
    (
        *_table3(lambda a: sum(_l2_angle(a, i) for i in range(3)), lambda a: sum(_l2_input(a, i) for i in range(3))),
        _t_end("run"),
        *(m for i in range(3) for m in _per_axis(i)),
        *(m for i in range(3) for m in _per_input(i)),
        Metric("saturated_fraction", "-", "share of steps with any commanded input outside its bounds",
               "commanded inputs U2, U3, U4", "steps",
               lambda a: a.step.n_sat_any / a.step.inputs.n if a.step.inputs.n > 0 else 0.0),
        Metric("max_tilt_deg", "deg", "largest |phi| or |theta|", "roll and pitch angles", "samples",
               lambda a: math.degrees(a.sample.tilt)),
        *run_cost_metrics("run"),
    ),
)


#: Table 3's L2 norms alone (the loop's ``"l2"`` table, :mod:`quadctl.sim.plants`): what the tuner's
#: flights need. Their accumulators are those of :data:`ATTITUDE_METRICS`, so L2_x and L2_u are the same
#: numbers, bit for bit; without the per-axis rise, settling and overshoot accumulators a flight costs about
#: half (measured 0.47-0.51 of the whole table's loop, PID, LQR, FL, SMC, 16 flights of 3 s at 1 ms).
L2_METRICS = MetricTable(
    "Table 3's L2 norms (quadctl tune's flights)",
    (
        *_table3(lambda a: sum(l2_angle(a.sample, i, a.dt) for i in range(3)),
                 lambda a: sum(l2_input(a.step, i, a.dt) for i in range(3))),
        _t_end("run"),
        *run_cost_metrics("run"),
    ),
)


__all__ = [
    "ANGLES",
    "ATTITUDE_METRICS",
    "INPUTS",
    "L2_METRICS",
    "AngleErrorSums",
    "AttitudeSampleSums",
    "AttitudeStepSums",
    "AttitudeSums",
    "InputSums",
    "L2Sums",
    "add_angle_errors",
    "add_attitude_sample",
    "add_attitude_step",
    "add_inputs",
    "angle_error_integral",
    "input_integral",
    "l2_angle",
    "l2_input",
    "zero_angle_error_sums",
    "zero_attitude_sample_sums",
    "zero_attitude_step_sums",
    "zero_input_sums",
]
