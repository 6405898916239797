"""A chunk of a campaign's runs flown into one Arrow table: what a worker sends back to the sweep.

A chunk holds the runs of one campaign, so of one kind (:mod:`quadctl.campaign.kinds`). A track chunk's
runs are flown by the batched engine into columns (:func:`quadctl.sim.batch.batch_columns`: grouped,
flown by one compiled call per group and thread, metrics in arrays), which become the table's columns
with no Python object per run besides its spec's identifiers; an attitude chunk's rows
(:func:`quadctl.campaign.attitude.attitude_rows`) are laid out as columns the same way, every row
checked to carry the same keys. The table's columns: the identifiers, one ``param_<name>`` column per
parameter sampled by a run of the chunk (null where a run does not sample it), then the kind's result
columns; the sweep checks it against its specs and the campaign's schema on arrays
(:func:`quadctl.campaign.storage.chunk_to_part`) before writing it as one part.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pyarrow as pa

from quadctl.campaign.attitude import AttitudeSpec, CampaignSpec, attitude_rows
from quadctl.sim.spec import IDENTIFIERS, PARAM_PREFIX, RunSpec, identifier_values


def _identifiers(specs: Sequence[CampaignSpec]) -> dict[str, pa.Array]:
    """The identifier columns of ``specs``' rows (they echo the specs) and their sampled values, as columns."""
    columns: dict[str, pa.Array] = {name: pa.array(values, pa.int64() if name in ("sample", "seed") else pa.string())
                                    for name, values in identifier_values(specs).items()}
    names = list(dict.fromkeys(k for s in specs for k in s.sampled))
    for name in names:
        values = [s.sampled.get(name) for s in specs]
        columns[PARAM_PREFIX + name] = pa.array(values, pa.float64())
    return columns


def _track_table(specs: Sequence[RunSpec], threads: int | None) -> pa.Table:
    from quadctl.sim.batch import batch_columns

    cols = batch_columns(specs, threads=threads)
    columns = _identifiers(specs)
    columns.update(status=pa.array(cols.status, pa.string()), cause=pa.array(cols.cause, pa.string()),
                   reason=pa.array(cols.reason, pa.string()))
    columns.update({name: pa.array(values) for name, values in cols.metrics.items()})
    columns.update({name: pa.array(values, mask=~cols.imu) for name, values in (cols.estimates or {}).items()})
    return pa.table(columns)


def rows_table(rows: Sequence[Mapping[str, Any]], specs: Sequence[CampaignSpec]) -> pa.Table:
    """The rows (dicts) of ``specs``, in their order, as a chunk's table; ValueError naming the first row whose
    keys are not those of the others (besides its ``param_`` ones: its spec's sampled values)."""
    if len(rows) != len(specs):
        raise ValueError(f"the engine returned {len(rows)} rows for {len(specs)} runs")
    columns = _identifiers(specs)
    results = [k for k in (rows[0] if rows else {}) if k not in columns and not k.startswith(PARAM_PREFIX)]
    expected = set(IDENTIFIERS).union(results)
    for row, spec in zip(rows, specs, strict=True):
        keys = set(row) - {PARAM_PREFIX + k for k in spec.sampled}
        if keys != expected:
            raise ValueError(f"row of run {spec.run_id}: missing keys {sorted(expected - keys)}, unexpected keys "
                             f"{sorted(keys - expected)}")
        for name in IDENTIFIERS:
            if row[name] != getattr(spec, name):
                raise ValueError(f"row of run {spec.run_id}: {name} = {row[name]!r}, its spec has "
                                 f"{getattr(spec, name)!r}")
    for name in results:
        values = [row[name] for row in rows]
        text = any(isinstance(v, str) for v in values)
        columns[name] = pa.array(values, pa.string()) if text else pa.array(np.asarray(values, dtype=float))
    return pa.table(columns)


def chunk_table(specs: Sequence[CampaignSpec], threads: int | None = None) -> pa.Table:
    """The rows of ``specs`` (one campaign's, so of one kind) as one table, in their order: a track chunk's from
    the batched engine (on ``threads`` threads, default :func:`quadctl.sim.batch.default_threads`), an attitude
    chunk's from :func:`attitude_rows`."""
    track = [s for s in specs if isinstance(s, RunSpec)]
    if len(track) == len(specs):
        return _track_table(track, threads)
    attitude = [s for s in specs if isinstance(s, AttitudeSpec)]
    if len(attitude) != len(specs):
        raise ValueError("a chunk holds the runs of one campaign, so of one kind")
    return rows_table(attitude_rows(attitude), attitude)


def failures(table: pa.Table) -> int:
    """How many rows of a chunk's table did not succeed (``status`` other than "ok")."""
    status = table.column("status").to_numpy(zero_copy_only=False)
    return int(np.count_nonzero(status != "ok"))


__all__ = ["chunk_table", "failures", "rows_table"]
