"""Summary of a campaign's results: per controller and scenario, failure rate and metric statistics.

For each (scenario, controller) pair: the number of runs on disk, how many
failed and the failure rate, and, for each metric of ``campaign.metrics``,
the mean, the median and the 95th percentile (numpy's default linear
interpolation between order statistics) over the successful runs whose value
is finite. Failed runs are left out of the statistics: a diverged flight has
no meaningful RMS error, and its share is the failure rate.

The rows are read in a stable order (:data:`quadctl.campaign.storage.ROW_ORDER`), so
the statistics are the same to the last bit whatever the order of the parts
(a resumed sweep's and an uninterrupted one's summaries are byte-identical).

Written to the output folder (each file atomically, never through a link): ``summary.txt`` (the printed table),
``summary.csv`` (one row per pair, columns ``<metric>_mean``, ``_median``,
``_p95``), ``summary.json`` (the same, nested) and ``summary.png`` (or the
``--format`` chosen: the failure rates, then one panel per metric: scenarios
along the axis, the controllers side by side within each in their colours;
boxes span the quartiles, whiskers 1.5 interquartile ranges, the darker line is
the median; a pair with few runs, such as a scenario flown once, shows them
as points).
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from quadctl.campaign.storage import RESULT_UNITS, ROW_ORDER, read_results, require_manifest
from quadctl.figure_style import DEFAULT_FILES, FigureFiles
from quadctl.figures import Figure, campaigns
from quadctl.files import atomic_write, atomic_write_json, atomic_write_text

STATISTICS: tuple[str, ...] = ("mean", "median", "p95")


def _stats(values: np.ndarray) -> dict[str, float | None]:
    v = values[np.isfinite(values)]
    if v.size == 0:
        return {k: None for k in STATISTICS}
    return {"mean": float(np.mean(v)), "median": float(np.median(v)), "p95": float(np.percentile(v, 95))}


def _columns(
    table: pa.Table, metrics: Sequence[str]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """controller, scenario, succeeded, and the columns of ``metrics`` (floats; with ``run_id`` too, as text,
    when the table has it), in :data:`ROW_ORDER`."""
    keys = [(k, "ascending") for k in ROW_ORDER if k in table.column_names]
    table = table.sort_by(keys) if keys else table  # reductions in one order, whatever the rows' order
    ctrl = np.asarray(table.column("controller").to_pylist(), dtype=object)
    scen = np.asarray(table.column("scenario").to_pylist(), dtype=object)
    ok = np.asarray(table.column("status").to_pylist(), dtype=object) == "ok"
    values = {m: table.column(m).to_numpy(zero_copy_only=False).astype(float) for m in metrics}
    if "run_id" in table.column_names:
        values["run_id"] = np.asarray(table.column("run_id").to_pylist(), dtype=object)
    return ctrl, scen, ok, values


def summarize(
    table: pa.Table, controllers: Sequence[str], scenarios: Sequence[str], metrics: Sequence[str]
) -> list[dict[str, Any]]:
    """One entry per (scenario, controller), scenario-major in the given orders.

    Each entry: ``scenario``, ``controller``, ``runs``, ``failed``,
    ``failure_rate`` (None without runs) and ``metrics``: metric ->
    {"mean", "median", "p95"} over the successful runs (None where there are none).
    """
    ctrl, scen, ok, values = _columns(table, metrics)
    out = []
    for s in scenarios:
        for c in controllers:
            sel = (ctrl == c) & (scen == s)
            runs = int(np.sum(sel))
            failed = int(np.sum(sel & ~ok))
            out.append(
                {
                    "scenario": s,
                    "controller": c,
                    "runs": runs,
                    "failed": failed,
                    "failure_rate": failed / runs if runs else None,
                    "metrics": {m: _stats(values[m][sel & ok]) for m in metrics},
                }
            )
    return out


def _num(v: float | None) -> str:
    return "-" if v is None else f"{v:.4g}"


def format_summary(entries: Sequence[dict[str, Any]], metrics: Sequence[str], header: str = "") -> str:
    """The summary as text: runs and failure rates, then one block per metric."""
    lines = [header] if header else []
    head = f"{'scenario':<18}{'controller':<12}{'runs':>6}{'failed':>8}{'failure rate':>14}"
    lines += [head, "-" * len(head)]
    for e in entries:
        rate = "-" if e["failure_rate"] is None else f"{100 * e['failure_rate']:.1f} %"
        lines.append(f"{e['scenario']:<18}{e['controller']:<12}{e['runs']:>6}{e['failed']:>8}{rate:>14}")
    for m in metrics:
        unit = RESULT_UNITS.get(m, "-")
        title = f"{m} [{unit}], over the successful runs"
        head = f"{'scenario':<18}{'controller':<12}{'mean':>11}{'median':>11}{'p95':>11}"
        lines += ["", title, head, "-" * len(head)]
        for e in entries:
            st = e["metrics"][m]
            lines.append(
                f"{e['scenario']:<18}{e['controller']:<12}"
                + "".join(f"{_num(st[k]):>11}" for k in STATISTICS)
            )
    return "\n".join(lines)


def _write_csv(path: Path, entries: Sequence[dict[str, Any]], metrics: Sequence[str]) -> None:
    """summary.csv (at ``path``, a temporary file of :func:`quadctl.files.atomic_write`)."""
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "scenario",
                "controller",
                "runs",
                "failed",
                "failure_rate",
                *(f"{m}_{k}" for m in metrics for k in STATISTICS),
            ]
        )
        for e in entries:
            stats = [e["metrics"][m][k] for m in metrics for k in STATISTICS]
            w.writerow(
                [
                    e["scenario"],
                    e["controller"],
                    e["runs"],
                    e["failed"],
                    "" if e["failure_rate"] is None else repr(e["failure_rate"]),
                    *("" if v is None else repr(v) for v in stats),
                ]
            )


def write_tables(
    out: Path, entries: Sequence[dict[str, Any]], metrics: Sequence[str], text: str
) -> list[Path]:
    """summary.txt, summary.csv and summary.json in ``out``, each written atomically (a temporary file
    renamed over it: a kill leaves the old file or the new one, and a link there is replaced, not followed)."""
    paths = [out / "summary.txt", out / "summary.csv", out / "summary.json"]
    atomic_write_text(paths[0], text + "\n")
    atomic_write(paths[1], lambda tmp: _write_csv(tmp, entries, metrics))
    units = {m: RESULT_UNITS.get(m, "-") for m in metrics}
    atomic_write_json(paths[2], {"units": units, "entries": list(entries)})
    return paths


#: by metric, then controller, then scenario: the values over the successful runs with a finite value.
ByPair = dict[str, dict[str, dict[str, np.ndarray]]]


def values_by_pair(table: pa.Table, controllers: Sequence[str], scenarios: Sequence[str], metrics: Sequence[str]
                   ) -> tuple[ByPair, dict[str, dict[str, dict[str, list[str]]]]]:
    """``values[metric][controller][scenario]`` over the successful runs with a finite value, in the summary's
    row order, and the ids of those runs ("" without a ``run_id`` column)."""
    ctrl, scen, ok, columns = _columns(table, metrics)
    run_ids = columns.get("run_id", np.full(len(ctrl), "", dtype=object))
    values: ByPair = {m: {c: {} for c in controllers} for m in metrics}
    ids: dict[str, dict[str, dict[str, list[str]]]] = {m: {c: {} for c in controllers} for m in metrics}
    for m in metrics:
        for c in controllers:
            for s in scenarios:
                sel = (ctrl == c) & (scen == s) & ok & np.isfinite(columns[m])
                values[m][c][s], ids[m][c][s] = columns[m][sel], [str(i) for i in run_ids[sel]]
    return values, ids


def failure_rates(entries: Sequence[dict[str, Any]], controllers: Sequence[str]) -> dict[str, list[float | None]]:
    """Each controller's failure rate per scenario (a fraction, None without runs), from :func:`summarize`."""
    return {c: [e["failure_rate"] for e in entries if e["controller"] == c] for c in controllers}


