"""Where tasks run: local worker processes or the workers of a Dask cluster.

Shared by the campaign runner (a task is a chunk of runs,
:func:`quadctl.campaign.runner.run_chunk`) and the tuner (a task is one
candidate's batch of flights, :func:`quadctl.tuning.evaluate.evaluate_task`).
A backend is a context manager with ``submit(fn, *args)`` returning a future
and ``as_completed(futures)``; ``fn`` must be a module-level function (it is
pickled by reference). For a stream of tasks with a bounded number in flight
(the sweep's chunks), a :class:`FutureQueue` collects the futures as they
finish, one at a time, while more are added (local and Dask futures alike); :meth:`Backend.slots` says
how many tasks run at once; :meth:`Backend.share` sends a value every task
needs (the campaign) once per worker on a cluster instead of with each task.

* :class:`LocalPool`: a :class:`concurrent.futures.ProcessPoolExecutor` of
  ``workers`` processes. On Linux they are forked from this process when it
  starts them (at the first task) with no thread but the main one: a child
  then inherits the imported quadctl and every compiled loop this process
  has loaded (the sweep and the tuner load the loops their runs need before
  the first task), so a worker starts in milliseconds instead of about two
  seconds of CPU. numba and CasADi keep no threads of their own and the
  engine's threads have all been joined by then, which is what makes the
  fork safe; with any other thread alive (an embedding application, a
  notebook), and on other platforms, the workers are started with
  ``spawn`` and import quadctl and load the loops themselves, once per
  worker. Each worker limits the engine's threads to CPUs / workers, imports
  the plugins, ignores Ctrl-C and SIGTERM's handler of the parent (the
  parent's to handle) and exits when its parent dies.
* :class:`InProcess`: the tasks one after the other in this process, when
  one worker is asked for and its start-up is not worth paying (``quadctl
  tune --workers 1``).
* :class:`quadctl.cluster.DaskCluster`: ``Client(address)``, one
  ``client.submit`` per task; the address is checked first, the workers must
  run the same quadctl version and be able to import the engine (checked at
  connection); each task carries the plugins, which a worker imports before
  it runs the task (:func:`quadctl.workers.with_plugins`).
"""

from __future__ import annotations

import multiprocessing
import os
import queue
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures import as_completed as futures_completed
from typing import Any, Protocol, Self, TextIO

from quadctl.plugins import Plugin
from quadctl.workers import init_worker


