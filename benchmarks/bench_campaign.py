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

``--scale 2000 20000 ...`` (issue 25) measures instead a campaign's per-run cost at scale: one scenario
(a mass drawn within 5 %), LQR only, flights of 5 steps (0.01 s at dt = 2 ms), ``quadctl sweep --workers 2``
into a fresh folder, one sweep per size after one untimed warm-up sweep of 64 runs. Per size: the wall
time, the CPU time of the process tree (user + system, from ``wait4`` of the sweep: the sweep and its
waited-for workers), the largest resident set of any process of that tree (``ru_maxrss`` of ``wait4``,
which is the maximum over the process and its waited-for descendants), the sweep's own phases from its
stderr (flying: until the sweep's "ran N runs" line; the rest: summary and overview), and per run: the tree's
CPU, the physics' (the rows' ``sim_wall_time_s``, measured in the same sweep: each run's share of the compiled
driver call that flew it, on a worker's one thread, so wall equals CPU) and the difference, the CPU per run
outside the physics (target: at most 0.1 ms, issue 25).

``--folder-summary 1000000 ...`` times the end of a sweep (summary, overview; ``--figure``: its figure too)
on a synthetic folder of that many rows in parts of 4096, in a child process whose RSS is printed (target:
1e6 rows within 10 s). ``--kill-resume 1000000 --kills 4`` SIGKILLs the ``--scale`` campaign's sweep (its
process group: the sweep and its workers) at random moments, each drawn uniformly over what is left of the
sweep at its measured pace shared by the kills to come, prints the runs on disk and the resume's planning
time after each kill, resumes to the end and checks every run id is on disk once and 2000 rows drawn at
random equal the engine's on specs built directly. ``--plan-times 1000000`` times a resume's planning at 0,
50 and 99 % done (medians of 3), with and without the folder's part index: it should not grow with the
runs done.
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import pyarrow.compute as pc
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


SCALE_CAMPAIGN = """
[campaign]
name = "scale"
controllers = ["lqr"]
samples = {samples}
seed = 1
duration = 0.01
dt = 0.002
transient_s = 0.0

[[scenario]]
name = "mass"
[scenario.uncertainty]
mass = {{ dist = "normal", sigma = 0.05, relative = true }}
"""


