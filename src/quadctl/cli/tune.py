"""``quadctl tune``: every controller tuned by the same optimizer at a ladder of effort budgets."""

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


def cmd_tune(args: argparse.Namespace) -> int:
    """Tune controllers with CMA-ES at a ladder of effort budgets: Pareto fronts, rankings, presets.

    Tune each controller of a tuning file (docs/fair-comparison.md) with the same optimizer: minimise L2_x
    subject to L2_u <= B for each budget B, on a seeded set of initial states. Every evaluation is logged
    in OUT/evaluations.jsonl; rerunning the same command resumes. Exit 0 done, 2 bad input, 130
    interrupted.

    Exit codes in full: 0 done; 2 bad input, nothing written; 130 interrupted (the log of evaluations
    kept: the same command resumes).
    """
    check_cluster_options(args)  # first: a bad address is refused before the heavy imports

    from quadctl.tuning.config import load_tuning
    from quadctl.tuning.runner import run_tuning

    tuning = load_tuning(args.tuning)
    out = Path(args.out) if args.out else Path("quadctl-out") / "tune" / tuning.settings.name
    report = run_tuning(tuning, out, workers=args.workers, scheduler=args.scheduler, files=figure_files(args),
                        wait_workers=args.wait_workers)
    emit((out / "summary.txt").read_text(encoding="utf-8"))
    print(f"tuned {report.evaluations} candidates in {report.wall_time_s:.1f} s; fronts, ranking, presets and "
          f"figures in {out}/", file=sys.stderr)
    if args.report:
        write_report(out)
    return 0


def add_commands(sub: Any) -> None:
    """The subcommands of this group."""
    p = folder_study(sub, "tune", cmd_tune, ("tuning", "TUNE.toml", "the tuning file"), "tune", "; 1: in this process")
    study_options(p)
