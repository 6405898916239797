"""Velocity references for the outer loop: eqs. (62)-(64) and user trajectories.

A trajectory is an object with

* ``name`` (str);
* ``velocity(t)``: t (n,) in s -> (n, 3) inertial velocity reference
  (X', Y', Z') in m/s, Z down (a climb has Z' < 0);
* ``position(t)``: t (n,) in s -> (n, 3) position in m, the integral of the
  velocity from t = 0 plus the position at t = 0 (``start``, the origin unless
  stated).

and, for a stack that closes the position loop itself (:mod:`quadctl.stacks`),

* ``flat(t)``: t (n,) -> (n, 18) flat outputs: position, velocity, acceleration, jerk
  and snap (each X, Y, Z) and the yaw reference with its rate and acceleration
  (:data:`FLAT_COLUMNS`); closed forms for the built-ins, central differences of
  ``velocity`` by default (:data:`FLAT_STEP`), yaw 0 as the paper's psi_ref.

All accept a float or a 1-D array (a float is one sample) and are vectorised:
the closed-loop simulator samples ``velocity`` once on its outer-loop time
grid and hands the (n, 3) array to its compiled loop.

To add a trajectory, either subclass :class:`Trajectory` and implement
``velocity`` (``position`` then defaults to a numerical integral; override it
with a closed form when there is one), or wrap a function::

    spiral = from_callable(lambda t: (np.cos(t), np.sin(t), -0.5 + 0 * t), "spiral")

and, to make it available by name, ``TRAJECTORIES["spiral"] = lambda: spiral``.
Tabulated trajectories come from CSV files, :func:`from_csv`.

Built-ins, Section 2.2.7 with Table 1 defaults (f_x = f_y = 1 1/s,
a = -1 m/s): ``helix`` (:class:`AscentHelix`, trajectory 1) and
``complex-helix`` (:class:`ComplexAscentHelix`, trajectory 2); beyond the paper,
for position stacks, :class:`Lissajous` paths: ``circle``, ``figure-eight`` and
``lissajous``, and a :class:`MinimumSnap` path through waypoints, ``waypoints``; and ``hover``
(the origin held, zero velocity: a Lissajous path of zero amplitude), the reference of the
small-signal studies at hover (docs/margins.md).
"""

from __future__ import annotations

import csv
import io
import math
import os
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadctl.config import param, section
from quadctl.errors import ConfigError

#: Sub-interval length (s) of the default numerical integration in :meth:`Trajectory.position`.
MAX_INTEGRATION_STEP = 0.01

# 4-point Gauss-Legendre rule on [0, 1]: exact for polynomials of degree <= 7.
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(4)
_GL_NODES = 0.5 * (_GL_NODES + 1.0)
_GL_WEIGHTS = 0.5 * _GL_WEIGHTS


#: The columns of a flat-output sample (:meth:`Trajectory.flat`), the order :mod:`quadctl.stacks.se3` reads.
FLAT_COLUMNS: tuple[str, ...] = (
    "X", "Y", "Z", "Xd", "Yd", "Zd", "Xdd", "Ydd", "Zdd", "Xddd", "Yddd", "Zddd", "Xdddd", "Ydddd", "Zdddd",
    "psi", "psid", "psidd")

#: Step (s) of the default :meth:`Trajectory.flat`: central differences of the velocity, whose truncation
#: error (~h^4 for the snap) and round-off (~eps / h^3) balance near 1e-2 s.
FLAT_STEP = 1e-2

# Central-difference weights on offsets -3h..3h: the first and second derivatives to order h^6, the third
# to order h^4 (each exact on polynomials of degree 6 and 6 and 4).
_D1 = np.array([-1.0, 9.0, -45.0, 0.0, 45.0, -9.0, 1.0]) / 60.0
_D2 = np.array([2.0, -27.0, 270.0, -490.0, 270.0, -27.0, 2.0]) / 180.0
_D3 = np.array([1.0, -8.0, 13.0, 0.0, -13.0, 8.0, -1.0]) / 8.0


