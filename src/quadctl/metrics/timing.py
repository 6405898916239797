"""Statistics of the attitude controller's compute time per call (Python-called controllers only).

The simulators time each call of a controller they call through Python
(:mod:`quadctl.sim.python_step`; a compiled step is not timed separately).
:func:`compute_time_stats` summarises the calls of a whole run and, apart,
those of its transient (the first ``transient_s`` seconds), where an
optimising controller works hardest: a median over a run that is mostly at
rest says nothing about the transient.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: The statistics reported for a set of per-call times, in ms.
STATISTICS: tuple[str, ...] = ("calls", "mean", "median", "p95", "p99", "max", "first")

#: Default length of the transient whose calls are summarised apart (s).
TRANSIENT_S = 0.3


def time_stats(times_s: np.ndarray) -> dict[str, float | int | None]:
    """Count, mean, median, p95, p99, max and first of per-call times (given in s, reported in ms)."""
    if times_s.size == 0:
        return {k: (0 if k == "calls" else None) for k in STATISTICS}
    ms = np.asarray(times_s, dtype=float) * 1e3
    return {
        "calls": int(ms.size),
        "mean": float(np.mean(ms)),
        "median": float(np.median(ms)),
        "p95": float(np.percentile(ms, 95)),
        "p99": float(np.percentile(ms, 99)),
        "max": float(np.max(ms)),
        "first": float(ms[0]),
    }


def compute_time_stats(times_s: np.ndarray, call_times: np.ndarray | None = None,
                       transient_s: float = TRANSIENT_S) -> dict[str, Any]:
    """Per-call compute times in ms over the whole run and over its transient.

    ``times_s`` the wall time of each call (s); ``call_times`` the simulated
    time of each call (s), needed for the transient split (else it is the
    whole run's). Returns {"run": stats, "transient": stats, "transient_s": ...}.
    """
    times_s = np.asarray(times_s, dtype=float)
    if call_times is None:
        transient = times_s
    else:
        transient = times_s[np.asarray(call_times, dtype=float)[: times_s.size] < transient_s]
    return {"run": time_stats(times_s), "transient": time_stats(transient), "transient_s": transient_s}


__all__ = ["STATISTICS", "TRANSIENT_S", "compute_time_stats", "time_stats"]
