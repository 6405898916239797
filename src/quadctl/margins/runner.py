"""Running a margins file: one search per (controller, axis), resumable, locally or on Dask, and its outputs.

**Before anything is written** (a refusal is one line, exit 2, and the folder as it was): the options,
the engine, the output folder (read only: a folder that another command is writing to, that holds
another margins study, a sweep's or a tuning's results, or other files is refused naming them) and
the work the file plans. Only then is the folder created, locked (``OUT/.lock``,
:mod:`quadctl.folder_lock`, held until the outputs are written) and identified by ``margins.json``
(every resolved value of the file).

**The searches** (:mod:`quadctl.margins.search`) run side by side: each asks for a batch of flights at
one level, which is one task on the backend (:mod:`quadctl.parallel`: this process with
``--workers 1``, local worker processes, or a Dask cluster), flown by the campaign engine
(:func:`quadctl.campaign.runner.run_chunk`, :func:`quadctl.sim.batch.simulate_batch`); a flight is a
success when its row's status is ok and its metrics are within the file's ``[success]`` thresholds.

**Resumable.** Each finished batch is appended to ``OUT/flights.jsonl`` (one JSON line: the search,
the level, the samples, each flight's success and failure cause), flushed and fsync'ed before the
search goes on. A rerun of the same command replays the log: every search asks for the same batches
in the same order (its walk is a function of the outcomes so far), finds them in the log and flies
only what is missing, so the margins come out the same bit for bit; a torn or damaged line is
skipped with a note and its batch flown again.

**Outputs** (:func:`write_outputs`): ``margins.csv`` and ``results.json`` (per controller and axis: the
margin, its interval, every level flown with its successes, flights, Wilson interval and failure
causes), ``summary.txt`` (a text table), ``profile-AXIS.png`` per axis and ``margins-summary.png`` (every
controller's margin on every axis, normalised per axis: :mod:`quadctl.margins.figures`). No time is written
into them: the same flights give the same files.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from quadctl.errors import ConfigError, QuadctlError
from quadctl.figure_style import FigureFiles
from quadctl.margins.config import Axis, Margins
from quadctl.margins.linear import LinearDelayMargin, linear_delay_margins
from quadctl.margins.search import Request, Search, SearchOutcome
from quadctl.replay_log import ReplayLog

if TYPE_CHECKING:
    from quadctl.parallel import Backend
    from quadctl.sim.spec import RunSpec

MANIFEST = "margins.json"
LOG_NAME = "flights.jsonl"
#: Files of another command's folder: a sweep's manifest, a tuning's.
FOREIGN: dict[str, str] = {"manifest.json": "a sweep", "tuning.json": "a tuning"}


# --------------------------------------------------------------------------- the log
def _key(controller: str, axis: str, request: Request) -> str:
    return json.dumps([controller, axis, request.index, request.first])


class FlightLog(ReplayLog):
    """The append-only log of flown batches (:class:`~quadctl.replay_log.ReplayLog`): a record is one batch
    of a level, its ``count`` flights' ``ok`` (successes) and ``causes``."""

    command = "margins"
    work = "flights"

    @staticmethod
    def damage(rec: dict[str, Any]) -> str:
        """Why a parsed log line cannot be replayed ('' if it can)."""
        ok, causes, count = rec.get("ok"), rec.get("causes"), rec.get("count")
        if not isinstance(count, int) or not isinstance(ok, list) or not isinstance(causes, list):
            return f"record {rec['key']}: no count, ok or causes"
        if len(ok) != count or len(causes) != count or not all(isinstance(v, bool) for v in ok) \
                or not all(isinstance(c, str) for c in causes):
            return f"record {rec['key']}: ok and causes are not {count} successes and causes"
        return ""


