"""The optimizer: CMA-ES (pycma) with restarts, run to convergence, per (controller, budget, replicate).

For a controller and a budget B (N s^0.5) the problem is

    minimise  L2_x(k)  subject to  L2_u(k) <= B

over the controller's search space k (:mod:`quadctl.tuning.space`, the unit
cube). Its optimum lies on L2_u = B (more effort buys a smaller error), so
the handling of the constraint decides how fast an optimizer gets there
(``constraint`` of the tuning file), with g = (L2_u - B) / B:

* ``"penalty"`` (default): f = L2_x + penalty max(0, g), an exact penalty
  (its optimum is the constrained one) while penalty / B exceeds the front's
  slope |dL2_x / dL2_u| at B (below 0.5 from B = 1 up on the example, against
  10 / B);
* ``"ranked"``: f = L2_x within the budget, RANKED + g beyond it: every
  candidate within the budget ranks above every one beyond it, whatever the
  slope.

Measured (docs/fair-comparison.md: LQR at B = 2 and 4 on the example's set,
three seeds each; tests/unit/test_tuning_optimize.py: a quadratic with a
linear constraint): the penalty and the ranking converge to the same points,
the penalty in fewer evaluations. pycma's augmented Lagrangian
(``cma.ConstrainedFitnessAL``) was measured too and left out: it reaches the
boundary from both sides, so its best candidate within the budget improves in
bursts and its runs stall under the convergence test below (at B = 2 two of
three LQR seeds ended 1.2 % and 4.8 % above the third; on the quadratic its
restarts never agreed within 5 runs), and it writes log files into the working
folder.

A candidate with a failed flight has f = INFEASIBLE (1 + failed / flights)
under every handling. The result at B is never the best f: it is the
candidate with the smallest L2_x among those with every flight ok and
L2_u <= B.

**Convergence.** An optimization is a sequence of CMA-ES *runs*. The first
starts at the tuning's start point with pycma's population (or the file's);
each restart starts there again with twice the population of the run before
(IPOP-CMA-ES) and a seed drawn from the optimization's seed and the restart's
number. A run ends at pycma's own termination criteria (``es.stop()``) or
when it stagnates: its best L2_x within B improved by less than
``tolerance`` / 5 (relative) over its last ``stagnation`` generations
(default 10 + 15 n / population for n dimensions). A run that has no candidate within
B yet stagnates the same way on its least violation.

Convergence is decided by agreement between runs of different seeds, over a
*group* of optimizations (:func:`settle`): with ``agreement = "replicates"``
(the default) the replicates of one (controller, budget), with ``"runs"`` each
replicate alone. When every run of the group has ended, b is the best L2_x
within B of its ended runs; the group's best is **confirmed** when at least two
runs (two seeds) ended within ``tolerance`` of b. Then each replicate whose own
best is within ``tolerance`` of b has **converged**, and each other one restarts.
While b is not confirmed, the replicates other than b's restart (b's own when
none of them can). A replicate whose next generation would pass the cap of
``evaluations`` candidates asks no more; its current run counts with the ended
ones (b may be its best, and it may confirm b, but one of the runs that agree
must have ended: a stall, not a point passed on the way), and it converges if
its best is within ``tolerance`` of the confirmed b. It stops **not converged**
at the cap otherwise, or when it should restart and its restarts are used up;
every output reports the status beside the number.
Three seeds agreeing is the evidence a restart agreeing with its own first run
gave (``"runs"``, a run of another seed and population), at a third of the
candidates: on the example's set a replicate's first run often agrees with the
others' first runs, and the restarts of ``"runs"`` cost twice its population each.

**Replication.** Each (controller, budget) is optimized ``replicates`` times
with independent seeds (:func:`seed_of`); each replicate is its own
optimization (its own runs, candidates and best), and a budget's front point
comes from its own replicates only.

**Rounds.** In each round every unfinished optimization asks one generation
and all candidates of the round go to the workers together, as a few large
tasks (:func:`quadctl.tuning.evaluate.evaluate_tasks`).

**Nothing lost.** Each evaluated candidate is appended to ``evaluations.jsonl``
in the output folder (one JSON object per line, flushed and fsync'ed) as soon
as its task returns. A tuning killed at any point and started again with the
same command replays the logged values instead of flying them again: CMA-ES
is deterministic given its seeds (every run's, restarts included) and the
values it is told (each run keeps its own numpy random state, so the
interleaving of optimizations does not matter), so it asks the same
candidates and reaches exactly the same fronts as an uninterrupted run. A
line torn by the kill, or a record that cannot be replayed (no score, a score
of the wrong types, a candidate other than the one asked for), is skipped
with a note on stderr and flown again; its line stays in the log.
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
import time
import warnings
import zlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any, TextIO

import numpy as np

from quadctl.errors import MissingDependency, QuadctlError
from quadctl.replay_log import ReplayLog
from quadctl.tuning.config import ControllerTuning, TuneSettings, Tuning
from quadctl.tuning.evaluate import Plant, Score, Task, TrackSet, chunks, evaluate_tasks, initial_states, track_set

#: Objective of a candidate with a failed flight (rad s^0.5): far above any feasible L2_x.
INFEASIBLE = 1e3
#: Objective offset of a candidate beyond the budget with ``constraint = "ranked"``: above any L2_x of flights
#: that stay in the 85 deg envelope (at most 3 x 1.5 rad over a flight's sqrt(duration)).
RANKED = 1e2
#: The log of evaluated candidates in the output folder.
LOG_NAME = "evaluations.jsonl"
#: A run stagnates when it improves by less than the tolerance divided by this.
STAGNATION_SHARE = 5.0
#: Status of an optimization.
RUNNING, CONVERGED, NOT_CONVERGED = "running", "converged", "not converged"

#: Modules pycma imports for its plots and surrogate models, which the tuner never uses.
_UNUSED_BY_TUNE: tuple[str, ...] = ("matplotlib", "scipy.stats")


def import_cma() -> ModuleType:
    """pycma, imported without :data:`_UNUSED_BY_TUNE` (MissingDependency naming the extra if absent).

    ``import cma`` pulls matplotlib (pyplot) and scipy.stats, each inside a ``try``
    that falls back when it is missing (pycma 4.6; measured on 2 shared cores:
    1.1-1.6 s of CPU against 0.02 s without them, a third of a small tuning's
    CPU). They are hidden while pycma is imported, and importable again
    afterwards (the figures import matplotlib where they are drawn). A pycma
    that needs them at import is imported with them.
    """
    from quadctl.extras import require

    if "cma" in sys.modules:
        return sys.modules["cma"]
    hidden = [m for m in _UNUSED_BY_TUNE if m not in sys.modules]
    for m in hidden:
        sys.modules[m] = None  # type: ignore[assignment]  # importing it raises ImportError
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # pycma's "could not import matplotlib.pyplot"
            return require("cma", "quadctl tune")
    except MissingDependency:
        for m in hidden:
            del sys.modules[m]
        hidden = []
        for m in [m for m in sys.modules if m == "cma" or m.startswith("cma.")]:
            del sys.modules[m]
        return require("cma", "quadctl tune")
    finally:
        for m in hidden:
            if sys.modules.get(m, 0) is None:
                del sys.modules[m]


def violation(score: Score, budget: float) -> float:
    """g = (L2_u - B) / B (<= 0 within the budget; +inf for a score without an effort)."""
    return (score.L2_u - budget) / budget if math.isfinite(score.L2_u) else math.inf


def _usable(score: Score) -> bool:
    return score.feasible and math.isfinite(score.L2_x) and math.isfinite(score.L2_u)


def within(score: Score, budget: float) -> bool:
    """Whether a score is feasible and meets the budget L2_u <= B."""
    return _usable(score) and score.L2_u <= budget


def _solver_penalty(score: Score, settings: TuneSettings) -> float:
    """The penalty of unconverged solves (``unconverged = "penalise"``; 0 otherwise)."""
    if settings.unconverged != "penalise" or not score.solves:
        return 0.0
    return settings.penalty * score.unconverged / score.solves


def failed_objective(score: Score) -> float:
    """The objective of a candidate with a failed flight (or no finite score)."""
    return INFEASIBLE * (1.0 + score.failed / max(score.flights, 1))


def objective(score: Score, budget: float, settings: TuneSettings) -> float:
    """The objective f of a candidate under ``settings.constraint`` (the module docstring)."""
    if not _usable(score):
        return failed_objective(score)
    base = score.L2_x + _solver_penalty(score, settings)
    g = violation(score, budget)
    if settings.constraint == "ranked":
        return base if g <= 0 else RANKED + g
    return base + settings.penalty * max(0.0, g)


def rank_value(score: Score, budget: float) -> float:
    """The order a run's stagnation is judged by: L2_x within the budget, else RANKED + the violation, else
    the failed objective."""
    if not _usable(score):
        return failed_objective(score)
    return score.L2_x if score.L2_u <= budget else RANKED + violation(score, budget)


def _key(*parts: object) -> str:
    return json.dumps(parts, separators=(",", ":"))


class EvaluationLog(ReplayLog):
    """The append-only log of evaluations (:class:`~quadctl.replay_log.ReplayLog`): a record is a candidate's
    or a preset's ``score`` (:class:`~quadctl.tuning.evaluate.Score`) and its cube point ``z``."""

    command = "tune"
    work = "evaluations"

    @staticmethod
    def damage(rec: dict[str, Any]) -> str:
        """Why a parsed log line cannot be replayed ('' if it can)."""
        if "score" not in rec:
            return f"record {rec['key']} has no score"
        try:
            Score.from_json(rec["score"])
        except ValueError as exc:
            return f"record {rec['key']}: {exc}"
        z = rec.get("z", [])
        if not isinstance(z, list) or not all(isinstance(v, float) and math.isfinite(v) for v in z):
            return f"record {rec['key']}: z is not a list of numbers"
        return ""


