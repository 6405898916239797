"""The one place where numba compile options and on-disk caching are set for quadctl kernels.

Compiled kernels are cached on disk (numba's ``cache=True``), with one
difference from numba's default: numba reuses a cached kernel while the
source file of the function itself is unchanged, even if a function it calls
(and inlines) from another file has changed. quadctl's kernels inline the
model, the mixer and the saturation from other modules, so a cached kernel
is stamped here with a hash of every source file of the package (and of the
files of the functions bound by :func:`specialise`); any edit makes it stale.

A compile is a wait the user should hear of: numba's compile events (a kernel
not found in its disk cache) of quadctl's kernels that last more than a second
are said as one notice each (:mod:`quadctl.notices`), the outermost only.

A loop that takes another compiled function as an argument (a controller's
step) cannot be cached by numba. :func:`specialise` compiles a copy of such a
loop with the function bound as a global instead, which numba caches; the
simulators call it once per controller step function.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import os
import pickle
import threading
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

from numba import njit
from numba.core import event
from numba.core.dispatcher import Dispatcher

from quadctl.notices import wait

#: Compile options of every quadctl kernel: numpy's error model, so that a
#: division does not carry a zero check (a non-finite result is caught by the
#: simulators' divergence checks instead); ``nogil``, so that the batched
#: engine's threads fly runs in parallel. No fast-math: it would let LLVM
#: reorder arithmetic differently where a kernel is inlined, and every path
#: (single run, batch, Python-called controller) is meant to agree to the
#: last bit (measured: fast-math would save 10-25 % of a closed-loop flight).
OPTIONS: dict[str, Any] = {"error_model": "numpy", "nogil": True}

_PACKAGE = Path(__file__).resolve().parent


def source_stamp(root: Path) -> str:
    """SHA-256 over the relative paths and contents of every ``.py`` file under ``root``."""
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()


@functools.cache
def package_stamp() -> str:
    """:func:`source_stamp` of the quadctl package, computed once per process."""
    return source_stamp(_PACKAGE)


def _file_digest(path: str) -> str:
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def _py(func: Callable[..., Any]) -> Callable[..., Any]:
    """The Python function of a compiled function (itself when numba is disabled)."""
    return getattr(func, "py_func", func)


def _source_file(func: Callable[..., Any]) -> str | None:
    """The source file of a (compiled) function, or None if it has none on disk (an interactive session)."""
    try:
        path = inspect.getfile(_py(func))
    except TypeError:
        return None
    return path if os.path.isfile(path) else None


def _disk_cache(dispatcher: Any) -> Any:
    """numba's disk cache of a dispatcher: a private attribute, absent from numba's stubs (see :func:`_stamp`)."""
    return dispatcher._cache  # noqa: SLF001


def _stamp(dispatcher: Dispatcher, files: tuple[str, ...]) -> None:
    """Make ``dispatcher``'s disk cache stale when the package or one of ``files`` changes.

    numba keeps the stamp a cache index is checked against in its cache
    file object; tests/unit/test_compile.py checks that this attribute
    exists, so that a numba release that renames it fails the suite
    instead of silently reverting to numba's per-file stamp.
    """
    if not isinstance(dispatcher, Dispatcher):  # NUMBA_DISABLE_JIT=1: njit returned the plain function
        return
    cache_file = _disk_cache(dispatcher)._cache_file  # noqa: SLF001 (see the docstring)
    own = cache_file._source_stamp  # noqa: SLF001
    cache_file._source_stamp = (own, package_stamp(), tuple(_file_digest(f) for f in files))  # noqa: SLF001
    cache_file._load_index = _tolerant(cache_file._load_index)  # noqa: SLF001


#: What unpickling a cache index written by another version of quadctl can raise: a record type it names has
#: moved or gone (AttributeError, ImportError), or the file is cut short or garbled.
_STALE_INDEX_ERRORS = (AttributeError, ImportError, EOFError, IndexError, TypeError, ValueError,
                       pickle.UnpicklingError)


def _tolerant(load_index: Callable[[], dict[Any, Any]]) -> Callable[[], dict[Any, Any]]:
    """numba's loader of a cache index, reading an index it cannot unpickle as stale (empty) instead of raising.

    numba unpickles the whole index (its stamp and the signatures of its copies) before comparing the stamp, so
    an index written before one of quadctl's record types moved to another module fails to load with an
    AttributeError, however stale its stamp; read as stale, the kernel is compiled again and the index rewritten.
    """
    def load() -> dict[Any, Any]:
        try:
            return load_index()
        except _STALE_INDEX_ERRORS:
            return {}

    return load


def is_cached(dispatcher: Any) -> bool:
    """Whether ``dispatcher`` has a compiled copy in its disk cache that is valid for the current sources.

    False for a kernel that its first call will compile (after an install or
    an edit of the package or of a bound step's file); True without numba
    (``NUMBA_DISABLE_JIT=1``: nothing to compile). Reads numba's cache index
    only (a small file), compiles nothing.
    """
    if not isinstance(dispatcher, Dispatcher):
        return True
    if dispatcher.overloads:
        return True
    cache = _disk_cache(dispatcher)
    return bool(getattr(cache, "_cache_file", None) is not None and cache._cache_file._load_index())  # noqa: SLF001


class _CompileNotices(event.Listener):
    """Says each outermost compile of a quadctl kernel that lasts (numba's ``numba:compile`` event, fired only
    when the disk cache has no valid copy): what is compiled and about how long it takes.

    The notice waits :data:`NOTICE_AFTER_S` on a timer, so that the short compiles of every run (a
    kernel numba cannot cache, 0.1 s) say nothing.
    """

    def __init__(self) -> None:
        self.depth = 0
        self.timer: threading.Timer | None = None

    def on_start(self, ev: event.Event) -> None:
        """A compile starts: its notice is armed if it is not inside another one and compiles a quadctl kernel."""
        self.depth += 1
        func = getattr(ev.data.get("dispatcher"), "py_func", None)
        module = getattr(func, "__module__", "") or ""
        if self.depth == 1 and module.split(".")[0] == "quadctl":
            self.timer = threading.Timer(NOTICE_AFTER_S, wait, [
                f"compiling {_what(module, getattr(func, '__qualname__', ''))} with numba: a first use after an "
                "install, an edit of quadctl or a new controller step (cached on disk afterwards)"])
            self.timer.daemon = True
            self.timer.start()

    def on_end(self, ev: event.Event) -> None:  # noqa: ARG002  (numba's interface)
        """A compile ends: the notice of a short one is not said."""
        self.depth -= 1
        if self.depth == 0 and self.timer is not None:
            self.timer.cancel()
            self.timer = None


#: Seconds a compile lasts before it is said (:class:`_CompileNotices`).
NOTICE_AFTER_S = 1.0


def _what(module: str, qualname: str) -> str:
    """What a compile builds, for its notice: a loop of :func:`specialise` by its module and what it was
    specialised for (the controller step it binds, ``STEP``, or else every bound function), about 5-40 s;
    any other kernel by its name."""
    name, _, bound = qualname.partition("[")
    if not bound:
        return f"the kernel {module}.{name} (seconds)"
    return f"the loop {module}.{name} for {_FOR.get(qualname, bound.split(']')[0])} (about 5-40 s)"

event.register("numba:compile", _CompileNotices())


def kernel(func: Callable[..., Any]) -> Dispatcher:
    """Decorator for compiled kernels: :data:`OPTIONS`, cached on disk, stamped with the package's sources."""
    dispatcher = njit(cache=True, **OPTIONS)(func)
    _stamp(dispatcher, ())
    return dispatcher


def gil_kernel(func: Callable[..., Any]) -> Dispatcher:
    """:func:`kernel` that keeps the GIL: for a kernel that calls back into Python (numba's ``objmode``)."""
    dispatcher = njit(cache=True, **{**OPTIONS, "nogil": False})(func)
    _stamp(dispatcher, ())
    return dispatcher


#: Decorator for kernels that take other compiled functions as arguments
#: (the integrator; loops called through :func:`specialise`). numba does not
#: cache them on their own; they are compiled into, and cached with, the
#: kernels that call them. They are inlined by numba (``inline="always"``):
#: a function argument that reaches LLVM as a value is the run-time address
#: of its dispatcher, which makes the caller uncacheable; inlined, the call is
#: resolved at compile time. (It also measured 5-10 % faster in the batch.)
higher_order_kernel = njit(cache=False, inline="always", **OPTIONS)

_SPECIALISED: dict[tuple[Any, ...], Dispatcher] = {}
#: What each specialised copy (by its qualified name) was made for, as its compile notice says it.
_FOR: dict[str, str] = {}


def loaded(dispatcher: Any) -> bool:
    """Whether ``dispatcher`` has a compiled copy in this process (True without numba: nothing to load)."""
    return not isinstance(dispatcher, Dispatcher) or bool(dispatcher.overloads)

#: Longest binding label spelled out in a specialised copy's name (its disk-cache file is named after it).
_LABEL_CHARS = 96


def _binding_label(bindings: dict[str, Any]) -> str:
    """The label of a set of bindings in a specialised copy's name, unique per set of bound functions.

    ``NAME=module.function`` for each binding; when that is longer than :data:`_LABEL_CHARS` (a loop
    with a dozen stages bound), the functions' short names and a digest of the full label, so that
    the cache file's name stays within the file system's limit.
    """
    items = sorted(bindings.items())
    full = "__".join(f"{name}={_py(f).__module__}.{_py(f).__qualname__}" for name, f in items)
    if len(full) <= _LABEL_CHARS:
        return full
    digest = hashlib.sha256(full.encode()).hexdigest()[:16]
    return ",".join(_py(f).__name__ for _, f in items)[:_LABEL_CHARS] + f"-{digest}"


def specialise(template: Callable[..., Any], nogil: bool = True, inline: bool = False,
               **bindings: Callable[..., Any]) -> Dispatcher:
    """A compiled, disk-cached copy of the plain function ``template`` with global names bound.

    ``template`` refers to each name of ``bindings`` as a module global (a
    placeholder in its module); the copy sees the given compiled functions
    (dispatchers, or ``register_jitable`` functions) there instead, so numba
    compiles them in as direct calls and can cache the result. ``nogil``
    False compiles a copy that keeps the GIL (for a binding that calls back
    into Python); ``inline`` a copy that numba inlines where another compiled
    function calls it (a loop called once per vehicle of a fleet). One copy
    per (template, nogil, inline, bindings) per process; on disk it is keyed
    by the bound functions' qualified names (:func:`_binding_label`) and
    stamped with their source files, so a cached copy is never reused after a
    bound function's file changed, nor for another function of the same name
    in another file (the two would replace each other's entry). A binding
    without a source file on disk (defined interactively) gives an uncached
    copy.
    """
    key = (template, nogil, inline, tuple(sorted(bindings.items(), key=lambda kv: kv[0])))
    if key in _SPECIALISED:
        return _SPECIALISED[key]
    namespace = dict(template.__globals__)
    namespace.update(bindings)
    clone = types.FunctionType(template.__code__, namespace, template.__name__, template.__defaults__)
    clone.__qualname__ = (f"{template.__qualname__}[{_binding_label(bindings)}]" + ("" if nogil else "[gil]")
                          + ("[inline]" if inline else ""))
    clone.__module__ = template.__module__
    shown = {"STEP": bindings["STEP"]} if "STEP" in bindings else bindings
    _FOR[clone.__qualname__] = ", ".join(f"{_py(f).__module__}.{_py(f).__qualname__}" for f in shown.values())
    clone.__doc__ = template.__doc__
    files = tuple(_source_file(f) for f in bindings.values())
    options = {**OPTIONS, "nogil": nogil, **({"inline": "always"} if inline else {})}
    if all(files):
        dispatcher = njit(cache=True, **options)(clone)
        _stamp(dispatcher, files)  # type: ignore[arg-type]
    else:
        dispatcher = njit(cache=False, **options)(clone)
    _SPECIALISED[key] = dispatcher
    return dispatcher