# --------------------------------------------------------------------------- results
@dataclass
class MarginResult:
    """One (controller, axis) search: where it ended, and each flown level's failure causes (cause -> count)."""

    controller: str
    axis: Axis
    outcome: SearchOutcome
    causes: dict[int, dict[str, int]]
    p: float
    level_confidence: float

    def value(self, index: float | None) -> float | None:
        """The intensity of a grid index (None stays None)."""
        return None if index is None else self.axis.value(index)

    @property
    def margin(self) -> float | None:
        """The margin's estimate (None when it is outside the range)."""
        return self.value(self.outcome.estimate)

    @property
    def interval(self) -> tuple[float | None, float | None]:
        """(the highest level certified to pass, the lowest certified to fail); None: unbounded on that side."""
        return self.value(self.outcome.lower), self.value(self.outcome.upper)

    def to_json(self) -> dict[str, Any]:
        """The search as results.json holds it."""
        o = self.outcome
        a = self.axis
        return {"controller": self.controller, "axis": a.name, "kind": a.settings.kind, "unit": a.unit,
                "p": self.p, "status": o.status, "margin": self.margin, "interval": list(self.interval),
                "bracket": None if o.bracket is None else [a.value(o.bracket[0]), a.value(o.bracket[1])],
                "flights": o.flights, "monotone": o.monotone, "level_confidence": self.level_confidence,
                "levels": [{"level": a.value(t.index), "index": t.index, "successes": t.successes,
                            "trials": t.trials, "rate": t.rate, "wilson": list(t.interval), "verdict": t.verdict,
                            "causes": dict(sorted(self.causes.get(t.index, {}).items()))} for t in o.levels]}


@dataclass
class MarginsReport:
    """What a margins run did: each search's result, flights flown now and replayed, wall time (s), files."""

    out: Path
    results: list[MarginResult]
    flown: int = 0
    replayed: int = 0
    wall_time_s: float = 0.0
    files: list[Path] = field(default_factory=list)
    linear: dict[str, LinearDelayMargin] = field(default_factory=dict)
    linear_notes: list[str] = field(default_factory=list)

    def result(self, controller: str, axis: str) -> MarginResult:
        """The search of ``controller`` on the axis named ``axis``."""
        return next(r for r in self.results if r.controller == controller and r.axis.name == axis)


# --------------------------------------------------------------------------- the folder
def _identity(margins: Margins) -> dict[str, Any]:
    from quadctl.files import _strict

    return json.loads(json.dumps(_strict(margins.identity())))


def _check_contents(margins: Margins, folder: Path) -> None:
    from quadctl.files import read_json
    from quadctl.folder_lock import LOCK

    manifest = folder / MANIFEST
    if manifest.exists():
        there = read_json(manifest, "margins manifest")
        if there != _identity(margins):
            name = there.get("margins", {}).get("name") if isinstance(there, dict) else None
            which = f" {name!r}" if isinstance(name, str) else ""
            raise ConfigError(f"--out {folder}: holds the results of another margins study{which} ({manifest} "
                              "differs from this file's settings); use another --out or remove the folder")
        return
    for name, what in FOREIGN.items():
        if (folder / name).exists():
            raise ConfigError(f"--out {folder}: holds the results of {what} ({name}); margins write into a new or "
                              "empty folder, or their own")
    others = sorted(e.name for e in folder.iterdir()
                    if e.name != LOCK and not (e.name.startswith(".") and e.name.endswith(".tmp")))
    if others:
        raise ConfigError(f"--out {folder}: the folder is not empty ({others[0]}{' ...' if len(others) > 1 else ''}) "
                          f"and holds no margins manifest ({MANIFEST}); choose a new or empty folder")


def check_folder(margins: Margins, out: str | Path) -> Path:
    """Whether this study may write to ``out``; the path. Reads only, creates nothing (module docstring)."""
    from quadctl.files import check_output_folder
    from quadctl.folder_lock import probe_lock

    folder = check_output_folder(out)
    if folder.exists():
        if not folder.is_dir():
            raise ConfigError(f"--out {folder}: not a folder")
        probe_lock(folder)
        _check_contents(margins, folder)
    return folder


def _open_folder(margins: Margins, folder: Path, stream: TextIO) -> int:
    """Create ``folder``, take its lock, check it again under the lock and write the manifest; the lock's fd."""
    from quadctl.folder_lock import open_locked

    return open_locked(folder, "margins", lambda: _check_contents(margins, folder), MANIFEST, _identity(margins),
                       stream)


def check_work(margins: Margins) -> None:
    """Refuse a study whose planned flights (every search to its budget) pass quadctl.work's limits."""
    from quadctl.sim.common import check_timing
    from quadctl.work import check_campaign

    s = margins.settings
    runs = s.budget * len(s.controllers) * len(margins.axes)
    check_campaign(runs, runs * check_timing(s.duration, s.dt))