@dataclass
class Candidate:
    """One evaluated point: its cube coordinates, the config it stands for, its score and objective;
    ``replicate`` and ``run`` say which optimization and which of its runs asked for it."""

    controller: str
    budget: float
    index: int
    z: list[float]
    config: dict[str, Any]
    score: Score
    objective: float
    replicate: int = 0
    run: int = 0


@dataclass
class Run:
    """One CMA-ES run of an optimization (0: the first, then the restarts), with its own random state."""

    index: int
    popsize: int
    seed: int
    es: Any = None
    state: Any = None
    history: list[float] = field(default_factory=list)  # best rank value after each generation
    stop: str = ""

    @property
    def best(self) -> float:
        """The best rank value of the run so far (inf before its first generation)."""
        return self.history[-1] if self.history else math.inf


def seed_of(base: int, controller: str, budget: float, replicate: int = 0, run: int = 0) -> int:
    """The CMA-ES seed of one run: from the tuning's seed, the controller, the budget, the replicate and the
    run's number (< 2**32)."""
    entropy = [base, zlib.crc32(f"{controller}/{budget!r}".encode()), replicate, run]
    return int(np.random.SeedSequence(entropy).generate_state(1)[0])


def stagnation_window(settings: TuneSettings, dimensions: int, popsize: int) -> int:
    """Generations without an improvement by ``tolerance`` / 5 that end a run: the file's, or 10 + 15 n / popsize."""
    return settings.stagnation or 10 + math.ceil(15 * dimensions / popsize)


