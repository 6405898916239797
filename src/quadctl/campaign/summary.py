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
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from quadctl.campaign.storage import RESULT_UNITS, ROW_ORDER, read_results, require_manifest
from quadctl.figure_style import FigureFiles, series_colour, shade
from quadctl.files import atomic_write, atomic_write_json, atomic_write_text

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

STATISTICS: tuple[str, ...] = ("mean", "median", "p95")


def _stats(values: np.ndarray) -> dict[str, float | None]:
    v = values[np.isfinite(values)]
    if v.size == 0:
        return {k: None for k in STATISTICS}
    return {"mean": float(np.mean(v)), "median": float(np.median(v)), "p95": float(np.percentile(v, 95))}


def _columns(
    table: pa.Table, metrics: Sequence[str]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    keys = [(k, "ascending") for k in ROW_ORDER if k in table.column_names]
    table = table.sort_by(keys) if keys else table  # reductions in one order, whatever the rows' order
    ctrl = np.asarray(table.column("controller").to_pylist(), dtype=object)
    scen = np.asarray(table.column("scenario").to_pylist(), dtype=object)
    ok = np.asarray(table.column("status").to_pylist(), dtype=object) == "ok"
    values = {m: table.column(m).to_numpy(zero_copy_only=False).astype(float) for m in metrics}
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


#: A metric panel is drawn on a log scale when its positive values span more than this ratio.
LOG_SCALE_SPAN = 30.0


def wants_log_scale(values: np.ndarray) -> bool:
    """Whether a metric's values (all > 0) span more than :data:`LOG_SCALE_SPAN`: then boxes near 0 stay visible."""
    v = values[np.isfinite(values)]
    return bool(v.size) and bool(np.all(v > 0.0)) and float(v.max()) > LOG_SCALE_SPAN * float(v.min())


#: A (scenario, controller) with fewer successful runs than this is drawn as its points, not as a box.
BOX_MIN_RUNS = 5


def _label_log_axis(ax: Axes) -> None:
    """Major ticks at 1, 2 and 5 of each decade, labelled in plain numbers, so a log axis spanning
    less than a decade still reads."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    ax.yaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_locator(LogLocator(base=10.0, subs=tuple(float(k) for k in range(1, 10))))
    ax.yaxis.set_minor_formatter(NullFormatter())


def _failure_bars(ax: Any, x: np.ndarray, rates: list[float], width: float, colour: str, label: str) -> None:
    """One controller's failure rate per scenario (%), as bars at ``x`` with their values written above."""
    ax.bar(x, rates, width * 0.9, color=colour, label=label)
    for xk, rate in zip(x, rates, strict=True):
        if np.isfinite(rate):
            ax.text(xk, rate + 2.0, f"{rate:.0f}", ha="center", va="bottom", fontsize=7)


def _distributions(ax: Any, x: np.ndarray, runs: list[np.ndarray], width: float, colour: str) -> None:
    """One controller's values of a metric per scenario: a box from BOX_MIN_RUNS finite values, or points."""
    boxes, pos = [], []
    for xk, v in zip(x, runs, strict=True):
        v = v[np.isfinite(v)]
        if v.size >= BOX_MIN_RUNS:
            boxes.append(v)
            pos.append(xk)
        elif v.size:
            ax.plot(np.full(v.size, xk), v, "o", color=colour, ms=4.5, mec="k", mew=0.4)
    if boxes:
        ax.boxplot(
            boxes,
            positions=pos,
            widths=width * 0.8,
            patch_artist=True,
            manage_ticks=False,
            boxprops={"facecolor": colour, "edgecolor": colour, "alpha": 0.8},
            whiskerprops={"color": colour},
            capprops={"color": colour},
            medianprops={"color": shade(colour, 0.55), "lw": 1.5},  # a narrow box keeps its colour
            flierprops={"marker": ".", "markersize": 4, "markeredgecolor": colour, "markerfacecolor": colour},
        )


def plot_summary(
    table: pa.Table,
    controllers: Sequence[str],
    scenarios: Sequence[str],
    metrics: Sequence[str],
    title: str = "",
) -> Figure:
    """Failure rates (bars) and the distribution of each metric over the successful runs, as one Figure.

    Scenarios along the axis, the controllers side by side within each, each
    in its own colour (:func:`quadctl.figure_style.series_colour`). A pair with
    at least :data:`BOX_MIN_RUNS` successful runs is a box plot; one with fewer
    (a scenario flown once) shows its runs as points. A metric whose values are
    all positive and span more than :data:`LOG_SCALE_SPAN` (e.g. the attitude
    error of a slow and of fast inner loops) is drawn on a logarithmic axis,
    its ticks labelled at 1, 2 and 5 of each decade. Save it with
    :meth:`quadctl.figure_style.FigureFiles.save`.
    """
    from matplotlib.figure import Figure  # matplotlib only where figures are drawn

    ctrl, scen, ok, values = _columns(table, metrics)
    nc, ns = len(controllers), len(scenarios)
    width = 0.8 / nc
    fig = Figure(figsize=(max(7.0, 2.6 + 0.42 * nc * ns), 1.2 + 2.3 * (1 + len(metrics))), layout="constrained")
    axes = fig.subplots(1 + len(metrics), 1, squeeze=False, sharex=True)[:, 0]
    centres = np.arange(ns)
    for j, c in enumerate(controllers):
        colour = series_colour(j)
        x = centres - 0.4 + width * (j + 0.5)
        rates = []
        for s in scenarios:
            sel = (ctrl == c) & (scen == s)
            rates.append(100.0 * np.sum(sel & ~ok) / np.sum(sel) if np.any(sel) else np.nan)
        _failure_bars(axes[0], x, rates, width, colour, c)
        for i, m in enumerate(metrics):
            runs = [values[m][(ctrl == c) & (scen == s) & ok] for s in scenarios]
            _distributions(axes[1 + i], x, runs, width, colour)
    axes[0].set_ylabel("failed [%]")
    axes[0].set_ylim(0, 118)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside right upper", fontsize=8, title="controller",
               title_fontsize=8)
    for i, m in enumerate(metrics):
        axes[1 + i].set_ylabel(f"{m}\n[{RESULT_UNITS.get(m, '-')}]", fontsize=9)
        if wants_log_scale(values[m][ok]):
            axes[1 + i].set_yscale("log")
            _label_log_axis(axes[1 + i])
    for ax in axes:
        ax.set_xticks(centres)
        ax.set_xticklabels(scenarios)
        ax.tick_params(axis="x", labelbottom=True)
        ax.set_xlim(-0.5, ns - 0.5)
        ax.grid(axis="y", alpha=0.3, which="major")
        for k in range(1, ns):
            ax.axvline(k - 0.5, color="0.8", lw=0.8)
    if title:
        fig.suptitle(title)
    return fig


def summarize_folder(out: str | Path, files: FigureFiles | None = FigureFiles()) -> tuple[str, list[Path]]:
    """Summarise the results in a sweep's output folder: the text, and the files written there.

    The tables (summary.txt, .csv, .json) always; the figure
    (:func:`plot_summary`, summary.png or ``files.format``) unless ``files``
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
        paths.append(files.save(plot_summary(table, controllers, scenarios, metrics, f"campaign {name}"),
                                out / "summary"))
    return text, paths


__all__ = [
    "BOX_MIN_RUNS",
    "LOG_SCALE_SPAN",
    "STATISTICS",
    "format_summary",
    "plot_summary",
    "summarize",
    "summarize_folder",
    "wants_log_scale",
    "write_tables",
]
