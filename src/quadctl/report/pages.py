"""The report page of each kind of study folder, and :func:`write_report`.

One function per kind builds the :class:`~quadctl.report.html.Page` from
what :mod:`quadctl.report.folders` read (:data:`PAGES`): :func:`paper_page`,
:func:`track_page`, :func:`sweep_page`, :func:`tune_page`, :func:`margins_page`,
:func:`attitude_page`, :func:`analysis_page`. A new kind of output folder takes a detector in
:func:`~quadctl.report.folders.folder_kind`, a reader in
:data:`~quadctl.report.folders.READERS` and a page function here.

Every figure is built by the builder that draws the command's own figure files
(:mod:`quadctl.figures`), from the objects the run used as its folder records
them (the vehicle's saturation in N and N m, the outcome, the analysis), so a
page and a PNG show the same curves, bounds and labels.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from quadctl.analysis import LoopAnalysis
from quadctl.campaign.failure_probability import failure_estimate
from quadctl.campaign.summary import failure_rates, summarize, values_by_pair
from quadctl.experiments.attitude_study import PAPER_TABLE3, ZOOM_S
from quadctl.experiments.closed_loop_study import PAPER_FIGURES, flight_series
from quadctl.figures import Figure, campaigns, flights, tuning
from quadctl.figures import analysis as analysis_figures
from quadctl.files import atomic_write_text
from quadctl.metrics import ATTITUDE_METRICS, FLIGHT_METRICS, MetricTable
from quadctl.report.folders import (
    READERS,
    AnalysisFolder,
    MarginsFolder,
    PaperFolder,
    Run,
    RunsFolder,
    SweepFolder,
    TuneFolder,
    folder_kind,
)
from quadctl.report.html import Page, Plot, Section, escape, heading, paragraph, preformatted, render, table

#: The file a report is written to, in the study's folder.
REPORT_NAME = "report.html"
#: Rows of the lists of slowest and worst runs of a sweep.
WORST_RUNS = 8


def _num(v: object, spec: str = ".4g") -> str:
    """A number as text; "-" where it is missing or undefined (None, NaN), "inf" for an infinite margin."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return "inf" if isinstance(v, float) and math.isinf(v) else format(v, spec)


