"""Processes the tests start as a user would: in their own session, ended together; a real Dask cluster.

``dask_cluster`` starts a real ``dask scheduler`` and ``dask worker`` processes
on 127.0.0.1 (the ``dask`` command of the environment quadctl is installed in).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path


def start(cmd: list[str], env: dict[str, str], log: Path | None = None) -> subprocess.Popen[str]:
    """Start a process in its own session (so that it and its children can be ended together)."""
    if log is None:
        return subprocess.Popen(
            cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
        )
    with log.open("w") as sink:  # the child keeps its own copy of the file
        return subprocess.Popen(
            cmd, env=env, stdout=sink, stderr=subprocess.STDOUT, text=True, start_new_session=True
        )


def stop_group(p: subprocess.Popen[str], sig: int = signal.SIGKILL) -> None:
    """Send ``sig`` to a process we started and to whatever it started (its session), and reap it."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(p.pid, sig)
    p.wait(timeout=30)


def group_gone(pgid: int, timeout: float = 10.0) -> bool:
    """Whether every process of a session we started has exited, within ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.05)
    return False


@contextlib.contextmanager
def dask_cluster(folder: Path, env: dict[str, str], workers: int = 2) -> Iterator[str]:
    """A real ``dask scheduler`` and ``workers`` ``dask worker`` processes on 127.0.0.1; yields the address.

    Logs go to ``folder``; the workers run in ``folder`` (not in the test's working folder), so that
    they see plugin files only by absolute path, as workers on another machine would not at all.
    """
    dask = shutil.which("dask", path=os.path.dirname(sys.executable)) or shutil.which("dask")
    if dask is None:
        raise RuntimeError("the dask command is not installed (dask[distributed] is a dependency)")
    folder.mkdir(parents=True, exist_ok=True)
    sched_file = folder / "scheduler.json"
    procs: list[subprocess.Popen[str]] = []
    try:
        sched = [dask, *"scheduler --host 127.0.0.1 --port 0 --no-dashboard".split()]
        procs.append(start([*sched, "--scheduler-file", str(sched_file)], env, folder / "sched.log"))
        deadline = time.monotonic() + 60
        while not sched_file.exists():
            assert procs[0].poll() is None, (folder / "sched.log").read_text()
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.1)
        worker = [dask, *"worker --nworkers 1 --nthreads 1 --host 127.0.0.1 --no-dashboard".split()]
        for i in range(workers):
            procs.append(start([*worker, "--scheduler-file", str(sched_file)], env, folder / f"worker{i}.log"))
        address = json.loads(sched_file.read_text())["address"]
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(workers, timeout=90)
        yield address
    finally:
        for p in reversed(procs):  # workers first, then the scheduler
            try:
                stop_group(p, signal.SIGTERM)
            except subprocess.TimeoutExpired:
                stop_group(p)
