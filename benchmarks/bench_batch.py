"""Benchmark of the batched engine (issue 5): vehicle-steps per second of simulate_batch.

For each inner controller with a compiled kernel (PID, LQR, FL, SMC) and two
scenarios -- ``nominal`` and ``dryden+noise`` (Dryden turbulence on a 3 m/s
mean wind, sampled beforehand for the runs of a chunk in parallel, and
sensor noise on angles, rates and velocity drawn in the loop) -- it flies a batch of N runs of 20 s at
dt = 1 ms on the ascent helix (20 000 steps each, one seed per run) and
prints, as medians of several repetitions after one untimed batch of the same
size (compiling or loading the loop, starting numba's threads):

* ``batch``: the wall time of ``simulate_batch`` end to end (building the
  controllers, sampling the winds, the compiled parallel call, the rows) and
  its vehicle-steps per second, N x 20 000 / wall;
* ``kernel``: the compiled call alone (the sum of the rows' amortised
  ``sim_wall_time_s``), in vehicle-steps per second;
* ``single``: the single-run engine over the same runs, ``simulate_track``
  (with its log, the same disturbances and seeds; the controller built once,
  as the batch does) in a Python loop, measured in the same process, and the
  batch's speed-up over it;
* ``cpu/wall``: this process's CPU time over the wall time of the median
  batch: about 2 when both cores worked for the batch, lower when something
  else took a core (then the wall times say more about the machine than
  about the engine);
* ``steps/cpu-s``: vehicle-steps per second of this process's CPU time
  (median batch), the engine's cost per core: less sensitive than the wall
  time to a core taken away, still sensitive to a neighbour's load on the
  shared caches and clock.

Run: python benchmarks/bench_batch.py [--runs 200] [--repeats 5] [--controllers pid,lqr] [--scenarios nominal]
Target (issue 5): >= 5e6 vehicle-steps/s on 2 cores (100 runs of 20 s in <= 0.4 s).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numba

from quadctl.campaign.spec import RunSpec
from quadctl.controllers import make_controller
from quadctl.disturbances import Disturbances, SensorNoise
from quadctl.experiments.presets import load_study
from quadctl.outer_loop import OuterLoop
from quadctl.sim.batch import simulate_batch
from quadctl.sim.closed_loop import simulate_track
from quadctl.trajectories import resolve_trajectory
from quadctl.wind import DrydenTurbulence

DURATION = 20.0
DT = 1e-3
SCENARIOS: dict[str, Disturbances] = {
    "nominal": Disturbances(),
    "dryden+noise": Disturbances(
        wind=DrydenTurbulence(mean_wind=(3.0, 0.0, 0.0)),
        sensor_noise=SensorNoise(angles=0.002, rates=0.02, velocity=0.02),
    ),
}


def specs_for(controller: str, scenario: str, runs: int) -> list[RunSpec]:
    """``runs`` specs of one controller and scenario, seeds 0..runs-1."""
    study = load_study("corrected")
    prm = study.vehicle.model_params(study.config.gyro)
    return [
        RunSpec(
            run_id=f"{controller}-{scenario}-{i}", campaign="bench", controller=controller, scenario=scenario,
            sample=i, seed=i, controller_config=study.controller_config(controller), design=prm, plant=prm,
            saturation=study.vehicle.saturation, outer_loop=study.outer_loop, trajectory="helix",
            duration=DURATION, dt=DT, disturbances=SCENARIOS[scenario],
        )
        for i in range(runs)
    ]


def single_runs(specs: list[RunSpec]) -> None:
    """The specs flown one by one by simulate_track, with one controller and trajectory for all."""
    first = specs[0]
    controller = make_controller(first.controller, first.design, first.controller_config, first.saturation)
    trajectory = resolve_trajectory(first.trajectory)
    for spec in specs:
        run = simulate_track(
            controller, OuterLoop(spec.design, spec.outer_loop), spec.plant, spec.saturation, trajectory,
            spec.duration, spec.dt, rate_reference=spec.rate_reference, disturbances=spec.disturbances,
            envelope=spec.envelope, seed=spec.seed,
        )
        assert run.status == "ok", run.reason


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--single-repeats", type=int, default=2, help="repetitions of the single-run loop")
    ap.add_argument("--controllers", default="pid,lqr,fl,smc", help="comma-separated inner controllers")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated scenarios")
    args = ap.parse_args()
    steps = int(round(DURATION / DT))
    print(f"{args.runs} runs x {DURATION:g} s at dt = {DT:g} s ({steps} steps each); "
          f"{numba.get_num_threads()} numba threads; load average {os.getloadavg()[0]:.2f}")
    print(f"{'inner':<6}{'scenario':<14}{'batch s':>9}{'min s':>8}{'steps/s':>10}{'kernel steps/s':>16}"
          f"{'single steps/s':>16}{'speed-up':>10}{'cpu/wall':>10}{'steps/cpu-s':>13}")
    for controller in args.controllers.split(","):
        for scenario in args.scenarios.split(","):
            specs = specs_for(controller, scenario, args.runs)
            rows = simulate_batch(specs)  # warm up: compile or load the loop, start numba's threads
            walls, kernels, cpus = [], [], []
            for _ in range(args.repeats):
                start, cpu = time.perf_counter(), time.process_time()
                rows = simulate_batch(specs)
                walls.append(time.perf_counter() - start)
                cpus.append(time.process_time() - cpu)
                kernels.append(sum(r["sim_wall_time_s"] for r in rows))
            assert all(r["status"] == "ok" for r in rows), [r["reason"] for r in rows if r["status"] != "ok"]
            singles = []
            for _ in range(args.single_repeats):
                single_runs(specs[:1])  # compile the single-run loop
                start = time.perf_counter()
                single_runs(specs)
                singles.append(time.perf_counter() - start)
            total = args.runs * steps
            wall, kernel = statistics.median(walls), statistics.median(kernels)
            single = statistics.median(singles)
            print(f"{controller:<6}{scenario:<14}{wall:>9.3f}{min(walls):>8.3f}{total / wall:>10.2e}"
                  f"{total / kernel:>16.2e}{total / single:>16.2e}{single / wall:>10.1f}"
                  f"{statistics.median(c / w for c, w in zip(cpus, walls)):>10.2f}"
                  f"{total / statistics.median(cpus):>13.2e}")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    print("target: >= 5e6 vehicle-steps/s (batch, end to end)")


if __name__ == "__main__":
    main()
