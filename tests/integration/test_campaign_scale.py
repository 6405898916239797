"""Campaigns at scale: chunks in flight bounded on a real Dask cluster, SIGKILL at random moments and resume,
a sweep's rows against the engine on specs built directly.

The campaign of 5-step flights is ``benchmarks/bench_campaign.py --scale``'s: its cost is the campaign's, not
the physics'.
"""

from __future__ import annotations

import importlib.util
import io
import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from processes import group_gone, start, stop_group
from sweeps import parts, wait_parts

from quadctl.campaign.config import load_campaign
from quadctl.campaign.runner import run_campaign
from quadctl.campaign.runs import build_run_specs
from quadctl.campaign.storage import read_results, rows_to_table
from quadctl.sim.batch import simulate_batch

pytestmark = pytest.mark.integration

def _bench_campaign() -> str:
    """``benchmarks/bench_campaign.py``'s --scale campaign (``{samples}`` to fill in)."""
    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_campaign.py"
    spec = importlib.util.spec_from_file_location("bench_campaign", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return str(module.SCALE_CAMPAIGN)


#: The bench's campaign with a second controller and a scenario of turbulence (its own kernels, its seed used).
SCALE = _bench_campaign().replace('controllers = ["lqr"]', 'controllers = ["lqr", "pid"]') + """
[[scenario]]
name = "gusty"
samples = {gusty}
wind = {{ type = "dryden", altitude = 10.0, w20 = 5.0, mean_wind = [3.0, 0.0, 0.0] }}
"""

TIMINGS = ("sim_wall_time_s", "setup_time_s")


def _campaign(folder: Path, samples: int) -> Path:
    path = folder / f"scale{samples}.toml"
    path.write_text(SCALE.format(samples=samples, gusty=max(1, samples // 10)), encoding="utf-8")
    return path


def _assert_same_rows(a: pa.Table, b: pa.Table) -> None:
    """Bit-identical tables but for the timings (NaN equal to NaN), in the same row order."""
    a, b = a.drop(list(TIMINGS)), b.drop(list(TIMINGS))
    assert a.schema == b.schema and a.num_rows == b.num_rows
    for name in a.column_names:
        x, y = a.column(name).combine_chunks(), b.column(name).combine_chunks()
        if pa.types.is_floating(x.type):
            xs, ys = x.to_numpy(zero_copy_only=False), y.to_numpy(zero_copy_only=False)
            assert np.array_equal(xs.view(np.uint64), ys.view(np.uint64)), name  # bit for bit, NaN payloads too
        else:
            assert x.equals(y), name


def _sweep_cmd(campaign: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "quadctl.cli", "sweep", str(campaign), "--out", str(out), *extra]


def test_sweep_rows_equal_the_engine_on_specs_built_directly(tmp_path: Path, engine_env: dict[str, str]) -> None:
    """The streamed sweep (specs built on the workers from chunk descriptors) stores exactly the rows the engine
    gives for build_run_specs' specs, flown in this process."""
    campaign_file = _campaign(tmp_path, 90)
    out = tmp_path / "out"
    res = subprocess.run(_sweep_cmd(campaign_file, out, "--workers", "2", "--chunk-size", "7"), env=engine_env,
                         capture_output=True, text=True, timeout=600, check=False)
    assert res.returncode == 0 and "ran 198 runs" in res.stderr, res.stderr
    campaign = load_campaign(campaign_file)
    specs = build_run_specs(campaign)
    stored = read_results(out)
    here = rows_to_table(simulate_batch(specs, threads=1), specs, stored.schema).sort_by(
        [(k, "ascending") for k in ("controller", "scenario", "sample", "run_id")])
    _assert_same_rows(stored, here)


@pytest.mark.slow
def test_dask_chunks_in_flight_stay_bounded(dask_cluster: str, tmp_path: Path) -> None:
    """On a real scheduler with two single-threaded workers on loopback: the parent never has more than
    2 x 2 chunks submitted and not written, and the scheduler (polled from another client) never holds more
    than those tasks and the scattered campaign; the rows are the local sweep's."""
    from distributed import Client

    campaign_file = _campaign(tmp_path, 400)
    counts: list[int] = []
    stop = threading.Event()

    def poll() -> None:
        with Client(dask_cluster, timeout="30s", set_as_default=False) as client:
            while not stop.is_set():
                counts.append(client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks)))
                time.sleep(0.005)

    poller = threading.Thread(target=poll, daemon=True)
    poller.start()
    try:
        report = run_campaign(load_campaign(campaign_file), tmp_path / "dask", scheduler=dask_cluster, chunk_size=4,
                              stream=io.StringIO())
    finally:
        stop.set()
        poller.join(timeout=30)
    assert not report.errors and not report.lost and report.ran == report.total == 2 * (400 + 40)
    assert report.in_flight_limit == 4 and report.in_flight_max == 4, report
    assert len(counts) > 50 and max(counts) <= report.in_flight_limit + 1, (max(counts), len(counts))
    local = run_campaign(load_campaign(campaign_file), tmp_path / "local", workers=1, stream=io.StringIO())
    assert local.ran == report.total
    _assert_same_rows(read_results(tmp_path / "dask"), read_results(tmp_path / "local"))
    print(f"{report.total} runs in {report.ran // 4} chunks on Dask: at most {report.in_flight_max} in flight, "
          f"the scheduler held at most {max(counts)} tasks over {len(counts)} polls")


@pytest.mark.slow
def test_sigkill_at_random_moments_then_resume_loses_and_repeats_nothing(tmp_path: Path,
                                                                        engine_env: dict[str, str]) -> None:
    """2.2e4 runs: the sweep SIGKILLed three times at random moments after it wrote new parts, then resumed to the
    end: every run once (read_results refuses a run in two parts) and the rows of an uninterrupted sweep."""
    campaign_file = _campaign(tmp_path, 10_000)
    total = 2 * (10_000 + 1000)
    reference = tmp_path / "reference"
    res = subprocess.run(_sweep_cmd(campaign_file, reference, "--workers", "2"), env=engine_env,
                         capture_output=True, text=True, timeout=900, check=False)
    assert res.returncode == 0, res.stderr
    out = tmp_path / "killed"
    rng = random.Random(25)
    done = 0
    for _ in range(3):
        # 32 runs a chunk (the 5-step default would be 4096: the sweep would end before a kill)
        p = start(_sweep_cmd(campaign_file, out, "--workers", "2", "--chunk-size", "32"), engine_env)
        try:
            wait_parts(p, out, parts(out) + 1)
            time.sleep(rng.uniform(0.0, 1.0))
            assert p.poll() is None, "the sweep must be killed before its end"
            os.kill(p.pid, signal.SIGKILL)  # the parent only: its workers notice and exit
            p.wait(timeout=30)
            assert group_gone(p.pid), "the killed sweep's workers must exit"
        finally:
            stop_group(p)
        now = read_results(out, columns=["run_id"]).num_rows
        assert done < now < total
        done = now
    res = subprocess.run(_sweep_cmd(campaign_file, out, "--workers", "2"), env=engine_env, capture_output=True,
                         text=True, timeout=900, check=False)
    assert res.returncode == 0, res.stderr
    assert f"{done} in {out} already, {total - done} to run" in res.stderr
    _assert_same_rows(read_results(out), read_results(reference))


@pytest.mark.slow
def test_the_docs_batch_cluster_recipe_flies_a_sweep_on_dask_jobqueue_jobs(
        tmp_path: Path, engine_env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> None:
    """docs/campaigns.md's dask-jobqueue recipe with the package's local job type in place of SLURM's: dask-jobqueue
    writes the job script and starts two jobs, whose workers register with the cluster's scheduler; the sweep is
    ``quadctl sweep --scheduler <the cluster's address>`` in another process, and its rows are a local sweep's.
    (The local job type runs its script's words as one command, so it takes no prologue: the workers inherit
    QUADCTL_THREADS=1 from this process instead of the recipe's ``export``.)"""
    from dask_jobqueue.local import LocalCluster as JobCluster
    from distributed import Client

    campaign_file = _campaign(tmp_path, 40)
    monkeypatch.setenv("QUADCTL_THREADS", "1")
    with JobCluster(cores=1, processes=1, memory="1GB", silence_logs="error",
                    scheduler_options={"host": "127.0.0.1", "dashboard_address": ":0"}) as cluster:
        assert "distributed.cli.dask_worker" in cluster.job_script()
        cluster.scale(jobs=2)
        with Client(cluster.scheduler_address, timeout="30s", set_as_default=False) as client:
            client.wait_for_workers(2, timeout=120)
            assert set(client.run(lambda: os.environ.get("QUADCTL_THREADS")).values()) == {"1"}
        done = subprocess.run(_sweep_cmd(campaign_file, tmp_path / "jobqueue", "--scheduler",
                                         cluster.scheduler_address), env={**engine_env, "QUADCTL_THREADS": "1"},
                              capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert cluster.scheduler_address in done.stderr, done.stderr
    local = run_campaign(load_campaign(campaign_file), tmp_path / "local", workers=1, stream=io.StringIO())
    assert local.ran == 2 * (40 + 4)
    _assert_same_rows(read_results(tmp_path / "jobqueue"), read_results(tmp_path / "local"))
