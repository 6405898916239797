"""The optimizer without flights: convergence, restarts, replicates and replay on a problem with a known optimum,
the constraint handlings, the log's damaged records, and pycma's import.

The synthetic problem scores a point z of the unit cube (4 dimensions) as
L2_x = 0.2 + |z - a|^2 with a = (0.7, 0.7, 0.7, 0.7) and L2_u = sum(z): under
L2_u <= B = 2 the optimum is the projection of a onto the plane sum(z) = 2,
z* = a - (sum(a) - B) / 4 = (0.5, 0.5, 0.5, 0.5), L2_x* = 0.2 + 4 (0.2)^2 = 0.36.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadctl.controllers import controller_class
from quadctl.tuning.config import ControllerTuning, TuneSettings
from quadctl.tuning.evaluate import Score
from quadctl.tuning.optimize import (
    CONVERGED,
    INFEASIBLE,
    NOT_CONVERGED,
    RANKED,
    EvaluationLog,
    Optimization,
    objective,
    rank_value,
    seed_of,
    settle,
)
from quadctl.tuning.space import search_space

pytest.importorskip("cma")

A = np.full(4, 0.7)
BUDGET = 2.0
OPTIMUM = 0.2 + 4 * 0.2**2  # 0.36


def _score(z: list[float]) -> Score:
    x = np.asarray(z)
    return Score(0.2 + float(np.sum((x - A) ** 2)), float(np.sum(x)), 0, 1)


def _tuning(evaluations: int = 3000) -> ControllerTuning:
    space = search_space("pid", controller_class("pid").Config, ["kp", "kd"])
    start = {"kp": [0.56, 0.56, 0.56], "kd": [0.23, 0.23, 0.23]}
    return ControllerTuning("pid", space, start, evaluations)


def _fly(group: list[Optimization], score=lambda o, z: _score(z)) -> list[Optimization]:  # noqa: ANN001
    """Run a group of optimizations as the tuner's rounds do: a generation of each active one (each point
    scored by ``score(optimization, z)``), then settle each group."""
    for o in group:
        o.start()
    while not all(o.done for o in group):
        for o in group:
            if o.active:
                zs = o.ask()
                o.tell(zs, [score(o, z) for z in zs])
        for key in {o.group for o in group}:
            settle([o for o in group if o.group == key])
    return group


def _optimize(replicate: int = 0, evaluations: int = 3000, **settings: object) -> Optimization:
    """One replicate alone: its convergence needs two of its own runs to agree (a restart)."""
    return _fly([Optimization(_tuning(evaluations), BUDGET, replicate, TuneSettings(**settings), 1)])[0]  # type: ignore[arg-type]


@pytest.mark.parametrize("constraint", ["ranked", "penalty"])
def test_the_penalty_and_the_ranking_converge_to_the_closed_form_optimum(constraint: str) -> None:
    o = _optimize(constraint=constraint)
    best = o.best()
    assert best is not None and best.score.L2_u <= BUDGET
    print(constraint, o.status, len(o.candidates), "evaluations", len(o.runs), "runs", best.score.L2_x)
    assert o.status == CONVERGED, o.reason
    assert len(o.runs) >= 2  # alone, converged means a restart agreed with its runs before
    assert o.runs[1].popsize == 2 * o.runs[0].popsize  # IPOP
    assert best.score.L2_x <= OPTIMUM * (1 + 5e-3)
    assert best.score.L2_x >= OPTIMUM * (1 - 1e-9)  # nothing within the budget beats the projection


def test_a_cap_stops_the_optimization_not_converged() -> None:
    o = _optimize(evaluations=40, population=8)
    assert o.status == NOT_CONVERGED and "cap of 40 evaluations" in o.reason
    assert len(o.candidates) == 40


def test_replicates_and_runs_have_their_own_seeds_and_replay_exactly() -> None:
    seeds = {seed_of(1, "pid", 2.0, r, k) for r in range(3) for k in range(3)}
    assert len(seeds) == 9 and seed_of(1, "pid", 2.0, 1, 2) == seed_of(1, "pid", 2.0, 1, 2)
    first, again, other = _optimize(0), _optimize(0), _optimize(1)
    assert [c.z for c in first.candidates] == [c.z for c in again.candidates]
    assert [c.z for c in first.candidates][:5] != [c.z for c in other.candidates][:5]
    # interleaving optimizations (the rounds of a tuning) does not change what each asks
    a = Optimization(_tuning(), BUDGET, 0, TuneSettings(), 1)
    b = Optimization(_tuning(), BUDGET, 1, TuneSettings(), 1)
    a.start()
    b.start()
    np.random.seed(12345)  # the global state pycma would otherwise use
    while not (a.done and b.done):
        for o in (a, b):
            if o.active:
                zs = o.ask()
                np.random.rand(3)
                o.tell(zs, [_score(z) for z in zs])
        settle([a])
        settle([b])
    assert [c.z for c in a.candidates] == [c.z for c in first.candidates]
    assert [c.z for c in b.candidates] == [c.z for c in other.candidates]


def _replicates(agreement: str) -> list[Optimization]:
    return _fly([Optimization(_tuning(), BUDGET, r, TuneSettings(agreement=agreement), 1) for r in range(3)])


def test_three_replicates_that_agree_converge_without_restarts_at_the_optimum() -> None:
    by_replicates, by_runs = _replicates("replicates"), _replicates("runs")
    for group in (by_replicates, by_runs):
        bests = [o.best() for o in group]
        assert all(o.status == CONVERGED for o in group), [o.reason for o in group]
        assert all(b is not None and OPTIMUM * (1 - 1e-9) <= b.score.L2_x <= OPTIMUM * (1 + 5e-3) for b in bests)
    assert all(len(o.runs) >= 2 for o in by_runs)  # each replicate alone needs a restart
    assert sum(len(o.runs) for o in by_replicates) < sum(len(o.runs) for o in by_runs)
    cost = [sum(len(o.candidates) for o in g) for g in (by_replicates, by_runs)]
    print("candidates: replicates", cost[0], "runs", cost[1])
    assert cost[0] < 0.6 * cost[1]
    assert "runs that agree" in by_replicates[0].reason


def test_a_replicate_stuck_above_the_others_restarts_alone_until_it_agrees() -> None:
    """Replicate 2's first run sees a worse problem (its optimum 10 % higher): it disagrees, restarts with
    twice the population (and then sees the true problem), and converges; the two that agreed do not restart."""

    group = [Optimization(_tuning(), BUDGET, r, TuneSettings(), 1) for r in range(3)]
    stuck = group[1]

    def biased(o: Optimization, z: list[float]) -> Score:
        s = _score(z)
        return Score(s.L2_x * 1.1, s.L2_u, 0, 1) if o is stuck and len(o.runs) == 1 else s

    _fly(group, biased)
    assert all(o.status == CONVERGED for o in group), [o.reason for o in group]
    assert [len(o.runs) for o in group] == [1, 2, 1]
    assert stuck.runs[1].popsize == 2 * stuck.runs[0].popsize
    assert stuck.runs[0].best > OPTIMUM * 1.05 and stuck.best_value() <= OPTIMUM * (1 + 5e-3)


def test_a_group_that_never_agrees_stops_not_converged_when_its_restarts_are_used_up() -> None:
    """Each seed's problem is shifted by its own 5 % (so no two runs agree within 0.5 %): every replicate
    restarts until its restarts are used up and stops not converged, saying so."""
    group = [Optimization(_tuning(), BUDGET, r, TuneSettings(restarts=1), 1) for r in range(3)]

    def shifted(o: Optimization, z: list[float]) -> Score:
        s = _score(z)
        return Score(s.L2_x * (1.0 + 0.05 * (o.replicate + 3 * o.run.index)), s.L2_u, 0, 1)

    _fly(group, shifted)
    assert all(o.status == NOT_CONVERGED for o in group), [o.reason for o in group]
    assert any("no two runs" in o.reason or "restarts used up" in o.reason for o in group)


@pytest.mark.parametrize(("cap", "converged"), [(400, True), (150, False)])
def test_a_replicate_at_the_cap_converges_only_within_the_tolerance_of_a_stalled_best(cap: int,
                                                                                        converged: bool) -> None:
    """Replicate 2 never stagnates (its stagnation window is endless) and stops at its cap: with 400 candidates
    it is within 0.5 % of the optimum where replicate 1's run stalled, so both converge without a restart;
    with 150 it is still 1.7 % above, so it stops not converged and replicate 1 restarts to confirm its own."""
    a = Optimization(_tuning(), BUDGET, 0, TuneSettings(), 1)
    capped = Optimization(_tuning(cap), BUDGET, 1, TuneSettings(stagnation=10**6), 1)
    _fly([a, capped])
    assert capped.capped and len(capped.candidates) <= cap and not capped.run.stop
    assert a.status == CONVERGED, a.reason
    if converged:
        assert capped.status == CONVERGED and "at the cap" in capped.reason, capped.reason
        assert len(a.runs) == 1 and capped.best_value() <= OPTIMUM * (1 + 5e-3)
    else:
        assert capped.status == NOT_CONVERGED and capped.reason == f"cap of {cap} evaluations reached"
        assert len(a.runs) == 2 and capped.best_value() > OPTIMUM * (1 + 5e-3)


def test_ranked_puts_every_candidate_within_the_budget_before_every_other() -> None:
    s = TuneSettings(constraint="ranked")
    within = [Score(x, u, 0, 4) for x in (0.1, 5.0, 50.0) for u in (0.5, 2.0)]
    beyond = [Score(x, u, 0, 4) for x in (0.01, 1.0) for u in (2.0001, 3.0, 100.0)]
    failed = [Score(math.nan, math.nan, k, 4) for k in (1, 4)]
    fw = [objective(sc, 2.0, s) for sc in within]
    fb = [objective(sc, 2.0, s) for sc in beyond]
    ff = [objective(sc, 2.0, s) for sc in failed]
    assert max(fw) < RANKED < min(fb) and max(fb) < INFEASIBLE <= min(ff)
    assert ff[0] < ff[1]  # fewer failed flights is better
    assert objective(Score(0.3, 2.5, 0, 4), 2.0, TuneSettings(constraint="penalty")) == pytest.approx(
        0.3 + 10.0 * 0.25)
    assert rank_value(Score(0.3, 2.5, 0, 4), 2.0) == pytest.approx(RANKED + 0.25)


def test_unconverged_solves_penalised_or_not() -> None:
    score = Score(0.3, 1.0, 0, 4, solves=100, unconverged=25)
    assert objective(score, 2.0, TuneSettings(constraint="ranked", unconverged="penalise", penalty=2.0)) == \
        pytest.approx(0.3 + 2.0 * 0.25)
    assert objective(score, 2.0, TuneSettings(constraint="ranked")) == pytest.approx(0.3)


def _record(key: str, score: object, z: object = None) -> str:
    rec = {"key": key, "kind": "candidate", "score": score}
    if z is not None:
        rec["z"] = z
    return json.dumps(rec)


GOOD = {"L2_x": 0.4, "L2_u": 2.0, "failed": 0, "flights": 4, "reason": "", "wall_s": 0.1}


@pytest.mark.parametrize(("line", "why"), [
    (_record("k", None), "the score is NoneType"),
    (json.dumps({"key": "k", "kind": "candidate"}), "has no score"),
    (_record("k", {**GOOD, "L2_x": "0.4"}), "L2_x is str"),
    (_record("k", {k: v for k, v in GOOD.items() if k != "L2_u"}), "has no L2_u"),
    (_record("k", {**GOOD, "failed": 1.5}), "failed is 1.5"),
    (_record("k", {**GOOD, "flights": True}), "flights is True"),
    (_record("k", {**GOOD, "failed": 5}), "5 failed flights of 4"),
    (_record("k", GOOD, z=["0.5"]), "z is not a list of numbers"),
    (json.dumps([1, 2]), "a JSON list"),
    ('{"key": "k", "score": ', "a torn line"),
])
def test_a_damaged_record_is_skipped_with_a_note_and_the_others_kept(tmp_path: Path, line: str, why: str) -> None:
    log = tmp_path / "evaluations.jsonl"
    good = _record("good", GOOD, z=[0.5, 0.25])
    log.write_text(good + "\n" + line + ("\n" + good.replace('"good"', '"after"') if "torn" not in why else ""))
    read = EvaluationLog(log)
    assert set(read.records) == ({"good"} if "torn" in why else {"good", "after"})
    assert len(read.skipped) == 1 and why in read.skipped[0][1], read.skipped
    assert "line 2" in read.note() and "flown again" in read.note()


def test_pycma_is_imported_without_the_modules_it_uses_only_for_plots() -> None:
    code = ("import sys; from quadctl.tuning.optimize import import_cma; cma = import_cma(); "
            "assert cma.CMAEvolutionStrategy; bad = [m for m in ('scipy.stats', 'matplotlib.pyplot') "
            "if m in sys.modules]; assert not bad, bad; import scipy.stats; print('ok')")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr
