"""Running a campaign: chunks of runs on local worker processes or on a Dask cluster.

The runs still missing from the output folder are grouped by controller
(so the batched engine can batch them) into chunks of ``chunk_size`` runs
(default :func:`default_chunk_size`), spread across controllers so slow and
fast ones alternate throughout the sweep. Each chunk is one task,
:func:`run_chunk`, which returns the chunk's rows as one Arrow table
(:func:`quadctl.campaign.chunk.chunk_table`: the batched engine's columns for the runs of a
track campaign, :func:`quadctl.campaign.attitude.attitude_rows` for an attitude
campaign's, :mod:`quadctl.campaign.kinds`).
This process (the parent) writes the rows of each chunk as one Parquet part
as soon as it completes (:class:`~quadctl.campaign.storage.ResultStore`);
workers never write, so a worker that outlives a killed sweep cannot
disturb the next one.

Where chunks run (:mod:`quadctl.parallel`, shared with ``quadctl tune``):

* **locally** (default): ``workers`` processes, forked from this one on
  Linux after it has loaded the compiled loops the runs need, else spawned
  (:class:`quadctl.parallel.LocalPool`: when each, what each worker does at
  start). A Dask LocalCluster would give the same results but adds a
  scheduler, ports and its own start-up for no gain on one machine.
* **on a Dask cluster** (``scheduler`` = its address): one task per chunk
  (:class:`quadctl.cluster.DaskCluster`: the address checked, waiting for workers, a lost
  scheduler); the workers must run the same quadctl version (checked at connection).

A run's result depends on its :class:`~quadctl.sim.spec.RunSpec` only,
so the rows are the same with any number of workers, any chunking, resumed
or on a cluster (only ``sim_wall_time_s`` differs).

Errors: a run that diverges is a row with ``status = "failed"``. A chunk
whose task raises (an engine bug, a lost worker) is not written and is
reported in :attr:`SweepReport.errors`; the sweep goes on with the others, and
a rerun retries it. Ctrl-C or SIGTERM stops the sweep (``KeyboardInterrupt``),
cancels the chunks not yet finished and stops the local workers; the parts
written so far stay.
"""

from __future__ import annotations

import contextlib
import dataclasses
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import pyarrow as pa

from quadctl import __version__
from quadctl.campaign.attitude import (
    AttitudeSpec,
    CampaignSpec,
    attitude_loops_cached,
    build_attitude_specs,
)
from quadctl.campaign.chunk import chunk_table, failures
from quadctl.campaign.config import Campaign
from quadctl.campaign.runs import build_run_specs
from quadctl.campaign.storage import ResultStore, make_manifest
from quadctl.cluster import WAIT_WORKERS
from quadctl.controllers.registry import plugins_for
from quadctl.errors import ConfigError, QuadctlError
from quadctl.files import check_output_folder
from quadctl.parallel import Backend, backend_for, default_workers
from quadctl.plugins import Plugin, ensure_loaded
from quadctl.sim.spec import RunSpec
from quadctl.workers import check_engine

#: Default chunk size of controllers with a compiled kernel (fast, batched by the engine).
COMPILED_CHUNK = 32
#: Default chunk size of controllers that run in Python (the MPC: about 0.6 s per 20 s flight).
PYTHON_CHUNK = 2


def default_chunk_size(controller: str) -> int:
    """Runs per chunk: :data:`COMPILED_CHUNK` for a compiled controller, else :data:`PYTHON_CHUNK`."""
    from quadctl.controllers import KernelController, controller_class

    return COMPILED_CHUNK if issubclass(controller_class(controller), KernelController) else PYTHON_CHUNK


