"""The output folder of a campaign: manifest, result parts, lock.

Layout of ``OUT``::

    OUT/manifest.json          the resolved campaign, the hashes of its files, the run count
    OUT/runs/part-*.parquet    result rows, one per run, one file per finished chunk
    OUT/.lock                  held (flock) by the sweep writing to OUT
    OUT/summary.*              written by quadctl.campaign.summary

**Rows.** Every part has the schema of :func:`result_schema`: the
identifiers (run_id, campaign, controller, scenario, sample, seed), one
``param_<name>`` column per parameter sampled anywhere in the campaign (null
where a scenario does not sample it), then :data:`RESULT_COLUMNS`. A part is
written to a temporary name, flushed to disk and renamed (``os.replace``,
atomic on POSIX), so a kill at any point leaves complete parts only.

**Resume.** The run ids in the existing parts are the finished runs; a sweep
runs the others. The manifest is written once, when the folder is created; a
later sweep into the same folder must have the same ``sources`` (the SHA-256
of the campaign file and of the vehicle and trajectory files it names), or
it is refused before anything is written. A folder that exists, is not
empty and has no manifest is refused too, so no other files are overwritten.
"""

from __future__ import annotations

import fcntl
import json
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from quadctl import __version__
from quadctl.campaign.config import Campaign
from quadctl.metrics.flight import FLIGHT_METRICS
from quadctl.outcome import STATUS_FAILED, STATUS_OK
from quadctl.sim.spec import OUTCOME_COLUMNS, RESULT_COLUMNS, RunSpec, param_column
from quadctl.errors import ConfigError, QuadctlError
from quadctl.files import read_json
from quadctl.params import VEHICLE_FIELDS

#: Version tag of the manifest and of the part schema.
FORMAT = "quadctl-campaign/3"

#: Identifier columns of a row and their Arrow types.
IDENTIFIERS: tuple[tuple[str, pa.DataType], ...] = (
    ("run_id", pa.string()),
    ("campaign", pa.string()),
    ("controller", pa.string()),
    ("scenario", pa.string()),
    ("sample", pa.int64()),
    ("seed", pa.int64()),
)

#: Result columns that hold text (the outcome); the others are float64.
TEXT_RESULTS: tuple[str, ...] = OUTCOME_COLUMNS

#: Unit of each numeric result column, from the metric table (quadctl.metrics.flight).
RESULT_UNITS: dict[str, str] = FLIGHT_METRICS.units

#: Status values of a row.
STATUSES: tuple[str, ...] = (STATUS_OK, STATUS_FAILED)

MANIFEST = "manifest.json"
RUNS = "runs"
LOCK = ".lock"
_UNITS = {f.name: f.unit for f in VEHICLE_FIELDS}


class StorageError(QuadctlError):
    """The output folder cannot be used: another campaign's, not empty, locked, or damaged."""


def result_schema(parameters: Sequence[str]) -> pa.Schema:
    """The fixed schema of the rows of a campaign that samples ``parameters`` (units in field metadata)."""
    fields = [pa.field(n, t, nullable=False) for n, t in IDENTIFIERS]
    fields += [pa.field(param_column(p), pa.float64(), metadata={"unit": _UNITS[p]}) for p in parameters]
    for c in RESULT_COLUMNS:
        if c in TEXT_RESULTS:
            fields.append(pa.field(c, pa.string(), nullable=False))
        else:
            fields.append(pa.field(c, pa.float64(), metadata={"unit": RESULT_UNITS[c]}))
    return pa.schema(fields, metadata={"format": FORMAT})


