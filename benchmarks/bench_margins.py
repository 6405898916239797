"""Benchmark of quadctl margins: the paper's five controllers on three axes, their margins and what they cost.

The study (issue 24): PID, LQR, FL and SMC (and the MPC with ``--mpc``: its compiled solves make it about ten
times the others' cost) at
the corrected preset, on the helix, along three axes: the Dryden model's mean wind (0-100 m/s, tolerance
2 m/s), a control delay (0-100 ms on the grid of dt, tolerance 5 ms) and a constant roll moment (0-3 N m,
tolerance 0.05 N m); success at p = 0.9 with 95 % intervals (status ok and position error <= 1.5 m, a 60 deg
tilt and 2 m envelope), over light turbulence (Dryden, w20 = 2 m/s) and +-10 % inertia errors in Ix and Iy.
Flights of ``--duration`` s at ``--dt`` (default 20 s at 1 ms: the paper's closed-loop flights as
``quadctl track`` flies them by default), batches of ``--samples`` (12), at most ``--max-samples`` (96)
per level, ``--budget`` (600) flights per search: examples/margins.toml's sampling. A flight's cost is
mostly its fixed part (drawing the turbulence, building the run, its row) below a few seconds of flight:
``--duration 3 --dt 0.005`` (the example's) costs a third of the default (measured 1.3 min against 4.0 min
for the four on 2 busy cores), and gives other wind margins (the longer helix fails earlier).

Each controller is its own ``run_margins`` call on ``--workers`` local processes (default 2) into a fresh
folder, so that its wall time and CPU time (this process and its worker processes: user + system time of
the waited-for children) are its own; with ``--repeats`` N, the medians of N runs (each into a fresh folder,
so every flight is flown each time). Printed: the table of margins (controller, axis, margin, interval,
status, flights), each controller's wall and CPU time and flights, the totals (all controllers, and the
non-MPC ones against the target), the load average at the start and the end. The combined table and the
summary figure across axes (margins-summary.png, each axis normalised by its best controller's margin) are
written into ``--out``.

The first use of a controller with a new combination of disturbances compiles its loop (numba's disk cache
keeps it); the times include that compile when the cache is cold, and the first run says so in its progress.

Run: python benchmarks/bench_margins.py [--mpc] [--workers 2] [--repeats 1] [--duration 20] [--dt 0.001]
     [--samples 12] [--max-samples 96] [--budget 600] [--out DIR]
Target (issue 24): PID, LQR, FL and SMC within 10 minutes of wall time on 2 cores.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import resource
import statistics
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

TARGET_WALL_S = 600.0
CONTROLLERS = ("pid", "lqr", "fl", "smc")


def study(controller: str, args: argparse.Namespace) -> dict[str, Any]:
    """The margins file of one controller (as a parsed TOML table)."""
    return {
        "margins": {"name": f"bench-{controller}", "controllers": [controller], "preset": "corrected",
                    "trajectory": "helix", "duration": args.duration, "dt": args.dt, "transient_s": 0.5, "seed": 1,
                    "p": 0.9, "confidence": 0.95, "samples": args.samples, "max_samples": args.max_samples,
                    "budget": args.budget},
        "envelope": {"max_tilt_deg": 60.0, "max_position_error": 2.0},
        "success": {"position_error_max": 1.5},
        "base": {"wind": {"type": "dryden", "altitude": 10.0, "w20": 2.0},
                 "uncertainty": {"Ix": {"dist": "uniform", "low": 0.9, "high": 1.1, "relative": True},
                                 "Iy": {"dist": "uniform", "low": 0.9, "high": 1.1, "relative": True}}},
        "axis": [{"kind": "wind_speed", "range": [0.0, 100.0], "tolerance": 2.0},
                 {"kind": "delay", "range": [0.0, 0.1], "tolerance": 0.005},
                 {"kind": "torque", "name": "roll-torque", "range": [0.0, 3.0], "direction": [1.0, 0.0, 0.0],
                  "tolerance": 0.05}],
    }


def _cpu() -> float:
    """CPU seconds of this process and of its finished children (the worker processes)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _load() -> str:
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def run(controller: str, args: argparse.Namespace, out: Path) -> tuple[float, float, int, dict[str, Any]]:
    """One controller's margins into ``out``: (wall s, CPU s, flights, results.json)."""
    from quadctl.margins.config import margins_from_dict
    from quadctl.margins.runner import run_margins

    margins = margins_from_dict(study(controller, args))
    t0, c0 = time.perf_counter(), _cpu()
    report = run_margins(margins, out, workers=args.workers, stream=io.StringIO() if args.quiet else sys.stderr)
    wall, cpu = time.perf_counter() - t0, _cpu() - c0
    results = json.loads((out / "results.json").read_text(encoding="utf-8"))
    return wall, cpu, report.flown, results


