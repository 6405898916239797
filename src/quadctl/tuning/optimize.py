"""The optimizer loop: one CMA-ES (pycma) per (controller, effort budget), candidates evaluated in parallel.

For a controller and a budget B (N s^0.5) the problem is

    minimise  L2_x(k)  subject to  L2_u(k) <= B

over the controller's search space k (:mod:`quadctl.tuning.space`, the unit
cube). CMA-ES minimises the penalised objective

    f(k) = L2_x + penalty * max(0, L2_u - B) / B        (a feasible candidate)
    f(k) = INFEASIBLE * (1 + failed flights / flights)   (a flight failed)

and the result at B is the best candidate that meets the budget, not the
best f. Each CMA-ES runs ``ceil(evaluations / population)`` generations; in a
round every unfinished optimization asks one generation and all candidates of
the round go to the workers together (:mod:`quadctl.parallel`).

Nothing lost: each evaluated candidate is appended to ``evaluations.jsonl``
in the output folder (one JSON object per line, flushed and fsync'ed) as soon
as its batch returns. A tuning killed at any point and started again with the
same command replays the logged values instead of flying them again: CMA-ES
is deterministic given its seed and the values it is told (each optimization
keeps its own numpy random state, so the interleaving of optimizations does
not matter), so it asks the same candidates and reaches exactly the same best
candidate as an uninterrupted run. A line torn by the kill is ignored.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import time
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Self, TextIO

import numpy as np

from quadctl.errors import QuadctlError
from quadctl.tuning.config import ControllerTuning, Tuning
from quadctl.tuning.evaluate import Plant, Score, Task, evaluate_task, initial_states

#: Objective of a candidate with a failed flight (rad s^0.5): far above any feasible L2_x.
INFEASIBLE = 1e3
#: The log of evaluated candidates in the output folder.
LOG_NAME = "evaluations.jsonl"


def objective(score: Score, budget: float, penalty: float) -> float:
    """The penalised objective f of a candidate's score under the budget B (see the module docstring)."""
    if not score.feasible or not (math.isfinite(score.L2_x) and math.isfinite(score.L2_u)):
        return INFEASIBLE * (1.0 + score.failed / max(score.flights, 1))
    return score.L2_x + penalty * max(0.0, score.L2_u - budget) / budget


def within(score: Score, budget: float) -> bool:
    """Whether a score is feasible and meets the budget L2_u <= B."""
    return score.feasible and math.isfinite(score.L2_x) and score.L2_u <= budget


def _key(*parts: Any) -> str:
    return json.dumps(parts, separators=(",", ":"))