def as_times(t: float | np.ndarray) -> np.ndarray:
    """t as a 1-D float64 array of finite times in s (a float becomes one sample)."""
    arr = np.atleast_1d(np.asarray(t, dtype=float))
    if arr.ndim != 1:
        raise ValueError(f"times must be a float or a 1-D array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"times must be finite, got {arr[~np.isfinite(arr)][0]!r}")
    return arr


class Trajectory(ABC):
    """A velocity reference (m/s, inertial, Z down) and its position (m).

    Subclasses set ``name`` and implement :meth:`velocity`; ``start`` is the
    position at t = 0 (m); ``end_time`` the last time it is defined at (s;
    infinite unless it is a table).
    """

    name: str = "trajectory"
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    end_time: float = math.inf

    def check_covers(self, duration: float, where: str = "duration") -> None:
        """ConfigError unless the trajectory is defined over a flight of ``duration`` s (named ``where``)."""
        if duration > self.end_time * (1.0 + 1e-9):
            source = getattr(self, "source", "")
            raise ConfigError(
                f"{where} = {duration:g} s, but trajectory {self.name!r}{f' ({source})' if source else ''} ends "
                f"at {self.end_time:g} s; extend its table or shorten the flight"
            )

    @abstractmethod
    def velocity(self, t: float | np.ndarray) -> np.ndarray:
        """Velocity reference (n, 3) in m/s at times t (n,) in s."""

    def position(self, t: float | np.ndarray) -> np.ndarray:
        """Position (n, 3) in m: ``start`` + the integral of :meth:`velocity` from 0 to t.

        This default integrates numerically: composite 4-point Gauss-Legendre
        on sub-intervals of at most :data:`MAX_INTEGRATION_STEP` s between the
        sorted query times (exact for velocities polynomial of degree <= 7 on
        each sub-interval). Override it when a closed form exists.
        """
        t = as_times(t)
        knots = np.unique(np.concatenate(([0.0], t)))
        counts = np.maximum(1, np.ceil(np.diff(knots) / MAX_INTEGRATION_STEP).astype(int))
        edges = np.concatenate(
            [np.linspace(a, b, n, endpoint=False) for a, b, n in zip(knots[:-1], knots[1:], counts, strict=True)]
            + [knots[-1:]]
        )
        h = np.diff(edges)
        nodes = (edges[:-1, None] + h[:, None] * _GL_NODES[None, :]).ravel()
        v = self.velocity(nodes).reshape(h.size, _GL_NODES.size, 3)
        steps = h[:, None] * np.einsum("k,ikj->ij", _GL_WEIGHTS, v)
        at_edges = np.vstack((np.zeros((1, 3)), np.cumsum(steps, axis=0)))
        at_knots = at_edges[np.concatenate(([0], np.cumsum(counts)))]
        at_knots -= at_knots[np.searchsorted(knots, 0.0)]
        return np.asarray(self.start, dtype=float) + at_knots[np.searchsorted(knots, t)]

    def flat(self, t: float | np.ndarray) -> np.ndarray:
        """Flat outputs (n, 18) at times t (n,): :data:`FLAT_COLUMNS`, in m, m/s, ..., m/s^4, rad, rad/s, rad/s^2.

        This default takes :meth:`position` and :meth:`velocity` and the acceleration, jerk and snap by
        central differences of the velocity with step :data:`FLAT_STEP` (1e-6 of the derivative's scale
        or better for smooth references; a reference with a kink has no finite jerk there, and
        this returns the difference quotient); the yaw reference is 0 (the paper's psi_ref). A trajectory
        that ends (a finite ``end_time``) is differenced within [0, end_time]: within 3 :data:`FLAT_STEP`
        of either end its derivatives are those 3 steps inside. Override it with a closed form when there
        is one.
        """
        t = as_times(t)
        h = FLAT_STEP
        offsets = np.arange(-3, 4) * h
        centre = t if math.isinf(self.end_time) else np.clip(t, 3 * h, max(3 * h, self.end_time - 3 * h))
        v = self.velocity((centre[:, None] + offsets[None, :]).ravel()).reshape(t.size, offsets.size, 3)
        acc = np.einsum("k,nkj->nj", _D1, v) / h
        jerk = np.einsum("k,nkj->nj", _D2, v) / h**2
        snap = np.einsum("k,nkj->nj", _D3, v) / h**3
        return np.column_stack((self.position(t), self.velocity(t), acc, jerk, snap, np.zeros((t.size, 3))))


def _sinusoid_derivatives(amplitude: float, w: float, phase: float, t: np.ndarray, cosine: bool = False
                          ) -> list[np.ndarray]:
    """amplitude sin(w t + phase) (or cos) and its first four time derivatives, each (n,):
    d^k/dt^k sin(w t + c) = w^k sin(w t + c + k pi / 2)."""
    base = phase + (math.pi / 2 if cosine else 0.0)
    return [amplitude * w**k * np.sin(w * t + base + k * math.pi / 2) for k in range(5)]


def _flat_of(columns: list[list[np.ndarray]], start: tuple[float, float, float], t: np.ndarray) -> np.ndarray:
    """Flat outputs from each axis's position and four derivatives (columns[axis][order]), plus ``start``,
    yaw 0."""
    out = np.zeros((t.size, 18))
    for axis in range(3):
        for order in range(5):
            out[:, 3 * order + axis] = columns[axis][order]
        out[:, axis] += start[axis]
    return out


def _start_param() -> Any:
    return param(default=(0.0, 0.0, 0.0), unit="m", doc="position (X, Y, Z) at t = 0", length=3)


@dataclass(frozen=True)
class _Helix(Trajectory):
    """The parameters both helices of Section 2.2.7 share (Table 1 defaults)."""

    fx: float = param(default=1.0, unit="1/s", doc="frequency f_x of the X component, Table 1", gt=0.0)
    fy: float = param(default=1.0, unit="1/s", doc="frequency f_y of the Y component, Table 1", gt=0.0)
    climb_rate: float = param(default=-1.0, unit="m/s", doc="climb velocity a = Z' (Z down: negative climbs), Table 1")
    start: tuple[float, float, float] = _start_param()


@section()
class AscentHelix(_Helix):
    """Trajectory 1, the ascent helix, eqs. (62)-(64) with superscript 1::

        X' = -f_x sin(f_x t),   Y' = f_y cos(f_y t),   Z' = a

    Closed-form position from ``start`` (X0, Y0, Z0)::

        X = X0 + cos(f_x t) - 1,   Y = Y0 + sin(f_y t),   Z = Z0 + a t

    (a circle of radius 1 m when f_x = f_y, centred at (X0 - 1, Y0)).
    """

    name = "helix"  # unannotated: the class's name, not a field of the section

    def velocity(self, t: float | np.ndarray) -> np.ndarray:  # noqa: D102
        t = as_times(t)
        fx, fy = self.fx, self.fy
        return np.column_stack((-fx * np.sin(fx * t), fy * np.cos(fy * t), np.full_like(t, self.climb_rate)))

    def position(self, t: float | np.ndarray) -> np.ndarray:  # noqa: D102
        t = as_times(t)
        rel = np.column_stack((np.cos(self.fx * t) - 1.0, np.sin(self.fy * t), self.climb_rate * t))
        return np.asarray(self.start, dtype=float) + rel

    def flat(self, t: float | np.ndarray) -> np.ndarray:  # noqa: D102  (closed form of the default)
        t = as_times(t)
        x = _sinusoid_derivatives(1.0, self.fx, 0.0, t, cosine=True)
        x[0] = x[0] - 1.0
        zero = np.zeros_like(t)
        z = [self.climb_rate * t, np.full_like(t, self.climb_rate), zero, zero, zero]
        return _flat_of([x, _sinusoid_derivatives(1.0, self.fy, 0.0, t), z], self.start, t)


@section()
class ComplexAscentHelix(_Helix):
    """Trajectory 2, the complex ascent helix, eqs. (62)-(64) with superscript 2, as printed::

        X' = -f_x sin(f_x t) - 2 f_x sin(f_x t) cos(f_x t)
        Y' =  f_y cos(f_y t) + 2 f_y cos(f_y t) sin(f_y t)
        Z' = a

    Since 2 sin cos = sin(2 .), the closed-form position from ``start`` is::

        X = X0 + cos(f_x t) - 1 + (cos(2 f_x t) - 1) / 2
        Y = Y0 + sin(f_y t) + (1 - cos(2 f_y t)) / 2
        Z = Z0 + a t
    """

    name = "complex-helix"  # unannotated: the class's name, not a field of the section

    def velocity(self, t: float | np.ndarray) -> np.ndarray:  # noqa: D102
        t = as_times(t)
        fx, fy = self.fx, self.fy
        sx, cx = np.sin(fx * t), np.cos(fx * t)
        sy, cy = np.sin(fy * t), np.cos(fy * t)
        return np.column_stack(
            (-fx * sx - 2.0 * fx * sx * cx, fy * cy + 2.0 * fy * cy * sy, np.full_like(t, self.climb_rate))
        )

    def position(self, t: float | np.ndarray) -> np.ndarray:  # noqa: D102
        t = as_times(t)
        x = np.cos(self.fx * t) - 1.0 + 0.5 * (np.cos(2.0 * self.fx * t) - 1.0)
        y = np.sin(self.fy * t) + 0.5 * (1.0 - np.cos(2.0 * self.fy * t))
        return np.asarray(self.start, dtype=float) + np.column_stack((x, y, self.climb_rate * t))

    def flat(self, t: float | np.ndarray) -> np.ndarray:  # noqa: D102  (closed form of the default)
        t = as_times(t)
        x1 = _sinusoid_derivatives(1.0, self.fx, 0.0, t, cosine=True)
        x2 = _sinusoid_derivatives(0.5, 2.0 * self.fx, 0.0, t, cosine=True)
        y1 = _sinusoid_derivatives(1.0, self.fy, 0.0, t)
        y2 = _sinusoid_derivatives(-0.5, 2.0 * self.fy, 0.0, t, cosine=True)
        x = [a + b for a, b in zip(x1, x2, strict=True)]
        y = [a + b for a, b in zip(y1, y2, strict=True)]
        x[0] = x[0] - 1.5
        y[0] = y[0] + 0.5
        zero = np.zeros_like(t)
        z = [self.climb_rate * t, np.full_like(t, self.climb_rate), zero, zero, zero]
        return _flat_of([x, y, z], self.start, t)


@section()
class Lissajous(Trajectory):
    """A smooth closed path for position stacks: each axis A sin(w t + phase) about a centre::

        X = X_c + A_x sin(w_x t + phi_x),   Y = Y_c + A_y sin(w_y t + phi_y),   Z = Z_c + A_z sin(w_z t + phi_z)

    with every derivative in closed form (:meth:`flat`). ``start`` is the position at t = 0 (the centre
    is ``start`` minus the offsets at t = 0). The built-ins: ``circle`` (radius 1 m at 1 rad/s in the X-Y
    plane), ``figure-eight`` (Y at twice X's frequency) and ``lissajous`` (3:2 with a vertical
    oscillation); the yaw reference is 0.
    """

    amplitude: tuple[float, float, float] = param(default=(1.0, 1.0, 0.0), unit="m", doc="A_x, A_y, A_z",
                                                  length=3)
    frequency: tuple[float, float, float] = param(default=(1.0, 1.0, 1.0), unit="rad/s", doc="w_x, w_y, w_z",
                                                  length=3, min=0.0)
    phase: tuple[float, float, float] = param(default=(math.pi / 2, 0.0, 0.0), unit="rad", doc="phi_x, phi_y, phi_z",
                                              length=3)
    start: tuple[float, float, float] = _start_param()
    name: str = param(default="lissajous", doc="the trajectory's name in outputs")

    def _axes(self, t: np.ndarray) -> list[list[np.ndarray]]:
        out = []
        for a, w, c, s0 in zip(self.amplitude, self.frequency, self.phase, self.start, strict=True):
            d = _sinusoid_derivatives(a, w, c, t)
            d[0] = d[0] - a * math.sin(c) + s0
            out.append(d)
        return out

    def velocity(self, t: float | np.ndarray) -> np.ndarray:  # noqa: D102
        t = as_times(t)
        return np.column_stack([ax[1] for ax in self._axes(t)])

    def position(self, t: float | np.ndarray) -> np.ndarray:  # noqa: D102
        t = as_times(t)
        return np.column_stack([ax[0] for ax in self._axes(t)])

    def flat(self, t: float | np.ndarray) -> np.ndarray:  # noqa: D102  (closed form of the default)
        t = as_times(t)
        return _flat_of(self._axes(t), (0.0, 0.0, 0.0), t)


class CallableTrajectory(Trajectory):
    """A trajectory from a function t -> (vx, vy, vz) in m/s; build it with :func:`from_callable`."""

    def __init__(
        self,
        fn: Callable[[Any], Any],
        name: str,
        start: tuple[float, float, float] = (0.0, 0.0, 0.0),
        vectorized: bool = True,
    ) -> None:
        self.fn = fn
        self.name = name
        self.start = tuple(float(s) for s in start)  # type: ignore[assignment]
        self.vectorized = vectorized

    def velocity(self, t: float | np.ndarray) -> np.ndarray:  # noqa: D102
        t = as_times(t)
        if self.vectorized:
            v = self._components(self.fn(t), t.shape)
        else:
            v = np.array([self._components(self.fn(float(ti)), ()) for ti in t]).reshape(t.size, 3)
        bad = ~np.all(np.isfinite(v), axis=1)
        if bad.any():
            raise ConfigError(
                f"trajectory {self.name!r}: velocity is not finite at t = {t[bad][0]:g} s: {v[bad][0]}"
            )
        return v

    def _components(self, value: Any, shape: tuple[int, ...]) -> np.ndarray:
        """(vx, vy, vz), each scalar or of ``shape``, as an array of shape + (3,)."""
        try:
            parts = [np.broadcast_to(np.asarray(c, dtype=float), shape) for c in value]
        except (TypeError, ValueError):
            parts = []
        if len(parts) != 3:
            raise ConfigError(
                f"trajectory {self.name!r}: the function must return (vx, vy, vz) in m/s, each a number or "
                f"an array shaped like t {shape}; got {value!r}"
            )
        return np.stack(parts, axis=-1)


def from_callable(
    fn: Callable[[Any], Any],
    name: str,
    start: tuple[float, float, float] = (0.0, 0.0, 0.0),
    vectorized: bool = True,
) -> Trajectory:
    """A trajectory from a velocity function ``fn(t) -> (vx, vy, vz)`` in m/s.

    With ``vectorized`` (the default) ``fn`` receives a 1-D array of times (s)
    and returns three numbers or arrays shaped like it; otherwise it is
    called once per time with a float. ``start`` is the position (m) at t = 0;
    the position is the numerical integral of the velocity
    (:meth:`Trajectory.position`). A non-finite velocity raises
    :class:`ConfigError` naming the trajectory and the time.
    """
    return CallableTrajectory(fn, name, start, vectorized)


class _Tabulated(Trajectory):
    """Samples (n, 3) at times t (n,) in s: shared checks; defined on [t[0], t[-1]] = [0, t_end] only."""

    #: Times this far beyond the last sample (s, relative to max(1, t_end)) are
    #: taken as the last sample: a time grid k dt may overshoot by rounding.
    END_TOLERANCE = 1e-9

    def __init__(self, name: str, t: np.ndarray, samples: np.ndarray, source: str) -> None:
        t = np.asarray(t, dtype=float)
        samples = np.asarray(samples, dtype=float)
        if (
            t.ndim != 1
            or t.size < 2
            or samples.shape != (t.size, 3)
            or not np.all(np.isfinite(t))
            or not np.all(np.isfinite(samples))
            or t[0] != 0.0
            or np.any(np.diff(t) <= 0.0)
        ):
            raise ConfigError(
                f"trajectory {name!r} ({source}): expected times t (n,) in s, n >= 2, strictly increasing "
                f"from 0, and finite samples (n, 3); got t of shape {t.shape}, "
                f"samples of shape {samples.shape}"
            )
        self.name = name
        self.t = t
        self.samples = samples
        self.source = source
        self.end_time = float(t[-1])

    def _in_range(self, t: float | np.ndarray) -> np.ndarray:
        t = as_times(t)
        t0, t1 = self.t[0], self.t[-1]
        tol = self.END_TOLERANCE * max(1.0, abs(t1))
        outside = (t < t0 - tol) | (t > t1 + tol)
        if outside.any():
            raise ConfigError(
                f"trajectory {self.name!r} ({self.source}) is defined for {t0:g} s <= t <= {t1:g} s; "
                f"asked for t = {t[outside][0]:g} s (extend the table to cover the simulation)"
            )
        return np.clip(t, t0, t1)


class PiecewiseLinearVelocity(_Tabulated):
    """Velocity samples v (n, 3) in m/s at times t (n,) in s, linear in between.

    The position is the exact integral of that piecewise-linear velocity from
    ``start`` (m) at t[0] = 0 s. Outside [t[0], t[-1]] both raise
    :class:`ConfigError`.
    """

    def __init__(
        self,
        name: str,
        t: np.ndarray,
        v: np.ndarray,
        start: tuple[float, float, float] = (0.0, 0.0, 0.0),
        source: str = "<array>",
    ) -> None:
        super().__init__(name, t, v, source)
        self.start = tuple(float(s) for s in start)  # type: ignore[assignment]
        h = np.diff(self.t)[:, None]
        v = self.samples
        self._p = np.vstack((np.zeros((1, 3)), np.cumsum(0.5 * h * (v[1:] + v[:-1]), axis=0)))

    def velocity(self, t: float | np.ndarray) -> np.ndarray:  # noqa: D102
        t = self._in_range(t)
        return np.column_stack([np.interp(t, self.t, self.samples[:, j]) for j in range(3)])

    def position(self, t: float | np.ndarray) -> np.ndarray:  # noqa: D102
        t = self._in_range(t)
        i = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.t.size - 2)
        tau = (t - self.t[i])[:, None]
        h = (self.t[i + 1] - self.t[i])[:, None]
        v0, v1 = self.samples[i], self.samples[i + 1]
        rel = self._p[i] + v0 * tau + 0.5 * (v1 - v0) * tau**2 / h
        return np.asarray(self.start, dtype=float) + rel

    def flat(self, t: float | np.ndarray) -> np.ndarray:  # noqa: D102  (closed form: a piecewise-constant acceleration)
        t = self._in_range(t)
        i = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.t.size - 2)
        acc = (self.samples[i + 1] - self.samples[i]) / (self.t[i + 1] - self.t[i])[:, None]
        zero = np.zeros((t.size, 3))
        return np.column_stack((self.position(t), self.velocity(t), acc, zero, zero, zero))