def rows_to_table(rows: Sequence[Mapping[str, Any]], specs: Sequence[RunSpec], schema: pa.Schema) -> pa.Table:
    """Check the engine's rows of a chunk against their specs and build the Arrow table.

    Each row must carry the schema's keys, the ``param_`` ones of its spec's
    sampled parameters only (the others are null), echo its spec's
    identifiers, and a status of :data:`STATUSES`. Raises ``ValueError``
    describing the first mismatch (a broken engine contract).
    """
    if len(rows) != len(specs):
        raise ValueError(f"the engine returned {len(rows)} rows for {len(specs)} runs")
    by_id = {s.run_id: s for s in specs}
    seen: set[str] = set()
    columns: dict[str, list[Any]] = {n: [] for n in schema.names}
    kinds = {n: schema.field(n).type for n in schema.names}
    for row in rows:
        rid = row.get("run_id")
        spec = by_id.get(rid) if isinstance(rid, str) else None
        if spec is None or rid in seen:
            raise ValueError(f"the engine returned a row for run {rid!r}, not one of the chunk or twice")
        seen.add(spec.run_id)
        _check_row(row, spec, schema)
        for name in schema.names:
            columns[name].append(_typed(row.get(name), kinds[name]))
    return pa.Table.from_pydict(columns, schema=schema)


def _check_row(row: Mapping[str, Any], spec: RunSpec, schema: pa.Schema) -> None:
    """A row carries the schema's keys (the param_ ones of its spec's sampled values only), echoes its
    spec's identifiers and has a known status; ValueError otherwise."""
    rid = spec.run_id
    prefix = param_column("")
    needed = [n for n in schema.names if not n.startswith(prefix) or n[len(prefix):] in spec.sampled]
    missing = [n for n in needed if n not in row]
    extra = sorted(set(row) - set(schema.names))
    if missing or extra:
        raise ValueError(f"row of run {rid}: missing keys {missing}, unexpected keys {extra}")
    for name in ("campaign", "controller", "scenario", "sample", "seed"):
        if row[name] != getattr(spec, name):
            raise ValueError(f"row of run {rid}: {name} = {row[name]!r}, its spec has {getattr(spec, name)!r}")
    if row["status"] not in STATUSES:
        raise ValueError(f"row of run {rid}: status {row['status']!r} is not one of {STATUSES}")


def _typed(value: Any, kind: pa.DataType) -> Any:
    """A row value as the Python type of its Arrow column (None stays None)."""
    if value is None:
        return None
    if kind == pa.float64():
        return float(value)
    if kind == pa.int64():
        return int(value)
    return value


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _atomic_write(path: Path, write: Any) -> None:
    """Write through ``write(tmp_path)``, flush it to disk, rename it to ``path``."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    write(tmp)
    with open(tmp, "rb+") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def _strings(value: Any, allowed: Sequence[str] | None = None) -> bool:
    """Whether ``value`` is a list of strings (each one of ``allowed`` if given)."""
    return isinstance(value, list) and all(isinstance(v, str) and (allowed is None or v in allowed) for v in value)


def _count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _scenarios(value: Any) -> bool:
    return isinstance(value, list) and all(isinstance(s, dict) and isinstance(s.get("name"), str) for s in value)


def _lookup(manifest: Mapping[str, Any], key: str) -> Any:
    """The value at the dotted ``key`` (``resolved.campaign.metrics``), or :data:`_ABSENT`."""
    value: Any = manifest
    for part in key.split("."):
        if not isinstance(value, dict) or part not in value:
            return _ABSENT
        value = value[part]
    return value


_ABSENT = object()

#: What a manifest must hold: key (dotted), check, what is expected.
MANIFEST_KEYS: tuple[tuple[str, Any, str], ...] = (
    ("campaign", lambda v: isinstance(v, str) and bool(v), "the campaign's name (a string)"),
    ("runs", _count, "the number of runs (a whole number >= 0)"),
    ("sources", lambda v: isinstance(v, dict) and all(isinstance(h, str) for h in v.values()),
     "the hashes of the campaign's files (an object of strings)"),
    ("param_columns", lambda v: _strings(v, tuple(_UNITS)), "a list of the vehicle's parameter names"),
    ("resolved.campaign.controllers", _strings, "a list of controller names"),
    ("resolved.campaign.metrics", lambda v: _strings(v, tuple(RESULT_UNITS)), "a list of metric names"),
    ("resolved.scenarios", _scenarios, "a list of scenarios, each with a name"),
)


def check_manifest(manifest: Any, path: Path) -> dict[str, Any]:
    """``manifest`` (parsed from ``path``) if it is one this quadctl reads; StorageError naming what is wrong."""
    if not isinstance(manifest, dict):
        raise StorageError(f"{path}: a JSON {type(manifest).__name__}, not the object of a campaign manifest")
    if manifest.get("format") != FORMAT:
        found = manifest.get("format")
        shown = repr(found)[:40] if isinstance(found, str) else "missing"
        raise StorageError(f"{path}: format {shown}, this quadctl reads {FORMAT!r}")
    for key, ok, expected in MANIFEST_KEYS:
        value = _lookup(manifest, key)
        if value is _ABSENT:
            raise StorageError(f"{path}: the key {key} is missing (expected {expected})")
        if not ok(value):
            raise StorageError(f"{path}: {key} is not {expected}")
    return manifest


def read_manifest(out: Path) -> dict[str, Any] | None:
    """The manifest of an output folder (checked: :func:`check_manifest`), or None if it has none.

    StorageError naming the file if it cannot be read, is not UTF-8 JSON, is
    nested too deeply or lacks a key or has one of the wrong type.
    """
    p = Path(out) / MANIFEST
    if not os.path.lexists(p):
        return None
    try:
        data = read_json(p, "campaign manifest")
    except ConfigError as exc:
        raise StorageError(str(exc)) from None
    return check_manifest(data, p)


def require_manifest(out: Path) -> dict[str, Any]:
    """The manifest of a sweep's output folder; :class:`StorageError` if it has none."""
    manifest = read_manifest(out)
    if manifest is None:
        raise StorageError(f"{out}: no campaign manifest ({MANIFEST}); is this a sweep's output folder?")
    return manifest


