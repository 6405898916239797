"""The statistics of a large sweep's rows, streamed over its parts: exact, in memory that does not grow with the rows.

A campaign of more than :data:`IN_MEMORY_ROWS` runs is summarised from its parts read one at a time
(:func:`folder_stats`), never from all its rows at once (the in-memory summary holds about 280 bytes a
row: 2.8 GB at 1e7 runs). The numbers are those of :mod:`quadctl.campaign.summary` and
:mod:`quadctl.campaign.overview`: runs, failures, and over the successful runs with a finite value, per
(scenario, controller) pair the mean, the median, the 95th percentile and the box plot's statistics
(quartiles, whiskers at 1.5 interquartile ranges, outliers), and per controller over every scenario the
median and the 95th percentile of the headline metrics. The quantiles are exact, equal to NumPy's to the
last bit (:mod:`quadctl.campaign.exact_stats`); the mean is the exact sum divided by the count, rounded
once, which can differ from NumPy's pairwise mean in the last bits (and, unlike it, not with the order
of the rows). The parts are read in passes: the first counts, sums and keeps each population's
extremes; the next ones search the order statistics (usually two more); one more only if a box has
more outliers on a side than :data:`quadctl.campaign.exact_stats.EXTREMES` (its whisker is then found
by a pass). A box shows at most that many outliers a side, the most extreme ones, and counts them all.

A run in two parts is refused as the in-memory summary refuses it, by its (controller, scenario,
sample), with one flag a run (a byte: 10 MB at 1e7 runs).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from quadctl.campaign.exact_stats import (
    Extremes,
    RankSelector,
    exact_mean,
    exact_sums,
    float_keys,
    median,
    median_ranks,
    percentile,
    percentile_ranks,
    segments,
)
from quadctl.campaign.runs import run_id
from quadctl.campaign.storage import (
    RUNS,
    StorageError,
    manifest_estimates,
    manifest_kind,
    name_codes,
    part_files,
    read_part,
    require_manifest,
    result_schema,
    succeeded,
)
from quadctl.figures.spec import WHISKER_IQR, BoxStats

#: A campaign of more runs than this is summarised streamed (its size, not the runs on disk, decides:
#: a campaign is summarised the same way whatever its progress).
IN_MEMORY_ROWS = 100_000

@dataclass
class MetricStats:
    """One metric over the successful runs of a (scenario, controller) pair with a finite value.

    ``count``: those runs; ``mean``, ``median``, ``p95`` (None without runs); ``box``: the box plot's statistics
    (its fliers the most extreme outliers a side, all of them counted), when asked for and there are runs.
    """

    count: int
    mean: float | None = None
    median: float | None = None
    p95: float | None = None
    box: BoxStats | None = None


@dataclass
class PairStats:
    """Runs and failures of a (scenario, controller) pair, and its metrics' statistics."""

    runs: int
    failed: int
    metrics: dict[str, MetricStats]


@dataclass
class ControllerStats:
    """Runs and failures of a controller over every scenario, and (median, p95) of each headline metric
    over its successful runs with a finite value (None without any)."""

    runs: int
    failed: int
    cells: dict[str, tuple[float, float] | None]


@dataclass
class FolderStats:
    """The statistics of a sweep's rows (:func:`folder_stats`): ``rows`` on disk, per pair and per controller."""

    rows: int
    controllers: list[str]
    scenarios: list[str]
    metrics: list[str]
    pairs: dict[tuple[str, str], PairStats]
    by_controller: dict[str, ControllerStats]
    passes: int


def streamed(manifest: Mapping[str, Any]) -> bool:
    """Whether a folder with this manifest is summarised streamed (its campaign has over :data:`IN_MEMORY_ROWS`)."""
    return int(manifest["runs"]) > IN_MEMORY_ROWS


@dataclass
class _Codes:
    """A part's rows as codes: controller, scenario, pair (-1 where outside the campaign), success."""

    controller: np.ndarray
    scenario: np.ndarray
    pair: np.ndarray
    ok: np.ndarray


