"""Benchmark of the batched engine: vehicle-steps per second of simulate_batch, against a minimal batch.

For each inner controller with a compiled kernel (PID, LQR, FL, SMC, the geometric SO(3) law, INDI, the
PX4-style cascade) it flies
a batch of N runs of 20 s at dt = 1 ms on the ascent helix (20 000 steps
each, one seed per run) and prints, as medians over ``--repeats``
repetitions (after one untimed batch of the same size: loading the loop,
starting the threads), interleaved with the reference:

* ``batch``: the wall time of :func:`quadctl.sim.batch.simulate_batch` end to
  end (building the controllers, sampling the winds, flying, the rows) and
  its vehicle-steps per second, N x 20 000 / wall;
* ``reference``: the same N nominal flights by the minimal loop of
  benchmarks/reference_loop.py (the same closed loop and nothing else),
  flown by a pool of as many threads as the batch uses (the loop releases
  the GIL), one flight per call, as quadctl's batch flies its runs;
* ``ratio``: the median over the repetitions of batch / reference of each
  repetition's pair (nominal scenario only: the reference has no
  disturbances), in wall time and in CPU time;
* ``steps/cpu-s``: vehicle-steps per second of this process's CPU time, the
  engine's cost per core, less sensitive to a neighbour taking a core;
* ``cpu/wall``: how many cores the batch kept busy;
* ``chunks/batch``: the same runs flown as a sweep's worker flies them (chunks of
  :data:`~quadctl.campaign.plan.COMPILED_CHUNK` runs, each :func:`quadctl.campaign.runner.run_chunk`'s
  Arrow table, then checked as the sweep checks a part: :func:`quadctl.campaign.storage.chunk_to_part`),
  over ``batch``, in CPU time (issue 25: within 1.1).

A second scenario, ``dryden+noise`` (Dryden turbulence on a 3 m/s mean wind,
sampled per run, and sensor noise on angles, rates and velocity drawn in the
loop), shows what the disturbance stages cost.

Run: python benchmarks/bench_batch.py [--runs 200] [--repeats 5] [--controllers pid,lqr] [--scenarios nominal]
Targets: ratio <= 1.3 (issue 10); >= 5e6 vehicle-steps/s on 2 cores (issue 5).
"""

from __future__ import annotations

import argparse
import functools
import os
import statistics
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from reference_loop import reference_flight  # noqa: E402

from quadctl.campaign.plan import COMPILED_CHUNK  # noqa: E402
from quadctl.campaign.runner import run_chunk  # noqa: E402
from quadctl.campaign.storage import chunk_to_part, result_schema  # noqa: E402
from quadctl.controllers import make_controller  # noqa: E402
from quadctl.disturbances import Disturbances, SensorNoise  # noqa: E402
from quadctl.outer_loop import OuterLoop  # noqa: E402
from quadctl.sim.batch import default_threads, simulate_batch  # noqa: E402
from quadctl.sim.spec import RunSpec  # noqa: E402
from quadctl.study import load_study  # noqa: E402
from quadctl.trajectories import resolve_trajectory  # noqa: E402
from quadctl.wind import DrydenTurbulence  # noqa: E402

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


def reference_batch(controller: str, runs: int):  # noqa: ANN201
    """A function flying ``runs`` nominal flights of the reference loop in parallel; its final states."""
    study = load_study("corrected")
    prm = study.vehicle.model_params(study.config.gyro)
    sat = study.vehicle.saturation
    c = make_controller(controller, prm, study.controller_config(controller), sat)
    c.reset(DT)
    k = c.kernel()
    outer = OuterLoop(prm, study.outer_loop)
    outer.reset(DT)
    n = int(round(DURATION / DT))
    vref = np.ascontiguousarray(resolve_trajectory("helix").velocity(np.arange(n + 1) * DT))
    lower, upper = np.array(sat.lower), np.array(sat.upper)
    flight = reference_flight(k.step)

    def one(_: int) -> np.ndarray:
        return flight(k.params, k.state.copy(), outer.kernel_params, prm, lower, upper, vref, DT, n, np.zeros(12))

    def fly() -> list[np.ndarray]:
        with ThreadPoolExecutor(max_workers=default_threads()) as pool:
            return list(pool.map(one, range(runs)))

    return fly