def _anchor(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def _status(summary: dict[str, Any]) -> str:
    return "ok" if summary["status"] == "ok" else f"failed: {summary['reason']}"


def _metric_table(runs: dict[str, dict[str, Any]], metrics: MetricTable) -> str:
    """Every metric of ``metrics`` (rows) for each run's summary (columns), with its unit and meaning."""
    names = list(runs)
    rows = [[m.name, *(_num(runs[n]["metrics"].get(m.name)) for n in names), m.unit, m.doc] for m in metrics]
    return table(["metric", *names, "unit", "meaning"], rows)


# --------------------------------------------------------------------------- a flight
def flight_blocks(run: Run, key: str, first_figure: int | None = None) -> list[str | Plot]:
    """A flight's velocities, 3D path, inputs with their bounds, angles and metrics (Figures 9-16): the
    figures of its PNG files, each opening on the whole flight."""
    s = run.summary
    label = flights.flight_label(s["trajectory"], s["controller"], s["preset"], run.outcome())
    figures = flights.flight_figures(flight_series(run.series), run.vehicle().saturation, label, first_figure,
                                     s["track"]["transient_s"] or None)
    blocks: list[str | Plot] = [
        heading(label),
        paragraph(
            f"status: {_status(s)}; duration {s['duration']:g} s, dt {s['dt']:g} s, vehicle {s['vehicle']}. "
            "The time series open on the whole flight; the buttons above each show its first seconds."
        ),
    ]
    blocks += [Plot(f"{key}-{name}", fig) for name, fig in figures.items()]
    blocks.append(
        f"<details><summary>metrics of this flight</summary>{_metric_table({run.name: s}, FLIGHT_METRICS)}"
        "</details>"
    )
    return blocks


def track_page(folder: RunsFolder) -> Page:
    """The report of ``quadctl track --out``: each flight's figures and metrics."""
    sections = []
    for run in folder.runs:
        s = run.summary
        blocks = flight_blocks(run, _anchor(run.name))
        blocks[-1] = heading("metrics") + _metric_table({run.name: s}, FLIGHT_METRICS)
        blocks.append(
            paragraph(
                "Metrics from quadctl.metrics.FLIGHT_METRICS (docs/metrics.md); velocities after "
                f"the transient of {s['track']['transient_s']:g} s.",
                note=True,
            )
        )
        sections.append(
            Section(f"{s['trajectory']} with {s['controller']} ({s['preset']})", _anchor(run.name), blocks)
        )
    return Page(
        f"quadctl track: {', '.join(r.name for r in folder.runs)}", str(folder.path.resolve()), sections
    )


# --------------------------------------------------------------------------- the paper study
def preset_readings() -> dict[str, list[tuple[str, str, str]]]:
    """The readings each preset sets: {preset: [(table, "key = value", the file's comment)]}, from its TOML."""
    out = {}
    for name in ("printed", "corrected"):
        text = (resources.files("quadctl") / "data" / "presets" / f"{name}.toml").read_text(encoding="utf-8")
        current, lines = "", []
        for line in text.splitlines():
            header = re.match(r"\s*\[([^\]]+)\]", line)
            if header:
                current = header.group(1)
            elif "=" in line and current and not line.lstrip().startswith("#"):
                setting, _, comment = line.partition("#")
                lines.append((current, setting.strip(), comment.strip()))
        out[name] = lines
    return out


def _quoted_readings(readings: dict[str, list[tuple[str, str, str]]], table_name: str) -> list[str]:
    """The preset lines of ``table_name`` ('controllers.lqr', 'study') under both presets, with their comments."""
    return [f"{p}: {setting} ({comment})" if comment else f"{p}: {setting}"
            for p in ("printed", "corrected") for tbl, setting, comment in readings[p] if tbl == table_name]


def _table3_row(folder: PaperFolder, ctrl: str, presets: list[str]) -> tuple[list[object], bool]:
    """One controller's row of Table 3 (the paper's values, then each preset's), and whether a run failed."""
    paper = folder.paper.get(ctrl, {})
    row: list[object] = [ctrl.upper(), _num(paper.get("L2_u"), ".2f"), _num(paper.get("L2_x"), ".2f")]
    bad = False
    for p in presets:
        run = folder.attitude[p].get(ctrl)
        m = run.summary["metrics"] if run else {}
        flag = "" if run is None or run.summary["status"] == "ok" else " (failed)"
        bad |= bool(flag)
        row += [_num(m.get("L2_u"), ".2f") + flag, _num(m.get("L2_x"), ".2f") + flag]
    return row, bad


def _rankings(folder: PaperFolder, presets: list[str]) -> list[list[str]]:
    """The controllers ranked by L2_x and by L2_u: the paper's, then each preset's."""
    def ranked(values: dict[str, dict[str, float]]) -> list[str]:
        return [", ".join(sorted(values, key=lambda c: values[c][k])) for k in ("L2_x", "L2_u")]

    rows = [["paper", *ranked(folder.paper)]] if folder.paper else []
    for p in presets:
        rows.append([p, *ranked({c: r.summary["metrics"] for c, r in folder.attitude[p].items()})])
    return rows


def _table3_blocks(folder: PaperFolder) -> list[str | Plot]:
    presets = list(folder.attitude)
    header = ["controller", "paper L2_u", "paper L2_x"]
    for p in presets:
        header += [f"{p} L2_u", f"{p} L2_x"]
    controllers = list(folder.paper) or list(next(iter(folder.attitude.values())))
    readings = preset_readings()
    rows, failed, notes = [], [], []
    for ctrl in controllers:
        row, bad = _table3_row(folder, ctrl, presets)
        rows.append(row)
        failed.append(bad)
        notes.append([ctrl.upper(), "; ".join(_quoted_readings(readings, f"controllers.{ctrl}"))
                      or "as printed in Table 2 under both presets"])
    study = _quoted_readings(readings, "study")
    ranking_rows = _rankings(folder, presets)
    return [
        paragraph(
            "Sum over the three Euler angles of the L2 norm of the angle error (L2_x, rad s^0.5) and over "
            "U2, U3, U4 of the L2 norm of the applied input (L2_u, N s^0.5), Section 3.1; beside the "
            "paper's values. A failed run's norms cover it up to the failure."
        ),
        table(header, rows, failed=failed),
        table(["", "ranking by L2_x (best first)", "ranking by L2_u"], ranking_rows),
        heading("Readings of the paper behind each row"),
        paragraph(
            "Quoted from the preset files (quadctl/data/presets/*.toml); each reading is justified, with the "
            "numbers it produces, in docs/reproduction.md, sections 'Per controller' and 'Model readings'."
        ),
        table(["controller", "readings"], notes),
        paragraph("Whole study: " + "; ".join(study), note=True),
    ]


def _attitude_blocks(preset: str, runs: dict[str, Run]) -> list[str | Plot]:
    """Figures 4-8 of one preset overlaid (angles, inputs), then every metric of every controller."""
    angles = {c: (r.series["t"], np.column_stack([r.series[k] for k in ("phi", "theta", "psi")]))
              for c, r in runs.items()}
    inputs = {c: (r.series["t"], np.column_stack([r.series[k] for k in ("U2", "U3", "U4")])) for c, r in runs.items()}
    outcomes = {c: r.outcome() for c, r in runs.items()}
    first = next(iter(runs.values()))
    s = first.summary
    blocks: list[str | Plot] = [
        paragraph(
            f"Figures 4-8 of preset {preset}, one colour per controller: initial angles 20 deg, rates 10 rad/s, "
            f"regulated to zero ({s['duration']:g} s at dt = {s['dt']:g} s). The plots open on the first "
            f"{ZOOM_S:g} s, where the transients happen; 'whole run' shows all of it. "
            "Click a legend entry to hide a controller."
        ),
        Plot(f"attitude-angles-{preset}", flights.overlay_angles(angles, outcomes, preset, ZOOM_S)),
        Plot(f"attitude-inputs-{preset}",
             flights.overlay_inputs(inputs, outcomes, first.vehicle().saturation, preset, ZOOM_S)),
        f"<details><summary>every metric of preset {preset}</summary>"
        f"{_metric_table({c: r.summary for c, r in runs.items()}, ATTITUDE_METRICS)}</details>",
    ]
    return blocks


def _analyses(runs: dict[str, Run]) -> dict[str, LoopAnalysis]:
    """The linear analysis of each run's controller with a linear design, rebuilt from its recorded
    configuration and vehicle."""
    from quadctl.analysis import LINEAR_LAWS, analyse
    from quadctl.controllers import make_controller

    out = {}
    for ctrl, run in runs.items():
        if ctrl not in LINEAR_LAWS:
            continue
        s = run.summary
        vehicle = run.vehicle()
        prm = vehicle.model_params(s["study"]["gyro"])
        built = make_controller(ctrl, prm, s["controller_config"], vehicle.saturation)
        out[ctrl] = analyse(built, s["preset"], vehicle.name, s["dt"])
    return out


_MARGIN_COLUMNS = ("controller", "axis", "stable", "slowest pole |Re| [1/s]", "gain margin [dB]",
                   "phase margin [deg]", "gain crossover [rad/s]", "hold phase [deg]")


def _margins_table(analyses: dict[str, LoopAnalysis]) -> str:
    """Per controller and axis: stability, the slowest pole, the margins, the hold's phase."""
    rows = []
    for ctrl, a in analyses.items():
        slow = min(a.poles, key=lambda p: abs(p.real))
        rows += [[ctrl.upper(), loop.axis, "yes" if a.stable else "no", _num(abs(slow.real)),
                  _num(loop.gain_margin_db, ".1f"), _num(loop.phase_margin, ".1f"), _num(loop.gain_crossover),
                  _num(loop.hold_phase_deg, ".1f")] for loop in a.axes]
    return table(list(_MARGIN_COLUMNS), rows, failed=[r[2] == "no" for r in rows])


def _analysis_plots(suffix: str, analyses: dict[str, LoopAnalysis], what: str) -> list[str | Plot]:
    """The Bode and pole figures (``analysis-bode-SUFFIX``, ``analysis-poles-SUFFIX``) of one analysis, as its
    files draw them, or of several compared."""
    named = {c.upper(): a for c, a in analyses.items()}
    one = next(iter(named.values())) if len(named) == 1 else named
    return [Plot(f"analysis-bode-{suffix}", analysis_figures.bode(one, f"Loops of {what}, broken at the plant input")),
            Plot(f"analysis-poles-{suffix}", analysis_figures.poles(one, f"Closed-loop poles of {what}"))]


def _analysis_blocks(preset: str, runs: dict[str, Run]) -> list[str | Plot]:
    """Poles and margins of the linear designs, rebuilt from the configurations the runs recorded."""
    analyses = _analyses(runs)
    return [
        paragraph(
            f"Preset {preset}: the controllers with a linear design on the hover linearisation of the plant "
            "(exact Jacobian, U1 = m g), FL and SMC linearised on their design model, each loop broken at "
            "the plant input of one axis with the others closed (quadctl.analysis). The hold phase is what "
            "holding the command over one step dt costs at the gain crossover (omega_c dt / 2)."
        ),
        _margins_table(analyses),
        *_analysis_plots(preset, analyses, f"the linear designs at hover, preset {preset}"),
    ]


def paper_page(folder: PaperFolder) -> Page:
    """The report of ``quadctl paper``: Table 3, the attitude study overlaid, Figures 9-16, the linear analysis."""
    sections = []
    if folder.attitude:
        sections.append(Section("Table 3", "table3", _table3_blocks(folder)))
        for preset, runs in folder.attitude.items():
            sections.append(
                Section(f"Attitude study ({preset})", f"attitude-{preset}", _attitude_blocks(preset, runs))
            )
    if folder.flights:
        blocks: list[str | Plot] = [
            paragraph(
                "Section 3.2: the outer velocity loop around the inner attitude controller on both helices; each "
                "time series opens on the transient window of the flight's metrics."
            )
        ]
        presets = list(folder.attitude) or sorted({r.summary["preset"] for r in folder.flights})
        order = sorted(
            folder.flights,
            key=lambda r: (
                PAPER_FIGURES.get(r.summary["trajectory"], 99),
                presets.index(r.summary["preset"]),
            ),
        )
        for run in order:
            blocks += flight_blocks(run, _anchor(run.name), PAPER_FIGURES.get(run.summary["trajectory"]))
        sections.append(Section("Closed loop (Figures 9-16)", "closed-loop", blocks))
    if folder.attitude:
        blocks = []
        for preset, runs in folder.attitude.items():
            blocks += [heading(f"preset {preset}"), *_analysis_blocks(preset, runs)]
        sections.append(Section("Linear analysis", "analysis", blocks))
    if folder.summary_text:
        sections.append(Section("summary.txt", "summary", [preformatted(folder.summary_text)]))
    return Page(
        "quadctl paper: Rinaldi, Primatesta, Guglieri (2023) reproduced", str(folder.path.resolve()), sections
    )


# --------------------------------------------------------------------------- a sweep
def _failure_blocks(folder: SweepFolder) -> list[str | Plot]:
    r = folder.rows
    causes: dict[str, list[str]] = {}
    rows: list[list[object]] = []
    failed: list[bool] = []
    for c in folder.controllers:
        causes[c] = []
        for s in folder.scenarios:
            sel = (r["controller"] == c) & (r["scenario"] == s)
            bad = sel & (r["status"] != "ok")
            n, k = int(sel.sum()), int(bad.sum())
            counted = Counter(r["cause"][bad])
            text = ", ".join(f"{cause or 'unknown'} x{m}" for cause, m in counted.most_common()) or "none"
            causes[c].append(text)
            interval = failure_estimate(k, n).clopper_pearson
            rows.append([s, c, n, k, _num(100.0 * k / n, ".1f") if n else "-",
                         f"[{_num(100.0 * interval[0], '.3g')}, {_num(100.0 * interval[1], '.3g')}]" if n else "-",
                         text])
            failed.append(k > 0)
    rates = failure_rates(summarize(folder.table, folder.controllers, folder.scenarios, []), folder.controllers)
    none = paragraph("No run failed.") if not np.any(r["status"] != "ok") else ""
    return [
        none,
        Plot("sweep-failures", campaigns.failures(rates, causes, folder.scenarios)),
        table(
            ["scenario", "controller", "runs", "failed", "failed [%]", "95 % interval [%] (Clopper-Pearson)", "causes"],
            rows,
            failed=failed,
        ),
    ]


def _distribution_blocks(folder: SweepFolder) -> list[str | Plot]:
    blocks: list[str | Plot] = [
        paragraph(
            "Over the successful runs; a scenario flown once (or a few times) shows its runs as points. Hover a point "
            "for its run id."
        )
    ]
    entries = summarize(folder.table, folder.controllers, folder.scenarios, folder.metrics)
    values, ids = values_by_pair(folder.table, folder.controllers, folder.scenarios, folder.metrics)
    for m in folder.metrics:
        unit = folder.metric(m).unit
        blocks += [
            heading(f"{m} [{unit}]: {folder.metric(m).doc}"),
            Plot(f"sweep-box-{m}", campaigns.distribution(values[m], ids[m], folder.scenarios, m, unit)),
            Plot(f"sweep-ecdf-{m}", campaigns.ecdf(values[m], folder.scenarios, m, unit)),
            table(
                ["scenario", "controller", "runs ok", "mean", "median", "p95"],
                [
                    [
                        e["scenario"],
                        e["controller"],
                        e["runs"] - e["failed"],
                        *(_num(e["metrics"][m][k]) for k in ("mean", "median", "p95")),
                    ]
                    for e in entries
                ],
            ),
        ]
    return blocks


def _parameter_blocks(folder: SweepFolder) -> list[str | Plot]:
    from quadctl.params import VEHICLE_FIELDS

    r = folder.rows
    units = {f.name: f.unit for f in VEHICLE_FIELDS}
    blocks: list[str | Plot] = []
    for column in folder.parameters:
        name = column[len("param_") :]
        x, ok, ids = {}, {}, {}
        ys: dict[str, dict[str, np.ndarray]] = {m: {} for m in folder.metrics}
        for c in folder.controllers:
            sel = (r["controller"] == c) & np.isfinite(r[column].astype(float))
            x[c], ok[c], ids[c] = r[column][sel].astype(float), r["status"][sel] == "ok", r["run_id"][sel]
            for m in folder.metrics:
                ys[m][c] = r[m][sel].astype(float)
        figure = campaigns.against_parameter(name, units[name], x, ys, ok, ids,
                                             {m: folder.metric(m).unit for m in folder.metrics})
        blocks.append(Plot(f"sweep-param-{name}", figure))
    return blocks or [paragraph("No scenario of this campaign samples a parameter.")]


def _worst_blocks(folder: SweepFolder) -> list[str | Plot]:
    r = folder.rows
    cols = ["run_id", "controller", "scenario", "status"]

    def listing(order: np.ndarray, column: str, unit: str) -> str:
        rows = [[*(r[c][i] for c in cols), _num(float(r[column][i])), r["reason"][i]] for i in order]
        return table(
            [*cols, f"{column} [{unit}]", "reason"], rows, failed=[r["status"][i] != "ok" for i in order]
        )

    wall = r["sim_wall_time_s"].astype(float)
    slowest = np.argsort(-np.nan_to_num(wall, nan=-np.inf))[:WORST_RUNS]
    blocks: list[str | Plot] = [
        heading("slowest runs (wall time of the flight)"),
        listing(slowest, "sim_wall_time_s", folder.metric("sim_wall_time_s").unit),
    ]
    ok = r["status"] == "ok"
    for m in folder.metrics:
        v = np.where(ok, r[m].astype(float), np.nan)
        order = np.argsort(-np.nan_to_num(v, nan=-np.inf))[: min(WORST_RUNS, int(np.isfinite(v).sum()))]
        blocks += [
            heading(f"worst successful runs by {m} (largest first)"),
            listing(order, m, folder.metric(m).unit),
        ]
    bad = np.flatnonzero(~ok)
    if bad.size:
        blocks += [
            heading(f"failed runs ({bad.size}, the first {min(bad.size, 4 * WORST_RUNS)})"),
            listing(bad[: 4 * WORST_RUNS], "t_end", folder.metric("t_end").unit),
        ]
    return blocks


def sweep_page(folder: SweepFolder) -> Page:
    """The report of ``quadctl sweep``: failures, distributions, metrics against parameters, worst runs."""
    m = folder.manifest
    n = len(folder.rows["run_id"])
    overview: list[str | Plot] = [
        paragraph(
            f"campaign {m['campaign']} ({folder.kind} flights): {n} of {m['runs']} runs on disk"
            + ("" if n == m["runs"] else " (incomplete: rerun the sweep to finish it)")
            + f"; controllers {', '.join(folder.controllers)}; scenarios {', '.join(folder.scenarios)}; "
            f"summarised metrics {', '.join(folder.metrics)}."
        ),
        preformatted(m["campaign_toml"], summary="the campaign file"),
    ]
    return Page(
        f"quadctl sweep: campaign {m['campaign']}",
        str(folder.path.resolve()),
        [
            Section("Campaign", "campaign", overview),
            Section("Failures", "failures", _failure_blocks(folder)),
            Section("Distributions", "distributions", _distribution_blocks(folder)),
            Section("Against the sampled parameters", "parameters", _parameter_blocks(folder)),
            Section("Slowest and worst runs", "runs", _worst_blocks(folder)),
        ],
    )


# --------------------------------------------------------------------------- a tuning
def _score_cells(score: dict[str, Any] | None) -> list[str]:
    return [_num((score or {}).get("L2_x"), ".4f"), _num((score or {}).get("L2_u"), ".4f")]


def _at_budget(points: list[dict[str, Any]], budget: float | None) -> dict[str, Any] | None:
    """The front point at ``budget`` (None when it is not on the controller's ladder)."""
    return next((p for p in points if budget is not None and p["budget"] == budget), None)


def tune_tables(results: dict[str, Any], settings: dict[str, Any]) -> list[str | Plot]:
    """The tables of summary.txt, from results.json: the fronts, the ranking at each budget of the file's
    ladder, the presets, the held-out check at the tuning's preset's own L2_u and its helices.

    Reads, of results.json: ``fronts[c][i]``: ``budget``, ``score`` and ``held_out`` (``L2_x``, ``L2_u``),
    ``helices[h]``; ``rankings`` and ``confidence`` (the groups and differences, printed by the summary's own
    functions); ``presets[c][p]`` and ``held_out_presets[c][p]`` (``L2_x``, ``L2_u``, ``failed``,
    ``flights``); ``preset_helices[c][h]`` (``velocity_rms``, ``status``); of tuning.json ``tune.preset`` and
    ``tune.budgets``.
    """
    from quadctl.tuning.results import DIFFERENCE_COLUMNS, difference_rows, groups_text, helix_cell, ranking_note
    from quadctl.tuning.runner import HELD_OUT_COLUMNS, HELICES

    fronts, presets, held = results["fronts"], results["presets"], results["held_out_presets"]
    preset = settings["preset"]
    front_rows = [[c, _num(p["budget"]), *_score_cells(p.get("score")), *_score_cells(p.get("held_out")),
                   *(helix_cell((p.get("helices") or {}).get(h)) for h in HELICES)]
                  for c, points in fronts.items() for p in points]
    rankings = results["rankings"]
    unit = results.get("x_unit", "rad s^0.5")  # results of a tuning before tracking evaluations: attitude
    ranking = [[f"{entry['budget']:.4g}", groups_text(entry)] for entry in rankings]
    preset_rows = [[c, p, *_score_cells(sc)[::-1], f"{sc['failed']}/{sc['flights']}" if sc else "-"]
                   for c, by in presets.items() for p, sc in by.items()]
    check, helix_rows = [], []
    for c, points in fronts.items():
        ref, held_ref = presets.get(c, {}).get(preset), held.get(c, {}).get(preset)
        point = _at_budget(points, ref["L2_u"] if ref else None)
        if point and point.get("score") and point.get("held_out") and held_ref:
            h = point["held_out"]
            check.append([c, _num(ref["L2_u"], ".3f"), _num(ref["L2_x"], ".3f"), _num(point["score"]["L2_x"], ".3f"),
                          _num(held_ref["L2_u"], ".3f"), _num(held_ref["L2_x"], ".3f"), _num(h["L2_u"], ".3f"),
                          _num(h["L2_x"], ".3f"), "no worse" if h["L2_x"] <= held_ref["L2_x"] else "worse"])
        flights_of = (results.get("preset_helices") or {}).get(c)
        if flights_of is not None:
            tuned = (point or {}).get("helices") or {}
            helix_rows.append([c, *(helix_cell(flights_of.get(h)) for h in HELICES),
                               *(helix_cell(tuned.get(h)) for h in HELICES)])
    blocks: list[str | Plot] = [
        heading("Front points (best L2_x within L2_u <= B; held out: the same gains on the second set of states)"),
        table(["controller", "budget B [N s^0.5]", f"L2_x [{unit}]", "L2_u [N s^0.5]", "held-out L2_x",
               "held-out L2_u", *(f"{h} velocity RMS [m/s]" for h in HELICES)], front_rows),
        heading("Ranking at each budget of the ladder, as groups (ties), best first"),
        paragraph(ranking_note(rankings[0]["states"], results["confidence"]) if rankings else "no budget ranked"),
        table(["B [N s^0.5]", f"groups: L2_x [{unit}], interval, relative to the group's best"], ranking),
        heading(f"Paired differences on the ranking set ({unit})"),
        table(list(DIFFERENCE_COLUMNS), difference_rows(rankings)),
        heading("Presets on the evaluation set (each on its own plant)"),
        table(["controller", "preset", "L2_u [N s^0.5]", f"L2_x [{unit}]", "failed flights"], preset_rows,
              failed=[r[4] not in ("-",) and not r[4].startswith("0/") for r in preset_rows]),
    ]
    if check:
        blocks += [heading(f"Held-out check: the tuned front at the {preset} preset's own L2_u against the preset"),
                   table(list(HELD_OUT_COLUMNS), check, failed=[r[-1] == "worse" for r in check])]
    if helix_rows:
        blocks += [heading(f"Helices of Section 3.2, each with its stack: velocity RMS after the transient (m/s), the "
                           f"{preset} preset and the tuned front at the preset's L2_u"),
                   table(["controller", *(f"preset {h}" for h in HELICES), *(f"tuned {h}" for h in HELICES)],
                         helix_rows)]
    return blocks


def _fronts_figure(results: dict[str, Any]) -> Figure:
    """The fronts of results.json with the feasible presets and the paper's Table 3 points."""
    fronts = {c: [(p["score"]["L2_u"], p["score"]["L2_x"]) for p in points if p.get("score")]
              for c, points in results["fronts"].items()}
    presets = {c: {p: (s["L2_u"], s["L2_x"]) for p, s in by.items() if s and not s.get("failed")}
               for c, by in results["presets"].items()}
    track = results.get("kind") == "track"  # Table 3's points are attitude flights: none beside tracking fronts
    paper = {c: ux for c, ux in PAPER_TABLE3.items() if c in fronts and not track}
    return tuning.pareto_fronts(fronts, presets, paper, x_unit=results.get("x_unit", "rad s^0.5"))


def tune_page(folder: TuneFolder) -> Page:
    """The report of ``quadctl tune``: the fronts with the presets, the tables of summary.txt, the summary."""
    r = folder.results
    return Page(
        "quadctl tune: Pareto fronts of error against effort",
        str(folder.path.resolve()),
        [
            Section("Fronts", "fronts", [Plot("fronts", _fronts_figure(r)), *tune_tables(r, folder.settings)]),
            Section("Summary", "summary", [preformatted(folder.summary_text, summary="summary.txt")]),
        ],
    )


# --------------------------------------------------------------------------- a margins study
def _margin_notes(results: dict[str, Any]) -> list[str]:
    """The notes of summary.txt that concern single searches (outside the range, budget spent, not monotone)."""
    notes = []
    for r in results["results"]:
        where = f"{r['controller']} on {r['axis']}"
        if r["status"] == "below range":
            notes.append(f"{where}: fails at the low end of the range already; the margin is below the range")
        elif r["status"] == "beyond range":
            notes.append(f"{where}: holds at the high end of the range; the margin is beyond the range")
        elif r["status"] == "budget spent":
            notes.append(f"{where}: stopped by its budget of flights; the interval is what was shown so far")
        if r.get("monotone") is False:
            notes.append(f"{where}: a level certified to pass lies above one certified to fail: the success "
                         "probability does not fall monotonically along this axis")
    return notes


def _levels_table(r: dict[str, Any]) -> str:
    """Every level a search flew: intensity, successes of trials, rate, Wilson interval, verdict, causes."""
    rows = [[_num(lv["level"]), f"{lv['successes']:g}/{lv['trials']:g}", _num(lv["rate"], ".3f"),
             f"[{lv['wilson'][0]:.3f}, {lv['wilson'][1]:.3f}]", lv["verdict"],
             ", ".join(f"{c} x{n:g}" for c, n in lv["causes"].items()) or "-"] for lv in r["levels"]]
    return table([f"level [{r['unit']}]", "successes", "rate", "Wilson interval", "verdict", "failure causes"],
                 rows, failed=[lv["verdict"] == "fail" for lv in r["levels"]])


#: The linear margins of results.json set beside a delay axis and a gain axis: (key, column heading, what a
#: null reads as: an infinite gain margin, a stack delay margin beyond the 1 s looked at, or none to be had).
LINEAR_DELAY_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("axis", "loop", "-"), ("phase_margin_deg", "PM [deg]", "-"), ("crossover_rad_s", "wc [rad/s]", "-"),
    ("delay_margin_s", "PM/wc [s]", "-"), ("with_hold_s", "less dt/2 [s]", "-"),
    ("sampled_s", "sampled at dt [s]", "-"), ("stack_delay_margin_s", "stack [s]", "> 1"))
