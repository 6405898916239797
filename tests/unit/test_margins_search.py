"""The statistics and the search of quadctl margins, without flights: Wilson intervals against closed forms and
published values; the bisection on synthetic success functions with a known crossing (its interval holds the
crossing at the stated confidence), its ends, its determinism and its budget."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadctl.margins.search import (
    BELOW_RANGE,
    BEYOND_RANGE,
    BRACKETED,
    BUDGET_SPENT,
    Search,
    SearchOutcome,
    SearchSettings,
)
from quadctl.margins.stats import FAIL, PASS, UNSURE, flights_to_certify, verdict, wilson, z_value


# --------------------------------------------------------------------------- Wilson
def _wilson_roots(s: int, n: int, z: float) -> tuple[float, float]:
    """The Wilson interval as the roots in q of (s/n - q)^2 = z^2 q (1 - q) / n (Wilson 1927): a quadratic
    (1 + z^2/n) q^2 - (2 s/n + z^2/n) q + (s/n)^2 = 0, solved by numpy."""
    r = s / n
    roots = np.roots([1.0 + z * z / n, -(2.0 * r + z * z / n), r * r])
    return float(min(roots.real)), float(max(roots.real))


@pytest.mark.parametrize(("s", "n"), [(0, 1), (1, 1), (0, 10), (1, 10), (5, 10), (9, 10), (10, 10), (37, 96),
                                      (95, 96), (1, 1000), (999, 1000)])
@pytest.mark.parametrize("confidence", [0.8, 0.95, 0.99375])
def test_wilson_is_the_score_interval_of_its_closed_form(s: int, n: int, confidence: float) -> None:
    lo, hi = wilson(s, n, confidence)
    r_lo, r_hi = _wilson_roots(s, n, z_value(confidence))
    assert lo == pytest.approx(max(0.0, r_lo), abs=1e-9) and hi == pytest.approx(min(1.0, r_hi), abs=1e-9)
    assert 0.0 <= lo <= s / n <= hi <= 1.0


def test_wilson_against_known_values() -> None:
    """Published values (statsmodels' proportion_confint(method="wilson"), R's prop.test without continuity
    correction agree): 5 of 10 at 95 % is (0.2366, 0.7634); 0 of 10 has upper z^2 / (n + z^2) = 0.2775; n of n the
    lower n / (n + z^2); z at 95 % is 1.959964."""
    assert z_value(0.95) == pytest.approx(1.959964, abs=1e-6)
    assert wilson(5, 10) == pytest.approx((0.2365931, 0.7634069), abs=1e-7)
    assert wilson(0, 10) == (0.0, pytest.approx(0.2775328, abs=1e-7))
    assert wilson(10, 10) == (pytest.approx(0.7224672, abs=1e-7), 1.0)
    assert wilson(1, 10) == pytest.approx((0.0178762, 0.4041500), abs=1e-6)
    assert wilson(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError, match="successes <= trials"):
        wilson(3, 2)


def test_verdicts_and_flights_to_certify() -> None:
    """A level passes when its whole interval is above p, fails when below; n successes of n certify q > p once
    n / (n + z^2) > p, i.e. n > z^2 p / (1 - p): 35 at p = 0.9 and 95 %."""
    assert verdict(40, 40, 0.9) == PASS and verdict(34, 34, 0.9) == UNSURE and verdict(0, 1, 0.9) == FAIL
    assert flights_to_certify(0.9) == 35 == math.floor(z_value(0.95) ** 2 * 9) + 1
    assert verdict(35, 35, 0.9) == PASS and verdict(34, 34, 0.9) == UNSURE
    assert flights_to_certify(0.5) == 4


# --------------------------------------------------------------------------- the search
def q_logistic(x: float, x0: float, scale: float) -> float:
    """A success probability falling from 1 to 0 around x0 (width ``scale``)."""
    return 1.0 / (1.0 + math.exp(min(700.0, (x - x0) / scale)))


def fly(search: Search, q, draws: np.ndarray, steps: int) -> SearchOutcome:  # noqa: ANN001
    """A fake flier: sample k at level j succeeds when draws[k] < q(j / steps) (common random numbers: the same
    draw at every level, as the campaign engine's sample k)."""
    while (request := search.next()) is not None:
        x = request.index / steps
        search.record(request, [bool(draws[k] < q(x)) for k in range(request.first, request.first + request.count)])
    return search.outcome()


#: The crossing of q_logistic at p: q(x*) = p at x* = x0 + scale ln(1/p - 1).
def crossing(x0: float, scale: float, p: float) -> float:
    return x0 + scale * math.log(1.0 / p - 1.0)


@pytest.mark.parametrize(("scale", "p", "least"), [(0.05, 0.9, 95), (0.01, 0.9, 95), (0.05, 0.5, 95)])
def test_the_interval_holds_a_known_crossing_at_the_stated_confidence(scale: float, p: float, least: int) -> None:
    """100 seeded searches (the default sampling: batches of 12, at most 96 per level, 95 % intervals) on a
    64-step grid of [0, 1] with a known crossing: the interval [highest level certified to pass, lowest certified
    to fail] holds x* in at least 95 of them (measured: 98 to 100; with each level's interval at 95 % instead of
    the union bound over its looks, 88 to 91: the looks of a sequential search must be paid for), and the
    estimate is within a few grid steps."""
    steps, x0 = 64, 0.6
    x_star = crossing(x0, scale, p)
    held, bounded, errors = 0, 0, []
    for seed in range(100):
        draws = np.random.default_rng(seed).random(2000)
        out = fly(Search(steps, 1, SearchSettings(p=p, budget=2000)), lambda x: q_logistic(x, x0, scale), draws,
                  steps)
        assert out.status == BRACKETED and out.monotone
        lo = -math.inf if out.lower is None else out.lower / steps
        hi = math.inf if out.upper is None else out.upper / steps
        held += lo <= x_star <= hi
        bounded += math.isfinite(lo) and math.isfinite(hi)
        assert out.estimate is not None
        errors.append(abs(out.estimate / steps - x_star))
    assert held >= least and bounded >= 95, (held, bounded)
    assert float(np.mean(errors)) < 4.0 / steps, np.mean(errors)


def test_a_sharp_boundary_is_bracketed_within_one_step_cheaply() -> None:
    """A step from q = 1 to q = 0 between two grid levels: the interval is the bracket itself, one grid step
    wide, and failures are certified by a single batch (the search spends its flights on the passes: each level's
    interval is at 1 - 0.05 / 8 = 99.375 %, its 8 looks paid for, so a pass needs 68 successes of 68)."""
    steps = 128
    search = Search(steps, 1, SearchSettings())
    out = fly(search, lambda x: 1.0 if x < 0.3 else 0.0, np.full(1000, 0.5), steps)
    assert out.status == BRACKETED and out.bracket == (38, 39) and (out.lower, out.upper) == (38, 39)
    assert all(t.trials == 12 for t in out.levels if t.verdict == FAIL)
    need = flights_to_certify(0.9, search.settings.level_confidence)  # 68 at 99.375 %: six batches of 12
    assert need == 68 and all(t.trials == 72 for t in out.levels if t.verdict == PASS)


def test_margins_outside_the_range_and_a_spent_budget() -> None:
    steps = 32
    below = fly(Search(steps, 1), lambda x: 0.0, np.full(200, 0.5), steps)
    assert below.status == BELOW_RANGE and below.estimate is None and below.upper == 0 and below.lower is None
    beyond = fly(Search(steps, 1), lambda x: 1.0, np.full(200, 0.5), steps)
    assert beyond.status == BEYOND_RANGE and beyond.lower == steps and beyond.upper is None
    spent = fly(Search(steps, 1, SearchSettings(budget=100)), lambda x: 1.0 if x < 0.5 else 0.0, np.full(200, 0.5),
                steps)
    assert spent.status == BUDGET_SPENT and spent.flights == 100


def test_the_walk_is_a_function_of_the_outcomes() -> None:
    """Two searches fed the same outcomes ask for the same flights in the same order (what resuming from a log
    relies on); a record that does not follow the flights recorded at its level is refused."""
    rng = np.random.default_rng(3)
    draws = rng.random(2000)
    asked: list[list[tuple[int, int, int]]] = []
    for _ in range(2):
        search, seq = Search(64, 1), []
        while (r := search.next()) is not None:
            seq.append((r.index, r.first, r.count))
            search.record(r, [bool(draws[k] < q_logistic(r.index / 64, 0.5, 0.03)) for k in range(r.first,
                                                                                                   r.first + r.count)])
        asked.append(seq)
    assert asked[0] == asked[1] and len(asked[0]) > 5
    search = Search(64, 1)
    r = search.next()
    assert r is not None
    with pytest.raises(ValueError, match="do not follow"):
        search.record(type(r)(r.index, r.first + 1, r.count), [True] * r.count)


def test_a_non_monotone_success_function_is_flagged() -> None:
    """Success at the ends and failure in between: a certified pass above a certified fail is reported."""
    steps = 16
    out = fly(Search(steps, 1), lambda x: 0.0 if x < 0.9 else 1.0, np.full(500, 0.5), steps)
    # the low end fails: below the range; the high end passes: flagged
    assert out.status == BELOW_RANGE and not out.monotone