def chunked(specs: list[RunSpec]):  # noqa: ANN201
    """A function flying ``specs`` as a sweep's worker does, chunk by chunk, each table checked as a part."""
    schema = result_schema([])
    chunks = [specs[i : i + COMPILED_CHUNK] for i in range(0, len(specs), COMPILED_CHUNK)]  # one controller's runs

    def fly() -> int:
        return sum(chunk_to_part(run_chunk(c), c, schema).num_rows for c in chunks)

    return fly


def timed(call) -> tuple[float, float, object]:  # noqa: ANN001
    """(wall s, CPU s of this process, result) of ``call()``."""
    wall, cpu = time.perf_counter(), time.process_time()
    out = call()
    return time.perf_counter() - wall, time.process_time() - cpu, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--controllers", default="pid,lqr,fl,smc,geometric,indi,px4",
                    help="comma-separated inner controllers")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated scenarios")
    args = ap.parse_args()
    steps = int(round(DURATION / DT))
    total = args.runs * steps
    print(f"{args.runs} runs x {DURATION:g} s at dt = {DT:g} s ({steps} steps each); {default_threads()} threads; "
          f"medians of {args.repeats}; load average {os.getloadavg()[0]:.2f}")
    print(f"{'inner':<10}{'scenario':<14}{'batch s':>9}{'steps/s':>10}{'steps/cpu-s':>13}{'cpu/wall':>10}"
          f"{'reference s':>13}{'ratio wall':>12}{'ratio cpu':>11}{'chunks/batch cpu':>18}")
    for controller in args.controllers.split(","):
        for scenario in args.scenarios.split(","):
            specs = specs_for(controller, scenario, args.runs)
            rows = simulate_batch(specs)  # warm up: load the loop, start the threads
            assert all(r["status"] == "ok" for r in rows), [r["reason"] for r in rows if r["status"] != "ok"]
            ref = reference_batch(controller, args.runs) if scenario == "nominal" else None
            if ref is not None:
                final = ref()
                rows = simulate_batch(specs, final_state=True)
                assert np.array_equal(final[0], rows[0]["final_state"]), "the reference flies another flight"
            batches, refs, chunks = [], [], []
            sweep = chunked(specs)
            sweep()
            for _ in range(args.repeats):
                batches.append(timed(functools.partial(simulate_batch, specs))[:2])
                chunks.append(timed(sweep)[:2])
                if ref is not None:
                    refs.append(timed(ref)[:2])
            wall = statistics.median(b[0] for b in batches)
            cpu = statistics.median(b[1] for b in batches)
            line = (f"{controller:<10}{scenario:<14}{wall:>9.3f}{total / wall:>10.2e}{total / cpu:>13.2e}"
                    f"{statistics.median(b[1] / b[0] for b in batches):>10.2f}")
            if refs:
                r_wall = statistics.median(r[0] for r in refs)
                ratio_wall = statistics.median(b[0] / r[0] for b, r in zip(batches, refs, strict=True))
                ratio_cpu = statistics.median(b[1] / r[1] for b, r in zip(batches, refs, strict=True))
                line += f"{r_wall:>13.3f}{ratio_wall:>12.3f}{ratio_cpu:>11.3f}"
            else:
                line += f"{'':>36}"
            line += f"{statistics.median(c[1] / b[1] for b, c in zip(batches, chunks, strict=True)):>18.3f}"
            print(line)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    print("targets: ratio <= 1.3; >= 5e6 vehicle-steps/s (batch, end to end, 2 cores); chunks/batch <= 1.1")


if __name__ == "__main__":
    main()