@dataclass
class Optimization:
    """The optimization of ``tuning`` (a controller) at ``budget`` (N s^0.5), replicate ``replicate``: its runs,
    its candidates, its status (:data:`RUNNING`, :data:`CONVERGED` or :data:`NOT_CONVERGED`) and why."""

    tuning: ControllerTuning
    budget: float
    replicate: int
    settings: TuneSettings
    base_seed: int
    candidates: list[Candidate] = field(default_factory=list)
    runs: list[Run] = field(default_factory=list)
    status: str = RUNNING
    reason: str = ""
    waiting: bool = False  # its run has ended (or reached the cap): its group decides (settle)
    capped: bool = False  # its next generation would pass the cap: it asks no more

    @property
    def cap(self) -> int:
        """The most candidates this optimization may evaluate."""
        return self.tuning.evaluations

    @property
    def name(self) -> str:
        """e.g. ``lqr B 2 seed 1`` (replicates numbered from 1)."""
        return f"{self.tuning.name} B {self.budget:.4g} seed {self.replicate + 1}"

    def start(self) -> None:
        """Create the first run at the encoded start point."""
        self._start_run(self.settings.population)

    def _start_run(self, popsize: int) -> None:
        cma = import_cma()
        index = len(self.runs)
        x0 = np.clip(self.tuning.space.encode(self.tuning.start), 0.01, 0.99)
        seed = seed_of(self.base_seed, self.tuning.name, self.budget, self.replicate, index)
        opts: dict[str, Any] = {"bounds": [0.0, 1.0], "seed": seed, "verbose": -9, "tolflatfitness": 10**9,
                                "tolx": 1e-6, "tolfun": 1e-9}
        if popsize:
            opts["popsize"] = popsize
        run = Run(index, popsize, seed)
        with self._own_random_state(run):
            run.es = cma.CMAEvolutionStrategy(list(x0), self.settings.sigma0, opts)
        run.popsize = int(run.es.popsize)
        self.runs.append(run)
        if len(self.candidates) + run.popsize > self.cap:
            self._cap()

    @contextlib.contextmanager
    def _own_random_state(self, run: Run) -> Iterator[None]:
        """Run pycma on the run's numpy random state (pycma samples from the global one)."""
        outer = np.random.get_state()
        if run.state is not None:
            np.random.set_state(run.state)
        try:
            yield
        finally:
            run.state = np.random.get_state()
            np.random.set_state(outer)

    @property
    def run(self) -> Run:
        """The current run."""
        return self.runs[-1]

    @property
    def done(self) -> bool:
        """Whether the optimization has converged or stopped."""
        return self.status != RUNNING

    @property
    def active(self) -> bool:
        """Whether its current run asks for candidates (not done, not waiting for its group's decision)."""
        return not self.done and not self.waiting

    @property
    def group(self) -> tuple[str, float, int]:
        """The key of the optimizations whose runs decide its convergence together (:func:`settle`)."""
        return self.tuning.name, self.budget, self.replicate if self.settings.agreement == "runs" else -1

    def can_restart(self) -> bool:
        """Whether a restart is left and its first generation fits under the cap."""
        return (not self.capped and len(self.runs) <= self.settings.restarts
                and len(self.candidates) + 2 * self.run.popsize <= self.cap)

    def best_value(self) -> float:
        """The best L2_x within the budget of its runs (inf if none has a candidate within it)."""
        return min((r.best for r in self.runs if r.best < RANKED), default=math.inf)

    def ask(self) -> list[list[float]]:
        """The next generation's points in the unit cube."""
        with self._own_random_state(self.run):
            return [[float(v) for v in np.clip(x, 0.0, 1.0)] for x in self.run.es.ask()]

    def tell(self, zs: Sequence[list[float]], scores: Sequence[Score]) -> list[Candidate]:
        """Tell the current run the generation it asked and add it to :attr:`candidates`; then end the run,
        restart or finish as the convergence test says. The new candidates, each with the objective told."""
        run = self.run
        new = [Candidate(self.tuning.name, self.budget, len(self.candidates) + j, list(z),
                         self.tuning.space.values(z, self.tuning.start), s, math.nan, self.replicate, run.index)
               for j, (z, s) in enumerate(zip(zs, scores, strict=True))]
        self.candidates.extend(new)
        fs = [objective(s, self.budget, self.settings) for s in scores]
        with self._own_random_state(run):
            run.es.tell([np.asarray(z, dtype=float) for z in zs], fs)
            stop = run.es.stop()
        best = min([run.best, *(rank_value(s, self.budget) for s in scores)])
        run.history.append(best)
        window = stagnation_window(self.settings, len(self.tuning.space.dimensions), run.popsize)
        gain = self.settings.tolerance / STAGNATION_SHARE
        if len(run.history) > window and run.history[-window - 1] - best <= gain * abs(best):
            run.stop = f"stagnation: improved by less than {gain:g} in {window} generations"
        elif stop:
            run.stop = "pycma: " + ", ".join(sorted(str(k) for k in stop))
        if run.stop:
            self._end_run()
        elif len(self.candidates) + run.popsize > self.cap:
            self._cap()
        for c, f in zip(new, fs, strict=True):
            c.objective = f
        return new

    def _end_run(self) -> None:
        """The current run has ended: the optimization waits for its group's decision (:func:`settle`)."""
        self.waiting = True

    def _cap(self) -> None:
        """The next generation would pass the cap: the optimization asks no more and waits for its group's
        decision (converged if its best is within the tolerance of the group's confirmed best)."""
        self.capped = True
        self.waiting = True

    @property
    def cap_reason(self) -> str:
        """Why a capped optimization stopped."""
        return f"cap of {self.cap} evaluations reached"

    def restart(self) -> None:
        """Start the next run with twice the population (IPOP); not converged if it is capped, no restart is
        left or the restart's first generation would pass the cap."""
        self.waiting = False
        run = self.run
        if self.capped:
            self.finish(NOT_CONVERGED, self.cap_reason)
        elif len(self.runs) > self.settings.restarts:
            self.finish(NOT_CONVERGED, f"{self.settings.restarts} restarts used up ({run.stop})")
        elif not self.can_restart():
            self.finish(NOT_CONVERGED, f"{self.cap_reason} ({run.stop})")
        else:
            self._start_run(2 * run.popsize)

    def finish(self, status: str, reason: str) -> None:
        """End the optimization with ``status`` (:data:`CONVERGED` or :data:`NOT_CONVERGED`) and why."""
        self.status = status
        self.reason = reason
        self.waiting = False

    def best(self) -> Candidate | None:
        """The candidate with the smallest L2_x among those within the budget (the first on ties)."""
        ok = [c for c in self.candidates if within(c.score, self.budget)]
        return min(ok, key=lambda c: c.score.L2_x) if ok else None