LINEAR_GAIN_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("gain_axis", "loop", "-"), ("smallest_gain_margin", "GM [-]", "inf"),
    ("sampled_gain_margin", "sampled at dt [-]", "inf"), ("stack_gain_margin", "stack [-]", "inf"))


def _linear_cell(margin: dict[str, Any], key: str, null: str) -> str:
    """A linear margin as its table shows it (``null`` for a null, "-" for a key an older folder lacks)."""
    if key not in margin:
        return "-"
    if key.startswith("stack_") and margin.get("stack_stable") is False:
        return "unstable"
    if key.startswith("stack_") and margin.get("stack_stable") is None:
        return "-"
    value = margin[key]
    if isinstance(value, str):
        return value or "-"
    return null if value is None else _num(value)


def _linear_table(results: dict[str, Any]) -> list[str | Plot]:
    """The linear delay and gain margins beside the simulated ones of each delay and gain axis."""
    linear = results.get("linear_delay_margins") or {}
    out: list[str | Plot] = []
    for kind, columns, title, text in (
            ("delay", LINEAR_DELAY_COLUMNS, "Linear delay margins at hover beside the simulated ones",
             "quadctl.analysis's loop at hover, broken at one plant input at a time: the phase margin over the gain "
             "crossover of the axis with the smallest, less the hold's dt/2, and the loop sampled at dt; stack: the "
             "whole stack (outer loop or position part included) sampled at dt with all four inputs delayed "
             "together, the largest delay it is stable at. The simulated delay acts on the whole closed loop with "
             "the saturation, the flight's transient and the envelope (docs/margins.md)."),
            ("gain", LINEAR_GAIN_COLUMNS, "Linear gain margins at hover beside the simulated ones",
             "The same loops' gain margins: the smallest over the axes, continuous and sampled at dt (inf: no phase "
             "crossover); stack: the whole stack sampled at dt with all four inputs times k, the smallest "
             "k > 1 it loses stability at. The gain axis multiplies all four inputs' effectiveness at once, after "
             "the saturation, along the flight's large-signal transient (docs/margins.md).")):
        found = [r for r in results["results"] if r.get("kind") == kind and r["controller"] in linear]
        if not found:
            continue
        unit = "s" if kind == "delay" else "-"
        rows = [[r["controller"], r["axis"], _num(r["margin"]),
                 f"[{_num(r['interval'][0])}, {_num(r['interval'][1])}]",
                 *(_linear_cell(linear[r["controller"]], key, null) for key, _, null in columns)] for r in found]
        out += [heading(title), paragraph(text),
                table(["controller", f"{kind} axis", f"simulated [{unit}]", f"interval [{unit}]",
                       *(head for _, head, _ in columns)], rows)]
    notes = results.get("linear_notes") or []
    if out and notes:
        out.append(paragraph("; ".join(notes) + ".", note=True))
    return out


