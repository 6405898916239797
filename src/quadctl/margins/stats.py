"""The statistics of a margin search: Wilson score intervals of success rates, and a level's verdict.

A level flown n times with s successes estimates the success probability q of a flight at that
intensity by s / n. Its **Wilson score interval** at confidence c (E. B. Wilson, "Probable inference,
the law of succession, and statistical inference", JASA 22, 1927) is the set of q for which
|s/n - q| <= z sqrt(q (1 - q) / n), z the standard normal quantile of 1 - (1 - c) / 2::

    centre = (s/n + z^2 / (2n)) / (1 + z^2 / n)
    half   = z / (1 + z^2 / n) * sqrt(s/n (1 - s/n) / n + z^2 / (4 n^2))

It stays inside [0, 1], is never empty, and is accurate for small n and for rates near 0 or 1
(where the normal approximation s/n +- z sqrt(...) is not); at s = n its lower end is n / (n + z^2),
so certifying that q > p from flights that all succeed takes n > z^2 p / (1 - p) of them
(:func:`flights_to_certify`: 35 at p = 0.9 and c = 0.95).

The **verdict** of a level against the success level p: ``"pass"`` when the whole interval is above p
(the level is below the margin, at confidence c), ``"fail"`` when it is below p, ``"unsure"``
otherwise.
"""

from __future__ import annotations

import math
from statistics import NormalDist

#: The verdicts of a level (:func:`verdict`).
PASS = "pass"
FAIL = "fail"
UNSURE = "unsure"


def z_value(confidence: float) -> float:
    """The two-sided standard normal quantile of ``confidence`` in (0, 1): 1.959964 at 0.95."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    return NormalDist().inv_cdf(1.0 - (1.0 - confidence) / 2.0)


def wilson(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval (lower, upper) of a success probability from ``successes`` of ``trials``.

    ``trials`` 0 gives (0, 1): nothing is known. ValueError unless 0 <= successes <= trials.
    """
    if not 0 <= successes <= trials:
        raise ValueError(f"expected 0 <= successes <= trials, got {successes} of {trials}")
    if trials == 0:
        return 0.0, 1.0
    z = z_value(confidence)
    n = float(trials)
    rate = successes / n
    z2 = z * z
    denominator = 1.0 + z2 / n
    centre = (rate + z2 / (2.0 * n)) / denominator
    half = z / denominator * math.sqrt(rate * (1.0 - rate) / n + z2 / (4.0 * n * n))
    # exact ends where the closed form is: s = 0 gives 0, s = n gives 1 (the rounding of centre - half otherwise)
    lower = 0.0 if successes == 0 else max(0.0, centre - half)
    upper = 1.0 if successes == trials else min(1.0, centre + half)
    return lower, upper


def verdict(successes: int, trials: int, p: float, confidence: float = 0.95) -> str:
    """``"pass"`` if the Wilson interval lies above ``p``, ``"fail"`` if below, else ``"unsure"``."""
    lower, upper = wilson(successes, trials, confidence)
    if lower > p:
        return PASS
    if upper < p:
        return FAIL
    return UNSURE


def flights_to_certify(p: float, confidence: float = 0.95) -> int:
    """The fewest flights, all successful, whose Wilson interval lies above ``p`` (n / (n + z^2) > p)."""
    z2 = z_value(confidence) ** 2
    n = max(1, math.floor(z2 * p / (1.0 - p)) + 1)
    while wilson(n, n, confidence)[0] <= p:  # the closed form's rounding at the boundary
        n += 1
    return n


__all__ = ["FAIL", "PASS", "UNSURE", "flights_to_certify", "verdict", "wilson", "z_value"]