def settle(group: Sequence[Optimization]) -> None:
    """Decide the convergence of a group of optimizations once none of them is running (module docstring).

    b is the best L2_x within the budget of the group's ended runs and of the runs stopped at the cap; it is
    confirmed when two of those runs reached within ``tolerance`` of it, one of them ended (stagnated or
    stopped by pycma: a stall, not a point passed on the way). Confirmed: each waiting optimization whose best
    is within the tolerance of b converges (one at the cap too), each other one restarts (one at the cap stops
    not converged). Not confirmed: the waiting optimizations other than b's restart (b's own if none of them
    can), the others wait on; with none left to restart they stop not converged. Nothing happens while one of
    them still runs or none waits.
    """
    if any(o.active for o in group) or not any(o.waiting for o in group):
        return
    tol = group[0].settings.tolerance
    reached = [(o, r) for o in group for r in o.runs if (r.stop or (o.capped and r is o.run)) and r.best < RANKED]
    b = min((r.best for _, r in reached), default=math.inf)
    close = [(o, r) for o, r in reached if r.best <= b + tol * abs(b)]
    waiting = [o for o in group if o.waiting]
    agrees = {id(o) for o in waiting if o.best_value() <= b + tol * abs(b)}  # by identity: no field comparison
    if math.isfinite(b) and len(close) >= 2 and any(r.stop for _, r in close):
        runs = ", ".join(f"seed {o.replicate + 1} run {r.index + 1}{'' if r.stop else ' at the cap'}"
                         for o, r in close)
        for o in waiting:
            if id(o) in agrees:
                o.finish(CONVERGED, f"within {tol:g} of the best of {len(close)} runs that agree ({runs}; "
                                     f"{o.run.stop or o.cap_reason})")
            else:
                o.restart()
        return
    others = [o for o in waiting if id(o) not in agrees]
    restart = [o for o in others if o.can_restart()] or [o for o in waiting if o.can_restart()]
    for o in restart:
        o.restart()
    if not restart:
        for o in waiting:
            o.finish(NOT_CONVERGED, o.cap_reason if o.capped else
                     f"no two runs ended within {tol:g} of each other and no restart is left ({o.run.stop})")