def _number(x: float | None) -> str:
    return "-" if x is None else f"{x:.4g}"


def table(results: Sequence[dict[str, Any]]) -> str:
    """The margins of every controller and axis, one line each."""
    lines = [f"{'controller':>10}  {'axis':>12}  {'unit':>4}  {'margin':>8}  {'interval':>20}  {'status':>12}  "
             f"{'flights':>7}"]
    for res in results:
        for r in res["results"]:
            lo, hi = r["interval"]
            lines.append(f"{r['controller']:>10}  {r['axis']:>12}  {r['unit']:>4}  {_number(r['margin']):>8}  "
                         f"{'[' + _number(lo) + ', ' + _number(hi) + ']':>20}  {r['status']:>12}  "
                         f"{r['flights']:>7}")
    return "\n".join(lines)


def combined(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """One results.json of every controller (the first's settings and axes, every controller's searches)."""
    first = results[0]
    return {**first, "controllers": [c for r in results for c in r["controllers"]],
            "results": [s for r in results for s in r["results"]],
            "linear_delay_margins": {k: v for r in results for k, v in r.get("linear_delay_margins", {}).items()},
            "linear_notes": [n for r in results for n in r.get("linear_notes", [])]}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mpc", action="store_true", help="also the MPC (about ten times the others' cost)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--dt", type=float, default=0.001)
    ap.add_argument("--samples", type=int, default=12)
    ap.add_argument("--max-samples", type=int, default=96)
    ap.add_argument("--budget", type=int, default=600)
    ap.add_argument("--out", type=Path, default=None, help="folder of the runs (default: a temporary one)")
    ap.add_argument("--quiet", action="store_true", help="no progress of the searches")
    args = ap.parse_args(argv)
    base = args.out or Path(tempfile.mkdtemp(prefix="bench-margins-"))
    controllers = [*CONTROLLERS, *(("mpc",) if args.mpc else ())]
    print(f"margins of {', '.join(controllers)} on wind_speed, delay, roll-torque at p = 0.9, 95 % intervals; "
          f"{args.duration:g} s flights at dt {args.dt:g} s, batches of {args.samples}, at most {args.max_samples} "
          f"per level, budget {args.budget}; {args.workers} workers, {args.repeats} repeat(s), into {base} "
          f"({_load()}, {os.cpu_count()} CPUs)")
    times: dict[str, tuple[float, float, int]] = {}
    results: list[dict[str, Any]] = []
    for c in controllers:
        walls, cpus = [], []
        for k in range(args.repeats):
            wall, cpu, flown, res = run(c, args, base / f"{c}-{k}")
            walls.append(wall)
            cpus.append(cpu)
            if k == 0:
                results.append(res)
            elif res["results"] != results[-1]["results"]:
                print(f"  {c}: repeat {k} gave other margins than repeat 0", file=sys.stderr)
                return 1
        times[c] = (statistics.median(walls), statistics.median(cpus), flown)
        print(f"  {c}: wall {times[c][0]:.1f} s, CPU {times[c][1]:.1f} s, {flown} flights ({_load()})", flush=True)
    from quadctl.figure_style import FigureFiles
    from quadctl.figures.render_matplotlib import save
    from quadctl.files import atomic_write_json
    from quadctl.margins.figures import summary_figure

    everything = combined(results)
    atomic_write_json(base / "results.json", everything)
    figure = save(summary_figure(everything), base / "margins-summary", FigureFiles())
    print()
    print(table(results))
    print()
    print(f"{'controller':>10}  {'wall [s]':>9}  {'CPU [s]':>9}  {'flights':>7}  {'CPU/flight [ms]':>15}")
    for c, (wall, cpu, flown) in times.items():
        print(f"{c:>10}  {wall:>9.1f}  {cpu:>9.1f}  {flown:>7}  {1e3 * cpu / max(flown, 1):>15.2f}")
    fast = [times[c] for c in CONTROLLERS]
    for label, rows in (("non-MPC", fast), *((("all", list(times.values())),) if args.mpc else ())):
        wall, cpu, flown = (sum(r[i] for r in rows) for i in range(3))
        print(f"{label:>10}  {wall:>9.1f}  {cpu:>9.1f}  {flown:>7}  {1e3 * cpu / max(flown, 1):>15.2f}")
    wall = sum(r[0] for r in fast)
    verdict = "met" if wall <= TARGET_WALL_S else "MISSED"
    print(f"target: non-MPC controllers within {TARGET_WALL_S / 60:.0f} min: {wall / 60:.1f} min, {verdict} "
          f"({_load()}); summary figure {figure}")
    return 0 if wall <= TARGET_WALL_S else 1


if __name__ == "__main__":
    sys.exit(main())
