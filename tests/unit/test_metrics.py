"""The metric tables and their in-loop accumulators against closed forms.

The accumulators are the compiled stages the simulators call at every sample
and step; here they are fed synthetic signals whose metrics are known in
closed form, sample by sample as a loop would.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from oracles import l2_held, l2_state, step_metrics

import quadctl.metrics as metrics
from quadctl.metrics.attitude import (
    ATTITUDE_METRICS,
    L2_METRICS,
    AttitudeSums,
    L2Sums,
    add_attitude_sample,
    add_attitude_step,
    zero_attitude_sample_sums,
    zero_attitude_step_sums,
)
from quadctl.metrics.flight import (
    FLIGHT_METRICS,
    FlightSums,
    add_sample,
    add_step,
    metric_windows,
    zero_sample_sums,
    zero_step_sums,
)
from quadctl.metrics.table import Metric, MetricTable
from quadctl.metrics.timing import compute_time_stats

DOCS = Path(__file__).resolve().parents[2] / "docs" / "metrics.md"


def _attitude_sums(t: np.ndarray, angles: np.ndarray, u: np.ndarray | None = None) -> AttitudeSums:
    """Feed the attitude accumulators sample by sample (angles (n, 3); inputs U2..U4 (n, 3) held, default 0;
    U1 = 9 outside its bounds, which the attitude metrics do not read)."""
    s, p = zero_attitude_sample_sums(), zero_attitude_step_sums()
    ref = np.zeros(9)
    u = np.zeros((t.size, 3)) if u is None else u
    lower, upper = np.full(4, -1.0), np.full(4, 1.0)
    for k in range(t.size):
        x = np.zeros(6)
        x[:3] = angles[k]
        s = add_attitude_sample(s, t[k], x, ref)
        if k < t.size - 1:
            u4 = np.concatenate(([9.0], u[k]))
            p = add_attitude_step(p, u4, np.clip(u4, lower, upper), lower, upper)
    dt = t[1] - t[0]
    return AttitudeSums(s, p, dt, t.size - 1, 0, 0.0, 0.0)


def test_every_metric_is_declared_once_with_unit_meaning_source_and_window() -> None:
    for table in metrics.TABLES:
        assert len(set(table.names)) == len(table.names)
        for m in table:
            assert m.name.isidentifier() and m.unit and m.doc and m.source and m.window, m.name


def test_docs_metrics_md_is_generated_from_the_tables() -> None:
    assert DOCS.read_text(encoding="utf-8") == metrics.markdown(), "regenerate: quadctl metrics --markdown"


def test_attitude_l2_is_the_trapezoidal_rule_and_the_held_sum() -> None:
    t = np.linspace(0.0, 4 * np.pi, 4001)
    angles = np.column_stack([np.sin(t), 0.5 * np.sin(t), np.zeros_like(t)])
    u = np.column_stack([np.full(t.size, 0.5), np.full(t.size, 2.0), np.zeros(t.size)])
    m = ATTITUDE_METRICS.compute(_attitude_sums(t, angles, u))
    # sin over two whole periods: the trapezoidal rule is exact up to the sampling of the end points
    assert m["L2_x_phi"] == pytest.approx(np.sqrt(2 * np.pi), rel=1e-10)
    assert m["L2_x_phi"] == pytest.approx(l2_state(t, angles[:, 0]), rel=1e-12)
    assert m["L2_x"] == pytest.approx(1.5 * np.sqrt(2 * np.pi), rel=1e-10)
    # held inputs: the exact sum; the second input saturates at 1 (applied) but was commanded 2
    assert m["L2_u_U2"] == pytest.approx(0.5 * np.sqrt(4 * np.pi), rel=1e-12)
    assert m["L2_u_U3"] == pytest.approx(l2_held(t, np.ones(t.size)), rel=1e-12)
    assert (m["peak_U3"], m["peak_cmd_U3"], m["saturated_fraction_U3"], m["saturated_fraction"]) == (1.0, 2.0, 1.0, 1.0)
    assert m["saturated_fraction_U2"] == 0.0


def test_the_tuners_l2_table_is_part_of_table_3_declared_once() -> None:
    """L2_METRICS's metrics are ATTITUDE_METRICS's (name, unit, meaning, source, window) and, from the same
    accumulators, have the same values to the last bit."""
    whole = {m.name: m for m in ATTITUDE_METRICS}
    for m in L2_METRICS:
        assert (m.unit, m.doc, m.source, m.window) == (whole[m.name].unit, whole[m.name].doc, whole[m.name].source,
                                                       whole[m.name].window), m.name
    t = np.linspace(0.0, 2.0, 2001)
    angles = np.column_stack([np.exp(-3 * t), 0.2 * np.cos(5 * t), -0.1 * t])
    u = np.column_stack([np.sin(t), np.full(t.size, 2.0), 0.3 * t])
    a = _attitude_sums(t, angles, u)
    l2 = L2Sums(a.sample.errors, a.step.inputs, a.dt, a.steps, 0, 0.0, 0.0)
    got, expected = L2_METRICS.compute(l2), ATTITUDE_METRICS.compute(a)
    assert got == {name: expected[name] for name in L2_METRICS.names}
    assert got["L2_x"] > 0 and got["L2_u"] > 0


def test_first_order_decay_rise_and_settling_times() -> None:
    tau = 0.2
    t = np.linspace(0.0, 3.0, 30001)
    e = 0.5 * np.exp(-t / tau)
    m = ATTITUDE_METRICS.compute(_attitude_sums(t, np.column_stack([e, e, e])))
    assert m["rise_time_s_phi"] == pytest.approx(tau * np.log(9.0), abs=2e-4)
    assert m["settling_time_s_phi"] == pytest.approx(tau * np.log(50.0), abs=2e-4)
    assert m["overshoot_pct_phi"] == 0.0
    oracle = step_metrics(t, e)
    assert m["settling_time_s_theta"] == pytest.approx(oracle["settling_time_s"], abs=1e-12)
    assert m["rise_time_s_psi"] == pytest.approx(oracle["rise_time_s"], abs=1e-12)


def test_underdamped_overshoot_matches_the_second_order_formula_and_an_axis_at_rest_is_undefined() -> None:
    zeta, wn = 0.3, 5.0
    wd = wn * np.sqrt(1 - zeta**2)
    t = np.linspace(0.0, 10.0, 100001)
    e = np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t))
    unsettled = np.cos(2 * np.pi * t)
    m = ATTITUDE_METRICS.compute(_attitude_sums(t, np.column_stack([e, np.zeros_like(t), unsettled])))
    assert m["overshoot_pct_phi"] == pytest.approx(100 * np.exp(-zeta * np.pi / np.sqrt(1 - zeta**2)), rel=1e-4)
    assert all(math.isnan(m[f"{k}_theta"]) for k in ("rise_time_s", "settling_time_s", "overshoot_pct"))
    assert math.isnan(m["settling_time_s_psi"])  # a cosine never settles


def test_flight_metrics_windows_and_sources() -> None:
    """A synthetic flight: velocity error 1 m/s on X before t = 1 s and 0.1 after; a pulse in the event window."""
    dt, n = 0.01, 300
    w = metric_windows(1.0, (2.0, 2.5))
    s, p = zero_sample_sums(), zero_step_sums()
    vref = np.zeros((n + 1, 3))
    pref = np.zeros((n + 1, 3))
    lower, upper = (0.0, -1.0, -1.0, -1.0), (10.0, 1.0, 1.0, 1.0)
    for k in range(n + 1):
        t = k * dt
        x = np.zeros(12)
        x[3] = -(1.0 if t < 1.0 else 0.1) - (0.4 if 2.0 <= t < 2.5 else 0.0)
        x[0] = 0.3  # 0.3 m off the reference position throughout
        x[6] = math.radians(10.0) if k == 50 else 0.0
        s = add_sample(s, t, x, vref, pref, k, w)
        if k < n:
            u_cmd = np.array([5.0, 2.0 if k < 30 else 0.0, 0.0, 0.0])
            u = np.clip(u_cmd, lower, upper)
            o = np.array([5.0, 0.02, 0.0, 0.0])  # attitude reference 0.02 rad of roll
            p = add_step(p, t, u_cmd, u, o, x, lower, upper, w)
    m = FLIGHT_METRICS.compute(FlightSums(s, p, dt, n, 0, 0.0, 0.0))
    times = np.arange(n + 1) * dt
    settled = times >= 1.0
    vx = np.where(times < 1.0, 1.0, 0.1) + np.where((times >= 2.0) & (times < 2.5), 0.4, 0.0)
    assert m["velocity_rms_x"] == pytest.approx(np.sqrt(np.mean(vx[settled] ** 2)), rel=1e-12)
    assert m["velocity_rms_y"] == 0.0 and m["velocity_rms"] == pytest.approx(m["velocity_rms_x"], rel=1e-15)
    assert m["velocity_rms_flight"] == pytest.approx(np.sqrt(np.mean(vx**2)), rel=1e-12)
    assert m["velocity_error_max"] == pytest.approx(0.5) and m["velocity_error_max_event"] == pytest.approx(0.5)
    assert m["position_error_rms"] == pytest.approx(0.3) and m["position_error_final"] == pytest.approx(0.3)
    assert m["max_tilt_deg"] == pytest.approx(10.0)
    assert m["L2_U1"] == pytest.approx(5.0 * np.sqrt(n * dt), rel=1e-12)
    assert (m["peak_U2"], m["peak_cmd_U2"]) == (1.0, 2.0)
    assert m["saturated_fraction_U2"] == pytest.approx(30 / n) == m["saturated_fraction"]
    assert m["attitude_error_rms_deg"] == pytest.approx(math.degrees(0.02), rel=1e-12)
    assert m["t_end"] == pytest.approx(n * dt)
    no_event = FLIGHT_METRICS.compute(FlightSums(zero_sample_sums(), zero_step_sums(), dt, 0, 0, 0.0, 0.0))
    assert math.isnan(no_event["velocity_error_max_event"]) and math.isnan(no_event["velocity_rms"])


def test_compute_time_stats_in_ms_over_the_run_and_its_transient() -> None:
    s = compute_time_stats(np.array([1e-3, 2e-3, 3e-3, 10e-3]), np.array([0.0, 0.1, 0.2, 0.5]), transient_s=0.3)
    run, tr = s["run"], s["transient"]
    assert run["calls"] == 4 and run["max"] == pytest.approx(10.0) and run["first"] == pytest.approx(1.0)
    assert tr["calls"] == 3 and tr["median"] == pytest.approx(2.0) and tr["mean"] == pytest.approx(2.0)
    assert compute_time_stats(np.zeros(0))["run"]["median"] is None


def test_flight_metrics_columns_are_each_flights_metrics_bit_for_bit() -> None:
    """compute_columns on accumulators as columns gives, flight by flight, compute's values to the last bit: random
    sums, flights of no step or no settled sample (the NaN and 0 branches), a non-finite sum, and sums whose
    squares and roots round at their last bits."""
    from quadctl.metrics.flight import SUMS_SIZE, sums_of_row

    rng = np.random.default_rng(25)
    n = 2000
    rows = rng.lognormal(0.0, 3.0, size=(n, SUMS_SIZE)) * rng.choice([1.0, 1e-150, 1e150], size=(n, SUMS_SIZE))
    counts = [0, 1, 13, 27, 32]  # n, n_settled, n_event, steps, settled steps
    rows[:, counts] = rng.integers(0, 4, size=(n, len(counts)))  # a quarter of each count is 0
    rows[::97, 2] = np.inf
    rows[::89, 9] = np.nan
    steps = rng.integers(0, 6, size=n)
    walls, setups = rng.random(n), rng.random(n)
    dt = 0.002
    columns = FLIGHT_METRICS.compute_columns(
        FlightSums._make((*sums_of_row(list(rows.T)), dt, steps, np.zeros(n), walls, setups)), n)
    each = [FLIGHT_METRICS.compute(FlightSums(*sums_of_row(rows[j].tolist()), dt, int(steps[j]), 0,
                                              float(walls[j]), float(setups[j]))) for j in range(n)]
    assert list(columns) == list(FLIGHT_METRICS.names)
    for name, values in columns.items():
        expected = np.array([e[name] for e in each])
        np.testing.assert_array_equal(values.view(np.uint64), expected.view(np.uint64), err_msg=name)


def test_a_metric_without_a_columns_form_is_named() -> None:
    table = MetricTable("t", (Metric("m", "-", "d", "s", "w", lambda f: 0.0),))
    with pytest.raises(ValueError, match="metric m of t has no columns form"):
        table.compute_columns(None, 3)
