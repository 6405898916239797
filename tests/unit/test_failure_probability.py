"""The failure probability's estimate and intervals (quadctl.campaign.failure_probability) against closed forms
and by their coverage on binomial draws."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import beta, norm

from quadctl.campaign.failure_probability import check_confidence, failure_estimate
from quadctl.errors import ConfigError


@pytest.mark.parametrize("n", [1, 10, 1000, 100_000])
@pytest.mark.parametrize("confidence", [0.9, 0.95, 0.99])
def test_no_failure_bounds_the_probability_by_the_closed_form(n: int, confidence: float) -> None:
    e = failure_estimate(0, n, confidence)
    alpha = 1.0 - confidence
    assert e.rate == 0.0 and e.clopper_pearson[0] == 0.0
    assert e.clopper_pearson[1] == pytest.approx(1.0 - (alpha / 2) ** (1.0 / n), rel=1e-9)
    if n >= 1000 and confidence == 0.95:  # about 3.7 / n (two-sided 95 %)
        assert e.clopper_pearson[1] == pytest.approx(-math.log(0.025) / n, rel=2e-3)
    z = norm.ppf(1 - alpha / 2)
    assert e.wilson[0] == pytest.approx(0.0, abs=1e-15)
    assert e.wilson[1] == pytest.approx(z * z / (n + z * z), rel=1e-9)


def test_all_failed_mirrors_no_failure() -> None:
    none, every = failure_estimate(0, 40), failure_estimate(40, 40)
    assert every.clopper_pearson == pytest.approx((1.0 - none.clopper_pearson[1], 1.0))
    assert every.wilson == pytest.approx((1.0 - none.wilson[1], 1.0))


@pytest.mark.parametrize(("k", "n"), [(1, 10), (3, 50), (17, 1000), (500, 1000), (2, 200_000)])
def test_intervals_equal_the_beta_quantiles_and_the_wilson_formula(k: int, n: int) -> None:
    e = failure_estimate(k, n, 0.95)
    assert e.rate == k / n and (e.failed, e.runs) == (k, n)
    assert e.clopper_pearson == pytest.approx((beta.ppf(0.025, k, n - k + 1), beta.ppf(0.975, k + 1, n - k)),
                                              rel=1e-9)
    z = norm.ppf(0.975)
    centre = (k + z * z / 2) / (n + z * z)
    half = z * math.sqrt(k * (n - k) / n + z * z / 4) / (n + z * z)
    assert e.wilson == pytest.approx((centre - half, centre + half), rel=1e-9)
    assert np.diff(e.clopper_pearson) > np.diff(e.wilson)  # the exact interval is the wider


@pytest.mark.parametrize("p", [1e-3, 0.02, 0.3])
def test_coverage_on_binomial_draws(p: float) -> None:
    # Clopper-Pearson covers p at least at the level (exact, conservative); Wilson close to it
    rng = np.random.default_rng(int(p * 1e6))
    n, trials = 400, 2000
    draws = rng.binomial(n, p, size=trials)
    estimates = {k: failure_estimate(int(k), n) for k in np.unique(draws)}
    cp = np.mean([estimates[k].clopper_pearson[0] <= p <= estimates[k].clopper_pearson[1] for k in draws])
    wilson = np.mean([estimates[k].wilson[0] <= p <= estimates[k].wilson[1] for k in draws])
    sigma = math.sqrt(0.95 * 0.05 / trials)
    assert cp >= 0.95 - 3 * sigma, cp
    assert wilson >= 0.95 - 0.03, wilson


def test_no_runs_and_bad_levels() -> None:
    e = failure_estimate(0, 0)
    assert e.rate is None and e.clopper_pearson == (0.0, 1.0) == e.wilson
    for bad in (0.0, 1.0, 1.5, -0.1, True, "0.9"):
        with pytest.raises(ConfigError, match="confidence"):
            check_confidence(bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="3 failures in 2 runs"):
        failure_estimate(3, 2)