def make_chunks(specs: Sequence[CampaignSpec], chunk_size: int | None = None) -> list[list[CampaignSpec]]:
    """Chunks of runs of one controller each, in the runs' order, interleaved across controllers.

    ``chunk_size`` None: :func:`default_chunk_size` of each controller. The
    chunks of each controller are spread evenly over the list (chunk i of n
    at position (i + 1/2) / n), so slow and fast controllers alternate
    throughout the sweep instead of the slow ones making a long tail.
    """
    if chunk_size is not None and chunk_size < 1:
        raise QuadctlError(f"chunk size must be >= 1, got {chunk_size}")
    groups: dict[str, list[CampaignSpec]] = {}
    for s in specs:
        groups.setdefault(s.controller, []).append(s)
    keyed = []
    for order, (name, runs) in enumerate(groups.items()):
        n = chunk_size or default_chunk_size(name)
        chunks = [runs[i : i + n] for i in range(0, len(runs), n)]
        keyed += [((i + 0.5) / len(chunks), order, c) for i, c in enumerate(chunks)]
    return [c for _, _, c in sorted(keyed, key=lambda k: k[:2])]


def fly_specs(specs: Sequence[CampaignSpec], threads: int | None = None) -> pa.Table:
    """The rows of ``specs`` (one campaign's, so of one kind) as one table (:func:`quadctl.campaign.chunk.chunk_table`:
    a track chunk's from the batched engine on ``threads`` threads, default
    :func:`quadctl.sim.batch.default_threads`)."""
    return chunk_table(specs, threads)


def run_chunk(specs: list[CampaignSpec], plugins: Sequence[Plugin] = ()) -> pa.Table:
    """The task of one chunk, on a worker: the rows of ``specs`` as one table (:func:`fly_specs`).

    ``plugins`` are imported first if this worker has not imported them yet
    (:func:`quadctl.plugins.ensure_loaded`): the controllers they register.
    """
    ensure_loaded(plugins)
    return fly_specs(specs)


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


def _floats(table: pa.Table, name: str) -> np.ndarray:
    """The column ``name`` of a chunk's table as floats (NaN where null)."""
    return np.asarray(table.column(name).to_numpy(zero_copy_only=False), dtype=float)


class Progress:
    """The progress line on a stream: runs done/total, runs/s, vehicle steps/s, failures, ETA.

    On a terminal the line is redrawn in place (at most 5 times a second); on
    a file or pipe one line is written every ``interval`` seconds and at the
    end. Rates count the runs of this sweep only, not those resumed from disk.
    The ETA weighs the runs left by the mean ``sim_wall_time_s`` of each
    controller so far (an MPC run costs tens of compiled ones), divided by
    the rate at which that work gets done.
    """

    def __init__(
        self, total: int, done: int, todo: dict[str, int], stream: TextIO, interval: float = 10.0
    ) -> None:
        self.total, self.done, self.stream = total, done, stream
        self.left = dict(todo)
        self.ran = self.steps = self.failed = 0
        self.work: dict[str, float] = {}
        self.runs: dict[str, int] = {}
        self.start = self._last = time.perf_counter()
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self.interval = 0.2 if self.tty else interval

    def eta(self, elapsed: float) -> float | None:
        """Seconds left, or None before the first chunk."""
        if not self.ran:
            return None
        done_work = sum(self.work.values())
        if done_work <= 0.0:
            return None
        per_run = {c: self.work[c] / self.runs[c] for c in self.runs}
        mean_all = done_work / self.ran  # for a controller with no chunk finished yet
        left_work = sum(n * per_run.get(c, mean_all) for c, n in self.left.items())
        return left_work / (done_work / elapsed)

    def line(self) -> str:
        """The current progress line."""
        elapsed = max(time.perf_counter() - self.start, 1e-9)
        eta = self.eta(elapsed)
        pct = 100.0 * self.done / self.total if self.total else 100.0
        return (
            f"  {self.done}/{self.total} runs ({pct:.0f} %)  {self.ran / elapsed:.1f} runs/s  "
            f"{self.steps / elapsed:.3g} steps/s  {self.failed} failed  elapsed {_clock(elapsed)}  "
            f"ETA {'-' if eta is None else _clock(eta)}"
        )

    def advance(self, chunk: Sequence[CampaignSpec], rows: pa.Table) -> None:
        """Count a finished chunk (its specs and its table of rows) and redraw if due."""
        c = chunk[0].controller
        n = len(chunk)
        self.done += n
        self.ran += n
        self.left[c] = self.left.get(c, n) - n
        t_end = _floats(rows, "t_end")
        finite = np.isfinite(t_end)
        self.steps += int(np.rint(t_end[finite] / np.array([s.dt for s in chunk])[finite]).sum())
        self.failed += failures(rows)
        walls = _floats(rows, "sim_wall_time_s")
        self.work[c] = self.work.get(c, 0.0) + (float(walls.sum()) if np.isfinite(walls).all() else float(n))
        self.runs[c] = self.runs.get(c, 0) + n
        now = time.perf_counter()
        if now - self._last >= self.interval:
            self._last = now
            self._write(self.line())

    def _write(self, text: str) -> None:
        if self.tty:
            self.stream.write("\r" + text + "\x1b[K")
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        """The final line."""
        self._write(self.line())
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