class Progress:
    """The progress line on stderr: evaluations done, evaluations per second, optimizations converged."""

    def __init__(self, stream: TextIO, every_s: float = 1.0) -> None:
        """Progress to ``stream``, at most every ``every_s`` s."""
        self.stream = stream
        self.every_s = every_s
        self.start = time.perf_counter()
        self.done = 0
        self.replayed = 0
        self.flown = 0
        self._last = -math.inf

    def rate(self) -> float:
        """Evaluations flown (not replayed) per second of wall time so far."""
        return self.flown / max(time.perf_counter() - self.start, 1e-9)

    def update(self, optimizations: Sequence[Optimization], force: bool = False) -> None:
        """Write the line if ``every_s`` has passed (or ``force``)."""
        now = time.perf_counter()
        if not force and now - self._last < self.every_s:
            return
        self._last = now
        converged = sum(o.status == CONVERGED for o in optimizations)
        stopped = sum(o.status == NOT_CONVERGED for o in optimizations)
        unconverged = sum(c.score.unconverged for o in optimizations for c in o.candidates)
        best: dict[str, tuple[float, float]] = {}
        for o in optimizations:
            b = o.best()
            if b is not None and (o.tuning.name not in best or o.budget > best[o.tuning.name][1]
                                  or (o.budget == best[o.tuning.name][1] and b.score.L2_x < best[o.tuning.name][0])):
                best[o.tuning.name] = (b.score.L2_x, o.budget)
        shown = ", ".join(f"{c} {x:.3f} (B {b:g})" for c, (x, b) in best.items()) or "none yet"
        replay = f", {self.replayed} replayed from the log" if self.replayed else ""
        solves = f"; {unconverged} unconverged solver solves" if unconverged else ""
        self.stream.write(f"tune: {self.done} evaluations{replay}, {self.rate():.2f} evaluations/s; "
                          f"{converged} of {len(optimizations)} optimizations converged, {stopped} stopped "
                          f"not converged{solves}; best L2_x at the largest budget met: {shown}\n")
        self.stream.flush()


