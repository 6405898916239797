"""The failure probability of a controller in a scenario, from its runs: the estimate and its intervals.

The runs of a (scenario, controller) pair are independent draws of the scenario (their seeds,
:mod:`quadctl.campaign.sampling`), each failing or not: k failures in n runs is a binomial draw of
the failure probability p. The estimate is k / n; with it, two intervals at the confidence level
``confidence`` (default :data:`DEFAULT_CONFIDENCE`), both from :func:`scipy.stats.binomtest`:

* **Clopper-Pearson** (``method="exact"``): the two-sided interval from the beta quantiles,
  [B(alpha/2; k, n - k + 1), B(1 - alpha/2; k + 1, n - k)], alpha = 1 - confidence; its coverage
  is at least the confidence for every p (conservative). With no failure in n runs its upper end is
  1 - (alpha/2)^(1/n), about 3.7 / n at 95 % (the one-sided "rule of three", 3 / n, is the upper
  end of a 90 % two-sided interval): 1e5 runs without a failure bound p below 3.7e-5.
* **Wilson** (the score interval, without continuity correction): centre (k + z^2/2) / (n + z^2),
  half-width z sqrt(k (n - k) / n + z^2 / 4) / (n + z^2), z the normal quantile of 1 - alpha/2;
  its coverage is close to the confidence on average over p, narrower than Clopper-Pearson's.

Plain Monte Carlo: a probability of 1e-5 takes about 3e5 runs for its first few failures, and
the interval, not the estimate, is the result to read.
"""

from __future__ import annotations

from typing import NamedTuple

from scipy.stats import binomtest

from quadctl.errors import ConfigError

#: The confidence level of the intervals unless one is asked for.
DEFAULT_CONFIDENCE = 0.95


class FailureEstimate(NamedTuple):
    """``failed`` of ``runs`` runs failed: the estimate ``rate`` (None without runs), and the intervals
    ``clopper_pearson`` and ``wilson`` (low, high) at ``confidence`` ((0, 1) without runs)."""

    failed: int
    runs: int
    rate: float | None
    confidence: float
    clopper_pearson: tuple[float, float]
    wilson: tuple[float, float]


def check_confidence(confidence: float) -> float:
    """``confidence`` as a float if it is a level strictly between 0 and 1; ConfigError otherwise."""
    if isinstance(confidence, bool) or not isinstance(confidence, (int, float)) or not 0.0 < confidence < 1.0:
        raise ConfigError(f"confidence must be a level strictly between 0 and 1 (e.g. 0.95), got {confidence!r}")
    return float(confidence)


def failure_estimate(failed: int, runs: int, confidence: float = DEFAULT_CONFIDENCE) -> FailureEstimate:
    """The estimate of the failure probability from ``failed`` failures in ``runs`` runs, with its
    Clopper-Pearson and Wilson intervals at ``confidence`` (module docstring)."""
    level = check_confidence(confidence)
    if not 0 <= failed <= runs:
        raise ValueError(f"{failed} failures in {runs} runs")
    if runs == 0:
        return FailureEstimate(0, 0, None, level, (0.0, 1.0), (0.0, 1.0))
    test = binomtest(int(failed), int(runs))
    exact = test.proportion_ci(confidence_level=level, method="exact")
    score = test.proportion_ci(confidence_level=level, method="wilson")
    return FailureEstimate(int(failed), int(runs), failed / runs, level, (float(exact.low), float(exact.high)),
                           (float(score.low), float(score.high)))


__all__ = ["DEFAULT_CONFIDENCE", "FailureEstimate", "check_confidence", "failure_estimate"]
