"""Benchmark of the MPC attitude controller (eq. 52) on the Section 3.1 closed loop.

Runs the attitude study from the paper's initial condition (angles 20 deg,
rates 10 rad/s) for ``--duration`` s (default 20) at plant step ``--dt``
(default 1 ms) with the Table 2 MPC (Ts = 0.01 s: one solve per call, 2000
calls), ``--reps`` times with the fast solver (sqpmethod + qrqp +
Gauss-Newton) and ``--ipopt-reps`` times with IPOPT solved to convergence.

Solve times are measured around each ``command`` call (Python overhead
included), as wall time (``time.perf_counter``) and as the process's CPU time
(``time.process_time``): on a shared machine the wall time also counts the
time the process waited for a core, the CPU time does not. They are reported
separately over the transient (the first ``--transient`` s, default 0.3 s:
30 solves from the initial state, most of them on the bounds) and over the
whole run, in which most solves are at rest and cost one or two
iterations: mean, median, p95, p99 and max, each the median across
repetitions (the min-max across repetitions of the median beside it), and the
first (cold) solve. Also printed: the number of solves the solver reported as
unconverged (:meth:`quadctl.controllers.mpc.MPC.solver_stats`) in each window,
and the closed-loop figures L2_x and L2_u of Table 3 over the run
(:data:`quadctl.metrics.attitude.ATTITUDE_METRICS`).

Construction: building the fast solver's MPC, ``MPC(...)``, and its first
solve, which builds the solver and compiles its functions to C
(:mod:`quadctl.codegen`): cold, in an empty cache directory
(``QUADCTL_CACHE_DIR`` set to a temporary one; ``--cold-reps`` times), and
warm, from the cache (``--reps`` times), as wall time and as CPU time of the
process and its children (the compiler), medians. ``--no-codegen`` runs
everything with the interpreted functions (``QUADCTL_CC=none``), the
fallback without a C compiler. The figures are printed, not asserted: this
is a benchmark, not a timed test.

    python benchmarks/bench_mpc.py [--duration 20] [--dt 1e-3] [--reps 5] [--ipopt-reps 3]
                                   [--transient 0.3] [--gyro-speed held|exact]
                                   [--cold-reps 3] [--no-codegen]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from quadctl.controllers.mpc import MPC, MPCConfig
from quadctl.metrics.timing import time_stats
from quadctl.params import builtin_vehicle
from quadctl.sim.attitude import AttitudeRun, paper_initial_state, simulate_attitude

#: Targets of the fast solver over the transient (ms), its first solve (ms), its L2_x gap to IPOPT.
TARGET_MEDIAN_MS = 0.2
TARGET_P99_MS = 1.0
TARGET_FIRST_MS = 5.0
TARGET_L2X_REL = 0.005

#: Table 3 of the paper, MPC row.
PAPER_L2U = 3.70
PAPER_L2X = 0.65

STATS = ("mean", "median", "p95", "p99", "max")


@dataclass
class Flight:
    """One closed-loop run with the wall and CPU time (s) and the unconverged flag of each solve."""

    run: AttitudeRun
    wall_s: np.ndarray
    cpu_s: np.ndarray
    unconverged: np.ndarray


def timed(controller: MPC) -> tuple[list[float], list[float], list[bool]]:
    """Wrap ``controller.command`` to record wall time, CPU time and whether its solve was unconverged.

    The records restart at every ``reset`` (the simulator calls the controller
    once to warm up, then resets it).
    """
    wall: list[float] = []
    cpu: list[float] = []
    flags: list[bool] = []
    command, reset = controller.command, controller.reset

    def timed_command(t: float, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
        before = controller.solver_stats()["unconverged"]
        c0, w0 = time.process_time(), time.perf_counter()
        u = command(t, x, ref)
        w1, c1 = time.perf_counter(), time.process_time()
        wall.append(w1 - w0)
        cpu.append(c1 - c0)
        flags.append(controller.solver_stats()["unconverged"] > before)
        return u

    def timed_reset(dt: float) -> None:
        reset(dt)
        wall.clear()
        cpu.clear()
        flags.clear()

    controller.command = timed_command  # type: ignore[method-assign]
    controller.reset = timed_reset  # type: ignore[method-assign]
    return wall, cpu, flags


def fly(config: MPCConfig, duration: float, dt: float) -> Flight:
    """One Section 3.1 run with a freshly built Table 2 MPC using ``config``."""
    vehicle = builtin_vehicle()
    prm = vehicle.model_params()
    controller = MPC(prm, config, vehicle.saturation)
    wall, cpu, flags = timed(controller)
    x0 = paper_initial_state()
    run = simulate_attitude(controller, prm, vehicle.saturation, x0, duration, dt, engine="python")
    if run.status != "ok":
        raise SystemExit(f"{config.solver}: the closed loop diverged: {run.reason}")
    if controller.failure:
        raise SystemExit(f"{config.solver}: {controller.failure}")
    return Flight(run, np.array(wall), np.array(cpu), np.array(flags))


def build_once(config: MPCConfig) -> dict[str, float | str]:
    """Wall times (ms) of ``MPC(...)`` and of its first solve, their CPU time with the children's, the codegen."""
    vehicle = builtin_vehicle()
    prm = vehicle.model_params()
    t0, w0 = os.times(), time.perf_counter()
    controller = MPC(prm, config, vehicle.saturation)
    w1 = time.perf_counter()
    controller.solve(paper_initial_state(), np.zeros(9))
    w2, t1 = time.perf_counter(), os.times()
    cpu = sum(t1[:4]) - sum(t0[:4])  # user and system time of the process and its children
    return {"construct_ms": (w1 - w0) * 1e3, "first_solve_ms": (w2 - w1) * 1e3,
            "total_ms": (w2 - w0) * 1e3, "cpu_ms": cpu * 1e3, "codegen": controller.codegen}


