"""Wind models against their definitions (MIL-F-8785C / MIL-HDBK-1797).

The targets are written out here from the standards, not read from
quadctl.wind: the one-sided Dryden PSDs in omega (rad/s) with
sigma^2 = int_0^inf Phi d omega, the closed-form autocorrelations, the
low-altitude relations with h in ft, and the 1-cosine gust.

Statistical tolerances, for the Dryden case below (V = 5 m/s, correlation
times T = L / V = 2.4, 1.6, 0.8 s; 24 seeds of 2000 s at 100 Hz): the
relative standard deviation of one run's variance is about sqrt(2 T / 2000 s),
0.05 for u (measured 0.055 over 16 seeds), so the 24-seed mean has about 0.011
and the 5 % tolerance is over 4 standard deviations. A Welch bin (2^15-sample
Hann segments, 11 per run) scatters by about 30 % per run; the lowest band,
0.05-0.11 rad/s, holds 3 bins, measured 0.12-0.24 per run, 0.03-0.05 for
the 24-seed mean, against a 20 % tolerance.
"""

from __future__ import annotations

import dataclasses
import math
import re
from itertools import pairwise

import numpy as np
import pytest
from scipy.signal import welch

from quadctl.errors import ConfigError
from quadctl.wind import (
    ConstantWind,
    DiscreteGust,
    DrydenLowAltitude,
    DrydenTurbulence,
    WindModel,
    wind_from_dict,
)

DT = 0.01
DURATION = 2000.0
SEEDS = range(24)
SIGMA = (1.5, 1.0, 0.7)
LENGTH = (12.0, 8.0, 4.0)
MEAN = (3.0, 4.0, 0.0)  # |W| = 5 m/s > the 1 m/s floor, so V = 5 m/s
V = 5.0
# Axes for chi = atan2(4, 3): e_u along the mean wind, e_v = e_w x e_u, e_w = Z (down).
AXES = np.array([[0.6, 0.8, 0.0], [-0.8, 0.6, 0.0], [0.0, 0.0, 1.0]])  # rows e_u, e_v, e_w
ACF_LAGS = (0.5, 1.0, 2.0)  # in units of T = L / V
BAND_EDGES = np.geomspace(0.05, 5.0, 7)  # rad/s


def dryden_psd(component: int, omega: np.ndarray) -> np.ndarray:
    """One-sided Dryden PSD (m^2/s^2 per rad/s), MIL-F-8785C forms, frozen turbulence at V."""
    s, length = SIGMA[component], LENGTH[component]
    x = length * omega / V
    if component == 0:
        return s**2 * 2.0 * length / (math.pi * V) / (1.0 + x**2)
    return s**2 * length / (math.pi * V) * (1.0 + 3.0 * x**2) / (1.0 + x**2) ** 2


def dryden_acf(component: int, tau: float) -> float:
    """Normalised autocorrelation: exp(-V tau / L), and exp(-V tau / L)(1 - V tau / (2 L)) for v, w."""
    xi = V * tau / LENGTH[component]
    return math.exp(-xi) if component == 0 else math.exp(-xi) * (1.0 - 0.5 * xi)


@pytest.fixture(scope="module")
def dryden_stats() -> dict[str, np.ndarray]:
    """Per-seed variance, mean, Welch PSD and autocorrelation of (u, v, w) projected from sample()."""
    model = DrydenTurbulence(sigma=SIGMA, scale_length=LENGTH, mean_wind=MEAN)
    t = np.arange(round(DURATION / DT) + 1) * DT
    var, mean, psd, acf = [], [], [], []
    for seed in SEEDS:
        uvw = (model.sample(t, np.random.default_rng(seed)) - np.array(MEAN)) @ AXES.T
        var.append(uvw.var(axis=0))
        mean.append(uvw.mean(axis=0))
        f, p = welch(
            uvw, fs=1.0 / DT, nperseg=2**15, axis=0, detrend=False, return_onesided=True, scaling="density"
        )
        psd.append(p)
        c = np.empty((len(ACF_LAGS), 3))
        for j in range(3):
            y = uvw[:, j]
            for i, lag in enumerate(ACF_LAGS):
                k = round(lag * LENGTH[j] / V / DT)
                c[i, j] = np.mean(y[:-k] * y[k:]) / np.mean(y * y)
        acf.append(c)
    # welch's one-sided density is per Hz: Phi(omega) = P(f) / (2 pi) at omega = 2 pi f.
    return {
        "var": np.array(var),
        "mean": np.array(mean),
        "omega": 2.0 * np.pi * f,
        "psd": np.mean(psd, axis=0) / (2.0 * np.pi),
        "acf": np.mean(acf, axis=0),
    }


