"""Fixed-step fourth-order Runge-Kutta integration (classic RK4).

The input is held constant over a step (zero-order hold), as in a sampled
control loop. ``f(x, u, prm, out)`` is a compiled model kernel that writes
dx/dt into ``out`` (:func:`quadctl.model.derivatives_into`,
:func:`quadctl.model.attitude_derivatives_into`); ``dt`` is the step in s.

:func:`rk4_step_inplace` is the building block of the compiled simulation
loops (it trusts its arguments). The functions called from Python
(:func:`rk4_step`, :func:`rk4_open_loop`, :func:`rk4_final`,
:func:`rk4_step_batch`) check every argument first (the model kernel, the
shapes, finite values, the step, the number of steps and the memory a log
takes), so that nothing a caller passes reaches compiled code unchecked, and
run a copy compiled for the given model kernel and cached on disk.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from quadctl._compile import higher_order_kernel, specialise
from quadctl.errors import ConfigError


@higher_order_kernel
def rk4_step_inplace(f: Any, x: np.ndarray, u: Any, prm: Any, dt: float, work: np.ndarray) -> None:
    """Advance x in place by one RK4 step; ``work`` is scratch of shape (5, len(x)).

    The allocation-free form the compiled simulation loops use, with a
    compiled model kernel as ``f`` (``quadctl.model.*_kernel``, or a
    ``*_held`` function) and ``u`` and ``prm`` what it takes (an input
    array or a :class:`quadctl.model.HeldInput`; its parameter record). It
    trusts its arguments; from Python, call :func:`rk4_step` and the other
    checked entry points.
    """
    n = x.shape[0]
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    tmp = work[4]
    half = 0.5 * dt
    f(x, u, prm, k1)
    for i in range(n):
        tmp[i] = x[i] + half * k1[i]
    f(tmp, u, prm, k2)
    for i in range(n):
        tmp[i] = x[i] + half * k2[i]
    f(tmp, u, prm, k3)
    for i in range(n):
        tmp[i] = x[i] + dt * k3[i]
    f(tmp, u, prm, k4)
    sixth = dt / 6.0
    for i in range(n):
        x[i] += sixth * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])


#: The model kernel a compiled entry point integrates (bound by :func:`quadctl._compile.specialise`).
F: Any = None


def _step(x, u, prm, dt):  # noqa: ANN001, ANN202
    out = x.copy()
    rk4_step_inplace(F, out, u, prm, dt, np.empty((5, x.shape[0])))
    return out


def _open_loop(x0, u, prm, dt, n_steps):  # noqa: ANN001, ANN202
    xs = np.empty((n_steps + 1, x0.shape[0]))
    x = x0.copy()
    work = np.empty((5, x0.shape[0]))
    xs[0] = x
    for k in range(n_steps):
        rk4_step_inplace(F, x, u, prm, dt, work)
        xs[k + 1] = x
    return xs


def _final(x0, u, prm, dt, n_steps):  # noqa: ANN001, ANN202
    x = x0.copy()
    work = np.empty((5, x0.shape[0]))
    for _ in range(n_steps):
        rk4_step_inplace(F, x, u, prm, dt, work)
    return x


def _step_batch(x, u, prm, dt, work):  # noqa: ANN001, ANN202
    for i in range(x.shape[0]):
        rk4_step_inplace(F, x[i], u[i], prm, dt, work)


#: Most steps a simulator or an integration accepts for one run (refused before anything is allocated).
MAX_STEPS = 50_000_000

#: Largest state log :func:`rk4_open_loop` allocates, in bytes (refused beyond, before allocating).
MAX_LOG_BYTES = 2**31


def _model(f: Any) -> tuple[Any, int, int]:
    """(compiled kernel, state size, input size) of a model function of :mod:`quadctl.model`."""
    from quadctl import model

    models = {
        model.derivatives_into: (model.derivatives_into_kernel, 12, 4),
        model.derivatives_into_kernel: (model.derivatives_into_kernel, 12, 4),
        model.attitude_derivatives_into: (model.attitude_derivatives_into_kernel, 6, 3),
        model.attitude_derivatives_into_kernel: (model.attitude_derivatives_into_kernel, 6, 3),
    }
    if f not in models:
        raise ConfigError(
            f"f must be quadctl.model.derivatives_into (12 states, 4 inputs) or "
            f"quadctl.model.attitude_derivatives_into (6 states, 3 inputs), got {f!r}"
        )
    return models[f]


def _vector(v: Any, size: int, what: str) -> np.ndarray:
    a = np.array(v, dtype=float) if not isinstance(v, np.ndarray) or v.dtype != float else v
    if a.shape != (size,) or not np.all(np.isfinite(a)):
        raise ConfigError(f"{what} must be {size} finite numbers, got shape {np.shape(v)}: {v!r}")
    return np.ascontiguousarray(a)


def _common(f: Any, prm: Any, dt: Any) -> tuple[int, int]:
    """(state size, input size) of ``f``, after checking ``f``, the parameters and the step."""
    from quadctl.model import finite_params

    _, nx, nu = _model(f)
    finite_params(prm)
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not np.isfinite(dt) or dt <= 0:
        raise ConfigError(f"dt must be a finite number of seconds > 0, got {dt!r}")
    return nx, nu


def _checked(f: Any, x: Any, u: Any, prm: Any, dt: Any) -> tuple[np.ndarray, np.ndarray]:
    """The state and input as contiguous float arrays, after checking every argument against ``f``."""
    nx, nu = _common(f, prm, dt)
    return _vector(x, nx, "the state x"), _vector(u, nu, "the input u")


def _checked_batch(f: Any, x: Any, u: Any, prm: Any, dt: Any) -> tuple[np.ndarray, np.ndarray]:
    """A batch's states (N, n), advanced in place, and inputs (N, m), checked against ``f``."""
    nx, nu = _common(f, prm, dt)
    if not isinstance(x, np.ndarray) or x.dtype != float or x.ndim != 2 or x.shape[1] != nx \
            or not x.flags.c_contiguous:
        raise ConfigError(f"x must be a C-contiguous float array of shape (N, {nx}), advanced in place")
    u = np.ascontiguousarray(np.asarray(u, dtype=float))
    if u.shape != (x.shape[0], nu) or not np.all(np.isfinite(u)):
        raise ConfigError(f"u must be {x.shape[0]} x {nu} finite numbers, got shape {u.shape}")
    return x, u