def sweep_tree(campaign: Path, out: Path) -> tuple[float, float, float, float]:
    """(wall s, CPU s of the process tree, largest RSS of any of its processes in MB, wall s until the
    sweep's "ran N runs" line) of ``quadctl sweep --workers 2`` into ``out``."""
    start = time.perf_counter()
    proc = subprocess.Popen([*_quadctl(), "sweep", str(campaign), "--out", str(out), "--workers", "2"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    ran = math.nan
    for line in proc.stderr:
        if line.startswith("ran "):
            ran = time.perf_counter() - start
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        raise SystemExit(f"sweep failed with exit {proc.returncode}")
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024, ran


def scale(sizes: list[int]) -> None:
    """The issue-25 table: wall, CPU, largest RSS per campaign size (one sweep each, after a warm-up)."""
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        warm = folder / "warm.toml"
        warm.write_text(SCALE_CAMPAIGN.format(samples=64))
        sweep_tree(warm, folder / "warm")
        print(f"{'runs':>9}{'wall s':>9}{'flying s':>10}{'rest s':>8}{'CPU s':>9}{'RSS MB':>9}"
              f"{'CPU/run ms':>12}{'physics/run ms':>16}{'outside/run ms':>16}{'load':>6}")
        for n in sizes:
            campaign = folder / f"scale{n}.toml"
            campaign.write_text(SCALE_CAMPAIGN.format(samples=n))
            out = folder / f"out{n}"
            wall, cpu, rss, ran = sweep_tree(campaign, out)
            own = float(pc.sum(pq.read_table(out / "runs", columns=["sim_wall_time_s"])
                               .column("sim_wall_time_s")).as_py())
            print(f"{n:>9}{wall:>9.1f}{ran:>10.1f}{wall - ran:>8.1f}{cpu:>9.1f}{rss:>9.0f}"
                  f"{cpu / n * 1e3:>12.4f}{own / n * 1e3:>16.4f}{(cpu - own) / n * 1e3:>16.4f}"
                  f"{os.getloadavg()[0]:>6.2f}", flush=True)
            shutil.rmtree(out)


TARGET_SUMMARY_1E6_S = 10.0


def synthetic_results(rows: int, seed: int = 0) -> tuple[Any, list[str], list[str], list[str]]:
    """(table, controllers, scenarios, metrics): ``rows`` rows of a track campaign's result schema."""
    import numpy as np
    import pyarrow as pa

    from quadctl.campaign.storage import result_schema

    rng = np.random.default_rng(seed)
    controllers, scenarios = ["pid", "lqr", "fl", "smc"], ["nominal", "wind", "gusts", "heavy", "faults"]
    metrics = ["velocity_rms", "position_error_rms", "position_error_max", "max_tilt_deg"]
    schema = result_schema(["mass"])
    c = np.arange(rows) % len(controllers)
    s = np.arange(rows) // len(controllers) % len(scenarios)
    sample = np.arange(rows) // (len(controllers) * len(scenarios))
    ctrl, scen = np.array(controllers)[c], np.array(scenarios)[s]
    cols: dict[str, Any] = {f.name: pa.nulls(rows, f.type) for f in schema}
    cols.update(run_id=pa.array([f"{a}/{b}/{k:05d}" for a, b, k in zip(ctrl, scen, sample, strict=True)]),
                campaign=pa.array(["bench"] * rows), controller=pa.array(ctrl), scenario=pa.array(scen),
                sample=pa.array(sample), seed=pa.array(rng.integers(0, 2**40, size=rows)),
                status=pa.array(np.where(rng.random(rows) < 0.1, "failed", "ok")),
                cause=pa.array([""] * rows), reason=pa.array([""] * rows))
    for m in metrics:
        v = rng.lognormal(size=rows)
        v[rng.random(rows) < 0.01] = np.nan
        cols[m] = pa.array(v)
    table = pa.table([cols[f.name] for f in schema], schema=schema)
    return table.take(pa.array(rng.permutation(rows))), controllers, scenarios, metrics


def summary_times(sizes: list[int], repeats: int) -> None:
    """The CPU time of summarize() on synthetic tables of each size (median of ``repeats``)."""
    from quadctl.campaign.summary import summarize

    for n in sizes:
        table, controllers, scenarios, metrics = synthetic_results(n)
        times = []
        for _ in range(repeats):
            t0 = time.process_time()
            summarize(table, controllers, scenarios, metrics)
            times.append(time.process_time() - t0)
        print(f"summarize {n} rows: {statistics.median(times):.2f} s CPU (median of {repeats}: "
              + ", ".join(f"{t:.2f}" for t in times) + f"); load average {os.getloadavg()[0]:.2f}"
              + (f"; target <= {TARGET_SUMMARY_1E6_S} s at 1e6" if n == 1_000_000 else ""), flush=True)


#: Rows a part of the --scale campaign holds, as its sweep writes them (5-step flights: 4096 runs a chunk).
SCALE_PART_ROWS = 4096


def _scale_folder(folder: Path, rows: int, seed: int = 0) -> Path:
    """A sweep's folder of the --scale campaign of ``rows`` runs, every run on disk in parts of
    :data:`SCALE_PART_ROWS` rows, built a part at a time (10 % failed, 1 % NaN metrics, lognormal values)."""
    import numpy as np
    import pyarrow as pa

    from quadctl.campaign.config import load_campaign
    from quadctl.campaign.storage import ResultStore, make_manifest

    campaign_path = folder / f"scale{rows}.toml"
    campaign_path.write_text(SCALE_CAMPAIGN.format(samples=rows))
    campaign = load_campaign(campaign_path)
    out = folder / f"out{rows}"
    rng = np.random.default_rng(seed)
    with ResultStore(out, make_manifest(campaign)) as store:
        schema = store.schema
        for a in range(0, rows, SCALE_PART_ROWS):
            n = min(SCALE_PART_ROWS, rows - a)
            cols: dict[str, Any] = {f.name: pa.nulls(n, f.type) for f in schema}
            cols.update(run_id=pa.array([f"lqr/mass/{k:05d}" for k in range(a, a + n)]),
                        campaign=pa.array(["scale"] * n), controller=pa.array(["lqr"] * n),
                        scenario=pa.array(["mass"] * n), sample=pa.array(np.arange(a, a + n)),
                        seed=pa.array(rng.integers(0, 2**40, size=n)),
                        status=pa.array(np.where(rng.random(n) < 0.1, "failed", "ok")),
                        cause=pa.array([""] * n), reason=pa.array([""] * n))
            for m in campaign.settings.metrics:
                v = rng.lognormal(size=n)
                v[rng.random(n) < 0.01] = np.nan
                cols[m] = pa.array(v)
            pq.write_table(pa.table([cols[f.name] for f in schema], schema=schema),
                           out / "runs" / f"part-bench-{a // SCALE_PART_ROWS:07d}.parquet")
    return out


#: What the child of --folder-summary runs: the end of a sweep (``figure``: with the summary figure, as
#: ``quadctl sweep-summary`` draws it), or only the imports, for the baseline.
_SUMMARY_CHILD = """
import sys, time
from quadctl.campaign.summary import summarize_folder, summary_rows
from quadctl.campaign.overview import folder_overview
from quadctl.figure_style import DEFAULT_FILES
out, what = sys.argv[1], sys.argv[2]
if what != "imports":
    figure = what == "figure"
    t0 = time.perf_counter()
    rows = summary_rows(out, box=figure)
    summarize_folder(out, DEFAULT_FILES if figure else None, rows)
    folder_overview(out, rows)
    print(f"{time.perf_counter() - t0:.3f} {getattr(rows, 'passes', 1)}")
"""


def _child(out: Path, what: str) -> tuple[float, float, float, str]:
    """(wall s, CPU s, largest RSS MB, its output) of a child process running :data:`_SUMMARY_CHILD`."""
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", _SUMMARY_CHILD, str(out), what], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    text = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        raise SystemExit(f"the summary child failed on {out} with exit {proc.returncode}")
    return time.perf_counter() - start, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024, text.strip()


def folder_summary_times(sizes: list[int], figure: bool = False) -> None:
    """The end of a sweep (summary tables and overview; with ``figure`` the summary figure too) on folders of
    each size, in a child process each: its wall and CPU time and its largest RSS, beside a child that only
    imports the same modules (one call each)."""
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            t0 = time.perf_counter()
            out = _scale_folder(Path(tmp), n)
            built = time.perf_counter() - t0
            _, _, base, _ = _child(out, "imports")
            wall, cpu, rss, text = _child(out, "figure" if figure else "tables")
            inside, passes = text.split()
            parts = n // SCALE_PART_ROWS + bool(n % SCALE_PART_ROWS)
            print(f"{n:>9} rows in {parts} parts (built in {built:.0f} s): {'figure, ' if figure else ''}"
                  f"summary and overview {float(inside):.2f} s inside ({passes} passes over the parts), child "
                  f"wall {wall:.2f} s, CPU {cpu:.2f} s, largest RSS {rss:.0f} MB (imports alone {base:.0f} MB); "
                  f"load average {os.getloadavg()[0]:.2f}"
                  + (f"; target <= {TARGET_SUMMARY_1E6_S} s at 1e6" if n == 1_000_000 else ""), flush=True)
            shutil.rmtree(out)


def _done_and_plan(campaign: Any, out: Path) -> tuple[int, float]:
    """(runs on disk, seconds to read them and plan the first chunk), as a sweep's resume does."""
    from quadctl.campaign.plan import Plan
    from quadctl.campaign.resume import read_done
    from quadctl.campaign.storage import result_schema

    t0 = time.perf_counter()
    done = read_done(out, campaign, result_schema(campaign.uncertain_parameters, campaign.kind))
    plan = Plan(campaign, done)
    next(plan.chunks(), None)
    return done.count(), time.perf_counter() - t0


def _parts(out: Path) -> int:
    return len(list((out / "runs").glob("part-*.parquet"))) if (out / "runs").is_dir() else 0


def kill_resume(runs: int, kills: int, seed: int = 25) -> None:
    """The --kill-resume figures (see the module docstring)."""
    import random
    import signal

    import numpy as np

    from quadctl.campaign.config import load_campaign
    from quadctl.campaign.runs import run_spec
    from quadctl.campaign.storage import read_results, rows_to_table
    from quadctl.sim.batch import simulate_batch

    rng = random.Random(seed)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        path = folder / "scale.toml"
        path.write_text(SCALE_CAMPAIGN.format(samples=runs))
        campaign = load_campaign(path)
        out = folder / "out"
        cmd = [*_quadctl(), "sweep", str(path), "--out", str(out), "--workers", "2"]
        start = time.perf_counter()
        print(f"{runs} runs, {kills} SIGKILLs at random moments; load average {os.getloadavg()[0]:.2f}", flush=True)
        for k in range(kills):
            proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
            first = _parts(out) + 1
            while _parts(out) < first and proc.poll() is None:
                time.sleep(0.05)
            # the kill at a random moment of what is left of the sweep at its measured pace, shared by the kills to come
            parts, t_parts = _parts(out), time.perf_counter()
            time.sleep(0.5)
            pace = max(_parts(out) - parts, 1) / (time.perf_counter() - t_parts)  # parts a second
            left = max(math.ceil(runs / SCALE_PART_ROWS) - _parts(out), 0) / pace
            time.sleep(rng.uniform(0.0, 1.0) * left / (kills - k))
            if proc.poll() is not None:
                raise SystemExit("the sweep ended before its kill; use more runs")
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline:  # the workers notice their parent's death and exit
                try:
                    os.killpg(proc.pid, 0)
                except ProcessLookupError:
                    break
                time.sleep(0.05)
            else:
                raise SystemExit("the killed sweep's workers did not exit")
            done, planning = _done_and_plan(campaign, out)
            print(f"  kill {k + 1} at {time.perf_counter() - start:7.1f} s: {done:>8} runs on disk "
                  f"({100 * done / runs:.1f} %), resume planning {planning:.3f} s", flush=True)
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        print(f"  resumed to the end in {time.perf_counter() - t0:.1f} s; whole {time.perf_counter() - start:.1f} s; "
              f"load average {os.getloadavg()[0]:.2f}", flush=True)
        table = read_results(out)  # refuses a run id in two parts
        ids = table.column("run_id")
        assert table.num_rows == runs == pc.count_distinct(ids).as_py(), "runs lost or repeated"
        pick = sorted(rng.sample(range(runs), min(2000, runs)))
        specs = [run_spec(campaign, "lqr", "mass", k) for k in pick]
        here = rows_to_table(simulate_batch(specs), specs, table.schema)
        stored = table.take(pick)  # sorted by (controller, scenario, sample): row k is sample k
        for name in here.column_names:
            if name in ("sim_wall_time_s", "setup_time_s"):
                continue
            a, b = stored.column(name).combine_chunks(), here.column(name).combine_chunks()
            same = (np.array_equal(a.to_numpy(zero_copy_only=False).view(np.uint64),
                                   b.to_numpy(zero_copy_only=False).view(np.uint64))
                    if a.type == "double" else a.equals(b))
            assert same, f"column {name} differs from the engine's"
        print(f"  every run id once ({runs}); {len(pick)} rows drawn at random equal the engine's on specs built "
              "directly, bit for bit but the timings", flush=True)


def _synthetic_folder(folder: Path, campaign: Any, done: int, index: bool, size: int = SCALE_PART_ROWS) -> Path:
    """A sweep's folder of ``campaign`` with its first ``done`` runs on disk in parts of ``size`` rows (as its sweep
    writes them; indexed as the sweep indexes them if ``index``)."""
    import pyarrow as pa

    from quadctl.campaign.resume import PartIndex
    from quadctl.campaign.storage import ResultStore, make_manifest

    out = folder / f"plan-{done}-{index}"
    with ResultStore(out, make_manifest(campaign)) as store, PartIndex(out) as part_index:
        schema = store.schema
        for a in range(0, done, size):
            b = min(a + size, done)
            n = b - a
            cols = {f.name: pa.nulls(n, f.type) for f in schema}
            cols.update(run_id=pa.array([f"lqr/mass/{k:05d}" for k in range(a, b)]), campaign=pa.array(["scale"] * n),
                        controller=pa.array(["lqr"] * n), scenario=pa.array(["mass"] * n),
                        sample=pa.array(range(a, b), pa.int64()), seed=pa.array([0] * n, pa.int64()),
                        status=pa.array(["ok"] * n), cause=pa.array([""] * n), reason=pa.array([""] * n))
            part = store.write_table(pa.table([cols[f.name] for f in schema], schema=schema))
            if index:
                part_index.add(part, [("lqr", "mass", a, b)])
    return out


def plan_times(runs: int) -> None:
    """The --plan-times figures (see the module docstring)."""
    from quadctl.campaign.config import load_campaign

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        path = folder / "scale.toml"
        path.write_text(SCALE_CAMPAIGN.format(samples=runs))
        campaign = load_campaign(path)
        for share, index in ((0.0, True), (0.5, True), (0.99, True), (0.99, False)):
            out = _synthetic_folder(folder, campaign, int(share * runs), index)
            timings = [_done_and_plan(campaign, out) for _ in range(3)]
            done, seconds = timings[0][0], statistics.median(t for _, t in timings)
            print(f"{runs} runs, {done:>8} on disk ({100 * share:.0f} %) in {_parts(out)} parts"
                  f"{'' if index else ' without their index'}: resume planning {seconds:.3f} s (median of 3: "
                  + ", ".join(f"{t:.3f}" for _, t in timings) + "); "
                  f"load average {os.getloadavg()[0]:.2f}", flush=True)
            shutil.rmtree(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scale", type=int, nargs="+", metavar="RUNS",
                    help="the per-run cost at these campaign sizes instead (issue 25)")
    ap.add_argument("--summary", type=int, nargs="+", metavar="ROWS",
                    help="time the summary of synthetic tables of these sizes instead (issue 25)")
    ap.add_argument("--folder-summary", type=int, nargs="+", metavar="ROWS",
                    help="time the end of a sweep (summary, overview) on folders of these sizes instead")
    ap.add_argument("--figure", action="store_true", help="with --folder-summary: draw the summary figure too")
    ap.add_argument("--kill-resume", type=int, metavar="RUNS",
                    help="SIGKILL the --scale campaign of RUNS runs at random moments, resume, check (issue 25)")
    ap.add_argument("--kills", type=int, default=4, help="how many SIGKILLs with --kill-resume")
    ap.add_argument("--plan-times", type=int, metavar="RUNS",
                    help="a resume's planning time at 0, 50, 99 %% done of the --scale campaign of RUNS runs")
    args = ap.parse_args()
    modes = [(args.kill_resume, lambda: kill_resume(args.kill_resume, args.kills)),
             (args.plan_times, lambda: plan_times(args.plan_times)),
             (args.folder_summary, lambda: folder_summary_times(args.folder_summary, args.figure)),
             (args.summary, lambda: summary_times(args.summary, args.repeats)),
             (args.scale, lambda: scale(args.scale))]
    for given, run in modes:
        if given:
            run()
            return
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