class _Folder:
    """The parts of a sweep's folder, read again for each pass, and its campaign's names."""

    def __init__(self, out: Path) -> None:
        self.out = out
        self.manifest = require_manifest(out)
        resolved = self.manifest["resolved"]
        self.controllers = list(resolved["campaign"]["controllers"])
        self.scenarios = [s["name"] for s in resolved["scenarios"]]
        self.samples = [int(s["samples"]) for s in resolved["scenarios"]]
        self.schema = result_schema(self.manifest["param_columns"], manifest_kind(self.manifest),
                                    manifest_estimates(self.manifest))
        self.parts = part_files(out)

    def read(self, columns: Sequence[str]) -> Iterator[tuple[pa.Table, _Codes]]:
        """Each part's ``columns`` (besides controller, scenario and status) and its rows' codes."""
        names = list(dict.fromkeys(["controller", "scenario", "status", *columns]))
        for part in self.parts:
            t = read_part(part, self.schema, names, as_codes=("controller", "scenario", "status"))
            c = name_codes(t.column("controller"), self.controllers)
            s = name_codes(t.column("scenario"), self.scenarios)
            pair = np.where((c >= 0) & (s >= 0), s * len(self.controllers) + c, -1)
            yield t, _Codes(c, s, pair, succeeded(t))


def _values(t: pa.Table, metric: str, codes: _Codes) -> tuple[np.ndarray, np.ndarray]:
    """A metric's values (float, NaN where null) and which of them count: a successful run's finite value."""
    v = t.column(metric).to_numpy(zero_copy_only=False).astype(float)
    return v, codes.ok & np.isfinite(v)


def _populations(codes: _Codes, valid: np.ndarray, pairs: int, headline: bool) -> np.ndarray:
    """Each row's population of one metric as a pair's code, and (for a headline metric) its controller's
    as ``pairs + controller``: rows x 2 codes, -1 where none."""
    pop = np.full((valid.size, 2), -1, dtype=np.int64)
    pop[:, 0] = np.where(valid & (codes.pair >= 0), codes.pair, -1)
    if headline:
        pop[:, 1] = np.where(valid & (codes.controller >= 0), pairs + codes.controller, -1)
    return pop