@dataclass
class SweepReport:
    """What a sweep did: runs in the campaign, already on disk, run now (and how many failed), errors,
    its wall time (s) and the part of it spent compiling the engine (:func:`compile_phase`); ``lost``:
    why the sweep stopped early when its Dask scheduler was lost ('' otherwise)."""

    total: int
    previously_done: int
    ran: int = 0
    failed: int = 0
    errors: list[str] = field(default_factory=list)
    wall_time_s: float = 0.0
    compile_time_s: float = 0.0
    where: str = ""
    lost: str = ""


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM raises KeyboardInterrupt like Ctrl-C (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: object) -> None:  # noqa: ARG001  (signal's handler interface)
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def loops_cached(controller: str, specs: Sequence[CampaignSpec]) -> bool:
    """Whether every loop the runs ``specs`` fly with ``controller`` is compiled and cached on disk: the track
    runs' (:func:`quadctl.sim.batch.loop_is_cached`) and the attitude runs' (:func:`attitude_loops_cached`)."""
    from quadctl.sim.batch import loop_is_cached

    track = [s for s in specs if isinstance(s, RunSpec)]
    attitude = [s for s in specs if isinstance(s, AttitudeSpec)]
    return (not track or loop_is_cached(controller, track)) and attitude_loops_cached(controller, attitude)


def _probe(spec: CampaignSpec, controller: str, config: dict[str, Any]) -> CampaignSpec:
    """A flight of 20 steps of ``spec``'s configuration with ``controller`` and ``config``: what loads or
    compiles its loop (an event window is dropped, it may lie beyond 20 steps)."""
    probe = dataclasses.replace(spec, controller=controller, controller_config=config, duration=20 * spec.dt)
    return dataclasses.replace(probe, event=None) if isinstance(probe, RunSpec) else probe


def compile_phase(todo: Sequence[CampaignSpec], stream: TextIO, load_all: bool = False) -> float:
    """Compile, in this process, the engine's loops the runs ``todo`` need and the disk cache lacks.

    After an install or an edit numba compiles each controller's loop on its
    first run (tens of seconds). Done here, before the workers start, it is a
    phase of its own on the progress stream (one line per controller), and
    local workers (and Dask workers on this machine) then load the cached
    loops instead of each compiling them again. Each loop is compiled by
    flying a few steps of a run of that controller, once per scenario (wind
    models have kernels of their own). ``load_all``: fly the cached loops
    too, which loads them into this process (for workers that inherit it,
    :attr:`quadctl.parallel.Backend.inherits`). Returns the time spent
    compiling (s); 0 when everything is cached.
    """
    firsts: dict[str, CampaignSpec] = {}
    scenarios: dict[str, CampaignSpec] = {}
    for spec in todo:
        firsts.setdefault(spec.controller, spec)
        scenarios.setdefault(spec.scenario, spec)
    cold = [c for c in firsts if not loops_cached(c, list(scenarios.values()))]
    if cold:
        stream.write(f"compiling the engine for {', '.join(cold)} (after an install or an edit; cached afterwards)\n")
        stream.flush()
    start = time.perf_counter()
    for name in firsts if load_all else cold:
        t0 = time.perf_counter()
        fly_specs([_probe(s, name, firsts[name].controller_config) for s in scenarios.values()], threads=1)
        if name in cold:
            stream.write(f"  {name}: {time.perf_counter() - t0:.1f} s\n")
            stream.flush()
    return time.perf_counter() - start if cold else 0.0


