"""The ``quadctl`` command line: a module per command group, each calling library functions for its work
and its printouts.

* :mod:`~quadctl.cli.info`: ``vehicle``, ``metrics``, ``controllers``;
* :mod:`~quadctl.cli.flights`: ``attitude``, ``track``;
* :mod:`~quadctl.cli.paper`: ``paper``;
* :mod:`~quadctl.cli.campaigns`: ``sweep``, ``sweep-summary``, ``sweep-show``;
* :mod:`~quadctl.cli.tune`: ``tune``;
* :mod:`~quadctl.cli.margins`: ``margins``;
* :mod:`~quadctl.cli.rare`: ``rare``;
* :mod:`~quadctl.cli.analysis`: ``analyze``, ``report``;
* :mod:`~quadctl.cli.common`: the option groups and messages they share.

Notices (:mod:`quadctl.notices`: a first use that compiles, the MPC running
interpreted) are lines ``quadctl: note: ...`` on stderr; ``--quiet`` on the
commands that fly silences them.

Exit codes: 0 success; 1 a sweep finished with chunks that raised in the
engine (rerun to retry them); 2 bad input (a config value, a name, a file,
an unusable output folder, refused work), with one message on stderr and no
traceback; 3 a flight failed (:mod:`quadctl.outcome`; what was computed is
written before exiting); 70 an internal error (a bug; ``--debug`` shows the
traceback); 130 interrupted; 141 stdout closed by its reader.
"""

from __future__ import annotations

import argparse
import os
import sys
import traceback
from collections.abc import Sequence

from quadctl.cli import analysis, campaigns, flights, info, margins, paper, rare, tune
from quadctl.cli.common import (
    EXIT_BAD_INPUT,
    EXIT_BROKEN_PIPE,
    EXIT_DIVERGED,
    EXIT_INTERNAL,
    Parser,
    Version,
    print_err,
)
from quadctl.errors import QuadctlError, SimulationDiverged
from quadctl.notices import shown_on_stderr


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``quadctl`` command."""
    ap = Parser(
        prog="quadctl",
        description="Quadrotor simulation and attitude-controller comparison (Rinaldi et al., 2023).",
    )
    ap.add_argument("--version", action=Version, nargs=0, help="show the version and exit")
    ap.add_argument("--debug", action="store_true", help="print the traceback of an internal error")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    info.add_commands(sub)
    flights.add_commands(sub)
    paper.add_commands(sub)
    campaigns.add_sweep(sub)
    tune.add_commands(sub)
    margins.add_commands(sub)
    campaigns.add_folder_commands(sub)
    rare.add_commands(sub)
    analysis.add_commands(sub)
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
    with shown_on_stderr(quiet=getattr(args, "quiet", False)):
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
        if exc.__cause__ is not None and _debugging(argv):  # what a faulty controller raised
            traceback.print_exception(exc.__cause__)
        print_err(str(exc))
        return EXIT_DIVERGED
    except QuadctlError as exc:
        print_err(str(exc))
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print_err("interrupted; files written so far are kept")
        return 130
    except BrokenPipeError:
        # stdout was closed by its reader (quadctl ... | head): stop quietly, as a Unix filter does.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except MemoryError:
        print_err("out of memory; ask for less work (a shorter --duration, a larger --dt, fewer runs)")
        return EXIT_BAD_INPUT
    except OSError as exc:  # a file-system error no check foresaw (a disk filling up, a file vanishing)
        where = f"{exc.filename}: " if exc.filename else ""
        print_err(f"{where}{exc.strerror or exc}")
        return EXIT_BAD_INPUT
    except Exception as exc:  # noqa: BLE001  (the boundary: nothing else reaches the user as a traceback)
        if _debugging(argv):
            traceback.print_exc()
        print_err(f"internal error {type(exc).__name__}: {exc} (a bug in quadctl; rerun with --debug or "
                  "QUADCTL_DEBUG=1 for the traceback)")
        return EXIT_INTERNAL


__all__ = ["build_parser", "main"]
