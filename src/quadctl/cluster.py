"""Tasks on a Dask cluster (a sweep's chunks, a tuning's candidates): the address, the connection, the loss.

* **The address** (``--scheduler``) is checked before anything starts
  (:func:`check_scheduler_address`): ``tcp://HOST:PORT``, ``tls://HOST:PORT``,
  ``HOST:PORT`` (tcp) with a port 1-65535, HOST a name, an IPv4 address or an
  IPv6 one in brackets; or ``inproc://...`` (a scheduler in the same
  process, for scripts and tests). Anything else is one line naming the value
  and the forms allowed, at once, instead of a time-out a minute later.
* **The connection** gives up after :func:`connect_timeout` seconds: the
  Dask config key ``quadctl.scheduler.connect-timeout`` if set (environment
  ``DASK_QUADCTL__SCHEDULER__CONNECT_TIMEOUT=30s``), else
  :data:`CONNECT_TIMEOUT` or Dask's own ``distributed.comm.timeouts.connect``
  if that is shorter.
* **Workers**: a scheduler without workers is waited for, with a line saying
  so, up to ``wait_workers`` seconds (``--wait-workers``, default
  :data:`WAIT_WORKERS`), then refused with a line saying how to wait longer.
  Every worker must run this quadctl version and import the engine.
* **A lost scheduler** (killed, its machine gone) ends the sweep: the chunks
  finished so far are on disk, :meth:`DaskCluster.lost` names the scheduler,
  and a rerun (on a cluster or locally) completes the sweep.
* **Security** (a cluster on a shared network): Dask's TLS settings come from
  its configuration (``distributed.comm.tls.*``, ``distributed.comm.require-encryption``),
  which :func:`load_dask_config` merges from a YAML file (``--dask-config``).
"""

from __future__ import annotations

import contextlib
import logging
import re
import time
import weakref
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, Self, TextIO

from quadctl import __version__
from quadctl.errors import ConfigError, QuadctlError
from quadctl.files import read_text

#: Seconds to wait for the scheduler to answer (unless the Dask config says otherwise).
CONNECT_TIMEOUT = 10.0
#: Seconds to wait for a first worker of a scheduler that has none (``--wait-workers``).
WAIT_WORKERS = 60.0
#: The address forms ``--scheduler`` takes, as the messages name them.
ADDRESS_FORMS = "tcp://HOST:PORT, tls://HOST:PORT or HOST:PORT with a port 1-65535 (or inproc://...)"

_HOST = re.compile(r"^(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_](?:[A-Za-z0-9_.-]*[A-Za-z0-9_])?)$")


def _refuse(address: str, why: str) -> ConfigError:
    shown = repr(address) if len(address) <= 80 else repr(address[:77]) + "..."
    return ConfigError(f"--scheduler {shown}: {why}; expected {ADDRESS_FORMS}")


def _split_address(text: str) -> tuple[str, str]:
    """(scheme, the rest) of an address; tcp when it names none."""
    scheme, sep, rest = text.partition("://")
    return (scheme, rest) if sep else ("tcp", text)


def check_scheduler_address(address: str) -> str:
    """``address`` if it is a Dask scheduler address of the forms above; ConfigError naming it otherwise."""
    text = address.strip()
    if not text:
        raise _refuse(address, "an empty address")
    scheme, rest = _split_address(text)
    if scheme == "inproc" and rest:
        return text
    if scheme not in ("tcp", "tls"):
        raise _refuse(address, f"{scheme}:// is not a protocol of a Dask scheduler")
    host, _, port = rest.rpartition(":")
    if not host:
        raise _refuse(address, "no port")
    if not (port.isdigit() and 1 <= int(port) <= 65535):
        raise _refuse(address, f"the port {port[:12]!r} is not a number from 1 to 65535")
    if not _HOST.match(host):
        raise _refuse(address, f"{host[:40]!r} is not a host name or address")
    return text


def connect_timeout() -> float:
    """Seconds to wait for the scheduler (see the module docstring)."""
    import dask.config
    from dask.utils import parse_timedelta

    own = dask.config.get("quadctl.scheduler.connect-timeout", None)
    if own is not None:
        return float(parse_timedelta(own, "s"))
    theirs = parse_timedelta(dask.config.get("distributed.comm.timeouts.connect", "30s"), "s")
    return min(CONNECT_TIMEOUT, float(theirs))


def load_dask_config(path: str | Path) -> dict[str, Any]:
    """Merge the YAML file ``path`` into Dask's configuration (TLS, time-outs, ...); its contents.

    ConfigError naming the file if it is not UTF-8 YAML holding a mapping.
    """
    import dask.config
    import yaml

    text = read_text(path, "Dask config file")
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"Dask config file {path}: not valid YAML{where}") from None
    except RecursionError:
        raise ConfigError(f"Dask config file {path}: nested too deeply") from None
    if not isinstance(data, dict):
        raise ConfigError(f"Dask config file {path}: expected a mapping of Dask settings, got a {type(data).__name__}")
    dask.config.update(dask.config.config, data, priority="new")
    return data


def _worker_info() -> tuple[str, str]:
    """On a Dask worker: its quadctl version, and why the engine cannot be imported ('' if it can)."""
    from quadctl.workers import engine_problem

    return __version__, engine_problem()


def _worker_problem(version: str, problem: str) -> str:
    """What is wrong with a worker of quadctl ``version`` whose engine import says ``problem`` ('' if nothing)."""
    if version != __version__:
        return f"has quadctl {version}, this is {__version__}"
    return f"cannot import the batched engine: {problem}" if problem else ""


