"""The output folder of a campaign: manifest, result parts, lock.

Layout of ``OUT``::

    OUT/manifest.json          the resolved campaign, the hashes of its files, the run count
    OUT/runs/part-*.parquet    result rows, one per run, one file per finished chunk
    OUT/.lock                  held (flock) by the sweep writing to OUT, which records itself in it
    OUT/summary.*              written by quadctl.campaign.summary

**Rows.** Every part has the schema of :func:`result_schema`: the
identifiers (run_id, campaign, controller, scenario, sample, seed), one
``param_<name>`` column per parameter sampled anywhere in the campaign (null
where a scenario does not sample it), then the result columns of the campaign's
kind (:data:`quadctl.campaign.kinds.KIND_COLUMNS`; a track campaign's are
:data:`~quadctl.sim.spec.RESULT_COLUMNS`), then, when a scenario flies an IMU
(:func:`manifest_estimates`), the estimator's metrics
(:data:`quadctl.metrics.estimation.ESTIMATOR_METRICS`, null for the runs without one). The kind is the manifest's
``resolved.campaign.kind``, absent for a track campaign (:func:`manifest_kind`:
a track campaign's manifest is the one written before campaigns had kinds). A part is
written to a temporary name, flushed to disk and renamed (``os.replace``,
atomic on POSIX), so a kill at any point leaves complete parts only.

**Lock.** A sweep holds ``OUT/.lock`` while it writes (:mod:`quadctl.folder_lock`: one command at a
time, a stale lock of a killed sweep taken over, never through a link). Every file is written with
:func:`quadctl.files.atomic_write` (a temporary file in the folder, renamed over the target: a link
planted there is replaced, never written through).

**Resume.** The runs in the existing parts are the finished runs; a sweep
runs the others (:mod:`quadctl.campaign.resume`: one flag per run, from the parts and their index
``OUT/runs/_index.jsonl``). The manifest is written once, when the folder is created; a
later sweep into the same folder must have the same ``sources`` (the SHA-256
of the campaign file and of the vehicle and trajectory files it names), or
it is refused before anything is written. A folder that exists, is not
empty and has no manifest is refused too, so no other files are overwritten.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from quadctl import __version__
from quadctl.campaign.attitude import CampaignSpec
from quadctl.campaign.config import Campaign
from quadctl.campaign.kinds import DEFAULT_KIND, KIND_COLUMNS, KINDS, RESULT_UNITS, numeric_results
from quadctl.errors import ConfigError
from quadctl.files import atomic_write, atomic_write_json, read_json
from quadctl.folder_lock import LOCK, FolderError, probe_lock, release_lock, take_lock
from quadctl.metrics.estimation import ESTIMATOR_METRICS
from quadctl.outcome import STATUS_FAILED, STATUS_OK
from quadctl.params import VEHICLE_FIELDS
from quadctl.sim.spec import OUTCOME_COLUMNS, identifier_values, param_column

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

#: Status values of a row.
STATUSES: tuple[str, ...] = (STATUS_OK, STATUS_FAILED)

MANIFEST = "manifest.json"
RUNS = "runs"
_UNITS = {f.name: f.unit for f in VEHICLE_FIELDS}


class StorageError(FolderError):
    """A campaign's output folder cannot be used: another campaign's, not empty, locked, or damaged."""


def result_schema(parameters: Sequence[str], kind: str = DEFAULT_KIND, estimates: bool = False) -> pa.Schema:
    """The fixed schema of the rows of a campaign of ``kind`` that samples ``parameters`` (units in field
    metadata); ``estimates``: a scenario flies an IMU, and the estimator's metrics follow (null in the rows of
    the runs without one)."""
    fields = [pa.field(n, t, nullable=False) for n, t in IDENTIFIERS]
    fields += [pa.field(param_column(p), pa.float64(), metadata={"unit": _UNITS[p]}) for p in parameters]
    for c in (*KIND_COLUMNS[kind], *(ESTIMATOR_METRICS.names if estimates else ())):
        if c in TEXT_RESULTS:
            fields.append(pa.field(c, pa.string(), nullable=False))
        else:
            fields.append(pa.field(c, pa.float64(), metadata={"unit": RESULT_UNITS[c]}))
    return pa.schema(fields, metadata={"format": FORMAT})


def rows_to_table(rows: Sequence[Mapping[str, Any]], specs: Sequence[CampaignSpec], schema: pa.Schema) -> pa.Table:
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


def chunk_to_part(table: pa.Table, specs: Sequence[CampaignSpec], schema: pa.Schema) -> pa.Table:
    """Check a chunk's table (:func:`quadctl.campaign.chunk.chunk_table`) against its specs and return it in the
    campaign's ``schema`` (the parameters no run of the chunk samples, and the estimator's metrics of a chunk
    without an IMU: null columns).

    Checked on arrays, once per chunk: one row per spec, in the specs' order, echoing their identifiers; a
    ``param_`` column non-null exactly for the runs whose spec samples it; every other column of the schema
    present, none unknown; statuses of :data:`STATUSES`. Raises ``ValueError`` describing the first mismatch.
    """
    if table.num_rows != len(specs):
        raise ValueError(f"the engine returned {table.num_rows} rows for {len(specs)} runs")
    prefix = param_column("")
    names = set(table.column_names)
    missing = [n for n in schema.names if n not in names and not n.startswith(prefix) and n not in ESTIMATOR_METRICS]
    extra = sorted(names - set(schema.names))
    if missing or extra:
        raise ValueError(f"the chunk of {specs[0].run_id} ..: missing columns {missing}, unexpected columns {extra}")
    identifiers = identifier_values(specs)
    for name, kind in IDENTIFIERS:
        expected = identifiers[name]
        if table.column(name).combine_chunks().equals(pa.array(expected, kind)):
            continue
        found = table.column(name).to_pylist()
        if found != expected:
            i = next(i for i, (a, b) in enumerate(zip(found, expected, strict=True)) if a != b)
            raise ValueError(f"row {i} of the chunk: {name} = {found[i]!r}, its spec ({specs[i].run_id}) has "
                             f"{expected[i]!r}")
    for name in schema.names:
        if name.startswith(prefix):
            sampled = np.array([name[len(prefix):] in s.sampled for s in specs], dtype=bool)
            present = (np.asarray(table.column(name).is_valid().to_numpy(zero_copy_only=False), dtype=bool)
                       if name in names else np.zeros(len(specs), dtype=bool))
            if not np.array_equal(sampled, present):
                i = int(np.flatnonzero(sampled != present)[0])
                raise ValueError(f"row of run {specs[i].run_id}: {name} is {'missing' if sampled[i] else 'unexpected'}")
    unknown = set(table.column("status").unique().to_pylist()) - set(STATUSES)
    if unknown:
        raise ValueError(f"the chunk of {specs[0].run_id} ..: status {sorted(map(str, unknown))} is not one of "
                         f"{STATUSES}")
    columns = [table.column(f.name).cast(f.type) if f.name in names else pa.nulls(len(specs), f.type)
               for f in schema]
    return pa.Table.from_arrays(columns, schema=schema)


def _check_row(row: Mapping[str, Any], spec: CampaignSpec, schema: pa.Schema) -> None:
    """A row carries the schema's keys (the param_ ones of its spec's sampled values only), echoes its
    spec's identifiers and has a known status; ValueError otherwise."""
    rid = spec.run_id
    prefix = param_column("")
    needed = [n for n in schema.names if (not n.startswith(prefix) or n[len(prefix):] in spec.sampled)
              and n not in ESTIMATOR_METRICS]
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


