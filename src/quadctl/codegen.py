"""CasADi functions compiled to C once per problem and cached on disk.

CasADi evaluates an SX function in its virtual machine at about 9 ns per
instruction; the same function generated as C (:class:`casadi.CodeGenerator`)
and compiled runs 5-20 times faster. CasADi's own ``jit`` option runs the C
compiler every time a function is built (3-6 s here); :func:`compiled`
instead keeps the shared library in a cache directory, keyed by what
determines it, and loads it with :func:`casadi.external` when it is there
(milliseconds).

Cache
    ``$QUADCTL_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/quadctl/casadi``,
    else ``~/.cache/quadctl/casadi``. A library is named
    ``NAME_KEY.so``, KEY the first 20 hex digits of a SHA-256 over what
    determines the functions, the compiler command and its flags and the
    machine type. What determines the functions is by default the generated C
    source (which names the CasADi version and spells out every constant), so
    a problem that changes in any way gets a new file and an edit of quadctl
    that leaves the functions alone keeps it. Generating the source costs
    about 25 ms per 10 000 instructions, so a caller may pass a cheaper
    ``fingerprint`` that determines the functions given quadctl's code (e.g.
    the serialised function they are derived from); the key then hashes the
    fingerprint, the CasADi version and quadctl's source stamp
    (:func:`quadctl._compile.package_stamp`: any edit of quadctl makes a new
    key, as with the numba caches), and the source is generated only to
    compile. A library is written
    under a temporary name and renamed into place, under a lock file when the
    platform has ``fcntl`` (two processes building the same problem compile
    it once). Nothing is ever deleted: remove the directory to reclaim it.
    A library keyed by its source serves any quadctl that generates the same
    functions; one keyed by a fingerprint (as the MPC's are) only the quadctl
    source it was built from.

Compiler
    ``$QUADCTL_CC`` if set (a command line, e.g. ``"clang"`` or ``"ccache
    gcc"``; empty or ``"none"``: do not compile), else ``cc`` or ``gcc`` on
    the PATH, with ``-Og`` and ``-ffp-contract=off``: no fused multiply-add
    and no reassociation, so that the compiled functions perform the virtual
    machine's operations in its order and return the same bits. Measured on
    the MPC's default functions (gcc 12, 23 000 lines of C): -Og compiles in
    2.8 s and runs them 3-4 times faster than -O0 (1.4 s); -O1 (4.0 s) and
    -O2 (5.9 s) gain at most 20 % more, about 1 us per solve.

Fallback
    With no compiler, a compiler that fails, a cache folder that cannot be
    used, or a library that does not load, :func:`compiled` returns the
    functions themselves (interpreted: the same results, slower) and says why
    and how to fix it, once per command (:func:`quadctl.notices.fallback`);
    a compile is said before it starts (:func:`quadctl.notices.wait`).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import platform
import shlex
import shutil
import subprocess
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path

import casadi as ca

from quadctl._compile import package_stamp
from quadctl.notices import fallback, wait

#: Flags of every compile (see the module docstring).
FLAGS: tuple[str, ...] = ("-Og", "-ffp-contract=off", "-fPIC", "-shared")

#: Seconds a compile may take before it counts as failed.
COMPILE_TIMEOUT_S = 600.0

try:
    import fcntl
except ImportError:  # pragma: no cover - not on POSIX
    fcntl = None  # type: ignore[assignment]


def cache_dir() -> Path:
    """The directory of the compiled libraries (see the module docstring)."""
    env = os.environ.get("QUADCTL_CACHE_DIR", "")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "quadctl" / "casadi"


def compiler() -> list[str] | None:
    """The compiler command line, or None if there is none (see the module docstring)."""
    env = os.environ.get("QUADCTL_CC")
    if env is not None:
        return None if env.strip() in ("", "none") else shlex.split(env)
    for name in ("cc", "gcc"):
        path = shutil.which(name)
        if path:
            return [path]
    return None


def compiled(
    name: str, functions: Sequence[ca.Function], fingerprint: str | None = None
) -> tuple[list[ca.Function], str]:
    """``functions`` compiled into one cached library ``name``, and how they were obtained.

    ``fingerprint``: a string that, with quadctl's code, determines
    ``functions`` (see the module docstring); None keys the library by the
    generated source. Returns the loaded functions (same names, inputs and
    outputs) and ``"compiled"`` (this call ran the compiler), ``"cached"``
    (loaded from the cache), or ``"interpreted: REASON"`` with ``functions``
    themselves.
    """
    cc = compiler()
    if cc is None:
        return _interpreted(functions, name, "no C compiler (QUADCTL_CC is 'none', or no cc or gcc on the PATH)",
                            "install a C compiler, or name one with QUADCTL_CC")
    source = None if fingerprint is not None else _source(name, functions)
    what = [source] if source is not None else [fingerprint, ca.__version__, package_stamp()]
    digest = hashlib.sha256()
    for part in (*what, shlex.join([*cc, *FLAGS]), platform.machine()):
        digest.update(str(part).encode())
        digest.update(b"\0")
    lib = cache_dir() / f"{name}_{digest.hexdigest()[:20]}.so"
    status = "cached"
    if not lib.exists():
        wait(f"compiling the CasADi functions {name} to C with {cc[0]} (the first use after an install or an edit; "
             f"3-13 s; cached in {lib.parent})")
        try:
            status = _build(source or _source(name, functions), cc, lib)
        except _CacheUnusable as err:
            return _interpreted(functions, name, f"the cache folder {lib.parent} cannot be used ({err})",
                                "set QUADCTL_CACHE_DIR to a writable folder")
        except (OSError, subprocess.SubprocessError) as err:
            return _interpreted(functions, name, f"compiling {lib.name} failed ({_first_line(err)})",
                                f"check the compiler {shlex.join(cc)} (QUADCTL_CC names another, 'none' none)")
    try:
        return [ca.external(f.name(), str(lib)) for f in functions], status
    except RuntimeError as err:
        return _interpreted(functions, name, f"loading {lib} failed ({_first_line(err)})",
                            "delete that file to have it compiled again")


class _CacheUnusable(Exception):
    """The cache folder cannot be created, written or locked (the OSError's reason as the message)."""


def _interpreted(functions: Sequence[ca.Function], name: str, why: str, fix: str) -> tuple[list[ca.Function], str]:
    """``functions`` themselves, interpreted, said once (:func:`quadctl.notices.fallback`) with why and the fix."""
    fallback(f"the CasADi functions {name} run interpreted, the same results 5-7 times slower: {why}; {fix}")
    return list(functions), f"interpreted: {why}"


def _source(name: str, functions: Sequence[ca.Function]) -> str:
    """The C source of ``functions`` in one file (CasADi's code generator)."""
    gen = ca.CodeGenerator(f"{name}.c")
    for f in functions:
        gen.add(f)
    return str(gen.dump())


def _build(source: str, cc: list[str], lib: Path) -> str:
    """Compile ``source`` into ``lib`` unless another process did meanwhile: "compiled" or "cached".

    _CacheUnusable if the cache folder cannot be made, locked or written in; OSError or SubprocessError if
    the compiler cannot be run or fails.
    """
    with contextlib.ExitStack() as stack:
        try:
            lib.parent.mkdir(parents=True, exist_ok=True)
            stack.enter_context(_locked(lib.with_suffix(".lock")))
            if lib.exists():
                return "cached"
            tmp = Path(stack.enter_context(tempfile.TemporaryDirectory(dir=lib.parent)))
            c_file = tmp / f"{lib.stem}.c"
            c_file.write_text(source)
        except OSError as err:
            raise _CacheUnusable(err.strerror or type(err).__name__) from None
        out = tmp / lib.name
        done = subprocess.run(
            [*cc, *FLAGS, str(c_file), "-o", str(out), "-lm"],
            capture_output=True, text=True, timeout=COMPILE_TIMEOUT_S, check=False,
        )
        if done.returncode != 0:
            raise subprocess.SubprocessError(f"{cc[0]} exited {done.returncode}: {done.stderr.strip()}")
        os.replace(out, lib)
    return "compiled"


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    """An exclusive lock on ``path`` (created) while the block runs; no lock without ``fcntl``."""
    if fcntl is None:  # pragma: no cover - not on POSIX
        yield
        return
    with open(path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


__all__ = ["FLAGS", "cache_dir", "compiled", "compiler"]