def test_models_follow_the_interface() -> None:
    for model in (ConstantWind(), DiscreteGust(), DrydenTurbulence()):
        assert isinstance(model, WindModel)
        out = model.sample(np.linspace(0.0, 1.0, 11), np.random.default_rng(0))
        assert out.shape == (11, 3) and out.dtype == float


def test_dryden_variance_is_sigma_squared(dryden_stats: dict[str, np.ndarray]) -> None:
    ratio = dryden_stats["var"].mean(axis=0) / np.array(SIGMA) ** 2
    np.testing.assert_allclose(ratio, 1.0, atol=0.05)


def test_dryden_mean_is_the_mean_wind(dryden_stats: dict[str, np.ndarray]) -> None:
    # standard deviation of a 24-seed mean: sigma sqrt(2 T / 2000 s) / sqrt(24) <= 0.015 m/s
    np.testing.assert_allclose(dryden_stats["mean"].mean(axis=0), 0.0, atol=0.06)


@pytest.mark.parametrize("component", [0, 1, 2], ids=["u", "v", "w"])
def test_dryden_psd_matches_target_in_bands(dryden_stats: dict[str, np.ndarray], component: int) -> None:
    omega, psd = dryden_stats["omega"], dryden_stats["psd"][:, component]
    ratios = []
    for lo, hi in pairwise(BAND_EDGES):
        sel = (omega >= lo) & (omega < hi)
        assert sel.sum() >= 3
        ratios.append(np.mean(psd[sel] / dryden_psd(component, omega[sel])))
    np.testing.assert_allclose(ratios, 1.0, atol=0.20)
    assert np.mean(ratios) == pytest.approx(1.0, abs=0.05)


@pytest.mark.parametrize("component", [0, 1, 2], ids=["u", "v", "w"])
def test_dryden_autocorrelation_closed_form(dryden_stats: dict[str, np.ndarray], component: int) -> None:
    expected = [dryden_acf(component, lag * LENGTH[component] / V) for lag in ACF_LAGS]
    np.testing.assert_allclose(dryden_stats["acf"][:, component], expected, atol=0.03)


def test_dryden_discretisation_is_exact_at_a_coarse_step() -> None:
    """At dt = T the samples keep variance sigma^2 and lag-one correlation R(T).

    A zero-order hold on noise of variance q / dt would give sigma_u^2 2 tanh(1/2) = 0.924 sigma_u^2.
    """
    model = DrydenTurbulence(sigma=(1.0, 2.0, 0.5), scale_length=(5.0, 5.0, 5.0), mean_wind=(5.0, 0.0, 0.0))
    t = np.arange(200_000) * 1.0  # T = L / V = 1 s
    uvw = model.components(t, np.random.default_rng(7))
    np.testing.assert_allclose(uvw.var(axis=0) / np.array([1.0, 4.0, 0.25]), 1.0, atol=0.02)
    lag1 = np.mean(uvw[:-1] * uvw[1:], axis=0) / np.mean(uvw * uvw, axis=0)
    np.testing.assert_allclose(lag1, [math.exp(-1.0), 0.5 * math.exp(-1.0), 0.5 * math.exp(-1.0)], atol=0.01)


def test_dryden_is_stationary_from_the_first_sample() -> None:
    """Across 4000 seeds the first sample has variance sigma^2 (relative std 0.022; tolerance 10 %)."""
    model = DrydenTurbulence(sigma=SIGMA, scale_length=LENGTH, mean_wind=MEAN)
    t = np.array([0.0, DT])
    first = np.array([model.components(t, np.random.default_rng(seed))[0] for seed in range(4000)])
    np.testing.assert_allclose(first.var(axis=0) / np.array(SIGMA) ** 2, 1.0, atol=0.10)


def test_zero_mean_wind_puts_u_along_x() -> None:
    model = DrydenTurbulence(sigma=(2.0, 1.0, 0.5), scale_length=(2.0, 2.0, 2.0), min_airspeed=1.0)
    np.testing.assert_array_equal(model.axes, np.eye(3))
    assert model.reference_airspeed == 1.0
    out = model.sample(np.arange(200_001) * DT, np.random.default_rng(3))
    np.testing.assert_allclose(out.var(axis=0) / np.array([4.0, 1.0, 0.25]), 1.0, atol=0.2)


def test_reference_airspeed_and_axes() -> None:
    m = DrydenTurbulence(mean_wind=(0.0, -2.0, 1.0), min_airspeed=0.5)
    assert m.reference_airspeed == pytest.approx(math.sqrt(5.0))
    # chi = -90 deg: e_u = -Y, e_v = e_w x e_u = Z x (-Y) = +X
    np.testing.assert_allclose(m.axes, [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], atol=1e-15)
    vertical = DrydenTurbulence(mean_wind=(0.0, 0.0, -0.5), min_airspeed=2.0)
    assert vertical.reference_airspeed == 2.0
    np.testing.assert_array_equal(vertical.axes, np.eye(3))


