"""Benchmark of the plant ladder: CPU time per step of one compiled closed-loop flight on each rung.

The LQR in the paper's outer loop flies the helix for 20 s at dt = 1 ms (20 000 steps) on

* ``euler``: rung 1, the paper's 12-state Euler model (the default; ideal rotors);
* ``rigid_body``: rung 2, the 13-state quaternion rigid body with rung 1's forces, its Euler view
  written after each step (:mod:`quadctl.sim.plants`);
* ``aero``: rung 3, that body on the four rotor speeds with RotorPy's rotor aerodynamics (every
  coefficient zero: the same arithmetic as with drag), with the rotors stage it always flies;
* ``euler+rotors``: rung 1 with the rotors stage on (``Motors(w_max=...)``), so that rung 3's
  ratio can be read apart from the cost of its rotors.

Each flight is the compiled loop as :func:`quadctl.sim.closed_loop.simulate_track` builds it (without
the log: a one-row sink, as a campaign's batch flies), timed around the compiled call, in the calling
thread. The rungs are flown interleaved, repetition by repetition, each first in turn; the ratio to
rung 1 is taken per repetition (paired), and the script prints the medians over the repetitions of
the process CPU time per step (``time.process_time``) and of the wall time per step beside it, and
the median and interquartile range of each paired ratio. It also prints the largest gap of rung 2's
final state from rung 1's (the agreement the tests pin).

Run: python benchmarks/bench_plants.py [--repeats 21]
Target (issue 23): rungs 2 and 3 at most 1.5x rung 1, in CPU time.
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

from quadctl.disturbances import Disturbances, Envelope, Motors  # noqa: E402
from quadctl.metrics.flight import metric_windows, zero_sample_sums, zero_step_sums  # noqa: E402
from quadctl.plants.ladder import PlantModel  # noqa: E402
from quadctl.plants.rigid_body import euler_state  # noqa: E402
from quadctl.sim.closed_loop import flight_loop  # noqa: E402
from quadctl.sim.flight_params import flight_params, no_log  # noqa: E402
from quadctl.sim.plants import plant_state  # noqa: E402
from quadctl.sim.stages import loop_state  # noqa: E402

DURATION = 20.0
DT = 1e-3
TARGET = 1.5
#: The flights: name -> (rung, rotors stage forced on).
FLIGHTS: dict[str, tuple[str, bool]] = {
    "euler": ("euler", False), "rigid_body": ("rigid_body", False), "aero": ("aero", False),
    "euler+rotors": ("euler", True),
}


def flights(controller: str, trajectory: str) -> dict[str, Any]:
    """Each flight's runner: a function of no argument flying it once, returning (process CPU s, wall s, state)."""
    b = bench_flight(controller, trajectory, DURATION, DT)
    k, outer, n = b.kernel, b.outer, b.n
    runners = {}
    for name, (rung, rotors) in FLIGHTS.items():
        dist = Disturbances(motors=Motors(w_max=1e6)) if rotors else Disturbances()
        fp = flight_params(b.prm, b.prm, b.sat, DT, n, 1, "zero", dist, Envelope(), metric_windows(1.0),
                           PlantModel(rung))
        loop = flight_loop(k.step, fp, dist, outer.reference)

        def run(fp: Any = fp, loop: Any = loop, name: str = name) -> tuple[float, float, np.ndarray]:
            x = plant_state(np.zeros(12), fp.rung)
            st, cstate, ostate, rng = loop_state(fp), k.state.copy(), np.zeros(6), np.random.default_rng(0)
            sink, samples, steps = no_log(), zero_sample_sums(), zero_step_sums()  # built outside the timing
            cpu, wall = time.process_time(), time.perf_counter()
            done = loop.kernel(k.params, cstate, outer.kernel_params, ostate, fp, loop.params, b.signals, rng, x, st,
                               sink, 0, n, 0, samples, steps)[0]
            cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
            assert done == n, f"{name}: the flight stopped at step {done}"
            return cpu, wall, x

        runners[name] = run
    return runners


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=21)
    ap.add_argument("--controller", default="lqr")
    ap.add_argument("--trajectory", default="helix")
    args = ap.parse_args()
    n = int(round(DURATION / DT))
    runners = flights(args.controller, args.trajectory)
    states = {name: run()[2] for name, run in runners.items()}  # compile or load
    gap = float(np.max(np.abs(euler_state(states["rigid_body"]) - states["euler"])))
    names = list(runners)
    cpu: dict[str, list[float]] = {name: [] for name in names}
    wall: dict[str, list[float]] = {name: [] for name in names}
    for r in range(args.repeats):
        for name in names[r % len(names):] + names[:r % len(names)]:  # each flight first in turn
            c, w, _ = runners[name]()
            cpu[name].append(c / n)
            wall[name].append(w / n)
    print(f"{args.controller} on the {args.trajectory}, {DURATION:g} s at dt = {DT:g} s ({n} steps); medians of "
          f"{args.repeats} interleaved repetitions; load average {os.getloadavg()[0]:.2f}")
    print(f"{'plant':<14} {'CPU us/step':>12} {'wall us/step':>13} {'CPU / rung 1':>13} {'IQR':>15} "
          f"{'wall / rung 1':>14}")
    for name in names:
        ratio = [c / e for c, e in zip(cpu[name], cpu["euler"], strict=True)]
        ratio_wall = [c / e for c, e in zip(wall[name], wall["euler"], strict=True)]
        q = statistics.quantiles(ratio, n=4) if len(ratio) > 1 else [ratio[0]] * 3
        print(f"{name:<14} {1e6 * statistics.median(cpu[name]):12.3f} {1e6 * statistics.median(wall[name]):13.3f} "
              f"{statistics.median(ratio):13.3f} {f'[{q[0]:.3f}, {q[2]:.3f}]':>15} "
              f"{statistics.median(ratio_wall):14.3f}")
    worst = max(statistics.median([c / e for c, e in zip(cpu[m], cpu["euler"], strict=True)])
                for m in ("rigid_body", "aero"))
    print(f"largest |rung 2 - rung 1| of the final 12-state: {gap:.3g}")
    print(f"target: rungs 2-3 <= {TARGET:g}x rung 1 in CPU time: {'met' if worst <= TARGET else 'NOT met'} "
          f"(worst {worst:.3f})")


if __name__ == "__main__":
    main()