class EvaluationLog:
    """The append-only log of evaluations (JSON lines, fsync'ed): the records on disk, and appending."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.records: dict[str, dict[str, Any]] = {}
        if path.exists():
            for line in path.read_text(encoding="utf-8").splitlines():
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:  # the last line, torn by a kill
                    continue
                if isinstance(rec, dict) and "key" in rec:
                    self.records[rec["key"]] = rec
        self._file: TextIO | None = None

    def __enter__(self) -> Self:
        self._file = self.path.open("a", encoding="utf-8")
        if self._file.tell() > 0:  # start on a fresh line after a torn one
            with self.path.open("rb") as f:
                f.seek(-1, os.SEEK_END)
                if f.read(1) != b"\n":
                    self._file.write("\n")
        return self

    def append(self, record: dict[str, Any]) -> None:
        """Write one record and make it durable before returning."""
        from quadctl.files import _strict

        assert self._file is not None
        self._file.write(json.dumps(_strict(record), separators=(",", ":")) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())
        self.records[record["key"]] = record

    def __exit__(self, *exc: object) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


@dataclass
class Candidate:
    """One evaluated point: its cube coordinates, the config it stands for, its score and objective."""

    controller: str
    budget: float
    index: int
    z: list[float]
    config: dict[str, Any]
    score: Score
    objective: float


@dataclass
class Optimization:
    """One CMA-ES run for ``tuning`` (a controller) at ``budget`` (N s^0.5), with its own random state."""

    tuning: ControllerTuning
    budget: float
    seed: int
    population: int
    sigma0: float
    candidates: list[Candidate] = field(default_factory=list)
    generations: int = 0
    _es: Any = None
    _state: Any = None

    def start(self) -> None:
        """Create the CMA-ES at the encoded start point."""
        from quadctl.extras import require

        cma = require("cma", "quadctl tune")
        x0 = np.clip(self.tuning.space.encode(self.tuning.start), 0.01, 0.99)
        opts: dict[str, Any] = {"bounds": [0.0, 1.0], "seed": self.seed, "verbose": -9, "tolflatfitness": 10**9}
        if self.population:
            opts["popsize"] = self.population
        with self._own_random_state():
            self._es = cma.CMAEvolutionStrategy(list(x0), self.sigma0, opts)
        self.population = int(self._es.popsize)
        self.generations = math.ceil(self.tuning.evaluations / self.population)

    @contextlib.contextmanager
    def _own_random_state(self) -> Iterator[None]:
        """Run pycma on this optimization's numpy random state (pycma samples from the global one)."""
        outer = np.random.get_state()
        if self._state is not None:
            np.random.set_state(self._state)
        try:
            yield
        finally:
            self._state = np.random.get_state()
            np.random.set_state(outer)

    @property
    def done(self) -> bool:
        """Whether every generation has been told."""
        return self._es is not None and self._es.countiter >= self.generations

    def ask(self) -> list[list[float]]:
        """The next generation's points in the unit cube."""
        with self._own_random_state():
            return [[float(v) for v in np.clip(x, 0.0, 1.0)] for x in self._es.ask()]

    def tell(self, zs: Sequence[Sequence[float]], fs: Sequence[float]) -> None:
        """Tell CMA-ES the objectives of the generation it asked."""
        with self._own_random_state():
            self._es.tell([np.asarray(z) for z in zs], list(fs))

    def best(self) -> Candidate | None:
        """The candidate with the smallest L2_x among those within the budget (the first on ties)."""
        ok = [c for c in self.candidates if within(c.score, self.budget)]
        return min(ok, key=lambda c: c.score.L2_x) if ok else None


def seed_of(base: int, controller: str, budget: float) -> int:
    """The CMA-ES seed of one optimization: from the tuning's seed, the controller and the budget (< 2**32)."""
    return int(np.random.SeedSequence([base, zlib.crc32(f"{controller}/{budget!r}".encode())]).generate_state(1)[0])


class Progress:
    """The progress line on stderr: evaluations done, evaluations per second, the best L2_x so far."""

    def __init__(self, total: int, stream: TextIO, every_s: float = 1.0) -> None:
        self.total = total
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
        best: dict[str, tuple[float, float]] = {}
        for o in optimizations:
            b = o.best()
            if b is not None and (o.tuning.name not in best or o.budget >= best[o.tuning.name][1]):
                best[o.tuning.name] = (b.score.L2_x, o.budget)
        shown = ", ".join(f"{c} {x:.3f} (B {b:g})" for c, (x, b) in best.items()) or "none feasible yet"
        replay = f", {self.replayed} replayed from the log" if self.replayed else ""
        self.stream.write(f"tune: {self.done}/{self.total} evaluations{replay}, {self.rate():.2f} evaluations/s; "
                          f"best L2_x at the largest budget met: {shown}\n")
        self.stream.flush()


@dataclass
class Evaluator:
    """Builds the tasks of a tuning's evaluation set and runs them on a backend, logging each result."""

    tuning: Tuning
    plant: Plant
    log: EvaluationLog
    backend: Any
    states: tuple[tuple[float, ...], ...] = ()

    def __post_init__(self) -> None:
        self.states = tuple(tuple(float(v) for v in s) for s in initial_states(self.tuning.evaluation))

    def task(self, controller: str, config: dict[str, Any], states: tuple[tuple[float, ...], ...] | None = None
             ) -> Task:
        """The batch of ``controller`` at ``config`` over the evaluation set (or ``states``)."""
        ev = self.tuning.evaluation
        return Task(controller, config, self.states if states is None else states, ev.duration, ev.dt, self.plant,
                    self.tuning.settings.statistic)

    def run(self, items: Sequence[tuple[str, Task]], on_result: Any = None) -> dict[str, Score]:
        """Scores of ``(key, task)`` items: the logged ones replayed, the others flown in parallel and logged."""
        scores = {k: Score.from_json(self.log.records[k]["score"]) for k, _ in items if k in self.log.records}
        todo = [(k, t) for k, t in items if k not in scores]
        futures = {self.backend.submit(evaluate_task, t): (k, t) for k, t in todo}
        for fut in self.backend.as_completed(list(futures)):
            key, task = futures[fut]
            try:
                score = fut.result()
            except Exception as exc:  # noqa: BLE001  (a lost worker, an engine bug: the tuning cannot go on)
                raise QuadctlError(f"tune: evaluating {task.controller} raised {type(exc).__name__}: {exc}; "
                                   "rerun the same command to resume") from None
            scores[key] = score
            if on_result is not None:
                on_result(key, task, score)
        return scores


