"""``quadctl analyze`` and ``report``: linear analysis at hover, and the HTML page of a study's folder."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from quadctl.cli.common import command, figure_files, figure_options, write_report


def cmd_analyze(args: argparse.Namespace) -> int:
    """Closed-loop poles, gain and phase margins, Bode plots of a linear design at hover.

    Linearise a controller with a linear design (pid, lqr; fl and smc on their design model) and the plant
    plant at hover; print the closed-loop poles and each axis's gain and phase margins (the loop broken at the
    plant input, docs in quadctl.analysis). A compiled law with a sample_time > 0 is analysed in discrete
    time at it (the plant with a zero-order hold). With --stack, the whole control stack the flights fly (the
    paper's outer velocity loop around the law, or se3's own position part) on the 12-state plant, its loops
    broken at U1..U4. Needs quadctl[analysis].
    """
    from quadctl.analysis import analyse_study, analyse_study_stack
    from quadctl.figures.analysis import write_analysis_outputs

    if args.out:
        from quadctl.files import check_output_folder

        check_output_folder(args.out)
    analyse = analyse_study_stack if args.stack else analyse_study
    res = analyse(args.controller, args.preset, args.config)
    files = write_analysis_outputs(res, Path(args.out), figure_files(args)) if args.out else []
    if args.json:
        print(json.dumps(res.to_json()))
    else:
        sampled = "" if res.sample_time is None else f", sampled every Ts = {res.sample_time:g} s (zero-order hold)"
        if res.stack is not None:
            parts = ("the paper's outer loop around the attitude law" if res.stack == "outer_loop"
                     else "its position part and attitude part")
            sampled = f" of the whole stack ({parts}, called every dt = {res.dt:g} s) on the 12-state model"
        print(f"controller {res.controller}  preset {res.preset}  vehicle {res.vehicle}: hover linearisation{sampled}")
        print(res.format())
        if files:
            print(f"files in {args.out}/ ({len(files)} written)", file=sys.stderr)
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """One self-contained interactive HTML page of a study's output folder.

    Write OUT/report.html from the output folder of quadctl paper, sweep, tune or margins, or of quadctl track,
    attitude or analyze with --out: tables and interactive plots, plotly's JavaScript embedded, nothing
    fetched from the network. Needs quadctl[report].
    """
    write_report(Path(args.out))
    return 0


def add_commands(sub: Any) -> None:
    """The subcommands of this group."""
    from quadctl.presets import DEFAULT_PRESET, PRESETS

    p = command(sub, "analyze", cmd_analyze)
    p.add_argument("--controller", required=True, metavar="NAME",
                   help="pid, lqr, fl, smc (by design), or any law called at every step whose output is a function "
                   "of the state (numerically: geometric, a plugin's static law), or a compiled law with a state "
                   "of its own (as a sampled system: px4, a plugin's kernel); a compiled law with a sample_time "
                   "> 0 in discrete time at it (indi included)")
    p.add_argument("--stack", action="store_true",
                   help="analyse the whole control stack the flights fly on the 12-state model: the paper's outer "
                   "velocity loop (track.dt, [outer_loop]) around the attitude law, or se3's own position part; its "
                   "one-step map linearised numerically, loops broken at U1..U4 (not for a law with a sample_time or "
                   "a Python-only law such as mpc)")
    p.add_argument("--preset", default=DEFAULT_PRESET, choices=PRESETS)
    p.add_argument("--config", default=None, help="TOML file applied on top of the preset")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--out", default=None, help="folder for the JSON, text and figures (Bode, poles)")
    figure_options(p)

    p = command(sub, "report", cmd_report)
    p.add_argument("out", metavar="OUT_DIR", help="the study's output folder")