def construction(config: MPCConfig, cold_reps: int, warm_reps: int) -> None:
    """Print the construction and first-solve times, cold (empty cache directory) and warm (medians)."""
    saved = os.environ.get("QUADCTL_CACHE_DIR")
    rows: dict[str, list[dict[str, float | str]]] = {"cold": [], "warm": []}
    try:
        with tempfile.TemporaryDirectory() as warm_dir:
            for _ in range(cold_reps):
                with tempfile.TemporaryDirectory() as cold_dir:
                    os.environ["QUADCTL_CACHE_DIR"] = cold_dir
                    rows["cold"].append(build_once(config))
            os.environ["QUADCTL_CACHE_DIR"] = warm_dir
            build_once(config)  # fills the cache
            rows["warm"] = [build_once(config) for _ in range(warm_reps)]
    finally:
        if saved is None:
            os.environ.pop("QUADCTL_CACHE_DIR", None)
        else:
            os.environ["QUADCTL_CACHE_DIR"] = saved
    print(f"  construction, MPC(...) then its first solve (ms, median of {cold_reps} cold, {warm_reps} warm):")
    for label, runs in rows.items():
        med = {k: float(np.median([float(r[k]) for r in runs])) for k in ("construct_ms", "first_solve_ms",
                                                                           "total_ms", "cpu_ms")}
        print(f"    {label}: MPC() {med['construct_ms']:.1f}, first solve {med['first_solve_ms']:.1f}, "
              f"total wall {med['total_ms']:.1f}, cpu (with the compiler's) {med['cpu_ms']:.1f}; "
              f"functions {runs[0]['codegen']}")


