"""Where tasks run: local worker processes or the workers of a Dask cluster.

Shared by the campaign runner (a task is a chunk of runs,
:func:`quadctl.campaign.runner.run_chunk`) and the tuner (a task is one
candidate's batch of flights, :func:`quadctl.tuning.evaluate.evaluate_task`).
A backend is a context manager with ``submit(fn, *args)`` returning a future
and ``as_completed(futures)``; ``fn`` must be a module-level function (it is
pickled by reference).

* :class:`LocalPool`: a :class:`concurrent.futures.ProcessPoolExecutor` of
  ``workers`` processes started with the ``spawn`` method. Not ``fork``: the
  parent holds numba/LLVM and CasADi state and threads that a forked child
  must not inherit. ``spawn`` is also the one start method of every platform,
  and its cost (importing quadctl and loading the engine's compiled loops from
  the disk cache: about a second) is paid once per worker, not per task. Each
  worker limits the engine's threads to CPUs / workers, imports the plugins,
  ignores Ctrl-C (the parent's to handle) and exits when its parent dies.
* :class:`DaskCluster`: ``Client(address)``, one ``client.submit`` per task;
  the workers must run the same quadctl version and be able to import the
  engine (checked at connection); each task carries the plugins, which a
  worker imports before it runs the task.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import as_completed as futures_completed
from typing import Any, Protocol, Self

from quadctl import __version__
from quadctl.errors import QuadctlError
from quadctl.plugins import Plugin, ensure_loaded


def engine_problem() -> str:
    """Why the batched engine cannot be imported in this process ('' if it can)."""
    try:
        from quadctl.sim.batch import simulate_batch  # noqa: F401
    except ImportError as exc:
        return str(exc)
    return ""


def check_engine() -> None:
    """QuadctlError if the batched engine cannot be imported here."""
    problem = engine_problem()
    if problem:
        raise QuadctlError(f"the batched engine quadctl.sim.batch cannot be imported: {problem}")


def _worker_info() -> tuple[str, str]:
    """On a Dask worker: its quadctl version, and why the engine cannot be imported ('' if it can)."""
    return __version__, engine_problem()


def _init_worker(parent: int, threads: int, plugins: Sequence[Plugin]) -> None:
    """Initializer of local workers: Ctrl-C ignored, exit with the parent, ``threads`` engine threads, plugins."""
    from quadctl.sim.batch import set_threads

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    set_threads(threads)
    ensure_loaded(plugins)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="quadctl-parent-watch", daemon=True).start()


def with_plugins(plugins: Sequence[Plugin], fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)`` after importing ``plugins`` (once per process): the task a Dask worker runs."""
    ensure_loaded(plugins)
    return fn(*args)


def default_workers() -> int:
    """The CPUs this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class Backend(Protocol):
    """Where tasks run: a context manager that submits tasks and yields their futures as they finish."""

    description: str

    def __enter__(self) -> Self: ...

    def __exit__(self, exc_type: object, *exc: object) -> None: ...

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any: ...

    def as_completed(self, futures: Sequence[Any]) -> Iterator[Any]: ...


class LocalPool:
    """Tasks on ``workers`` spawned processes, which import ``plugins`` when they start."""

    def __init__(self, workers: int, plugins: Sequence[Plugin] = ()) -> None:
        self.workers = workers
        self.plugins = tuple(plugins)
        self.description = f"{workers} local worker process{'es' if workers != 1 else ''}"

    def __enter__(self) -> Self:
        self._before = set(multiprocessing.active_children())
        self._pool = ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_init_worker,
            initargs=(os.getpid(), max(1, default_workers() // self.workers), self.plugins),
        )
        return self

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        """A concurrent.futures.Future of ``fn(*args)``."""
        return self._pool.submit(fn, *args)

    def as_completed(self, futures: Sequence[Any]) -> Iterator[Any]:
        """The futures as they finish."""
        return futures_completed(futures)

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self._pool.shutdown(wait=True)
            return
        self._pool.shutdown(wait=False, cancel_futures=True)
        ours = set(multiprocessing.active_children()) - self._before
        for p in ours:
            p.terminate()
        for p in ours:
            p.join(timeout=5.0)


def _connect(address: str) -> Any:
    from distributed import Client

    try:
        return Client(address, set_as_default=False)  # timeout: distributed.comm.timeouts.connect
    except Exception as exc:  # noqa: BLE001  (any failure to connect is the address's)
        raise QuadctlError(f"--scheduler {address}: cannot connect to the Dask scheduler: {exc}") from None


def _check_workers(client: Any, address: str) -> int:
    """The number of workers, after checking that each runs this quadctl and can import the engine."""
    try:
        info = client.run(_worker_info)
    except Exception as exc:  # noqa: BLE001
        raise QuadctlError(f"--scheduler {address}: the workers cannot run quadctl: {exc}") from None
    for worker, (version, problem) in sorted(info.items()):
        if version != __version__:
            raise QuadctlError(f"--scheduler {address}: worker {worker} has quadctl {version}, this is {__version__}")
        if problem:
            raise QuadctlError(f"--scheduler {address}: worker {worker} cannot import the batched engine: {problem}")
    return len(info)


class DaskCluster:
    """Tasks on the workers of an existing Dask distributed cluster; each task carries ``plugins``."""

    def __init__(self, address: str, plugins: Sequence[Plugin] = ()) -> None:
        self.address = address
        self.plugins = tuple(plugins)
        self.description = f"the Dask cluster at {address}"
        self._futures: list[Any] = []

    def __enter__(self) -> Self:
        self._client = _connect(self.address)
        try:
            n = _check_workers(self._client, self.address)
        except QuadctlError:
            self._client.close()
            raise
        self.description = f"the Dask cluster at {self.address} ({n} workers)"
        return self

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        """A distributed.Future of ``fn(*args)``, run after the plugins are imported."""
        fut = self._client.submit(with_plugins, self.plugins, fn, *args, pure=False)
        self._futures.append(fut)
        return fut

    def as_completed(self, futures: Sequence[Any]) -> Iterator[Any]:
        """The futures as they finish."""
        from distributed import as_completed

        return iter(as_completed(futures, loop=self._client.loop))

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is not None:
            self._client.cancel(self._futures)
        self._futures = []
        self._client.close()


def backend_for(workers: int | None, scheduler: str | None, plugins: Sequence[Plugin], tasks: int) -> Backend:
    """The Dask cluster at ``scheduler``, or a pool of ``workers`` local processes (default: the CPUs,
    at most ``tasks``)."""
    if scheduler is not None:
        return DaskCluster(scheduler, plugins)
    return LocalPool(max(1, min(workers or default_workers(), tasks)), plugins)


__all__ = [
    "Backend",
    "DaskCluster",
    "LocalPool",
    "backend_for",
    "check_engine",
    "default_workers",
    "engine_problem",
    "with_plugins",
]
