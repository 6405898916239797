"""Wind models for robustness campaigns: constant wind, discrete gust, Dryden turbulence.

The wind acts on the vehicle through the linear translational drag of
:mod:`quadctl.model`: with an inertial wind velocity V_w(t) the drag term
-K_d^L R' becomes -K_d^L (R' - V_w(t)), so a hovering vehicle feels the force
K_d^L V_w.

Interface (:class:`WindModel`): ``sample(t_grid, rng)`` returns an array of
shape ``(len(t_grid), 3)``, the inertial wind velocity (X, Y, Z) in m/s with Z
**down** (so a positive third component is a downdraft) at the times
``t_grid`` (s). The simulator samples the wind on its time grid beforehand.
Random models draw only from ``rng`` (a :class:`numpy.random.Generator`), so
the same seed gives the same wind; deterministic models ignore it.

Each model is a frozen dataclass whose fields are declared with
:func:`quadctl.config.param` (unit, meaning, limits) and checked on
construction, so it is its own configuration; :func:`wind_from_dict` builds
one from a parsed TOML table with a ``type`` key.

Sources: U.S. Military Specification MIL-F-8785C, "Flying Qualities of
Piloted Airplanes" (1980), section 3.7 (atmospheric disturbances: Dryden
spectra, low-altitude scale lengths and intensities, discrete gust), and
U.S. Military Handbook MIL-HDBK-1797 (1997), which restates the Dryden
model with half the lateral and vertical scale lengths (see
:class:`DrydenTurbulence`).
"""

from __future__ import annotations

import math
from typing import Any, Protocol, runtime_checkable

import numpy as np

from quadctl._compile import kernel
from quadctl.config import from_dict, param, pop_choice, section
from quadctl.errors import ConfigError

FOOT = 0.3048
"""One foot in metres (the MIL-F-8785C low-altitude relations take h in ft)."""

KNOT = 1852.0 / 3600.0
"""One knot in m/s."""

LOW_ALTITUDE_CEILING = 1000.0 * FOOT
"""Upper end of the MIL-F-8785C low-altitude turbulence model, 1000 ft (m)."""

DEFAULT_MIN_AIRSPEED = 1.0
"""Default floor V_min of the Dryden reference airspeed (m/s), see :class:`DrydenTurbulence`."""

WIND_TYPES: tuple[str, ...] = ("none", "constant", "gust", "dryden")
"""The values of the ``type`` key read by :func:`wind_from_dict`."""


