"""The campaign store on its own: rows in and out of Parquet parts, the manifest, the folder checks, the lock.

No flight is flown: the rows are made here from the runs' specs (the engine's contract is one row per
spec with the schema's columns), so each property of the store is tested apart from the engine.
"""

from __future__ import annotations

import json
import math
import os
import socket
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from quadctl.campaign.config import Campaign, campaign_from_dict
from quadctl.campaign.runs import build_run_specs
from quadctl.campaign.storage import (
    MANIFEST,
    ROW_ORDER,
    ResultStore,
    StorageError,
    make_manifest,
    read_results,
    result_schema,
    rows_to_table,
)
from quadctl.files import parse_toml
from quadctl.folder_lock import LOCK, FolderError, probe_lock, release_lock, take_lock
from quadctl.sim.spec import IDENTIFIERS, PARAM_PREFIX, RESULT_COLUMNS, RunSpec

TOML = """[campaign]
name = "unit"
controllers = ["lqr", "pid"]
samples = 3
duration = 0.1
dt = 0.01
transient_s = 0.05

[[scenario]]
name = "heavy"
[scenario.uncertainty]
mass = { dist = "uniform", low = 0.9, high = 1.1, relative = true }

[[scenario]]
name = "nominal"
samples = 2
"""


def _campaign(tmp_path: Path, text: str = TOML) -> Campaign:
    raw = parse_toml(text, tmp_path / "c.toml", "campaign file")
    return campaign_from_dict(raw, tmp_path, {"campaign": str(hash(text))})


def _row(spec: RunSpec, value: float = 1.0, status: str = "ok") -> dict[str, Any]:
    """A row as the engine returns it: identifiers, sampled values, outcome, every metric."""
    row: dict[str, Any] = {name: getattr(spec, name) for name in IDENTIFIERS}
    row.update({PARAM_PREFIX + k: v for k, v in spec.sampled.items()})
    for col in RESULT_COLUMNS:
        row[col] = value
    row.update({"status": status, "cause": "" if status == "ok" else "tilt_envelope", "reason": ""})
    return row


@pytest.fixture
def campaign(tmp_path: Path) -> Campaign:
    return _campaign(tmp_path)


def test_rows_written_in_parts_read_back_equal_and_in_a_stable_order(tmp_path: Path, campaign: Campaign) -> None:
    specs = build_run_specs(campaign)
    assert len(specs) == campaign.run_count == 2 * (3 + 2)
    out = tmp_path / "out"
    with ResultStore(out, make_manifest(campaign)) as store:
        half = len(specs) // 2
        store.write_part([_row(s, float(i)) for i, s in enumerate(specs[half:], half)], specs[half:])  # later first
        store.write_part([_row(s, float(i)) for i, s in enumerate(specs[:half])], specs[:half])
    from quadctl.campaign.resume import read_done

    assert read_done(out, campaign, store.schema).count() == len(specs)
    table = read_results(out)
    assert table.num_rows == len(specs)
    keys = [tuple(r[k] for k in ROW_ORDER) for r in table.to_pylist()]
    assert keys == sorted(keys)
    by_id = {r["run_id"]: r for r in table.to_pylist()}
    for i, s in enumerate(specs):
        r = by_id[s.run_id]
        assert r["velocity_rms"] == float(i) and r["seed"] == s.seed
        if s.scenario == "heavy":  # the sampled plant's value, in its param_ column
            assert r["param_mass"] == pytest.approx(s.plant.mass)
        else:
            assert r["param_mass"] is None
    assert read_results(out, columns=["run_id"]).column_names == ["run_id"]


@pytest.mark.parametrize("damage", ["missing", "extra", "identifier", "status", "twice", "foreign", "count"])
def test_rows_that_break_the_engine_contract_are_refused(campaign: Campaign, damage: str) -> None:
    specs = build_run_specs(campaign)[:3]
    rows = [_row(s) for s in specs]
    if damage == "missing":
        del rows[1]["velocity_rms"]
    elif damage == "extra":
        rows[1]["surprise"] = 1.0
    elif damage == "identifier":
        rows[1]["seed"] += 1
    elif damage == "status":
        rows[1]["status"] = "maybe"
    elif damage == "twice":
        rows[2] = dict(rows[1])
    elif damage == "foreign":
        rows[1]["run_id"] = "lqr/nowhere/00000"
    else:
        rows = rows[:2]
    with pytest.raises(ValueError):
        rows_to_table(rows, specs, result_schema(campaign.uncertain_parameters))