def campaign_schema(campaign: Campaign) -> pa.Schema:
    """The schema of a campaign's rows, as its manifest gives it (:func:`result_schema` of its sampled parameters,
    its kind, and the estimator's metrics when a scenario flies an IMU)."""
    estimates = any(s.disturbances.imu is not None for s in campaign.scenarios)
    return result_schema(campaign.uncertain_parameters, campaign.kind, estimates)


def manifest_estimates(manifest: Mapping[str, Any]) -> bool:
    """Whether a campaign's rows carry the estimator's metrics: a scenario of it flies an IMU (the manifest of
    a campaign without one, every manifest written before IMUs, gives the flight table's columns alone)."""
    return any("imu" in s for s in manifest["resolved"]["scenarios"])


def manifest_kind(manifest: Mapping[str, Any]) -> str:
    """The kind of the campaign of a (checked) manifest: its ``resolved.campaign.kind``, absent for a track one."""
    kind: str = manifest["resolved"]["campaign"].get("kind", DEFAULT_KIND)
    return kind


def check_manifest(manifest: Any, path: Path) -> dict[str, Any]:
    """``manifest`` (parsed from ``path``) if it is one this quadctl reads; StorageError naming what is wrong."""
    if not isinstance(manifest, dict):
        raise StorageError(f"{path}: a JSON {type(manifest).__name__}, not the object of a campaign manifest")
    if manifest.get("format") != FORMAT:
        found = manifest.get("format")
        shown = "missing" if found is None else repr(found)[:40]
        raise StorageError(f"{path}: format {shown}, this quadctl reads {FORMAT!r}")
    for key, ok, expected in MANIFEST_KEYS:
        value = _lookup(manifest, key)
        if value is _ABSENT:
            raise StorageError(f"{path}: the key {key} is missing (expected {expected})")
        if not ok(value):
            raise StorageError(f"{path}: {key} is not {expected}")
    kind = manifest_kind(manifest)
    if kind not in KINDS:
        raise StorageError(f"{path}: resolved.campaign.kind is not one of {', '.join(KINDS)}")
    if not set(manifest["resolved"]["campaign"]["metrics"]) <= set(numeric_results(kind)):
        raise StorageError(f"{path}: resolved.campaign.metrics are not all numeric columns of a campaign of kind "
                           f"{kind!r}")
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


