"""A campaign's result folder and its Dask cluster under hostile conditions.

Result folders edited by hand or by another program (parts of another
schema, a folder named like a part, a truncated part), summaries that must
not depend on the order of the parts, symbolic links planted in the folder,
the lock of a folder shared by several sweeps, and scheduler addresses and
clusters that are not usable. Every case is small (one controller, 1 s
flights) and takes well under a second, but for the one with a real Dask
cluster (the session fixture ``dask_cluster``).
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import time
from collections.abc import Callable
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from quadctl.cli import main
from quadctl.cluster import check_scheduler_address, connect_timeout, load_dask_config
from quadctl.errors import ConfigError

pytestmark = pytest.mark.integration

CAMPAIGN = """[campaign]
name = "c"
controllers = ["lqr"]
samples = 3
seed = 5
duration = 1.0
dt = 0.002
transient_s = 0.5
[[scenario]]
name = "nominal"
samples = 1
[[scenario]]
name = "heavy"
[scenario.uncertainty]
mass = { dist = "uniform", low = 0.9, high = 1.3, relative = true }
"""
RUNS = 1 + 3


@pytest.fixture(scope="module")
def campaign_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("campaign") / "c.toml"
    path.write_text(CAMPAIGN, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def swept(campaign_file: Path) -> Path:
    """A finished sweep of CAMPAIGN, one part per run, made in this process."""
    from quadctl.campaign.config import load_campaign
    from quadctl.campaign.runs import build_run_specs
    from quadctl.campaign.storage import ResultStore, make_manifest
    from quadctl.sim.batch import simulate_batch

    campaign = load_campaign(campaign_file)
    specs = build_run_specs(campaign)
    rows = simulate_batch(specs)
    out = campaign_file.parent / "out"
    with ResultStore(out, make_manifest(campaign)) as store:
        for row, spec in zip(rows, specs, strict=True):
            store.write_part([row], [spec])
    return out


@pytest.fixture
def folder(swept: Path, tmp_path: Path) -> Path:
    """A copy of the finished sweep's folder, to damage."""
    return Path(shutil.copytree(swept, tmp_path / "out", symlinks=True))


def _one_line(capsys: pytest.CaptureFixture[str], *needles: str) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("quadctl: error: "), err
    assert "Traceback" not in err and "internal error" not in err, err
    for needle in needles:
        assert needle in lines[0], (needle, err)
    return lines[0]


# --------------------------------------------------------------------------- the scheduler's address
@pytest.mark.parametrize("address", ["tcp://127.0.0.1:8786", "tls://scheduler.example.org:8786", "localhost:1",
                                     "tcp://[::1]:65535", "inproc://10.0.0.1/123/1", " tcp://h-1.lab:8786 "])
def test_scheduler_addresses_accepted(address: str) -> None:
    assert check_scheduler_address(address) == address.strip()


@pytest.mark.parametrize(("address", "why"), [
    ("", "an empty address"), ("   ", "an empty address"), ("not-an-address", "no port"),
    ("http://127.0.0.1:8786", "http:// is not a protocol"), ("udp://h:1", "udp:// is not a protocol"),
    ("tcp://127.0.0.1", "no port"), ("tcp://:8786", "no port"), ("tcp://h:0", "the port '0'"),
    ("tcp://h:99999", "the port '99999'"), ("tcp://h:-1", "the port '-1'"), ("tcp://h:80/x", "the port '80/x'"),
    ("tcp://bad host:1", "'bad host' is not a host"), ("inproc://", "inproc:// is not a protocol"),
])
def test_scheduler_addresses_refused(address: str, why: str) -> None:
    with pytest.raises(ConfigError, match="tcp://HOST:PORT, tls://HOST:PORT or HOST:PORT") as err:
        check_scheduler_address(address)
    assert why in str(err.value) and repr(address) in str(err.value)


@pytest.mark.parametrize("address", ["", "not-an-address", "http://127.0.0.1:8786", "tcp://127.0.0.1:0",
                                     "tcp://127.0.0.1:99999"])
