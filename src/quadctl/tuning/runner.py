"""Running a tuning file: presets, optimizations, held-out checks and every output, resumable.

Order of work (each step's evaluations logged, :mod:`quadctl.tuning.optimize`):

1. the printed and corrected presets of each controller on the evaluation set
   (each preset on its own plant: vehicle and reading of the gyroscopic term);
2. one CMA-ES per (controller, budget);
3. held out: each front point and each preset on a second seeded set of
   initial states (disjoint from the first), and, if asked, each front point
   and the tuning's preset on both helices of Section 3.2 with the outer loop;
4. the outputs in the folder (:func:`write_outputs`).

The output folder is checked before anything is written and identified by
``tuning.json`` (every resolved value of the tuning file): a folder that holds
another tuning is refused, one that holds this tuning is resumed.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from quadctl.errors import ConfigError, QuadctlError
from quadctl.figure_style import FigureFiles
from quadctl.tuning.config import Tuning
from quadctl.tuning.evaluate import Plant, Score, Task, TrackTask, evaluate_task, initial_states, track_task
from quadctl.tuning.optimize import (
    LOG_NAME,
    EvaluationLog,
    Evaluator,
    Optimization,
    budgets_of,
    optimize,
    preset_key,
)
from quadctl.tuning.results import (
    FRONT_COLUMNS,
    FrontPoint,
    candidates_by_controller,
    csv_text,
    front_rows,
    fronts,
    helix_cell,
    preset_toml,
    ranking_columns,
    ranking_rows,
    text_table,
    write_figures,
)

MANIFEST = "tuning.json"
PRESET_NAMES: tuple[str, ...] = ("printed", "corrected")
HELICES: tuple[str, ...] = ("helix", "complex-helix")


@dataclass
class TuningReport:
    """What a tuning did: the fronts, the presets' scores, evaluations flown and replayed, times (s)."""

    out: Path
    optimizations: list[Optimization]
    front: dict[str, list[FrontPoint]]
    references: dict[str, dict[str, Score | None]]
    held_out_references: dict[str, dict[str, Score | None]]
    preset_helices: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)
    evaluations: int = 0
    wall_time_s: float = 0.0
    files: list[Path] = field(default_factory=list)

    def best(self, controller: str, budget: float) -> FrontPoint | None:
        """The front point of ``controller`` at ``budget`` (None if it is not on the ladder)."""
        return next((p for p in self.front.get(controller, []) if p.budget == budget), None)


def _check_options(workers: int | None, scheduler: str | None) -> None:
    if workers is not None and scheduler is not None:
        raise QuadctlError("--workers is for local runs; with --scheduler the cluster's workers run the candidates")
    if workers is not None and workers < 1:
        raise QuadctlError(f"--workers must be >= 1, got {workers}")


def prepare_folder(tuning: Tuning, out: str | Path) -> Path:
    """Check ``out`` (creating nothing if it is refused), create it and write the manifest; the path."""
    from quadctl.files import atomic_write_json, check_output_folder, make_folder, read_json

    folder = check_output_folder(out)
    manifest = folder / MANIFEST
    identity = json.loads(json.dumps(tuning.identity()))
    if manifest.exists():
        if read_json(manifest, "tuning manifest") != identity:
            raise ConfigError(f"--out {folder}: holds the results of another tuning ({manifest}); "
                              "use another --out or remove the folder")
    elif (folder / LOG_NAME).exists():
        raise ConfigError(f"--out {folder}: has {LOG_NAME} but no {MANIFEST}; use another --out")
    make_folder(folder)
    if not manifest.exists():
        atomic_write_json(manifest, identity)
    return folder


def _plant(preset: str) -> Plant:
    from quadctl.study import load_study

    study = load_study(preset)
    return Plant(study.vehicle, study.config.gyro, study.envelope)


def compile_phase(tuning: Tuning, stream: TextIO) -> None:
    """Fly each controller a few steps here, so that the workers load the compiled loops from the disk cache
    instead of each compiling them (after an install or an edit of quadctl)."""
    plant = _plant(tuning.settings.preset)
    dt = tuning.evaluation.dt
    start = time.perf_counter()
    for c in tuning.controllers:
        evaluate_task(Task(c.name, c.start, ((0.1, 0.1, 0.1, 0.0, 0.0, 0.0),), 20 * dt, dt, plant))
    took = time.perf_counter() - start
    if took > 5.0:
        stream.write(f"tune: compiled the engine for {', '.join(c.name for c in tuning.controllers)} "
                     f"in {took:.0f} s (cached afterwards)\n")