def test_a_folder_of_another_campaign_or_of_other_files_is_refused_before_writing(tmp_path: Path) -> None:
    first = _campaign(tmp_path)
    out = tmp_path / "out"
    with ResultStore(out, make_manifest(first)):
        pass
    other = _campaign(tmp_path, TOML.replace("samples = 3", "samples = 4"))
    before = sorted(p.name for p in out.iterdir())
    with pytest.raises(StorageError, match="holds the results of another campaign: campaign file"):
        ResultStore(out, make_manifest(other)).check()
    assert sorted(p.name for p in out.iterdir()) == before
    stranger = tmp_path / "stranger"
    stranger.mkdir()
    (stranger / "notes.txt").write_text("mine", encoding="utf-8")
    with pytest.raises(StorageError, match="not empty and holds no campaign manifest"):
        ResultStore(stranger, make_manifest(first)).check()
    fresh = tmp_path / "killed-at-start"  # what a sweep killed before its manifest leaves
    (fresh / "runs").mkdir(parents=True)
    (fresh / "runs" / ".part-x.parquet.tmp").write_bytes(b"")
    (fresh / LOCK).write_bytes(b"")
    assert ResultStore(fresh, make_manifest(first)).check() is None
    with ResultStore(fresh, make_manifest(first)):
        assert not list((fresh / "runs").glob(".*.tmp"))  # the dead sweep's temporary file is cleared
    assert json.loads((fresh / MANIFEST).read_text(encoding="utf-8"))["campaign"] == "unit"


def test_parts_that_are_not_this_campaigns_are_named(tmp_path: Path, campaign: Campaign) -> None:
    specs = build_run_specs(campaign)
    out = tmp_path / "out"
    with ResultStore(out, make_manifest(campaign)) as store:
        store.write_part([_row(specs[0])], [specs[0]])
        with pytest.raises(RuntimeError):
            ResultStore(out, make_manifest(campaign)).write_part([_row(specs[1])], [specs[1]])
    foreign = out / "runs" / "part-zz-00001.parquet"
    pq.write_table(pa.table({"x": [1.0]}), foreign)
    with pytest.raises(StorageError, match=f"{foreign}: not a part of this campaign"):
        read_results(out)
    foreign.write_bytes(b"PAR1 truncated")
    with pytest.raises(StorageError, match="not a readable Parquet file"):
        read_results(out)
    foreign.unlink()
    twin = out / "runs" / "part-zz-00002.parquet"
    twin.write_bytes(next((out / "runs").glob("part-*.parquet")).read_bytes())
    with pytest.raises(StorageError, match=f"run {specs[0].run_id} is in two parts"):
        read_results(out)


def test_a_part_of_empty_values_in_a_required_column_is_refused(tmp_path: Path, campaign: Campaign) -> None:
    specs = build_run_specs(campaign)[:1]
    out = tmp_path / "out"
    with ResultStore(out, make_manifest(campaign)) as store:
        store.write_part([_row(specs[0], math.nan)], specs)
    table = pq.read_table(next((out / "runs").glob("part-*.parquet")))
    i = table.schema.get_field_index("status")
    pq.write_table(table.set_column(i, pa.field("status", pa.string()), pa.array([None], pa.string())),
                   next((out / "runs").glob("part-*.parquet")))
    with pytest.raises(StorageError, match="empty values in column"):
        read_results(out)


# --------------------------------------------------------------------------- the lock
def test_the_lock_is_one_command_at_a_time_and_records_its_owner(tmp_path: Path) -> None:
    fd, note = take_lock(tmp_path, command="tune")
    try:
        assert note == ""
        record = json.loads((tmp_path / LOCK).read_text(encoding="utf-8"))
        assert record["command"] == "tune" and record["pid"] == os.getpid()
        with pytest.raises(FolderError, match=f"another tune is writing to {tmp_path}: process {os.getpid()}"):
            probe_lock(tmp_path)
        with pytest.raises(FolderError, match="another tune is writing to"):
            take_lock(tmp_path)
    finally:
        release_lock(fd)
    assert (tmp_path / LOCK).read_bytes() == b""  # the record cleared on release
    probe_lock(tmp_path)


def test_a_stale_lock_of_this_host_is_taken_over_one_of_another_host_is_refused(tmp_path: Path) -> None:
    dead = 2**22 + 12345  # above the default pid_max: no such process
    (tmp_path / LOCK).write_text(json.dumps({"command": "sweep", "pid": dead, "host": socket.gethostname(),
                                             "started": "then"}), encoding="utf-8")
    fd, note = take_lock(tmp_path)
    release_lock(fd)
    assert f"took over the stale lock {tmp_path / LOCK} of process {dead}" in note and "no longer running" in note
    (tmp_path / LOCK).write_text(json.dumps({"command": "tune", "pid": 1, "host": "elsewhere", "started": "then"}),
                                 encoding="utf-8")
    with pytest.raises(FolderError, match="was taken by process 1 on elsewhere .* if that tune no longer runs"):
        take_lock(tmp_path)


def test_a_link_in_place_of_the_lock_is_never_followed(tmp_path: Path) -> None:
    target = tmp_path / "elsewhere"
    target.write_text("precious", encoding="utf-8")
    folder = tmp_path / "out"
    folder.mkdir()
    (folder / LOCK).symlink_to(target)
    with pytest.raises(FolderError, match="a symbolic link where the folder's lock file should be"):
        take_lock(folder)
    assert target.read_text(encoding="utf-8") == "precious"
