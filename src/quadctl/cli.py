"""The ``quadctl`` command line.

Exit codes: 0 success; 1 a sweep finished with chunks that raised in the
engine (rerun to retry them); 2 bad input (a config value, a name, a file,
an unusable output folder, refused work), with one message on stderr and no
traceback; 3 a flight failed (:mod:`quadctl.outcome`; what was computed is
written before exiting); 70 an internal error (a bug; ``--debug`` shows the
traceback); 130 interrupted; 141 stdout closed by its reader.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from quadctl.errors import ConfigError, QuadctlError, SimulationDiverged

EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a Unix filter reports
EXIT_INTERNAL = 70  # EX_SOFTWARE of sysexits.h: a bug in quadctl, not the user's input


def _seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds > 0, got {text!r}")
    return v


def _print_err(msg: str) -> None:
    """One line on stderr (a message's own line breaks folded)."""
    print("quadctl: error: " + " ".join(str(msg).split()), file=sys.stderr)


def _progress(msg: str) -> None:
    print(f"  ... {msg}", file=sys.stderr, flush=True)


def _figure_files(args: argparse.Namespace) -> Any:
    """The FigureFiles of ``--dpi`` and ``--format``."""
    from quadctl.figure_style import FigureFiles

    return FigureFiles(args.dpi, args.format)


def _write_report(folder: Path) -> None:
    """The HTML report of a study's output folder (``--report``), as ``quadctl report`` writes it."""
    from quadctl.report import write_report

    print(f"report: {write_report(folder)}", file=sys.stderr)


def _fmt(v: Any, spec: str = ".4g") -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


# --------------------------------------------------------------------------- vehicle
def cmd_vehicle(args: argparse.Namespace) -> int:
    """Show and validate a vehicle's parameters."""
    from quadctl.params import (
        INPUT_NAMES,
        INPUT_UNITS,
        VEHICLE_FIELDS,
        builtin_vehicles,
        resolve_vehicle,
    )

    if args.list:
        print("\n".join(builtin_vehicles()))
        return 0
    v = resolve_vehicle(args.vehicle)
    if args.json:
        print(json.dumps(v.to_dict(), indent=2))
        return 0
    print(f"vehicle {v.name}")
    for f in VEHICLE_FIELDS:
        print(f"  {f.name:<14} {f.symbol:<6} = {getattr(v, f.name):<12.6g} {f.unit:<14} {f.doc}")
    sat = v.saturation
    print("saturation (weight-scaled bounds follow the mass, gravity and arm length; absolute ones are fixed)")
    for i, (n, unit, lo, hi) in enumerate(zip(INPUT_NAMES, INPUT_UNITS, sat.lower, sat.upper)):
        scale = sat.scale_of(i)
        how = "absolute" if scale == "absolute" else (
            f"{scale}: [{sat.stated[i][1]:g}, {sat.stated[i][2]:g}] x {'m g L' if n == 'U4' else 'm g'}")
        print(f"  {n:<4} [{lo:.6g}, {hi:.6g}] {unit:<4} ({how})")
    return 0


# --------------------------------------------------------------------------- metrics
def cmd_metrics(args: argparse.Namespace) -> int:
    """Every reported metric: name, unit, meaning, source, window."""
    import quadctl.metrics as metrics

    if args.markdown:
        print(metrics.markdown(), end="")
        return 0
    for table in metrics.TABLES:
        print(table.title)
        for m in table:
            print(f"  {m.name:<28} [{m.unit}]  {m.doc}; from {m.source}, over {m.window}")
        print()
    return 0


# --------------------------------------------------------------------------- controllers
def _default_text(v: Any) -> str:
    return "[" + ", ".join(f"{x:g}" for x in v) + "]" if isinstance(v, list) else (
        f"{v:g}" if isinstance(v, float) else repr(v) if isinstance(v, str) else str(v))


def cmd_controllers(args: argparse.Namespace) -> int:
    """Every available controller: origin, compiled step, config fields."""
    from quadctl.controllers import controller_names
    from quadctl.controllers.registry import describe_controller

    cards = [describe_controller(n) for n in controller_names()]
    if args.json:
        print(json.dumps(cards, indent=2))
        return 0
    for card in cards:
        if "error" in card:
            print(f"{card['name']}  (cannot be loaded: {card['error']})\n")
            continue
        step = "compiled step" if card["compiled"] else "Python step (called from the compiled loop)"
        print(f"{card['name']}  {card['origin']} {card['source']}; {step}")
        if card["doc"]:
            print(f"  {card['doc']}")
        for f in card["config"]:
            unit = "" if f["unit"] in ("-", "") else f" {f['unit']}"
            print(f"    {f['name']:<20} = {_default_text(f['default']):<28}{unit:<12} {f['doc']}")
        if card.get("tunable"):
            print("  tunable (quadctl tune): " + ", ".join(
                f"{t['name']} [{t['low']:g}, {t['high']:g}] {t['scale']}" for t in card["tunable"]))
        print()
    print("set any field in a --config file as [controllers.NAME] field = value; "
          "add controllers with --plugin FILE.py|MODULE (docs/plugins.md)")
    return 0


# --------------------------------------------------------------------------- attitude
def _print_inputs(m: dict[str, float], inputs: Sequence[str], l2_prefix: str) -> None:
    """The inputs' rows: L2 norm, peak applied and commanded, share of steps saturated."""
    print(f"  {'input':<6}{'L2':>16}{'peak applied':>16}{'peak commanded':>16}{'saturated %':>16}")
    for u in inputs:
        print(f"  {u:<6}{_fmt(m[f'{l2_prefix}{u}']):>16}{_fmt(m[f'peak_{u}']):>16}{_fmt(m[f'peak_cmd_{u}']):>16}"
              f"{100 * m[f'saturated_fraction_{u}']:>16.2f}")


def _print_footer(run: Any, out: str | None, files: list[Path]) -> None:
    """The solver's counts (if it has a solver), the run's wall and setup times, the files written."""
    m = run.metrics
    if run.solver:
        print(f"  solver: {run.solver['solves']} solves, {run.solver['unconverged']} unconverged")
    print(f"  simulation wall time {m['sim_wall_time_s']:.4f} s (setup {m['setup_time_s']:.3f} s)"
          + (f"; files in {out}/ ({len(files)} written)" if files else ""))


def _raise_if_failed(run: Any, what: str, out: str | None, files: list[Path]) -> None:
    """Exit 3 (after the files were written) for a failed run."""
    if not run.outcome.ok:
        kept = f"; results kept in {out}/" if files else ""
        raise SimulationDiverged(f"{what}: {run.reason}{kept}")


def _compute_line(stats: dict[str, Any]) -> str:
    run, tr = stats["run"], stats["transient"]
    if not run["calls"]:
        return "  controller compute time: not measured (a compiled controller runs inside the loop)"
    return (f"  controller compute time per call [ms]: run median {_fmt(run['median'])}, p99 {_fmt(run['p99'])}, "
            f"max {_fmt(run['max'])}; first {stats['transient_s']:g} s median {_fmt(tr['median'])}, "
            f"p99 {_fmt(tr['p99'])}")


def cmd_attitude(args: argparse.Namespace) -> int:
    """One attitude controller through the Section 3.1 experiment."""
    from quadctl.experiments.attitude_study import run_attitude, write_attitude_outputs
    from quadctl.presets import DEFAULT_PRESET
    from quadctl.study import load_study

    args.preset = args.preset or DEFAULT_PRESET
    study = load_study(args.preset, args.config, {"duration": args.duration, "dt": args.dt, "vehicle": args.vehicle})
    _check_flight(args, study.config.duration, study.config.dt)
    res = run_attitude(study, args.controller)
    summary = res.summary(study)
    files = write_attitude_outputs(res, study, Path(args.out), _figure_files(args)) if args.out else []
    if args.json:
        print(json.dumps(summary))
    else:
        m = res.metrics
        print(f"controller {args.controller}  preset {args.preset}  vehicle {study.vehicle.name}  "
              f"duration {study.config.duration:g} s  dt {study.config.dt:g} s  status {res.run.status} {res.run.reason}")
        print(f"  L2_x = {m['L2_x']:.4f} rad s^0.5   L2_u = {m['L2_u']:.4f} N s^0.5 (Table 3)")
        print(f"  {'axis':<6}{'L2 error':>16}{'rise time s':>16}{'settling s':>16}{'overshoot %':>16}")
        for ang in ("phi", "theta", "psi"):
            print(f"  {ang:<6}" + "".join(
                f"{_fmt(m[f'{name}_{ang}']):>16}" for name in ("L2_x", "rise_time_s", "settling_time_s", "overshoot_pct")
            ))
        _print_inputs(m, ("U2", "U3", "U4"), "L2_u_")
        print(_compute_line(summary["compute_time_ms"]))
        _print_footer(res.run, args.out, files)
    _raise_if_failed(res.run, f"{args.controller} ({args.preset})", args.out, files)
    return 0


# --------------------------------------------------------------------------- track
def _check_flight(args: argparse.Namespace, duration: float, dt: float) -> None:
    """Before a logged flight: its step count and memory (figures with --out) within the limits
    (quadctl.work), and the output folder usable (quadctl.files). Refused with exit 2 otherwise."""
    from quadctl.files import check_output_folder
    from quadctl.sim.common import check_timing
    from quadctl.work import check_flight

    out = getattr(args, "out", None) if not hasattr(args, "dest") else (args.dest or None)
    check_flight(check_timing(duration, dt), figures=out is not None or hasattr(args, "dest"),
                 allow_large=args.allow_large)
    if out is not None:
        check_output_folder(out, "--dest" if hasattr(args, "dest") else "--out")


def _campaign_flight(args: argparse.Namespace) -> Any:
    """The run of ``--campaign FILE --scenario NAME [--sample K]`` flown logged (a campaign Replay)."""
    from quadctl.campaign.config import load_campaign
    from quadctl.campaign.replay import campaign_run, fly

    given = [f"--{o.replace('_', '-')}" for o in ("trajectory", "preset", "config", "duration", "dt", "vehicle")
             if getattr(args, o) is not None]
    if given:
        raise QuadctlError(f"{', '.join(given)}: with --campaign the campaign file sets these; drop them")
    if args.scenario is None:
        raise QuadctlError("--campaign needs --scenario NAME (one of the campaign's scenarios)")
    campaign = load_campaign(args.campaign)
    spec = campaign_run(campaign, args.scenario, args.controller, args.sample)
    _check_flight(args, spec.duration, spec.dt)
    return fly(campaign, spec)


def _track_flight(args: argparse.Namespace) -> tuple[Any, Any, dict[str, Any]]:
    """(the flight's TrackResult, its Study, its JSON summary) of a track command."""
    from quadctl.experiments.closed_loop_study import run_track
    from quadctl.presets import DEFAULT_PRESET
    from quadctl.study import load_study

    if args.campaign is not None:
        replay = _campaign_flight(args)
        return replay.result, replay.study, replay.summary()
    if args.scenario is not None or args.sample != 0:
        raise QuadctlError("--scenario and --sample choose a run of a campaign: give --campaign FILE too")
    if args.trajectory is None:
        raise QuadctlError("--trajectory: required (helix, complex-helix or a CSV file), or --campaign FILE")
    study = load_study(args.preset or DEFAULT_PRESET, args.config, overrides={"vehicle": args.vehicle},
                       track_overrides={"duration": args.duration, "dt": args.dt})
    _check_flight(args, study.track.duration, study.track.dt)
    res = run_track(study, args.trajectory, args.controller)
    return res, study, res.summary(study)


def cmd_track(args: argparse.Namespace) -> int:
    """One closed-loop flight: outer loop + attitude controller (Section 3.2).

    Fly a trajectory with the paper's architecture, or one run of a campaign file (--campaign FILE
    --scenario NAME [--sample K]) with its wind, payload, noise and sampled plant.
    """
    from quadctl.experiments.closed_loop_study import write_track_outputs

    if args.report and not args.out:
        raise ConfigError("--report needs --out: the report is built from the flight's files")
    res, study, summary = _track_flight(args)
    files = write_track_outputs(res, study, Path(args.out), files=_figure_files(args)) if args.out else []
    if args.report:
        _write_report(Path(args.out))
    if args.json:
        print(json.dumps(summary))
    else:
        _print_track(res, study, summary)
        _print_footer(res.run, args.out, files)
    _raise_if_failed(res.run, f"{res.controller} on {res.trajectory.name}", args.out, files)
    return 0


def _print_track(res: Any, study: Any, summary: dict[str, Any]) -> None:
    """The text report of one closed-loop flight."""
    m = res.metrics
    run = f"  campaign {summary['campaign']} run {summary['run_id']}" if "run_id" in summary else ""
    print(
        f"trajectory {res.trajectory.name}  controller {res.controller}  preset {study.preset}  "
        f"vehicle {study.vehicle.name}  duration {study.track.duration:g} s  dt {study.track.dt:g} s{run}  "
        f"status {res.run.status} {res.run.reason}"
    )
    if summary.get("sampled"):
        print("  sampled plant: " + ", ".join(f"{k} {v:.6g}" for k, v in summary["sampled"].items()))
    print(f"  velocity RMS error after {study.track.transient_s:g} s: x {m['velocity_rms_x']:.4f}  "
          f"y {m['velocity_rms_y']:.4f}  z {m['velocity_rms_z']:.4f} m/s (norm {m['velocity_rms']:.4f}); "
          f"whole flight {m['velocity_rms_flight']:.4f} m/s")
    print(f"  position error RMS {m['position_error_rms']:.4f} m, max {m['position_error_max']:.4f} m, "
          f"final {m['position_error_final']:.4f} m; max tilt {m['max_tilt_deg']:.2f} deg; "
          f"attitude error RMS {m['attitude_error_rms_deg']:.3f} deg")
    if summary.get("event"):
        start, end = summary["event"]
        print(f"  event window [{start:g}, {end:g}) s: largest velocity error {m['velocity_error_max_event']:.4f} m/s")
    _print_inputs(m, ("U1", "U2", "U3", "U4"), "L2_")


# --------------------------------------------------------------------------- paper
#: The parts of ``quadctl paper``: name -> (sub-folder, its text file, the heading of its summary section).
PAPER_PARTS: dict[str, tuple[str, str, str]] = {
    "table3": ("table3", "table3.txt",
               "Table 3: sum of L2 norms of the commands (L2_u) and of the Euler-angle errors (L2_x)"),
    "closed-loop": ("closed_loop", "closed_loop.txt", "Closed loop (Section 3.2): the paper's architecture on both helices"),
}


def _paper_table3(args: argparse.Namespace, out: Path, progress: Any) -> list[str]:
    """Table 3 and Figures 4-8 under both presets; the failures of the corrected preset."""
    from quadctl.experiments.attitude_study import run_table3

    results = run_table3(out / "table3", config_file=args.config, progress=progress, files=_figure_files(args))
    return [f"{name} ({preset}): {r.run.reason}" for preset, res in results.items() if preset == "corrected"
            for name, r in res.items() if not r.run.outcome.ok]


def _paper_closed_loop(args: argparse.Namespace, out: Path, progress: Any) -> list[str]:
    """Both helices under both presets, Figures 9-16; the failures of the corrected preset."""
    from quadctl.experiments.closed_loop_study import run_paper_tracks
    from quadctl.presets import PRESETS
    from quadctl.study import load_study

    tracks = run_paper_tracks([load_study(p, args.config) for p in PRESETS], out / "closed_loop", progress,
                              _figure_files(args))
    return [f"{r.controller} on {r.trajectory.name} ({r.preset}): {r.run.reason}" for r in tracks
            if r.preset == "corrected" and not r.run.outcome.ok]


def _paper_summary(out: Path) -> str:
    """summary.txt: a section per part whose table is in the folder, so one part's run keeps the other's."""
    from quadctl.files import atomic_write_text

    sections = []
    for folder, name, heading in PAPER_PARTS.values():
        table = out / folder / name
        if table.is_file():
            body = table.read_text(encoding="utf-8").rstrip("\n")
            sections.append(f"{heading}\n{body}\n(figures, CSV and JSON in {out / folder}/)\n")
    text = "\n".join(sections)
    atomic_write_text(out / "summary.txt", text)
    return text


def cmd_paper(args: argparse.Namespace) -> int:
    """Reproduce the paper's study: Table 3, Figures 4-16."""
    import time

    from quadctl.files import check_output_folder
    from quadctl.presets import PRESETS
    from quadctl.study import load_study

    out = check_output_folder(args.out)
    for preset in PRESETS:  # every config error before the first file is written
        load_study(preset, args.config)
    start = time.perf_counter()
    if args.part == "sensitivity":
        from quadctl.experiments.attitude_study import sensitivity

        sensitivity(out / "sensitivity", config_file=args.config, progress=_progress)
        print((out / "sensitivity" / "sensitivity.txt").read_text(), end="")
        return 0
    parts = list(PAPER_PARTS) if args.part is None else [args.part]
    total = (10 if "table3" in parts else 0) + (2 * len(PRESETS) if "closed-loop" in parts else 0)
    done = [0]

    def progress(msg: str) -> None:
        done[0] += 1
        print(f"  [{done[0]:>2}/{total}] {time.perf_counter() - start:6.1f} s  {msg}", file=sys.stderr, flush=True)

    print(f"quadctl paper: writing to {out}/", file=sys.stderr)
    runners = {"table3": _paper_table3, "closed-loop": _paper_closed_loop}
    problems = [p for part in parts for p in runners[part](args, out, progress)]
    print(_paper_summary(out), end="")
    print(f"done in {time.perf_counter() - start:.1f} s; summary in {out / 'summary.txt'}", file=sys.stderr)
    if args.report:
        _write_report(out)
    if problems:
        raise SimulationDiverged("failed with the corrected preset: " + "; ".join(problems) + f"; results kept in {out}/")
    return 0


# --------------------------------------------------------------------------- sweep
def _at_least(minimum: int, what: str) -> Callable[[str], int]:
    """An argparse type: an integer >= ``minimum``, else the error 'expected WHAT >= MINIMUM, got TEXT'."""

    def parse(text: str) -> int:
        try:
            value: int | None = int(text)
        except ValueError:
            value = None
        if value is None or value < minimum:
            raise argparse.ArgumentTypeError(f"expected {what} >= {minimum}, got {text!r}")
        return value

    return parse


_positive_int = _at_least(1, "a whole number")


EXIT_SWEEP_INCOMPLETE = 1


def _check_campaign(campaign: Any, allow_large: bool) -> None:
    """A campaign's runs and total simulation steps within quadctl.work's limits (exit 2 otherwise)."""
    from quadctl.work import check_campaign

    runs = campaign.run_count
    check_campaign(runs, runs * int(round(campaign.settings.duration / campaign.settings.dt)), allow_large)


def _check_cluster_options(args: argparse.Namespace) -> None:
    """--scheduler a Dask scheduler's address; --wait-workers and --dask-config only with it (the config merged)."""
    from quadctl.cluster import WAIT_WORKERS, check_scheduler_address, load_dask_config

    if args.scheduler is None:
        given = [o for o, v in (("--wait-workers", args.wait_workers), ("--dask-config", args.dask_config))
                 if v is not None]
        if given:
            raise QuadctlError(f"{', '.join(given)}: for a run on a Dask cluster; give --scheduler ADDRESS too")
    else:
        check_scheduler_address(args.scheduler)
    if args.wait_workers is None:
        args.wait_workers = WAIT_WORKERS
    if args.dask_config is not None:
        load_dask_config(args.dask_config)


def cmd_sweep(args: argparse.Namespace) -> int:
    """Run a campaign file: controllers x scenarios x samples, resumable, locally or on Dask.

    Run a campaign file (docs/campaigns.md). Finished chunks are written at once to OUT/runs/*.parquet;
    rerunning the same command resumes; at the end, the summary in OUT/summary.txt|csv|json (its figure
    with --figure). Exit 0 done, 1 engine errors in some chunks (rerun to retry), 2 bad input, 130
    interrupted.

    Then the folder's summary. Exit codes in full: 0 every run is on disk (diverged runs included, as
    failed rows); 1 some chunks raised in the engine (not written; rerun to retry); 2 bad input, nothing
    written; 130 interrupted, finished chunks kept.
    """
    _check_cluster_options(args)  # first: a bad address is refused before the heavy imports

    from quadctl.campaign.config import load_campaign
    from quadctl.campaign.overview import folder_overview
    from quadctl.campaign.runner import run_campaign
    from quadctl.campaign.summary import summarize_folder

    campaign = load_campaign(args.campaign)
    _check_campaign(campaign, args.allow_large)
    out = Path(args.out) if args.out else Path("quadctl-out") / "campaigns" / campaign.name
    report = run_campaign(campaign, out, workers=args.workers, scheduler=args.scheduler, chunk_size=args.chunk_size,
                          wait_workers=args.wait_workers)
    if report.lost:
        _print_err(f"{report.lost}; {report.previously_done + report.ran} of {report.total} runs are in {out}/; "
                   "rerun the same command, or without --scheduler to finish locally")
        return EXIT_SWEEP_INCOMPLETE
    if report.errors:
        for line in report.errors[:5]:
            _print_err(line)
        _print_err(
            f"{len(report.errors)} chunk(s) raised in the engine and were not written; "
            f"{report.previously_done + report.ran} of {report.total} runs are in {out}/; "
            "rerun the same command to retry"
        )
        return EXIT_SWEEP_INCOMPLETE
    if report.ran:
        print(
            f"ran {report.ran} runs ({report.failed} failed) in {report.wall_time_s:.1f} s on {report.where}"
            + (f", {report.compile_time_s:.1f} s of it compiling" if report.compile_time_s else ""),
            file=sys.stderr,
        )
    figure = _figure_files(args)
    # The figure costs more CPU than the rest of a small sweep's overhead: drawn when asked for, and
    # redrawn when a figure of an earlier sweep into this folder would otherwise be left stale.
    draw = args.figure or (out / f"summary.{figure.format}").exists()
    _, files = summarize_folder(out, figure if draw else None)
    print(folder_overview(out))
    print(f"per scenario and metric: {', '.join(str(f) for f in files)} (quadctl sweep-summary {out} prints it"
          + ("" if draw else " and draws summary.png") + f"); rows in {out}/runs/")
    if args.report:
        _write_report(out)
    return 0


def cmd_sweep_show(args: argparse.Namespace) -> int:
    """Fly one stored run of a sweep again: its figures, time series and JSON.

    Rebuild run RUN_ID (CONTROLLER/SCENARIO/SAMPLE) of a sweep from its folder's manifest, fly it logged,
    write its figures, CSV and JSON, and check it against the stored row.
    """
    from quadctl.campaign.replay import fly, row_differences, stored_row, stored_run
    from quadctl.experiments.closed_loop_study import write_track_outputs

    out = Path(args.out)
    campaign, spec = stored_run(out, args.run_id)
    _check_flight(args, spec.duration, spec.dt)
    if args.dest is None:
        from quadctl.files import check_output_folder

        check_output_folder(out / "show", "OUT")
    replay = fly(campaign, spec)
    row = stored_row(out, args.run_id)
    dest = Path(args.dest) if args.dest else out / "show" / args.run_id.replace("/", "_")
    files = write_track_outputs(replay.result, replay.study, dest, files=_figure_files(args))
    summary = replay.summary()
    summary["stored_row"] = "not run yet" if row is None else (row_differences(replay, row) or "equal")
    if args.json:
        print(json.dumps(summary))
    else:
        _print_track(replay.result, replay.study, summary)
        check = summary["stored_row"]
        print("  stored row: " + (check if isinstance(check, str) else "differs: " + "; ".join(check)))
        _print_footer(replay.result.run, str(dest), files)
    return 0


def cmd_sweep_summary(args: argparse.Namespace) -> int:
    """Summary table and plots of a sweep's output folder."""
    from quadctl.campaign.summary import summarize_folder

    text, files = summarize_folder(Path(args.out), _figure_files(args))
    print(text)
    print(f"summary in {', '.join(str(f) for f in files)}", file=sys.stderr)
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    """Tune controllers with CMA-ES at a ladder of effort budgets: Pareto fronts, rankings, presets.

    Tune each controller of a tuning file (docs/fair-comparison.md) with the same optimizer: minimise L2_x
    subject to L2_u <= B for each budget B, on a seeded set of initial states. Every evaluation is logged
    in OUT/evaluations.jsonl; rerunning the same command resumes. Exit 0 done, 2 bad input, 130
    interrupted.

    Exit codes in full: 0 done; 2 bad input, nothing written; 130 interrupted (the log of evaluations
    kept: the same command resumes).
    """
    _check_cluster_options(args)  # first: a bad address is refused before the heavy imports

    from quadctl.tuning.config import load_tuning
    from quadctl.tuning.runner import run_tuning

    tuning = load_tuning(args.tuning)
    out = Path(args.out) if args.out else Path("quadctl-out") / "tune" / tuning.settings.name
    report = run_tuning(tuning, out, workers=args.workers, scheduler=args.scheduler, files=_figure_files(args),
                        wait_workers=args.wait_workers)
    print((out / "summary.txt").read_text(encoding="utf-8"), end="")
    print(f"tuned {report.evaluations} candidates in {report.wall_time_s:.1f} s; fronts, ranking, presets and "
          f"figures in {out}/", file=sys.stderr)
    if args.report:
        _write_report(out)
    return 0


def _plugin_option(p: argparse.ArgumentParser) -> None:
    """--plugin, repeatable: modules or files imported first, which register controllers."""
    p.add_argument("--plugin", action="append", default=[], metavar="FILE.py|MODULE",
                   help="import this plugin first (it registers controllers); repeatable")


def _flight_options(p: argparse.ArgumentParser, duration_help: str, files: str) -> None:
    """The options of the commands that fly one run: preset, vehicle, horizon, step, config, output, JSON."""
    from quadctl.presets import DEFAULT_PRESET, PRESETS
    p.add_argument("--preset", default=None, choices=PRESETS, help=f"gains and readings (default {DEFAULT_PRESET})")
    p.add_argument("--vehicle", default=None, metavar="NAME|FILE.toml",
                   help="vehicle: a built-in name or a TOML file (default: the preset's)")
    p.add_argument("--duration", type=_seconds, default=None, help=duration_help)
    p.add_argument("--dt", type=_seconds, default=None, help="integration step in s (default 0.001)")
    p.add_argument("--config", default=None, help="TOML file applied on top of the preset")
    p.add_argument("--out", default=None, help=f"folder for {files} (default: no files)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    _allow_large_option(p)
    _plugin_option(p)


def _parallel_options(p: argparse.ArgumentParser, one: str) -> None:
    """--scheduler and --workers: where the tasks run (quadctl.parallel); ``one`` says what 1 worker means."""
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on this Dask scheduler (tcp://HOST:PORT, tls://HOST:PORT or HOST:PORT) instead of "
                   "local processes")
    p.add_argument("--wait-workers", type=_seconds, default=None, metavar="S",
                   help="with --scheduler: wait up to S seconds for a first worker (default 60)")
    p.add_argument("--dask-config", default=None, metavar="FILE.yaml",
                   help="with --scheduler: a Dask config file merged first (TLS certificates, time-outs)")
    p.add_argument("--workers", type=_positive_int, default=None, metavar="N",
                   help=f"local worker processes (default: the usable CPUs{one})")


def _allow_large_option(p: argparse.ArgumentParser) -> None:
    """--allow-large: lift the memory and work limits of quadctl.work."""
    p.add_argument("--allow-large", action="store_true",
                   help="run even past the memory and work limits (a flight's time series above 4 GiB, ...)")


_sample_index = _at_least(0, "a sample index")


class _Parser(argparse.ArgumentParser):
    """argparse with its errors as one line (``quadctl: error: ...``), exit 2, like every other error."""

    def error(self, message: str) -> Any:  # type: ignore[override]
        """Print the error in one line with where to find the usage, and exit 2."""
        _print_err(f"{message} (see {self.prog} --help)")
        self.exit(EXIT_BAD_INPUT)


class _Version(argparse.Action):
    """--version, reading the version only when asked (importing the package metadata costs 60 ms)."""

    def __call__(self, parser: argparse.ArgumentParser, *args: Any, **kwargs: Any) -> None:
        import quadctl

        print(f"quadctl {quadctl.__version__}")
        parser.exit()


# --------------------------------------------------------------------------- analyze
def cmd_analyze(args: argparse.Namespace) -> int:
    """Closed-loop poles, gain and phase margins, Bode plots of a linear design at hover.

    Linearise a controller with a linear design (pid, lqr; fl and smc on their design model) and the plant
    at hover; print the closed-loop poles and each axis's gain and phase margins (the loop broken at the
    plant input, docs in quadctl.analysis). Needs quadctl[analysis].
    """
    from quadctl.analysis import analyse_study, write_analysis_outputs

    if args.out:
        from quadctl.files import check_output_folder

        check_output_folder(args.out)
    res = analyse_study(args.controller, args.preset, args.config)
    files = write_analysis_outputs(res, Path(args.out), _figure_files(args)) if args.out else []
    if args.json:
        print(json.dumps(res.to_json()))
    else:
        print(f"controller {res.controller}  preset {res.preset}  vehicle {res.vehicle}: hover linearisation")
        print(res.format())
        if files:
            print(f"files in {args.out}/ ({len(files)} written)", file=sys.stderr)
    return 0


# --------------------------------------------------------------------------- report
def cmd_report(args: argparse.Namespace) -> int:
    """One self-contained interactive HTML page of a study's output folder.

    Write OUT/report.html from the output folder of quadctl paper, quadctl track --out or quadctl sweep:
    tables and interactive plots, plotly's JavaScript embedded, nothing fetched from the network. Needs
    quadctl[report].
    """
    _write_report(Path(args.out))
    return 0


def _add_figure_options(p: argparse.ArgumentParser) -> None:
    from quadctl.figure_style import DEFAULT_DPI, FIGURE_FORMATS

    p.add_argument("--dpi", type=_positive_int, default=DEFAULT_DPI, help=f"figure resolution (default {DEFAULT_DPI})")
    p.add_argument("--format", default="png", choices=FIGURE_FORMATS, help="figure file format (default png)")


def _study_options(p: argparse.ArgumentParser) -> None:
    """The options of a study that writes an output folder (paper, sweep, tune): plugins, report, figures."""
    _plugin_option(p)
    p.add_argument("--report", action="store_true", help="also write OUT/report.html")
    _add_figure_options(p)


def _command(sub: Any, name: str, func: Callable[[argparse.Namespace], int]) -> argparse.ArgumentParser:
    """The subcommand ``name``, run by ``func`` and described by its docstring.

    The docstring's summary line is the subcommand's help in ``quadctl --help`` (first letter in lower
    case, no final period); its second paragraph, if it has one, the description in ``quadctl NAME
    --help``. Later paragraphs are notes for the reader of the code.
    """
    summary, *paragraphs = [" ".join(par.split()) for par in (func.__doc__ or "").split("\n\n")]
    p = sub.add_parser(name, help=(summary[:1].lower() + summary[1:]).removesuffix(".") or None,
                       description=paragraphs[0] if paragraphs else None)
    p.set_defaults(func=func)
    return p


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``quadctl`` command."""
    from quadctl.presets import DEFAULT_PRESET, PRESETS
    ap = _Parser(
        prog="quadctl",
        description="Quadrotor simulation and attitude-controller comparison (Rinaldi et al., 2023).",
    )
    ap.add_argument("--version", action=_Version, nargs=0, help="show the version and exit")
    ap.add_argument("--debug", action="store_true", help="print the traceback of an internal error")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")

    p = _command(sub, "vehicle", cmd_vehicle)
    p.add_argument("--vehicle", default=None, help="built-in name or TOML file (default: rinaldi2023)")
    p.add_argument("--list", action="store_true", help="list the built-in vehicles")
    p.add_argument("--json", action="store_true", help="print as JSON")

    p = _command(sub, "metrics", cmd_metrics)
    p.add_argument("--markdown", action="store_true", help="as docs/metrics.md")

    p = _command(sub, "controllers", cmd_controllers)
    p.add_argument("--json", action="store_true", help="print as JSON")
    _plugin_option(p)

    p = _command(sub, "attitude", cmd_attitude)
    p.add_argument("--controller", required=True, metavar="NAME",
                   help="pid, lqr, fl, smc, mpc, policy, or a plugin's (quadctl controllers lists them)")
    _flight_options(p, "simulated horizon in s (default 10)", "the figure, CSV and JSON")
    _add_figure_options(p)

    p = _command(sub, "track", cmd_track)
    p.add_argument("--trajectory", default=None, help="helix, complex-helix, or a CSV file (t,vx,vy,vz or t,x,y,z)")
    p.add_argument("--controller", default=None, metavar="NAME",
                   help="inner loop (default: the preset's track.controller, smc; quadctl controllers lists them)")
    p.add_argument("--campaign", default=None, metavar="FILE.toml", help="fly a run of this campaign file")
    p.add_argument("--scenario", default=None, metavar="NAME", help="the campaign's scenario to fly")
    p.add_argument("--sample", type=_sample_index, default=0, metavar="K", help="the scenario's sample (default 0)")
    _flight_options(p, "flight time in s (default 20)", "figures, CSV and JSON")
    p.add_argument("--report", action="store_true", help="also write OUT/report.html (needs --out)")
    _add_figure_options(p)

    p = _command(sub, "paper", cmd_paper)
    p.add_argument(
        "part", nargs="?", choices=["table3", "closed-loop", "sensitivity"], default=None,
        help="only this part; 'sensitivity' (not in the default run) varies the horizon and step of Table 3",
    )
    p.add_argument("--out", default="quadctl-out/paper", help="output folder (default: ./quadctl-out/paper)")
    p.add_argument("--config", default=None, help="TOML file applied on top of each preset")
    _study_options(p)

    p = _command(sub, "sweep", cmd_sweep)
    p.add_argument("campaign", metavar="CAMPAIGN.toml", help="the campaign file")
    p.add_argument("--out", default=None, help="output folder (default: ./quadctl-out/campaigns/NAME)")
    _parallel_options(p, "")
    p.add_argument("--chunk-size", type=_positive_int, default=None, metavar="N",
                   help="runs per task (default: 32 for compiled controllers, 2 for Python ones such as mpc)")
    _allow_large_option(p)
    p.add_argument("--figure", action="store_true",
                   help="also draw the summary's figure, OUT/summary.png (redrawn anyway if it is there already)")
    _study_options(p)

    p = _command(sub, "tune", cmd_tune)
    p.add_argument("tuning", metavar="TUNE.toml", help="the tuning file")
    p.add_argument("--out", default=None, help="output folder (default: ./quadctl-out/tune/NAME)")
    _parallel_options(p, "; 1: in this process")
    _study_options(p)

    p = _command(sub, "sweep-summary", cmd_sweep_summary)
    p.add_argument("out", metavar="OUT", help="the sweep's output folder")
    _add_figure_options(p)

    p = _command(sub, "sweep-show", cmd_sweep_show)
    p.add_argument("out", metavar="OUT", help="the sweep's output folder")
    p.add_argument("run_id", metavar="RUN_ID", help="e.g. pid/gust/00000 (the run_id column)")
    p.add_argument("--dest", default=None, metavar="DIR", help="output folder (default: OUT/show/RUN_ID)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    _allow_large_option(p)
    _add_figure_options(p)

    p = _command(sub, "analyze", cmd_analyze)
    p.add_argument("--controller", required=True, metavar="NAME", help="pid, lqr, fl or smc")
    p.add_argument("--preset", default=DEFAULT_PRESET, choices=PRESETS)
    p.add_argument("--config", default=None, help="TOML file applied on top of the preset")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--out", default=None, help="folder for the JSON, text and figures (Bode, poles)")
    _add_figure_options(p)

    p = _command(sub, "report", cmd_report)
    p.add_argument("out", metavar="OUT_DIR", help="the study's output folder")
    return ap


def _debugging(argv: Sequence[str] | None) -> bool:
    """Whether to print the traceback of an internal error: ``--debug`` or ``QUADCTL_DEBUG=1``."""
    args = sys.argv[1:] if argv is None else list(argv)
    return "--debug" in args or os.environ.get("QUADCTL_DEBUG", "") not in ("", "0")


def _run(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    if getattr(args, "plugin", None):
        from quadctl.plugins import load_plugins

        load_plugins(args.plugin)
    code = int(args.func(args))
    sys.stdout.flush()  # a closed pipe shows here, inside the boundary, not at exit
    return code


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``quadctl`` console command; returns the exit code.

    The one boundary where errors become messages: a user's error (bad input,
    refused work, an unusable file or folder) is one line and exit 2, a failed
    flight exit 3 (after its files were written), Ctrl-C 130, a closed stdout
    141, and anything else one line saying it is an internal error, exit 70
    (with the traceback under ``--debug`` or ``QUADCTL_DEBUG=1``).
    """
    try:
        return _run(argv)
    except SimulationDiverged as exc:
        _print_err(str(exc))
        return EXIT_DIVERGED
    except QuadctlError as exc:
        _print_err(str(exc))
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        _print_err("interrupted; files written so far are kept")
        return 130
    except BrokenPipeError:
        # stdout was closed by its reader (quadctl ... | head): stop quietly, as a Unix filter does.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except MemoryError:
        _print_err("out of memory; ask for less work (a shorter --duration, a larger --dt, fewer runs)")
        return EXIT_BAD_INPUT
    except OSError as exc:  # a file-system error no check foresaw (a disk filling up, a file vanishing)
        where = f"{exc.filename}: " if exc.filename else ""
        _print_err(f"{where}{exc.strerror or exc}")
        return EXIT_BAD_INPUT
    except Exception as exc:  # noqa: BLE001  (the boundary: nothing else reaches the user as a traceback)
        if _debugging(argv):
            traceback.print_exc()
        _print_err(f"internal error {type(exc).__name__}: {exc} (a bug in quadctl; rerun with --debug or "
                   "QUADCTL_DEBUG=1 for the traceback)")
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