def part_files(out: Path) -> list[Path]:
    """The finished result parts, in name (time) order."""
    runs = Path(out) / RUNS
    return sorted(runs.glob("part-*.parquet")) if runs.is_dir() else []


def read_results(out: Path, columns: Sequence[str] | None = None) -> pa.Table:
    """Every row on disk, as one table (empty with the manifest's schema if none).

    Raises :class:`StorageError` if a part is unreadable, has another schema,
    or repeats a run id.
    """
    out = Path(out)
    manifest = require_manifest(out)
    schema = result_schema(manifest["param_columns"])
    if columns is not None:
        schema = pa.schema([schema.field(c) for c in columns], metadata=schema.metadata)
    tables = []
    for part in part_files(out):
        try:
            t = pq.read_table(part, columns=list(schema.names))
        except (OSError, pa.ArrowException) as exc:
            raise StorageError(
                f"{part}: unreadable result part ({exc}); move it away to rerun its runs"
            ) from None
        if not t.schema.equals(schema, check_metadata=False):
            raise StorageError(f"{part}: its columns are not those of this campaign")
        tables.append(t)
    table = pa.concat_tables(tables) if tables else schema.empty_table()
    if "run_id" in schema.names:
        seen: set[str] = set()
        for rid in table.column("run_id").to_pylist():
            if rid in seen:
                raise StorageError(f"{out / RUNS}: run {rid} is in two parts; remove one of them")
            seen.add(rid)
    return table


def make_manifest(campaign: Campaign) -> dict[str, Any]:
    """The manifest of a campaign: what identifies it (``sources``: the campaign file's hash and those of
    the files it uses, plugins included), the campaign resolved, the file's text and the plugins' records
    with their text (so that ``quadctl sweep-show`` can replay a run)."""
    from quadctl.plugins import plugins_for

    plugins = plugins_for(campaign.settings.controllers)
    sources = dict(campaign.sources)
    sources.update({f"plugin {Path(p.path).name}": p.sha256 for p in plugins if p.path})
    return {
        "format": FORMAT,
        "campaign": campaign.name,
        "sources": sources,
        "runs": campaign.run_count,
        "param_columns": list(campaign.uncertain_parameters),
        "quadctl_version": __version__,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "resolved": campaign.to_json(),
        "campaign_toml": campaign.source_text,
        "campaign_dir": str(campaign.path.resolve().parent) if campaign.path else "",
        "plugins": [{**p.to_json(), "source": p.source} for p in plugins],
    }


def _is_fresh(out: Path) -> bool:
    """Whether a folder without manifest holds nothing but what a sweep killed at its start leaves."""
    for entry in out.iterdir():
        if entry.name == RUNS and entry.is_dir():
            if any(not (p.name.startswith(".") and p.name.endswith(".tmp")) for p in entry.iterdir()):
                return False
        elif entry.name != LOCK and not (entry.name.startswith(".") and entry.name.endswith(".tmp")):
            return False
    return True


