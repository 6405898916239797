"""Exact statistics of values streamed in passes, in bounded memory: the sum, the order statistics, the extremes.

A summary of 1e7 rows cannot hold them (about 280 bytes a row once read as Arrow columns of text and
numbers), and a sketch would make its quantiles approximate. This module computes the same numbers
as the in-memory summary exactly, holding per population (the values of one metric over one group of
rows, such as a (scenario, controller) pair) a few counters, and reading the parts again for as many
passes as the order statistics need (three for continuous metrics, at most a few more otherwise):

* **counts, minimum, maximum and the mean.** The sum is exact: every finite float64 is an integer
  multiple of 2^-1126 (here :data:`SCALE`), so a population's values sum to an exact Python integer,
  whatever the order of the rows and the parts; the mean is that sum divided by the count, rounded
  once (Python's integer true division is correctly rounded). It can differ from NumPy's pairwise
  ``np.mean`` of the same values in the last bits, and never depends on how the rows fell into parts.
* **order statistics** (:class:`RankSelector`). Each value's float64 bits map to an unsigned key with
  the same order (:func:`float_keys`). A wanted rank is searched in a key interval, first the
  population's [minimum, maximum]: one pass counts the values of each interval in :data:`BINS` bins and
  narrows the interval to the bin that holds the rank; once an interval holds at most
  :data:`GATHER_LIMIT` values, the next pass gathers them and the rank is read from them sorted. The
  order statistics are those NumPy's sort gives (``-0.0`` before ``0.0``, where NumPy leaves their order
  open), and
  :func:`percentile` and :func:`median` interpolate between them with NumPy's formulas, so the
  quantiles equal ``np.percentile`` and ``np.median`` of the values to the last bit.
* **the extremes** (:class:`Extremes`): the :data:`EXTREMES` least and greatest values of each
  population, for the box plots' outliers and whiskers.

What a pass holds: per population its counters and at most :data:`BINS` counts for each interval still
searched, plus at most :data:`GATHER_BUDGET` gathered values in all. What it reads from a part: the
columns asked for, once per pass.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

#: Every finite float64 is an integer multiple of 2^-SCALE (the least subnormal is 2^-1074; 53 more bits
#: keep the mantissa's integer whole).
SCALE = 1126

#: Bins per key interval in a counting pass.
BINS = 1024

#: An interval holding at most this many values is gathered, not counted again.
GATHER_LIMIT = 1 << 16

#: At most this many values gathered in one pass, over every interval (8 bytes each).
GATHER_BUDGET = 1 << 22

#: How many of the least and of the greatest values :class:`Extremes` keeps per population.
EXTREMES = 200

_SIGN = np.uint64(1 << 63)


def float_keys(values: np.ndarray) -> np.ndarray:
    """Unsigned 64-bit keys of finite float64 ``values`` in the same order (``-0.0`` just before ``0.0``)."""
    bits = np.ascontiguousarray(values, dtype=np.float64).view(np.uint64)
    return np.where(bits & _SIGN, ~bits, bits | _SIGN)


def key_floats(keys: np.ndarray) -> np.ndarray:
    """The float64 values of keys made by :func:`float_keys`."""
    keys = np.asarray(keys, dtype=np.uint64)
    return np.where(keys & _SIGN, keys & ~_SIGN, ~keys).view(np.float64)


def exact_sums(values: np.ndarray, groups: np.ndarray, count: int) -> list[int]:
    """Per group ``0 .. count - 1``, the exact sum of the finite ``values`` of its rows, times 2^:data:`SCALE`.

    Each value is mantissa * 2^exponent (``np.frexp``); the mantissas, whole 53-bit integers, are split
    in halves summed per (group, exponent) in int64 (exact for fewer than 2^36 values a call), then
    shifted and added as Python integers.
    """
    out = [0] * count
    if values.size == 0:
        return out
    mantissa, exponent = np.frexp(values)
    whole = np.ldexp(mantissa, 53).astype(np.int64)
    shift = exponent.astype(np.int64) + (SCALE - 53)
    key = groups.astype(np.int64) * 4096 + shift
    order = np.argsort(key, kind="stable")
    key, whole = key[order], whole[order]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    high = np.add.reduceat(whole >> 26, starts)
    low = np.add.reduceat(whole & ((1 << 26) - 1), starts)
    for k, h, lo in zip(key[starts].tolist(), high.tolist(), low.tolist(), strict=True):
        out[k // 4096] += ((h << 26) + lo) << (k % 4096)
    return out


def exact_mean(total: int, count: int) -> float | None:
    """The mean of ``count`` values whose exact sum is ``total`` / 2^:data:`SCALE`, rounded once."""
    return total / (count << SCALE) if count else None


def percentile(order_statistic: Callable[[int], float], count: int, q: float) -> float:
    """``np.percentile(v, q)`` (its default linear method) of ``count`` values, from their order statistics
    (``order_statistic(k)``: the k-th least, from 0), with NumPy's formulas to the last bit."""
    virtual = (count - 1) * (np.float64(q) / 100.0)
    if virtual >= count - 1:
        return float(order_statistic(count - 1))
    previous = int(np.floor(virtual))
    a, b = np.float64(order_statistic(previous)), np.float64(order_statistic(previous + 1))
    gamma = virtual - np.float64(previous)
    diff = b - a
    return float(b - diff * (1 - gamma)) if gamma >= 0.5 else float(a + diff * gamma)


