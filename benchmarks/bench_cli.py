"""Benchmark of the command line's start-up: what a user waits for besides the simulation itself.

Runs, interleaved, ``--repeats`` times each (after one untimed round that
warms numba's disk cache and the file cache):

* ``python -c "import numpy, numba"``: the floor every quadctl command stands on;
* ``quadctl track --trajectory helix --controller lqr --json``: a whole 20 s
  flight with its JSON on stdout (imports, preset, the loop loaded from
  numba's cache, the flight, the metrics);
* ``quadctl --help``.

It prints the medians of the wall time and of the CPU time (user + system of
the child process) of each, the ratio of the track command's median wall
time to the floor's (measured side by side, so a neighbour's load on this
shared machine weighs on both), and the track command's own ``setup_time_s``
and ``sim_wall_time_s`` (from its JSON) beside the flight time that
benchmarks/bench_closed_loop.py measures.

Run: python benchmarks/bench_cli.py [--repeats 9]
Targets (issue 10): track --json <= 3x the floor; --help <= 0.5 s.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import time

TARGET_TRACK_RATIO = 3.0
TARGET_HELP_S = 0.5


def _quadctl() -> list[str]:
    exe = shutil.which("quadctl")
    return [exe] if exe else [sys.executable, "-m", "quadctl"]


COMMANDS: dict[str, list[str]] = {
    "import numpy, numba": [sys.executable, "-c", "import numpy, numba"],
    "quadctl track ... --json": [*_quadctl(), "track", "--trajectory", "helix", "--controller", "lqr", "--json"],
    "quadctl --help": [*_quadctl(), "--help"],
}


def run(cmd: list[str]) -> tuple[float, float, str]:
    """(wall s, CPU s of the child, stdout) of one run of ``cmd``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=9)
    args = ap.parse_args()
    for cmd in COMMANDS.values():
        run(cmd)  # warm the disk caches
    samples: dict[str, list[tuple[float, float]]] = {name: [] for name in COMMANDS}
    track_json = []
    for _ in range(args.repeats):
        for name, cmd in COMMANDS.items():
            wall, cpu, out = run(cmd)
            samples[name].append((wall, cpu))
            if "track" in name:
                track_json.append(json.loads(out))
    print(f"median of {args.repeats} interleaved runs; load average {os.getloadavg()[0]:.2f}")
    print(f"{'command':<28}{'wall s':>9}{'cpu s':>9}")
    med = {}
    for name, values in samples.items():
        med[name] = statistics.median(w for w, _ in values)
        print(f"{name:<28}{med[name]:>9.3f}{statistics.median(c for _, c in values):>9.3f}")
    paired = zip(samples["quadctl track ... --json"], samples["import numpy, numba"], strict=True)
    ratios = [t[0] / f[0] for t, f in paired]
    setup = statistics.median(d["metrics"]["setup_time_s"] for d in track_json)
    flight = statistics.median(d["metrics"]["sim_wall_time_s"] for d in track_json)
    print(f"track / floor: {med['quadctl track ... --json'] / med['import numpy, numba']:.2f} "
          f"(median of the paired ratios {statistics.median(ratios):.2f}); target <= {TARGET_TRACK_RATIO}")
    print(f"--help: {med['quadctl --help']:.3f} s; target <= {TARGET_HELP_S} s")
    print(f"track's own figures: setup_time_s {setup:.3f} s, sim_wall_time_s {flight * 1e3:.2f} ms (the flight)")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
