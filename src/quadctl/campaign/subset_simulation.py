"""Small failure probabilities of a scenario by subset simulation, over its uncertain parameters.

Plain Monte Carlo (:mod:`quadctl.campaign.failure_probability`) needs about 100 / p runs to estimate a
failure probability p to a coefficient of variation of 10 %: 1e6 runs for p = 1e-4. Subset simulation
(S.-K. Au and J. L. Beck, "Estimation of small failure probabilities in high dimensions by subset
simulation", Probabilistic Engineering Mechanics 16(4), 2001, pp. 263-277) writes the failure event
F = {Y > b} of a response Y = h(U) as the last of nested events F_1 ⊃ F_2 ⊃ ... ⊃ F_m = F,
F_i = {Y > b_i}, so that p_F = P(F_1) P(F_2 | F_1) ... P(F_m | F_{m-1}), and estimates each factor
with N samples:

* **level 0**: N independent draws of U (a vector of d independent standard normals), their responses;
* the intermediate threshold b_1 is chosen so that a share p0 (:data:`P0` = 0.1) of them exceed it:
  with the responses sorted in decreasing order, b_1 is the mean of the (p0 N)-th and the next one;
* **level i >= 1**: the p0 N samples above b_i are the seeds of as many Markov chains, each grown to
  1 / p0 states (the seed the first) by the **modified Metropolis-Hastings** algorithm of Au and Beck:
  from the chain's state u, each component k proposes xi_k uniform on [u_k - w, u_k + w] (their
  proposal, w = ``half_width`` = 1) and keeps it with probability min(1, phi(xi_k) / phi(u_k)) (phi
  the standard normal density), else keeps u_k; the candidate (one flight) becomes the next state if
  its response is above b_i, else the state repeats (a candidate equal to the state, every component
  refused, is not flown). The chains' N states are distributed as U given F_i; b_{i+1} is chosen
  from them as b_1 was;
* the levels stop when the threshold so chosen reaches the failure threshold b: the last factor is
  the share of that level's samples above b, and p_F = p0^(m-1) P_m (each intermediate factor is the
  share of samples above its b_i: p0, unless responses tie at b_i). A search that has not reached b
  after ``max_levels`` levels takes b as its last level's threshold all the same (that factor then
  below p0, often 0) and says so (:attr:`SubsetResult.reached` false).

**Coefficient of variation** (their eqs. for delta_i and gamma_i). The factor of level 0 is a
binomial share: delta_1^2 = (1 - P_1) / (P_1 N). A later level's N samples are correlated along
their chains: delta_i^2 = (1 - P_i) / (P_i N) (1 + gamma_i), gamma_i = 2 sum_k (1 - k / N_s) rho_i(k),
k = 1..N_s - 1, N_s = 1 / p0 the chains' length, rho_i(k) = R_i(k) / R_i(0) the correlation at lag k
of the indicator I(Y > b_{i+1}) along a chain, R_i(k) estimated from the pairs of states k apart in
the same chain, minus P_i^2 (chains of unequal length, when responses tie, weigh each lag by its
number of pairs). The levels' estimates are correlated too (a level's chains start from the previous
level's samples); Au and Beck bound the c.o.v. of p_F by that of fully correlated levels,
delta <= sum_i delta_i, and approximate it by sqrt(sum_i delta_i^2) for uncorrelated ones. Repeated
estimates of a linear limit state (tests/unit/test_subset_simulation.py: g = beta - u_1, N = 1000,
300 repetitions) spread like the bound (measured c.o.v. 0.31-0.34, 0.64-0.78, 0.87-0.99 against a
bound of 0.45, 0.77, 0.97 and an approximation of 0.26, 0.36, 0.41 for beta = 3, 4, 4.5 in 2 and 10
dimensions): the chains of 1 / p0 states do not forget their seeds, so a level's error carries into
the next. So the c.o.v. reported, :attr:`SubsetResult.cov`, is the bound, the approximation
:attr:`SubsetResult.cov_uncorrelated` is given besides. The estimator is biased by O(1/N), small
next to delta.

**Interval** (:attr:`SubsetResult.interval`): an approximate one, taking ln p_F as normal with
variance ln(1 + delta^2): p_F exp(-+ z sqrt(ln(1 + delta^2))), z the normal quantile of
(1 + confidence) / 2. It is not a confidence interval in the Clopper-Pearson sense (it inherits the
c.o.v.'s approximations); plain Monte Carlo would need (1 - p_F) / (p_F delta^2) runs for the same
c.o.v. (:meth:`SubsetResult.equivalent_runs`).

**Assumptions.** The response is a deterministic function of U (a flight depends on its spec only;
a scenario that draws random numbers in flight, turbulent wind, sensor noise, an IMU, is refused,
:func:`check_scenario`); its components are independent standard normals, to which each uncertain
parameter of a scenario is mapped by its distribution's inverse CDF (:func:`parameter_value`): x =
F^-1(Phi(u)). The chains must be able to reach F from F_1: a failure region of several disjoint
parts far apart in U may be under-sampled (the estimate is then low, with a c.o.v. that does not
show it); the c.o.v. is an estimate from the chains and, like p_F, uncertain at small N.

**Flights** (:func:`flight_response`). Each candidate is a :class:`~quadctl.sim.spec.RunSpec` of the
scenario with the parameters' values (:func:`quadctl.campaign.runs.sampled_spec`), flown in batches of
one level step of all the chains through the batched engine (:func:`quadctl.sim.batch.batch_columns`).
The failure event is a numeric result column above (or below) a threshold, or ``status`` failed
(:class:`FailureEvent`); the latter through a continuous surrogate whose ordering leads the levels
towards failure: a run that ended ok has min(1, max(max_tilt_deg / envelope.max_tilt_deg,
position_error_max / envelope.max_position_error)) (how near it came to the envelope, in [0, 1]), a
failed run 2 + (duration - t_end) / duration (in [2, 3], the earlier the failure the higher), and
the event is surrogate > 1.5, exactly ``status != "ok"``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from statistics import NormalDist
from typing import Any

import numpy as np

from quadctl.campaign.config import Campaign, Scenario
from quadctl.campaign.failure_probability import DEFAULT_CONFIDENCE, check_confidence
from quadctl.campaign.kinds import RESULT_UNITS, numeric_results
from quadctl.campaign.sampling import (
    DISTRIBUTIONS,
    LogNormal,
    Normal,
    TruncNormal,
    Uncertainty,
    Uniform,
    run_seed,
    truncated_normal_ppf,
)
from quadctl.errors import ConfigError
from quadctl.sim.spec import IDENTIFIERS, OUTCOME_COLUMNS, RunSpec
from quadctl.wind import ConstantWind, DiscreteGust

#: The conditional probability of every intermediate level (Au and Beck's p0).
P0 = 0.1
#: Samples per level unless asked for.
DEFAULT_PER_LEVEL = 1000
#: Levels (the first, of independent draws, included) after which the search stops unless asked for.
DEFAULT_MAX_LEVELS = 10
#: The half-width of a component's uniform proposal, in standard-normal units (Au and Beck's: a width of 2).
HALF_WIDTH = 1.0

#: A vectorised response: points (n, d) of standard-normal space -> their responses (n,).
Response = Callable[[np.ndarray], np.ndarray]


def min_per_level(p0: float = P0) -> int:
    """The fewest samples a level may have: 2 / p0 (so at least two chains of 1 / p0 states)."""
    return int(math.ceil(2.0 / p0 - 1e-9))


def _finite(value: float) -> float | None:
    """``value``, or None if it is not finite (JSON has no inf or NaN)."""
    return value if math.isfinite(value) else None


@dataclass(frozen=True)
class Level:
    """One level: its threshold ``threshold`` (the response's unit; the last level's is the failure
    threshold), the share ``probability`` of its samples above it (P(F_i | F_{i-1})), its c.o.v.
    ``cov`` (delta_i), the chains' correlation factor ``gamma`` (0 at level 0) and the responses
    evaluated for it (``runs``)."""

    threshold: float
    probability: float
    cov: float
    gamma: float
    runs: int

    def to_json(self) -> dict[str, float | int | None]:
        """The level as a JSON-ready dict (``cov`` null when infinite: no sample beyond the threshold)."""
        return {**dataclasses.asdict(self), "cov": _finite(self.cov)}


@dataclass(frozen=True)
class SubsetResult:
    """A subset simulation's estimate.

    ``probability``: p_F (the product of the levels' probabilities); ``cov``: its c.o.v., Au and Beck's
    bound sum_i delta_i (fully correlated levels), ``cov_uncorrelated`` their approximation
    sqrt(sum_i delta_i^2) (uncorrelated levels, lower); ``interval`` (low, high): the
    lognormal approximate interval at ``confidence``; ``levels``; ``runs``: responses evaluated
    (flights); ``reached``: whether the levels reached the failure threshold (else ``note`` says why
    they stopped: after ``max_levels`` levels, the last factor is the share of the last level's samples
    beyond the failure threshold, often 0; or a response flat above a threshold); ``worst``: the point
    of U with the highest response found and ``worst_response`` its response.
    """

    probability: float
    cov: float
    cov_uncorrelated: float
    interval: tuple[float, float]
    confidence: float
    levels: tuple[Level, ...]
    runs: int
    per_level: int
    p0: float
    reached: bool
    note: str
    worst: tuple[float, ...]
    worst_response: float

    def equivalent_runs(self) -> float:
        """The runs plain Monte Carlo would need for the same c.o.v.: (1 - p) / (p delta^2) (inf without an
        estimate or a c.o.v.)."""
        p, d = self.probability, self.cov
        return (1.0 - p) / (p * d * d) if p > 0.0 and d > 0.0 else math.inf

    def to_json(self) -> dict[str, Any]:
        """The result as a JSON-ready dict, strict JSON (a c.o.v., ``equivalent_mc_runs`` or ``worst_response``
        null when not finite)."""
        mc = self.equivalent_runs()
        return {"probability": self.probability, "cov": _finite(self.cov),
                "cov_uncorrelated": _finite(self.cov_uncorrelated),
                "interval": list(self.interval), "interval_method": "lognormal, ln p ~ N(ln p_F, ln(1 + cov^2))",
                "confidence": self.confidence, "runs": self.runs, "per_level": self.per_level, "p0": self.p0,
                "reached": self.reached, "note": self.note, "equivalent_mc_runs": _finite(mc),
                "levels": [lv.to_json() for lv in self.levels], "worst": list(self.worst),
                "worst_response": _finite(self.worst_response)}




def _gamma(indicator: np.ndarray, chains: Sequence[np.ndarray], p: float) -> float:
    """gamma_i of Au and Beck from the chains (each an array of sample indices, in chain order) and the
    indicator of the next event on the samples; each lag k weighed by its number of pairs / N."""
    n = indicator.size
    r0 = p * (1.0 - p)
    if r0 <= 0.0:
        return 0.0
    longest = max(c.size for c in chains)
    gamma = 0.0
    for k in range(1, longest):
        pairs = 0
        total = 0.0
        for c in chains:
            if c.size > k:
                ind = indicator[c]
                total += float(np.dot(ind[:-k], ind[k:]))
                pairs += c.size - k
        gamma += 2.0 * (pairs / n) * (total / pairs - p * p) / r0
    return gamma


def _interval(p: float, cov: float, confidence: float) -> tuple[float, float]:
    if p <= 0.0:
        return (0.0, 0.0)
    z = NormalDist().inv_cdf(0.5 + confidence / 2.0)
    s = math.sqrt(math.log1p(cov * cov))
    return (p * math.exp(-z * s), p * math.exp(z * s))


def _evaluate(response: Response, u: np.ndarray) -> np.ndarray:
    """The responses of the points ``u`` (n, d); ValueError if one is NaN or the shape is wrong."""
    if u.shape[0] == 0:
        return np.empty(0)
    y = np.asarray(response(u), dtype=float)
    if y.shape != (u.shape[0],):
        raise ValueError(f"the response returned shape {y.shape} for {u.shape[0]} points")
    if np.isnan(y).any():
        raise ValueError(f"the response is NaN at the point {u[int(np.flatnonzero(np.isnan(y))[0])].tolist()}")
    return y


def subset_simulation(
    response: Response,
    dim: int,
    threshold: float,
    *,
    per_level: int = DEFAULT_PER_LEVEL,
    p0: float = P0,
    max_levels: int = DEFAULT_MAX_LEVELS,
    seed: int = 0,
    half_width: float = HALF_WIDTH,
    confidence: float = DEFAULT_CONFIDENCE,
) -> SubsetResult:
    """The probability that ``response(U) > threshold``, U ``dim`` independent standard normals, by subset
    simulation (module docstring).

    ``response`` is called once per level step with the points to evaluate, (n, dim), and returns their
    responses (n,) (its unit is the threshold's; +-inf allowed, NaN not). ``per_level`` N samples per level
    (at least :func:`min_per_level`), ``p0`` the intermediate conditional probability (p0 N and 1 / p0 whole
    numbers), at most ``max_levels`` levels, random numbers from ``numpy.random.default_rng(seed)``;
    ``half_width`` the half-width of each component's uniform proposal; ``confidence`` the interval's level.
    ValueError for bad arguments or a NaN response.
    """
    level_conf = check_confidence(confidence)
    if not 0.0 < p0 < 0.5 or abs(1.0 / p0 - round(1.0 / p0)) > 1e-9:
        raise ValueError(f"p0 must be 1 / n for a whole n >= 3, got {p0!r}")
    if per_level < min_per_level(p0) or abs(per_level * p0 - round(per_level * p0)) > 1e-9:
        raise ValueError(f"per_level must be a multiple of 1 / p0 = {round(1 / p0)} and >= {min_per_level(p0)}, "
                         f"got {per_level!r}")
    if dim < 1 or max_levels < 1 or not half_width > 0.0 or not math.isfinite(threshold):
        raise ValueError("dim and max_levels must be >= 1, half_width > 0 and the threshold finite")
    rng = np.random.default_rng(seed)
    n = int(per_level)
    n_seeds = int(round(p0 * n))
    u = rng.standard_normal((n, dim))
    y = _evaluate(response, u)
    chains: list[np.ndarray] = [np.array([j]) for j in range(n)]
    runs, level_runs = n, n
    levels: list[Level] = []
    product = 1.0
    reached, note = False, ""
    best = int(np.argmax(y))
    worst, worst_y = u[best].copy(), float(y[best])
    for index in range(max_levels):
        ordered = np.sort(y)[::-1]
        b = 0.5 * (ordered[n_seeds - 1] + ordered[n_seeds])
        final = not b < threshold
        last = index == max_levels - 1
        if final or last:
            b = threshold
        above = y > b
        p = float(np.mean(above))
        gamma = 0.0 if index == 0 else _gamma(above.astype(float), chains, p)
        cov = math.sqrt((1.0 - p) / (p * n) * (1.0 + gamma)) if p > 0.0 else math.inf
        levels.append(Level(float(b), p, cov, gamma, level_runs))
        product *= p
        if final:
            reached = True
            break
        if last:
            note = (f"stopped after {max_levels} level{'s' if max_levels > 1 else ''}, short of the failure "
                    f"threshold {threshold:g}: the last factor is the share of the last level's samples beyond it "
                    f"({int(above.sum())} of {n}), below p0")
            break
        if p == 0.0:
            note = f"no sample of level {index} is above its threshold {b:g} (the response is flat there)"
            break
        seeds = np.flatnonzero(above)
        lengths = np.full(seeds.size, n // seeds.size)
        lengths[: n % seeds.size] += 1
        cur_u, cur_y = u[seeds].copy(), y[seeds].copy()
        states_u = [cur_u.copy()]
        states_y = [cur_y.copy()]
        level_runs = 0
        for step in range(1, int(lengths.max())):
            active = np.flatnonzero(lengths > step)
            xi = cur_u[active] + rng.uniform(-half_width, half_width, (active.size, dim))
            ratio = np.exp(-0.5 * (xi * xi - cur_u[active] ** 2))
            keep = rng.random((active.size, dim)) < ratio
            candidate = np.where(keep, xi, cur_u[active])
            moved = keep.any(axis=1)
            y_new = _evaluate(response, candidate[moved])
            level_runs += int(moved.sum())
            accepted = active[moved][y_new > b]
            cur_u[accepted] = candidate[moved][y_new > b]
            cur_y[accepted] = y_new[y_new > b]
            states_u.append(cur_u[active].copy())
            states_y.append(cur_y[active].copy())
            if y_new.size and float(y_new.max()) > worst_y:
                worst_y = float(y_new.max())
                worst = candidate[moved][int(np.argmax(y_new))].copy()
        runs += level_runs
        # lengths do not increase with the chain's index, so the chains alive at a step are its first ones:
        # chain c's state at that step is entry c of the step's states
        offsets = np.cumsum([0, *(st.size for st in states_y)])
        chains = [offsets[: int(lengths[c])] + c for c in range(seeds.size)]
        u, y = np.concatenate(states_u), np.concatenate(states_y)
    covs = [lv.cov for lv in levels]
    cov = sum(covs)
    return SubsetResult(
        probability=product, cov=cov, cov_uncorrelated=math.sqrt(sum(d * d for d in covs)),
        interval=_interval(product, cov, level_conf),
        confidence=level_conf, levels=tuple(levels), runs=runs, per_level=n, p0=p0, reached=reached, note=note,
        worst=tuple(float(v) for v in worst), worst_response=worst_y)


# --------------------------------------------------------------------------- the scenario's parameters
def _normal_cdf(z: float) -> float:
    return 0.5 * math.erfc(-z / math.sqrt(2.0))


def parameter_value(uncertainty: Uncertainty, z: float, nominal: float) -> float:
    """The plant value (the parameter's unit) of the uncertain parameter at the standard normal ``z``:
    x = F^-1(Phi(z)) of its distribution (times ``nominal`` if relative). Normal: mean + sigma z; lognormal:
    median exp(sigma z); uniform: low + (high - low) Phi(z); truncnormal: through its inverse CDF.
    ConfigError for a distribution without an inverse CDF here."""
    d = uncertainty.distribution
    if isinstance(d, Normal):
        x = d.mean + d.sigma * z
    elif isinstance(d, LogNormal):
        x = d.median * math.exp(d.sigma * z)
    elif isinstance(d, Uniform):
        x = d.low + (d.high - d.low) * _normal_cdf(z)
    elif isinstance(d, TruncNormal):
        a, b = (d.low - d.mean) / d.sigma, (d.high - d.mean) / d.sigma
        x = min(max(d.mean + d.sigma * truncated_normal_ppf(_normal_cdf(z), a, b), d.low), d.high)
    else:
        raise ConfigError(f"uncertainty.{uncertainty.parameter}: dist {uncertainty.dist!r} has no inverse CDF in "
                          f"subset simulation; allowed: {', '.join(SUPPORTED_DISTRIBUTIONS)}")
    return nominal * x if uncertainty.relative else x


#: The distributions :func:`parameter_value` maps (all of :data:`~quadctl.campaign.sampling.DISTRIBUTIONS`).
SUPPORTED_DISTRIBUTIONS: tuple[str, ...] = tuple(
    name for name, cls in DISTRIBUTIONS.items() if cls in (Normal, LogNormal, Uniform, TruncNormal))


def check_campaign(campaign: Campaign) -> None:
    """ConfigError (one line) unless ``campaign`` is a track campaign, the only kind subset simulation flies."""
    if campaign.kind != "track":
        raise ConfigError(f"campaign {campaign.name!r} is of kind {campaign.kind!r}; quadctl rare estimates over "
                          "track campaigns only")


def check_scenario(campaign: Campaign, scenario: Scenario) -> None:
    """ConfigError (one line naming the scenario and why) unless subset simulation can estimate over
    ``scenario``: a track campaign (:func:`check_campaign`), at least one uncertain parameter, every
    distribution supported, and no random number drawn in flight (a turbulent or user wind model, sensor
    noise, an IMU), so that a flight is a deterministic function of the parameters."""
    check_campaign(campaign)
    where = f"scenario {scenario.name!r}"
    if not scenario.uncertainty:
        raise ConfigError(f"{where} has no [scenario.uncertainty]: nothing to estimate over (its runs are all the "
                          "same flight)")
    for unc in scenario.uncertainty:
        if unc.dist not in SUPPORTED_DISTRIBUTIONS:
            raise ConfigError(f"{where}.uncertainty.{unc.parameter}: dist {unc.dist!r} is not supported by subset "
                              f"simulation; allowed: {', '.join(SUPPORTED_DISTRIBUTIONS)}")
    random = stochastic_disturbances(scenario)
    if random:
        raise ConfigError(f"{where} draws random numbers in flight ({', '.join(random)}), so a flight is not a "
                          "function of its parameters; subset simulation needs a scenario without them")


def stochastic_disturbances(scenario: Scenario) -> list[str]:
    """What in ``scenario`` draws random numbers in flight: 'wind' (a model other than constant or gust),
    'sensor_noise', 'imu'; empty for a deterministic flight."""
    d = scenario.disturbances
    found = []
    if d.wind is not None and not isinstance(d.wind, (ConstantWind, DiscreteGust)):
        found.append("wind")
    if d.sensor_noise.active:
        found.append("sensor_noise")
    if d.imu is not None:
        found.append("imu")
    return found


# --------------------------------------------------------------------------- the failure event
#: The name of the failure event "the run failed" (``status != "ok"``).
STATUS = "status"
#: The surrogate's threshold for ``status``: an ok run's surrogate is <= 1, a failed one's >= 2.
STATUS_THRESHOLD = 1.5


@dataclass(frozen=True)
class FailureEvent:
    """A failure event of a run: ``metric`` (a numeric result column) above (``above``) or below
    ``threshold`` (its unit), or ``metric == "status"``: the run failed (threshold and above unused)."""

    metric: str
    threshold: float = 0.0
    above: bool = True

    def describe(self) -> str:
        """'position_error_max > 0.5 m', or 'status != ok'."""
        if self.metric == STATUS:
            return "status != ok"
        unit = RESULT_UNITS.get(self.metric, "-")
        shown = "" if unit == "-" else f" {unit}"
        return f"{self.metric} {'>' if self.above else '<'} {self.threshold:g}{shown}"

    def response_threshold(self) -> float:
        """The threshold of the response :func:`flight_response` gives (failure: response above it)."""
        if self.metric == STATUS:
            return STATUS_THRESHOLD
        return self.threshold if self.above else -self.threshold


def failure_event(metric: str, above: float | None = None, below: float | None = None) -> FailureEvent:
    """The failure event ``metric > above`` or ``metric < below`` of a track run, or ``status`` (neither
    given). ConfigError (one line naming the value and what is allowed) for an unknown or text column, a
    missing, doubled or non-finite threshold."""
    numeric = numeric_results("track")
    if metric == STATUS:
        if above is not None or below is not None:
            raise ConfigError("--metric status: its failure event is status != ok; give no --above or --below")
        return FailureEvent(STATUS)
    if metric in (*IDENTIFIERS, *OUTCOME_COLUMNS):
        raise ConfigError(f"--metric {metric}: a text or identifier column, not a numeric one; allowed: status or "
                          f"a numeric result column ({', '.join(numeric)})")
    if metric not in numeric:
        raise ConfigError(f"--metric {metric}: not a result column; allowed: status or {', '.join(numeric)}")
    if (above is None) == (below is None):
        raise ConfigError(f"--metric {metric}: give exactly one of --above X or --below X (the failure threshold)")
    value = above if above is not None else below
    assert value is not None
    if not math.isfinite(value):
        raise ConfigError(f"--{'above' if above is not None else 'below'} {value}: the threshold must be a finite "
                          "number")
    return FailureEvent(metric, float(value), above is not None)


def responses(event: FailureEvent, status: Sequence[str], metrics: dict[str, np.ndarray], duration: float,
              max_tilt_deg: float, max_position_error: float) -> np.ndarray:
    """The responses of flown runs (their ``status`` and metric columns) for ``event``: the metric (negated
    for a 'below' event; a NaN metric, e.g. of a run that failed before the metric's window, is -inf, never a
    failure), or the ``status`` surrogate (module docstring) of flights of ``duration`` (s) in an envelope of
    ``max_tilt_deg`` (deg) and ``max_position_error`` (m)."""
    if event.metric == STATUS:
        ok = np.asarray(status) == "ok"
        near = np.maximum(metrics["max_tilt_deg"] / max_tilt_deg, metrics["position_error_max"] / max_position_error)
        near = np.minimum(np.nan_to_num(near, nan=0.0), 1.0)
        failed = 2.0 + np.clip((duration - metrics["t_end"]) / duration, 0.0, 1.0)
        return np.where(ok, near, failed)
    values = np.asarray(metrics[event.metric], dtype=float)
    signed = values if event.above else -values
    return np.where(np.isnan(signed), -np.inf, signed)


@dataclass(frozen=True)
class ScenarioSpace:
    """The uncertain parameters of ``scenario`` as functions of as many independent standard normals, in
    the scenario's order (:data:`~quadctl.params.VEHICLE_FIELDS`), and the specs of their flights with
    ``controller``."""

    campaign: Campaign
    controller: str
    scenario: Scenario

    @property
    def parameters(self) -> tuple[str, ...]:
        """The uncertain parameters, one per dimension."""
        return tuple(u.parameter for u in self.scenario.uncertainty)

    def values(self, z: Sequence[float]) -> dict[str, float]:
        """The parameters' values (SI) at the standard-normal point ``z``."""
        nominal = self.campaign.nominal
        return {u.parameter: parameter_value(u, float(zk), float(getattr(nominal, u.parameter)))
                for u, zk in zip(self.scenario.uncertainty, z, strict=True)}

    def specs(self, points: np.ndarray, first: int) -> list[RunSpec]:
        """The specs of the points (n, d), numbered from sample ``first``, all with the seed of sample 0
        (their flights draw no random number). ConfigError naming the parameter if a point's plant is not
        physical."""
        from quadctl.campaign.runs import sampled_spec

        seed = run_seed(self.campaign.settings.seed, self.scenario.name, 0)
        return [sampled_spec(self.campaign, self.controller, self.scenario, first + i, self.values(z), seed)
                for i, z in enumerate(points)]


def flight_response(space: ScenarioSpace, event: FailureEvent, threads: int | None = None) -> Response:
    """The response of ``event`` (:func:`responses`) over ``space``: each call flies its points as one batch
    (:func:`quadctl.sim.batch.batch_columns` on ``threads`` threads, default
    :func:`quadctl.sim.batch.default_threads`), numbered on from the previous call's."""
    from quadctl.sim.batch import batch_columns

    s = space.campaign.settings
    envelope = space.campaign.envelope
    counter = [0]

    def response(points: np.ndarray) -> np.ndarray:
        specs = space.specs(points, counter[0])
        counter[0] += len(specs)
        cols = batch_columns(specs, threads=threads)
        return responses(event, cols.status, cols.metrics, s.duration, envelope.max_tilt_deg,
                         envelope.max_position_error)

    return response


def estimate(space: ScenarioSpace, event: FailureEvent, *, per_level: int = DEFAULT_PER_LEVEL,
             max_levels: int = DEFAULT_MAX_LEVELS, seed: int = 0, confidence: float = DEFAULT_CONFIDENCE,
             threads: int | None = None) -> SubsetResult:
    """The probability of ``event`` for ``space``'s controller in its scenario by subset simulation
    (:func:`subset_simulation` of :func:`flight_response`; the scenario checked by :func:`check_scenario`
    first). ConfigError for an unusable scenario or a point whose plant is not physical."""
    check_scenario(space.campaign, space.scenario)
    response = flight_response(space, event, threads)
    return subset_simulation(response, len(space.parameters), event.response_threshold(), per_level=per_level,
                             max_levels=max_levels, seed=seed, confidence=confidence)


__all__ = [
    "DEFAULT_MAX_LEVELS",
    "DEFAULT_PER_LEVEL",
    "P0",
    "HALF_WIDTH",
    "STATUS",
    "STATUS_THRESHOLD",
    "SUPPORTED_DISTRIBUTIONS",
    "FailureEvent",
    "Level",
    "Response",
    "ScenarioSpace",
    "SubsetResult",
    "check_campaign",
    "check_scenario",
    "estimate",
    "failure_event",
    "flight_response",
    "min_per_level",
    "parameter_value",
    "responses",
    "stochastic_disturbances",
    "subset_simulation",
]