def preset_key(controller: str, preset: str, held_out: bool = False) -> str:
    """The log key of a preset's evaluation."""
    return _key("held_out" if held_out else "preset", controller, preset)


def candidate_key(controller: str, budget: float, index: int) -> str:
    """The log key of a candidate: controller, budget, its index in its optimization."""
    return _key("candidate", controller, budget, index)


def _round(evaluator: Evaluator, active: Sequence[Optimization], progress: Progress, penalty: float) -> None:
    """One generation of every active optimization: ask, evaluate (replaying the log), log, tell."""
    asked: list[tuple[Optimization, list[list[float]], list[str]]] = []
    items: list[tuple[str, Task]] = []
    for o in active:
        zs = o.ask()
        first = len(o.candidates)
        keys = [candidate_key(o.tuning.name, o.budget, first + j) for j in range(len(zs))]
        for key, z in zip(keys, zs, strict=True):
            rec = evaluator.log.records.get(key)
            if rec is not None and rec.get("z") != z:
                raise QuadctlError(f"{evaluator.log.path}: logged candidate {key} is not the one this tuning asks "
                                   "for (another version of pycma or of the tuning?); use another --out")
            items.append((key, evaluator.task(o.tuning.name, o.tuning.space.values(z, o.tuning.start))))
        asked.append((o, zs, keys))

    where = {k: (o, z) for o, zs, keys in asked for k, z in zip(keys, zs, strict=True)}

    def logged(key: str, task: Task, score: Score) -> None:
        o, z = where[key]
        evaluator.log.append({"key": key, "kind": "candidate", "controller": o.tuning.name, "budget": o.budget,
                              "z": z, "config": task.config, "score": score.to_json(),
                              "objective": objective(score, o.budget, penalty)})
        progress.flown += 1

    scores = evaluator.run(items, logged)
    for o, zs, keys in asked:
        fs = []
        for key, z in zip(keys, zs, strict=True):
            s = scores[key]
            f = objective(s, o.budget, penalty)
            config = o.tuning.space.values(z, o.tuning.start)
            o.candidates.append(Candidate(o.tuning.name, o.budget, len(o.candidates), z, config, s, f))
            fs.append(f)
        o.tell(zs, fs)
    progress.done += len(items)
    progress.replayed = progress.done - progress.flown
    progress.update(active)


def budgets_of(tuning: Tuning, preset_l2u: dict[str, float]) -> dict[str, list[float]]:
    """Each controller's ladder of budgets: the file's, plus its preset's L2_u if ``preset_budgets``."""
    out = {}
    for c in tuning.controllers:
        ladder = set(tuning.settings.budgets)
        u = preset_l2u.get(c.name, math.nan)
        if tuning.settings.preset_budgets and math.isfinite(u):
            ladder.add(float(u))
        out[c.name] = sorted(ladder)
    return out


def optimize(evaluator: Evaluator, budgets: dict[str, list[float]], stream: TextIO | None = None
             ) -> list[Optimization]:
    """Run one CMA-ES per (controller, budget) to its last generation; the optimizations, in ladder order."""
    tuning = evaluator.tuning
    s = tuning.settings
    opts = [Optimization(c, b, seed_of(s.seed, c.name, b), s.population, s.sigma0)
            for c in tuning.controllers for b in budgets[c.name]]
    for o in opts:
        o.start()
    total = sum(o.generations * o.population for o in opts)
    progress = Progress(total, sys.stderr if stream is None else stream)
    active = [o for o in opts if not o.done]
    while active:
        _round(evaluator, active, progress, s.penalty)
        active = [o for o in active if not o.done]
    progress.update(opts, force=True)
    return opts


__all__ = [
    "INFEASIBLE",
    "LOG_NAME",
    "Candidate",
    "EvaluationLog",
    "Evaluator",
    "Optimization",
    "Progress",
    "budgets_of",
    "candidate_key",
    "objective",
    "optimize",
    "preset_key",
    "seed_of",
    "within",
]
