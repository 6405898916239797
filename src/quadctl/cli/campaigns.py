"""``quadctl sweep``, ``sweep-summary``, ``sweep-show``: robustness campaigns, their summaries, one stored run."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from quadctl.cli.common import (
    EXIT_SWEEP_INCOMPLETE,
    allow_large_option,
    check_cluster_options,
    check_flight,
    command,
    confidence_option,
    emit,
    figure_files,
    figure_options,
    folder_study,
    positive_int,
    print_err,
    quiet_option,
    study_options,
    write_report,
)
from quadctl.errors import ConfigError


def _free_disk(out: Path) -> int:
    """The bytes a sweep into ``out`` may use: the free space of its file system (of the nearest folder that
    exists) and the parts already there."""
    import os
    import shutil

    from quadctl.campaign.storage import RUNS

    def is_dir(p: Path) -> bool:  # a name the file system refuses (too long) is no folder: the folder check names it
        try:
            return p.is_dir()
        except OSError:
            return False

    there = next(p for p in (out, *out.absolute().parents) if is_dir(p))
    runs = out / RUNS
    written = 0
    if is_dir(runs):
        with os.scandir(runs) as entries:
            written = sum(e.stat().st_size for e in entries if e.name.endswith(".parquet") and e.is_file())
    return shutil.disk_usage(there).free + written


def _check_report(campaign: Any) -> None:
    """A report page holds every run: refused before the sweep for a campaign summarised streamed (exit 2)."""
    from quadctl.campaign.streamed_summary import IN_MEMORY_ROWS

    if campaign.run_count > IN_MEMORY_ROWS:
        raise ConfigError(f"--report: a campaign of {campaign.run_count} runs is too large for a report page, which "
                          f"holds every run (at most {IN_MEMORY_ROWS}); sweep without --report: the summary "
                          "(summary.txt|csv|json, and summary.png with --figure) is streamed at any size")


def _check_campaign(campaign: Any, out: Path, chunk_size: int | None, allow_large: bool) -> None:
    """A campaign's runs, total simulation steps, memory and parts on disk within quadctl.work's limits, and an
    attitude campaign's run, a logged flight (quadctl.campaign.attitude), within a flight's memory (exit 2
    otherwise)."""
    from quadctl.campaign.plan import default_chunk_size
    from quadctl.campaign.streamed_summary import IN_MEMORY_ROWS
    from quadctl.work import (
        STREAMED_SUMMARY_BYTES_PER_ROW,
        SUMMARY_BYTES_PER_ROW,
        TooMuchWork,
        check_campaign,
        check_flight,
    )

    runs = campaign.run_count
    steps = int(round(campaign.settings.duration / campaign.settings.dt))
    per_controller = sum(s.samples for s in campaign.scenarios)
    parts = sum(-(-per_controller // (chunk_size or default_chunk_size(c, steps)))
                for c in campaign.settings.controllers)
    summary = STREAMED_SUMMARY_BYTES_PER_ROW if runs > IN_MEMORY_ROWS else SUMMARY_BYTES_PER_ROW
    check_campaign(runs, runs * steps, allow_large, parts, _free_disk(out), summary)
    if campaign.kind == "attitude":
        try:
            check_flight(steps, figures=False, allow_large=allow_large)
        except TooMuchWork as exc:
            raise TooMuchWork(f"campaign.duration / campaign.dt: each run of an attitude campaign is logged: {exc}"
                              ) from None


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
    check_cluster_options(args)  # first: a bad address is refused before the heavy imports

    from quadctl.campaign.config import load_campaign
    from quadctl.campaign.overview import folder_overview
    from quadctl.campaign.runner import check_local_folder, run_campaign
    from quadctl.campaign.summary import summarize_folder, summary_rows

    campaign = load_campaign(args.campaign)
    if args.out:
        check_local_folder(args.out)
    out = Path(args.out) if args.out else Path("quadctl-out") / "campaigns" / campaign.name
    _check_campaign(campaign, out, args.chunk_size, args.allow_large)
    if args.report:
        _check_report(campaign)
    report = run_campaign(campaign, out, workers=args.workers, scheduler=args.scheduler, chunk_size=args.chunk_size,
                          max_in_flight=args.max_in_flight, wait_workers=args.wait_workers)
    if report.lost:
        print_err(f"{report.lost}; {report.previously_done + report.ran} of {report.total} runs are in {out}/; "
                  "rerun the same command, or without --scheduler to finish locally")
        return EXIT_SWEEP_INCOMPLETE
    if report.errors:
        for line in report.errors[:5]:
            print_err(line)
        print_err(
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
    figure = figure_files(args)
    # The figure costs more CPU than the rest of a small sweep's overhead: drawn when asked for, and
    # redrawn when a figure of an earlier sweep into this folder would otherwise be left stale.
    draw = args.figure or (out / f"summary.{figure.format}").exists()
    rows = summary_rows(out, box=draw)  # read once, for the summary and the overview
    _, files = summarize_folder(out, figure if draw else None, rows, args.confidence)
    emit(folder_overview(out, rows))
    print(f"per scenario and metric: {', '.join(str(f) for f in files)} (quadctl sweep-summary {out} prints it"
          + ("" if draw else " and draws summary.png") + f"); rows in {out}/runs/")
    if args.report:
        write_report(out)
    return 0


def cmd_sweep_summary(args: argparse.Namespace) -> int:
    """Summary table and plots of a sweep's output folder."""
    from quadctl.campaign.summary import summarize_folder

    text, files = summarize_folder(Path(args.out), figure_files(args), confidence=args.confidence)
    emit(text)
    print(f"summary in {', '.join(str(f) for f in files)}", file=sys.stderr)
    return 0