def margins_page(folder: MarginsFolder) -> Page:
    """The report of ``quadctl margins``: the table of margins (summary.txt's), the summary across axes, each
    axis's robustness profile with the levels flown, the linear delay margins, summary.txt. Its figures are
    those of the folder's figure files, built from results.json (:func:`quadctl.margins.figures.margin_figures`)."""
    from quadctl.margins.figures import margin_figures
    from quadctl.margins.runner import COLUMNS, table_rows

    r = folder.results
    s = folder.settings
    figures = margin_figures(r)
    notes = _margin_notes(r)
    level = {a["name"]: a["p"] for a in r["axes"]}
    confidence = r.get("confidence", s.get("confidence"))
    overview: list[str | Plot] = [
        paragraph(
            f"margins {s.get('name', folder.path.name)}: for each controller and axis, the intensity where the "
            f"probability of a successful flight falls below p ({_num(s.get('duration'))} s flights at dt "
            f"{_num(s.get('dt'))} s, preset {s.get('preset', '-')}, trajectory {s.get('trajectory', '-')}; batches "
            f"of {r.get('samples', '-')}, at most {r.get('max_samples', '-')} flights per level). Margin: the middle "
            f"of the final bisection bracket; interval [lower, upper]: the highest level certified to pass and the "
            f"lowest certified to fail, {_num(100 * confidence if confidence else None)} %; '-': unbounded."
        ),
        heading("Margins"),
        table(list(COLUMNS), table_rows(r["results"]),
              failed=[x["status"] != "bracketed" or x.get("monotone") is False for x in r["results"]]),
        *([paragraph("; ".join(notes) + ".", note=True)] if notes else []),
        Plot("margins-summary", figures["margins-summary"]),
        *_linear_table(r),
    ]
    profiles: list[str | Plot] = []
    for a in r["axes"]:
        name = a["name"]
        profiles += [heading(f"{name} [{a['unit']}], from {a['range'][0]:g} to {a['range'][1]:g}, p = "
                             f"{level[name]:g}"),
                     Plot(f"profile-{_anchor(name)}", figures[f"profile-{name}"])]
        for x in r["results"]:
            if x["axis"] == name:
                profiles.append(f"<details><summary>{escape(x['controller'])}: the {len(x['levels'])} levels flown "
                                f"({x['flights']} flights)</summary>{_levels_table(x)}</details>")
    sections = [Section("Margins", "margins", overview), Section("Robustness profiles", "profiles", profiles)]
    if folder.summary_text:
        sections.append(Section("Summary", "summary", [preformatted(folder.summary_text, summary="summary.txt")]))
    return Page(f"quadctl margins: {s.get('name', folder.path.name)}", str(folder.path.resolve()), sections)