# --------------------------------------------------------------------------- the searches
@dataclass
class _Driver:
    """The searches of a study, fed from the log first, then from flights on the backend."""

    margins: Margins
    log: FlightLog
    stream: TextIO
    searches: dict[tuple[str, str], Search] = field(default_factory=dict)
    causes: dict[tuple[str, str], dict[int, Counter[str]]] = field(default_factory=dict)
    axes: dict[str, Axis] = field(default_factory=dict)
    flown: int = 0
    replayed: int = 0

    def __post_init__(self) -> None:
        for c in self.margins.controllers:
            for a in self.margins.axes:
                self.searches[(c, a.name)] = Search(a.steps, a.stop, self.margins.search_settings(a))
                self.causes[(c, a.name)] = {}
                self.axes[a.name] = a

    def _record(self, key: tuple[str, str], request: Request, ok: Sequence[bool], causes: Sequence[str]) -> None:
        self.searches[key].record(request, ok)
        tally = self.causes[key].setdefault(request.index, Counter())
        tally.update(c for c in causes if c)

    def replay(self, key: tuple[str, str]) -> Request | None:
        """Feed a search from the log as far as it goes; its next request not in the log (None: it is done)."""
        search = self.searches[key]
        while (request := search.next()) is not None:
            rec = self.log.records.get(_key(*key, request))
            if rec is None or rec["count"] != request.count:
                return request
            self._record(key, request, rec["ok"], rec["causes"])
            self.replayed += request.count
        return None

    def specs(self, key: tuple[str, str], request: Request) -> list[RunSpec]:
        """The flights of a request."""
        controller, axis = key
        return [self.margins.spec(controller, self.axes[axis], request.index, k)
                for k in range(request.first, request.first + request.count)]

    def finish(self, key: tuple[str, str], request: Request, rows: Sequence[dict[str, Any]]) -> None:
        """Log a flown request's outcomes, then record them."""
        judged = [self.margins.succeeded(r) for r in rows]
        ok = [j[0] for j in judged]
        causes = [j[1] for j in judged]
        controller, axis = key
        self.log.append([{"key": _key(controller, axis, request), "controller": controller, "axis": axis,
                          "index": request.index, "level": self.axes[axis].value(request.index),
                          "first": request.first, "count": request.count, "ok": ok, "causes": causes}])
        self._record(key, request, ok, causes)
        self.flown += request.count
        if self.searches[key].next() is None:
            self.stream.write(f"margins: {_line(self.result(key))}\n")
            self.stream.flush()

    def result(self, key: tuple[str, str]) -> MarginResult:
        """The result of a search."""
        controller, axis = key
        s = self.searches[key]
        return MarginResult(controller, self.axes[axis], s.outcome(),
                            {j: dict(c) for j, c in self.causes[key].items()}, s.settings.p,
                            s.settings.level_confidence)


def _line(r: MarginResult) -> str:
    """One line of a finished search, for the progress stream."""
    unit = r.axis.unit
    lo, hi = r.interval
    return (f"{r.controller} on {r.axis.name}: margin {_number(r.margin)} {unit}, interval [{_number(lo)}, "
            f"{_number(hi)}] ({r.outcome.status}, {r.outcome.flights} flights)")


def _lost(backend: Backend) -> None:
    why = backend.lost()
    if why:
        raise QuadctlError(f"{why}; the flights so far are in the log: rerun the same command to resume")


def _drive(driver: _Driver, backend: Backend) -> None:
    """Fly every search's requests on ``backend`` until each is done, a batch per task."""
    from quadctl.campaign.runner import run_chunk

    pending: dict[Any, tuple[tuple[str, str], Request]] = {}

    def submit(key: tuple[str, str]) -> None:
        request = driver.replay(key)
        if request is not None:
            pending[backend.submit(run_chunk, driver.specs(key, request))] = (key, request)

    for key in driver.searches:
        submit(key)
    while pending:
        try:
            fut = next(iter(backend.as_completed(list(pending))))
            key, request = pending.pop(fut)
            rows = fut.result().to_pylist()
        except QuadctlError:
            raise
        except Exception:
            _lost(backend)
            raise
        driver.finish(key, request, rows)
        submit(key)


