"""Running a campaign: chunks of runs on local worker processes or on a Dask cluster.

The runs still missing from the output folder (:func:`quadctl.campaign.resume.read_done`: one flag per
run, from the parts and their index) are planned as a stream of chunk descriptors
(:class:`quadctl.campaign.plan.Plan`): grouped by controller (so the batched engine can batch them) into
chunks of ``chunk_size`` runs (default :func:`default_chunk_size`), spread across controllers so slow
and fast ones alternate throughout the sweep. No run's spec is built here: each chunk is one task,
:func:`fly_chunk`, which builds its specs from the campaign (sent once per worker,
:meth:`quadctl.parallel.Backend.share`) and the descriptor, flies them into one Arrow table
(:func:`quadctl.campaign.chunk.chunk_table`: the batched engine's columns for a track campaign,
:func:`quadctl.campaign.attitude.attitude_rows` for an attitude one, :mod:`quadctl.campaign.kinds`)
and returns it. So the sweep's memory does not grow with its runs.

**Back-pressure.** At most ``max_in_flight`` chunks are submitted and not yet written (default
:data:`IN_FLIGHT_PER_SLOT` per worker thread, :meth:`~quadctl.parallel.Backend.slots`, counted again as a
cluster's workers join); the next chunk is planned and submitted when one finishes. This process (the
parent) writes the rows of each chunk as one Parquet part as soon as it completes
(:class:`~quadctl.campaign.storage.ResultStore`) and records it in the parts' index; workers never
write, so a worker that outlives a killed sweep cannot disturb the next one. A chunk's future is
dropped once written, so a Dask scheduler holds at most ``max_in_flight`` tasks and results.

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
import pickle
import re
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
import pyarrow.compute as pc

from quadctl import __version__
from quadctl.campaign.attitude import AttitudeSpec, CampaignSpec, attitude_loops_cached
from quadctl.campaign.chunk import chunk_table
from quadctl.campaign.config import Campaign
from quadctl.campaign.plan import COMPILED_CHUNK, PYTHON_CHUNK, Chunk, Plan, chunk_specs, default_chunk_size
from quadctl.campaign.resume import DoneRuns, PartIndex, read_done, table_ranges
from quadctl.campaign.runs import check_draws
from quadctl.campaign.storage import ResultStore, campaign_schema, chunk_to_part, make_manifest
from quadctl.cluster import WAIT_WORKERS
from quadctl.controllers.registry import plugins_for
from quadctl.errors import ConfigError, QuadctlError
from quadctl.files import check_output_folder
from quadctl.outcome import STATUS_OK
from quadctl.parallel import Backend, FutureQueue, backend_for, default_workers
from quadctl.plugins import Plugin, ensure_loaded
from quadctl.sim.spec import RunSpec
from quadctl.workers import check_engine

#: Default chunks in flight per worker thread (``max_in_flight``): one running, one queued behind it, so a worker
#: never waits for the parent to write and submit.
IN_FLIGHT_PER_SLOT = 2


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


#: On a worker: the campaign it was last sent, unpickled once, and its rows' schema.
_WORKER_CAMPAIGN: dict[bytes, tuple[Campaign, pa.Schema]] = {}


def _worker_campaign(blob: bytes) -> tuple[Campaign, pa.Schema]:
    got = _WORKER_CAMPAIGN.get(blob)
    if got is None:
        campaign = pickle.loads(blob)  # noqa: S301  (the parent's own pickle of the campaign)
        got = (campaign, campaign_schema(campaign))
        _WORKER_CAMPAIGN.clear()
        _WORKER_CAMPAIGN[blob] = got
    return got


def fly_chunk(campaign: bytes, chunk: Chunk) -> pa.Table:
    """The task of one chunk of a sweep, on a worker: the rows of the runs ``chunk`` of the pickled ``campaign``
    as one Arrow table of its schema (:func:`quadctl.campaign.chunk.chunk_table`, checked against the specs and
    cast to the schema by :func:`quadctl.campaign.storage.chunk_to_part`).

    The specs are built here (:func:`quadctl.campaign.plan.chunk_specs`); the campaign is unpickled once per
    worker (after the plugins its controllers need: the backend imports them first).
    """
    camp, schema = _worker_campaign(campaign)
    specs = chunk_specs(camp, chunk)
    return chunk_to_part(fly_specs(specs), specs, schema)


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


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

    def advance(self, controller: str, table: pa.Table, dt: float) -> None:
        """Count a finished chunk of ``controller`` (its table of rows, of flights at step ``dt``) and redraw if
        due."""
        c = controller
        n = table.num_rows
        self.done += n
        self.ran += n
        self.left[c] = self.left.get(c, n) - n
        t_end = table.column("t_end").to_numpy(zero_copy_only=False)
        self.steps += int(np.rint(t_end[np.isfinite(t_end)] / dt).sum())
        self.failed += n - int(pc.sum(pc.equal(table.column("status"), STATUS_OK)).as_py() or 0)
        walls = table.column("sim_wall_time_s").to_numpy(zero_copy_only=False)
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
    its wall time (s), the part of it spent compiling the engine (:func:`compile_phase`) and planning (reading
    what is on disk, checking the draws: :attr:`plan_time_s`); ``lost``: why the sweep stopped early when its Dask
    scheduler was lost ('' otherwise); the bound on chunks in flight (the last one, it follows a cluster's
    workers) and the most chunks that were ever in flight at once."""

    total: int
    previously_done: int
    ran: int = 0
    failed: int = 0
    errors: list[str] = field(default_factory=list)
    wall_time_s: float = 0.0
    compile_time_s: float = 0.0
    plan_time_s: float = 0.0
    where: str = ""
    lost: str = ""
    in_flight_limit: int = 0
    in_flight_max: int = 0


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


