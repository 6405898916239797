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

import shutil
import socket
import time
from pathlib import Path

import pytest

from quadctl.campaign.cluster import check_scheduler_address, connect_timeout, load_dask_config
from quadctl.cli import main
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
    from quadctl.campaign.sampling import build_run_specs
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