def _open_part(part: Path, dictionary: Sequence[str] = ()) -> pq.ParquetFile:
    """The result part ``part`` opened (its footer read once, for its schema and then its columns; the
    text columns ``dictionary`` to be read as dictionaries); StorageError naming it if it is not a readable
    Parquet file."""
    if part.is_symlink() or not part.is_file():
        kind = "a symbolic link" if part.is_symlink() else "a folder" if part.is_dir() else "not a regular file"
        raise StorageError(f"{part}: {kind}, not a result part; move it away")
    try:
        return pq.ParquetFile(part, read_dictionary=list(dictionary) or None)
    except (OSError, pa.ArrowException):
        raise _not_parquet(part) from None


def _not_parquet(part: Path) -> StorageError:
    return StorageError(f"{part}: not a readable Parquet file (truncated or another program's); move it away to "
                        "rerun its runs")


def _schema_problem(found: pa.Schema, expected: pa.Schema) -> str:
    """What makes the columns ``found`` in a part differ from ``expected`` ('' if nothing does)."""
    names = set(found.names)
    missing = [n for n in expected.names if n not in names]
    unknown = sorted(names - set(expected.names))
    if missing or unknown:
        return "; ".join(f"{what} column(s) {', '.join(cols[:4])}{' ...' if len(cols) > 4 else ''}"
                         for what, cols in (("missing", missing), ("unknown", unknown)) if cols)
    wrong = [f"{n} is {found.field(n).type}, expected {expected.field(n).type}" for n in expected.names
             if found.field(n).type != expected.field(n).type]
    return "; ".join(wrong[:3])