def _backend(tuning: Tuning, workers: int | None, scheduler: str | None, wait_workers: float | None,
             stream: TextIO) -> Any:
    from quadctl.parallel import InProcess, backend_for
    from quadctl.controllers.registry import plugins_for

    if scheduler is None and workers == 1:
        return InProcess()
    return backend_for(workers, scheduler, plugins_for([c.name for c in tuning.controllers]), 10**6,
                       wait_workers, stream)


def evaluate_presets(evaluator: Evaluator, states: tuple[tuple[float, ...], ...] | None = None
                     ) -> dict[str, dict[str, Score | None]]:
    """Each controller's printed and corrected presets, each on its own plant, over the evaluation set
    (or ``states``: the held-out set)."""
    from quadctl.study import load_study

    items: list[tuple[str, Task]] = []
    ev = evaluator.tuning.evaluation
    for c in evaluator.tuning.controllers:
        for p in PRESET_NAMES:
            study = load_study(p)
            plant = Plant(study.vehicle, study.config.gyro, study.envelope)
            task = Task(c.name, study.controller_config(c.name), evaluator.states if states is None else states,
                        ev.duration, ev.dt, plant, evaluator.tuning.settings.statistic)
            items.append((preset_key(c.name, p, held_out=states is not None), task))
    scores = evaluator.run(items, lambda k, t, s: evaluator.log.append({"key": k, "kind": "preset",
                                                                        "score": s.to_json()}))
    out: dict[str, dict[str, Score | None]] = {c.name: {} for c in evaluator.tuning.controllers}
    for (key, task), p in zip(items, [p for _ in evaluator.tuning.controllers for p in PRESET_NAMES], strict=True):
        out[task.controller][p] = scores[key]
    return out


def evaluate_held_out(evaluator: Evaluator, front: Mapping[str, Sequence[FrontPoint]]) -> None:
    """Each front point on the held-out states (logged), into its ``held_out``."""
    tuning = evaluator.tuning
    states = held_out_states(tuning)
    if not states:
        return
    points = [p for ps in front.values() for p in ps if p.best is not None]
    items = [(json.dumps(["held_out", p.controller, p.budget]), evaluator.task(p.controller, p.best.config, states))
             for p in points if p.best is not None]
    scores = evaluator.run(items, lambda k, t, s: evaluator.log.append({"key": k, "kind": "held_out",
                                                                        "score": s.to_json()}))
    for p, (key, _) in zip(points, items, strict=True):
        p.held_out = scores[key]


def held_out_states(tuning: Tuning) -> tuple[tuple[float, ...], ...]:
    """The held-out initial states: the evaluation's ranges, the held-out seed and count."""
    h = tuning.held_out
    if h.states == 0:
        return ()
    return tuple(tuple(float(v) for v in s) for s in initial_states(tuning.evaluation, h.seed, h.states))


def fly_helices(backend: Any, tuning: Tuning, front: Mapping[str, Sequence[FrontPoint]]
                ) -> dict[str, dict[str, dict[str, Any]]]:
    """Both helices with the outer loop: each front point (into its ``helices``) and each controller's
    preset (returned: controller -> helix -> metrics)."""
    from quadctl.study import load_study

    preset = tuning.settings.preset
    study = load_study(preset)
    jobs: list[tuple[Any, TrackTask]] = []
    for c in tuning.controllers:
        for h in HELICES:
            jobs.append(((c.name, h), TrackTask(c.name, study.controller_config(c.name), h, preset)))
    for ps in front.values():
        for p in ps:
            if p.best is not None:
                jobs += [((p, h), TrackTask(p.controller, p.best.config, h, preset)) for h in HELICES]
    futures = {backend.submit(track_task, t): who for who, t in jobs}
    presets: dict[str, dict[str, dict[str, Any]]] = {c.name: {} for c in tuning.controllers}
    for fut in backend.as_completed(list(futures)):
        (who, h), res = futures[fut], fut.result()
        if isinstance(who, str):
            presets[who][h] = res
        else:
            who.helices[h] = res
    return presets


