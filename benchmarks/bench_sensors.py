"""What the IMU and its estimator cost a flight: the sensors stage against exact sensors, per step.

For each inner controller with a compiled kernel on the ascent helix (20 s at dt = 1 ms), it builds the
flight's loop without an IMU (the exact sensors stage) and with the default IMU and Mahony filter
(:mod:`quadctl.sensors`, sampled every step), and times both interleaved, in a rotating order, each
repetition flying both from fresh states: CPU time of the calling thread and wall time, per step. It
prints the medians over the repetitions and their ratio (with over without).

Run: python benchmarks/bench_sensors.py [--repeats 9] [--controllers smc,lqr]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from reference_loop import bench_flight  # noqa: E402

from quadctl.disturbances import Disturbances, run_streams  # noqa: E402
from quadctl.metrics.flight import zero_sample_sums, zero_step_sums  # noqa: E402
from quadctl.sensors.imu import Imu  # noqa: E402
from quadctl.sim.closed_loop import flight_loop  # noqa: E402
from quadctl.sim.flight_params import no_log  # noqa: E402
from quadctl.sim.stages import loop_state  # noqa: E402

DURATION = 20.0
DT = 1e-3
VARIANTS: dict[str, Disturbances] = {"exact": Disturbances(), "imu": Disturbances(imu=Imu())}


def measure(controller: str, repeats: int) -> dict[str, tuple[float, float]]:
    """(median CPU, median wall) per step in us of each variant over ``repeats`` interleaved repetitions."""
    b = bench_flight(controller, "helix", DURATION, DT)
    k, outer, n, fp = b.kernel, b.outer, b.n, b.fp
    loops = {v: flight_loop(k.step, fp, d) for v, d in VARIANTS.items()}

    def fly(v: str) -> tuple[float, float]:
        x, st, rng = np.zeros(12), loop_state(fp), run_streams(1)[1]
        loop: Any = loops[v]
        wall, cpu = time.perf_counter(), time.thread_time()
        steps = loop.kernel(k.params, k.state.copy(), outer.kernel_params, np.zeros(6), fp, loop.params, b.signals,
                            rng, x, st, no_log(), 0, n, 0, zero_sample_sums(), zero_step_sums())[0]
        cpu, wall = time.thread_time() - cpu, time.perf_counter() - wall
        assert steps == n, f"{controller} {v}: the flight failed at step {steps}"
        return 1e6 * cpu / n, 1e6 * wall / n

    for v in loops:  # compile or load
        fly(v)
    times: dict[str, list[tuple[float, float]]] = {v: [] for v in loops}
    names = list(loops)
    for r in range(repeats):
        for v in names[r % len(names):] + names[:r % len(names)]:
            times[v].append(fly(v))
    return {v: (statistics.median(c for c, _ in t), statistics.median(w for _, w in t)) for v, t in times.items()}


def main() -> None:
    """Print the table."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--controllers", default="pid,lqr,fl,smc")
    args = ap.parse_args()
    print(f"{DURATION:g} s helix at dt = {DT:g} s; us per step, medians of {args.repeats} interleaved repetitions; "
          f"load average {os.getloadavg()[0]:.2f}")
    print(f"{'inner':<8}{'CPU exact':>11}{'CPU imu':>10}{'ratio':>8}{'wall exact':>12}{'wall imu':>10}{'ratio':>8}")
    for controller in args.controllers.split(","):
        m = measure(controller, args.repeats)
        (ce, we), (ci, wi) = m["exact"], m["imu"]
        print(f"{controller:<8}{ce:>11.3f}{ci:>10.3f}{ci / ce:>8.3f}{we:>12.3f}{wi:>10.3f}{wi / we:>8.3f}")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
