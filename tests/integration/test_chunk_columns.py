"""A sweep's chunk flown by its worker's path against the same runs built and flown one by one, bit for bit.

The worker (:func:`quadctl.campaign.runner.fly_chunk`) draws a chunk's seeds and sampled values as arrays
(:func:`quadctl.campaign.runs.draw_runs`), flies each group of runs by one driver call and computes their
metrics as columns (:meth:`quadctl.metrics.table.MetricTable.compute_columns`). The reference here is the
per-run way: each run's spec from its own draws (:func:`~quadctl.campaign.runs.run_spec`: one SeedSequence
per stream), its row from its own logged flight (:func:`~quadctl.sim.batch.flight_of_spec`: the metrics
computed from one record of accumulators) and the spec's identifiers and sampled values, laid out by
:func:`~quadctl.campaign.storage.rows_to_table`. The chunk mixes scenarios that sample several parameters of
every distribution, runs that fail, wind with sensor noise (a driver call per run) and an IMU (the estimator's
metrics, null elsewhere); every column but the timings must match, floats compared as their bits.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pytest

from quadctl.campaign.config import Campaign, load_campaign
from quadctl.campaign.plan import Chunk
from quadctl.campaign.runner import fly_chunk
from quadctl.campaign.runs import run_spec
from quadctl.campaign.storage import campaign_schema, rows_to_table
from quadctl.sim.batch import flight_of_spec
from quadctl.sim.spec import IDENTIFIERS, PARAM_PREFIX, RunSpec

pytestmark = pytest.mark.integration

MIXED = """[campaign]
name = "mixed"
controllers = ["lqr"]
samples = 6
seed = 3
duration = 3.0
dt = 0.002

[envelope]
max_position_error = 3.0

[[scenario]]
name = "uncertain"
[scenario.uncertainty]
mass = { dist = "normal", sigma = 0.1, relative = true }
Ix = { dist = "uniform", low = 0.8, high = 1.2, relative = true }
thrust_coeff = { dist = "truncnormal", sigma = 0.1, low = 0.8, high = 1.2, relative = true }
arm_length = { dist = "lognormal", sigma = 0.05, relative = false }

[[scenario]]
name = "heavy"                    # up to 4 x the mass: the heavier ones sink away and fail
[scenario.uncertainty]
mass = { dist = "uniform", low = 1.0, high = 4.0, relative = true }

[[scenario]]
name = "gusty"
wind = { type = "dryden", altitude = 10.0, w20 = 5.0, mean_wind = [3.0, 0.0, 0.0] }
sensor_noise = { angles = 0.003, rates = 0.02 }

[[scenario]]
name = "imu"
imu = { rate = 500.0 }
[scenario.uncertainty]
Iz = { dist = "normal", sigma = 0.1, relative = true }
"""

#: Ranges that start and end inside the scenarios' samples.
CHUNK = Chunk("lqr", (("uncertain", 1, 6), ("heavy", 0, 6), ("gusty", 2, 5), ("imu", 0, 4)))
TIMING = ("sim_wall_time_s", "setup_time_s")


def _per_run(campaign: Campaign, chunk: Chunk) -> tuple[list[RunSpec], list[dict[str, Any]]]:
    """The chunk's specs and rows, run by run: each spec drawn alone, each row from its logged flight."""
    specs, rows = [], []
    for scenario, a, b in chunk.ranges:
        for k in range(a, b):
            spec = run_spec(campaign, chunk.controller, scenario, k)
            flight = flight_of_spec(spec)
            row: dict[str, Any] = {name: getattr(spec, name) for name in IDENTIFIERS}
            row.update({PARAM_PREFIX + p: v for p, v in spec.sampled.items()})
            row.update(status=flight.outcome.status, cause=flight.outcome.cause, reason=flight.outcome.reason)
            row.update(flight.metrics)
            specs.append(spec)
            rows.append(row)
    return specs, rows


def _bits(column: pa.ChunkedArray) -> tuple[np.ndarray, np.ndarray]:
    array = column.combine_chunks()
    valid = np.asarray(array.is_valid().to_numpy(zero_copy_only=False), dtype=bool)
    return valid, array.to_numpy(zero_copy_only=False).view(np.uint64)[valid]


def test_a_chunk_is_its_runs_flown_one_by_one_bit_for_bit(tmp_path: Path) -> None:
    path = tmp_path / "mixed.toml"
    path.write_text(MIXED)
    campaign = load_campaign(path)
    table = fly_chunk(pickle.dumps(campaign), CHUNK)
    specs, rows = _per_run(campaign, CHUNK)
    expected = rows_to_table(rows, specs, campaign_schema(campaign))
    assert table.schema == expected.schema and table.num_rows == expected.num_rows == CHUNK.runs
    status = table.column("status").to_pylist()
    assert "failed" in status and "ok" in status, "the chunk must hold failed and successful runs"
    assert 0 < table.column("estimate_error_rms_deg").null_count < table.num_rows
    for name in table.column_names:
        if name in TIMING:
            continue
        if pa.types.is_floating(table.schema.field(name).type):
            (valid, bits), (valid_expected, bits_expected) = _bits(table.column(name)), _bits(expected.column(name))
            np.testing.assert_array_equal(valid, valid_expected, err_msg=f"{name}: nulls")
            np.testing.assert_array_equal(bits, bits_expected, err_msg=name)
        else:
            assert table.column(name).equals(expected.column(name)), name
