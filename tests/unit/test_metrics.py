"""Metrics against closed forms (the metrics module never sees a controller)."""

from __future__ import annotations

import numpy as np
import pytest

from quadctl.metrics import compute_time_stats, l2_held, l2_state, step_metrics


def test_l2_of_sine_over_whole_periods_is_sqrt_half_duration() -> None:
    t = np.linspace(0.0, 4 * np.pi, 40001)
    assert l2_state(t, np.sin(t)) == pytest.approx(np.sqrt(2 * np.pi), rel=1e-8)


def test_l2_of_held_input_is_the_exact_sum() -> None:
    t = np.array([0.0, 0.5, 1.5, 2.0])
    u = np.array([[2.0], [-1.0], [3.0], [99.0]])  # the last sample is never held
    expected = np.sqrt(4 * 0.5 + 1 * 1.0 + 9 * 0.5)
    assert l2_held(t, u)[0] == pytest.approx(expected, rel=1e-14)


def test_first_order_decay_rise_and_settling_times() -> None:
    tau = 0.2
    t = np.linspace(0.0, 3.0, 300001)
    m = step_metrics(t, 0.5 * np.exp(-t / tau))
    assert m["rise_time_s"] == pytest.approx(tau * np.log(9.0), abs=2e-5)
    assert m["settling_time_s"] == pytest.approx(tau * np.log(50.0), abs=2e-5)
    assert m["overshoot_pct"] == 0.0


def test_underdamped_overshoot_matches_second_order_formula() -> None:
    zeta, wn = 0.3, 5.0
    wd = wn * np.sqrt(1 - zeta**2)
    t = np.linspace(0.0, 10.0, 200001)
    # free response from e(0)=1, e'(0)=0
    e = np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t))
    m = step_metrics(t, e)
    assert m["overshoot_pct"] == pytest.approx(100 * np.exp(-zeta * np.pi / np.sqrt(1 - zeta**2)), rel=1e-4)


def test_unsettled_signal_reports_none() -> None:
    t = np.linspace(0.0, 1.0, 101)
    assert step_metrics(t, np.cos(2 * np.pi * t))["settling_time_s"] is None


def test_compute_time_stats_in_ms() -> None:
    s = compute_time_stats(np.array([1e-3, 2e-3, 3e-3]))
    assert s["median"] == pytest.approx(2.0) and s["max"] == pytest.approx(3.0) and s["first"] == pytest.approx(1.0)
    assert s["mean"] == pytest.approx(2.0) and s["p95"] == pytest.approx(2.9)
    assert compute_time_stats(np.zeros(0)) == dict.fromkeys(("mean", "median", "p95", "p99", "max", "first"))
