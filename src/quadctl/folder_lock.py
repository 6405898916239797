"""The lock of an output folder: one command at a time writes to a sweep's or a tuning's folder.

A command that writes results into ``OUT`` (``quadctl sweep``, ``quadctl tune``) takes
``OUT/.lock`` with ``flock`` and writes its owner record in it (command, pid, host, start
time), cleared when it releases the lock. The file is opened with ``O_NOFOLLOW``: a link
there is refused, and nothing is created outside the folder.

* A second command is refused at once, naming the owner.
* A record left by a killed command of this host is a stale lock, taken over with a note.
* A record left by a command of another host is refused (this host cannot tell whether it
  still runs) until the file is deleted.
* A child forked from the locking process (a local worker) closes its copy of the lock at
  once (``os.register_at_fork``), so a worker outliving a killed command cannot keep the
  folder locked.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import socket
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TextIO

from quadctl.errors import QuadctlError

#: The lock file's name inside its folder.
LOCK = ".lock"

#: Most bytes of a lock file read back (an owner record is about 100).
_LOCK_BYTES = 4096


class FolderError(QuadctlError):
    """An output folder cannot be used: another command's, not empty, locked, or damaged."""


def _this_owner(command: str) -> dict[str, Any]:
    """The owner record of this process: the command, pid, host, start time."""
    return {"command": command, "pid": os.getpid(), "host": socket.gethostname(),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}


def _read_owner(fd: int) -> dict[str, Any] | None:
    """The owner record in an open lock file, or None (empty, or not a record: never trusted further)."""
    try:
        data = json.loads(os.pread(fd, _LOCK_BYTES, 0).decode("utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    if not isinstance(data, dict) or not isinstance(data.get("pid"), int) or not isinstance(data.get("host"), str):
        return None
    command = data.get("command", "sweep")
    return {"command": command[:32] if isinstance(command, str) else "command", "pid": data["pid"],
            "host": data["host"][:64], "started": str(data.get("started", "?"))[:32]}


def _describe(owner: Mapping[str, Any] | None) -> str:
    if owner is None:
        return "a process that did not record itself"
    return f"process {owner['pid']} on {owner['host']} (started {owner['started']})"


def _alive(pid: int) -> bool:
    """Whether a process ``pid`` runs on this host."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return pid > 0
    return True


def _open_lock(path: Path, create: bool) -> int | None:
    """An fd of the lock file ``path`` (None if it is absent and not ``create``); never through a link."""
    flags = (os.O_RDWR | os.O_CREAT if create else os.O_RDONLY) | os.O_NOFOLLOW | os.O_CLOEXEC
    try:
        return os.open(path, flags, 0o644)
    except FileNotFoundError:
        if create:
            raise FolderError(f"{path}: cannot create the lock file (its folder vanished)") from None
        return None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise FolderError(f"{path}: a symbolic link where the folder's lock file should be; remove it "
                              "(quadctl never follows it)") from None
        raise FolderError(f"{path}: cannot open the lock file ({exc.strerror or exc})") from None


def _held(path: Path, fd: int) -> FolderError:
    owner = _read_owner(fd)
    command = owner["command"] if owner is not None else "sweep or tune"
    return FolderError(f"another {command} is writing to {path.parent}: {_describe(owner)} holds {path}")


def probe_lock(out: Path) -> None:
    """FolderError naming the owner if a command holds the lock of ``out`` now; creates and changes nothing."""
    path = Path(out) / LOCK
    fd = _open_lock(path, create=False)
    if fd is None:
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        fcntl.flock(fd, fcntl.LOCK_UN)
    except BlockingIOError:
        raise _held(path, fd) from None
    finally:
        os.close(fd)


def _stale(path: Path, previous: Mapping[str, Any] | None) -> str:
    """The note on taking over a lock last recorded by ``previous`` (its owner gone); FolderError if that
    owner was on another host (its liveness cannot be told from here)."""
    if previous is None or (previous["pid"] == os.getpid() and previous["host"] == socket.gethostname()):
        return ""
    if previous["host"] != socket.gethostname():
        raise FolderError(
            f"{path} was taken by {_describe(previous)} and not released; if that {previous['command']} no longer "
            f"runs, delete {path} and rerun"
        )
    state = "no longer running" if not _alive(previous["pid"]) else "not holding it (its pid was reused)"
    return f"took over the stale lock {path} of {_describe(previous)}, {state}"


#: The fds of the locks this process holds: a child forked from it (a local worker) closes its copies at
#: once, so that a worker outliving a killed command cannot keep the folder locked (flock belongs to the
#: open file, which the child shares; closing a copy never releases the parent's lock).
_HELD: set[int] = set()


def _close_inherited_locks() -> None:
    for fd in _HELD:
        with contextlib.suppress(OSError):
            os.close(fd)
    _HELD.clear()


os.register_at_fork(after_in_child=_close_inherited_locks)


def take_lock(out: Path, command: str = "sweep") -> tuple[int, str]:
    """Lock ``out`` for this process, running ``command`` (flock on ``out/.lock``, opened with O_NOFOLLOW),
    and record the owner.

    Returns the fd and a note ('' or that a stale lock was taken over). A
    lock held by a running command is refused naming it; a lock recorded by a
    process of another host and not released is refused too (delete it once
    sure that command no longer runs).
    """
    path = Path(out) / LOCK
    fd = _open_lock(path, create=True)
    assert fd is not None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        err = _held(path, fd)
        os.close(fd)
        raise err from None
    try:
        note = _stale(path, _read_owner(fd))
        record = json.dumps(_this_owner(command)).encode() + b"\n"
        os.ftruncate(fd, 0)
        os.pwrite(fd, record, 0)
    except OSError as exc:  # a full disk: the write names no file, the message does
        release_lock(fd, clear=False)
        raise FolderError(f"{path}: cannot record the lock's owner ({exc.strerror or exc})") from None
    except BaseException:
        release_lock(fd, clear=False)
        raise
    _HELD.add(fd)
    return fd, note


def release_lock(fd: int, clear: bool = True) -> None:
    """Release a lock of :func:`take_lock` (its owner record cleared first if ``clear``)."""
    if clear:
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
    _HELD.discard(fd)
    fcntl.flock(fd, fcntl.LOCK_UN)
    os.close(fd)


def open_locked(folder: Path, command: str, check: Callable[[], None], manifest: str, identity: Mapping[str, Any],
                stream: TextIO) -> int:
    """Create ``folder``, take its lock for ``command``, run ``check`` again under the lock (what another
    command wrote meanwhile) and write the ``manifest`` file (``identity``, JSON) if it has none; the lock's
    fd (released again if anything fails)."""
    from quadctl.files import atomic_write_json, make_folder

    make_folder(folder)
    fd, note = take_lock(folder, command=command)
    try:
        if note:
            stream.write(f"{command}: {note}\n")
        check()
        if not (folder / manifest).exists():
            atomic_write_json(folder / manifest, dict(identity))
    except BaseException:
        release_lock(fd)
        raise
    return fd


__all__ = ["LOCK", "FolderError", "open_locked", "probe_lock", "release_lock", "take_lock"]
