"""Which runs of a campaign are on disk: one flag per run, read from the parts and their index.

A sweep resumes from :class:`DoneRuns`: per (controller, scenario) a NumPy array of one boolean per
sample (a byte a run: 10 MB for 1e7 runs), never a Python object per run. It is read by
:func:`read_done` from the parts of ``OUT/runs`` (:mod:`quadctl.campaign.storage`), which are the
truth, with the help of their **index**, ``OUT/runs/_index.jsonl``: one JSON line per part the sweep
wrote, its file name, its size in bytes and the runs it holds as sample ranges::

    {"part": "part-20261224T181500-4242-00001.parquet", "bytes": 10457, "runs": [["lqr", "mass", 0, 32]]}

The parent appends a part's line after the part is renamed into place (:class:`PartIndex`), so a kill
between the two leaves a part without a line, never a line without its part. On resume a part of
the folder listing whose name and size are in the index is taken from its line; any other part (of a
folder written before the index existed, or whose line a kill lost) is read, its ``controller``,
``scenario`` and ``sample`` columns only, with pyarrow, checked like every part
(:func:`quadctl.campaign.storage.read_part`), and its line added when the folder is locked. A line
whose part is gone (moved away to rerun its runs) is ignored; a torn last line too. So a resume
costs a directory listing, a ``stat`` and a line per part, whatever their size, plus the reading
of the parts the index lacks, once. Readers of ``OUT/runs`` as a Parquet dataset skip the index
(pyarrow and Spark ignore names starting with ``_``; DuckDB's ``runs/*.parquet`` does not match it).
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from quadctl.campaign.config import Campaign
from quadctl.campaign.runs import run_id
from quadctl.campaign.storage import RUNS, StorageError, read_part

#: The index of the parts, in ``OUT/runs``.
INDEX = "_index.jsonl"

#: The runs of a part: (controller, scenario, first sample, end sample) ranges.
Ranges = Sequence[tuple[str, str, int, int]]


class DoneRuns:
    """The runs of a campaign on disk: per (controller, scenario), one flag per sample."""

    def __init__(self, campaign: Campaign) -> None:
        self.flags = {(c, s.name): np.zeros(s.samples, dtype=bool)
                      for c in campaign.settings.controllers for s in campaign.scenarios}

    def count(self) -> int:
        """Runs on disk."""
        return sum(int(np.count_nonzero(f)) for f in self.flags.values())

    def add(self, ranges: Ranges, where: Path) -> None:
        """Mark the runs ``ranges`` of the parts of the folder ``where`` done; StorageError if one is not of the
        campaign or is done already (in another part). Vectorised: one pass per (controller, scenario)."""
        by_key: dict[tuple[str, str], list[tuple[int, int]]] = {}
        for controller, scenario, start, stop in ranges:
            by_key.setdefault((controller, scenario), []).append((start, stop))
        for (controller, scenario), spans in by_key.items():
            flags = self.flags.get((controller, scenario))
            bounds = np.array(spans, dtype=np.int64).reshape(-1, 2)
            if flags is None or not ((0 <= bounds[:, 0]) & (bounds[:, 0] < bounds[:, 1])
                                     & (bounds[:, 1] <= len(flags))).all():
                raise StorageError(f"{where}: runs of {controller}/{scenario} that are not runs of this campaign "
                                   f"(samples {spans[0][0]} to {spans[-1][1] - 1}); move the part away")
            cover = np.zeros(len(flags) + 1, dtype=np.int64)
            np.add.at(cover, bounds[:, 0], 1)
            np.add.at(cover, bounds[:, 1], -1)
            count = np.cumsum(cover[:-1]) + flags
            if (count > 1).any():
                first = int(np.argmax(count > 1))
                raise StorageError(f"{where}: run {run_id(controller, scenario, first)} is in two parts; "
                                   "remove one of them")
            flags |= count > 0

    def missing(self, controller: str, scenario: str) -> Iterator[tuple[int, int]]:
        """The (start, end) ranges of the samples of ``scenario`` with ``controller`` not on disk, in order."""
        todo = ~self.flags[(controller, scenario)]
        edges = np.flatnonzero(np.diff(np.concatenate(([False], todo, [False])).astype(np.int8)))
        return zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True)


def table_ranges(table: pa.Table) -> list[tuple[str, str, int, int]]:
    """The runs of a table of rows (its ``controller``, ``scenario`` and ``sample`` columns) as sorted ranges
    of consecutive samples."""
    if not table.num_rows:
        return []
    keys = pa.table({"c": table.column("controller"), "s": table.column("scenario"), "k": table.column("sample")})
    keys = keys.sort_by([("c", "ascending"), ("s", "ascending"), ("k", "ascending")])
    c = pc.dictionary_encode(keys.column("c")).combine_chunks()
    s = pc.dictionary_encode(keys.column("s")).combine_chunks()
    k = keys.column("k").to_numpy()
    group = c.indices.to_numpy().astype(np.int64) * (len(s.dictionary) + 1) + s.indices.to_numpy()
    starts = np.flatnonzero(np.concatenate(([True], (np.diff(group) != 0) | (np.diff(k) != 1))))
    ends = np.append(starts[1:], len(k))
    names_c, names_s = c.dictionary.to_pylist(), s.dictionary.to_pylist()
    ci, si = c.indices.to_numpy(), s.indices.to_numpy()
    return [(names_c[ci[a]], names_s[si[a]], int(k[a]), int(k[b - 1]) + 1) for a, b in zip(starts, ends, strict=True)]


def _index_lines(path: Path) -> dict[str, tuple[int, list[list[Any]]]]:
    """The index's entries: part name -> (size in bytes, runs as [controller, scenario, start, end] lists);
    unreadable lines (torn by a kill, or edited) are skipped."""
    if not path.is_file() or path.is_symlink():
        return {}
    lines = path.read_bytes().splitlines()
    try:  # the common case: every line whole, parsed at once
        entries = json.loads(b"[" + b",".join(lines) + b"]")
    except ValueError:
        entries = []
        for line in lines:
            with contextlib.suppress(ValueError):
                entries.append(json.loads(line))
    known: dict[str, tuple[int, list[list[Any]]]] = {}
    for entry in entries:
        with contextlib.suppress(TypeError, KeyError, ValueError):
            runs = entry["runs"]
            if all(isinstance(r, list) and len(r) == 4 for r in runs):
                known[str(entry["part"])] = (int(entry["bytes"]), runs)
    return known


class PartIndex:
    """The index of a locked folder's parts, open for appending (``with PartIndex(out) as index``)."""

    def __init__(self, out: Path) -> None:
        self.path = Path(out) / RUNS / INDEX
        self._fd: int | None = None

    def __enter__(self) -> PartIndex:
        flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0)
        try:
            self._fd = os.open(self.path, flags, 0o644)
        except OSError as exc:
            raise StorageError(f"{self.path}: cannot be written ({exc.strerror}); a sweep needs it to resume") from None
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def add(self, part: Path, ranges: Ranges) -> None:
        """Record the part ``part`` (written, in place) and its runs: one line, one ``write``."""
        assert self._fd is not None, "PartIndex.add outside its with block"
        line = json.dumps({"part": part.name, "bytes": part.stat().st_size, "runs": [list(r) for r in ranges]})
        os.write(self._fd, (line + "\n").encode())