def _backend(margins: Margins, workers: int | None, scheduler: str | None, wait_workers: float | None,
             stream: TextIO) -> Backend:
    from quadctl.controllers.registry import plugins_for
    from quadctl.parallel import InProcess, backend_for

    if scheduler is None and workers == 1:
        return InProcess()
    tasks = len(margins.controllers) * len(margins.axes)
    return backend_for(workers, scheduler, plugins_for(margins.controllers), tasks, wait_workers, stream)


def _probes(margins: Margins) -> list[RunSpec]:
    """A flight per controller at both ends of each axis (their loops compiled before the workers start)."""
    return [margins.spec(c, a, j, 0) for c in margins.controllers for a in margins.axes for j in (0, a.steps)]


def run_margins(margins: Margins, out: str | Path, *, workers: int | None = None, scheduler: str | None = None,
                stream: TextIO | None = None, files: FigureFiles | None = None,
                wait_workers: float | None = None) -> MarginsReport:
    """Run (or resume) the searches of ``margins`` into the folder ``out``; every output written at the end.

    ``workers`` local processes (default the CPUs; 1: in this process) or the Dask ``scheduler`` at an
    address (waiting up to ``wait_workers`` s for a worker); progress goes to ``stream`` (default stderr).
    Raises :class:`QuadctlError` on bad input before anything is written, ``KeyboardInterrupt`` on Ctrl-C or
    SIGTERM (the log so far is kept).
    """
    from quadctl.campaign.runner import _sigterm_as_interrupt, compile_phase
    from quadctl.folder_lock import release_lock
    from quadctl.workers import check_engine

    stream = sys.stderr if stream is None else stream
    if workers is not None and scheduler is not None:
        raise QuadctlError("--workers is for local runs; with --scheduler the cluster's workers fly the searches")
    if workers is not None and workers < 1:
        raise QuadctlError(f"--workers must be >= 1, got {workers}")
    start = time.perf_counter()
    check_engine()
    folder = check_folder(margins, out)
    check_work(margins)
    lock = -1
    try:
        with _sigterm_as_interrupt():
            lock = _open_folder(margins, folder, stream)
            with FlightLog(folder / LOG_NAME) as log:
                if log.skipped:
                    stream.write(log.note() + "\n")
                driver = _Driver(margins, log, stream)
                todo = [key for key in driver.searches if driver.replay(key) is not None]
                s = margins.settings
                stream.write(f"margins {s.name}: {len(driver.searches)} searches ({', '.join(s.controllers)} on "
                             f"{', '.join(a.name for a in margins.axes)}), {len(driver.searches) - len(todo)} "
                             f"finished in {folder / LOG_NAME} already\n")
                if todo:
                    with _backend(margins, workers, scheduler, wait_workers, stream) as backend:
                        compile_phase(_probes(margins), stream, backend.inherits and scheduler is None
                                      and workers != 1)
                        _drive(driver, backend)
            report = MarginsReport(folder, [driver.result(k) for k in driver.searches], driver.flown,
                                   driver.replayed)
            if any(a.settings.kind in ("delay", "gain") for a in margins.axes):
                report.linear, report.linear_notes = linear_delay_margins(margins)
            report.files = write_outputs(report, margins, files or FigureFiles())
    finally:
        if lock >= 0:
            release_lock(lock)
    report.wall_time_s = time.perf_counter() - start
    return report


# --------------------------------------------------------------------------- outputs
COLUMNS: tuple[str, ...] = ("controller", "axis", "unit", "p", "margin", "lower", "upper", "status", "flights",
                            "levels")


def _number(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.6g}"


def table_rows(results: Sequence[dict[str, Any]]) -> list[list[str]]:
    """The rows of the table of margins (:data:`COLUMNS`: margins.csv, summary.txt, the report page) from the
    searches as results.json holds them."""
    return [[r["controller"], r["axis"], r["unit"], f"{r['p']:g}", _number(r["margin"]), _number(r["interval"][0]),
             _number(r["interval"][1]), r["status"], str(r["flights"]), str(len(r["levels"]))] for r in results]


def _rows(report: MarginsReport) -> list[list[str]]:
    return table_rows([r.to_json() for r in report.results])