def run_tuning(tuning: Tuning, out: str | Path, *, workers: int | None = None, scheduler: str | None = None,
               stream: TextIO | None = None, files: FigureFiles | None = None,
               wait_workers: float | None = None) -> TuningReport:
    """Run (or resume) ``tuning`` into the folder ``out``; every output written at the end.

    ``workers`` local processes (default the CPUs; 1: in this process) or the
    Dask ``scheduler`` at an address (waiting up to ``wait_workers`` s for a
    worker, :mod:`quadctl.cluster`); progress goes to ``stream`` (default
    stderr). Raises :class:`QuadctlError` on bad input before anything is
    written, ``KeyboardInterrupt`` on Ctrl-C (the log so far is kept).
    """
    from quadctl.extras import require
    from quadctl.workers import check_engine

    stream = sys.stderr if stream is None else stream
    _check_options(workers, scheduler)
    require("cma", "quadctl tune")
    start = time.perf_counter()
    check_engine()
    folder = prepare_folder(tuning, out)
    compile_phase(tuning, stream)
    backend = _backend(tuning, workers, scheduler, wait_workers, stream)
    with EvaluationLog(folder / LOG_NAME) as log, backend:
        stream.write(f"tune {tuning.settings.name}: {', '.join(c.name for c in tuning.controllers)} on "
                     f"{tuning.evaluation.states} initial states of {tuning.evaluation.duration:g} s, "
                     f"on {backend.description}; log in {folder / LOG_NAME}\n")
        evaluator = Evaluator(tuning, _plant(tuning.settings.preset), log, backend)
        references = evaluate_presets(evaluator)
        preset_l2u = {c: (s.get(tuning.settings.preset) or Score(math.nan, math.nan, 1, 1)).L2_u
                      for c, s in references.items()}
        budgets = budgets_of(tuning, preset_l2u)
        opts = optimize(evaluator, budgets, stream)
        front = fronts(opts, budgets)
        held = held_out_states(tuning)
        held_refs = evaluate_presets(evaluator, held) if held else {}
        evaluate_held_out(evaluator, front)
        helices = fly_helices(backend, tuning, front) if tuning.held_out.helices else {}
    report = TuningReport(folder, opts, front, references, held_refs, helices,
                          sum(len(o.candidates) for o in opts))
    report.files = write_outputs(report, tuning, files or FigureFiles())
    report.wall_time_s = time.perf_counter() - start
    return report


def _held_out_check(report: TuningReport, tuning: Tuning) -> list[list[str]]:
    """Per controller: the front at the preset's own L2_u against the preset, both on the held-out set."""
    rows = []
    p = tuning.settings.preset
    for c in report.front:
        ref = report.references.get(c, {}).get(p)
        held_ref = report.held_out_references.get(c, {}).get(p)
        point = report.best(c, ref.L2_u) if ref is not None else None
        if point is None or point.best is None or point.held_out is None or held_ref is None:
            continue
        verdict = "no worse" if point.held_out.L2_x <= held_ref.L2_x else "worse"
        rows.append([c, f"{ref.L2_u:.3f}", f"{ref.L2_x:.3f}", f"{point.best.score.L2_x:.3f}",
                     f"{held_ref.L2_u:.3f}", f"{held_ref.L2_x:.3f}", f"{point.held_out.L2_u:.3f}",
                     f"{point.held_out.L2_x:.3f}", verdict])
    return rows


def _helix_rows(report: TuningReport, tuning: Tuning) -> list[list[str]]:
    """Per controller: its preset and its front point at the preset's L2_u on both helices (velocity RMS)."""
    rows = []
    p = tuning.settings.preset
    for c, flights in report.preset_helices.items():
        ref = report.references.get(c, {}).get(p)
        point = report.best(c, ref.L2_u) if ref is not None else None
        tuned = point.helices if point is not None else {}
        rows.append([c, *(helix_cell(flights.get(h)) for h in HELICES), *(helix_cell(tuned.get(h)) for h in HELICES)])
    return rows


HELD_OUT_COLUMNS: tuple[str, ...] = ("controller", "B = preset L2_u", "preset L2_x", "tuned L2_x",
                                     "held-out preset L2_u", "held-out preset L2_x", "held-out tuned L2_u",
                                     "held-out tuned L2_x", "tuned vs preset")


def _held_out_text(report: TuningReport, tuning: Tuning) -> list[str]:
    """The summary's held-out part: the second set of states, then the helices, at the preset's L2_u."""
    parts = []
    preset = tuning.settings.preset
    check = _held_out_check(report, tuning)
    if check:
        parts += ["", f"held-out check: the tuned front at the {preset} preset's own L2_u against the preset",
                  text_table(HELD_OUT_COLUMNS, check)]
    if report.preset_helices:
        title = (f"helices of Section 3.2 with the outer loop: velocity RMS after the transient (m/s), the {preset} "
                 "preset and the tuned front at the preset's L2_u")
        columns = ("controller", *(f"preset {h}" for h in HELICES), *(f"tuned {h}" for h in HELICES))
        parts += ["", title, text_table(columns, _helix_rows(report, tuning))]
    return parts


