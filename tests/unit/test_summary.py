"""The campaign summary computed from columns (one sort, one slice per pair) against the per-row oracle.

The oracle is the implementation the summary had before it was vectorised (issue 25), kept here word for
word: object arrays of the rows' strings and one boolean mask per (scenario, controller). The new one must
give the same entries to the last bit (the mean summed in the same order), and the same values and run ids
per pair, on tables with several scenarios and controllers, failed runs, NaNs and nulls, infinities, empty
pairs, rows of a controller or scenario not asked for, a repeated sample and rows in any order.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest

from quadctl.campaign.failure_probability import failure_estimate
from quadctl.campaign.storage import ROW_ORDER, result_schema
from quadctl.campaign.summary import summarize, values_by_pair

METRICS = ["velocity_rms", "position_error_rms", "max_tilt_deg"]
CONTROLLERS = ["pid", "lqr", "smc"]
SCENARIOS = ["nominal", "wind", "empty"]


# --------------------------------------------------------------------------- the oracle (the old code)
def _old_stats(values: np.ndarray) -> dict[str, float | None]:
    v = values[np.isfinite(values)]
    if v.size == 0:
        return {k: None for k in ("mean", "median", "p95")}
    return {"mean": float(np.mean(v)), "median": float(np.median(v)), "p95": float(np.percentile(v, 95))}


def _old_columns(table: pa.Table, metrics: Sequence[str]) -> tuple[Any, Any, Any, dict[str, np.ndarray]]:
    keys = [(k, "ascending") for k in ROW_ORDER if k in table.column_names]
    table = table.sort_by(keys) if keys else table
    ctrl = np.asarray(table.column("controller").to_pylist(), dtype=object)
    scen = np.asarray(table.column("scenario").to_pylist(), dtype=object)
    ok = np.asarray(table.column("status").to_pylist(), dtype=object) == "ok"
    values = {m: table.column(m).to_numpy(zero_copy_only=False).astype(float) for m in metrics}
    if "run_id" in table.column_names:
        values["run_id"] = np.asarray(table.column("run_id").to_pylist(), dtype=object)
    return ctrl, scen, ok, values


def _old_summarize(table: pa.Table, controllers: Sequence[str], scenarios: Sequence[str],
                   metrics: Sequence[str]) -> list[dict[str, Any]]:
    ctrl, scen, ok, values = _old_columns(table, metrics)
    out = []
    for s in scenarios:
        for c in controllers:
            sel = (ctrl == c) & (scen == s)
            runs = int(np.sum(sel))
            failed = int(np.sum(sel & ~ok))
            e = failure_estimate(failed, runs)  # its intervals: tests/unit/test_failure_probability.py
            out.append({"scenario": s, "controller": c, "runs": runs, "failed": failed,
                        "failure_rate": failed / runs if runs else None,
                        "failure_interval": {"confidence": 0.95, "clopper_pearson": list(e.clopper_pearson),
                                             "wilson": list(e.wilson)},
                        "metrics": {m: _old_stats(values[m][sel & ok]) for m in metrics}})
    return out


def _old_values_by_pair(table: pa.Table, controllers: Sequence[str], scenarios: Sequence[str],
                        metrics: Sequence[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    ctrl, scen, ok, columns = _old_columns(table, metrics)
    run_ids = columns.get("run_id", np.full(len(ctrl), "", dtype=object))
    values: dict[str, Any] = {m: {c: {} for c in controllers} for m in metrics}
    ids: dict[str, Any] = {m: {c: {} for c in controllers} for m in metrics}
    for m in metrics:
        for c in controllers:
            for s in scenarios:
                sel = (ctrl == c) & (scen == s) & ok & np.isfinite(columns[m])
                values[m][c][s], ids[m][c][s] = columns[m][sel], [str(i) for i in run_ids[sel]]
    return values, ids


# --------------------------------------------------------------------------- tables
def _table(rng: np.random.Generator, n: int, repeat_samples: bool = False) -> pa.Table:
    """``n`` rows of the result schema in a random order: controllers and scenarios drawn (some not in
    CONTROLLERS / SCENARIOS, none in scenario 'empty'), a fifth failed, NaNs, nulls and infinities in the
    metrics, values spanning decades (a different summation order would change the means' last bits)."""
    schema = result_schema(["mass"])
    ctrl = rng.choice(["pid", "lqr", "smc", "fl"], size=n, p=[0.4, 0.3, 0.2, 0.1])
    scen = rng.choice(["nominal", "wind", "gusts"], size=n, p=[0.5, 0.4, 0.1])
    sample = rng.integers(0, max(n // 8, 2), size=n) if repeat_samples else rng.permutation(n)
    status = np.where(rng.random(n) < 0.2, "failed", "ok")
    cols: dict[str, Any] = {f.name: pa.nulls(n, f.type) for f in schema}
    cols.update({
        "run_id": pa.array([f"{c}/{s}/{k:05d}/{i}" for i, (c, s, k) in enumerate(zip(ctrl, scen, sample,
                                                                                       strict=True))]),
        "campaign": pa.array(["t"] * n), "controller": pa.array(ctrl), "scenario": pa.array(scen),
        "sample": pa.array(sample, pa.int64()), "seed": pa.array(rng.integers(0, 2**40, size=n), pa.int64()),
        "status": pa.array(status), "cause": pa.array([""] * n), "reason": pa.array([""] * n),
    })
    for m in METRICS:
        v = 10.0 ** rng.uniform(-8, 8, size=n) * rng.choice([-1.0, 1.0], size=n)
        v[rng.random(n) < 0.05] = np.nan
        v[rng.random(n) < 0.02] = np.inf
        mask = rng.random(n) < 0.05
        cols[m] = pa.array(v, pa.float64(), mask=mask)
    return pa.table([cols[f.name] for f in schema], schema=schema)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("repeat_samples", [False, True])
def test_summarize_equals_the_per_row_oracle(seed: int, repeat_samples: bool) -> None:
    table = _table(np.random.default_rng(seed), 3000, repeat_samples)
    new = summarize(table, CONTROLLERS, SCENARIOS, METRICS)
    assert new == _old_summarize(table, CONTROLLERS, SCENARIOS, METRICS)
    assert len(new) == len(SCENARIOS) * len(CONTROLLERS)
    assert all(e["runs"] == 0 and e["failure_rate"] is None for e in new if e["scenario"] == "empty")
    assert any(e["failed"] for e in new) and any(e["metrics"]["velocity_rms"]["mean"] for e in new)


def test_summarize_equals_the_oracle_in_any_row_order_and_on_edge_tables() -> None:
    rng = np.random.default_rng(7)
    table = _table(rng, 500)
    expected = _old_summarize(table, CONTROLLERS, SCENARIOS, METRICS)
    shuffled = table.take(pa.array(rng.permutation(table.num_rows)))
    assert summarize(shuffled, CONTROLLERS, SCENARIOS, METRICS) == expected
    for t in (table.slice(0, 0), table.slice(0, 1), table.drop_columns(["sample"]),
              table.drop_columns(["sample", "run_id"])):
        assert summarize(t, CONTROLLERS, SCENARIOS, METRICS) == _old_summarize(t, CONTROLLERS, SCENARIOS, METRICS)
    assert summarize(table, CONTROLLERS, SCENARIOS, []) == _old_summarize(table, CONTROLLERS, SCENARIOS, [])


@pytest.mark.parametrize("repeat_samples", [False, True])
def test_values_by_pair_equals_the_oracle(repeat_samples: bool) -> None:
    table = _table(np.random.default_rng(3), 2000, repeat_samples)
    values, ids = values_by_pair(table, CONTROLLERS, SCENARIOS, METRICS)
    old_values, old_ids = _old_values_by_pair(table, CONTROLLERS, SCENARIOS, METRICS)
    assert ids == old_ids
    for m in METRICS:
        for c in CONTROLLERS:
            for s in SCENARIOS:
                assert np.array_equal(values[m][c][s], old_values[m][c][s])
                assert values[m][c][s].size == len(ids[m][c][s])
    no_ids = table.drop_columns(["run_id"])
    assert values_by_pair(no_ids, CONTROLLERS, SCENARIOS, METRICS)[1] == _old_values_by_pair(
        no_ids, CONTROLLERS, SCENARIOS, METRICS)[1]


def test_the_failure_probability_s_intervals_are_in_every_output(tmp_path: Path) -> None:
    """summary.txt, .csv and .json carry each pair's Clopper-Pearson and Wilson intervals at the level asked for;
    a pair without a failure is bounded all the same."""
    from quadctl.campaign.summary import FAILURE_COLUMNS, format_summary, write_tables

    table = _table(np.random.default_rng(3), 2000)
    entries = summarize(table, CONTROLLERS, SCENARIOS, METRICS, confidence=0.99)
    for e in entries:
        expected = failure_estimate(e["failed"], e["runs"], 0.99)
        assert e["failure_interval"] == {"confidence": 0.99, "clopper_pearson": list(expected.clopper_pearson),
                                         "wilson": list(expected.wilson)}
    text = format_summary(entries, METRICS)
    assert "Clopper-Pearson 99 %" in text and "Wilson 99 %" in text
    write_tables(tmp_path, entries, METRICS, text)
    with (tmp_path / "summary.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    for row, e in zip(rows, entries, strict=True):
        got = [float(row[c]) for c in FAILURE_COLUMNS]
        assert got == [*e["failure_interval"]["clopper_pearson"], *e["failure_interval"]["wilson"]]
    none = table.filter(pc.equal(table.column("status"), "ok"))
    clean = summarize(none, CONTROLLERS, SCENARIOS, METRICS)
    e = next(e for e in clean if e["runs"])
    assert e["failed"] == 0 and e["failure_interval"]["clopper_pearson"] == pytest.approx(
        [0.0, 1.0 - 0.025 ** (1.0 / e["runs"])], rel=1e-9)
