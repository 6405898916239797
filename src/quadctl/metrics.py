"""Metrics computed from a logged run, outside the controllers (Table 3 and more).

Every controller is measured by the same functions over its log, so no
controller can report its own numbers.

* The L2 norm of a signal s over a run is sqrt(integral of s(t)^2 dt). States
  are sampled at the step instants and integrated with the trapezoidal rule;
  inputs are held over each step (zero-order hold), so their integral is the
  exact sum of u_k^2 dt.
* L2_x (Table 3) is the sum over the three Euler angles of the L2 norm of the
  angle error; L2_u is the sum over U2, U3, U4 of the L2 norm of the input.
* Per axis, for a regulation from the initial error e0: rise time (first time
  |e| <= 10 % |e0| minus first time |e| <= 90 % |e0|), 2 % settling time (the
  time after which |e| stays within 2 % of |e0|), overshoot (largest excursion
  past the reference on the far side, in % of |e0|), peak |input| and the
  fraction of time the input was saturated.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from quadctl.params import Saturation

ANGLE_NAMES = ("phi", "theta", "psi")
INPUT_NAMES_ATT = ("U2", "U3", "U4")


def l2_state(t: np.ndarray, s: np.ndarray) -> np.ndarray:
    """L2 norm of sampled signals s (n,) or (n, k) over time t (n,), trapezoidal rule."""
    s = np.asarray(s, dtype=float)
    return np.sqrt(np.trapezoid(s**2, t, axis=0))


def l2_held(t: np.ndarray, u: np.ndarray) -> np.ndarray:
    """L2 norm of zero-order-held inputs u (n,) or (n, k): u[k] holds over [t_k, t_k+1)."""
    u = np.asarray(u, dtype=float)
    dt = np.diff(t)
    return np.sqrt(np.tensordot(dt, u[:-1] ** 2, axes=(0, 0)))


def _first(mask: np.ndarray, t: np.ndarray) -> float | None:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else None


def step_metrics(t: np.ndarray, e: np.ndarray) -> dict[str, float | None]:
    """Rise time, 2 % settling time (s) and overshoot (%) of an error signal e (n,) regulated to 0."""
    e0 = float(e[0])
    if e0 == 0.0:
        return {"rise_time_s": None, "settling_time_s": None, "overshoot_pct": None}
    mag = np.abs(e)
    t90 = _first(mag <= 0.9 * abs(e0), t)
    t10 = _first(mag <= 0.1 * abs(e0), t)
    rise = None if t90 is None or t10 is None else t10 - t90
    outside = np.flatnonzero(mag > 0.02 * abs(e0))
    if outside.size == 0:
        settle: float | None = 0.0
    elif outside[-1] == len(t) - 1:
        settle = None  # not settled within the run
    else:
        settle = float(t[outside[-1] + 1])
    overshoot = max(0.0, float(np.max(-np.sign(e0) * e)) / abs(e0) * 100.0)
    return {"rise_time_s": rise, "settling_time_s": settle, "overshoot_pct": overshoot}


def compute_time_stats(times_s: np.ndarray) -> dict[str, float | None]:
    """Mean, median, p95, p99, max and first of per-call compute times, in ms (None if not measured)."""
    keys = ("mean", "median", "p95", "p99", "max", "first")
    if times_s.size == 0:
        return dict.fromkeys(keys)
    ms = np.asarray(times_s) * 1e3
    return {
        "mean": float(np.mean(ms)),
        "median": float(np.median(ms)),
        "p95": float(np.percentile(ms, 95)),
        "p99": float(np.percentile(ms, 99)),
        "max": float(np.max(ms)),
        "first": float(ms[0]),
    }


def attitude_metrics(run: Any, saturation: Saturation) -> dict[str, Any]:
    """All metrics of an :class:`~quadctl.sim.attitude.AttitudeRun`.

    Returns L2_x, L2_u (Table 3), their per-axis terms, step metrics per angle,
    peak and saturated fraction per input, and compute-time statistics (ms).
    The effort is measured on the saturated input, the one the plant receives.
    """
    t = run.t
    err = run.ref[None, :3] - run.x[:, :3]
    l2x = l2_state(t, err)
    l2u = l2_held(t, run.u)
    lower, upper = (a[1:] for a in saturation.arrays())
    held = run.u_cmd[:-1]
    sat = (held < lower) | (held > upper)
    out: dict[str, Any] = {
        "L2_x": float(np.sum(l2x)),
        "L2_u": float(np.sum(l2u)),
        "L2_x_axis": dict(zip(ANGLE_NAMES, map(float, l2x))),
        "L2_u_axis": dict(zip(INPUT_NAMES_ATT, map(float, l2u))),
        "step": {name: step_metrics(t, -err[:, i]) for i, name in enumerate(ANGLE_NAMES)},
        "peak_command": dict(zip(INPUT_NAMES_ATT, map(float, np.max(np.abs(run.u_cmd), axis=0)))),
        "saturated_fraction": dict(zip(INPUT_NAMES_ATT, map(float, np.mean(sat, axis=0)))),
        "compute_time_ms": compute_time_stats(run.compute_time_s),
    }
    return out


INPUT_NAMES_ALL = ("U1", "U2", "U3", "U4")
AXES = ("x", "y", "z")


def track_metrics(run: Any, position_ref: np.ndarray, saturation: Saturation, transient_s: float = 1.0) -> dict[str, Any]:
    """All metrics of a :class:`~quadctl.sim.closed_loop.TrackRun`.

    ``position_ref`` (n+1, 3) is the trajectory's position on the run's grid
    (the integral of the velocity reference), in m. Velocity errors are
    v_ref - v in m/s; their RMS over the whole run and after ``transient_s``
    seconds, and their largest magnitude after it. The position error is the
    distance |p - p_ref| in m. Inputs: L2 norm and peak of each of U1..U4 and
    the fraction of steps where the saturation changed the command. The
    attitude error is the outer loop's attitude reference held over each
    step after ``transient_s`` minus the attitude at the step's start; its RMS
    norm over (phi, theta, psi), in deg.
    """
    t = run.t
    verr = run.vref - run.x[:, 3:6]
    late = t >= transient_s
    perr = run.x[:, 0:3] - position_ref
    dist = np.linalg.norm(perr, axis=1)
    lower, upper = saturation.arrays()
    held = run.u_cmd[:-1]
    sat = (held < lower) | (held > upper)
    rms = np.sqrt(np.mean(verr**2, axis=0))
    rms_late = np.sqrt(np.mean(verr[late] ** 2, axis=0)) if late.any() else np.full(3, np.nan)
    max_late = np.max(np.abs(verr[late]), axis=0) if late.any() else np.full(3, np.nan)
    # The attitude controller's tracking: the reference held over step k against the state at t_k.
    steps_late = late[:-1]
    att_err = run.att_ref[:-1][steps_late] - run.x[:-1, 6:9][steps_late]
    att_rms = float(np.rad2deg(np.sqrt(np.mean(np.sum(att_err**2, axis=1))))) if steps_late.any() else np.nan
    return {
        "velocity_rms": dict(zip(AXES, map(float, rms))),
        "velocity_rms_after_transient": dict(zip(AXES, map(float, rms_late))),
        "velocity_max_error_after_transient": dict(zip(AXES, map(float, max_late))),
        "transient_s": transient_s,
        "position_error_rms": float(np.sqrt(np.mean(dist**2))),
        "position_error_final": float(dist[-1]),
        "position_error_rms_axis": dict(zip(AXES, map(float, np.sqrt(np.mean(perr**2, axis=0))))),
        "L2_u": dict(zip(INPUT_NAMES_ALL, map(float, l2_held(t, run.u)))),
        "peak_command": dict(zip(INPUT_NAMES_ALL, map(float, np.max(np.abs(run.u_cmd), axis=0)))),
        "saturated_fraction": dict(zip(INPUT_NAMES_ALL, map(float, np.mean(sat, axis=0)))),
        "max_tilt_deg": float(np.rad2deg(np.max(np.abs(run.x[:, 6:8])))),
        "attitude_error_rms_deg_after_transient": att_rms,
        "compute_time_ms": compute_time_stats(run.compute_time_s),
    }


__all__ = ["attitude_metrics", "track_metrics", "compute_time_stats", "l2_held", "l2_state", "step_metrics"]
