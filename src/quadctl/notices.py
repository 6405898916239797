"""Notices: one line for the user about a wait or a fallback, said through :mod:`logging`.

Two things make quadctl slower than its user expects, and each is said once, where it happens:

* a **first use compiles**: a numba kernel not yet in the disk cache (after an install or an
  edit of quadctl, or a controller plugin's step never flown before: :mod:`quadctl._compile`),
  or the MPC's CasADi functions compiled to C (:mod:`quadctl.codegen`);
* the MPC **falls back** to interpreted CasADi functions (no C compiler, a compiler that fails,
  a cache folder that cannot be used), the same results 5-7 times slower.

The library prints nothing itself: it logs on the logger ``quadctl`` (a wait at INFO, a
fallback at WARNING), which has a :class:`logging.NullHandler`, so a program using quadctl
sees them only if it configures logging. The ``quadctl`` command shows them on stderr as
``quadctl: note: ...`` (:func:`shown_on_stderr`), unless ``--quiet``.
"""

from __future__ import annotations

import contextlib
import logging
import sys
from collections.abc import Iterator

#: The logger of quadctl's notices.
LOGGER = logging.getLogger("quadctl")
LOGGER.addHandler(logging.NullHandler())

#: The fallbacks said in this process (each said once).
_SAID: set[str] = set()


def wait(message: str) -> None:
    """Say that the user waits for ``message`` (what, why, about how long): INFO."""
    LOGGER.info(message)


def fallback(message: str) -> None:
    """Say a fallback (what, why, how to fix it): WARNING, once per process for the same message."""
    if message not in _SAID:
        _SAID.add(message)
        LOGGER.warning(message)


class _Stderr(logging.Handler):
    """Each notice as one line on the current ``sys.stderr`` (read at each notice: tests replace it)."""

    def emit(self, record: logging.LogRecord) -> None:
        """Write ``quadctl: note: MESSAGE`` (its own line breaks folded)."""
        print("quadctl: note: " + " ".join(record.getMessage().split()), file=sys.stderr, flush=True)


@contextlib.contextmanager
def shown_on_stderr(quiet: bool = False) -> Iterator[None]:
    """While the block runs (one command), the notices go to stderr, one line each (none if ``quiet``); a
    fallback is said once per block."""
    _SAID.clear()
    if quiet:
        yield
        return
    handler, level = _Stderr(logging.INFO), LOGGER.level
    LOGGER.addHandler(handler)
    LOGGER.setLevel(logging.INFO)
    try:
        yield
    finally:
        LOGGER.removeHandler(handler)
        LOGGER.setLevel(level)


__all__ = ["LOGGER", "fallback", "shown_on_stderr", "wait"]
