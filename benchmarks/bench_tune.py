"""Benchmark of quadctl tune: where a tuning's CPU goes, the example's wall and CPU time, the LQR front checked.

Three studies (each prints its figures with the load average at its start and end):

``profile`` (default): the README's small tuning (PID and LQR, budgets 2 and 4, 4 states of 1 s at 2 ms)
in this process, its CPU split into the flights (the engine's calls, from each candidate's ``flight_cpu_s``;
the presets' and held-out flights are counted with them), pycma's import, the compile phase, the figures
and the rest.

``example``: examples/fair_comparison.toml (``--controllers`` a subset, e.g. ``pid,lqr,fl,smc`` or ``mpc``;
``--seed`` its optimizer seed) on ``--workers`` local processes into a fresh folder: wall time, CPU time of
this process and its workers, evaluations, the flights' share of the CPU, the convergence of every
optimization. Targets (issue 19): flights >= 70 % of the CPU; PID, LQR, FL and SMC within 10 min, the MPC
within 40 min, on 2 cores.

``lqr``: the LQR's front points at B = 2 and B = 4 on the example's evaluation set (16 states of 3 s at
1 ms, seed 1), default settings, three optimizer seeds, against an independent search of our own: the LQR
gain depends only on the ratios q_i / r_j (per axis group: roll-pitch rate and angle weights over r1, yaw's
over r3), so scipy's differential evolution over the four log-ratios (penalised budget violation) and a
Nelder-Mead polish of its best. Passes when every seed's point is within 1 % of the independent best and the
seeds within 1 % of each other (exit 1 otherwise). ``--from DIR`` takes the seeds' points from a finished run
of the example (its LQR optimizations at B = 2 and 4 are the same: each budget's point is its own).

Run: python benchmarks/bench_tune.py [profile | example [--controllers pid,lqr,fl,smc] [--seed 1] [--budgets 2,4]
     [--agreement runs]
     | lqr [--from DIR]] [--workers 2] [--out DIR]
"""

from __future__ import annotations

import argparse
import io
import json
import math
import os
import resource
import sys
import tempfile
import time
import tomllib
from collections.abc import Sequence
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from quadctl.tuning.config import tuning_from_dict
from quadctl.tuning.evaluate import Score, Task, evaluate_tasks, initial_states
from quadctl.tuning.optimize import CONVERGED, LOG_NAME
from quadctl.tuning.runner import _plant, run_tuning

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "fair_comparison.toml"
SMALL = {
    "tune": {"name": "small", "controllers": ["pid", "lqr"], "budgets": [2.0, 4.0], "evaluations": 8,
             "population": 4},
    "evaluation": {"states": 4, "duration": 1.0, "dt": 0.002},
    "held_out": {"states": 4, "helices": False},
}