#: Seconds between two counts of a cluster's worker threads (:meth:`DaskCluster.slots`).
SLOTS_REFRESH_S = 5.0


class DaskCluster:
    """Tasks on the workers of an existing Dask distributed cluster; each task carries ``plugins``.

    ``wait_workers``: seconds to wait for a first worker; notes (waiting) go to ``stream``.
    """

    inherits = False  # workers are other processes, on this machine or not

    def __init__(self, address: str, plugins: Sequence[Any] = (), wait_workers: float = WAIT_WORKERS,
                 stream: TextIO | None = None) -> None:
        self.address = check_scheduler_address(address)
        self.plugins = tuple(plugins)
        self.wait_workers = wait_workers
        self.stream = stream
        self.description = f"the Dask cluster at {address}"
        # The futures not yet released by the caller (cancelled if the sweep stops): a finished one the caller
        # has dropped is forgotten here too, so the scheduler can release its result.
        self._futures: weakref.WeakSet[Any] = weakref.WeakSet()
        self._shared: list[Any] = []
        self._slots = (0, -SLOTS_REFRESH_S)  # (threads, when counted)

    def _connect(self) -> Any:
        from distributed import Client

        timeout = connect_timeout()
        try:
            return Client(self.address, set_as_default=False, timeout=timeout)
        except Exception as exc:  # noqa: BLE001  (any failure to connect is the address's)
            reason = " ".join(str(exc).split())[:200] or type(exc).__name__
            raise QuadctlError(
                f"--scheduler {self.address}: cannot connect to the Dask scheduler within {timeout:g} s: {reason}"
            ) from None

    def _await_workers(self) -> None:
        if self._client.scheduler_info().get("workers"):
            return
        if self.stream is not None:
            self.stream.write(f"waiting up to {self.wait_workers:g} s for a worker to join the Dask scheduler at "
                              f"{self.address} (--wait-workers S waits longer)\n")
            self.stream.flush()
        try:
            self._client.wait_for_workers(1, timeout=self.wait_workers)
        except (TimeoutError, OSError):
            raise QuadctlError(
                f"--scheduler {self.address}: no worker joined the scheduler in {self.wait_workers:g} s; start "
                f"workers (dask worker {self.address}) or wait longer with --wait-workers S"
            ) from None

    def _check_workers(self) -> int:
        try:
            info = self._client.run(_worker_info)
        except Exception as exc:  # noqa: BLE001
            raise QuadctlError(f"--scheduler {self.address}: the workers cannot run quadctl: {exc}") from None
        for worker, (version, problem) in sorted(info.items()):
            bad = _worker_problem(version, problem)
            if bad:
                raise QuadctlError(f"--scheduler {self.address}: worker {worker} {bad}")
        return len(info)

    def __enter__(self) -> Self:
        # The client logs a lost scheduler as tracebacks on stderr; the sweep says it in one line (lost()).
        import distributed  # noqa: F401  (its import sets its loggers' levels from the Dask config)

        self._client_log = logging.getLogger("distributed.client")
        self._client_level = self._client_log.level
        self._client_log.setLevel(logging.CRITICAL)
        try:
            self._client = self._connect()
        except BaseException:
            self._client_log.setLevel(self._client_level)
            raise
        try:
            self._await_workers()
            n = self._check_workers()
        except BaseException:
            self.__exit__(None)
            raise
        self.description = f"the Dask cluster at {self.address} ({n} workers)"
        return self

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        """A distributed.Future of ``fn(*args)``, run after the plugins are imported."""
        from quadctl.workers import with_plugins

        fut = self._client.submit(with_plugins, self.plugins, fn, *args, pure=False)
        self._futures.add(fut)
        return fut

    def slots(self) -> int:
        """The threads of the scheduler's workers, counted again at most every :data:`SLOTS_REFRESH_S` s (workers
        join and leave); at least 1."""
        threads, when = self._slots
        now = time.monotonic()
        if now - when >= SLOTS_REFRESH_S and self._client.status == "running":
            with contextlib.suppress(Exception):  # a scheduler lost meanwhile: the sweep says so (lost())
                threads = sum(self._client.nthreads().values())
            self._slots = (threads, now)
        return max(1, threads)

    def share(self, value: Any) -> Any:
        """``value`` scattered to every worker once (a Dask future, which each task receives as ``value``)."""
        fut = self._client.scatter(value, broadcast=True, hash=False)
        self._shared.append(fut)
        return fut

    def as_completed(self, futures: Sequence[Any]) -> Iterator[Any]:
        """The futures as they finish."""
        from distributed import as_completed

        return iter(as_completed(futures, loop=self._client.loop))

    def lost(self) -> str:
        """'' while the scheduler is connected; else what happened, in a few words naming it."""
        if self._client.status == "running":
            return ""
        return f"lost the connection to the Dask scheduler at {self.address}"

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is not None and not self.lost():
            self._client.cancel(list(self._futures))
        self._futures = weakref.WeakSet()
        self._shared = []
        try:
            if not self.lost():
                self._client.close()
                return
            with contextlib.suppress(Exception):  # the scheduler is gone: do not wait for it long
                self._client.close(timeout=5)
        finally:
            self._client_log.setLevel(self._client_level)


__all__ = [
    "ADDRESS_FORMS",
    "CONNECT_TIMEOUT",
    "WAIT_WORKERS",
    "SLOTS_REFRESH_S",
    "DaskCluster",
    "check_scheduler_address",
    "connect_timeout",
    "load_dask_config",
]