def read_part(part: Path, schema: pa.Schema, columns: Sequence[str], as_codes: Sequence[str] = ()) -> pa.Table:
    """The ``columns`` of the part ``part``, checked against the campaign's ``schema``; StorageError otherwise.

    ``as_codes``: text columns read as dictionaries (a code a row, not a string: :func:`name_codes` reads
    them), on one thread, which halves the reading of a part of a few thousand rows for a streamed pass."""
    with _open_part(part, as_codes) as file:
        try:
            found = file.schema_arrow
        except (OSError, pa.ArrowException):
            raise _not_parquet(part) from None
        found = pa.schema([f.with_type(f.type.value_type) if f.name in as_codes and pa.types.is_dictionary(f.type)
                           else f for f in found])  # a text column read as a dictionary is still text
        problem = _schema_problem(found, schema)
        if problem:
            raise StorageError(f"{part}: not a part of this campaign ({problem}); move it away to rerun its runs")
        try:
            t = file.read(columns=list(columns), use_threads=not as_codes)
        except (OSError, pa.ArrowException):
            raise StorageError(f"{part}: unreadable result part (truncated?); move it away to rerun its runs"
                               ) from None
    nulls = [n for n in columns if not schema.field(n).nullable and t.column(n).null_count]
    if nulls:
        raise StorageError(f"{part}: empty values in column(s) {', '.join(nulls)}; move it away to rerun its runs")
    fields = [schema.field(n).with_type(pa.dictionary(pa.int32(), pa.string())) if n in as_codes else schema.field(n)
              for n in columns]
    return t.cast(pa.schema(fields, metadata=schema.metadata))


#: The order of the rows of :func:`read_results`: a stable key, whatever the order of the parts.
ROW_ORDER: tuple[str, ...] = ("controller", "scenario", "sample", "run_id")


def _check_unique(table: pa.Table, out: Path) -> None:
    if "run_id" not in table.column_names:
        return
    if pc.count_distinct(table.column("run_id"), mode="all").as_py() == table.num_rows:
        return  # the common case, without a Python string per row; else name the first repeat
    seen: set[str] = set()
    for rid in table.column("run_id").to_pylist():
        if rid in seen:
            raise StorageError(f"{out / RUNS}: run {rid} is in two parts; remove one of them")
        seen.add(rid)


def _wanted(schema: pa.Schema, columns: Sequence[str] | None, manifest: Path) -> list[str]:
    """The columns to read: ``columns`` (each one of the campaign's ``schema``), or all of them."""
    if columns is None:
        return list(schema.names)
    unknown = [c for c in columns if c not in schema.names]
    if unknown:
        raise StorageError(f"{manifest}: the campaign has no column(s) {', '.join(unknown)}")
    return list(columns)


def read_results(out: Path, columns: Sequence[str] | None = None) -> pa.Table:
    """Every row on disk, as one table (empty with the manifest's schema if none), sorted by :data:`ROW_ORDER`.

    Every part must have this campaign's columns with their types (another
    program's Parquet file, one of another campaign, a folder or a truncated
    file named like a part are refused, naming the part). The rows are sorted
    (by the columns of :data:`ROW_ORDER` that are read), so what is computed
    from them does not depend on the order the parts were written or read in:
    a resumed sweep and an uninterrupted one give identical summaries. Raises
    :class:`StorageError` if a part is unusable or repeats a run id.
    """
    out = Path(out)
    manifest = require_manifest(out)
    schema = result_schema(manifest["param_columns"], manifest_kind(manifest), manifest_estimates(manifest))
    names = _wanted(schema, columns, out / MANIFEST)
    tables = [read_part(part, schema, names) for part in part_files(out)]
    subset = pa.schema([schema.field(c) for c in names], metadata=schema.metadata)
    table = pa.concat_tables(tables) if tables else subset.empty_table()
    _check_unique(table, out)
    keys = [(k, "ascending") for k in ROW_ORDER if k in names]
    return table.sort_by(keys) if keys and table.num_rows > 1 else table