def _check_options(workers: int | None, scheduler: str | None, chunk_size: int | None,
                   max_in_flight: int | None) -> None:
    if workers is not None and scheduler is not None:
        raise QuadctlError("--workers is for local runs; with --scheduler the cluster's workers run the chunks")
    for name, value in (("--workers", workers), ("--chunk-size", chunk_size), ("--max-in-flight", max_in_flight)):
        if value is not None and value < 1:
            raise QuadctlError(f"{name} must be >= 1, got {value}")
    if scheduler is not None:
        from quadctl.cluster import check_scheduler_address

        check_scheduler_address(scheduler)


#: A URL's scheme, as in ``s3://bucket/x``.
_URL = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*://")


def check_local_folder(out: str | Path) -> None:
    """ConfigError if ``out`` is a URL: a sweep writes its folder with an atomic rename under a lock, on a local or
    mounted file system, not through fsspec."""
    if isinstance(out, str) and _URL.match(out):
        raise ConfigError(f"--out {out}: a URL; a sweep writes to a folder of this machine (a local disk or a mounted "
                          "shared file system), then copy the folder to an object store if needed")


def _check_draws(campaign: Campaign) -> None:
    try:
        check_draws(campaign)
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


def check_table(table: pa.Table, chunk: Chunk, campaign: str) -> None:
    """ValueError unless ``table`` holds exactly the runs of ``chunk`` of the campaign named ``campaign``."""
    for name, value in (("controller", chunk.controller), ("campaign", campaign)):
        if table.num_rows and not pc.all(pc.equal(table.column(name), value)).as_py():
            raise ValueError(f"the engine returned rows of another {name} than {value!r}")
    if table.num_rows != chunk.runs or sorted(table_ranges(table)) != sorted(chunk.index_ranges()):
        raise ValueError(f"the engine returned {table.num_rows} rows that are not the chunk's {chunk.runs} runs")