def median(order_statistic: Callable[[int], float], count: int) -> float:
    """``np.median`` of ``count`` values, from their order statistics: the middle one, or the two middle
    ones' mean as NumPy takes it ((a + b) / 2); NumPy's mean adds to 0.0, so a zero median is +0.0."""
    if count % 2:
        return float(np.float64(order_statistic(count // 2)) + 0.0)
    a, b = np.float64(order_statistic(count // 2 - 1)), np.float64(order_statistic(count // 2))
    return float((a + b) / 2.0 + 0.0)


def percentile_ranks(count: int, q: float) -> tuple[int, ...]:
    """The order statistics (ranks from 0) :func:`percentile` reads for ``count`` values."""
    virtual = (count - 1) * (np.float64(q) / 100.0)
    if virtual >= count - 1:
        return (count - 1,)
    previous = int(np.floor(virtual))
    return (previous, previous + 1)


def median_ranks(count: int) -> tuple[int, ...]:
    """The order statistics :func:`median` reads for ``count`` values."""
    return (count // 2,) if count % 2 else (count // 2 - 1, count // 2)


@dataclass
class _Search:
    """The search of one rank of one population: its key interval [low, high] and the values below it."""

    population: int
    rank: int
    low: int
    high: int
    below: int = 0
    inside: int = 0
    value: float | None = None


@dataclass
class _Job:
    """What one pass does for one (population, interval): count its values in bins, or gather them."""

    population: int
    low: int
    high: int
    gather: bool
    width: int = 1
    counts: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    gathered: list[np.ndarray] = field(default_factory=list)


class RankSelector:
    """Exact order statistics of populations whose values are streamed, in passes, as float keys.

    ``wanted``: population -> the ranks (from 0) wanted; ``inside``: each population's number of values;
    ``low``/``high``: each population's least and greatest key (:func:`float_keys`). Then, while
    :meth:`searching`, call :meth:`start_pass`, :meth:`feed` every value once (in any order, in any
    number of calls), and :meth:`end_pass`; :meth:`value` gives a rank's value.
    """

    def __init__(self, wanted: Mapping[int, Iterable[int]], inside: Mapping[int, int],
                 low: Mapping[int, int], high: Mapping[int, int]) -> None:
        self._searches: dict[tuple[int, int], _Search] = {}
        for p, ranks in wanted.items():
            for r in sorted(set(ranks)):
                if not 0 <= r < inside[p]:
                    raise ValueError(f"rank {r} of a population of {inside[p]} values")
                s = _Search(p, r, int(low[p]), int(high[p]), 0, int(inside[p]))
                if s.low == s.high:
                    s.value = float(key_floats(np.array([s.low], dtype=np.uint64))[0])
                self._searches[p, r] = s
        self._jobs: dict[int, list[_Job]] = {}
        self.passes = 0

    def searching(self) -> bool:
        """Whether some wanted rank is not known yet (another pass is needed)."""
        return any(s.value is None for s in self._searches.values())

    def start_pass(self) -> None:
        """Plan a pass: gather the smallest open intervals within :data:`GATHER_BUDGET`, count the others."""
        open_ = {(s.population, s.low, s.high): s.inside for s in self._searches.values() if s.value is None}
        budget = GATHER_BUDGET
        self._jobs = {}
        for (p, lo, hi), inside in sorted(open_.items(), key=lambda item: item[1]):
            gather = inside <= GATHER_LIMIT and inside <= budget
            budget -= inside if gather else 0
            job = _Job(p, lo, hi, gather)
            if not gather:
                job.width = (hi - lo) // BINS + 1
                job.counts = np.zeros(BINS, dtype=np.int64)
            self._jobs.setdefault(p, []).append(job)
        self.passes += 1

    def populations(self) -> set[int]:
        """The populations this pass reads."""
        return set(self._jobs)

    def feed(self, population: int, keys: np.ndarray) -> None:
        """Keys of values of ``population`` (uint64, :func:`float_keys`), each fed once per pass."""
        for job in self._jobs.get(population, ()):
            sel = keys[(keys >= np.uint64(job.low)) & (keys <= np.uint64(job.high))]
            if job.gather:
                job.gathered.append(sel)
            elif sel.size:
                job.counts += np.bincount(((sel - np.uint64(job.low)) // np.uint64(job.width)).astype(np.int64),
                                          minlength=BINS)

    def end_pass(self) -> None:
        """Narrow each open search to the bin holding its rank, or read its rank from the gathered values."""
        jobs = {(j.population, j.low, j.high): j for js in self._jobs.values() for j in js}
        for s in self._searches.values():
            if s.value is not None:
                continue
            job = jobs[s.population, s.low, s.high]
            k = s.rank - s.below
            if job.gather:
                keys = np.sort(np.concatenate(job.gathered)) if job.gathered else np.zeros(0, np.uint64)
                if keys.size != s.inside:
                    raise RuntimeError(f"a pass read {keys.size} values where the one before counted {s.inside}: "
                                       "the parts changed between passes")
                s.value = float(key_floats(keys[k:k + 1])[0])
                continue
            cumulative = np.cumsum(job.counts)
            b = int(np.searchsorted(cumulative, k, side="right"))
            if cumulative[-1] != s.inside:
                raise RuntimeError(f"a pass counted {int(cumulative[-1])} values where the one before counted "
                                   f"{s.inside}: the parts changed between passes")
            before = int(cumulative[b - 1]) if b else 0
            s.below += before
            s.inside = int(job.counts[b])
            s.low, s.high = s.low + b * job.width, min(s.low + (b + 1) * job.width - 1, s.high)
            if s.low == s.high:
                s.value = float(key_floats(np.array([s.low], dtype=np.uint64))[0])
        self._jobs = {}

    def value(self, population: int, rank: int) -> float:
        """The value of rank ``rank`` (from 0) of ``population``, once found."""
        v = self._searches[population, rank].value
        if v is None:
            raise RuntimeError(f"rank {rank} of population {population} is not found yet")
        return v


class Extremes:
    """The ``keep`` (default :data:`EXTREMES`) least and greatest values fed to each of ``count`` populations."""

    def __init__(self, count: int, keep: int | None = None) -> None:
        self.keep = EXTREMES if keep is None else keep
        self.least: list[np.ndarray] = [np.zeros(0)] * count
        self.greatest: list[np.ndarray] = [np.zeros(0)] * count

    def feed(self, population: int, values: np.ndarray) -> None:
        """Values of ``population`` (finite, float64)."""
        for side, sign in ((self.least, 1.0), (self.greatest, -1.0)):
            both = np.concatenate((side[population], values))
            if both.size > self.keep:
                both = np.partition(sign * both, self.keep - 1)[:self.keep] * sign
            side[population] = np.sort(both)


def segments(codes: np.ndarray) -> Iterable[tuple[int, np.ndarray]]:
    """(code, the rows holding it) for each code >= 0 of ``codes``, in code order."""
    rows = np.flatnonzero(codes >= 0)
    if rows.size == 0:
        return []
    order = rows[np.argsort(codes[rows], kind="stable")]
    sorted_codes = codes[order]
    starts = np.flatnonzero(np.r_[True, sorted_codes[1:] != sorted_codes[:-1]])
    ends = np.r_[starts[1:], order.size]
    return [(int(sorted_codes[a]), order[a:b]) for a, b in zip(starts, ends, strict=True)]


def wanted_ranks(counts: Sequence[int], rank_sets: Callable[[int], Iterable[int]]) -> dict[int, set[int]]:
    """Population -> the ranks ``rank_sets(count)`` of every population with values."""
    return {p: set(rank_sets(n)) for p, n in enumerate(counts) if n}


__all__ = [
    "BINS",
    "EXTREMES",
    "GATHER_BUDGET",
    "GATHER_LIMIT",
    "SCALE",
    "Extremes",
    "RankSelector",
    "exact_mean",
    "exact_sums",
    "float_keys",
    "key_floats",
    "median",
    "median_ranks",
    "percentile",
    "percentile_ranks",
    "segments",
    "wanted_ranks",
]