class SplinePosition(_Tabulated):
    """Position samples p (n, 3) in m at times t (n,) in s, through a cubic spline.

    ``scipy.interpolate.CubicSpline`` with the not-a-knot end conditions (no
    assumption on the end velocities; two samples give a straight line, three
    a parabola). The velocity is the spline's derivative, so position and
    velocity agree exactly; the position passes through the samples and
    ``start`` is the first sample. Outside [t[0], t[-1]] both raise
    :class:`ConfigError`.
    """

    def __init__(self, name: str, t: np.ndarray, p: np.ndarray, source: str = "<array>") -> None:
        super().__init__(name, t, p, source)
        self.start = tuple(float(s) for s in self.samples[0])  # type: ignore[assignment]
        from scipy.interpolate import CubicSpline  # scipy.interpolate costs 0.3 s to import: only here

        self._spline = CubicSpline(self.t, self.samples, axis=0)
        self._dspline = self._spline.derivative()

    def velocity(self, t: float | np.ndarray) -> np.ndarray:  # noqa: D102
        return self._dspline(self._in_range(t))

    def position(self, t: float | np.ndarray) -> np.ndarray:  # noqa: D102
        return self._spline(self._in_range(t))

    def flat(self, t: float | np.ndarray) -> np.ndarray:  # noqa: D102  (the spline's own derivatives; snap 0)
        t = self._in_range(t)
        return np.column_stack((*(self._spline(t, nu=k) for k in range(4)), np.zeros((t.size, 6))))