def _cpu() -> float:
    """CPU seconds of this process and of its finished children (the worker processes)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _load() -> str:
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def _flight_cpu(out: Path, flown_after: int = 0) -> tuple[float, int]:
    """The flights' CPU (s) of the log's records from line ``flown_after`` on, and their number."""
    lines = (out / LOG_NAME).read_text().splitlines()[flown_after:]
    scores = [json.loads(x)["score"] for x in lines if x.strip()]
    return sum(s.get("flight_cpu_s", 0.0) for s in scores), len(scores)


def profile(out: Path) -> None:
    """The small tuning in this process, its phases timed in CPU seconds: where its CPU goes."""
    from quadctl.tuning import runner

    spent: dict[str, float] = {}

    def timed(name: str, fn: Any) -> Any:
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            c = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[name] = spent.get(name, 0.0) + time.process_time() - c
        return wrapper

    phases = {"import of pycma": "import_cma", "compile phase (the kernels from the cache)": "compile_phase",
              "figures": "write_figures"}
    originals = {attr: getattr(runner, attr) for attr in phases.values()}
    for name, attr in phases.items():
        setattr(runner, attr, timed(name, originals[attr]))
    print(f"profile: the README's small tuning in this process ({_load()})")
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        report = runner.run_tuning(tuning_from_dict(SMALL), out, workers=1, stream=io.StringIO())
    finally:
        for attr, fn in originals.items():
            setattr(runner, attr, fn)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    flights, n = _flight_cpu(out)
    spent["flights (the engine's calls)"] = flights
    print(f"  {report.evaluations} candidates, {n} batches flown; wall {wall:.2f} s, CPU {cpu:.2f} s")
    for k, v in sorted(spent.items(), key=lambda kv: -kv[1]):
        print(f"  {k:44s} {v:6.2f} s  {100 * v / cpu:5.1f} % of the CPU")
    print(f"  {'the rest':44s} {cpu - sum(spent.values()):6.2f} s")


def example(out: Path, controllers: Sequence[str] | None, seed: int | None, workers: int,
            budgets: Sequence[float] | None = None, agreement: str = "") -> dict[str, Any]:
    """The example at its default settings (or a subset of its controllers or of its budgets, another seed,
    another ``agreement`` of the convergence test) into ``out``. Each (controller, budget, replicate) is its own
    optimization, seeded by those alone, and converges with its (controller, budget)'s other replicates only, so a
    subset's points are exactly those of the whole example."""
    raw = tomllib.loads(EXAMPLE.read_text(encoding="utf-8"))
    if budgets:
        raw["tune"].update(budgets=list(budgets), preset_budgets=False)
    if controllers:
        raw["tune"]["controllers"] = list(controllers)
        raw["controllers"] = {k: v for k, v in raw.get("controllers", {}).items() if k in controllers}
    if seed is not None:
        raw["tune"]["seed"] = seed
    if agreement:
        raw["tune"]["agreement"] = agreement
    tuning = tuning_from_dict(raw, EXAMPLE)
    print(f"example: {', '.join(c.name for c in tuning.controllers)}, seed {tuning.settings.seed}, "
          f"{tuning.settings.replicates} replicates, agreement of {tuning.settings.agreement}, {workers} workers, "
          f"into {out} ({_load()})")
    t0, c0 = time.perf_counter(), _cpu()
    report = run_tuning(tuning, out, workers=workers, stream=sys.stderr)
    wall, cpu = time.perf_counter() - t0, _cpu() - c0
    flights, n = _flight_cpu(out)
    opts = report.optimizations
    converged = sum(o.status == CONVERGED for o in opts)
    print(f"  wall {wall:.0f} s ({wall / 60:.1f} min), CPU {cpu:.0f} s (this process and its workers), "
          f"{report.evaluations} candidates ({n} batches flown), flights {flights:.0f} s = "
          f"{100 * flights / cpu:.1f} % of the CPU; {converged} of {len(opts)} optimizations converged "
          f"({_load()})")
    for c in tuning.controllers:
        mine = [o for o in opts if o.tuning.name == c.name]
        print(f"  {c.name}: {sum(len(o.candidates) for o in mine)} candidates, "
              f"{sum(o.status == CONVERGED for o in mine)} of {len(mine)} converged")
    return {"wall": wall, "cpu": cpu, "flights": flights}


# --------------------------------------------------------------------------- the independent LQR search
_CONTEXT: dict[str, Any] = {}


def _lqr_config(logratio: Sequence[float]) -> dict[str, Any]:
    """The LQR config of four log10 ratios: roll-pitch rate and angle weights over r1, yaw's over r3."""
    rr, ra, yr, ya = (10.0 ** float(v) for v in logratio)
    return {"q": [rr, rr, yr, ra, ra, ya], "r": [1.0, 1.0, 1.0], "q_order": "rates_angles", "undetectable": "error"}


def _lqr_scores(batch: Sequence[Sequence[float]]) -> list[Score]:
    ctx = _CONTEXT
    return evaluate_tasks([Task("lqr", _lqr_config(x), ctx["states"], 3.0, 0.001, ctx["plant"]) for x in batch])


def _independent_best(budget: float, pool: Any, workers: int) -> tuple[float, float, int]:
    """The best L2_x within ``budget`` of differential evolution and a Nelder-Mead polish: (L2_x, L2_u, evals)."""
    from scipy.optimize import differential_evolution, minimize

    seen: list[Score] = []

    def penalised(s: Score) -> float:
        if not (s.feasible and math.isfinite(s.L2_x)):
            return 1e3
        return s.L2_x + 10.0 * max(0.0, s.L2_u - budget) / budget

    def many(_f: Any, xs: Any) -> list[float]:
        xs = [list(x) for x in xs]
        parts = [xs[i::4 * workers] for i in range(4 * workers)]
        scores: list[Score] = [None] * len(xs)  # type: ignore[list-item]
        for i, res in enumerate(pool.map(_lqr_scores, parts)):
            for j, s in enumerate(res):
                scores[i + j * 4 * workers] = s
        seen.extend(scores)
        return [penalised(s) for s in scores]

    bounds = [(-1.0, 10.0)] * 4
    # ``many`` scores each generation in parallel and keeps every score; the function it is handed is unused
    de = differential_evolution(lambda x: math.nan, bounds, popsize=15, maxiter=120, tol=1e-8,  # noqa: ARG005
                                seed=2024, polish=False, updating="deferred", workers=many, init="sobol")
    minimize(lambda x: many(None, [x])[0], de.x, method="Nelder-Mead",
             options={"xatol": 1e-5, "fatol": 1e-7, "maxfev": 600})  # every evaluation is kept in ``seen``
    ok = [s for s in seen if s.feasible and math.isfinite(s.L2_x) and s.L2_u <= budget]
    best = min(ok, key=lambda s: s.L2_x)
    return best.L2_x, best.L2_u, len(seen)