def _check_options(workers: int | None, scheduler: str | None, chunk_size: int | None) -> None:
    if workers is not None and scheduler is not None:
        raise QuadctlError("--workers is for local runs; with --scheduler the cluster's workers run the chunks")
    if workers is not None and workers < 1:
        raise QuadctlError(f"--workers must be >= 1, got {workers}")
    if chunk_size is not None and chunk_size < 1:
        raise QuadctlError(f"--chunk-size must be >= 1, got {chunk_size}")
    if scheduler is not None:
        from quadctl.cluster import check_scheduler_address

        check_scheduler_address(scheduler)


def _specs(campaign: Campaign) -> Sequence[CampaignSpec]:
    try:
        return build_attitude_specs(campaign) if campaign.kind == "attitude" else build_run_specs(campaign)
    except ConfigError as exc:  # a sampled plant that is not physical: the file's fault
        raise ConfigError(f"{campaign.path}: {exc}" if campaign.path else str(exc)) from None


#: What a broken local pool most often means.
_BROKEN_POOL_HINT = (
    "killed, out of memory, or, when the sweep is started from a Python script, the script's call is not "
    "under `if __name__ == \"__main__\":`; worker processes import the script when they start"
)


def _lost(backend: Backend, report: SweepReport, pending: int) -> bool:
    """Whether the backend is gone (a lost Dask scheduler): then say so in ``report.lost``."""
    lost = backend.lost()
    if lost:
        report.lost = f"{lost}; {pending} chunk(s) not finished"
    return bool(lost)


def _drain(backend: Backend, chunks: list[list[CampaignSpec]], store: ResultStore, report: SweepReport,
           progress: Progress) -> None:
    """Submit every chunk, write each one's rows as it finishes; a chunk that raises is reported, not written.

    A lost backend (the Dask scheduler gone) stops the sweep with ``report.lost`` set; what finished is kept.
    """
    try:
        pending = {backend.submit(run_chunk, c): c for c in chunks}
    except Exception:  # a scheduler lost before the chunks went out (e.g. during the compile phase)
        if _lost(backend, report, len(chunks)):
            return
        raise
    for fut in backend.as_completed(list(pending)):
        chunk = pending.pop(fut)
        span = f"{chunk[0].run_id} .. {chunk[-1].run_id} ({len(chunk)} runs)"
        try:
            rows = fut.result()
        except BrokenProcessPool:
            report.errors.append(
                f"chunk {span} and {len(pending)} more: the local worker processes died ({_BROKEN_POOL_HINT})"
            )
            break
        except Exception as exc:  # noqa: BLE001  (a failed task must not stop the others)
            if _lost(backend, report, len(pending) + 1):
                break
            report.errors.append(f"chunk {span}: {type(exc).__name__}: {exc}")
            continue
        try:
            store.write_part(rows, chunk)
        except ValueError as exc:  # rows that break the engine's contract are not stored
            report.errors.append(f"chunk {span}: {exc}")
            continue
        report.ran += len(chunk)
        report.failed += failures(rows)
        progress.advance(chunk, rows)
    progress.close()