#: Degree of the minimum-snap pieces: the Euler-Lagrange equation of the snap's integral is d^8 x / dt^8 = 0.
_SNAP_DEGREE = 7


def _derivative_row(tau: float, order: int) -> np.ndarray:
    """The row r with r @ c = d^order/dtau^order of sum_i c_i tau^i, i = 0..7, at ``tau``."""
    row = np.zeros(_SNAP_DEGREE + 1)
    for i in range(order, _SNAP_DEGREE + 1):
        row[i] = math.factorial(i) / math.factorial(i - order) * tau ** (i - order)
    return row


class MinimumSnap(_Tabulated):
    """The minimum-snap path through waypoints p (n, 3) in m at times t (n,) in s, at rest at both ends.

    It minimises the integral of the squared snap (the fourth derivative), summed over the axes,
    subject to passing through every waypoint at its time and to zero velocity, acceleration and jerk
    at the first and the last (Mellinger and Kumar 2011, section V, with the times fixed). That
    quadratic programme with equality constraints has one solution, found here in closed form: on each
    interval a polynomial of degree 7 (its Euler-Lagrange equation), its derivatives 1 to 6 continuous
    at every inner waypoint (the programme's natural conditions): one linear system of 8 (n - 1)
    unknowns per axis (tests/unit/test_trajectories.py checks it against the programme solved as a QP
    from its KKT system). Every derivative up to snap is the polynomials' (:meth:`flat`); ``start`` is
    the first waypoint. Outside [t[0], t[-1]] it raises :class:`ConfigError`.
    """

    def __init__(self, name: str, t: np.ndarray, p: np.ndarray, source: str = "<array>") -> None:
        super().__init__(name, t, p, source)
        self.start = tuple(float(v) for v in self.samples[0])  # type: ignore[assignment]
        h = np.diff(self.t)
        m = h.size
        n_c = _SNAP_DEGREE + 1
        a = np.zeros((n_c * m, n_c * m))
        rhs = np.zeros((n_c * m, 3))
        row = 0
        for j in range(m):  # each piece through its two waypoints (local time tau in [0, h_j])
            a[row, n_c * j:n_c * (j + 1)] = _derivative_row(0.0, 0)
            rhs[row] = self.samples[j]
            a[row + 1, n_c * j:n_c * (j + 1)] = _derivative_row(h[j], 0)
            rhs[row + 1] = self.samples[j + 1]
            row += 2
        for j in range(m - 1):  # derivatives 1..6 continuous at the inner waypoints
            for order in range(1, 7):
                a[row, n_c * j:n_c * (j + 1)] = _derivative_row(h[j], order)
                a[row, n_c * (j + 1):n_c * (j + 2)] = -_derivative_row(0.0, order)
                row += 1
        for order in range(1, 4):  # at rest at both ends
            a[row, 0:n_c] = _derivative_row(0.0, order)
            a[row + 1, n_c * (m - 1):] = _derivative_row(h[-1], order)
            row += 2
        self._coeffs = np.linalg.solve(a, rhs).reshape(m, n_c, 3)  # piece, power, axis

    def derivative(self, t: float | np.ndarray, order: int) -> np.ndarray:
        """The ``order``-th time derivative (n, 3) of the position at times t (n,) (m/s^order)."""
        t = self._in_range(t)
        i = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.t.size - 2)
        tau = t - self.t[i]
        out = np.zeros((t.size, 3))
        for k in range(order, _SNAP_DEGREE + 1):
            out += (math.factorial(k) / math.factorial(k - order) * tau ** (k - order))[:, None] * self._coeffs[i, k]
        return out

    def velocity(self, t: float | np.ndarray) -> np.ndarray:  # noqa: D102
        return self.derivative(t, 1)

    def position(self, t: float | np.ndarray) -> np.ndarray:  # noqa: D102
        return self.derivative(t, 0)

    def flat(self, t: float | np.ndarray) -> np.ndarray:  # noqa: D102  (the polynomials' own derivatives)
        t = as_times(t)
        return np.column_stack([*(self.derivative(t, k) for k in range(5)), np.zeros((t.size, 3))])

    def snap_cost(self) -> float:
        """The integral of the squared snap over the path, summed over the axes (m^2 / s^7)."""
        total = 0.0
        for j, hj in enumerate(np.diff(self.t)):
            c = self._coeffs[j]
            for a_ in range(4, _SNAP_DEGREE + 1):
                for b_ in range(4, _SNAP_DEGREE + 1):
                    ka = math.factorial(a_) / math.factorial(a_ - 4)
                    kb = math.factorial(b_) / math.factorial(b_ - 4)
                    power = a_ + b_ - 7
                    total += ka * kb * hj**power / power * float(c[a_] @ c[b_])
        return total