# --------------------------------------------------------------------------- attitude runs, analyses
def attitude_page(folder: RunsFolder) -> Page:
    """The report of ``quadctl attitude --out``: each run's Euler angles (its figure file), its applied inputs
    with the saturation bounds, its metrics."""
    sections = []
    for run in folder.runs:
        s, x = run.summary, run.series
        outcome = run.outcome()
        angles = np.column_stack([x[k] for k in ("phi", "theta", "psi")])
        inputs = np.column_stack([x[k] for k in ("U2", "U3", "U4")])
        key = _anchor(run.name)
        blocks: list[str | Plot] = [
            paragraph(f"status: {_status(s)}; duration {s['duration']:g} s, dt {s['dt']:g} s, vehicle {s['vehicle']}"),
            Plot(f"{key}-angles", flights.attitude(x["t"], angles, np.zeros(3), s["controller"], s["preset"],
                                                   outcome, zoom_s=ZOOM_S)),
            Plot(f"{key}-inputs", flights.overlay_inputs({s["controller"]: (x["t"], inputs)},
                                                         {s["controller"]: outcome}, run.vehicle().saturation,
                                                         s["preset"], ZOOM_S)),
            heading("metrics"),
            _metric_table({run.name: s}, ATTITUDE_METRICS),
        ]
        sections.append(Section(f"{s['controller']} ({s['preset']})", key, blocks))
    return Page(f"quadctl attitude: {', '.join(r.name for r in folder.runs)}", str(folder.path.resolve()), sections)


