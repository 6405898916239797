"""What the command groups share: option types and groups, one-line messages, output checks.

Every subcommand is declared once, by its function (:func:`command`: help and description
from its docstring); the option groups here (:func:`flight_options`, :func:`parallel_options`,
:func:`study_options`, ...) keep each option spelled and explained the same way in every
command that takes it.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

from quadctl.errors import QuadctlError, SimulationDiverged

EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a Unix filter reports
EXIT_INTERNAL = 70  # EX_SOFTWARE of sysexits.h: a bug in quadctl, not the user's input
EXIT_SWEEP_INCOMPLETE = 1


# --------------------------------------------------------------------------- messages
def print_err(msg: str) -> None:
    """One line on stderr (a message's own line breaks folded)."""
    print("quadctl: error: " + " ".join(str(msg).split()), file=sys.stderr)


def emit(text: str) -> None:
    """Print ``text`` (a printout of many lines) on stdout, a line per write.

    One large write to a pipe that its reader closes midway (``quadctl ... | head -1``) is written in
    part without an error in CPython, and the command would exit 0 with its output cut; written a line
    at a time, the closed pipe raises at the next line and the command exits 141, as a Unix filter does.
    """
    for line in text.splitlines(keepends=True):
        sys.stdout.write(line)
    if text and not text.endswith("\n"):
        sys.stdout.write("\n")


def progress(msg: str) -> None:
    """A progress line on stderr."""
    print(f"  ... {msg}", file=sys.stderr, flush=True)


def figure_files(args: argparse.Namespace) -> Any:
    """The FigureFiles of ``--dpi`` and ``--format``."""
    from quadctl.figure_style import FigureFiles

    return FigureFiles(args.dpi, args.format)


def write_report(folder: Path) -> None:
    """The HTML report of a study's output folder (``--report``), as ``quadctl report`` writes it."""
    from quadctl.report import write_report as write

    print(f"report: {write(folder)}", file=sys.stderr)


def raise_if_failed(run: Any, what: str, out: str | None, files: list[Path]) -> None:
    """Exit 3 (after the files were written) for a failed run."""
    if not run.outcome.ok:
        kept = f"; results kept in {out}/" if files else ""
        raise SimulationDiverged(f"{what}: {run.reason}{kept}") from getattr(run, "error", None)


# --------------------------------------------------------------------------- checks before work
def check_flight(args: argparse.Namespace, duration: float, dt: float) -> None:
    """Before a logged flight: its step count and memory (figures with --out) within the limits
    (quadctl.work), and the output folder usable (quadctl.files). Refused with exit 2 otherwise."""
    from quadctl.files import check_output_folder
    from quadctl.sim.common import check_timing
    from quadctl.work import check_flight as check

    out = getattr(args, "out", None) if not hasattr(args, "dest") else (args.dest or None)
    check(check_timing(duration, dt), figures=out is not None or hasattr(args, "dest"), allow_large=args.allow_large)
    if out is not None:
        check_output_folder(out, "--dest" if hasattr(args, "dest") else "--out")


def check_cluster_options(args: argparse.Namespace) -> None:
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


# --------------------------------------------------------------------------- option types
def seconds(text: str) -> float:
    """An argparse type: a finite number of seconds > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds > 0, got {text!r}")
    return v


def at_least(minimum: int, what: str) -> Callable[[str], int]:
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


def confidence_level(text: str) -> float:
    """An argparse type: a confidence level strictly between 0 and 1."""
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not 0.0 < v < 1.0:
        raise argparse.ArgumentTypeError(f"expected a confidence level between 0 and 1 (e.g. 0.95), got {text!r}")
    return v


positive_int = at_least(1, "a whole number")
sample_index = at_least(0, "a sample index")


# --------------------------------------------------------------------------- option groups
def plugin_option(p: argparse.ArgumentParser) -> None:
    """--plugin, repeatable: modules or files imported first, which register controllers."""
    p.add_argument("--plugin", action="append", default=[], metavar="FILE.py|MODULE",
                   help="import this plugin first (it registers controllers); repeatable")


def quiet_option(p: argparse.ArgumentParser) -> None:
    """--quiet: no notices (quadctl.notices) of a first compile or of the MPC's interpreted fallback."""
    p.add_argument("--quiet", action="store_true",
                   help="no notes on stderr of a first use that compiles or of the MPC running interpreted")


def allow_large_option(p: argparse.ArgumentParser) -> None:
    """--allow-large: lift the memory and work limits of quadctl.work."""
    p.add_argument("--allow-large", action="store_true",
                   help="run even past the memory and work limits (a flight's time series above 4 GiB, ...)")


def confidence_option(p: argparse.ArgumentParser) -> None:
    """--confidence: the level of the failure probability's intervals in a sweep's summary."""
    p.add_argument("--confidence", type=confidence_level, default=0.95, metavar="LEVEL",
                   help="confidence level of the failure probability's Clopper-Pearson and Wilson intervals in the "
                        "summary (default 0.95)")


def figure_options(p: argparse.ArgumentParser) -> None:
    """--dpi and --format of the figures a command writes."""
    from quadctl.figure_style import DEFAULT_DPI, FIGURE_FORMATS

    p.add_argument("--dpi", type=positive_int, default=DEFAULT_DPI, help=f"figure resolution (default {DEFAULT_DPI})")
    p.add_argument("--format", default="png", choices=FIGURE_FORMATS, help="figure file format (default png)")


def flight_options(p: argparse.ArgumentParser, duration_help: str, files: str) -> None:
    """The options of the commands that fly one run: preset, vehicle, horizon, step, config, output, JSON."""
    from quadctl.presets import DEFAULT_PRESET, PRESETS

    p.add_argument("--preset", default=None, choices=PRESETS, help=f"gains and readings (default {DEFAULT_PRESET})")
    p.add_argument("--vehicle", default=None, metavar="NAME|FILE.toml",
                   help="vehicle: a built-in name or a TOML file (default: the preset's)")
    p.add_argument("--duration", type=seconds, default=None, help=duration_help)
    p.add_argument("--dt", type=seconds, default=None, help="integration step in s (default 0.001)")
    p.add_argument("--plant", default=None, metavar="NAME",
                   help="plant model: euler (the paper's, default), rigid_body (quaternion) or aero (rotor "
                   "aerodynamics); overrides the config's study.plant")
    p.add_argument("--config", default=None, help="TOML file applied on top of the preset")
    p.add_argument("--out", default=None, help=f"folder for {files} (default: no files)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    allow_large_option(p)
    plugin_option(p)
    quiet_option(p)


def parallel_options(p: argparse.ArgumentParser, one: str) -> None:
    """--scheduler and --workers: where the tasks run (quadctl.parallel); ``one`` says what 1 worker means."""
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on this Dask scheduler (tcp://HOST:PORT, tls://HOST:PORT or HOST:PORT) instead of "
                   "local processes")
    p.add_argument("--wait-workers", type=seconds, default=None, metavar="S",
                   help="with --scheduler: wait up to S seconds for a first worker (default 60)")
    p.add_argument("--dask-config", default=None, metavar="FILE.yaml",
                   help="with --scheduler: a Dask config file merged first (TLS certificates, time-outs)")
    p.add_argument("--workers", type=positive_int, default=None, metavar="N",
                   help=f"local worker processes (default: the usable CPUs{one})")


def folder_study(sub: Any, name: str, func: Callable[[argparse.Namespace], int], file: tuple[str, str, str],
                 folder: str, one: str) -> argparse.ArgumentParser:
    """A study of a file into an output folder on workers (sweep, tune): ``file`` its (name, metavar, help),
    ``--out`` (default ./quadctl-out/FOLDER/NAME), where its tasks run (``one``: what 1 worker means)."""
    p = command(sub, name, func)
    dest, metavar, help_text = file
    p.add_argument(dest, metavar=metavar, help=help_text)
    p.add_argument("--out", default=None, help=f"output folder (default: ./quadctl-out/{folder}/NAME)")
    parallel_options(p, one)
    return p


def study_options(p: argparse.ArgumentParser) -> None:
    """The options of a study that writes an output folder (paper, sweep, tune): plugins, report, figures,
    notices."""
    plugin_option(p)
    quiet_option(p)
    p.add_argument("--report", action="store_true", help="also write OUT/report.html")
    figure_options(p)


# --------------------------------------------------------------------------- the parser
class Parser(argparse.ArgumentParser):
    """argparse with its errors as one line (``quadctl: error: ...``), exit 2, like every other error."""

    def error(self, message: str) -> NoReturn:
        """Print the error in one line with where to find the usage, and exit 2."""
        print_err(f"{message} (see {self.prog} --help)")
        self.exit(EXIT_BAD_INPUT)


class Version(argparse.Action):
    """--version, reading the version only when asked (importing the package metadata costs 60 ms)."""

    def __call__(self, parser: argparse.ArgumentParser, *args: Any, **kwargs: Any) -> None:  # noqa: ARG002  (argparse.Action's interface)
        """Print the version and exit 0 (argparse also passes the namespace, no values and the option string)."""
        import quadctl

        print(f"quadctl {quadctl.__version__}")
        parser.exit()


def command(sub: Any, name: str, func: Callable[[argparse.Namespace], int]) -> argparse.ArgumentParser:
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