def _table(columns: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    widths = [max(len(x) for x in col) for col in zip(columns, *rows, strict=True)]

    def line(r: Sequence[str]) -> str:
        return "  ".join(x.rjust(w) for x, w in zip(r, widths, strict=True))

    return "\n".join([line(columns), "-" * (sum(widths) + 2 * (len(widths) - 1)), *(line(r) for r in rows)])


def summary_text(report: MarginsReport, margins: Margins) -> str:
    """The summary: a line on the method, the table of margins, the notes (out-of-range margins, violations)."""
    s = margins.settings
    ax = margins.axes[0]
    c = margins.search_settings(ax)
    head = (f"margins {s.name}: the intensity of each axis where the probability of a successful flight falls "
            f"below p ({s.duration:g} s flights at dt {s.dt:g} s"
            + ("" if s.plant == "euler" else f" on plant {s.plant}") + "; success: status ok"
            + "".join(f", {m} <= {b:g}" for m, b in margins.success.items())
            + f"); margin: the middle of the final bisection bracket; interval [lower, upper]: the highest level "
            f"certified to pass and the lowest certified to fail, {100 * s.confidence:.4g} % (each level's Wilson "
            f"interval at {100 * c.level_confidence:.4g} %, batches of {s.samples}, at most {s.max_samples} "
            f"flights per level); '-': unbounded")
    notes = []
    for r in report.results:
        o = r.outcome
        if o.status == "below range":
            notes.append(f"{r.controller} on {r.axis.name}: fails at the low end {r.axis.low:g} already; the margin "
                         "is below the range")
        elif o.status == "beyond range":
            notes.append(f"{r.controller} on {r.axis.name}: holds at the high end {r.axis.high:g}; the margin is "
                         "beyond the range")
        elif o.status == "budget spent":
            notes.append(f"{r.controller} on {r.axis.name}: stopped by margins.budget = {s.budget} flights")
        if not o.monotone:
            notes.append(f"{r.controller} on {r.axis.name}: a level certified to pass lies above one certified to "
                         "fail: the success probability does not fall monotonically along this axis")
    parts = [head, "", _table(COLUMNS, _rows(report))]
    if notes:
        parts += ["", *notes]
    parts += _linear_text(report)
    return "\n".join(parts) + "\n"


LINEAR_COLUMNS: tuple[str, ...] = ("controller", "delay axis", "simulated [s]", "interval [s]", "linear PM/wc [s]",
                                   "less dt/2 [s]", "loop", "PM [deg]", "wc [rad/s]", "stack [s]")


def _linear_text(report: MarginsReport) -> list[str]:
    """The linear delay margins beside the simulated ones of each delay axis (none without a delay axis)."""
    rows = []
    for r in report.results:
        lin = report.linear.get(r.controller)
        if r.axis.settings.kind != "delay" or lin is None:
            continue
        lo, hi = r.interval
        rows.append([r.controller, r.axis.name, _number(r.margin), f"[{_number(lo)}, {_number(hi)}]",
                     f"{lin.delay_margin_s:.4g}", f"{lin.with_hold_s:.4g}", lin.axis, f"{lin.phase_margin_deg:.1f}",
                     f"{lin.crossover:.4g}", _stack(lin, _delay(lin.stack_delay_margin_s))])
    gains = _linear_gain_text(report)
    if not rows and not report.linear_notes:
        return gains
    if not rows:
        return [*gains, "", *report.linear_notes]
    head = ("linear delay margins at hover (quadctl.analysis: the attitude loop broken at one input, PM / wc of the "
            "axis with the smallest; stack: the whole stack sampled at dt with all four inputs delayed, the largest "
            "stable delay) beside the simulated ones: the simulated delay acts on every input of the whole closed "
            "loop, with the outer loop, the saturation and the envelope, so a loop the linear analysis calls "
            "unstable may fly on in a bounded oscillation (docs/margins.md)")
    return ["", head, *([_table(LINEAR_COLUMNS, rows)] if rows else []), *report.linear_notes, *gains]


LINEAR_GAIN_COLUMNS: tuple[str, ...] = ("controller", "gain axis", "simulated [-]", "interval [-]",
                                        "linear GM [-]", "loop", "sampled GM [-]", "stack GM [-]")


def _gain(x: float | None) -> str:
    return "-" if x is None else ("inf" if math.isinf(x) else f"{x:.4g}")


def _delay(x: float | None) -> str:
    return "> 1" if x is None else f"{x:.4g}"


def _stack(lin: LinearDelayMargin, text: str) -> str:
    """A stack margin's cell: ``text``, "unstable" for a stack unstable at hover, "-" for none."""
    return {None: "-", False: "unstable"}.get(lin.stack_stable, text)


def _linear_gain_text(report: MarginsReport) -> list[str]:
    """The linear gain margins beside the simulated ones of each gain axis (none without a gain axis)."""
    rows = []
    for r in report.results:
        lin = report.linear.get(r.controller)
        if r.axis.settings.kind != "gain" or lin is None:
            continue
        lo, hi = r.interval
        rows.append([r.controller, r.axis.name, _number(r.margin), f"[{_number(lo)}, {_number(hi)}]",
                     _gain(lin.smallest_gain_margin), lin.gain_axis or "-", _gain(lin.sampled_gain_margin),
                     _stack(lin, _gain(lin.stack_gain_margin))])
    if not rows:
        return []
    head = ("linear gain margins at hover (quadctl.analysis: the attitude loop broken at one input, the smallest "
            "over the axes, of the continuous loop and of the loop sampled at dt; inf: no phase crossover; stack: "
            "the whole stack sampled at dt with all four inputs times k, the smallest k > 1 that destabilises it) "
            "beside the simulated ones: the gain axis multiplies all four inputs' effectiveness at once, after the "
            "saturation (a saturated loop's gain does not grow), along a flight's large-signal transient, and a "
            "flight fails at the envelope (docs/margins.md)")
    return ["", head, _table(LINEAR_GAIN_COLUMNS, rows)]


def results_json(report: MarginsReport, margins: Margins) -> dict[str, Any]:
    """Every number of the study as one JSON object: the settings, the axes, and per (controller, axis) search
    (``results``) its ``margin``, ``interval`` [lower, upper] (null: unbounded), ``bracket``, ``status``,
    ``flights``, ``monotone``, ``level_confidence`` and its ``levels`` (intensity, successes, trials, rate,
    Wilson interval, verdict, failure causes); with a delay or gain axis, ``linear_delay_margins`` per controller
    (:mod:`quadctl.margins.linear`) and ``linear_notes``, why a controller has none."""
    s = margins.settings
    return {"name": s.name, "confidence": s.confidence, "samples": s.samples, "max_samples": s.max_samples,
            "budget": s.budget, "success": margins.success, "controllers": list(s.controllers),
            "axes": [a.to_json() for a in margins.axes], "results": [r.to_json() for r in report.results],
            "linear_delay_margins": {c: m.to_json() for c, m in report.linear.items()},
            "linear_notes": list(report.linear_notes)}


def write_outputs(report: MarginsReport, margins: Margins, files: FigureFiles) -> list[Path]:
    """margins.csv, results.json, summary.txt, a profile figure per axis and the summary across axes
    (margins-summary): the files written. The figures are drawn from the results.json object, as the report
    page draws them (:func:`quadctl.margins.figures.margin_figures`)."""
    from quadctl.figures.render_matplotlib import save
    from quadctl.files import atomic_write_json, atomic_write_text
    from quadctl.margins.figures import margin_figures

    out = report.out
    csv = "\n".join([",".join(COLUMNS), *(",".join(r) for r in _rows(report))]) + "\n"
    results = results_json(report, margins)
    written = [atomic_write_text(out / "margins.csv", csv), atomic_write_json(out / "results.json", results),
               atomic_write_text(out / "summary.txt", summary_text(report, margins))]
    as_read = json.loads(written[1].read_text(encoding="utf-8"))  # what the report page reads back
    written += [save(figure, out / stem, files) for stem, figure in margin_figures(as_read).items()]
    return written


__all__ = [
    "COLUMNS",
    "FOREIGN",
    "LOG_NAME",
    "MANIFEST",
    "FlightLog",
    "MarginResult",
    "MarginsReport",
    "check_folder",
    "check_work",
    "results_json",
    "run_margins",
    "summary_text",
    "table_rows",
    "write_outputs",
]