_TIME = "t"
_VELOCITY_COLUMNS = ("vx", "vy", "vz")
_POSITION_COLUMNS = ("x", "y", "z")
_CSV_ALLOWED = "columns t (s) and either vx, vy, vz (m/s) or x, y, z (m)"


def from_csv(path: str | Path, name: str | None = None) -> Trajectory:
    """A trajectory from a CSV file with a header row.

    Columns (any order): ``t`` in s, strictly increasing, first value 0 (the
    simulation starts at t = 0), and either ``vx, vy, vz`` in m/s (velocity
    form: linear interpolation, :class:`PiecewiseLinearVelocity`, from the
    origin) or ``x, y, z`` in m (position form: cubic spline,
    :class:`SplinePosition`). At least two data rows; every value a finite
    number; blank lines (and rows of empty cells) are skipped. Outside the file's time range the
    trajectory raises :class:`ConfigError` rather than invent a value.
    ``name`` defaults to the file's stem.

    Every problem raises :class:`ConfigError` naming the file, the line and
    column, and what is allowed.
    """
    p = Path(path)
    rows = _read_rows(p)
    header_line, header = rows[0]
    columns, kind = _check_header(p, header_line, [c.strip() for c in header])
    data = rows[1:]
    if len(data) < 2:
        raise ConfigError(f"{p}: {len(data)} data row(s); at least 2 are needed ({_CSV_ALLOWED})")
    values = _values(p, data, columns, kind)
    t = values[:, columns.index(_TIME)]
    _check_times(p, t, [line for line, _ in data])
    label = p.stem if name is None else name
    if kind == "velocity":
        v = values[:, [columns.index(c) for c in _VELOCITY_COLUMNS]]
        return PiecewiseLinearVelocity(label, t, v, source=str(p))
    xyz = values[:, [columns.index(c) for c in _POSITION_COLUMNS]]
    return SplinePosition(label, t, xyz, source=str(p))