@dataclass
class _Sweep:
    """What the drain of a sweep writes to and reports on; ``chunks_left``: the chunks not finished yet."""

    campaign: Campaign
    store: ResultStore
    index: PartIndex
    report: SweepReport
    progress: Progress
    max_in_flight: int | None
    chunks_left: int

    def limit(self, backend: Backend) -> int:
        """The chunks that may be in flight now."""
        self.report.in_flight_limit = self.max_in_flight or IN_FLIGHT_PER_SLOT * backend.slots()
        return self.report.in_flight_limit

    def write(self, chunk: Chunk, table: pa.Table) -> None:
        """Check and write a finished chunk's rows as a part, record it in the index, count it."""
        check_table(table, chunk, self.campaign.name)
        self.index.add(self.store.write_table(table), chunk.index_ranges())
        failed = table.num_rows - int(pc.sum(pc.equal(table.column("status"), STATUS_OK)).as_py() or 0)
        self.report.ran += table.num_rows
        self.report.failed += failed
        self.progress.advance(chunk.controller, table, self.campaign.settings.dt)


def _finish(backend: Backend, fut: Any, pending: dict[Any, Chunk], sweep: _Sweep) -> bool:
    """Write the chunk of the finished ``fut`` (removed from ``pending``), or report why it failed; whether the
    sweep goes on (not if the local pool broke or the scheduler is lost)."""
    report = sweep.report
    chunk = pending.pop(fut)
    sweep.chunks_left -= 1
    try:
        table = fut.result()
    except BrokenProcessPool:
        report.errors.append(f"chunk {chunk.span()} and the {len(pending)} in flight with it: the local "
                             f"worker processes died ({_BROKEN_POOL_HINT})")
        return False
    except Exception as exc:  # noqa: BLE001  (a failed task must not stop the others)
        if _lost(backend, report, sweep.chunks_left + 1):
            return False
        report.errors.append(f"chunk {chunk.span()}: {type(exc).__name__}: {exc}")
        return True
    try:
        sweep.write(chunk, table)
    except ValueError as exc:  # rows that break the engine's contract are not stored
        report.errors.append(f"chunk {chunk.span()}: {exc}")
    return True


def _drain(backend: Backend, chunks: Iterator[Chunk], blob: Any, sweep: _Sweep) -> None:
    """Submit the chunks, at most :meth:`_Sweep.limit` in flight; write each one's rows as it finishes; a chunk
    that raises is reported, not written.

    A lost backend (the Dask scheduler gone) stops the sweep with ``report.lost`` set; what finished is kept.
    """
    report = sweep.report
    pending: dict[Any, Chunk] = {}
    finished = FutureQueue()
    planned = iter(chunks)

    def fill() -> None:
        limit = sweep.limit(backend)
        while len(pending) < limit:
            chunk = next(planned, None)
            if chunk is None:
                return
            fut = backend.submit(fly_chunk, blob, chunk)
            pending[fut] = chunk
            finished.add(fut)
            report.in_flight_max = max(report.in_flight_max, len(pending))

    while True:
        try:
            fill()
        except Exception:  # a scheduler lost while submitting (e.g. during the compile phase, before the first)
            if _lost(backend, report, sweep.chunks_left):
                break
            raise
        if not pending:
            break
        fut = finished.next(timeout=0.5)
        if fut is None:
            if _lost(backend, report, sweep.chunks_left):
                break
            continue
        if not _finish(backend, fut, pending, sweep):
            break
        del fut  # a Dask future released: the scheduler forgets its result
    sweep.progress.close()


def _open_store(campaign: Campaign, out: Path, stream: TextIO) -> tuple[ResultStore, DoneRuns]:
    """The result store of ``out`` checked for ``campaign`` (nothing written), and the runs on disk."""
    store = ResultStore(out, make_manifest(campaign))
    existing = store.check()
    if existing is not None and existing.get("quadctl_version") != __version__:
        stream.write(f"note: {out} was started by quadctl {existing.get('quadctl_version')}, this is {__version__}\n")
    check_engine()
    return store, (read_done(out, campaign, store.schema) if existing is not None else DoneRuns(campaign))


