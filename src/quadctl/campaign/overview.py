"""The short end of a sweep: per controller, over every scenario, runs, failures and the headline metrics.

``quadctl sweep`` prints this table and points to the full summary (per
scenario and controller, every metric: :mod:`quadctl.campaign.summary`)
in the output folder. The headline metrics are the first
:data:`HEADLINE_METRICS` of ``campaign.metrics``; their median and 95th
percentile are taken over the controller's successful runs of all
scenarios with a finite value (a metric of a window some scenarios lack,
such as ``velocity_error_max_event``, over the scenarios that have it),
from the values sorted first, so that the numbers do not depend on the
order of the rows on disk.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa

from quadctl.campaign.storage import RESULT_UNITS, read_results, require_manifest
from quadctl.campaign.summary import name_codes, succeeded

#: How many of the campaign's metrics the overview shows.
HEADLINE_METRICS = 3


def _cell(v: np.ndarray, q: float) -> str:
    return "-" if v.size == 0 else f"{float(np.percentile(v, q)):.4g}"


def overview(table: pa.Table, controllers: Sequence[str], metrics: Sequence[str]) -> str:
    """The table: one line per controller, runs, failure rate, median and p95 of each of ``metrics``."""
    ctrl = name_codes(table.column("controller"), controllers)
    ok = succeeded(table)
    values = {m: table.column(m).to_numpy(zero_copy_only=False).astype(float) for m in metrics}
    width = max([10, *(len(c) + 2 for c in controllers)])
    heads = [f"{m} [{RESULT_UNITS.get(m, '-')}]" for m in metrics]
    cols = [max(22, len(h) + 2) for h in heads]
    lines = [f"{'controller':<{width}}{'runs':>6}{'failed':>9}"
             + "".join(f"{h:>{w}}" for h, w in zip(heads, cols, strict=True)),
             f"{'':<{width}}{'':>6}{'':>9}" + "".join(f"{'median':>{w - 11}}{'p95':>11}" for w in cols)]
    lines.append("-" * len(lines[0]))
    for j, c in enumerate(controllers):
        sel = ctrl == j
        runs, failed = int(sel.sum()), int((sel & ~ok).sum())
        rate = f"{100.0 * failed / runs:.1f} %" if runs else "-"
        cells = []
        for m, w in zip(metrics, cols, strict=True):
            v = np.sort(values[m][sel & ok])
            v = v[np.isfinite(v)]
            cells.append(f"{_cell(v, 50):>{w - 11}}{_cell(v, 95):>11}")
        lines.append(f"{c:<{width}}{runs:>6}{rate:>9}" + "".join(cells))
    return "\n".join(lines)


def folder_overview(out: str | Path, table: pa.Table | None = None) -> str:
    """The overview of a sweep's output folder (see the module docstring); ``table``: its rows if already
    read (with the columns controller, status and the headline metrics at least), else they are read here."""
    out = Path(out)
    manifest = require_manifest(out)
    resolved = manifest["resolved"]["campaign"]
    metrics = list(resolved["metrics"])[:HEADLINE_METRICS]
    if table is None:
        table = read_results(out, columns=["controller", "status", *metrics])
    head = f"campaign {manifest['campaign']}: {table.num_rows} of {manifest['runs']} runs, over every scenario"
    return head + "\n" + overview(table, resolved["controllers"], metrics)


__all__ = ["HEADLINE_METRICS", "folder_overview", "overview"]
