"""What a worker process does around its tasks, local or on a Dask cluster: the engine, threads, plugins.

Shared by :mod:`quadctl.parallel` (local worker processes) and :mod:`quadctl.cluster` (Dask
workers), which both stand above it.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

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


def init_worker(parent: int, threads: int, plugins: Sequence[Plugin]) -> None:
    """Initializer of local workers: Ctrl-C ignored, exit with the parent, ``threads`` engine threads, plugins."""
    from quadctl.sim.batch import set_threads

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a forked child inherits the sweep's handler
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



__all__ = ["check_engine", "engine_problem", "init_worker", "with_plugins"]