def _steps(n_steps: Any, log_size: int = 0) -> int:
    if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 0:
        raise ConfigError(f"n_steps must be a whole number >= 0, got {n_steps!r}")
    if n_steps > MAX_STEPS or (n_steps + 1) * log_size * 8 > MAX_LOG_BYTES:
        raise ConfigError(f"n_steps = {n_steps} is too many: at most {MAX_STEPS:.3g} steps and a "
                          f"{MAX_LOG_BYTES / 2**30:.0f} GiB log")
    return int(n_steps)


def rk4_step(f: Any, x: Any, u: Any, prm: Any, dt: float) -> np.ndarray:
    """One RK4 step of the model kernel ``f`` from ``x`` over ``dt`` (s) with ``u`` held; the new state."""
    x, u = _checked(f, x, u, prm, dt)
    return specialise(_step, F=_model(f)[0])(x, u, prm, float(dt))


def rk4_open_loop(f: Any, x0: Any, u: Any, prm: Any, dt: float, n_steps: int) -> np.ndarray:
    """Integrate the model kernel ``f`` ``n_steps`` steps of ``dt`` (s) with ``u`` constant.

    ``f``: :func:`quadctl.model.derivatives_into` (x0 of 12 states, u of 4
    inputs) or :func:`quadctl.model.attitude_derivatives_into` (6 and 3).
    Returns the states, shape (n_steps + 1, len(x0)). Every argument is
    checked (ConfigError); the compiled loop is cached on disk.
    """
    x0, u = _checked(f, x0, u, prm, dt)
    return specialise(_open_loop, F=_model(f)[0])(x0, u, prm, float(dt), _steps(n_steps, x0.size))


def rk4_final(f: Any, x0: Any, u: Any, prm: Any, dt: float, n_steps: int) -> np.ndarray:
    """Like :func:`rk4_open_loop` but returns only the final state (no log)."""
    x0, u = _checked(f, x0, u, prm, dt)
    return specialise(_final, F=_model(f)[0])(x0, u, prm, float(dt), _steps(n_steps))


def rk4_step_batch(f: Any, x: np.ndarray, u: Any, prm: Any, dt: float, work: np.ndarray | None = None) -> None:
    """Advance each of N runs in place by one RK4 step: ``x`` (N, n) float array, ``u`` (N, m);
    ``work`` optional scratch of shape (5, n)."""
    x, u = _checked_batch(f, x, u, prm, dt)
    if work is None:
        work = np.empty((5, x.shape[1]))
    elif not isinstance(work, np.ndarray) or work.dtype != float or work.shape != (5, x.shape[1]):
        raise ConfigError(f"work must be a float array of shape (5, {x.shape[1]})")
    specialise(_step_batch, F=_model(f)[0])(x, u, prm, float(dt), work)


__all__ = ["MAX_LOG_BYTES", "MAX_STEPS", "rk4_final", "rk4_open_loop", "rk4_step", "rk4_step_batch"]
