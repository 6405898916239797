"""Benchmark of a campaign's fixed cost: what a sweep spends besides flying its runs.

Writes a campaign of 48 runs of 10 s at dt = 1 ms (PID, LQR, FL, SMC x 12
samples of an uncertain mass and inertia), runs ``quadctl sweep`` on it with
``--workers 2`` into a fresh folder ``--repeats`` times (after one untimed
sweep that warms numba's disk cache), and prints per sweep, as medians:

* the wall time and the CPU time of the whole process tree (the sweep and its
  worker processes: user + system time of the waited-for children);
* the runs' own cost: the sum of the rows' ``sim_wall_time_s`` (each run's
  flight, on its worker's single thread, so wall equals CPU to a few percent);
* the fixed cost: the tree's CPU time minus the runs' own cost (starting
  Python and the workers, imports, loading the compiled loops, planning the
  runs, writing the Parquet parts and the summary).

Run: python benchmarks/bench_campaign.py [--repeats 3]
Target (issue 10): fixed cost <= 3 s of CPU with a warm cache. The sweep runs with its defaults:
the workers forked on Linux after the parent loaded the loops, no summary figure (`--figure`).
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pyarrow.parquet as pq

TARGET_FIXED_CPU_S = 3.0

CAMPAIGN = """
[campaign]
name = "bench"
controllers = ["pid", "lqr", "fl", "smc"]
samples = 12
seed = 1
duration = 10.0
dt = 0.001

[[scenario]]
name = "uncertain"
[scenario.uncertainty]
mass = { dist = "normal", sigma = 0.05, relative = true }
Ix = { dist = "uniform", low = 0.9, high = 1.1, relative = true }
"""


def _quadctl() -> list[str]:
    exe = shutil.which("quadctl")
    return [exe] if exe else [sys.executable, "-m", "quadctl"]


def sweep(campaign: Path, out: Path) -> tuple[float, float, float, int]:
    """(wall s, CPU s of the process tree, sum of the runs' sim_wall_time_s, runs) of one sweep into ``out``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([*_quadctl(), "sweep", str(campaign), "--out", str(out), "--workers", "2"], check=True,
                   capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    table = pq.read_table(out / "runs", columns=["sim_wall_time_s"])
    return wall, cpu, float(sum(table.column("sim_wall_time_s").to_pylist())), table.num_rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        campaign = folder / "bench.toml"
        campaign.write_text(CAMPAIGN)
        sweep(campaign, folder / "warm")
        results = [sweep(campaign, folder / f"run{i}") for i in range(args.repeats)]
    runs = results[0][3]
    wall = statistics.median(r[0] for r in results)
    cpu = statistics.median(r[1] for r in results)
    own = statistics.median(r[2] for r in results)
    fixed = statistics.median(r[1] - r[2] for r in results)
    print(f"{runs} runs of 10 s on 2 workers, warm cache; medians of {args.repeats} sweeps; "
          f"load average {os.getloadavg()[0]:.2f}")
    print(f"  wall {wall:.2f} s, CPU of the process tree {cpu:.2f} s")
    print(f"  the runs' own cost (sum of sim_wall_time_s) {own:.2f} s, {own / runs * 1e3:.1f} ms per run")
    print(f"  fixed cost (CPU - runs) {fixed:.2f} s; target <= {TARGET_FIXED_CPU_S} s")
    print("  every sweep: " + ", ".join(f"wall {r[0]:.2f} cpu {r[1]:.2f} runs {r[2]:.2f}" for r in results))


if __name__ == "__main__":
    main()