def name_codes(column: pa.ChunkedArray | pa.Array, names: Sequence[str]) -> np.ndarray:
    """The index in ``names`` of each value of the text column ``column`` (-1 where it is none of them, or
    null), as int64: a group key without a Python string per row. A dictionary column's values are looked up
    once each, in its dictionary."""
    if pa.types.is_dictionary(column.type):
        array = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
        known = name_codes(array.dictionary, names)
        indices = np.asarray(pc.fill_null(array.indices, -1).to_numpy(zero_copy_only=False), dtype=np.int64)
        return np.where(indices >= 0, known[np.maximum(indices, 0)] if known.size else -1, -1)
    codes = pc.index_in(column, value_set=pa.array(list(names), type=pa.string()))
    return np.asarray(pc.fill_null(codes, -1).to_numpy(zero_copy_only=False), dtype=np.int64)


def succeeded(table: pa.Table) -> np.ndarray:
    """Whether each row's ``status`` is ``"ok"`` (False where null), as booleans (a dictionary column too)."""
    return name_codes(table.column("status"), [STATUS_OK]) == 0


def make_manifest(campaign: Campaign) -> dict[str, Any]:
    """The manifest of a campaign: what identifies it (``sources``: the campaign file's hash and those of
    the files it uses, plugins included), the campaign resolved, the file's text and the plugins' records
    with their text (so that ``quadctl sweep-show`` can replay a run)."""
    from quadctl.controllers.registry import plugins_for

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
        self.schema = result_schema(self.manifest["param_columns"], manifest_kind(self.manifest),
                                    manifest_estimates(self.manifest))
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
        if self._lock_fd is None and out.is_dir():
            probe_lock(out)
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
        runs = self.out / RUNS
        if runs.is_symlink():
            raise StorageError(f"{runs}: a symbolic link; a sweep writes its parts inside its folder only")
        runs.mkdir(parents=True, exist_ok=True)
        self._lock_fd, note = take_lock(self.out)
        self.notes += [note] if note else []
        try:
            if self.check() is None:
                atomic_write_json(self.out / MANIFEST, self.manifest)
            for folder in (self.out, runs):  # temporary files of a sweep killed while writing
                for stale in folder.glob(".*.tmp"):
                    stale.unlink()
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        if self._lock_fd is not None:
            release_lock(self._lock_fd)
            self._lock_fd = None

    def write_part(self, rows: pa.Table | Sequence[Mapping[str, Any]], specs: Sequence[CampaignSpec]) -> Path:
        """Check a chunk's rows (a chunk's table: :func:`chunk_to_part`; dicts: :func:`rows_to_table`) and write
        them as one new part, atomically."""
        return self.write_table(chunk_to_part(rows, specs, self.schema) if isinstance(rows, pa.Table)
                                else rows_to_table(rows, specs, self.schema))

    def write_table(self, table: pa.Table) -> Path:
        """Write a chunk's table of rows (:func:`chunk_to_part` or :func:`rows_to_table`, this campaign's schema)
        as one new part, atomically and flushed to disk; its path."""
        if self._lock_fd is None:
            raise RuntimeError("ResultStore.write_table outside its with block")
        if table.schema != self.schema:
            raise ValueError("the chunk's table does not have the campaign's schema")
        self._parts += 1
        path = self.out / RUNS / f"part-{self._session}-{self._parts:05d}.parquet"
        atomic_write(path, lambda p: pq.write_table(table, p), durable=True)
        return path


__all__ = [
    "FORMAT",
    "IDENTIFIERS",
    "MANIFEST",
    "RESULT_UNITS",
    "ROW_ORDER",
    "RUNS",
    "STATUSES",
    "TEXT_RESULTS",
    "ResultStore",
    "StorageError",
    "check_manifest",
    "campaign_schema",
    "chunk_to_part",
    "make_manifest",
    "manifest_kind",
    "name_codes",
    "param_column",
    "part_files",
    "read_part",
    "read_manifest",
    "read_results",
    "require_manifest",
    "result_schema",
    "rows_to_table",
    "succeeded",
]