def read_done(out: Path, campaign: Campaign, schema: pa.Schema, index: PartIndex | None = None) -> DoneRuns:
    """The runs of ``campaign`` in the parts of ``out`` (see the module docstring); the parts the index lacks are
    read and, with ``index`` (the folder locked), added to it. StorageError if a part is unusable (another
    program's, another campaign's) or a run is in two parts."""
    done = DoneRuns(campaign)
    runs = Path(out) / RUNS
    if not runs.is_dir():
        return done
    known = _index_lines(runs / INDEX)
    indexed: list[tuple[str, str, int, int]] = []
    with os.scandir(runs) as entries:
        parts = sorted((e for e in entries if e.name.startswith("part-") and e.name.endswith(".parquet")),
                       key=lambda e: e.name)
    for entry in parts:
        line = known.get(entry.name)
        if line is not None and not entry.is_symlink() and entry.is_file() and line[0] == entry.stat().st_size:
            indexed += [(str(c), str(s), int(a), int(b)) for c, s, a, b in line[1]]
            continue
        path = Path(entry.path)
        ranges = table_ranges(read_part(path, schema, ("controller", "scenario", "sample")))
        indexed += ranges
        if index is not None:
            index.add(path, ranges)
    done.add(indexed, runs)
    return done


__all__ = ["INDEX", "DoneRuns", "PartIndex", "Ranges", "read_done", "table_ranges"]