def summary_text(report: TuningReport, tuning: Tuning) -> str:
    """The tuning's summary: fronts, ranking at each budget, presets, held-out check."""
    evals = {c: sum(len(o.candidates) for o in report.optimizations if o.tuning.name == c) for c in report.front}
    s = tuning.settings
    ev = tuning.evaluation
    head = (f"tuning {s.name}: {s.statistic} over {ev.states} initial states (+-{ev.max_angle_deg:g} deg, "
            f"+-{ev.max_rate:g} rad/s, seed {ev.seed}) of {ev.duration:g} s at dt {ev.dt:g} s; "
            f"L2_x in rad s^0.5, L2_u and budgets B in N s^0.5")
    ref_rows = [[c, p, f"{sc.L2_u:.3f}" if sc and sc.feasible else "-", f"{sc.L2_x:.3f}" if sc and sc.feasible
                 else f"failed ({sc.failed}/{sc.flights})" if sc else "-"]
                for c, refs in report.references.items() for p, sc in refs.items()]
    ranking = ranking_rows(candidates_by_controller(report.optimizations), sorted(set(s.budgets)))
    parts = [head, "", "fronts (best L2_x within L2_u <= B; held out: the same gains on the second set)",
             text_table(FRONT_COLUMNS, front_rows(report.front, evals)), "",
             "ranking at each budget of the ladder (smallest L2_x first)",
             text_table(ranking_columns(len(report.front)), ranking), "",
             "presets on the evaluation set (each on its own plant)",
             text_table(("controller", "preset", "L2_u", "L2_x"), ref_rows)]
    parts += _held_out_text(report, tuning)
    return "\n".join(parts) + "\n"


def results_json(report: TuningReport) -> dict[str, Any]:
    """Every number of the report as one JSON object."""
    def point(p: FrontPoint) -> dict[str, Any]:
        b = p.best
        return {"budget": p.budget, "score": b.score.to_json() if b else None, "config": b.config if b else None,
                "held_out": p.held_out.to_json() if p.held_out else None, "helices": p.helices}

    refs = lambda d: {c: {p: (s.to_json() if s else None) for p, s in r.items()} for c, r in d.items()}
    return {"fronts": {c: [point(p) for p in ps] for c, ps in report.front.items()},
            "presets": refs(report.references), "held_out_presets": refs(report.held_out_references),
            "preset_helices": report.preset_helices, "evaluations": report.evaluations}


def write_outputs(report: TuningReport, tuning: Tuning, files: FigureFiles) -> list[Path]:
    """fronts.csv, summary.txt, results.json, presets/NAME-BX.toml, the figures: the files written."""
    from quadctl.experiments.attitude_study import PAPER_TABLE3
    from quadctl.files import atomic_write_json, atomic_write_text, make_folder
    from quadctl.study import load_study

    out = report.out
    evals = {c: sum(len(o.candidates) for o in report.optimizations if o.tuning.name == c) for c in report.front}
    written = [atomic_write_text(out / "fronts.csv", csv_text(FRONT_COLUMNS, front_rows(report.front, evals))),
               atomic_write_text(out / "summary.txt", summary_text(report, tuning)),
               atomic_write_json(out / "results.json", results_json(report))]
    presets = make_folder(out / "presets")
    study = load_study(tuning.settings.preset)
    table = {"vehicle": study.config.vehicle, "gyro": study.config.gyro}
    note = f"{tuning.settings.statistic} over {tuning.evaluation.states} states, preset {tuning.settings.preset}"
    for ps in report.front.values():
        written += [atomic_write_text(presets / f"{p.name}.toml", preset_toml(p, table, note))
                    for p in ps if p.best is not None]
    paper = {c: (u, x) for c, (u, x) in PAPER_TABLE3.items() if c in report.front}
    written += write_figures(out, report.front, report.references, paper, report.optimizations, files)
    return written


__all__ = [
    "HELICES",
    "MANIFEST",
    "PRESET_NAMES",
    "TuningReport",
    "evaluate_held_out",
    "evaluate_presets",
    "fly_helices",
    "held_out_states",
    "prepare_folder",
    "run_tuning",
    "summary_text",
    "write_outputs",
]