class _Duplicates:
    """One flag per run of the campaign: a run met twice is refused, naming it."""

    def __init__(self, folder: _Folder) -> None:
        self.folder = folder
        self.flags = [[np.zeros(n, dtype=bool) for n in folder.samples] for _ in folder.controllers]
        self.others: set[tuple[Any, Any, Any]] = set()

    def check(self, t: pa.Table, codes: _Codes) -> None:
        sample = np.asarray(t.column("sample").to_numpy(zero_copy_only=False), dtype=np.int64)
        limit = np.asarray(self.folder.samples, dtype=np.int64)[np.maximum(codes.scenario, 0)]
        known = (codes.pair >= 0) & (sample >= 0) & (sample < limit)
        nc = len(self.folder.controllers)
        for g, rows in segments(np.where(known, codes.pair, -1)):
            flags, k = self.flags[g % nc][g // nc], sample[rows]
            repeat = k[flags[k]] if flags[k].any() else k[np.r_[False, np.diff(np.sort(k)) == 0]]
            if repeat.size:
                name = run_id(self.folder.controllers[g % nc], self.folder.scenarios[g // nc], int(repeat[0]))
                raise StorageError(f"{self.folder.out / RUNS}: run {name} is in two parts; remove one of them")
            flags[k] = True
        if not known.all():  # rows of no run of the campaign: by their names, as few as they are
            cols = [t.column(n).filter(pa.array(~known)).to_pylist() for n in ("controller", "scenario", "sample")]
            for key in zip(*cols, strict=True):
                if key in self.others:
                    raise StorageError(f"{self.folder.out / RUNS}: run {key} is in two parts; remove one of them")
                self.others.add(key)


class _Metric:
    """The first pass's counters of one metric: per population count, least and greatest key, exact sum."""

    def __init__(self, populations: int, pairs: int, box: bool) -> None:
        self.count = np.zeros(populations, dtype=np.int64)
        self.low = np.full(populations, np.iinfo(np.uint64).max, dtype=np.uint64)
        self.high = np.zeros(populations, dtype=np.uint64)
        self.sums = [0] * pairs
        self.extremes = Extremes(pairs) if box else None

    def feed(self, v: np.ndarray, pop: np.ndarray, pairs: int) -> None:
        for column in (0, 1):
            codes = pop[:, column]
            for p, rows in segments(codes):
                keys = float_keys(v[rows])
                self.count[p] += rows.size
                self.low[p] = min(self.low[p], keys.min())
                self.high[p] = max(self.high[p], keys.max())
                if column == 0 and self.extremes is not None:
                    self.extremes.feed(p, v[rows])
        rows = pop[:, 0] >= 0
        for p, s in enumerate(exact_sums(v[rows], pop[rows, 0], pairs)):
            self.sums[p] += s


def _ranks(count: int, box: bool) -> set[int]:
    """The order statistics a pair's numbers read: median, p95, and the box's quartiles."""
    ranks = {*median_ranks(count), *percentile_ranks(count, 95)}
    if box:
        ranks.update(r for q in (25, 50, 75) for r in percentile_ranks(count, q))
    return ranks


def _search(folder: _Folder, metrics: Sequence[str], selectors: dict[str, RankSelector], headline: set[str]
            ) -> int:
    """Read the parts until every selector has its ranks; the number of passes."""
    pairs = len(folder.controllers) * len(folder.scenarios)
    passes = 0
    while any(sel.searching() for sel in selectors.values()):
        active = [m for m in metrics if selectors[m].searching()]
        for m in active:
            selectors[m].start_pass()
        for t, codes in folder.read(active):
            for m in active:
                v, valid = _values(t, m, codes)
                pop = _populations(codes, valid, pairs, m in headline)
                wanted = selectors[m].populations()
                for column in (0, 1):
                    for p, rows in segments(pop[:, column]):
                        if p in wanted:
                            selectors[m].feed(p, float_keys(v[rows]))
        for m in active:
            try:
                selectors[m].end_pass()
            except RuntimeError as exc:
                raise StorageError(f"{folder.out / RUNS}: {exc}; summarise it again") from None
        passes += 1
    return passes


@dataclass
class _Box:
    """A box's fences and what its whisker pass finds beyond them (per side: the whisker, the outliers)."""

    q1: float
    q3: float
    median: float
    low: float | None = None
    high: float | None = None
    below: int = 0
    above: int = 0

    @property
    def fences(self) -> tuple[float, float]:
        iqr = self.q3 - self.q1
        return self.q1 - WHISKER_IQR * iqr, self.q3 + WHISKER_IQR * iqr


def _from_extremes(box: _Box, least: np.ndarray, greatest: np.ndarray, count: int) -> tuple[bool, bool]:
    """Fill a box's whiskers and outlier counts from its population's extremes where they suffice; which sides
    (low, high) still need a pass."""
    lo_fence, hi_fence = box.fences
    need_low = need_high = False
    if count <= least.size or least[-1] >= lo_fence:  # every value below the fence is among the least
        inside = least[least >= lo_fence]
        box.low = float(inside.min()) if inside.size else None
        box.below = int(np.count_nonzero(least < lo_fence))
    else:
        need_low = True
    if count <= greatest.size or greatest[0] <= hi_fence:
        inside = greatest[greatest <= hi_fence]
        box.high = float(inside.max()) if inside.size else None
        box.above = int(np.count_nonzero(greatest > hi_fence))
    else:
        need_high = True
    return need_low, need_high


def _whisker_pass(folder: _Folder, boxes: dict[str, dict[int, _Box]], sides: dict[str, dict[int, tuple[bool, bool]]]
                  ) -> None:
    """One pass for the boxes whose outliers on a side outnumber the extremes kept: the whisker and the count."""
    metrics = [m for m in boxes if sides[m]]
    for t, codes in folder.read(metrics):
        for m in metrics:
            v, valid = _values(t, m, codes)
            for p, rows in segments(np.where(valid, codes.pair, -1)):
                if p not in sides[m]:
                    continue
                box, (need_low, need_high), x = boxes[m][p], sides[m][p], v[rows]
                lo_fence, hi_fence = box.fences
                if need_low:
                    inside = x[x >= lo_fence]
                    box.below += int(np.count_nonzero(x < lo_fence))
                    if inside.size:
                        box.low = float(inside.min()) if box.low is None else min(box.low, float(inside.min()))
                if need_high:
                    inside = x[x <= hi_fence]
                    box.above += int(np.count_nonzero(x > hi_fence))
                    if inside.size:
                        box.high = float(inside.max()) if box.high is None else max(box.high, float(inside.max()))


def _finish_box(count: int, box: _Box, least: np.ndarray, greatest: np.ndarray) -> BoxStats:
    """The box as matplotlib draws it: whiskers no further in than the box, its fliers and outlier count."""
    low = box.q1 if box.low is None or box.low > box.q1 else box.low
    high = box.q3 if box.high is None or box.high < box.q3 else box.high
    fliers = np.concatenate((least[least < low], greatest[greatest > high]))
    return BoxStats(count, box.q1, box.median, box.q3, low, high, tuple(fliers.tolist()), box.below + box.above)


def folder_stats(out: str | Path, box: bool = False, headline: Sequence[str] = ()) -> FolderStats:
    """The statistics of the rows of the sweep's folder ``out``, streamed over its parts (module docstring).

    ``box``: also each pair's box plot statistics; ``headline``: the metrics whose per-controller median and
    p95 :class:`ControllerStats` gives. Raises :class:`StorageError` for an unusable part, a run in two parts,
    or parts changed between passes.
    """
    folder = _Folder(Path(out))
    metrics = list(folder.manifest["resolved"]["campaign"]["metrics"])
    heads = set(headline)
    nc, ns = len(folder.controllers), len(folder.scenarios)
    pairs = nc * ns
    runs, failed = np.zeros(pairs, dtype=np.int64), np.zeros(pairs, dtype=np.int64)
    c_runs, c_failed = np.zeros(nc, dtype=np.int64), np.zeros(nc, dtype=np.int64)
    counters = {m: _Metric(pairs + nc, pairs, box) for m in metrics}
    duplicates = _Duplicates(folder)
    rows = 0
    for t, codes in folder.read(["sample", *metrics]):
        rows += t.num_rows
        duplicates.check(t, codes)
        inpair, inctrl = codes.pair >= 0, codes.controller >= 0
        runs += np.bincount(codes.pair[inpair], minlength=pairs)
        failed += np.bincount(codes.pair[inpair & ~codes.ok], minlength=pairs)
        c_runs += np.bincount(codes.controller[inctrl], minlength=nc)
        c_failed += np.bincount(codes.controller[inctrl & ~codes.ok], minlength=nc)
        for m in metrics:
            v, valid = _values(t, m, codes)
            counters[m].feed(v, _populations(codes, valid, pairs, m in heads), pairs)
    selectors = {}
    for m in metrics:
        k = counters[m]
        wanted = {p: _ranks(int(k.count[p]), box) for p in range(pairs) if k.count[p]}
        wanted.update({pairs + j: {*percentile_ranks(int(k.count[pairs + j]), 50),
                                   *percentile_ranks(int(k.count[pairs + j]), 95)}
                       for j in range(nc) if m in heads and k.count[pairs + j]})
        selectors[m] = RankSelector(wanted, {p: int(n) for p, n in enumerate(k.count)},
                                    {p: int(x) for p, x in enumerate(k.low)}, {p: int(x) for p, x in enumerate(k.high)})
    passes = 1 + _search(folder, metrics, selectors, heads)
    stats: dict[str, dict[int, MetricStats]] = {m: {} for m in metrics}
    boxes: dict[str, dict[int, _Box]] = {m: {} for m in metrics}
    sides: dict[str, dict[int, tuple[bool, bool]]] = {m: {} for m in metrics}
    for m in metrics:
        k, sel = counters[m], selectors[m]
        for p in range(pairs):
            n = int(k.count[p])
            if not n:
                stats[m][p] = MetricStats(0)
                continue
            def at(r: int, p: int = p, sel: RankSelector = sel) -> float:
                return sel.value(p, r)
            stats[m][p] = MetricStats(n, exact_mean(k.sums[p], n), median(at, n), percentile(at, n, 95))
            if box and k.extremes is not None:
                boxes[m][p] = _Box(percentile(at, n, 25), percentile(at, n, 75), percentile(at, n, 50))
                need = _from_extremes(boxes[m][p], k.extremes.least[p], k.extremes.greatest[p], n)
                if any(need):
                    sides[m][p] = need
    if any(sides.values()):
        _whisker_pass(folder, boxes, sides)
        passes += 1
    for m in metrics:
        extremes = counters[m].extremes
        for p, b in boxes[m].items():
            assert extremes is not None
            stats[m][p].box = _finish_box(stats[m][p].count, b, extremes.least[p], extremes.greatest[p])
    pair_stats = {(s, c): PairStats(int(runs[i * nc + j]), int(failed[i * nc + j]),
                                    {m: stats[m][i * nc + j] for m in metrics})
                  for i, s in enumerate(folder.scenarios) for j, c in enumerate(folder.controllers)}
    by_controller = {}
    for j, c in enumerate(folder.controllers):
        cells: dict[str, tuple[float, float] | None] = {}
        for m in headline:
            n, sel = int(counters[m].count[pairs + j]), selectors[m]
            def at_c(r: int, p: int = pairs + j, sel: RankSelector = sel) -> float:
                return sel.value(p, r)
            cells[m] = (percentile(at_c, n, 50), percentile(at_c, n, 95)) if n else None
        by_controller[c] = ControllerStats(int(c_runs[j]), int(c_failed[j]), cells)
    return FolderStats(rows, folder.controllers, folder.scenarios, metrics, pair_stats, by_controller, passes)


__all__ = [
    "IN_MEMORY_ROWS",
    "ControllerStats",
    "FolderStats",
    "MetricStats",
    "PairStats",
    "folder_stats",
    "streamed",
]