def _tuned_lqr(out: Path, budgets: Sequence[float], workers: int, done: Path | None) -> dict[float, list[Any]]:
    """Each seed's (L2_x, status) of the LQR at ``budgets``: from the finished example in ``done`` (its LQR
    optimizations at those budgets are this very check: each budget's point from its own), else tuned here."""
    if done is None:
        raw = tomllib.loads(EXAMPLE.read_text(encoding="utf-8"))
        raw["tune"].update({"name": "lqr-check", "controllers": ["lqr"], "budgets": list(budgets),
                            "preset_budgets": False})
        raw["held_out"] = {"states": 0, "helices": False}
        t0, c0 = time.perf_counter(), _cpu()
        run_tuning(tuning_from_dict(raw, EXAMPLE), out, workers=workers, stream=io.StringIO())
        print(f"  tuner: wall {time.perf_counter() - t0:.0f} s, CPU {_cpu() - c0:.0f} s")
        done = out
    fronts = json.loads((done / "results.json").read_text())["fronts"]["lqr"]
    return {b: [((s["score"] or {}).get("L2_x", math.inf), s["status"], s["evaluations"])
                for s in next(p for p in fronts if p["budget"] == b)["seeds"]] for b in budgets}


def lqr_check(out: Path, workers: int, done: Path | None) -> bool:
    """The tuner's LQR points at B = 2 and 4 (three seeds) against the independent search; whether they pass."""
    budgets = [2.0, 4.0]
    tuning = tuning_from_dict(tomllib.loads(EXAMPLE.read_text(encoding="utf-8")), EXAMPLE)
    print(f"lqr: the tuner (default settings, {tuning.settings.replicates} seeds) at B = 2, 4 on the example's "
          f"evaluation set{f' (from {done})' if done else ''}, against differential evolution over the ratios q/r "
          f"({_load()})")
    tuned = _tuned_lqr(out, budgets, workers, done)
    _CONTEXT.update(plant=_plant(tuning.settings.preset),
                    states=tuple(tuple(float(v) for v in s) for s in initial_states(tuning.evaluation)))
    ok = True
    with get_context("fork").Pool(workers) as pool:
        for b in budgets:
            t1, c1 = time.perf_counter(), _cpu()
            ref, ref_u, evals = _independent_best(b, pool, workers)
            seeds = [x for x, _, _ in tuned[b]]
            off = [x / ref - 1 for x in seeds]
            spread = (max(seeds) - min(seeds)) / min(seeds)
            good = all(abs(d) <= 0.01 for d in off) and spread <= 0.01
            ok &= good
            print(f"  B {b:g}: independent best L2_x {ref:.5f} (L2_u {ref_u:.4f}; {evals} evaluations, "
                  f"{time.perf_counter() - t1:.0f} s wall, {_cpu() - c1:.0f} s CPU); seeds "
                  + ", ".join(f"{x:.5f} ({100 * d:+.2f} %, {st}, {n} evaluations)"
                              for (x, st, n), d in zip(tuned[b], off, strict=True))
                  + f"; seed spread {100 * spread:.2f} %: {'PASS' if good else 'FAIL'}")
    return ok


def main() -> None:
    """Run the chosen study and print its figures."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("study", nargs="?", default="profile", choices=("profile", "example", "lqr"))
    ap.add_argument("--controllers", default="", help="example: a comma-separated subset of its controllers")
    ap.add_argument("--seed", type=int, default=None, help="example: another optimizer seed")
    ap.add_argument("--budgets", default="", help="example: a comma-separated subset of its budgets (no preset's)")
    ap.add_argument("--agreement", default="", choices=("", "replicates", "runs"),
                    help="example: whose runs must agree for convergence (default: the example's)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None, help="the tuning's folder (default: a temporary one)")
    ap.add_argument("--from", dest="done", default=None, help="lqr: the folder of a finished example run")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out) if args.out else Path(tmp) / "out"
        if args.study == "profile":
            profile(out)
        elif args.study == "example":
            example(out, [c for c in args.controllers.split(",") if c], args.seed, args.workers,
                    [float(b) for b in args.budgets.split(",") if b], args.agreement)
        elif not lqr_check(out, args.workers, Path(args.done) if args.done else None):
            sys.exit(1)


if __name__ == "__main__":
    main()