def _read_rows(p: Path) -> list[tuple[int, list[str]]]:
    """The non-blank rows of a CSV file with their line numbers; ConfigError if unreadable or empty."""
    from quadctl.files import read_text

    text = read_text(p, "trajectory file")
    try:
        reader = csv.reader(io.StringIO(text, newline=""))
        rows = [(n, row) for n, row in _numbered_rows(reader) if any(c.strip() for c in row)]
    except csv.Error as exc:
        raise ConfigError(f"trajectory file {p}: not a readable CSV file ({exc})") from None
    if not rows:
        raise ConfigError(f"{p}: empty file; expected a header row with {_CSV_ALLOWED}")
    return rows


def _values(p: Path, data: list[tuple[int, list[str]]], columns: list[str], kind: str) -> np.ndarray:
    """The data rows as a (rows, columns) float array, every cell checked."""
    units = {c: ("s" if c == _TIME else "m/s" if kind == "velocity" else "m") for c in columns}
    values = np.empty((len(data), len(columns)))
    for r, (line, row) in enumerate(data):
        if len(row) != len(columns):
            raise ConfigError(
                f"{p}: line {line}: {len(row)} field(s), expected {len(columns)} ({', '.join(columns)})"
            )
        for j, (col, cell) in enumerate(zip(columns, row, strict=True)):
            values[r, j] = _cell(p, line, col, cell, units[col])
    return values


