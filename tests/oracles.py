"""Independent computations of the metrics from a run's log, for the tests.

quadctl accumulates every metric inside its compiled loops
(:mod:`quadctl.metrics`); these functions compute the same quantities the
plain way, from the logged arrays with numpy (the trapezoidal rule from
numpy, masks over the whole series), so that the tests compare two
implementations written differently. Equal to rounding: sums are taken in
another order.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def l2_state(t: np.ndarray, s: np.ndarray) -> np.ndarray:
    """L2 norm of sampled signals s (n,) or (n, k) over time t (n,), trapezoidal rule."""
    return np.sqrt(np.trapezoid(np.asarray(s, dtype=float) ** 2, t, axis=0))


def l2_held(t: np.ndarray, u: np.ndarray) -> np.ndarray:
    """L2 norm of zero-order-held inputs u (n,) or (n, k): u[k] holds over [t_k, t_k+1)."""
    u = np.asarray(u, dtype=float)
    return np.sqrt(np.tensordot(np.diff(t), u[:-1] ** 2, axes=(0, 0)))


def step_metrics(t: np.ndarray, e: np.ndarray) -> dict[str, float]:
    """Rise time, 2 % settling time (s) and overshoot (%) of an error e (n,) regulated to 0 (NaN: undefined)."""
    e0 = float(e[0])
    if e0 == 0.0:
        return {"rise_time_s": math.nan, "settling_time_s": math.nan, "overshoot_pct": math.nan}
    mag = np.abs(e)
    below90, below10 = np.flatnonzero(mag <= 0.9 * abs(e0)), np.flatnonzero(mag <= 0.1 * abs(e0))
    rise = float(t[below10[0]] - t[below90[0]]) if below90.size and below10.size else math.nan
    outside = np.flatnonzero(mag > 0.02 * abs(e0))
    if outside.size == 0:
        settle = 0.0
    elif outside[-1] == len(t) - 1:
        settle = math.nan
    else:
        settle = float(t[outside[-1] + 1])
    overshoot = max(0.0, float(np.max(-np.sign(e0) * e)) / abs(e0) * 100.0)
    return {"rise_time_s": rise, "settling_time_s": settle, "overshoot_pct": overshoot}


def _outside(u: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    return (u < lower) | (u > upper)


def attitude_metrics_from_log(run: Any, lower3: np.ndarray, upper3: np.ndarray) -> dict[str, float]:
    """Every metric of the attitude table from an AttitudeRun's log (timing and solver entries left out)."""
    t, x = run.t, run.x
    err = x[:, :3] - run.ref[None, :3]
    l2x = l2_state(t, err)
    l2u = l2_held(t, run.u)
    held_cmd, held_u = run.u_cmd[:-1], run.u[:-1]
    out: dict[str, float] = {"L2_x": float(l2x.sum()), "L2_u": float(l2u.sum()), "t_end": float(t[-1])}
    for i, ang in enumerate(("phi", "theta", "psi")):
        out[f"L2_x_{ang}"] = float(l2x[i])
        for k, v in step_metrics(t, err[:, i]).items():
            out[f"{k}_{ang}"] = v
    sat = _outside(held_cmd, lower3, upper3)
    for i, u in enumerate(("U2", "U3", "U4")):
        out[f"L2_u_{u}"] = float(l2u[i])
        out[f"peak_{u}"] = float(np.max(np.abs(held_u[:, i])))
        out[f"peak_cmd_{u}"] = float(np.max(np.abs(held_cmd[:, i])))
        out[f"saturated_fraction_{u}"] = float(np.mean(sat[:, i]))
    out["saturated_fraction"] = float(np.mean(np.any(sat, axis=1)))
    out["max_tilt_deg"] = float(np.rad2deg(np.max(np.abs(x[:, :2]))))
    return out


def flight_metrics_from_log(
    run: Any, lower: np.ndarray, upper: np.ndarray, transient_s: float = 1.0, event: tuple[float, float] | None = None
) -> dict[str, float]:
    """Every metric of the flight table from a TrackRun's log (timing and solver entries left out)."""
    t, x = run.t, run.x
    verr = run.vref - x[:, 3:6]
    late = t >= transient_s
    dist = np.linalg.norm(x[:, 0:3] - run.pref, axis=1)
    held_cmd, held_u = run.u_cmd[:-1], run.u[:-1]
    sat = _outside(held_cmd, lower, upper)
    out: dict[str, float] = {"t_end": float(t[-1])}
    rms = np.sqrt(np.mean(verr[late] ** 2, axis=0)) if late.any() else np.full(3, np.nan)
    for i, axis in enumerate("xyz"):
        out[f"velocity_rms_{axis}"] = float(rms[i])
    out["velocity_rms"] = float(np.linalg.norm(rms))
    speed_err = np.linalg.norm(verr, axis=1)
    out["velocity_error_max"] = float(np.max(speed_err[late])) if late.any() else math.nan
    out["velocity_rms_flight"] = float(np.sqrt(np.mean(speed_err**2)))
    in_event = np.zeros_like(late) if event is None else (t >= event[0]) & (t < event[1])
    out["velocity_error_max_event"] = float(np.max(speed_err[in_event])) if in_event.any() else math.nan
    out["position_error_rms"] = float(np.sqrt(np.mean(dist**2)))
    out["L2_position"] = float(np.sqrt(np.sum(dist**2) * (t[1] - t[0])))  # every sample weighted by the step dt
    out["position_error_max"] = float(np.max(dist))
    out["position_error_final"] = float(dist[-1])
    dt = np.diff(t)
    for i, u in enumerate(("U1", "U2", "U3", "U4")):
        out[f"L2_{u}"] = float(np.sqrt(np.sum(held_u[:, i] ** 2 * dt)))
        out[f"peak_{u}"] = float(np.max(np.abs(held_u[:, i])))
        out[f"peak_cmd_{u}"] = float(np.max(np.abs(held_cmd[:, i])))
        out[f"saturated_fraction_{u}"] = float(np.mean(sat[:, i]))
    out["saturated_fraction"] = float(np.mean(np.any(sat, axis=1)))
    out["max_tilt_deg"] = float(np.rad2deg(np.max(np.abs(x[:, 6:8]))))
    steps_late = late[:-1]
    att = run.att_ref[:-1][steps_late] - x[:-1, 6:9][steps_late]
    out["attitude_error_rms_deg"] = (
        float(np.rad2deg(np.sqrt(np.mean(np.sum(att**2, axis=1))))) if steps_late.any() else math.nan
    )
    return out


def assert_metrics_close(got: dict[str, float], expected: dict[str, float], rel: float = 1e-10,
                         abs_: float = 1e-12) -> None:
    """Every key of ``expected`` equal in ``got`` to rounding (NaN matching NaN)."""
    for key, value in expected.items():
        g = got[key]
        if math.isnan(value):
            assert math.isnan(g), (key, g)
        else:
            assert g == value or abs(g - value) <= abs_ + rel * abs(value), (key, g, value)