def _sources_diff(there: Mapping[str, str], here: Mapping[str, str]) -> str:
    """Which files differ between two manifests' sources, with the start of each hash."""

    def short(h: str | None) -> str:
        return "none" if h is None else h[:12]

    keys = sorted(k for k in set(there) | set(here) if there.get(k) != here.get(k))
    return "; ".join(f"{k} file {short(there.get(k))} there, {short(here.get(k))} here" for k in keys)


class ResultStore:
    """The output folder of one campaign, opened for a sweep.

    ``manifest`` is :func:`make_manifest` of the campaign. Use :meth:`check`
    (read only) before starting anything, then
    ``with ResultStore(out, manifest) as store:`` to create the folder, take
    its lock and write the manifest if it is new; :meth:`write_part` adds a
    chunk's rows.
    """

    def __init__(self, out: str | Path, manifest: Mapping[str, Any]) -> None:
        self.out = Path(out)
        self.manifest = dict(manifest)
        self.schema = result_schema(self.manifest["param_columns"])
        self._session = f"{time.strftime('%Y%m%dT%H%M%S')}-{os.getpid()}"
        self._parts = 0
        self._lock_fd: int | None = None
        self.notes: list[str] = []  # what taking the folder said (a stale lock taken over)

    def check(self) -> dict[str, Any] | None:
        """Whether this campaign may write to the folder; its existing manifest, if any. Writes nothing."""
        out = self.out
        if out.exists() and not out.is_dir():
            raise StorageError(f"--out {out}: exists and is not a folder")
        existing = read_manifest(out)
        if existing is None:
            if out.exists() and not _is_fresh(out):
                raise StorageError(
                    f"--out {out}: the folder is not empty and holds no campaign manifest; "
                    "choose a new or empty folder"
                )
            return None
        if existing.get("sources") != self.manifest["sources"]:
            raise StorageError(
                f"--out {out} holds the results of another campaign: "
                f"{_sources_diff(existing.get('sources', {}), self.manifest['sources'])}; "
                "use another --out, or the original files"
            )
        return existing

    def __enter__(self) -> ResultStore:
        (self.out / RUNS).mkdir(parents=True, exist_ok=True)
        fd = os.open(self.out / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise StorageError(
                f"another sweep is writing to {self.out} (it holds {self.out / LOCK})"
            ) from None
        self._lock_fd = fd
        try:
            if self.check() is None:
                _atomic_write(
                    self.out / MANIFEST,
                    lambda p: p.write_text(json.dumps(self.manifest, indent=2) + "\n", encoding="utf-8"),
                )
            for folder in (self.out, self.out / RUNS):  # temporary files of a sweep killed while writing
                for stale in folder.glob(".*.tmp"):
                    stale.unlink()
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        if self._lock_fd is not None:
            fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
            os.close(self._lock_fd)
            self._lock_fd = None

    def completed(self) -> set[str]:
        """Run ids already on disk."""
        return set(read_results(self.out, columns=["run_id"]).column("run_id").to_pylist())

    def write_part(self, rows: Sequence[Mapping[str, Any]], specs: Sequence[RunSpec]) -> Path:
        """Check a chunk's rows (see :func:`rows_to_table`) and write them as one new part, atomically."""
        if self._lock_fd is None:
            raise RuntimeError("ResultStore.write_part outside its with block")
        table = rows_to_table(rows, specs, self.schema)
        self._parts += 1
        path = self.out / RUNS / f"part-{self._session}-{self._parts:05d}.parquet"
        _atomic_write(path, lambda p: pq.write_table(table, p))
        return path


__all__ = [
    "FORMAT",
    "IDENTIFIERS",
    "LOCK",
    "MANIFEST",
    "RESULT_UNITS",
    "RUNS",
    "STATUSES",
    "TEXT_RESULTS",
    "ResultStore",
    "StorageError",
    "check_manifest",
    "make_manifest",
    "param_column",
    "part_files",
    "read_manifest",
    "read_results",
    "require_manifest",
    "result_schema",
    "rows_to_table",
]
