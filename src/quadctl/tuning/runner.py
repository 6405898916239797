"""Running a tuning file: checks, presets, optimizations, held-out comparison and every output, resumable.

**Before anything is written** (a refusal is one line, exit 2, and the folder
as it was): the options, pycma, the engine, the output folder (read only: a
folder that holds another tuning, another command's results or other files
is refused naming them; one that another command is writing to is refused
naming that process), the work and memory the tuning plans
(:func:`check_work`), and the Dask scheduler when one is named (connected
to). Only then is the folder created, locked (``OUT/.lock``,
:mod:`quadctl.folder_lock`, held until the outputs are written) and
identified by ``tuning.json`` (every resolved value of the tuning file).

Order of work (each step's evaluations logged, :mod:`quadctl.tuning.optimize`):

1. the printed and corrected presets of each controller on the evaluation set
   (each preset on its own plant: vehicle and reading of the gyroscopic term);
2. the optimizations: ``replicates`` per (controller, budget), each run to
   convergence or its cap;
3. the ranking set: every replicate's point on the held-out states (the
   evaluation's ranges, another seed), or on the evaluation set if the
   tuning holds out none, each flight's values kept for the paired bootstrap;
   the presets on the held-out states; and, if asked, each front point and the
   tuning's preset on both helices of Section 3.2 with its stack (the outer loop, or a position stack's own);
4. the comparisons and ranking groups at each budget of the file's ladder
   (:mod:`quadctl.tuning.results`), and the outputs (:func:`write_outputs`).
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from quadctl.errors import ConfigError, QuadctlError
from quadctl.figure_style import FigureFiles
from quadctl.plants.ladder import PlantModel
from quadctl.tuning.config import Tuning, preset_config, tuning_study
from quadctl.tuning.evaluate import (
    Plant,
    Score,
    Task,
    TrackTask,
    evaluate_tasks,
    initial_states,
    track_set,
    track_task,
)
from quadctl.tuning.optimize import (
    CONVERGED,
    LOG_NAME,
    EvaluationLog,
    Evaluator,
    Optimization,
    budgets_of,
    import_cma,
    optimize,
    preset_key,
)
from quadctl.tuning.results import (
    DIFFERENCE_COLUMNS,
    FRONT_COLUMNS,
    Comparison,
    FrontPoint,
    best_known,
    compare,
    comparison_json,
    csv_text,
    difference_rows,
    front_rows,
    fronts,
    helix_cell,
    preset_toml,
    ranking_text,
    text_table,
    write_figures,
)

if TYPE_CHECKING:
    from quadctl.parallel import Backend

MANIFEST = "tuning.json"
PRESET_NAMES: tuple[str, ...] = ("printed", "corrected")
HELICES: tuple[str, ...] = ("helix", "complex-helix")
#: Memory of one evaluated candidate in this process (bytes): its record in the log's table and its Candidate
#: (coordinates, config, score). Measured with tracemalloc over 2000 of each: 4.0 kB (LQR), 4.7 kB (PID),
#: 5.5 kB (MPC); rounded up.
CANDIDATE_BYTES = 6000


@dataclass
class TuningReport:
    """What a tuning did: the fronts, the comparisons at each budget, the presets' scores, evaluations flown
    and replayed, times (s)."""

    out: Path
    optimizations: list[Optimization]
    front: dict[str, list[FrontPoint]]
    references: dict[str, dict[str, Score | None]]
    held_out_references: dict[str, dict[str, Score | None]]
    preset_helices: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)
    comparisons: list[Comparison] = field(default_factory=list)
    evaluations: int = 0
    wall_time_s: float = 0.0
    files: list[Path] = field(default_factory=list)

    def best(self, controller: str, budget: float) -> FrontPoint | None:
        """The front point of ``controller`` at ``budget`` (None if it is not on the ladder)."""
        return next((p for p in self.front.get(controller, []) if p.budget == budget), None)

    def comparison(self, budget: float) -> Comparison | None:
        """The comparison at ``budget`` (None if it is not on the file's ladder)."""
        return next((c for c in self.comparisons if c.budget == budget), None)


def _check_options(workers: int | None, scheduler: str | None) -> None:
    if workers is not None and scheduler is not None:
        raise QuadctlError("--workers is for local runs; with --scheduler the cluster's workers run the candidates")
    if workers is not None and workers < 1:
        raise QuadctlError(f"--workers must be >= 1, got {workers}")


def _identity(tuning: Tuning) -> dict[str, Any]:
    return json.loads(json.dumps(tuning.identity()))


def _first_difference(there: object, here: object, prefix: str = "") -> str:
    """The first dotted key whose value differs between two manifests ('' if none)."""
    if isinstance(there, dict) and isinstance(here, dict):
        for k in sorted(set(there) | set(here), key=str):
            d = _first_difference(there.get(k), here.get(k), f"{prefix}{k}.")
            if d:
                return d
        return ""
    return prefix.rstrip(".") if there != here else ""


def check_folder(tuning: Tuning, out: str | Path) -> Path:
    """Whether this tuning may write to ``out``; the path. Reads only, creates nothing.

    Refused (FolderError or ConfigError, one line naming the folder and what is there): a folder another
    command is writing to (its lock), one that holds another tuning (its ``tuning.json`` differs: the name
    and the first differing value), a sweep's folder (``manifest.json``), any other folder that is not
    empty.
    """
    from quadctl.files import check_output_folder
    from quadctl.folder_lock import probe_lock

    folder = check_output_folder(out)
    if folder.exists():
        probe_lock(folder)
        _check_contents(tuning, folder)
    return folder


def _check_contents(tuning: Tuning, folder: Path) -> None:
    """:func:`check_folder` without the lock: what the existing ``folder`` holds."""
    from quadctl.files import read_json
    from quadctl.folder_lock import LOCK

    manifest = folder / MANIFEST
    if manifest.exists():
        there = read_json(manifest, "tuning manifest")
        identity = _identity(tuning)
        if there != identity:
            table = there.get("tune") if isinstance(there, dict) else None
            name = table.get("name") if isinstance(table, dict) else None
            which = f" {name!r}" if isinstance(name, str) else ""
            diff = _first_difference(there, identity) or "its manifest"
            raise ConfigError(f"--out {folder}: holds the results of another tuning{which} ({manifest}: {diff} "
                              "differs); use another --out or remove the folder")
        return
    if (folder / "manifest.json").exists():
        raise ConfigError(f"--out {folder}: holds the results of a sweep (manifest.json); a tuning writes into a "
                          "new or empty folder, or its own")
    others = sorted(e.name for e in folder.iterdir()
                    if e.name != LOCK and not (e.name.startswith(".") and e.name.endswith(".tmp")))
    if others:
        raise ConfigError(f"--out {folder}: the folder is not empty ({others[0]}{' ...' if len(others) > 1 else ''}) "
                          f"and holds no tuning manifest ({MANIFEST}); choose a new or empty folder")


def planned_work(tuning: Tuning) -> tuple[int, int, int]:
    """(candidates, simulation steps, largest generation) the tuning plans at most: every optimization to its
    cap, every replicate's point on the ranking set, the presets."""
    from quadctl.sim.common import check_timing

    s = tuning.settings
    ev = tuning.evaluation
    steps = check_timing(ev.duration, ev.dt)
    ladder = len(set(s.budgets)) + (1 if s.preset_budgets else 0)
    candidates = sum(c.evaluations for c in tuning.controllers) * ladder * s.replicates
    ranking = tuning.held_out.states or ev.states
    points = len(tuning.controllers) * ladder * s.replicates
    total = candidates * ev.states * steps + points * ranking * steps
    total += len(tuning.controllers) * len(PRESET_NAMES) * (ev.states + tuning.held_out.states) * steps
    generation = (s.population or 16) * 2 ** s.restarts
    return candidates, total, min(generation, max(c.evaluations for c in tuning.controllers))


def check_work(tuning: Tuning) -> None:
    """Refuse a tuning whose planned steps or memory pass the limits of :mod:`quadctl.work` (TooMuchWork, the
    numbers and what to change), before anything starts."""
    from quadctl.work import MAX_CAMPAIGN_STEPS, MAX_MEMORY, TooMuchWork

    candidates, steps, generation = planned_work(tuning)
    need = candidates * CANDIDATE_BYTES
    if need > MAX_MEMORY:
        raise TooMuchWork(
            f"the tuning plans up to {candidates:.3g} candidates (evaluations x budgets x replicates x controllers), "
            f"which it keeps in memory: about {need / 2**30:.3g} GiB, more than the {MAX_MEMORY / 2**30:.3g} GiB "
            "limit; lower tune.evaluations or tune.replicates, or split the tuning")
    if generation * CANDIDATE_BYTES * 4 > MAX_MEMORY:
        raise TooMuchWork(f"a generation of up to {generation:.3g} candidates would not fit in memory; lower "
                          "tune.population or tune.restarts")
    if steps > MAX_CAMPAIGN_STEPS:
        raise TooMuchWork(
            f"the tuning plans up to {steps:.3g} simulation steps, more than the {MAX_CAMPAIGN_STEPS:.3g} limit "
            f"(about {MAX_CAMPAIGN_STEPS / 2e7 / 3600:.0f} hours on two cores); lower tune.evaluations, "
            "tune.replicates or evaluation.states, or fly shorter (evaluation.duration) or coarser (evaluation.dt)")


def _open_folder(tuning: Tuning, folder: Path, stream: TextIO) -> int:
    """Create ``folder``, take its lock, check it again under the lock and write the manifest; the lock's fd."""
    from quadctl.folder_lock import open_locked

    return open_locked(folder, "tune", lambda: _check_contents(tuning, folder), MANIFEST, _identity(tuning), stream)


def prepare_folder(tuning: Tuning, out: str | Path) -> Path:
    """Check ``out`` (creating nothing if it is refused), create it and write the manifest; the path (its lock
    not kept: for tools that set up a folder, e.g. the tests)."""
    from quadctl.folder_lock import release_lock

    folder = check_folder(tuning, out)
    release_lock(_open_folder(tuning, folder, sys.stderr))
    return folder


def _plant(preset: str, plant: str = "euler", vehicle: str = "") -> Plant:
    study = tuning_study(preset, vehicle)
    return Plant(study.vehicle, study.config.gyro, study.envelope, PlantModel(plant, study.vehicle.aero))


def compile_phase(tuning: Tuning, stream: TextIO) -> None:
    """Fly each controller a few steps here, so that the workers load the compiled loops from the disk cache
    instead of each compiling them (after an install or an edit of quadctl)."""
    plant = _plant(tuning.settings.preset, tuning.settings.plant, tuning.settings.vehicle)
    ev = tuning.evaluation
    probe = (0.1, 0.1, 0.1, 0.0, 0.0, 0.0)
    track = track_set(ev, tuning.settings.preset)
    start = time.perf_counter()
    evaluate_tasks([Task(c.name, c.start, ((0.0,) * 6 + probe,) if track else (probe,), 20 * ev.dt, ev.dt, plant,
                         track=track) for c in tuning.controllers])
    took = time.perf_counter() - start
    if took > 5.0:
        stream.write(f"tune: compiled the engine for {', '.join(c.name for c in tuning.controllers)} "
                     f"in {took:.0f} s (cached afterwards)\n")


def _backend(tuning: Tuning, workers: int | None, scheduler: str | None, wait_workers: float | None,
             stream: TextIO) -> Backend:
    from quadctl.controllers.registry import plugins_for
    from quadctl.parallel import InProcess, backend_for

    if scheduler is None and workers == 1:
        return InProcess()
    return backend_for(workers, scheduler, plugins_for([c.name for c in tuning.controllers]), 10**6,
                       wait_workers, stream)


def evaluate_presets(evaluator: Evaluator, states: tuple[tuple[float, ...], ...] | None = None
                     ) -> dict[str, dict[str, Score | None]]:
    """Each controller's printed and corrected presets, each on its own plant (or both on the tuning's vehicle),
    over the evaluation set (or ``states``: the held-out set)."""
    settings = evaluator.tuning.settings
    items: list[tuple[str, Task]] = []
    for c in evaluator.tuning.controllers:
        for p in PRESET_NAMES:
            study = tuning_study(p, settings.vehicle)
            plant = Plant(study.vehicle, study.config.gyro, study.envelope,
                          PlantModel(settings.plant, study.vehicle.aero))
            task = evaluator.task(c.name, preset_config(c.name, p, evaluator.tuning.evaluation.kind,
                                                        settings.vehicle), states, plant=plant)
            items.append((preset_key(c.name, p, held_out=states is not None), task))
    scores = evaluator.run(items, lambda k, _, s: {"key": k, "kind": "preset", "score": s.to_json()})
    out: dict[str, dict[str, Score | None]] = {c.name: {} for c in evaluator.tuning.controllers}
    for (key, task), p in zip(items, [p for _ in evaluator.tuning.controllers for p in PRESET_NAMES], strict=True):
        out[task.controller][p] = scores[key]
    return out


def ranking_states(tuning: Tuning) -> tuple[str, tuple[tuple[float, ...], ...]]:
    """The set the front points are compared on: ("held_out", its states), or ("evaluation", its states) when
    the tuning holds out none."""
    h = tuning.held_out
    spec = tuning.evaluation
    if h.states == 0:
        return "evaluation", tuple(tuple(float(v) for v in s) for s in initial_states(spec))
    return "held_out", tuple(tuple(float(v) for v in s) for s in initial_states(spec, h.seed, h.states))


def evaluate_ranking_set(evaluator: Evaluator, front: Mapping[str, Sequence[FrontPoint]]) -> str:
    """Every replicate's point on the ranking set (logged with each flight's values), into each front point's
    ``ranked`` (and the best's ``held_out``); the set's name."""
    name, states = ranking_states(evaluator.tuning)
    items: list[tuple[str, Task]] = []
    where: list[tuple[FrontPoint, int]] = []
    for ps in front.values():
        for p in ps:
            for r, c in enumerate(p.seeds):
                if c is not None:
                    items.append((json.dumps([name, p.controller, p.budget, r]),
                                  evaluator.task(p.controller, c.config, states, per_state=True)))
                    where.append((p, r))
    scores = evaluator.run(items, lambda k, _, s: {"key": k, "kind": name, "score": s.to_json()})
    for ps in front.values():
        for p in ps:
            p.ranked = [None] * len(p.replicates)
    for (p, r), (key, _) in zip(where, items, strict=True):
        p.ranked[r] = scores[key]
    for ps in front.values():
        for p in ps:
            if name == "held_out" and p.best is not None:
                p.held_out = p.ranked[p.best_replicate]
    return name


def fly_helices(backend: Backend, tuning: Tuning, front: Mapping[str, Sequence[FrontPoint]]
                ) -> dict[str, dict[str, dict[str, Any]]]:
    """Both helices, each controller with its stack (the outer loop or its own position part): each front point
    (into its ``helices``) and each controller's
    preset (returned: controller -> helix -> metrics)."""
    preset = tuning.settings.preset
    jobs: list[tuple[Any, TrackTask]] = []
    for c in tuning.controllers:
        config = preset_config(c.name, preset, tuning.evaluation.kind, tuning.settings.vehicle)
        jobs += [((c.name, h), TrackTask(c.name, config, h, preset, tuning.settings.plant, tuning.settings.vehicle))
                 for h in HELICES]
    for ps in front.values():
        for p in ps:
            if (b := p.best) is not None:
                jobs += [((p, h), TrackTask(p.controller, b.config, h, preset, tuning.settings.plant,
                                            tuning.settings.vehicle))
                         for h in HELICES]
    futures = {backend.submit(track_task, t): who for who, t in jobs}
    presets: dict[str, dict[str, dict[str, Any]]] = {c.name: {} for c in tuning.controllers}
    for fut in backend.as_completed(list(futures)):
        (who, h), res = futures[fut], fut.result()
        if isinstance(who, str):
            presets[who][h] = res
        else:
            who.helices[h] = res
    return presets


def _workers(backend: Backend) -> int:
    from quadctl.parallel import default_workers

    return int(getattr(backend, "workers", 0) or default_workers())


def run_tuning(tuning: Tuning, out: str | Path, *, workers: int | None = None, scheduler: str | None = None,
               stream: TextIO | None = None, files: FigureFiles | None = None,
               wait_workers: float | None = None) -> TuningReport:
    """Run (or resume) ``tuning`` into the folder ``out``; every output written at the end.

    ``workers`` local processes (default the CPUs; 1: in this process) or the
    Dask ``scheduler`` at an address (waiting up to ``wait_workers`` s for a
    worker, :mod:`quadctl.cluster`); progress goes to ``stream`` (default
    stderr). Raises :class:`QuadctlError` on bad input before anything is
    written (the module docstring lists the checks), ``KeyboardInterrupt`` on
    Ctrl-C (the log so far is kept).
    """
    from quadctl.folder_lock import release_lock
    from quadctl.workers import check_engine

    stream = sys.stderr if stream is None else stream
    _check_options(workers, scheduler)
    import_cma()
    start = time.perf_counter()
    check_engine()
    folder = check_folder(tuning, out)
    check_work(tuning)
    with _backend(tuning, workers, scheduler, wait_workers, stream) as backend:  # a scheduler is reached here
        lock = _open_folder(tuning, folder, stream)
        try:
            compile_phase(tuning, stream)
            report = _run(tuning, folder, backend, stream)
            report.files = write_outputs(report, tuning, files or FigureFiles())
        finally:
            release_lock(lock)
    report.wall_time_s = time.perf_counter() - start
    return report


def _run(tuning: Tuning, folder: Path, backend: Backend, stream: TextIO) -> TuningReport:
    """Presets, optimizations, ranking set, helices and comparisons, into a report (no output written)."""
    s = tuning.settings
    with EvaluationLog(folder / LOG_NAME) as log:
        skipped = len(log.skipped)
        if log.skipped:
            stream.write(log.note() + "\n")
        stream.write(f"tune {s.name}: {', '.join(c.name for c in tuning.controllers)} on "
                     f"{tuning.evaluation.states} initial states of {tuning.evaluation.duration:g} s, "
                     f"{s.replicates} replicate(s) per (controller, budget), on {backend.description}; "
                     f"log in {folder / LOG_NAME}\n")
        evaluator = Evaluator(tuning, _plant(s.preset, s.plant, s.vehicle), log, backend, workers=_workers(backend))
        references = evaluate_presets(evaluator)
        preset_l2u = {c: (r.get(s.preset) or Score(math.nan, math.nan, 1, 1)).L2_u for c, r in references.items()}
        budgets = budgets_of(tuning, preset_l2u)
        opts = optimize(evaluator, budgets, stream)
        front = fronts(opts, budgets)
        states = evaluate_ranking_set(evaluator, front)
        _, held = ranking_states(tuning) if tuning.held_out.states else ("", ())
        held_refs = evaluate_presets(evaluator, held) if held else {}
        helices = fly_helices(backend, tuning, front) if tuning.held_out.helices else {}
        if len(log.skipped) > skipped:
            stream.write(log.note() + "\n")
    comparisons = [compare(front, b, s.statistic, s.bootstrap, s.confidence, s.seed, states, s.spread_tolerance)
                   for b in sorted(set(s.budgets))]
    unconverged = sum(c.score.unconverged for o in opts for c in o.candidates)
    if unconverged:
        stream.write(f"tune: {unconverged} unconverged solver solves in "
                     f"{sum(1 for o in opts for c in o.candidates if c.score.unconverged)} candidates "
                     f"({'made infeasible' if s.unconverged == 'infeasible' else 'penalised'})\n")
    return TuningReport(folder, opts, front, references, held_refs, helices, comparisons,
                        sum(len(o.candidates) for o in opts))


def _held_out_check(report: TuningReport, tuning: Tuning) -> list[list[str]]:
    """Per controller: the front at the preset's own L2_u against the preset, both on the held-out set."""
    rows = []
    p = tuning.settings.preset
    for c in report.front:
        ref = report.references.get(c, {}).get(p)
        held_ref = report.held_out_references.get(c, {}).get(p)
        point = report.best(c, ref.L2_u) if ref is not None else None
        best = point.best if point is not None else None
        if ref is None or point is None or best is None or point.held_out is None or held_ref is None:
            continue
        verdict = "no worse" if point.held_out.L2_x <= held_ref.L2_x else "worse"
        rows.append([c, f"{ref.L2_u:.3f}", f"{ref.L2_x:.3f}", f"{best.score.L2_x:.3f}",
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
        title = (f"helices of Section 3.2, each with its stack: velocity RMS after the transient (m/s), the {preset} "
                 "preset and the tuned front at the preset's L2_u")
        columns = ("controller", *(f"preset {h}" for h in HELICES), *(f"tuned {h}" for h in HELICES))
        parts += ["", title, text_table(columns, _helix_rows(report, tuning))]
    return parts


def _optimization_rows(report: TuningReport) -> list[list[str]]:
    """Per optimization: its status, evaluations, runs and why it ended."""
    rows = []
    for o in report.optimizations:
        b = o.best()
        rows.append([o.tuning.name, f"{o.budget:.4g}", str(o.replicate + 1), o.status, str(len(o.candidates)),
                     str(len(o.runs)), "-" if b is None else f"{b.score.L2_x:.4f}", o.reason])
    return rows


def summary_text(report: TuningReport, tuning: Tuning) -> str:
    """The tuning's summary: fronts, the ranking groups at each budget, differences, presets, held out,
    optimizations."""
    s = tuning.settings
    ev = tuning.evaluation
    flown = (f"the control stack along {ev.trajectory!r} from hover at its start +-{ev.max_offset:g} m, "
             if ev.kind == "track" else "")
    what = ("L2_x the L2 norm of the position error, in m s^0.5, L2_u the moments' (U2, U3, U4)"
            if ev.kind == "track" else "L2_x in rad s^0.5, L2_u")
    head = (f"tuning {s.name}: {s.statistic} over {ev.states} initial states ({flown}+-{ev.max_angle_deg:g} deg, "
            f"+-{ev.max_rate:g} rad/s, seed {ev.seed}) of {ev.duration:g} s at dt {ev.dt:g} s; "
            f"{what} and budgets B in N s^0.5; {s.replicates} optimizer seed(s) per "
            f"(controller, budget), constraint {s.constraint!r}, tolerance {s.tolerance:g}"
            + (f"; vehicle {s.vehicle}, the presets' gains following it" if s.vehicle else ""))
    ref_rows = [[c, p, f"{sc.L2_u:.3f}" if sc and sc.feasible else "-", f"{sc.L2_x:.3f}" if sc and sc.feasible
                 else f"failed ({sc.failed}/{sc.flights})" if sc else "-"]
                for c, refs in report.references.items() for p, sc in refs.items()]
    known = best_known(report.optimizations, {c: [p.budget for p in ps] for c, ps in report.front.items()})
    flagged = [f"{p.controller} B {p.budget:.4g} ({100 * p.spread:.2f} %)" for ps in report.front.values()
               for p in ps if math.isfinite(p.spread) and p.spread > s.spread_tolerance]
    not_converged = sum(o.status != CONVERGED for o in report.optimizations)
    passed = [f"{p.controller} B {p.budget:.4g} seed {r + 1} ({sc.failed} of {sc.flights} flights failed)"
              for ps in report.front.values() for p in ps for r, sc in p.failed_on_ranking.items()]
    parts = [head, "",
             "fronts: each budget's point from its own optimizations, the best of its seeds on the evaluation set "
             "among those whose flights on the ranking set all ended ok; "
             "seed spread (max - min) / min of the seeds' points; evaluations behind the point (all seeds); "
             "best known: every candidate of the controller pooled (not ranked); held out: the point's gains on "
             "the held-out states",
             text_table(FRONT_COLUMNS, front_rows(report.front, known, s.spread_tolerance)),
             (f"seed spread above {100 * s.spread_tolerance:g} % (!): " + ", ".join(flagged)) if flagged
             else f"every seed spread within {100 * s.spread_tolerance:g} %",
             f"{not_converged} of {len(report.optimizations)} optimizations did not converge" if not_converged
             else f"all {len(report.optimizations)} optimizations converged",
             ("seeds' points with a failed flight on the ranking set, not taken as the front point while another "
              "seed's held: " + ", ".join(passed)) if passed else "every seed's point flew the ranking set",
             "", f"ranking at each budget of the ladder, as groups (ties), best first; {report.evaluations} "
             "evaluations in all",
             ranking_text(report.comparisons, s.confidence)]
    diffs = difference_rows([comparison_json(c) for c in report.comparisons])
    if diffs:
        parts += ["", f"paired differences on the ranking set ({ev.x_unit})", text_table(DIFFERENCE_COLUMNS, diffs)]
    on = f"(both on {s.vehicle})" if s.vehicle else "(each on its own plant)"
    parts += ["", f"presets on the evaluation set {on}",
              text_table(("controller", "preset", "L2_u", "L2_x"), ref_rows)]
    parts += _held_out_text(report, tuning)
    parts += ["", "optimizations", text_table(("controller", "B", "seed", "status", "evaluations", "runs",
                                               "L2_x", "why it ended"), _optimization_rows(report))]
    return "\n".join(parts) + "\n"


def results_json(report: TuningReport, tuning: Tuning) -> dict[str, Any]:
    """Every number of the report as one JSON object.

    Keys: ``fronts`` (per controller, per budget: ``budget``; ``score`` and ``config`` of the front point, the best
    of its seeds, or null; ``held_out`` its score on the held-out states; ``helices``; ``seeds``, each replicate's
    ``score`` (or null), ``status`` ("converged" or "not converged"), ``reason``, ``evaluations``, ``runs`` and
    ``ranked`` (its score on the ranking set); ``seed`` (which of them, from 1, is the front point: the best on the
    evaluation set of those that flew the ranking set without a failure); ``seed_spread`` (relative, evaluation set;
    null with one seed); ``converged`` (every seed); ``evaluations`` (all seeds)), ``best_known`` (per controller,
    per budget: the best of all its candidates pooled, labelled as such: ``budget``, ``score``, ``config``),
    ``rankings`` (per budget of the file's ladder: ``budget``; ``states``, the ranking set, "held_out" or
    "evaluation"; ``ranking``, the groups best first, a list of lists of controller names (a group is a tie);
    ``L2_x`` and ``interval`` (the bootstrap interval at ``confidence``) of each front point on the ranking set;
    ``relative`` (L2_x over the best minus 1, with the interval of the paired difference over the best's L2_x);
    ``seed_spread`` (absolute, ranking set); ``missing`` (controllers left out, with why); ``differences``
    (``better``, ``worse``, ``difference`` = L2_x(worse) - L2_x(better), ``interval``, ``significant``)),
    ``confidence``, ``presets``, ``held_out_presets``, ``preset_helices`` and ``evaluations`` (every candidate).
    """
    def seed(o: Optimization, ranked: Score | None) -> dict[str, Any]:
        b = o.best()
        return {"score": b.score.to_json() if b else None, "status": o.status, "reason": o.reason,
                "evaluations": len(o.candidates), "runs": len(o.runs),
                "ranked": _without_per_state(ranked)}

    def point(p: FrontPoint) -> dict[str, Any]:
        b = p.best
        ranked = p.ranked or [None] * len(p.replicates)
        return {"budget": p.budget, "score": b.score.to_json() if b else None, "config": b.config if b else None,
                "held_out": _without_per_state(p.held_out), "helices": p.helices,
                "seeds": [seed(o, r) for o, r in zip(p.replicates, ranked, strict=True)],
                "seed": p.best_replicate + 1 if b else None,
                "seed_spread": p.spread, "converged": p.converged, "evaluations": p.evaluations}

    known = best_known(report.optimizations, {c: [p.budget for p in ps] for c, ps in report.front.items()})

    def refs(d: Mapping[str, Mapping[str, Score | None]]) -> dict[str, dict[str, Any]]:
        return {c: {p: (s.to_json() if s else None) for p, s in r.items()} for c, r in d.items()}

    return {"fronts": {c: [point(p) for p in ps] for c, ps in report.front.items()},
            "best_known": {c: [{"budget": p.budget, "score": k.score.to_json() if k else None,
                                "config": k.config if k else None} for p, k in zip(ps, known[c], strict=True)]
                           for c, ps in report.front.items()},
            "rankings": [comparison_json(c) for c in report.comparisons], "confidence": tuning.settings.confidence,
            "kind": tuning.evaluation.kind, "x_unit": tuning.evaluation.x_unit,
            "presets": refs(report.references), "held_out_presets": refs(report.held_out_references),
            "preset_helices": report.preset_helices, "evaluations": report.evaluations}


def _without_per_state(score: Score | None) -> dict[str, Any] | None:
    if score is None:
        return None
    d = score.to_json()
    d.pop("per_state", None)
    return d


def write_outputs(report: TuningReport, tuning: Tuning, files: FigureFiles) -> list[Path]:
    """fronts.csv, summary.txt, results.json, presets/NAME-BX.toml, the figures: the files written."""
    from quadctl.experiments.attitude_study import PAPER_TABLE3
    from quadctl.files import atomic_write_json, atomic_write_text, make_folder

    out = report.out
    s = tuning.settings
    ev = tuning.evaluation
    known = best_known(report.optimizations, {c: [p.budget for p in ps] for c, ps in report.front.items()})
    written = [atomic_write_text(out / "fronts.csv", csv_text(FRONT_COLUMNS, front_rows(report.front, known,
                                                                                        s.spread_tolerance))),
               atomic_write_text(out / "summary.txt", summary_text(report, tuning)),
               atomic_write_json(out / "results.json", results_json(report, tuning))]
    presets = make_folder(out / "presets")
    study = tuning_study(s.preset, s.vehicle)
    table = {"vehicle": study.config.vehicle, "gyro": study.config.gyro}
    if s.plant != "euler":  # the gains flown on the rung they were tuned on
        table["plant"] = s.plant
    note = f"{s.statistic} over {tuning.evaluation.states} states, preset {s.preset}"
    for ps in report.front.values():
        written += [atomic_write_text(presets / f"{p.name}.toml", preset_toml(p, table, note, ev.x_unit))
                    for p in ps if p.best is not None]
    # Table 3's points are attitude flights: none beside a tracking tuning's fronts
    paper = {c: (u, x) for c, (u, x) in PAPER_TABLE3.items() if c in report.front and ev.kind == "attitude"}
    written += write_figures(out, report.front, report.references, paper, report.optimizations,
                             report.comparisons, s.confidence, files, ev.x_unit)
    return written


__all__ = [
    "CANDIDATE_BYTES",
    "HELICES",
    "MANIFEST",
    "PRESET_NAMES",
    "TuningReport",
    "check_folder",
    "check_work",
    "evaluate_presets",
    "evaluate_ranking_set",
    "fly_helices",
    "planned_work",
    "prepare_folder",
    "ranking_states",
    "run_tuning",
    "summary_text",
    "write_outputs",
]