def _check_times(p: Path, t: np.ndarray, lines: list[int]) -> None:
    """t starts at 0 and increases strictly; ConfigError naming the line otherwise."""
    if t[0] != 0.0:
        raise ConfigError(
            f"{p}: line {lines[0]}, column 't': first time is {t[0]:g} s; it must be 0 s "
            "(the simulation starts at t = 0)"
        )
    for r in range(1, t.size):
        if not t[r] > t[r - 1]:
            raise ConfigError(
                f"{p}: line {lines[r]}, column 't': {t[r]:g} s is not greater than {t[r - 1]:g} s on line "
                f"{lines[r - 1]}; t must be strictly increasing"
            )


def _numbered_rows(reader: Any) -> Any:
    """(physical line number of the row's start, row) for each row of a csv reader."""
    line = 1
    for row in reader:
        yield line, row
        line = reader.line_num + 1


def _check_header(p: Path, line: int, columns: list[str]) -> tuple[list[str], str]:
    """The column names and the form ("velocity" or "position"), or ConfigError."""
    allowed = (_TIME, *_VELOCITY_COLUMNS, *_POSITION_COLUMNS)
    for c in columns:
        if c not in allowed:
            raise ConfigError(f"{p}: line {line}: unknown column {_shown(c)}; allowed: {_CSV_ALLOWED}")
        if columns.count(c) > 1:
            raise ConfigError(f"{p}: line {line}: column {c!r} appears more than once")
    if _TIME not in columns:
        raise ConfigError(f"{p}: line {line}: missing column 't' (time, s); expected {_CSV_ALLOWED}")
    kind = _form(p, line, columns)
    need = _VELOCITY_COLUMNS if kind == "velocity" else _POSITION_COLUMNS
    missing = [c for c in need if c not in columns]
    if missing:
        raise ConfigError(
            f"{p}: line {line}: missing column(s) {', '.join(missing)}; "
            f"the {kind} form needs {', '.join(need)}"
        )
    return columns, kind