def cmd_sweep_show(args: argparse.Namespace) -> int:
    """Fly one stored run of a sweep again: its figures, time series and JSON.

    Rebuild run RUN_ID (CONTROLLER/SCENARIO/SAMPLE, e.g. pid/gust/2 or pid/gust/00002) of a sweep from its
    folder's manifest, fly it logged, write its figures, CSV and JSON, and check it against the stored row.
    """
    from quadctl.campaign.replay import fly, row_differences, stored_row, stored_run
    from quadctl.experiments.closed_loop_study import write_track_outputs
    from quadctl.experiments.printout import footer, track_text

    out = Path(args.out)
    campaign, spec = stored_run(out, args.run_id)
    check_flight(args, spec.duration, spec.dt)
    dest = Path(args.dest) if args.dest else out / "show" / spec.run_id.replace("/", "_")
    if args.dest is None:
        from quadctl.files import check_output_folder

        check_output_folder(dest, "OUT", inside=out)
    replay = fly(campaign, spec)
    row = stored_row(out, spec)
    files = write_track_outputs(replay.result, replay.study, dest, files=figure_files(args))
    summary = replay.summary()
    summary["stored_row"] = "not run yet" if row is None else (row_differences(replay, row) or "equal")
    if args.json:
        print(json.dumps(summary))
    else:
        emit(track_text(replay.result, replay.study, summary))
        check = summary["stored_row"]
        print("  stored row: " + (check if isinstance(check, str) else "differs: " + "; ".join(check)))
        print(footer(replay.result.run, str(dest), files))
    return 0


def add_sweep(sub: Any) -> None:
    """``quadctl sweep``."""
    p = folder_study(sub, "sweep", cmd_sweep, ("campaign", "CAMPAIGN.toml", "the campaign file"), "campaigns", "")
    p.add_argument("--chunk-size", type=positive_int, default=None, metavar="N",
                   help="runs per task (default: 32 for compiled controllers, 2 for Python ones such as mpc)")
    p.add_argument("--max-in-flight", type=positive_int, default=None, metavar="N",
                   help="chunks submitted and not yet written at any time (default: 2 per worker thread)")
    allow_large_option(p)
    p.add_argument("--figure", action="store_true",
                   help="also draw the summary's figure, OUT/summary.png (redrawn anyway if it is there already)")
    confidence_option(p)
    study_options(p)


def add_folder_commands(sub: Any) -> None:
    """``quadctl sweep-summary`` and ``sweep-show``: what a sweep's folder holds."""
    p = command(sub, "sweep-summary", cmd_sweep_summary)
    p.add_argument("out", metavar="OUT", help="the sweep's output folder")
    confidence_option(p)
    figure_options(p)

    p = command(sub, "sweep-show", cmd_sweep_show)
    p.add_argument("out", metavar="OUT", help="the sweep's output folder")
    p.add_argument("run_id", metavar="RUN_ID",
                   help="CONTROLLER/SCENARIO/SAMPLE, e.g. pid/gust/2 or pid/gust/00002 (the run_id column)")
    p.add_argument("--dest", default=None, metavar="DIR", help="output folder (default: OUT/show/RUN_ID)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    allow_large_option(p)
    quiet_option(p)
    figure_options(p)
