"""The short end of a sweep: per controller, over every scenario, runs, failures and the headline metrics.

``quadctl sweep`` prints this table and points to the full summary (per
scenario and controller, every metric: :mod:`quadctl.campaign.summary`)
in the output folder. The headline metrics are the first
:data:`HEADLINE_METRICS` of ``campaign.metrics``; their median and 95th
percentile are taken over the controller's successful runs of all
scenarios with a finite value (a metric of a window some scenarios lack,
such as ``velocity_error_max_event``, over the scenarios that have it),
from the values sorted first, so that the numbers do not depend on the
order of the rows on disk. A large campaign's come from its statistics
streamed over the parts (:mod:`quadctl.campaign.streamed_summary`), the same
numbers to the last bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa

from quadctl.campaign.storage import RESULT_UNITS, name_codes, read_results, require_manifest, succeeded
from quadctl.campaign.streamed_summary import FolderStats, folder_stats, streamed

#: How many of the campaign's metrics the overview shows.
HEADLINE_METRICS = 3


def _cell(v: np.ndarray, q: float) -> str:
    return "-" if v.size == 0 else f"{float(np.percentile(v, q)):.4g}"


def _lines(controllers: Sequence[str], metrics: Sequence[str], counts: Sequence[tuple[int, int]],
           cells: Sequence[Sequence[str]]) -> str:
    """The table from each controller's (runs, failed) and its cells (median and p95 of each metric, as text)."""
    width = max([10, *(len(c) + 2 for c in controllers)])
    heads = [f"{m} [{RESULT_UNITS.get(m, '-')}]" for m in metrics]
    cols = [max(22, len(h) + 2) for h in heads]
    lines = [f"{'controller':<{width}}{'runs':>6}{'failed':>9}"
             + "".join(f"{h:>{w}}" for h, w in zip(heads, cols, strict=True)),
             f"{'':<{width}}{'':>6}{'':>9}" + "".join(f"{'median':>{w - 11}}{'p95':>11}" for w in cols)]
    lines.append("-" * len(lines[0]))
    for c, (runs, failed), row in zip(controllers, counts, cells, strict=True):
        rate = f"{100.0 * failed / runs:.1f} %" if runs else "-"
        lines.append(f"{c:<{width}}{runs:>6}{rate:>9}"
                     + "".join(f"{row[2 * k]:>{w - 11}}{row[2 * k + 1]:>11}" for k, w in enumerate(cols)))
    return "\n".join(lines)


def overview(table: pa.Table, controllers: Sequence[str], metrics: Sequence[str]) -> str:
    """The table: one line per controller, runs, failure rate, median and p95 of each of ``metrics``."""
    ctrl = name_codes(table.column("controller"), controllers)
    ok = succeeded(table)
    values = {m: table.column(m).to_numpy(zero_copy_only=False).astype(float) for m in metrics}
    counts, cells = [], []
    for j in range(len(controllers)):
        sel = ctrl == j
        counts.append((int(sel.sum()), int((sel & ~ok).sum())))
        row = []
        for m in metrics:
            v = np.sort(values[m][sel & ok])
            v = v[np.isfinite(v)]
            row += [_cell(v, 50), _cell(v, 95)]
        cells.append(row)
    return _lines(controllers, metrics, counts, cells)


def streamed_overview(stats: FolderStats, metrics: Sequence[str]) -> str:
    """:func:`overview` from a folder's streamed statistics (taken with ``metrics`` as the headline)."""
    counts, cells = [], []
    for c in stats.controllers:
        st = stats.by_controller[c]
        counts.append((st.runs, st.failed))
        row = []
        for m in metrics:
            cell = st.cells[m]
            row += ["-", "-"] if cell is None else [f"{cell[0]:.4g}", f"{cell[1]:.4g}"]
        cells.append(row)
    return _lines(stats.controllers, metrics, counts, cells)


def folder_overview(out: str | Path, table: pa.Table | FolderStats | None = None) -> str:
    """The overview of a sweep's output folder (see the module docstring); ``table``: its rows if already
    read (with the columns controller, status and the headline metrics at least), or their streamed statistics
    (:func:`quadctl.campaign.summary.summary_rows`), else they are read here."""
    out = Path(out)
    manifest = require_manifest(out)
    resolved = manifest["resolved"]["campaign"]
    metrics = list(resolved["metrics"])[:HEADLINE_METRICS]
    if table is None:
        table = (folder_stats(out, headline=metrics) if streamed(manifest)
                 else read_results(out, columns=["controller", "status", *metrics]))
    rows = table.rows if isinstance(table, FolderStats) else table.num_rows
    head = f"campaign {manifest['campaign']}: {rows} of {manifest['runs']} runs, over every scenario"
    body = (streamed_overview(table, metrics) if isinstance(table, FolderStats)
            else overview(table, resolved["controllers"], metrics))
    return head + "\n" + body


__all__ = ["HEADLINE_METRICS", "folder_overview", "overview", "streamed_overview"]