def _open_store(campaign: Campaign, out: Path, stream: TextIO) -> tuple[ResultStore, set[str]]:
    """The result store of ``out`` checked for ``campaign`` (nothing written), and the run ids on disk."""
    store = ResultStore(out, make_manifest(campaign))
    existing = store.check()
    if existing is not None and existing.get("quadctl_version") != __version__:
        stream.write(f"note: {out} was started by quadctl {existing.get('quadctl_version')}, this is {__version__}\n")
    check_engine()
    return store, (store.completed() if existing is not None else set())


def _sweep(campaign: Campaign, specs: Sequence[CampaignSpec], store: ResultStore, backend: Backend,
           chunk_size: int | None, report: SweepReport, stream: TextIO) -> None:
    """Within the locked store and the started backend: run the runs not on disk, write their parts."""
    stream.writelines(f"note: {note}\n" for note in store.notes)
    done = store.completed()  # again, now that the folder is locked
    todo = [s for s in specs if s.run_id not in done]
    chunks = make_chunks(todo, chunk_size)
    report.previously_done = len(done)
    report.where = backend.description
    stream.write(
        f"sweep {campaign.name}: {len(specs)} runs, {len(done)} in {store.out} already, {len(todo)} to run "
        f"in {len(chunks)} chunks on {backend.description}\n"
    )
    todo_by_controller: dict[str, int] = {}
    for spec in todo:
        todo_by_controller[spec.controller] = todo_by_controller.get(spec.controller, 0) + 1
    _drain(backend, chunks, store, report, Progress(len(specs), len(done), todo_by_controller, stream))


def run_campaign(
    campaign: Campaign,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    chunk_size: int | None = None,
    stream: TextIO | None = None,
    wait_workers: float = WAIT_WORKERS,
) -> SweepReport:
    """Run the runs of ``campaign`` not yet in ``out``; write each finished chunk at once.

    ``workers``: local worker processes (default: the usable CPUs; not with
    ``scheduler``); ``scheduler``: the address of a Dask scheduler
    (``tcp://host:port``, :mod:`quadctl.cluster`) to run on instead,
    waiting up to ``wait_workers`` s for a worker if it has none;
    ``chunk_size``: runs per task (default :func:`default_chunk_size`);
    progress goes to ``stream`` (default stderr). Everything that can be
    checked (the options, the runs, the output folder and its lock, the
    engine, the scheduler) is checked before anything is written. Raises
    :class:`QuadctlError` on bad input, ``KeyboardInterrupt`` on Ctrl-C or
    SIGTERM; a lost scheduler ends the sweep with ``report.lost`` set.
    """
    stream = sys.stderr if stream is None else stream
    _check_options(workers, scheduler, chunk_size)
    out = check_output_folder(out)
    start = time.perf_counter()
    specs = _specs(campaign)
    store, on_disk = _open_store(campaign, out, stream)
    report = SweepReport(total=len(specs), previously_done=len(on_disk))
    todo = [s for s in specs if s.run_id not in on_disk]
    if not todo:
        stream.write(f"sweep {campaign.name}: all {len(specs)} runs are in {out} already\n")
        return report
    plugins = plugins_for(campaign.settings.controllers)
    backend = backend_for(workers, scheduler, plugins, len(make_chunks(todo, chunk_size)), wait_workers, stream)
    with _sigterm_as_interrupt(), backend:  # a Dask scheduler is connected to before the long compile
        report.compile_time_s = compile_phase(todo, stream, backend.inherits)
        with store:
            _sweep(campaign, specs, store, backend, chunk_size, report, stream)
    report.wall_time_s = time.perf_counter() - start
    return report


__all__ = [
    "COMPILED_CHUNK",
    "PYTHON_CHUNK",
    "Progress",
    "SweepReport",
    "default_chunk_size",
    "default_workers",
    "make_chunks",
    "run_campaign",
    "compile_phase",
    "fly_specs",
    "loops_cached",
    "run_chunk",
]