def test_a_bad_address_is_refused_at_once(address: str, campaign_file: Path, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    from quadctl.cli import build_parser

    build_parser()  # its imports, paid once per process, are not the check's time
    t0 = time.perf_counter()
    code = main(["sweep", str(campaign_file), "--out", str(tmp_path / "new"), "--scheduler", address])
    assert code == 2 and time.perf_counter() - t0 < 1.0
    _one_line(capsys, "--scheduler", repr(address), "expected tcp://HOST:PORT")
    assert not (tmp_path / "new").exists()


def test_cluster_options_need_a_scheduler(campaign_file: Path, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sweep", str(campaign_file), "--out", str(tmp_path / "new"), "--wait-workers", "5"]) == 2
    _one_line(capsys, "--wait-workers", "give --scheduler ADDRESS too")
    assert not (tmp_path / "new").exists()


def test_connect_timeout_is_10_s_unless_the_dask_config_says(monkeypatch: pytest.MonkeyPatch) -> None:
    import dask.config

    with dask.config.set({"distributed.comm.timeouts.connect": "30s"}):
        assert connect_timeout() == 10.0
    with dask.config.set({"distributed.comm.timeouts.connect": "2s"}):
        assert connect_timeout() == 2.0
    with dask.config.set({"quadctl.scheduler.connect-timeout": "45s"}):
        assert connect_timeout() == 45.0


def test_a_dask_config_file_is_merged_or_refused_in_one_line(tmp_path: Path) -> None:
    import dask.config

    good = tmp_path / "dask.yaml"
    good.write_text("quadctl:\n  scheduler:\n    connect-timeout: 7s\n", encoding="utf-8")
    with dask.config.set({}):
        load_dask_config(good)
        assert connect_timeout() == 7.0
    for name, data, needle in [("bad.yaml", b"a: [1, 2\n", "not valid YAML"),
                               ("list.yaml", b"- 1\n- 2\n", "expected a mapping"),
                               ("bin.yaml", bytes(range(256)), "not a UTF-8 text file")]:
        (tmp_path / name).write_bytes(data)
        with pytest.raises(ConfigError, match=needle):
            load_dask_config(tmp_path / name)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_a_scheduler_that_does_not_answer_is_named_after_the_timeout(
        campaign_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import dask.config

    address = f"tcp://127.0.0.1:{_free_port()}"
    with dask.config.set({"quadctl.scheduler.connect-timeout": "0.5s"}):
        assert main(["sweep", str(campaign_file), "--out", str(tmp_path / "new"), "--scheduler", address]) == 2
    _one_line(capsys, f"--scheduler {address}: cannot connect to the Dask scheduler within 0.5 s")
    assert not (tmp_path / "new").exists()


def test_a_scheduler_without_workers_is_waited_for_then_refused(
        campaign_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from distributed import LocalCluster

    with LocalCluster(n_workers=0, processes=False, dashboard_address=":0") as cluster:
        t0 = time.perf_counter()
        code = main(["sweep", str(campaign_file), "--out", str(tmp_path / "new"), "--scheduler",
                     cluster.scheduler_address, "--wait-workers", "0.5"])
        elapsed = time.perf_counter() - t0
    err = capsys.readouterr().err
    assert code == 2 and 0.5 <= elapsed < 5.0, (code, elapsed, err)
    assert "waiting up to 0.5 s for a worker to join the Dask scheduler" in err
    assert err.strip().splitlines()[-1].startswith("quadctl: error: --scheduler ")
    assert "no worker joined the scheduler in 0.5 s" in err and "--wait-workers" in err
    assert not (tmp_path / "new").exists()


# --------------------------------------------------------------------------- parts edited by another program
def _first_part(folder: Path) -> Path:
    return min((folder / "runs").glob("part-*.parquet"))


def _rewrite(part: Path, edit: Callable[[pa.Table], pa.Table]) -> None:
    pq.write_table(edit(pq.read_table(part)), part)


def _drop(name: str) -> Callable[[pa.Table], pa.Table]:
    return lambda t: t.drop_columns([name])


def _retype(name: str, kind: pa.DataType) -> Callable[[pa.Table], pa.Table]:
    return lambda t: t.set_column(t.schema.get_field_index(name), name, t.column(name).cast(kind))


def _add(name: str) -> Callable[[pa.Table], pa.Table]:
    return lambda t: t.append_column(name, pa.array([1.0] * t.num_rows))


def _null_status(t: pa.Table) -> pa.Table:
    i = t.schema.get_field_index("status")
    return t.set_column(i, pa.field("status", pa.string()), pa.array([None] * t.num_rows, pa.string()))


PART_EDITS: list[tuple[str, Callable[[pa.Table], pa.Table], str]] = [
    ("missing-metric", _drop("velocity_rms"), "missing column(s) velocity_rms"),
    ("missing-parameter", _drop("param_mass"), "missing column(s) param_mass"),
    ("unknown-metric", _add("speed_score"), "unknown column(s) speed_score"),
    ("unknown-parameter", _add("param_wings"), "unknown column(s) param_wings"),
    ("metric-as-text", _retype("velocity_rms", pa.string()), "velocity_rms is string, expected double"),
    ("sample-as-float", _retype("sample", pa.float64()), "sample is double, expected int64"),
    ("empty-status", _null_status, "empty values in column(s) status"),
]


@pytest.mark.parametrize(("edit", "needle"), [(e, n) for _, e, n in PART_EDITS], ids=[i for i, _, _ in PART_EDITS])
def test_a_part_of_another_schema_is_named(edit: Callable[[pa.Table], pa.Table], needle: str, folder: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    part = _first_part(folder)
    _rewrite(part, edit)
    assert main(["sweep-summary", str(folder)]) == 2
    _one_line(capsys, f"{part}: ", needle)
    assert not (folder / "summary.txt").exists()


@pytest.mark.parametrize("damage", ["truncated", "empty", "folder", "link"])
def test_an_unreadable_part_is_named(damage: str, folder: Path, campaign_file: Path, tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    part = _first_part(folder)
    data = part.read_bytes()
    part.unlink()
    if damage == "truncated":
        part.write_bytes(data[: len(data) // 2])
    elif damage == "empty":
        part.write_bytes(b"")
    elif damage == "folder":
        (part / "x").mkdir(parents=True)
    else:
        (tmp_path / "elsewhere.parquet").write_bytes(data)
        part.symlink_to(tmp_path / "elsewhere.parquet")
    for argv in (["sweep-summary", str(folder)], ["sweep", str(campaign_file), "--out", str(folder)]):
        assert main(argv) == 2
        _one_line(capsys, f"{part}: ", "move it away")


# --------------------------------------------------------------------------- summaries in any order
#: Metric values whose mean in float64 depends on the order of the sum: (1 + 1e16) - 1e16 = 0, (-1e16 + 1e16) + 1 = 1.
ADVERSARIAL = (1.0, 1e16, -1e16)


def _constant(name: str, value: float) -> Callable[[pa.Table], pa.Table]:
    def edit(t: pa.Table) -> pa.Table:
        i = t.schema.get_field_index(name)
        return t.set_column(i, t.schema.field(name), pa.array([value] * t.num_rows, pa.float64()))
    return edit


class _NoFigure:
    """Stands for the summary's figure where only the tables are compared (matplotlib takes seconds)."""

    def savefig(self, path: Path, **_: object) -> None:
        Path(path).write_bytes(b"figure")


def test_summaries_do_not_depend_on_the_order_of_the_parts(folder: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The same rows in parts named in another order (as a resumed sweep writes them): byte-identical files."""
    monkeypatch.setattr("quadctl.figures.render_matplotlib.to_matplotlib", lambda *a, **k: _NoFigure())
    for part in (folder / "runs").glob("part-*.parquet"):  # values whose float sum depends on the order
        t = pq.read_table(part)
        if t.column("scenario")[0].as_py() == "heavy":
            value = ADVERSARIAL[t.column("sample")[0].as_py()]
            _rewrite(part, _constant("velocity_rms", value))
    assert main(["sweep-summary", str(folder)]) == 0
    first = {n: (folder / n).read_bytes() for n in ("summary.txt", "summary.csv", "summary.json")}
    parts = sorted((folder / "runs").glob("part-*.parquet"))
    assert len(parts) == RUNS
    names = [p.name for p in parts]
    for p, name in zip(parts, reversed(names), strict=True):  # the last run's part is now read first
        p.rename(p.with_name("." + name + ".renaming"))
    for p in (folder / "runs").glob(".*.renaming"):
        p.rename(p.with_name(p.name[1:-len(".renaming")]))
    merged = pa.concat_tables([pq.read_table(p) for p in sorted((folder / "runs").glob("part-*.parquet"))])
    assert merged.column("run_id").to_pylist() != sorted(merged.column("run_id").to_pylist())
    assert main(["sweep-summary", str(folder)]) == 0
    assert {n: (folder / n).read_bytes() for n in first} == first


def test_summarize_sorts_the_rows_before_reducing(folder: Path) -> None:
    from quadctl.campaign.storage import read_results
    from quadctl.campaign.summary import summarize

    table = read_results(folder)
    heavy = [i for i, s in enumerate(table.column("scenario").to_pylist()) if s == "heavy"]
    values = table.column("velocity_rms").to_pylist()
    for i, v in zip(heavy, ADVERSARIAL, strict=True):
        values[i] = v
    table = table.set_column(table.schema.get_field_index("velocity_rms"), table.schema.field("velocity_rms"),
                             pa.array(values, pa.float64()))
    metrics = ["velocity_rms", "position_error_rms", "max_tilt_deg"]
    one = summarize(table, ["lqr"], ["nominal", "heavy"], metrics)
    assert one[1]["metrics"]["velocity_rms"]["mean"] == 0.0  # 1 + 1e16 - 1e16, in the rows' sorted order
    shuffled = table.take(pa.array([3, 2, 1, 0]))  # -1e16 first: 1/3 if summed in this order
    assert summarize(shuffled, ["lqr"], ["nominal", "heavy"], metrics) == one


# --------------------------------------------------------------------------- links and the lock
def test_sweep_summary_replaces_a_planted_link_instead_of_writing_through_it(
        folder: Path, tmp_path: Path) -> None:
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me\n", encoding="utf-8")
    for name in ("summary.txt", "summary.csv", "summary.json", "summary.png"):
        (folder / name).unlink(missing_ok=True)
        (folder / name).symlink_to(victim)
    assert main(["sweep-summary", str(folder)]) == 0
    assert victim.read_text(encoding="utf-8") == "keep me\n"
    for name in ("summary.txt", "summary.csv", "summary.json", "summary.png"):
        assert not (folder / name).is_symlink() and (folder / name).stat().st_size > 0


def test_atomic_write_replaces_a_link(tmp_path: Path) -> None:
    from quadctl.files import atomic_write_text

    victim = tmp_path / "victim"
    victim.write_text("keep", encoding="utf-8")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "f.txt").symlink_to(victim)
    atomic_write_text(tmp_path / "out" / "f.txt", "new")
    assert victim.read_text(encoding="utf-8") == "keep"
    assert (tmp_path / "out" / "f.txt").read_text(encoding="utf-8") == "new"
    assert not (tmp_path / "out" / "f.txt").is_symlink()
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["f.txt"]


def _unfinished(folder: Path) -> None:
    _first_part(folder).unlink()  # the sweep would run again


def test_a_lock_that_is_a_link_is_refused_and_nothing_is_created_outside(
        folder: Path, campaign_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _unfinished(folder)
    target = tmp_path / "outside.lock"
    (folder / ".lock").unlink()
    (folder / ".lock").symlink_to(target)
    assert main(["sweep", str(campaign_file), "--out", str(folder), "--workers", "1"]) == 2
    _one_line(capsys, f"{folder / '.lock'}: a symbolic link")
    assert not target.exists()


def test_a_lock_that_is_a_folder_is_refused(folder: Path, campaign_file: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    _unfinished(folder)
    (folder / ".lock").unlink()
    (folder / ".lock").mkdir()
    assert main(["sweep", str(campaign_file), "--out", str(folder), "--workers", "1"]) == 2
    _one_line(capsys, f"{folder / '.lock'}: cannot open the lock file")


def test_runs_that_is_a_link_is_refused(folder: Path, campaign_file: Path, tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    _unfinished(folder)
    moved = Path(shutil.move(str(folder / "runs"), str(tmp_path / "runs-elsewhere")))
    (folder / "runs").symlink_to(moved)
    before = sorted(p.name for p in moved.iterdir())
    assert main(["sweep", str(campaign_file), "--out", str(folder), "--workers", "1"]) == 2
    _one_line(capsys, "runs: a symbolic link")
    assert sorted(p.name for p in moved.iterdir()) == before


def test_a_held_lock_names_its_owner_at_once(folder: Path, campaign_file: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    from quadctl.folder_lock import release_lock, take_lock

    _unfinished(folder)
    fd, note = take_lock(folder)
    try:
        t0 = time.perf_counter()
        assert main(["sweep", str(campaign_file), "--out", str(folder), "--workers", "1"]) == 2
        assert time.perf_counter() - t0 < 2.0
    finally:
        release_lock(fd)
    line = _one_line(capsys, f"another sweep is writing to {folder}", f"process {os.getpid()} on "
                     f"{socket.gethostname()}", f"holds {folder / '.lock'}")
    assert note == "" and "started 20" in line
    assert (folder / ".lock").read_bytes() == b""  # released: the record cleared


def test_workers_of_a_killed_sweep_do_not_keep_its_folder_locked(tmp_path: Path) -> None:
    """The local workers are forked from the sweep, lock fd and all: they close their copy at once, so that
    when the sweep alone is killed (SIGKILL), the next sweep can take the folder while they still run."""
    import signal
    import sys

    from processes import start, stop_group

    from quadctl.folder_lock import probe_lock

    slow = tmp_path / "slow.toml"
    slow.write_text(CAMPAIGN.replace("samples = 3", "samples = 400").replace("duration = 1.0", "duration = 4.0"),
                    encoding="utf-8")
    out = tmp_path / "out"
    p = start([sys.executable, "-m", "quadctl.cli", "sweep", str(slow), "--out", str(out), "--workers", "2",
               "--chunk-size", "1"], dict(os.environ))
    try:
        deadline = time.monotonic() + 120.0
        while not list((out / "runs").glob("part-*.parquet")) and time.monotonic() < deadline:
            time.sleep(0.05)
        children = Path(f"/proc/{p.pid}/task/{p.pid}/children").read_text().split()
        assert len(children) == 2, children  # the two workers, busy with chunks
        os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=30)
        probe_lock(out)  # raises FolderError if a process still holds the lock
        alive = []
        for pid in children:
            try:
                os.kill(int(pid), 0)
                alive.append(pid)
            except ProcessLookupError:
                pass
        assert alive, "the workers had exited before the lock was probed: the check proved nothing"
    finally:
        stop_group(p)


def _dead_pid() -> int:
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True,
                       check=True)
    return int(p.stdout)


def test_a_stale_lock_of_this_host_is_taken_over_with_a_note(folder: Path, campaign_file: Path) -> None:
    from quadctl.campaign.config import load_campaign
    from quadctl.campaign.storage import ResultStore, make_manifest

    pid = _dead_pid()
    record = {"pid": pid, "host": socket.gethostname(), "started": "2026-01-01T00:00:00+0000"}
    (folder / ".lock").write_text(json.dumps(record), encoding="utf-8")  # as a killed sweep leaves it
    with ResultStore(folder, make_manifest(load_campaign(campaign_file))) as store:
        assert len(store.notes) == 1
        assert store.notes[0].startswith(f"took over the stale lock {folder / '.lock'} of process {pid} on ")
        assert store.notes[0].endswith("no longer running")
        assert json.loads((folder / ".lock").read_text(encoding="utf-8"))["pid"] == os.getpid()
    assert (folder / ".lock").read_bytes() == b""


def test_a_lock_left_by_another_host_is_refused(folder: Path, campaign_file: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    _unfinished(folder)
    record = {"pid": 4242, "host": "elsewhere.example.org", "started": "2026-01-01T00:00:00+0000"}
    (folder / ".lock").write_text(json.dumps(record), encoding="utf-8")
    before = (folder / ".lock").read_bytes()
    assert main(["sweep", str(campaign_file), "--out", str(folder), "--workers", "1"]) == 2
    _one_line(capsys, "process 4242 on elsewhere.example.org", "if that sweep no longer runs, delete")
    assert (folder / ".lock").read_bytes() == before


def test_a_lock_file_of_garbage_is_taken(folder: Path) -> None:
    from quadctl.folder_lock import release_lock, take_lock

    (folder / ".lock").write_bytes(bytes(range(256)) * 40)
    fd, note = take_lock(folder)
    try:
        owner = json.loads((folder / ".lock").read_text(encoding="utf-8"))
        assert owner["pid"] == os.getpid() and owner["host"] == socket.gethostname() and note == ""
    finally:
        release_lock(fd)


# --------------------------------------------------------------------------- manifests edited by hand
def _set(key: str, value: object) -> Callable[[dict[str, object]], None]:
    def edit(manifest: dict[str, object]) -> None:
        *path, last = key.split(".")
        where: object = manifest
        for k in path:
            where = where[k]  # type: ignore[index]
        if value is _DELETE:
            del where[last]  # type: ignore[attr-defined]
        else:
            where[last] = value  # type: ignore[index]
    return edit


_DELETE = object()

MANIFEST_EDITS: list[tuple[str, str, object, str]] = [
    ("format-other", "format", "quadctl-campaign/1", "format 'quadctl-campaign/1', this quadctl reads"),
    ("format-number", "format", 3, "format 3, this quadctl reads"),
    ("format-missing", "format", _DELETE, "format missing, this quadctl reads"),
    ("runs-text", "runs", "many", "runs is not the number of runs"),
    ("runs-negative", "runs", -1, "runs is not the number of runs"),
    ("runs-bool", "runs", True, "runs is not the number of runs"),
    ("sources-list", "sources", [1], "sources is not the hashes"),
    ("param-unknown", "param_columns", ["wings"], "param_columns is not a list of the vehicle's parameter names"),
    ("param-number", "param_columns", 7, "param_columns is not a list"),
    ("metric-unknown", "resolved.campaign.metrics", ["speed"], "resolved.campaign.metrics is not a list of metric"),
    ("controllers-missing", "resolved.campaign.controllers", _DELETE,
     "the key resolved.campaign.controllers is missing"),
    ("resolved-missing", "resolved", _DELETE, "the key resolved.campaign.controllers is missing"),
    ("scenarios-names", "resolved.scenarios", [{"name": 1}], "resolved.scenarios is not a list of scenarios"),
    ("campaign-empty", "campaign", "", "campaign is not the campaign's name"),
]


@pytest.mark.parametrize(("key", "value", "needle"), [(k, v, n) for _, k, v, n in MANIFEST_EDITS],
                         ids=[i for i, *_ in MANIFEST_EDITS])
def test_a_manifest_with_a_wrong_key_is_named(key: str, value: object, needle: str, folder: Path,
                                              campaign_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = folder / "manifest.json"
    manifest = json.loads(path.read_text(encoding="utf-8"))
    _set(key, value)(manifest)
    path.write_text(json.dumps(manifest), encoding="utf-8")
    for argv in (["sweep-summary", str(folder)], ["sweep", str(campaign_file), "--out", str(folder)],
                 ["sweep-show", str(folder), "lqr/nominal/00000"], ["report", str(folder)]):
        assert main(argv) == 2, argv
        _one_line(capsys, f"{path}: ", needle)


@pytest.mark.parametrize(("key", "value", "needle"), [
    ("campaign_toml", "[campaign\n", "the campaign file stored in"),
    ("plugins", "p.py", "plugins is not a list"),
    ("campaign_dir", 5, "it does not hold the campaign file"),
])
def test_sweep_show_names_a_damaged_replay_record(key: str, value: object, needle: str, folder: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    path = folder / "manifest.json"
    manifest = json.loads(path.read_text(encoding="utf-8"))
    manifest[key] = value
    path.write_text(json.dumps(manifest), encoding="utf-8")
    assert main(["sweep-show", str(folder), "lqr/nominal/00000"]) == 2
    _one_line(capsys, str(path), needle)


# --------------------------------------------------------------------------- a scheduler lost mid-sweep
SLOW_PLUGIN = '''import time
import numpy as np
from quadctl.config import param, section
from quadctl.controllers import AttitudeController, register

@section("controllers.slow-pd")
class SlowConfig:
    kp: float = param(default=2.0, unit="N/rad", doc="angle gain")
    kd: float = param(default=0.2, unit="N s/rad", doc="rate gain")

@register("slow-pd")
class SlowPD(AttitudeController):
    """A PD that takes a millisecond per command: a chunk lasts long enough to lose its scheduler."""
    Config = SlowConfig
    def reset(self, dt: float) -> None:
        pass
    def command(self, t: float, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
        time.sleep(0.001)
        return self.config.kp * (ref[:3] - x[:3]) + self.config.kd * (ref[3:6] - x[3:6])
'''
SLOW_CAMPAIGN = CAMPAIGN.replace('controllers = ["lqr"]', 'controllers = ["slow-pd"]\nplugins = ["slow_pd.py"]')
SLOW_CAMPAIGN = SLOW_CAMPAIGN.replace("samples = 3", "samples = 12")


@pytest.mark.slow
def test_a_lost_scheduler_ends_the_sweep_in_one_line_and_a_local_resume_completes_it(
        tmp_path: Path, engine_env: dict[str, str]) -> None:
    import subprocess
    import sys

    from processes import start, stop_group

    from quadctl.campaign.storage import read_results

    (tmp_path / "slow_pd.py").write_text(SLOW_PLUGIN, encoding="utf-8")
    (tmp_path / "c.toml").write_text(SLOW_CAMPAIGN, encoding="utf-8")
    out, dask = tmp_path / "out", str(Path(sys.executable).parent / "dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    sched = start([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], engine_env,
                  tmp_path / "sched.log")
    worker = start([dask, "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard"], engine_env,
                   tmp_path / "worker.log")
    try:
        sweep = start([sys.executable, "-m", "quadctl", "sweep", str(tmp_path / "c.toml"), "--out", str(out),
                       "--scheduler", address, "--chunk-size", "1", "--wait-workers", "60"], engine_env)
        deadline = time.monotonic() + 120
        while not list((out / "runs").glob("part-*.parquet")) if (out / "runs").is_dir() else True:
            assert sweep.poll() is None and time.monotonic() < deadline, sweep.communicate()
            time.sleep(0.05)
        stop_group(sched)
        _, err = sweep.communicate(timeout=120)
    finally:
        stop_group(worker)
        stop_group(sched)
    errors = [line for line in err.splitlines() if line.startswith("quadctl: error: ")]
    assert sweep.returncode == 1 and len(errors) == 1, err
    assert f"lost the connection to the Dask scheduler at {address}" in errors[0] and "Traceback" not in err
    done = read_results(out).num_rows
    assert 1 <= done < 1 + 12 and f"{done} of {1 + 12} runs are in {out}/" in errors[0]
    res = subprocess.run([sys.executable, "-m", "quadctl", "sweep", str(tmp_path / "c.toml"), "--out", str(out),
                          "--workers", "1"], env=engine_env, capture_output=True, text=True, timeout=300, check=False)
    assert res.returncode == 0, res.stderr
    rows = read_results(out).column("run_id").to_pylist()
    assert len(rows) == len(set(rows)) == 1 + 12


class _GoneScheduler:
    """A backend whose scheduler is gone before anything is submitted."""

    description = "a cluster that is gone"

    def submit(self, fn: Callable[..., object], *args: object) -> object:
        raise OSError("Timed out trying to connect")

    def slots(self) -> int:
        return 1

    def lost(self) -> str:
        return "lost the connection to the Dask scheduler at tcp://127.0.0.1:1"


def test_a_scheduler_lost_before_the_chunks_go_out_is_the_lost_line() -> None:
    import io

    from quadctl.campaign.runner import Progress, SweepReport, _drain, _Sweep

    report = SweepReport(total=3, previously_done=0)
    sweep = _Sweep(None, None, None, report, Progress(3, 0, {}, io.StringIO()), None, 2)  # type: ignore[arg-type]
    _drain(_GoneScheduler(), iter([object(), object()]), None, sweep)  # type: ignore[arg-type]
    assert report.lost == "lost the connection to the Dask scheduler at tcp://127.0.0.1:1; 2 chunk(s) not finished"
    assert report.ran == 0 and not report.errors