def test_same_seed_same_wind_different_seed_different_wind() -> None:
    model = DrydenTurbulence.low_altitude(10.0, 5.0, mean_wind=(2.0, 0.0, 0.0))
    t = np.arange(1001) * DT
    a = model.sample(t, np.random.default_rng(42))
    b = model.sample(t, np.random.default_rng(42))
    c = model.sample(t, np.random.default_rng(43))
    np.testing.assert_array_equal(a, b)
    assert np.all(np.abs(a - c).max(axis=0) > 1e-3)


def test_dryden_grid_edge_cases() -> None:
    model = DrydenTurbulence()
    rng = np.random.default_rng(0)
    assert model.sample(np.array([]), rng).shape == (0, 3)
    one = model.sample(np.array([3.0]), rng)
    assert one.shape == (1, 3) and np.all(np.isfinite(one))
    with pytest.raises(ValueError, match="uniformly spaced"):
        model.sample(np.array([0.0, 0.1, 0.3]), rng)
    with pytest.raises(ValueError, match="uniformly spaced"):
        model.sample(np.array([0.2, 0.1, 0.0]), rng)


def test_constant_wind_is_constant() -> None:
    w = ConstantWind(velocity=(1.5, -2.0, 0.25))
    t = np.array([0.0, 0.3, 7.0, 100.0])
    for seed in (0, 1):
        out = w.sample(t, np.random.default_rng(seed))
        np.testing.assert_array_equal(out, np.tile([1.5, -2.0, 0.25], (4, 1)))


def _gust_expected(t: float, t0: float, T: float) -> float:
    if t < t0:
        return 0.0
    if t <= t0 + T:
        return 0.5 * (1.0 - math.cos(math.pi * (t - t0) / T))
    return 1.0


def test_gust_is_the_mil_f_8785c_one_minus_cosine() -> None:
    g = DiscreteGust(amplitude=(2.0, 0.0, -1.0), start_time=1.0, duration=0.5, mean_wind=(1.0, 1.0, 0.0))
    t = np.linspace(0.0, 3.0, 301)
    expected = np.array([_gust_expected(ti, 1.0, 0.5) for ti in t])
    out = g.sample(t, np.random.default_rng(0))
    np.testing.assert_allclose(out[:, 0], 1.0 + 2.0 * expected, atol=1e-12)
    np.testing.assert_allclose(out[:, 1], 1.0, atol=0)
    np.testing.assert_allclose(out[:, 2], -expected, atol=1e-12)
    assert g.sample(np.array([1.25]), np.random.default_rng(0))[0, 0] == pytest.approx(1.0 + 2.0 * 0.5)


def test_gust_with_ramp_down_is_a_pulse() -> None:
    t = np.linspace(0.0, 6.0, 601)
    pulse = DiscreteGust(amplitude=(1.0, 0.0, 0.0), start_time=1.0, duration=1.0, ramp_down=True)
    full = np.where((t >= 1.0) & (t <= 3.0), 0.5 * (1.0 - np.cos(2.0 * np.pi * (t - 1.0) / 2.0)), 0.0)
    np.testing.assert_allclose(pulse.sample(t, np.random.default_rng(0))[:, 0], full, atol=1e-12)
    held = DiscreteGust(
        amplitude=(1.0, 0.0, 0.0), start_time=1.0, duration=1.0, ramp_down=True, hold_time=1.5
    )
    expected = [_gust_expected(ti, 1.0, 1.0) - _gust_expected(ti, 3.5, 1.0) for ti in t]
    np.testing.assert_allclose(held.sample(t, np.random.default_rng(0))[:, 0], expected, atol=1e-12)


def test_low_altitude_relations_at_10_m_and_w20_5() -> None:
    h_ft = 10.0 / 0.3048
    k = 0.177 + 0.000823 * h_ft
    l_uv = h_ft / k**1.2 * 0.3048
    sigma_w = 0.1 * 5.0
    sigma_uv = sigma_w / k**0.4
    low = DrydenLowAltitude(altitude=10.0, w20=5.0)
    np.testing.assert_allclose(low.scale_length, (l_uv, l_uv, 10.0), rtol=1e-12)
    np.testing.assert_allclose(low.sigma, (sigma_uv, sigma_uv, sigma_w), rtol=1e-12)
    # the documented numbers: L_u = L_v = 67.37 m, L_w = 10 m, sigma_u = sigma_v = 0.9443 m/s,
    # sigma_w = 0.5 m/s
    np.testing.assert_allclose(low.scale_length, (67.366, 67.366, 10.0), rtol=1e-4)
    np.testing.assert_allclose(low.sigma, (0.94431, 0.94431, 0.5), rtol=1e-4)
    turb = DrydenTurbulence.low_altitude(10.0, 5.0)
    assert turb.sigma == low.sigma and turb.scale_length == low.scale_length


