"""``quadctl paper``: the paper's study reproduced (Table 3, Figures 4-16), one folder, one summary."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from quadctl.cli.common import command, emit, figure_files, progress, study_options, write_report
from quadctl.errors import SimulationDiverged


def _table3(args: argparse.Namespace, out: Path, progress: Callable[[str], None]) -> list[str]:
    """Table 3 and Figures 4-8 under both presets; the failures of the corrected preset."""
    from quadctl.experiments.attitude_study import run_table3

    results = run_table3(out / "table3", config_file=args.config, progress=progress, files=figure_files(args))
    return [f"{name} ({preset}): {r.run.reason}" for preset, res in results.items() if preset == "corrected"
            for name, r in res.items() if not r.run.outcome.ok]


def _closed_loop(args: argparse.Namespace, out: Path, progress: Callable[[str], None]) -> list[str]:
    """Both helices under both presets, Figures 9-16; the failures of the corrected preset."""
    from quadctl.experiments.closed_loop_study import run_paper_tracks
    from quadctl.presets import PRESETS
    from quadctl.study import load_study

    tracks = run_paper_tracks([load_study(p, args.config) for p in PRESETS], out / "closed_loop", progress,
                              figure_files(args))
    return [f"{r.controller} on {r.trajectory.name} ({r.preset}): {r.run.reason}" for r in tracks
            if r.preset == "corrected" and not r.run.outcome.ok]


def cmd_paper(args: argparse.Namespace) -> int:
    """Reproduce the paper's study: Table 3, Figures 4-16."""
    from quadctl.experiments.paper import PAPER_PARTS, paper_summary
    from quadctl.files import check_output_folder
    from quadctl.presets import PRESETS
    from quadctl.study import load_study

    out = check_output_folder(args.out)
    parts = list(PAPER_PARTS) if args.part is None else [args.part]
    for part in parts:  # the subfolders this run writes in: none a link out of the study's folder
        check_output_folder(out / PAPER_PARTS.get(part, (part,))[0], inside=out)
    for preset in PRESETS:  # every config error before the first file is written
        load_study(preset, args.config)
    start = time.perf_counter()
    if args.part == "sensitivity":
        from quadctl.experiments.attitude_study import sensitivity

        sensitivity(out / "sensitivity", config_file=args.config, progress=progress)
        emit((out / "sensitivity" / "sensitivity.txt").read_text(encoding="utf-8"))
        return 0
    total = (10 if "table3" in parts else 0) + (2 * len(PRESETS) if "closed-loop" in parts else 0)
    done = [0]

    def counted(msg: str) -> None:
        done[0] += 1
        print(f"  [{done[0]:>2}/{total}] {time.perf_counter() - start:6.1f} s  {msg}", file=sys.stderr, flush=True)

    print(f"quadctl paper: writing to {out}/", file=sys.stderr)
    runners = {"table3": _table3, "closed-loop": _closed_loop}
    problems = [p for part in parts for p in runners[part](args, out, counted)]
    emit(paper_summary(out))
    print(f"done in {time.perf_counter() - start:.1f} s; summary in {out / 'summary.txt'}", file=sys.stderr)
    if args.report:
        write_report(out)
    if problems:
        raise SimulationDiverged(f"failed with the corrected preset: {'; '.join(problems)}; results kept in {out}/")
    return 0


def add_commands(sub: Any) -> None:
    """The subcommands of this group."""
    p = command(sub, "paper", cmd_paper)
    p.add_argument(
        "part", nargs="?", choices=["table3", "closed-loop", "sensitivity"], default=None,
        help="only this part; 'sensitivity' (not in the default run) varies the horizon and step of Table 3",
    )
    p.add_argument("--out", default="quadctl-out/paper", help="output folder (default: ./quadctl-out/paper)")
    p.add_argument("--config", default=None, help="TOML file applied on top of each preset")
    study_options(p)