def window_stats(flights: list[Flight], solves: int | None) -> dict[str, dict[str, np.ndarray]]:
    """Per clock ("wall", "cpu"): each statistic (ms) over the first ``solves`` solves, per repetition."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for clock in ("wall", "cpu"):
        per_rep = [time_stats(getattr(f, f"{clock}_s")[:solves]) for f in flights]
        out[clock] = {k: np.array([s[k] for s in per_rep]) for k in (*STATS, "first")}
    return out


def print_window(label: str, flights: list[Flight], solves: int | None) -> dict[str, dict[str, np.ndarray]]:
    """Print the statistics of one window (wall and CPU, median and range across repetitions)."""
    stats = window_stats(flights, solves)
    n = flights[0].wall_s[:solves].size
    unconverged = [int(f.unconverged[:solves].sum()) for f in flights]
    print(f"  {label}: {n} solves, unconverged per repetition {unconverged}")
    print(f"    {'ms':<6}" + "".join(f"{k:>22}" for k in STATS))
    for clock in ("wall", "cpu"):
        values = (stats[clock][k] for k in STATS)
        cells = "".join(f"{np.median(v):.4f} [{v.min():.3f}-{v.max():.3f}]".rjust(22) for v in values)
        print(f"    {clock:<6}{cells}")
    return stats


def benchmark(config: MPCConfig, reps: int, duration: float, dt: float, transient: float) -> dict:
    """Fly ``reps`` runs; print the solve times over the transient and the whole run; return the figures."""
    flights = [fly(config, duration, dt) for _ in range(reps)]
    for f in flights[1:]:
        if not np.array_equal(f.run.x, flights[0].run.x):
            raise SystemExit(f"{config.solver}: repetitions gave different trajectories")
    n_transient = int(round(transient / flights[0].run.controller_period))
    print(
        f"\n{config.solver} (gyro_speed = {config.gyro_speed}): {reps} repetitions; "
        "median across repetitions [min-max]"
    )
    first = np.array([f.wall_s[0] for f in flights]) * 1e3
    first_cpu = np.array([f.cpu_s[0] for f in flights]) * 1e3
    print(f"  first (cold) solve: wall {np.median(first):.4f} ms, cpu {np.median(first_cpu):.4f} ms")
    figures = {
        "transient": print_window(f"transient (first {transient:g} s)", flights, n_transient),
        "whole": print_window(f"whole run ({duration:g} s)", flights, None),
        "first_ms": float(np.median(first)),
        "unconverged": int(flights[0].unconverged.sum()),
        "run": flights[0].run,
    }
    return figures


def main() -> None:
    """Run both solvers, print the figures and whether each target is met."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="closed-loop horizon, s")
    ap.add_argument("--dt", type=float, default=1e-3, help="plant integration step, s")
    ap.add_argument("--reps", type=int, default=5, help="repetitions with the fast solver")
    ap.add_argument("--ipopt-reps", type=int, default=3, help="repetitions with IPOPT")
    ap.add_argument("--transient", type=float, default=0.3, help="the transient window from t = 0, s")
    ap.add_argument("--gyro-speed", choices=("held", "exact"), default="held", help="MPCConfig.gyro_speed")
    ap.add_argument("--cold-reps", type=int, default=3, help="constructions with an empty compile cache")
    ap.add_argument("--no-codegen", action="store_true", help="interpreted functions (QUADCTL_CC=none)")
    args = ap.parse_args()
    if args.no_codegen:
        os.environ["QUADCTL_CC"] = "none"

    print(f"MPC attitude benchmark: Section 3.1, {args.duration:g} s at dt = {args.dt:g} s, Table 2 MPC")
    print(
        f"python {platform.python_version()}, casadi {ca.__version__}, {os.cpu_count()} CPUs, "
        f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}"
    )
    results = {}
    for solver, reps in (("sqpmethod", args.reps), ("ipopt", args.ipopt_reps)):
        config = MPCConfig(solver=solver, gyro_speed=args.gyro_speed)
        results[solver] = benchmark(config, reps, args.duration, args.dt, args.transient)
        if solver == "sqpmethod":
            construction(config, args.cold_reps, reps)

    print(f"\nSection 3.1 figures over {args.duration:g} s (Table 3, MPC: L2_u 3.70, L2_x 0.65)")
    print(f"  {'solver':>10} {'L2_u':>10} {'L2_x':>10}")
    for solver in results:
        m = results[solver]["run"].metrics
        print(f"  {solver:>10} {m['L2_u']:>10.5f} {m['L2_x']:>10.5f}")

    fast_x, fast_u = (results["sqpmethod"]["run"].metrics[k] for k in ("L2_x", "L2_u"))
    ref_x, ref_u = (results["ipopt"]["run"].metrics[k] for k in ("L2_x", "L2_u"))
    rel_x = abs(fast_x - ref_x) / ref_x
    rel_u = abs(fast_u - ref_u) / ref_u
    print(f"  relative difference sqpmethod vs ipopt: L2_x {rel_x:.2e}, L2_u {rel_u:.2e}")
    print(f"  vs Table 3: L2_x {fast_x / PAPER_L2X - 1:+.1%}, L2_u {fast_u / PAPER_L2U - 1:+.1%}")

    fast = results["sqpmethod"]
    wall = fast["transient"]["wall"]
    print(f"\nTargets (sqpmethod, wall time, median across repetitions; transient {args.transient:g} s)")
    for label, value, target in (
        ("transient median (ms)", float(np.median(wall["median"])), TARGET_MEDIAN_MS),
        ("transient p99 (ms)", float(np.median(wall["p99"])), TARGET_P99_MS),
        ("first solve (ms)", fast["first_ms"], TARGET_FIRST_MS),
        ("unconverged solves", fast["unconverged"], 0),
        ("L2_x vs ipopt (rel)", rel_x, TARGET_L2X_REL),
    ):
        print(f"  {label:<22} {value:<10.4g} <= {target:<8g} {'met' if value <= target else 'MISSED'}")


if __name__ == "__main__":
    main()