def test_low_altitude_relations_become_isotropic_at_1000_ft() -> None:
    low = DrydenLowAltitude(altitude=304.8, w20=10.0)
    np.testing.assert_allclose(low.scale_length, (304.8,) * 3, rtol=1e-12)
    np.testing.assert_allclose(low.sigma, (1.0,) * 3, rtol=1e-12)


def test_wind_from_dict_builds_each_type() -> None:
    none = wind_from_dict({"type": "none"})
    assert none.sample(np.zeros(2), np.random.default_rng(0)).tolist() == [[0.0] * 3] * 2
    constant = wind_from_dict({"type": "constant", "velocity": [1, 2, 3]})
    assert constant == ConstantWind(velocity=(1.0, 2.0, 3.0))
    assert wind_from_dict({"type": "gust", "duration": 2.0, "ramp_down": True}) == DiscreteGust(
        duration=2.0, ramp_down=True
    )
    low = wind_from_dict({"type": "dryden", "altitude": 10.0, "w20": 5.0, "mean_wind": [1.0, 0.0, 0.0]})
    assert low == DrydenTurbulence.low_altitude(10.0, 5.0, mean_wind=(1.0, 0.0, 0.0))
    explicit = wind_from_dict({"type": "dryden", "sigma": [1, 1, 0.5], "scale_length": [50, 50, 10]})
    assert explicit == DrydenTurbulence(sigma=(1.0, 1.0, 0.5), scale_length=(50.0, 50.0, 10.0))


@pytest.mark.parametrize(
    ("raw", "field"),
    [
        ({}, "wind.type"),
        ({"type": "hurricane"}, "wind.type"),
        ({"type": "none", "velocity": [1, 0, 0]}, "wind.velocity"),
        ({"type": "constant", "velocity": [1, 0]}, "wind.velocity"),
        ({"type": "constant", "speed": 3.0}, "wind.speed"),
        ({"type": "gust", "duration": 0.0}, "wind.duration"),
        ({"type": "gust", "start_time": -1.0}, "wind.start_time"),
        ({"type": "gust", "ramp_down": 1}, "wind.ramp_down"),
        ({"type": "gust", "amplitude": [1, 0, float("nan")]}, "wind.amplitude[2]"),
        ({"type": "dryden", "sigma": [1, -1, 1]}, "wind.sigma[1]"),
        ({"type": "dryden", "scale_length": [10, 10, 0]}, "wind.scale_length[2]"),
        ({"type": "dryden", "min_airspeed": 0.0}, "wind.min_airspeed"),
        ({"type": "dryden", "altitude": 0.0}, "wind.altitude"),
        ({"type": "dryden", "altitude": 400.0}, "wind.altitude"),
        ({"type": "dryden", "w20": -5.0}, "wind.w20"),
        ({"type": "dryden", "w20": "moderate"}, "wind.w20"),
        ({"type": "dryden", "altitude": 10.0, "sigma": [1, 1, 1]}, "wind.sigma"),
        ({"type": "dryden", "altitude": 10.0, "scale_length": [1, 1, 1]}, "wind.scale_length"),
    ],
)
def test_bad_configs_raise_config_error_naming_the_field(raw: dict, field: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(field) + r"(?![\w\[])"):
        wind_from_dict(raw)


def test_non_table_config_is_an_error() -> None:
    with pytest.raises(ConfigError, match="wind"):
        wind_from_dict("dryden")  # type: ignore[arg-type]


def test_direct_construction_is_validated() -> None:
    with pytest.raises(ConfigError, match="DrydenTurbulence.sigma"):
        DrydenTurbulence(sigma=(1.0, -1.0, 1.0))
    with pytest.raises(ConfigError, match="DiscreteGust.duration"):
        DiscreteGust(duration=-1.0)
    with pytest.raises(ConfigError, match="DrydenLowAltitude.altitude"):
        DrydenTurbulence.low_altitude(-10.0, 5.0)


def test_every_field_declares_unit_and_doc() -> None:
    for cls in (ConstantWind, DiscreteGust, DrydenLowAltitude, DrydenTurbulence):
        for f in dataclasses.fields(cls):
            assert f.metadata["unit"] and f.metadata["doc"], f"{cls.__name__}.{f.name}"
