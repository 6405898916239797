"""Reading the user's files and writing quadctl's, safely.

Reading (:func:`read_text`, :func:`read_toml`, :func:`read_json`): every
problem is one :class:`~quadctl.errors.ConfigError` naming the file and what
is wrong (missing, a folder, unreadable, not UTF-8, not valid TOML or JSON,
nested too deeply), never a traceback and never the file's content (a file
named by mistake may be anything).

Writing: an output folder is checked before any work starts
(:func:`check_output_folder`: it exists and is a folder, or can be created;
it is writable; no name in it is longer than the file system allows; a
subfolder quadctl makes in a folder of its own is not a link out of it,
:func:`check_inside`), and
every file is written atomically (:func:`atomic_write`): to a temporary file
created exclusively in the same folder (``O_EXCL | O_NOFOLLOW``), then
renamed over the target. A rename replaces a symbolic link, it never writes
through it, so a link planted in an output folder cannot make quadctl write
outside it, and a kill at any moment leaves the previous file or the new
one, never a partial one.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import stat
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from quadctl.errors import ConfigError, QuadctlError

#: Deepest nesting of tables or arrays a TOML or JSON file may have (quadctl's own files use 4).
MAX_NESTING = 64


class OutputError(QuadctlError):
    """An output location cannot be used: not a folder, not writable, a name too long, a disk error."""


def _reason(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def read_bytes(path: str | Path, what: str) -> bytes:
    """The bytes of the file ``path`` (``what``: 'vehicle file', ...); ConfigError if it cannot be read.

    Only a regular file (or a link to one) is read: a FIFO, a device or a socket is refused before
    anything is read from it (opened without blocking, then checked), so that a named pipe given as a
    config file cannot hang quadctl waiting for a writer.
    """
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except IsADirectoryError:
        raise ConfigError(f"{what} {p}: is a folder, not a file") from None
    except FileNotFoundError:
        raise ConfigError(f"{what} {p}: no such file") from None
    except OSError as exc:
        raise ConfigError(f"{what} {p}: cannot be read ({_reason(exc)})") from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        if stat.S_ISDIR(mode):
            raise ConfigError(f"{what} {p}: is a folder, not a file")
        raise ConfigError(f"{what} {p}: {_kind(mode)}, not a regular file; give a file")
    with os.fdopen(fd, "rb") as fh:
        try:
            return fh.read()
        except OSError as exc:
            raise ConfigError(f"{what} {p}: cannot be read ({_reason(exc)})") from None


def _kind(mode: int) -> str:
    """What a file that is not a regular file is: 'a named pipe (FIFO)', 'a device', 'a socket'."""
    if stat.S_ISFIFO(mode):
        return "a named pipe (FIFO)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "a special file"


def decode(data: bytes, path: str | Path, what: str) -> str:
    """``data`` as UTF-8 text (a UTF-8 byte-order mark is allowed); ConfigError otherwise."""
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise ConfigError(f"{what} {path}: UTF-16 text; save it as UTF-8")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise ConfigError(f"{what} {path}: not a UTF-8 text file") from None


def read_text(path: str | Path, what: str) -> str:
    """The UTF-8 text of the file ``path``; ConfigError if it cannot be read or is not text."""
    return decode(read_bytes(path, what), path, what)


def _depth(value: Any, limit: int) -> int:
    """Nesting depth of parsed TOML/JSON data, counted up to ``limit`` + 1 (iteratively)."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, (dict, list)):
            deepest = max(deepest, d)
            if deepest > limit:
                return deepest
            stack.extend((c, d + 1) for c in (v.values() if isinstance(v, dict) else v))
    return deepest


def _parse(loads: Callable[[str], Any], text: str, path: str | Path, what: str) -> Any:
    """``loads(text)``, with a nesting limit; ConfigError naming the file for what the parser refuses."""
    try:
        data = loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} {path}: not valid TOML: {exc}") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{what} {path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    except RecursionError:
        data = _TOO_DEEP
    if data is _TOO_DEEP or _depth(data, MAX_NESTING) > MAX_NESTING:
        raise ConfigError(f"{what} {path}: nested more than {MAX_NESTING} levels deep")
    return data


_TOO_DEEP = object()


def parse_toml(text: str, path: str | Path, what: str) -> dict[str, Any]:
    """Parse TOML text; ConfigError naming the file if it is not valid TOML or nested too deeply."""
    return _parse(tomllib.loads, text, path, what)


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """Read and parse a TOML file (see the module docstring for the errors)."""
    return parse_toml(read_text(path, what), path, what)


def read_json(path: str | Path, what: str) -> Any:
    """Read and parse a JSON file; ConfigError naming the file if it is not valid JSON or nested too deeply."""
    return _parse(json.loads, read_text(path, what), path, what)