@dataclass
class Evaluator:
    """Builds the tasks of a tuning's evaluation set and runs them on a backend, logging each result;
    ``workers`` sets how many tasks a batch of candidates is split into (four per worker)."""

    tuning: Tuning
    plant: Plant
    log: EvaluationLog
    backend: Any
    states: tuple[tuple[float, ...], ...] = ()
    workers: int = 1
    track: TrackSet | None = None

    def __post_init__(self) -> None:
        """The evaluation set's states and, on a 'track' set, what its flights fly."""
        self.states = tuple(tuple(float(v) for v in s) for s in initial_states(self.tuning.evaluation))
        self.track = track_set(self.tuning.evaluation, self.tuning.settings.preset)

    def task(self, controller: str, config: dict[str, Any], states: tuple[tuple[float, ...], ...] | None = None,
             per_state: bool = False, plant: Plant | None = None) -> Task:
        """The batch of ``controller`` at ``config`` over the evaluation set (or ``states``)."""
        ev = self.tuning.evaluation
        s = self.tuning.settings
        return Task(controller, config, self.states if states is None else states, ev.duration, ev.dt,
                    self.plant if plant is None else plant, s.statistic, s.unconverged, per_state, ev.disturbance(),
                    ev.reference(), self.track)

    def run(self, items: Sequence[tuple[str, Task]], record: Callable[[str, Task, Score], dict[str, Any]]
            ) -> dict[str, Score]:
        """Scores of ``(key, task)`` items: the logged ones replayed, the others flown in parallel; the
        ``record`` of each flown one is logged as soon as its task returns."""
        scores = {k: Score.from_json(self.log.records[k]["score"]) for k, _ in items if k in self.log.records}
        todo = [(k, t) for k, t in items if k not in scores]
        futures = {self.backend.submit(evaluate_tasks, [t for _, t in part]): part
                   for part in chunks(todo, 4 * self.workers)}
        for fut in self.backend.as_completed(list(futures)):
            part = futures[fut]
            try:
                results = fut.result()
            except Exception as exc:  # noqa: BLE001  (a lost worker, an engine bug: the tuning cannot go on)
                raise QuadctlError(f"tune: evaluating {part[0][1].controller} raised {type(exc).__name__}: {exc}; "
                                   "rerun the same command to resume") from None
            for (key, _), score in zip(part, results, strict=True):
                scores[key] = score
            self.log.append([record(key, task, score) for (key, task), score in zip(part, results, strict=True)])
        return scores