def default_workers() -> int:
    """The CPUs this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class FutureQueue:
    """Futures collected as they finish, each once: a :class:`concurrent.futures.Future` or a
    ``distributed.Future`` puts itself in a queue when it finishes (its done callback, which also fires for a
    future that fails or is cancelled)."""

    def __init__(self) -> None:
        self._done: queue.SimpleQueue[Any] = queue.SimpleQueue()

    def add(self, future: Any) -> None:
        """Watch ``future`` (one already finished is queued at once)."""
        future.add_done_callback(self._done.put)

    def next(self, timeout: float) -> Any | None:
        """The next finished future, or None after ``timeout`` s."""
        try:
            return self._done.get(timeout=timeout)
        except queue.Empty:
            return None


class Backend(Protocol):
    """Where tasks run: a context manager that submits tasks and yields their futures as they finish."""

    description: str

    def __enter__(self) -> Self: ...

    def __exit__(self, exc_type: object, *exc: object) -> None: ...

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        """Run ``fn(*args)`` as a task; its future."""

    def as_completed(self, futures: Sequence[Any]) -> Iterator[Any]:
        """The ``futures`` as they finish."""

    def lost(self) -> str:
        """Why tasks were lost (a worker or the scheduler gone), or '' if none were."""

    def slots(self) -> int:
        """How many tasks run at once (the workers' threads; may grow as a cluster's workers join)."""

    def share(self, value: Any) -> Any:
        """What to pass to tasks instead of ``value`` so that each worker receives it once at most (a task
        receives ``value`` itself)."""

    #: Whether the tasks see what this process has loaded before the first task (compiled loops):
    #: then loading them here first is not wasted.
    inherits: bool


#: Whether local workers are forked here when no other thread is alive (else always spawned).
_FORKS = sys.platform == "linux"


def _may_fork() -> bool:
    """Whether worker processes may be forked from this one now: on Linux, with no other thread alive."""
    return _FORKS and threading.active_count() == 1


class LocalPool:
    """Tasks on ``workers`` local processes, forked from this one where that is safe, else spawned."""

    def __init__(self, workers: int, plugins: Sequence[Plugin] = ()) -> None:
        self.workers = workers
        self.plugins = tuple(plugins)
        self.description = f"{workers} local worker process{'es' if workers != 1 else ''}"
        self.inherits = _FORKS
        self.start_method = ""  # "fork" or "spawn", once the workers are started
        self._pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> Self:
        self._before = set(multiprocessing.active_children())
        return self

    def _start(self) -> ProcessPoolExecutor:
        """The pool, started at the first task: forked if :func:`_may_fork` then, else spawned."""
        self.start_method = "fork" if _may_fork() else "spawn"
        # With fork the executor starts every worker at its first submit, before its own thread.
        return ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=multiprocessing.get_context(self.start_method),
            initializer=init_worker,
            initargs=(os.getpid(), max(1, default_workers() // self.workers), self.plugins),
        )

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        """A concurrent.futures.Future of ``fn(*args)``."""
        if self._pool is None:
            self._pool = self._start()
        return self._pool.submit(fn, *args)

    def as_completed(self, futures: Sequence[Any]) -> Iterator[Any]:
        """The futures as they finish."""
        return futures_completed(futures)

    def lost(self) -> str:
        """Local processes are never lost as a whole (a dead one breaks the pool): ''."""
        return ""

    def slots(self) -> int:
        """The worker processes."""
        return self.workers

    def share(self, value: Any) -> Any:
        """``value`` itself: pickled with each task (a campaign: about 3 KB, a few microseconds)."""
        return value

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if self._pool is None:
            return
        if exc_type is None:
            self._pool.shutdown(wait=True)
            return
        self._pool.shutdown(wait=False, cancel_futures=True)
        ours = set(multiprocessing.active_children()) - self._before
        for p in ours:
            p.terminate()
        for p in ours:
            p.join(timeout=5.0)


class InProcess:
    """Tasks run in this process, one after the other (``--workers 1``): no start-up cost."""

    description = "this process"
    inherits = True

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def submit(self, fn: Any, *args: Any) -> Future[Any]:
        """A finished future of ``fn(*args)``."""
        fut: Future[Any] = Future()
        try:
            fut.set_result(fn(*args))
        except Exception as exc:  # noqa: BLE001  (delivered through the future, as a worker's would be)
            fut.set_exception(exc)
        return fut

    def as_completed(self, futures: Sequence[Any]) -> Iterator[Any]:
        """The futures (all finished)."""
        return iter(futures)

    def lost(self) -> str:
        """This process is never lost: ''."""
        return ""

    def slots(self) -> int:
        """One."""
        return 1

    def share(self, value: Any) -> Any:
        """``value`` itself."""
        return value


def backend_for(workers: int | None, scheduler: str | None, plugins: Sequence[Plugin], tasks: int,
                wait_workers: float | None = None, stream: TextIO | None = None) -> Backend:
    """The Dask cluster at ``scheduler`` (waiting up to ``wait_workers`` s for a worker, notes to
    ``stream``; :class:`quadctl.cluster.DaskCluster`), or a pool of ``workers`` local processes
    (default: the CPUs, at most ``tasks``)."""
    if scheduler is not None:
        from quadctl.cluster import WAIT_WORKERS, DaskCluster  # dask only for a cluster

        return DaskCluster(scheduler, plugins, WAIT_WORKERS if wait_workers is None else wait_workers, stream)
    return LocalPool(max(1, min(workers or default_workers(), tasks)), plugins)


__all__ = [
    "Backend",
    "FutureQueue",
    "InProcess",
    "LocalPool",
    "backend_for",
    "default_workers",
]
