"""The attitude study's closed loop (Section 3.1): attitude controller -> saturation -> plant.

The plant is the nonlinear attitude subsystem, eqs. (12)-(17), with the
gyroscopic term at U1 = m g, integrated by RK4 at step ``dt`` (s). The
controller runs every ``round(Ts / dt)`` steps (its sample time Ts, or every
step when it has none) and its command is held in between (zero-order hold).

Two engines run the same loop: ``"compiled"`` in numba, for controllers that
have a kernel; ``"python"`` uncompiled, calling ``command`` (any controller)
and recording its compute time per call (:mod:`quadctl.sim.common`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadctl._compile import higher_order_kernel, specialise
from quadctl.controllers.base import AttitudeController
from quadctl.errors import ConfigError
from quadctl.integrate import rk4_step_inplace
from quadctl.model import attitude_derivatives_into
from quadctl.params import ModelParams, Saturation
from quadctl.saturation import saturate_into
from quadctl.sim.common import (
    FAILURES,
    STATUS_DIVERGED,
    STATUS_OK,
    RunLog,
    check_timing,
    controller_steps,
    failure_code,
    python_step,
    warm_up,
)


@dataclass(kw_only=True)
class AttitudeRun(RunLog):
    """The log of one attitude run (:class:`~quadctl.sim.common.RunLog`).

    ``x`` (n+1, 6) states; ``u_cmd`` (n+1, 3) controller output (U2, U3, U4);
    ``u`` (n+1, 3) the same after saturation; ``ref`` (9,) the constant
    reference. ``status`` is ``"ok"`` or ``"diverged"``.
    """

    ref: np.ndarray


@higher_order_kernel
def _compiled_loop(step, cparams, cstate, prm, x0, ref, lower, upper, dt, n_steps, every, xs, ucmd, us):  # noqa: ANN001, ANN201
    """The whole attitude loop in numba; returns (last step reached, failure code)."""
    x = x0.copy()
    work = np.empty((5, 6))
    u = np.zeros(3)
    usat = np.zeros(3)
    xs[0] = x
    for k in range(n_steps):
        if k % every == 0:
            step(k * dt, x, ref, cparams, cstate, u)
            saturate_into(u, lower, upper, usat)
        ucmd[k] = u
        us[k] = usat
        rk4_step_inplace(attitude_derivatives_into, x, usat, prm, dt, work)
        xs[k + 1] = x
        code = failure_code(x, 1)
        if code != 0:
            return k + 1, code
    return n_steps, 0


#: Placeholder of :func:`_bound_loop`: the controller step, bound by :func:`quadctl._compile.specialise`.
STEP: Any = None


def _bound_loop(cparams, cstate, prm, x0, ref, lower, upper, dt, n_steps, every, xs, ucmd, us):  # noqa: ANN001, ANN202
    """:func:`_compiled_loop` with the step ``STEP``: compiled and cached on disk per step function."""
    return _compiled_loop(STEP, cparams, cstate, prm, x0, ref, lower, upper, dt, n_steps, every, xs, ucmd, us)


def simulate_attitude(
    controller: AttitudeController,
    prm: ModelParams,
    saturation: Saturation,
    x0: np.ndarray,
    duration: float,
    dt: float,
    ref: np.ndarray | None = None,
    engine: str = "auto",
) -> AttitudeRun:
    """Run the attitude study's loop from ``x0`` (6,) for ``duration`` s at step ``dt`` s.

    ``ref`` (9,) defaults to zero (regulation, Section 3.1). ``engine`` is
    ``"compiled"``, ``"python"`` or ``"auto"`` (compiled when the controller
    has a kernel).
    """
    if engine not in ("auto", "compiled", "python"):
        raise ConfigError(f"engine {engine!r} is unknown; allowed: auto, compiled, python")
    n = check_timing(duration, dt)
    every = controller_steps(controller, dt)
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (6,) or not np.all(np.isfinite(x0)):
        raise ConfigError(f"initial attitude state must be 6 finite numbers, got {x0!r}")
    r = np.zeros(9) if ref is None else np.asarray(ref, dtype=float)
    if r.shape != (9,) or not np.all(np.isfinite(r)):
        raise ConfigError(f"attitude reference must be 9 finite numbers, got {r!r}")
    lower, upper = (a[1:] for a in saturation.arrays())
    controller.reset(every * dt)
    kern = controller.kernel() if engine != "python" else None
    if engine == "compiled" and kern is None:
        raise ConfigError(f"controller {controller.name!r} has no compiled kernel; use engine='python'")

    xs = np.full((n + 1, 6), np.nan)
    ucmd = np.full((n + 1, 3), np.nan)
    us = np.full((n + 1, 3), np.nan)
    times = np.zeros(0)
    start = time.perf_counter()
    if kern is not None:
        reached, code = specialise(_bound_loop, STEP=kern.step)(
            kern.params, kern.state, prm, x0, r, lower, upper, dt, n, every, xs, ucmd, us
        )
    else:
        warm_up(controller, x0, r, every * dt)
        step, calls = python_step(controller)
        start = time.perf_counter()
        reached, code = _compiled_loop.py_func(
            step, (), np.zeros(0), prm, x0, r, lower, upper, dt, n, every, xs, ucmd, us
        )
        times = np.array(calls)
    wall = time.perf_counter() - start
    if reached > 0:
        ucmd[reached] = ucmd[reached - 1]
        us[reached] = us[reached - 1]
    end = reached + 1
    t = np.arange(end) * dt
    return AttitudeRun(
        t=t,
        x=xs[:end],
        u_cmd=ucmd[:end],
        u=us[:end],
        ref=r,
        dt=dt,
        controller_period=every * dt,
        status=STATUS_OK if code == 0 else STATUS_DIVERGED,
        reason="" if code == 0 else f"{FAILURES[code]} at t = {reached * dt:.4f} s",
        compute_time_s=times,
        wall_time_s=wall,
    )


def paper_initial_state() -> np.ndarray:
    """Section 3.1: roll, pitch, yaw 20 deg; p, q, r 10 rad/s."""
    return np.array([np.deg2rad(20.0)] * 3 + [10.0] * 3)


__all__ = ["AttitudeRun", "paper_initial_state", "simulate_attitude"]