@runtime_checkable
class WindModel(Protocol):
    """What the simulator needs from a wind model."""

    def sample(self, t_grid: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Inertial wind velocity (X, Y, Z), Z down, in m/s at ``t_grid`` (s): shape (len(t_grid), 3)."""
        ...


def _grid(t_grid: np.ndarray) -> np.ndarray:
    t = np.asarray(t_grid, dtype=float)
    if t.ndim != 1 or not np.all(np.isfinite(t)):
        raise ValueError("t_grid must be a 1-D array of finite times (s)")
    return t


def _mean_wind_field() -> Any:
    return param(default=(0.0, 0.0, 0.0), unit="m/s", doc="mean inertial wind velocity (X, Y, Z), Z down", length=3)


@section()
class ConstantWind:
    """A steady, uniform wind: V_w(t) = velocity at every t (``type = "constant"``; ``"none"`` is zero)."""

    velocity: tuple[float, ...] = param(
        default=(0.0, 0.0, 0.0), unit="m/s", doc="inertial wind velocity (X, Y, Z), Z down", length=3,
    )

    def sample(self, t_grid: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The constant velocity at every time of ``t_grid``; ``rng`` is not used."""
        t = _grid(t_grid)
        return np.tile(np.asarray(self.velocity, dtype=float), (t.size, 1))


def _one_minus_cosine_rise(xi: np.ndarray) -> np.ndarray:
    """MIL-F-8785C discrete-gust shape for unit amplitude and length: 0, (1 - cos(pi xi))/2, 1."""
    return 0.5 * (1.0 - np.cos(np.pi * np.clip(xi, 0.0, 1.0)))


@section()
class DiscreteGust:
    """The "1-cosine" discrete gust of MIL-F-8785C on top of a mean wind (``type = "gust"``).

    MIL-F-8785C gives the gust velocity against the distance x flown into it,
    with magnitude v_m and build-up length d_m::

        v(x) = 0                               x < 0
        v(x) = (v_m / 2) (1 - cos(pi x / d_m))   0 <= x <= d_m
        v(x) = v_m                             x > d_m

    For a vehicle that may hover the gust is given in time instead, with
    x = V (t - t_0) and the build-up time T = d_m / V (``duration``)::

        V_w(t) = W + A s((t - t_0) / T),   s(xi) = (1 - cos(pi clip(xi, 0, 1))) / 2

    with W = ``mean_wind`` and the amplitude vector A = ``amplitude`` (one v_m
    per inertial axis). The standard allows gusts to be used singly or in
    multiples; with ``ramp_down`` the gust is followed, ``hold_time`` after it
    reached full amplitude, by the same shape of opposite sign, which returns
    the wind to W::

        V_w(t) = W + A [s((t - t_0) / T) - s((t - t_1) / T)],   t_1 = t_0 + T + hold_time

    With ``hold_time = 0`` this is the full pulse A (1 - cos(2 pi (t - t_0) / (2 T))) / 2
    over 0 <= t - t_0 <= 2 T.
    """

    amplitude: tuple[float, ...] = param(
        default=(1.0, 0.0, 0.0), unit="m/s", doc="gust magnitude v_m along each inertial axis (X, Y, Z), Z down",
        length=3,
    )
    start_time: float = param(default=1.0, unit="s", doc="time t_0 at which the gust starts", min=0.0)
    duration: float = param(
        default=1.0, unit="s", doc="build-up time T = d_m / V over which the gust rises from 0 to its amplitude",
        gt=0.0,
    )
    ramp_down: bool = param(
        default=False, unit="-",
        doc="false: the gust holds its amplitude (MIL-F-8785C); true: it then decays with the mirrored shape",
    )
    hold_time: float = param(
        default=0.0, unit="s", doc="time at full amplitude before the ramp down (used with ramp_down only)", min=0.0,
    )
    mean_wind: tuple[float, ...] = _mean_wind_field()

    def shape(self, t: np.ndarray) -> np.ndarray:
        """The dimensionless gust profile s(t) in [0, 1] at the times ``t`` (s)."""
        t = _grid(t)
        s = _one_minus_cosine_rise((t - self.start_time) / self.duration)
        if self.ramp_down:
            t1 = self.start_time + self.duration + self.hold_time
            s = s - _one_minus_cosine_rise((t - t1) / self.duration)
        return s

    def sample(self, t_grid: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """W + A s(t) at every time of ``t_grid``; ``rng`` is not used."""
        s = self.shape(t_grid)
        return np.asarray(self.mean_wind, dtype=float) + s[:, None] * np.asarray(self.amplitude, dtype=float)


def _min_airspeed_field() -> Any:
    return param(
        default=DEFAULT_MIN_AIRSPEED, unit="m/s",
        doc="floor V_min of the frozen-turbulence reference airspeed V = max(|mean_wind|, V_min)", gt=0.0,
    )


@section()
class DrydenLowAltitude:
    """Dryden intensities and scale lengths from altitude and W20, MIL-F-8785C low-altitude model.

    With h the altitude above ground **in feet** and W20 the mean wind speed
    at 20 ft (6.1 m), for h < 1000 ft::

        k = 0.177 + 0.000823 h
        L_w = h,   L_u = L_v = h / k^1.2
        sigma_w = 0.1 W20,   sigma_u = sigma_v = sigma_w / k^0.4

    Lengths come out in the unit of h and intensities in the unit of W20, so
    here h (m) is converted to ft for k only: L_u [m] = h [m] / k^1.2. At
    h = 1000 ft, k = 1 and the three components become equal (isotropic), the
    start of the standard's medium/high-altitude model (not implemented).
    MIL-F-8785C's reference values of W20: 15 kt light, 30 kt moderate,
    45 kt severe turbulence.

    W20 sets the intensities only: the mean wind the turbulence rides on, and
    which sets the reference airspeed, is ``mean_wind``.
    """

    altitude: float = param(
        default=10.0, unit="m", doc="altitude h above ground (low-altitude model: h <= 1000 ft)", gt=0.0,
        max=LOW_ALTITUDE_CEILING,
    )
    w20: float = param(
        default=15.0 * KNOT, unit="m/s",
        doc="mean wind speed at 20 ft, W20 (15 kt light, 30 kt moderate, 45 kt severe)", min=0.0,
    )
    mean_wind: tuple[float, ...] = _mean_wind_field()
    min_airspeed: float = _min_airspeed_field()

    @property
    def _k(self) -> float:
        return 0.177 + 0.000823 * (self.altitude / FOOT)

    @property
    def sigma(self) -> tuple[float, float, float]:
        """(sigma_u, sigma_v, sigma_w) in m/s."""
        sigma_w = 0.1 * self.w20
        sigma_uv = sigma_w / self._k**0.4
        return (sigma_uv, sigma_uv, sigma_w)

    @property
    def scale_length(self) -> tuple[float, float, float]:
        """(L_u, L_v, L_w) in m."""
        l_uv = self.altitude / self._k**1.2
        return (l_uv, l_uv, self.altitude)

    def turbulence(self) -> DrydenTurbulence:
        """The :class:`DrydenTurbulence` with these intensities, scale lengths and mean wind."""
        return DrydenTurbulence(
            sigma=self.sigma,
            scale_length=self.scale_length,
            mean_wind=self.mean_wind,
            min_airspeed=self.min_airspeed,
        )


_DEFAULT_LOW_ALTITUDE = DrydenLowAltitude()


#: Columns of a row of :meth:`DrydenTurbulence.filter_coefficients` (one row per component u, v, w).
DRYDEN_COEFFICIENTS: tuple[str, ...] = (
    "p", "p_theta", "c0_11", "c0_21", "c0_22", "cd_11", "cd_21", "cd_22", "g1", "g2"
)


def _chain_coefficients(T: float, dt: float, m: int, g1: float, g2: float) -> list[float]:
    """One row of :data:`DRYDEN_COEFFICIENTS` for a chain of m = 1 or 2 states with time constant T (s).

    The chain is x1' = -a x1 + a n, x2' = -a x2 + a x1 (a = 1/T) and the
    output g1 x1 + g2 x2. ``c0`` is the Cholesky factor of the stationary
    covariance (the initial state), ``cd`` that of the covariance of the
    state increment over dt (entries of the unused second state are 0).
    """
    a = 1.0 / T
    # Stationary covariance P_inf = a [[1/2, 1/4], [1/4, 1/4]] and its Cholesky factor.
    r = 1.0 / math.sqrt(2.0)
    c0 = math.sqrt(a) * np.array([[r, 0.0], [0.5 * r, 0.5 * r]])
    theta = dt / T
    p = math.exp(-theta)
    # Q_d = a [[I_0, I_1], [I_1, I_2]],  I_j = int_0^theta s^j e^{-2s} ds = j!/2^(j+1) P(j+1, 2 theta).
    from scipy.special import gammainc  # scipy.special costs 0.1 s to import: only where turbulence is set up

    i0, i1, i2 = (math.factorial(j) / 2.0 ** (j + 1) * gammainc(j + 1, 2.0 * theta) for j in range(3))
    cd = np.zeros((2, 2))
    cd[:m, :m] = np.linalg.cholesky(a * np.array([[i0, i1], [i1, i2]])[:m, :m])
    if m == 1:
        c0 = np.array([[c0[0, 0], 0.0], [0.0, 0.0]])
    return [p, p * theta, c0[0, 0], c0[1, 0], c0[1, 1], cd[0, 0], cd[1, 0], cd[1, 1], g1, g2]


@kernel
def dryden_into(rng, coef, axes, mean, out):  # noqa: ANN001, ANN201
    """Sample the turbulent wind into ``out`` (N, 3): mean + axes @ (u, v, w) at N uniform times.

    ``coef`` (3, 10) the rows of :meth:`DrydenTurbulence.filter_coefficients`
    (u, v, w), ``axes`` (3, 3) the columns e_u, e_v, e_w, ``mean`` (3,) m/s.
    Draws ``rng.standard_normal((5, N))``: rows u: x1; v: x1, x2; w: x1, x2,
    column 0 for the stationary initial state, column k the increment over
    step k; x_k = A_d x_{k-1} + cd e_k with A_d = p [[1, 0], [theta, 1]].
    """
    n = out.shape[0]
    e = rng.standard_normal((5, n))
    uvw = np.empty(3)
    x1 = np.zeros(3)
    x2 = np.zeros(3)
    for k in range(n):
        for c in range(3):
            r1 = 0 if c == 0 else 2 * c - 1
            r2 = r1 + 1 if c > 0 else r1
            e1 = e[r1, k]
            e2 = e[r2, k] if c > 0 else 0.0
            if k == 0:
                x1[c] = coef[c, 2] * e1
                x2[c] = coef[c, 3] * e1 + coef[c, 4] * e2
            else:
                p = coef[c, 0]
                x2[c] = p * x2[c] + coef[c, 1] * x1[c] + (coef[c, 6] * e1 + coef[c, 7] * e2)
                x1[c] = p * x1[c] + coef[c, 5] * e1
            uvw[c] = coef[c, 8] * x1[c] + coef[c, 9] * x2[c]
        for i in range(3):
            out[k, i] = mean[i] + (axes[i, 0] * uvw[0] + axes[i, 1] * uvw[1] + axes[i, 2] * uvw[2])


def _uniform_step(t: np.ndarray) -> float:
    """The step of a uniform, increasing grid (relative tolerance 1e-6), 0 for fewer than two times."""
    n = t.size
    if n < 2:
        return 0.0
    dt = (t[-1] - t[0]) / (n - 1)
    if not dt > 0.0 or np.max(np.abs(np.diff(t) - dt)) > 1e-6 * dt:
        raise ValueError("DrydenTurbulence needs a uniformly spaced, increasing t_grid")
    return float(dt)


@section()
class DrydenTurbulence:
    """Dryden continuous random turbulence on a mean wind, MIL-F-8785C / MIL-HDBK-1797 (``type = "dryden"``).

    **Spectra.** Frozen turbulence (Taylor's hypothesis) carried past the
    vehicle at the reference airspeed V turns the standard's spatial
    frequency Omega (rad/m) into time frequency omega = V Omega (rad/s). The
    PSDs are **one-sided** in omega >= 0, so sigma^2 = int_0^inf Phi(omega) d omega::

        Phi_u(omega) = sigma_u^2 (2 L_u / (pi V)) / (1 + (L_u omega / V)^2)
        Phi_v(omega) = sigma_v^2 (L_v / (pi V)) (1 + 3 (L_v omega / V)^2) / (1 + (L_v omega / V)^2)^2
        Phi_w(omega) = sigma_w^2 (L_w / (pi V)) (1 + 3 (L_w omega / V)^2) / (1 + (L_w omega / V)^2)^2

    and the autocorrelations are R_u(tau) = sigma_u^2 exp(-V |tau| / L_u) and
    R_v(tau) = sigma_v^2 exp(-V |tau| / L_v) (1 - V |tau| / (2 L_v)) (same for w).
    These are MIL-F-8785C's forms. MIL-HDBK-1797 writes Phi_v and Phi_w with
    2 L, 1 + 12 (L Omega)^2 and (1 + 4 (L Omega)^2)^2 and halves the
    low-altitude lengths (L_w = h / 2, L_v = L_u / 2): substituting its L = L_8785C / 2
    gives the same spectra. Scale lengths here are always MIL-F-8785C's.

    **Axes.** u is longitudinal, along the horizontal mean wind,
    e_u = (cos chi, sin chi, 0) with chi = atan2(W_Y, W_X), and chi = 0
    (e_u = X) when the horizontal mean wind is zero; w is vertical,
    e_w = Z (down); v is lateral, e_v = e_w x e_u = (-sin chi, cos chi, 0), so
    (e_u, e_v, e_w) is right-handed and is (X, Y, Z) at chi = 0. The wind is
    V_w(t) = W + u e_u + v e_v + w e_w, W = ``mean_wind`` (see :attr:`axes`).

    **Reference airspeed.** A hovering vehicle's airspeed is the mean wind
    speed, so V = max(|W|, V_min), V_min = ``min_airspeed`` (default 1 m/s).
    The floor keeps the correlation times L / V finite in calm air, where the
    hypothesis has no advection speed to use; a vehicle flying at airspeed
    V_a > |W| should set ``min_airspeed = V_a``. The standard assumes
    V >> sigma, which a hover in light wind does not satisfy: there the
    model is a convention, not a measurement.

    **Shaping filters.** Each component is white noise n(t) of unit intensity
    (E[n(t) n(t + tau)] = q delta(tau), q = 1; two-sided PSD 1 per Hz) through
    a filter H, which gives the one-sided PSD Phi(omega) = q |H(i omega)|^2 / pi. With
    T = L / V::

        H_u(s) = sigma_u sqrt(2 T_u) / (1 + T_u s)                          (first order)
        H_v(s) = sigma_v sqrt(T_v) (1 + sqrt(3) T_v s) / (1 + T_v s)^2         (second order, one zero)

    (MIL-F-8785C's filters carry another factor 1/sqrt(pi), for a noise of unit
    one-sided PSD, i.e. q = pi: the same output.) Realisation, a = 1/T:
    x1' = -a x1 + a n, x2' = -a x2 + a x1, u = sigma_u sqrt(2 T_u) x1 and
    v = sigma_v sqrt(T_v) (sqrt(3) x1 + (1 - sqrt(3)) x2), since
    H_v = sigma_v sqrt(T_v) [sqrt(3) / (1 + T s) + (1 - sqrt(3)) / (1 + T s)^2].

    **Exact discretisation** at the grid step dt (theta = dt / T, p = exp(-theta))::

        x_{k+1} = A_d x_k + w_k,   A_d = exp(A dt) = p [[1, 0], [theta, 1]]
        w_k = int_0^dt exp(A (dt - s)) B n(t_k + s) ds ~ N(0, Q_d), independent
        Q_d = q int_0^dt exp(A s) B B^T exp(A^T s) ds = a [[I_0, I_1], [I_1, I_2]]
        I_j = int_0^theta s^j exp(-2 s) ds = j! / 2^(j+1) P(j + 1, 2 theta)

    (B = (a, 0), P the regularised lower incomplete gamma function, which
    keeps the small entries accurate for small theta; u uses the 1 x 1
    corners). x_0 is drawn from the stationary covariance
    P_inf = a [[1/2, 1/4], [1/4, 1/4]] (theta -> inf), so the samples are
    stationary from the first one and have exactly the variance sigma^2 and
    the autocorrelation R(k dt) of the continuous process, for any dt; their
    PSD is the continuous one aliased about the Nyquist frequency pi / dt.

    **The q / dt rule.** Discretising H with a zero-order hold on its input
    instead (``scipy.signal.cont2discrete(..., method="zoh")``) replaces the
    noise over a step by one held value n_k. For the same effect on the state
    n_k must equal (1/dt) int_{t_k}^{t_k + dt} n dt, whose variance is
    q dt / dt^2 = q / dt: the held noise has variance intensity / dt. Then
    B_d (q / dt) B_d^T = q B B^T dt + O(dt^2) = Q_d + O(dt^2): the ZOH rule is
    the first-order approximation of the Q_d used here (at dt = T it gives
    sigma_u^2 2 tanh(1/2), 8 % low).

    Random draws: one ``rng.standard_normal((5, N))`` per call, rows
    (u: x1; v: x1, x2; w: x1, x2), column 0 for the initial state. The
    recursion is a compiled kernel (:func:`dryden_into`, which releases the
    GIL: the batched engine's threads sample their runs' winds in parallel).
    """

    sigma: tuple[float, ...] = param(
        default=_DEFAULT_LOW_ALTITUDE.sigma, unit="m/s",
        doc="turbulence intensities (sigma_u, sigma_v, sigma_w); default: MIL-F-8785C low altitude, "
        "h = 10 m, W20 = 15 kt",
        min=0.0, length=3,
    )
    scale_length: tuple[float, ...] = param(
        default=_DEFAULT_LOW_ALTITUDE.scale_length, unit="m",
        doc="scale lengths (L_u, L_v, L_w), MIL-F-8785C convention; default: low altitude at h = 10 m", gt=0.0,
        length=3,
    )
    mean_wind: tuple[float, ...] = _mean_wind_field()
    min_airspeed: float = _min_airspeed_field()

    @classmethod
    def low_altitude(
        cls,
        altitude: float,
        w20: float,
        mean_wind: tuple[float, float, float] = (0.0, 0.0, 0.0),
        min_airspeed: float = DEFAULT_MIN_AIRSPEED,
    ) -> DrydenTurbulence:
        """Turbulence from altitude h (m) and W20 (m/s) by the MIL-F-8785C low-altitude relations.

        See :class:`DrydenLowAltitude` for the relations; SI in and out.
        """
        return DrydenLowAltitude(
            altitude=altitude, w20=w20, mean_wind=tuple(mean_wind), min_airspeed=min_airspeed
        ).turbulence()

    @property
    def reference_airspeed(self) -> float:
        """V = max(|mean_wind|, min_airspeed) in m/s."""
        return max(math.sqrt(sum(c * c for c in self.mean_wind)), self.min_airspeed)

    @property
    def axes(self) -> np.ndarray:
        """(3, 3) matrix whose columns are e_u, e_v, e_w in the inertial frame."""
        wx, wy, _ = self.mean_wind
        chi = math.atan2(wy, wx) if (wx, wy) != (0.0, 0.0) else 0.0
        c, s = math.cos(chi), math.sin(chi)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def filter_coefficients(self, dt: float) -> np.ndarray:
        """The exact discretisation at step ``dt`` (s): rows u, v, w of :data:`DRYDEN_COEFFICIENTS`.

        u = sigma_u sqrt(2 T_u) x1, v = sigma_v sqrt(T_v) (sqrt(3) x1 + (1 - sqrt(3)) x2), w likewise.
        """
        V = self.reference_airspeed
        (s_u, s_v, s_w), (l_u, l_v, l_w) = self.sigma, self.scale_length
        step = dt if dt > 0.0 else 1.0  # a single sample: only the stationary start is used
        rows = [_chain_coefficients(l_u / V, step, 1, s_u * math.sqrt(2.0 * l_u / V), 0.0)]
        for sig, length in ((s_v, l_v), (s_w, l_w)):
            gain = sig * math.sqrt(length / V)
            rows.append(_chain_coefficients(length / V, step, 2, gain * math.sqrt(3.0), gain * (1.0 - math.sqrt(3.0))))
        return np.array(rows)

    def components(self, t_grid: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The turbulence (u, v, w) in m/s along (e_u, e_v, e_w), shape (len(t_grid), 3), without the mean.

        ``t_grid`` must be uniformly spaced (relative tolerance 1e-6 on the step).
        """
        return self._sample(t_grid, rng, np.eye(3), np.zeros(3))

    def sample(self, t_grid: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """W + u e_u + v e_v + w e_w at the times of a uniform ``t_grid``: shape (len(t_grid), 3), m/s."""
        return self._sample(t_grid, rng, self.axes, self._mean())

    def _sample(self, t_grid: np.ndarray, rng: np.random.Generator, axes: np.ndarray, mean: np.ndarray) -> np.ndarray:
        """mean + axes @ (u, v, w) on a uniform ``t_grid`` (:func:`dryden_into`)."""
        t = _grid(t_grid)
        out = np.empty((t.size, 3))
        dryden_into(rng, self.filter_coefficients(_uniform_step(t)), axes, mean, out)
        return out

    def _mean(self) -> np.ndarray:
        return np.asarray(self.mean_wind, dtype=float)


def wind_from_dict(raw: dict[str, Any], where: str = "wind") -> WindModel:
    """Build a wind model from a parsed TOML table with a ``type`` key.

    * ``type = "none"``: no wind (a zero :class:`ConstantWind`), no other key;
    * ``"constant"``: :class:`ConstantWind` (``velocity``);
    * ``"gust"``: :class:`DiscreteGust`;
    * ``"dryden"``: :class:`DrydenTurbulence`, either from ``altitude`` and
      ``w20`` (the low-altitude relations, :class:`DrydenLowAltitude`) or from
      ``sigma`` and ``scale_length``, not both; ``mean_wind`` and
      ``min_airspeed`` in either form.

    Missing keys take their defaults. Raises :class:`ConfigError` naming the
    field (prefixed by ``where``) for a missing or unknown type, an unknown
    key or a value out of its declared range.
    """
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: expected a table with a 'type' key, got {raw!r}")
    rest = dict(raw)
    kind = pop_choice(rest, "type", WIND_TYPES, where)
    if kind == "none":
        if rest:
            raise ConfigError(f"unknown key {where}.{sorted(rest)[0]}; type 'none' takes no other key")
        return ConstantWind()
    if kind == "constant":
        return from_dict(ConstantWind, rest, where)
    if kind == "gust":
        return from_dict(DiscreteGust, rest, where)
    low = sorted({"altitude", "w20"} & rest.keys())
    explicit = sorted({"sigma", "scale_length"} & rest.keys())
    if low and explicit:
        raise ConfigError(
            f"{where}.{explicit[0]}: give either altitude and w20 (MIL-F-8785C low-altitude relations) "
            f"or sigma and scale_length, not both ({where}.{low[0]} is also set)"
        )
    if low:
        return from_dict(DrydenLowAltitude, rest, where).turbulence()
    return from_dict(DrydenTurbulence, rest, where)


__all__ = [
    "DEFAULT_MIN_AIRSPEED",
    "FOOT",
    "KNOT",
    "LOW_ALTITUDE_CEILING",
    "WIND_TYPES",
    "ConstantWind",
    "DiscreteGust",
    "DrydenLowAltitude",
    "DrydenTurbulence",
    "WindModel",
    "wind_from_dict",
]
