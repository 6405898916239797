"""Summary of a campaign's results: per controller and scenario, failure rate and metric statistics.

For each (scenario, controller) pair: the number of runs on disk, how many
failed and the failure rate, with its Clopper-Pearson and Wilson intervals at a confidence level
(default 95 %: :mod:`quadctl.campaign.failure_probability`; 0 failures in n runs still bound the
probability, below about 3.7 / n), and, for each metric of ``campaign.metrics``,
the mean, the median and the 95th percentile (numpy's default linear
interpolation between order statistics) over the successful runs whose value
is finite. Failed runs are left out of the statistics: a diverged flight has
no meaningful RMS error, and its share is the failure rate.

The rows are reduced in a stable order (:data:`quadctl.campaign.storage.ROW_ORDER`), so
the statistics are the same to the last bit whatever the order of the parts
(a resumed sweep's and an uninterrupted one's summaries are byte-identical).
They are computed from the table's columns as arrays, without a Python object
per row (:class:`Groups`: the rows sorted once by pair, then one slice per
pair), and only the columns a summary needs are read (:func:`summary_rows`).

Written to the output folder (each file atomically, never through a link): ``summary.txt`` (the printed table),
``summary.csv`` (one row per pair, columns ``failure_rate``, its intervals ``failure_cp_low``, ``failure_cp_high``,
``failure_wilson_low``, ``failure_wilson_high``, then ``<metric>_mean``, ``_median``,
``_p95``), ``summary.json`` (the same, nested; the level in each entry's ``failure_interval``) and
``summary.png`` (or the ``--format`` chosen: the failure rates, then one panel per metric: scenarios
along the axis, the controllers side by side within each in their colours;
boxes span the quartiles, whiskers 1.5 interquartile ranges, the darker line is
the median; a pair with few runs, such as a scenario flown once, shows them
as points).
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TypeAlias

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from quadctl.campaign.failure_probability import DEFAULT_CONFIDENCE, failure_estimate
from quadctl.campaign.overview import HEADLINE_METRICS
from quadctl.campaign.storage import RESULT_UNITS, ROW_ORDER, name_codes, read_results, require_manifest, succeeded
from quadctl.campaign.streamed_summary import FolderStats, folder_stats, streamed
from quadctl.figure_style import DEFAULT_FILES, FigureFiles
from quadctl.figures import Figure, campaigns
from quadctl.figures.spec import BoxStats
from quadctl.files import atomic_write, atomic_write_json, atomic_write_text

STATISTICS: tuple[str, ...] = ("mean", "median", "p95")

#: The columns of summary.csv after ``failure_rate``: its intervals' ends.
FAILURE_COLUMNS: tuple[str, ...] = ("failure_cp_low", "failure_cp_high", "failure_wilson_low", "failure_wilson_high")

#: The columns a summary reads besides the metrics: the groups, the status and the row order.
SUMMARY_COLUMNS: tuple[str, ...] = ("run_id", "controller", "scenario", "sample", "status")


def _stats(values: np.ndarray) -> dict[str, float | None]:
    v = values[np.isfinite(values)]
    if v.size == 0:
        return {k: None for k in STATISTICS}
    return {"mean": float(np.mean(v)), "median": float(np.median(v)), "p95": float(np.percentile(v, 95))}


class Groups:
    """The rows of a table grouped by (scenario, controller), without a Python object per row.

    Group ``g = scenarios.index(s) * len(controllers) + controllers.index(c)``;
    rows whose controller or scenario is not among those given belong to no
    group. ``order`` lists the rows group by group, each group's rows in
    :data:`ROW_ORDER` (the order :func:`summarize` has always reduced them in,
    so a mean's floating-point sum is the same to the last bit);
    ``bounds[g]:bounds[g + 1]`` is group g's slice of ``order``; ``ok`` marks
    the successful runs, in ``order``.
    """

    def __init__(self, table: pa.Table, controllers: Sequence[str], scenarios: Sequence[str]) -> None:
        self.table = table
        self.controllers, self.scenarios = list(controllers), list(scenarios)
        n_c = len(self.controllers)
        self.count = len(self.scenarios) * n_c
        c = name_codes(table.column("controller"), self.controllers)
        s = name_codes(table.column("scenario"), self.scenarios)
        group = np.where((c >= 0) & (s >= 0), s * n_c + c, self.count)  # count: no group
        self.order = _in_row_order(table, group)
        self.bounds = np.searchsorted(group[self.order], np.arange(self.count + 1), side="left")
        self.ok = succeeded(table)[self.order]

    def index(self, scenario: int, controller: int) -> slice:
        """The slice of :attr:`order` of the group of ``scenarios[scenario]`` and ``controllers[controller]``."""
        g = scenario * len(self.controllers) + controller
        return slice(int(self.bounds[g]), int(self.bounds[g + 1]))

    def column(self, name: str) -> np.ndarray:
        """The float values of column ``name`` (NaN where null), in :attr:`order`."""
        return self.table.column(name).to_numpy(zero_copy_only=False).astype(float)[self.order]


def _in_row_order(table: pa.Table, group: np.ndarray) -> np.ndarray:
    """The row indices sorted by ``group``, and within a group in :data:`ROW_ORDER`.

    Within a group the controller and the scenario are the same, so the order
    is that of (sample, run_id): one integer sort by (group, sample); run ids
    are compared (a sort of the whole table) only if a group repeats a sample.
    """
    names = table.column_names
    if "sample" in names:
        sample = np.asarray(table.column("sample").to_numpy(zero_copy_only=False))
        if sample.dtype.kind in "iu":
            order = np.lexsort((sample, group))
            g, smp = group[order], sample[order]
            if "run_id" not in names or not np.any((g[1:] == g[:-1]) & (smp[1:] == smp[:-1])):
                return np.asarray(order, dtype=np.int64)
    keys = [(k, "ascending") for k in ROW_ORDER if k in names]
    rows = np.asarray(pc.sort_indices(table, sort_keys=keys), dtype=np.int64) if keys else np.arange(len(group))
    return rows[np.argsort(group[rows], kind="stable")]


def summarize(
    table: pa.Table, controllers: Sequence[str], scenarios: Sequence[str], metrics: Sequence[str],
    confidence: float = DEFAULT_CONFIDENCE,
) -> list[dict[str, Any]]:
    """One entry per (scenario, controller), scenario-major in the given orders.

    Each entry: ``scenario``, ``controller``, ``runs``, ``failed``,
    ``failure_rate`` (None without runs), ``failure_interval`` ({"confidence", "clopper_pearson": [low, high],
    "wilson": [low, high]} of the failure probability at ``confidence``:
    :func:`~quadctl.campaign.failure_probability.failure_estimate`) and ``metrics``: metric ->
    {"mean", "median", "p95"} over the successful runs (None where there are none).
    Computed from the table's columns as arrays (:class:`Groups`: one sort, then one slice per pair).
    """
    groups = Groups(table, controllers, scenarios)
    values = {m: groups.column(m) for m in metrics}
    out = []
    for i, s in enumerate(groups.scenarios):
        for j, c in enumerate(groups.controllers):
            sl = groups.index(i, j)
            ok = groups.ok[sl]
            runs = int(ok.size)
            failed = runs - int(np.count_nonzero(ok))
            estimate = failure_estimate(failed, runs, confidence)
            out.append(
                {
                    "scenario": s,
                    "controller": c,
                    "runs": runs,
                    "failed": failed,
                    "failure_rate": failed / runs if runs else None,
                    "failure_interval": {"confidence": estimate.confidence,
                                         "clopper_pearson": list(estimate.clopper_pearson),
                                         "wilson": list(estimate.wilson)},
                    "metrics": {m: _stats(values[m][sl][ok]) for m in metrics},
                }
            )
    return out


def _num(v: float | None) -> str:
    return "-" if v is None else f"{v:.4g}"


def _interval(bounds: Sequence[float]) -> str:
    """A probability interval as text, [low, high], each to 3 significant digits."""
    return f"[{bounds[0]:.3g}, {bounds[1]:.3g}]"


def format_summary(entries: Sequence[dict[str, Any]], metrics: Sequence[str], header: str = "") -> str:
    """The summary as text: runs and failure rates, then one block per metric."""
    lines = [header] if header else []
    level = f"{100 * entries[0]['failure_interval']['confidence']:g} %" if entries else ""
    head = (f"{'scenario':<18}{'controller':<12}{'runs':>6}{'failed':>8}{'failure rate':>14}"
            f"{'Clopper-Pearson ' + level:>26}{'Wilson ' + level:>26}")
    lines += [head, "-" * len(head)]
    for e in entries:
        rate = "-" if e["failure_rate"] is None else f"{100 * e['failure_rate']:.1f} %"
        bounds = [_interval(e["failure_interval"][k]) if e["runs"] else "-" for k in ("clopper_pearson", "wilson")]
        lines.append(f"{e['scenario']:<18}{e['controller']:<12}{e['runs']:>6}{e['failed']:>8}{rate:>14}"
                     f"{bounds[0]:>26}{bounds[1]:>26}")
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
                *FAILURE_COLUMNS,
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
                    *(repr(v) for k in ("clopper_pearson", "wilson") for v in e["failure_interval"][k]),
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
    groups = Groups(table, controllers, scenarios)
    has_ids = "run_id" in table.column_names
    run_ids = table.column("run_id").take(pa.array(groups.order)) if has_ids else None
    values: ByPair = {m: {c: {} for c in controllers} for m in metrics}
    ids: dict[str, dict[str, dict[str, list[str]]]] = {m: {c: {} for c in controllers} for m in metrics}
    for m in metrics:
        column = groups.column(m)
        for j, c in enumerate(groups.controllers):
            for i, s in enumerate(groups.scenarios):
                sl = groups.index(i, j)
                keep = groups.ok[sl] & np.isfinite(column[sl])
                values[m][c][s] = column[sl][keep]
                rows = np.flatnonzero(keep) + sl.start
                ids[m][c][s] = (run_ids.take(pa.array(rows)).to_pylist() if run_ids is not None
                                else [""] * rows.size)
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


#: A folder's rows as a summary reads them: the table of their columns (:func:`summary_rows`), or, for a
#: campaign summarised streamed, their statistics (:func:`quadctl.campaign.streamed_summary.folder_stats`).
Rows: TypeAlias = pa.Table | FolderStats


def summary_rows(out: str | Path, box: bool = False) -> Rows:
    """What a sweep's summary and overview read, once: the columns of its rows they use (:data:`SUMMARY_COLUMNS`
    and the campaign's metrics, :func:`quadctl.campaign.storage.read_results`), or, for a campaign of over
    :data:`~quadctl.campaign.streamed_summary.IN_MEMORY_ROWS` runs, their statistics streamed over the parts
    (with the box plots' if ``box``, for the figure)."""
    manifest = require_manifest(Path(out))
    metrics = manifest["resolved"]["campaign"]["metrics"]
    if streamed(manifest):
        return folder_stats(out, box=box, headline=metrics[:HEADLINE_METRICS])
    return read_results(Path(out), columns=[*SUMMARY_COLUMNS, *(m for m in metrics if m not in SUMMARY_COLUMNS)])


def streamed_entries(stats: FolderStats, confidence: float = DEFAULT_CONFIDENCE) -> list[dict[str, Any]]:
    """:func:`summarize`'s entries from a folder's streamed statistics (the mean rounded once from the exact sum)."""
    out = []
    for s in stats.scenarios:
        for c in stats.controllers:
            pair = stats.pairs[s, c]
            estimate = failure_estimate(pair.failed, pair.runs, confidence)
            out.append({"scenario": s, "controller": c, "runs": pair.runs, "failed": pair.failed,
                        "failure_rate": pair.failed / pair.runs if pair.runs else None,
                        "failure_interval": {"confidence": estimate.confidence,
                                             "clopper_pearson": list(estimate.clopper_pearson),
                                             "wilson": list(estimate.wilson)},
                        "metrics": {m: {"mean": st.mean, "median": st.median, "p95": st.p95}
                                    for m, st in pair.metrics.items()}})
    return out


def streamed_figure(stats: FolderStats, entries: Sequence[dict[str, Any]], title: str = "") -> Figure:
    """:func:`summary_figure` from a folder's streamed statistics (taken with ``box``): each pair's box from
    its exact quartiles and whiskers, with at most :data:`~quadctl.campaign.exact_stats.EXTREMES` outliers a
    side shown (the most extreme), all of them counted."""
    values: dict[str, dict[str, dict[str, np.ndarray | BoxStats]]] = {m: {c: {} for c in stats.controllers}
                                                                       for m in stats.metrics}
    for (s, c), pair in stats.pairs.items():
        for m, st in pair.metrics.items():
            if st.box is not None:
                values[m][c][s] = st.box
    return campaigns.summary(failure_rates(entries, stats.controllers), values,
                             {m: RESULT_UNITS.get(m, "-") for m in stats.metrics}, stats.scenarios, title)


def summarize_folder(out: str | Path, files: FigureFiles | None = DEFAULT_FILES,
                     table: Rows | None = None, confidence: float = DEFAULT_CONFIDENCE) -> tuple[str, list[Path]]:
    """Summarise the results in a sweep's output folder: the text, and the files written there.

    The tables (summary.txt, .csv, .json) always; the figure
    (:func:`summary_figure`, summary.png or ``files.format``) unless ``files``
    is None. ``table``: the folder's rows if already read (:func:`summary_rows`, with the box plots' statistics
    for a figure of a streamed campaign), else they are read here; ``confidence``: the level of the failure
    probability's intervals.
    """
    out = Path(out)
    manifest = require_manifest(out)
    resolved = manifest["resolved"]
    controllers = resolved["campaign"]["controllers"]
    scenarios = [s["name"] for s in resolved["scenarios"]]
    metrics = resolved["campaign"]["metrics"]
    table = summary_rows(out, box=files is not None) if table is None else table
    if isinstance(table, FolderStats):
        entries, rows = streamed_entries(table, confidence), table.rows
    else:
        entries, rows = summarize(table, controllers, scenarios, metrics, confidence), table.num_rows
    name = manifest["campaign"]
    header = f"campaign {name}: {rows} of {manifest['runs']} runs in {out}" + (
        "" if rows == manifest["runs"] else " (incomplete: rerun the sweep to finish it)"
    )
    text = format_summary(entries, metrics, header)
    paths = write_tables(out, entries, metrics, text)
    if files is not None:
        from quadctl.figures.render_matplotlib import save  # matplotlib only where figures are drawn

        figure = (streamed_figure(table, entries, f"campaign {name}") if isinstance(table, FolderStats)
                  else summary_figure(table, controllers, scenarios, metrics, f"campaign {name}"))
        paths.append(save(figure, out / "summary", files))
    return text, paths


__all__ = [
    "FAILURE_COLUMNS",
    "STATISTICS",
    "SUMMARY_COLUMNS",
    "ByPair",
    "Groups",
    "Rows",
    "failure_rates",
    "format_summary",
    "summarize",
    "summarize_folder",
    "summary_figure",
    "summary_rows",
    "streamed_entries",
    "streamed_figure",
    "values_by_pair",
    "write_tables",
]