def preset_key(controller: str, preset: str, held_out: bool = False) -> str:
    """The log key of a preset's evaluation."""
    return _key("held_out" if held_out else "preset", controller, preset)


def candidate_key(controller: str, budget: float, replicate: int, index: int) -> str:
    """The log key of a candidate: controller, budget, replicate, its index in its optimization."""
    return _key("candidate", controller, budget, replicate, index)


def _round(evaluator: Evaluator, active: Sequence[Optimization], progress: Progress) -> None:
    """One generation of every active optimization: ask, evaluate (replaying the log), log, tell."""
    asked: list[tuple[Optimization, list[list[float]], list[str]]] = []
    items: list[tuple[str, Task]] = []
    log = evaluator.log
    for o in active:
        zs = o.ask()
        first = len(o.candidates)
        keys = [candidate_key(o.tuning.name, o.budget, o.replicate, first + j) for j in range(len(zs))]
        for key, z in zip(keys, zs, strict=True):
            rec = log.records.get(key)
            if rec is not None and rec.get("z") != z:
                log.drop(key, f"record {key}: another candidate than the one asked for (another version of pycma "
                              "or of the tuning?)")
            items.append((key, evaluator.task(o.tuning.name, o.tuning.space.values(z, o.tuning.start))))
        asked.append((o, zs, keys))

    where = {k: (o, z) for o, zs, keys in asked for k, z in zip(keys, zs, strict=True)}

    def logged(key: str, task: Task, score: Score) -> dict[str, Any]:
        o, z = where[key]
        progress.flown += 1
        return {"key": key, "kind": "candidate", "controller": o.tuning.name, "budget": o.budget,
                "replicate": o.replicate, "run": o.run.index, "z": z, "config": task.config, "score": score.to_json()}

    scores = evaluator.run(items, logged)
    for o, zs, keys in asked:
        o.tell(zs, [scores[k] for k in keys])
    progress.done += len(items)
    progress.replayed = progress.done - progress.flown


def budgets_of(tuning: Tuning, preset_l2u: Mapping[str, float]) -> dict[str, list[float]]:
    """Each controller's ladder of budgets: the file's, plus its preset's L2_u if ``preset_budgets``."""
    out = {}
    for c in tuning.controllers:
        ladder = set(tuning.settings.budgets)
        u = preset_l2u.get(c.name, math.nan)
        if tuning.settings.preset_budgets and math.isfinite(u):
            ladder.add(float(u))
        out[c.name] = sorted(ladder)
    return out


def optimizations_of(tuning: Tuning, budgets: Mapping[str, Sequence[float]]) -> list[Optimization]:
    """One optimization per (controller, budget, replicate), in ladder order, not started."""
    s = tuning.settings
    return [Optimization(c, b, r, s, s.seed) for c in tuning.controllers for b in budgets[c.name]
            for r in range(s.replicates)]


def optimize(evaluator: Evaluator, budgets: Mapping[str, Sequence[float]], stream: TextIO | None = None
             ) -> list[Optimization]:
    """Run every optimization to convergence or its cap; the optimizations, in ladder order."""
    opts = optimizations_of(evaluator.tuning, budgets)
    for o in opts:
        o.start()
    groups: dict[tuple[str, float, int], list[Optimization]] = {}
    for o in opts:
        groups.setdefault(o.group, []).append(o)
    progress = Progress(sys.stderr if stream is None else stream)
    while not all(o.done for o in opts):
        active = [o for o in opts if o.active]
        if active:
            _round(evaluator, active, progress)
            progress.update(opts)
        for group in groups.values():
            settle(group)
    progress.update(opts, force=True)
    return opts


__all__ = [
    "CONVERGED",
    "INFEASIBLE",
    "LOG_NAME",
    "NOT_CONVERGED",
    "RANKED",
    "RUNNING",
    "Candidate",
    "EvaluationLog",
    "Evaluator",
    "Optimization",
    "Progress",
    "Run",
    "budgets_of",
    "candidate_key",
    "failed_objective",
    "import_cma",
    "objective",
    "optimizations_of",
    "optimize",
    "preset_key",
    "rank_value",
    "seed_of",
    "settle",
    "stagnation_window",
    "violation",
    "within",
]
