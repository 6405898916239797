"""The search for a margin along one axis: bisection on the intensity, Monte Carlo flights per level.

**Assumption.** The probability q(x) that a flight succeeds is non-increasing in the intensity x of
the axis (more wind, more delay, more torque never help). The margin at level p is then the
crossing x* = sup {x : q(x) >= p}, and any level can be classified as below it (q > p) or above it
(q < p) by flying it.

**The walk.** The levels are the points of a grid on [low, high] (indices 0..N:
:class:`Search`). A level is flown in batches of ``samples`` flights (samples 0, 1, ... of the
scenario's randomness: every level flies the same draws, common random numbers); after each batch
its Wilson interval (:mod:`quadctl.margins.stats`) gives its verdict: ``pass`` (the interval above
p), ``fail`` (below p), or ``unsure``, and an unsure level gets another batch until it is sure or
has ``max_samples`` flights, when it is decided by its rate (pass if s / n >= p). So flights are
spent where the interval straddles p, near the crossing. The walk:

1. both ends of the range; a failing ``low`` means the margin is below the range, a passing
   ``high`` that it is beyond it;
2. otherwise bisection of the bracket [a, b] (a passed, b failed) at its middle index, until b - a is
   at most ``stop`` grid steps (the tolerance);
3. the interval: from a downwards and from b upwards, by ``stop`` steps doubling each time, the first
   level shown to pass and the first shown to fail (each flown up to ``max_samples`` to show it).

A search ends early when its ``budget`` of flights is spent. The walk is a pure function of the
outcomes recorded so far (:meth:`Search.next` replays it from the start), so the same outcomes give
the same requests in the same order: a search resumed from a log of its outcomes (the runner's)
asks for exactly the flights it asked for the first time.

**The margin and its interval.** The estimate is the middle of the final bracket; the interval
runs from the highest level whose Wilson interval lies above p (shown to pass) to the lowest whose
interval lies below p (shown to fail). Under the assumption, x* lies between them unless one of
those two verdicts is wrong. A level's verdict is taken after each of its batches, up to
``max_samples / samples`` looks, each a chance to be wrong, so each level's interval is taken at the
confidence 1 - (1 - c) / looks (:attr:`SearchSettings.level_confidence`, a union bound over the
looks; c the interval's confidence). Only levels near the crossing are at risk, so the interval holds
x* with a probability near c: measured on synthetic searches with a known crossing
(tests/unit/test_margins_search.py), 98 to 100 in 100 at c = 0.95, where intervals at c for each look
hold it 88 to 91 times. A level shown to pass above one shown to fail contradicts the assumption and
is reported (:attr:`SearchOutcome.monotone` False).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from quadctl.margins.stats import FAIL, PASS, UNSURE, verdict, wilson

#: The states a search ends in.
BRACKETED = "bracketed"
BELOW_RANGE = "below range"
BEYOND_RANGE = "beyond range"
BUDGET_SPENT = "budget spent"
STATUSES: tuple[str, ...] = (BRACKETED, BELOW_RANGE, BEYOND_RANGE, BUDGET_SPENT)


@dataclass(frozen=True)
class SearchSettings:
    """How a search samples: the success level ``p`` and the confidence of the Wilson intervals, the flights
    of a batch, the most flights of a level, and the most flights of the whole search."""

    p: float = 0.9
    confidence: float = 0.95
    samples: int = 12
    max_samples: int = 96
    budget: int = 1000

    def __post_init__(self) -> None:
        if not (0.0 < self.p < 1.0 and 0.0 < self.confidence < 1.0):
            raise ValueError(f"p and confidence must be in (0, 1), got {self.p!r}, {self.confidence!r}")
        if not 1 <= self.samples <= self.max_samples or self.budget < 1:
            raise ValueError(f"need 1 <= samples <= max_samples and budget >= 1, got {self!r}")

    @property
    def looks(self) -> int:
        """The most times a level's verdict is taken: once per batch, up to ``max_samples`` flights."""
        return -(-self.max_samples // self.samples)

    @property
    def level_confidence(self) -> float:
        """The confidence of each level's Wilson interval: 1 - (1 - confidence) / :attr:`looks`, so that a level
        looked at after each batch is certified wrongly with a probability of at most about 1 - confidence
        (a union bound over its looks)."""
        return 1.0 - (1.0 - self.confidence) / self.looks


@dataclass(frozen=True)
class Request:
    """Flights a search asks for: samples ``first`` .. ``first + count - 1`` at grid level ``index``."""

    index: int
    first: int
    count: int


@dataclass(frozen=True)
class LevelTally:
    """A flown level: its grid index, successes and flights, Wilson interval and verdict."""

    index: int
    successes: int
    trials: int
    interval: tuple[float, float]
    verdict: str

    @property
    def rate(self) -> float:
        """The success rate s / n."""
        return self.successes / self.trials


@dataclass(frozen=True)
class SearchOutcome:
    """Where a search ended.

    ``status`` one of :data:`STATUSES`; ``bracket`` the final (passed, failed) grid indices of the bisection
    (None when the margin is outside the range); ``lower`` the highest level certified to pass below
    ``upper``, the lowest certified to fail (None: no such level); ``levels`` every flown level in grid
    order; ``monotone`` False when a level certified to pass lies above one certified to fail.
    """

    status: str
    bracket: tuple[int, int] | None
    lower: int | None
    upper: int | None
    levels: tuple[LevelTally, ...]
    flights: int
    monotone: bool

    @property
    def estimate(self) -> float | None:
        """The margin's estimate as a (fractional) grid index: the middle of the final bracket."""
        return None if self.bracket is None else 0.5 * (self.bracket[0] + self.bracket[1])


class _Spent(Exception):  # noqa: N818  (control flow inside the walk, never raised out of it)
    """The budget is spent before the walk could go on."""


@dataclass
class Search:
    """One search on the grid 0..``steps``, ending at a bracket of at most ``stop`` steps (module docstring).

    Feed it: ``request = search.next()`` (None when it is done), fly the request, then
    ``search.record(request, outcomes)`` with one bool per flight (True: a success).
    """

    steps: int
    stop: int
    settings: SearchSettings = field(default_factory=SearchSettings)
    outcomes: dict[int, list[bool]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.steps < 1 or self.stop < 1:
            raise ValueError(f"need steps >= 1 and stop >= 1, got {self.steps}, {self.stop}")

    @property
    def flights(self) -> int:
        """Flights recorded so far."""
        return sum(len(v) for v in self.outcomes.values())

    def record(self, request: Request, outcomes: Sequence[bool]) -> None:
        """Record the outcomes of ``request`` (one per flight, in sample order)."""
        have = self.outcomes.setdefault(request.index, [])
        if request.first != len(have) or len(outcomes) != request.count:
            raise ValueError(f"outcomes of {request} do not follow the {len(have)} flights recorded at that level")
        have.extend(bool(o) for o in outcomes)

    def _settle(self, index: int) -> Request | str:
        """The next request of a level, or its decision (PASS or FAIL)."""
        s = self.settings
        flown = self.outcomes.get(index, [])
        n, k = len(flown), sum(flown)
        v = verdict(k, n, s.p, s.level_confidence) if n else UNSURE
        if v != UNSURE:
            return v
        if n < s.max_samples:
            count = min(s.samples, s.max_samples - n, s.budget - self.flights)
            if count <= 0:
                raise _Spent
            return Request(index, n, count)
        return PASS if k >= s.p * n else FAIL

    def _certify(self, index: int) -> Request | str:
        """The next request of a level that is to be certified (sampled until sure, or ``max_samples``), or its
        verdict then (PASS, FAIL or UNSURE)."""
        s = self.settings
        flown = self.outcomes.get(index, [])
        n, k = len(flown), sum(flown)
        v = verdict(k, n, s.p, s.level_confidence) if n else UNSURE
        if v != UNSURE or n >= s.max_samples:
            return v
        count = min(s.samples, s.max_samples - n, s.budget - self.flights)
        if count <= 0:
            raise _Spent
        return Request(index, n, count)

    def _bound(self, start: int, step: int, want: str) -> Request | None:
        """Phase 2: from ``start`` outward by ``step`` grid steps (doubling), the first level certified ``want``;
        the next request on the way, or None once found or at the end of the range."""
        j, d = start, self.stop
        while True:
            v = self._certify(j)
            if isinstance(v, Request):
                return v
            end = 0 if step < 0 else self.steps
            if v == want or j == end:
                return None
            j = max(0, start - d) if step < 0 else min(self.steps, start + d)
            d *= 2

    def _walk(self) -> tuple[Request | None, str, tuple[int, int] | None]:
        """(the next request or None, the status, the bracket) from the outcomes so far."""
        a, b = 0, self.steps
        ends = False  # both ends decided, the bisection under way
        try:
            for end in (a, b):
                settled = self._settle(end)
                if isinstance(settled, Request):
                    return settled, BUDGET_SPENT, None
            low, high = self._settle(a), self._settle(b)
            if low == FAIL:
                return None, BELOW_RANGE, None
            if high == PASS:
                return None, BEYOND_RANGE, None
            ends = True
            while b - a > self.stop:
                m = (a + b) // 2
                mid = self._settle(m)
                if isinstance(mid, Request):
                    return mid, BUDGET_SPENT, (a, b)
                a, b = (m, b) if mid == PASS else (a, m)
        except _Spent:
            return None, BUDGET_SPENT, (a, b) if ends else None
        try:  # phase 2: certified levels as close to the bracket as the samples allow, below and above it
            request = self._bound(a, -1, PASS) or self._bound(b, +1, FAIL)
        except _Spent:
            request = None
        return request, BRACKETED, (a, b)

    def next(self) -> Request | None:
        """The flights to fly next, or None when the search is done."""
        return self._walk()[0]

    def outcome(self) -> SearchOutcome:
        """Where the search stands (its result once :meth:`next` is None)."""
        s = self.settings
        _, status, bracket = self._walk()
        c = s.level_confidence
        levels = tuple(LevelTally(j, sum(v), len(v), wilson(sum(v), len(v), c), verdict(sum(v), len(v), s.p, c))
                       for j, v in sorted(self.outcomes.items()) if v)
        fails = [t.index for t in levels if t.verdict == FAIL]
        upper = min(fails) if fails else None
        passes = [t.index for t in levels if t.verdict == PASS]
        lower = max((j for j in passes if upper is None or j < upper), default=None)
        monotone = not (passes and fails and max(passes) > min(fails))
        return SearchOutcome(status, bracket, lower, upper, levels, self.flights, monotone)


__all__ = [
    "BELOW_RANGE",
    "BEYOND_RANGE",
    "BRACKETED",
    "BUDGET_SPENT",
    "STATUSES",
    "LevelTally",
    "Request",
    "Search",
    "SearchOutcome",
    "SearchSettings",
]