def _form(p: Path, line: int, columns: list[str]) -> str:
    """"velocity" or "position", the form the header's columns ask for; ConfigError if none or both."""
    has_v = [c for c in _VELOCITY_COLUMNS if c in columns]
    has_p = [c for c in _POSITION_COLUMNS if c in columns]
    if has_v and has_p:
        raise ConfigError(
            f"{p}: line {line}: columns {', '.join(has_v + has_p)} mix the two forms; "
            "give either vx, vy, vz (m/s) or x, y, z (m), not both"
        )
    if not has_v and not has_p:
        raise ConfigError(f"{p}: line {line}: missing columns vx, vy, vz (m/s) or x, y, z (m)")
    return "velocity" if has_v else "position"


def _cell(p: Path, line: int, column: str, cell: str, unit: str) -> float:
    """One CSV value as a finite float, or ConfigError naming line and column."""
    where = f"{p}: line {line}, column {column!r}"
    try:
        x = float(cell)
    except ValueError:
        raise ConfigError(
            f"{where}: {_shown(cell.strip())} is not a number; expected a finite number ({unit})") from None
    if not math.isfinite(x):
        raise ConfigError(f"{where}: {cell.strip()} is not finite; expected a finite number ({unit})")
    return x


def _shown(text: str) -> str:
    """A value of a file in a message: quoted if short and plain, else only its length (the file may be
    anything; a message does not echo its content)."""
    if len(text) <= 16 and text.isprintable() and all(c.isalnum() or c in "._+-: " for c in text):
        return repr(text)
    return f"(a value of {len(text)} characters)"


#: Built-in trajectories by name: factories returning one with Table 1 defaults.
TRAJECTORIES: dict[str, Callable[[], Trajectory]] = {
    AscentHelix.name: AscentHelix,
    ComplexAscentHelix.name: ComplexAscentHelix,
    "hover": lambda: Lissajous(amplitude=(0.0, 0.0, 0.0), name="hover"),
    "circle": lambda: Lissajous(name="circle"),
    "figure-eight": lambda: Lissajous(amplitude=(1.0, 0.5, 0.0), frequency=(1.0, 2.0, 1.0), phase=(0.0, 0.0, 0.0),
                                      name="figure-eight"),
    "lissajous": lambda: Lissajous(amplitude=(1.0, 1.0, 0.3), frequency=(1.5, 1.0, 0.5), phase=(0.0, 0.0, 0.0),
                                   name="lissajous"),
    "waypoints": lambda: MinimumSnap("waypoints", np.array([0.0, 3.0, 6.0, 9.0, 12.0, 15.0, 20.0]),
                                     np.array([[0.0, 0.0, 0.0], [2.0, 0.0, -1.0], [2.0, 2.0, -1.5], [0.0, 2.0, -1.0],
                                               [0.0, 0.0, -2.0], [1.0, 1.0, -1.0], [0.0, 0.0, 0.0]]),
                                     "built-in: a climbing square loop and back"),
}


def resolve_trajectory(spec: str | Path | Trajectory) -> Trajectory:
    """A trajectory from a name in :data:`TRAJECTORIES`, a CSV path, or a :class:`Trajectory`."""
    if isinstance(spec, Trajectory):
        return spec
    s = str(spec)
    if isinstance(spec, str) and s in TRAJECTORIES:
        return TRAJECTORIES[s]()
    if isinstance(spec, Path) or s.lower().endswith(".csv") or "/" in s or os.sep in s or Path(s).exists():
        return from_csv(s)
    raise ConfigError(
        f"trajectory {s!r} is neither a known name ({', '.join(sorted(TRAJECTORIES))}) nor a CSV file"
    )


__all__ = [
    "AscentHelix",
    "CallableTrajectory",
    "ComplexAscentHelix",
    "FLAT_COLUMNS",
    "FLAT_STEP",
    "Lissajous",
    "MAX_INTEGRATION_STEP",
    "MinimumSnap",
    "PiecewiseLinearVelocity",
    "SplinePosition",
    "TRAJECTORIES",
    "Trajectory",
    "as_times",
    "from_callable",
    "from_csv",
    "resolve_trajectory",
]
