"""``quadctl margins``: robustness margins by search, each controller along each axis of a margins file."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from quadctl.cli.common import (
    check_cluster_options,
    emit,
    figure_files,
    folder_study,
    study_options,
    write_report,
)


def cmd_margins(args: argparse.Namespace) -> int:
    """Search where each controller fails along each axis of a margins file, with confidence intervals.

    For each controller and axis of the margins file (docs/margins.md), a bisection on the intensity with Monte Carlo
    flights per level finds where the probability of a successful flight falls below p, with an interval from the
    levels' Wilson intervals. Every flown batch is logged in OUT/flights.jsonl; rerunning the same command
    resumes and gives the same margins. Writes margins.csv, results.json, summary.txt, profile-AXIS.png and
    margins-summary.png (and OUT/report.html with --report). Exit 0 done, 2 bad input (nothing written),
    130 interrupted.
    """
    check_cluster_options(args)  # first: a bad address is refused before the heavy imports

    from quadctl.margins.config import load_margins
    from quadctl.margins.runner import run_margins

    margins = load_margins(args.margins)
    out = Path(args.out) if args.out else Path("quadctl-out") / "margins" / margins.settings.name
    report = run_margins(margins, out, workers=args.workers, scheduler=args.scheduler, files=figure_files(args),
                         wait_workers=args.wait_workers)
    emit((out / "summary.txt").read_text(encoding="utf-8"))
    print(f"{report.flown} flights flown, {report.replayed} replayed from the log, in {report.wall_time_s:.1f} s; "
          f"margins, results and profiles in {out}/", file=sys.stderr)
    if args.report:
        write_report(out)
    return 0


def add_commands(sub: Any) -> None:
    """The subcommands of this group."""
    p = folder_study(sub, "margins", cmd_margins, ("margins", "MARGINS.toml", "the margins file"), "margins",
                     "; 1: in this process")
    study_options(p)