def _sweep(campaign: Campaign, store: ResultStore, backend: Backend, chunk_size: int | None,
           max_in_flight: int | None, report: SweepReport, stream: TextIO) -> None:
    """Within the locked store and the started backend: run the runs not on disk, write their parts."""
    stream.writelines(f"note: {note}\n" for note in store.notes)
    t0 = time.perf_counter()
    with PartIndex(store.out) as index:
        done = read_done(store.out, campaign, store.schema, index)  # again, now that the folder is locked
        plan = Plan(campaign, done, chunk_size)
        report.plan_time_s += time.perf_counter() - t0
        report.previously_done = report.total - plan.runs
        report.where = backend.description
        stream.write(
            f"sweep {campaign.name}: {report.total} runs, {report.previously_done} in {store.out} already, "
            f"{plan.runs} to run in {plan.chunk_count} chunks on {backend.description}\n"
        )
        progress = Progress(report.total, report.previously_done, plan.todo, stream)
        sweep = _Sweep(campaign, store, index, report, progress, max_in_flight, plan.chunk_count)
        _drain(backend, plan.chunks(), backend.share(pickle.dumps(campaign)), sweep)


def run_campaign(
    campaign: Campaign,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    chunk_size: int | None = None,
    max_in_flight: int | None = None,
    stream: TextIO | None = None,
    wait_workers: float = WAIT_WORKERS,
) -> SweepReport:
    """Run the runs of ``campaign`` not yet in ``out``; write each finished chunk at once.

    ``workers``: local worker processes (default: the usable CPUs; not with
    ``scheduler``); ``scheduler``: the address of a Dask scheduler
    (``tcp://host:port``, :mod:`quadctl.cluster`) to run on instead,
    waiting up to ``wait_workers`` s for a worker if it has none;
    ``chunk_size``: runs per task (default :func:`default_chunk_size`);
    ``max_in_flight``: chunks submitted and not yet written at any time (default
    :data:`IN_FLIGHT_PER_SLOT` per worker thread);
    progress goes to ``stream`` (default stderr). Everything that can be
    checked (the options, the draws, the output folder and its lock, the
    engine, the scheduler) is checked before anything is written. Raises
    :class:`QuadctlError` on bad input, ``KeyboardInterrupt`` on Ctrl-C or
    SIGTERM; a lost scheduler ends the sweep with ``report.lost`` set.
    """
    stream = sys.stderr if stream is None else stream
    _check_options(workers, scheduler, chunk_size, max_in_flight)
    check_local_folder(out)
    out = check_output_folder(out)
    start = time.perf_counter()
    _check_draws(campaign)
    store, done = _open_store(campaign, out, stream)
    plan = Plan(campaign, done, chunk_size)
    report = SweepReport(total=campaign.run_count, previously_done=campaign.run_count - plan.runs)
    if not plan.runs:
        stream.write(f"sweep {campaign.name}: all {report.total} runs are in {out} already\n")
        return report
    report.plan_time_s = time.perf_counter() - start
    plugins = plugins_for(campaign.settings.controllers)
    backend = backend_for(workers, scheduler, plugins, plan.chunk_count, wait_workers, stream)
    with _sigterm_as_interrupt(), backend:  # a Dask scheduler is connected to before the long compile
        report.compile_time_s = compile_phase(plan.probes(), stream, backend.inherits)
        with store:
            _sweep(campaign, store, backend, chunk_size, max_in_flight, report, stream)
    report.wall_time_s = time.perf_counter() - start
    return report


__all__ = [
    "COMPILED_CHUNK",
    "IN_FLIGHT_PER_SLOT",
    "PYTHON_CHUNK",
    "Progress",
    "SweepReport",
    "check_local_folder",
    "check_table",
    "compile_phase",
    "default_chunk_size",
    "default_workers",
    "fly_chunk",
    "fly_specs",
    "loops_cached",
    "run_campaign",
    "run_chunk",
]