def analysis_page(folder: AnalysisFolder) -> Page:
    """The report of ``quadctl analyze --out``: each analysis's margins, Bode plot and poles (its figure files)."""
    sections = []
    for stem, a in folder.analyses.items():
        what = f"{a.controller.upper()} ({a.preset}) at hover"
        blocks: list[str | Plot] = [
            paragraph(f"{a.controller} on vehicle {a.vehicle}, preset {a.preset}, the hover linearisation; each loop "
                      "broken at the plant input of one axis with the others closed (quadctl.analysis)."),
            _margins_table({a.controller: a}),
            *_analysis_plots(_anchor(f"{a.controller}-{a.preset}"), {a.controller: a}, what),
        ]
        sections.append(Section(what, _anchor(stem), blocks))
    names = ", ".join(folder.analyses)
    return Page(f"quadctl analyze: {names}", str(folder.path.resolve()), sections)


#: The page of each kind of folder (:func:`quadctl.report.folders.folder_kind`).
PAGES: dict[str, Callable[[Any], Page]] = {"paper": paper_page, "track": track_page, "sweep": sweep_page,
                                           "tune": tune_page, "margins": margins_page,
                                           "attitude": attitude_page, "analysis": analysis_page}


def write_report(folder: str | Path) -> Path:
    """Write ``folder/report.html`` from a study's output folder; returns its path."""
    folder = Path(folder)
    kind = folder_kind(folder)
    page = PAGES[kind](READERS[kind](folder))
    path = folder / REPORT_NAME
    atomic_write_text(path, render(page))
    return path


__all__ = [
    "PAGES",
    "REPORT_NAME",
    "analysis_page",
    "attitude_page",
    "flight_blocks",
    "margins_page",
    "paper_page",
    "preset_readings",
    "sweep_page",
    "track_page",
    "tune_page",
    "tune_tables",
    "write_report",
]