def summary_figure(table: pa.Table, controllers: Sequence[str], scenarios: Sequence[str], metrics: Sequence[str],
                   title: str = "") -> Figure:
    """The failure rates and the distribution of each metric over the successful runs
    (:func:`quadctl.figures.campaigns.summary`), as data; ``quadctl.figures.render_matplotlib.save`` writes it."""
    rates = failure_rates(summarize(table, controllers, scenarios, metrics), controllers)
    values, _ = values_by_pair(table, controllers, scenarios, metrics)
    return campaigns.summary(rates, values, {m: RESULT_UNITS.get(m, "-") for m in metrics}, scenarios, title)


def summarize_folder(out: str | Path, files: FigureFiles | None = DEFAULT_FILES) -> tuple[str, list[Path]]:
    """Summarise the results in a sweep's output folder: the text, and the files written there.

    The tables (summary.txt, .csv, .json) always; the figure
    (:func:`summary_figure`, summary.png or ``files.format``) unless ``files``
    is None.
    """
    out = Path(out)
    manifest = require_manifest(out)
    table = read_results(out)
    resolved = manifest["resolved"]
    controllers = resolved["campaign"]["controllers"]
    scenarios = [s["name"] for s in resolved["scenarios"]]
    metrics = resolved["campaign"]["metrics"]
    entries = summarize(table, controllers, scenarios, metrics)
    name = manifest["campaign"]
    header = f"campaign {name}: {table.num_rows} of {manifest['runs']} runs in {out}" + (
        "" if table.num_rows == manifest["runs"] else " (incomplete: rerun the sweep to finish it)"
    )
    text = format_summary(entries, metrics, header)
    paths = write_tables(out, entries, metrics, text)
    if files is not None:
        from quadctl.figures.render_matplotlib import save  # matplotlib only where figures are drawn

        paths.append(save(summary_figure(table, controllers, scenarios, metrics, f"campaign {name}"),
                          out / "summary", files))
    return text, paths


__all__ = [
    "STATISTICS",
    "ByPair",
    "failure_rates",
    "format_summary",
    "summarize",
    "summarize_folder",
    "summary_figure",
    "values_by_pair",
    "write_tables",
]
