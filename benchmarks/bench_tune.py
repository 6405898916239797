"""Benchmark of quadctl tune: a 5-budget Pareto front, wall and CPU time, evaluations per second.

A front of one compiled controller (default PID) at 5 budgets, each
candidate one batch of 64 initial states (+-60 deg, +-10 rad/s) of 5 s at
dt = 1 ms (320 000 vehicle-steps), ``--evaluations`` candidates per budget,
on ``--workers`` local worker processes; then the MPC with 16 initial states,
either in full or (``--mpc-budgets 1``, the default) on one budget, the
whole front extrapolated from it (the budgets are independent optimizations
of equal size, so the cost scales with their number). The held-out checks
and the helices are left out: they are not the optimizer's cost.

Printed per front: wall time, CPU time of this process and its workers,
evaluations, evaluations per second of wall time, and the target.

Run: python benchmarks/bench_tune.py [--controller pid] [--evaluations 100] [--workers 2]
     [--mpc-evaluations 60] [--mpc-budgets 1] [--skip-mpc]
Targets (issue 12): the compiled controller's front within 5 min on 2 cores; the MPC's within 30 min.
"""

from __future__ import annotations

import argparse
import io
import resource
import tempfile
import time
from pathlib import Path

from quadctl.tuning.config import tuning_from_dict
from quadctl.tuning.runner import run_tuning

BUDGETS = [1.0, 2.0, 3.0, 4.0, 5.0]


def _cpu() -> float:
    """CPU seconds of this process and of its finished children (the worker processes)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def front(controller: str, budgets: list[float], states: int, evaluations: int, workers: int) -> dict[str, float]:
    """Tune ``controller`` at ``budgets`` on ``states`` initial states of 5 s at 1 ms; the figures."""
    raw = {
        "tune": {"name": f"bench-{controller}", "controllers": [controller], "budgets": budgets,
                 "evaluations": evaluations, "population": 10, "seed": 1},
        "evaluation": {"states": states, "duration": 5.0, "dt": 0.001, "seed": 1},
        "held_out": {"states": 0, "helices": False},
    }
    tuning = tuning_from_dict(raw)
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0 = time.perf_counter(), _cpu()
        report = run_tuning(tuning, Path(tmp) / "out", workers=workers, stream=io.StringIO())
        wall, cpu = time.perf_counter() - t0, _cpu() - c0
    best = {b: report.best(controller, b) for b in budgets}
    print("  front: " + ", ".join(f"B {b:g}: L2_x {p.best.score.L2_x:.3f}" if p and p.best else f"B {b:g}: -"
                                  for b, p in best.items()))
    return {"wall": wall, "cpu": cpu, "evaluations": report.evaluations}


def show(name: str, fig: dict[str, float], scale: float, target_s: float) -> None:
    """Print one front's figures (``scale`` > 1: extrapolated from a fraction of the budgets)."""
    wall = fig["wall"] * scale
    note = f" (extrapolated x{scale:g} from {fig['wall']:.1f} s)" if scale != 1 else ""
    print(f"{name}: wall {wall:.1f} s{note}, CPU {fig['cpu'] * scale:.1f} s, {fig['evaluations'] * scale:.0f} "
          f"evaluations, {fig['evaluations'] / fig['wall']:.2f} evaluations/s; target {target_s / 60:g} min: "
          f"{'met' if wall <= target_s else 'MISSED'}")


def main() -> None:
    """Run the two fronts and print their figures."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--controller", default="pid", choices=("pid", "lqr", "fl", "smc"))
    ap.add_argument("--evaluations", type=int, default=100, help="candidates per budget")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--mpc-evaluations", type=int, default=60, help="MPC candidates per budget")
    ap.add_argument("--mpc-budgets", type=int, default=1, choices=range(1, 6),
                    help="MPC budgets actually run (the front of 5 extrapolated)")
    ap.add_argument("--skip-mpc", action="store_true")
    args = ap.parse_args()
    print(f"{args.controller}: 5 budgets x {args.evaluations} candidates x 64 states of 5 s at 1 ms, "
          f"{args.workers} workers")
    show(args.controller, front(args.controller, BUDGETS, 64, args.evaluations, args.workers), 1.0, 300.0)
    if not args.skip_mpc:
        print(f"mpc: {args.mpc_budgets} of 5 budgets x {args.mpc_evaluations} candidates x 16 states of 5 s")
        fig = front("mpc", BUDGETS[-args.mpc_budgets:], 16, args.mpc_evaluations, args.workers)
        show("mpc", fig, 5 / args.mpc_budgets, 1800.0)


if __name__ == "__main__":
    main()