def _name_max(folder: Path) -> int:
    try:
        return os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError):
        return 255


def check_output_folder(path: str | Path, option: str = "--out", inside: str | Path | None = None) -> Path:
    """Check that ``path`` can hold quadctl's files, creating nothing; the path.

    It must be an existing writable folder, or every missing part of it must
    be creatable: the nearest existing ancestor a writable folder, no part an
    existing file, no name longer than the file system allows. ``inside``: a
    folder of quadctl's (a sweep's, a paper study's) that ``path`` lies in;
    no existing part of ``path`` below it may be a link that leads out of it
    (:func:`check_inside`). OutputError (one line naming ``option`` and the
    path) otherwise.
    """
    p = Path(path).expanduser()
    if not str(path).strip():
        raise OutputError(f"{option}: an empty path; give a folder")
    if inside is not None:
        check_inside(p, inside, option)
    here = p if p.is_absolute() else Path.cwd() / p
    missing: list[str] = []
    while not os.path.lexists(here):
        missing.append(here.name)
        if here.parent == here:
            break
        here = here.parent
    if not here.is_dir():
        kind = "a file" if here.exists() else "a broken link"
        raise OutputError(f"{option} {p}: {here} is {kind}, not a folder")
    limit = _name_max(here)
    for name in missing:
        if len(name.encode()) > limit:
            raise OutputError(f"{option} {p}: the name {name[:24]}... is {len(name.encode())} bytes long; "
                              f"the file system allows {limit}")
    if not os.access(here, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {p}: {here} is not writable")
    return p


def check_inside(path: str | Path, folder: str | Path, option: str = "--out") -> None:
    """OutputError if an existing part of ``path`` below ``folder`` is a symbolic link leading out of ``folder``.

    quadctl writes a folder's files inside that folder only: a link planted where it makes a
    subfolder (a sweep's ``show/``, a paper study's ``table3/``) would have it write elsewhere. A link
    that stays inside ``folder`` is harmless and allowed; ``folder`` itself may be a link (the user
    named it). ``path`` must lie in ``folder`` (lexically).
    """
    root = Path(folder).expanduser().absolute()
    target = Path(path).expanduser().absolute()
    real_root = root.resolve()
    here = root
    for part in target.relative_to(root).parts:
        here = here / part
        if here.is_symlink() and not here.resolve().is_relative_to(real_root):
            raise OutputError(f"{option} {folder}: {here} is a symbolic link to {here.resolve()}, out of the folder; "
                              "quadctl writes inside its folder only (remove the link)")


def make_folder(path: Path, option: str = "--out") -> Path:
    """Create the output folder ``path`` (and its parents); OutputError if that fails."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{option} {path}: cannot create the folder ({_reason(exc)})") from None
    if path.is_symlink() and not path.is_dir():
        raise OutputError(f"{option} {path}: a link to something that is not a folder")
    return path


def _fsync(path: Path) -> None:
    """Flush the file or folder ``path`` to disk."""
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: str | Path, write: Callable[[Path], Any], durable: bool = False) -> Path:
    """Write the file ``path`` atomically with ``write(temporary_path)`` (see the module docstring).

    The folder must exist. OutputError if the file cannot be written (the
    temporary file is removed); a symbolic link at ``path`` is replaced, not
    followed. ``durable``: the file and then the folder's entry are flushed to
    disk before returning (a campaign's result parts: a power cut keeps them).
    """
    p = Path(path)
    tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o644)
        os.close(fd)
        write(tmp)
        if durable:
            _fsync(tmp)
        os.replace(tmp, p)
        if durable:
            _fsync(p.parent)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if exc.errno == errno.ENAMETOOLONG:
            raise OutputError(f"cannot write {p}: the name is too long for the file system") from None
        raise OutputError(f"cannot write {p} ({_reason(exc)})") from None
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return p


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write UTF-8 text to ``path`` atomically."""
    return atomic_write(path, lambda t: t.write_text(text, encoding="utf-8"))


def atomic_write_json(path: str | Path, data: Any, indent: int | None = 2) -> Path:
    """Write ``data`` as JSON to ``path`` atomically (NaN and infinities as null: strict JSON)."""
    return atomic_write_text(path, json.dumps(_strict(data), indent=indent) + "\n")


def _strict(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None (JSON has no NaN)."""
    if isinstance(value, float):
        return value if value == value and value not in (float("inf"), float("-inf")) else None
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(v) for v in value]
    return value


__all__ = [
    "MAX_NESTING",
    "OutputError",
    "atomic_write",
    "atomic_write_json",
    "atomic_write_text",
    "check_inside",
    "check_output_folder",
    "decode",
    "make_folder",
    "parse_toml",
    "read_bytes",
    "read_json",
    "read_text",
    "read_toml",
]
