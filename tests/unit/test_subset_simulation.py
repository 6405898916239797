"""Subset simulation (quadctl.campaign.subset_simulation) on analytic limit states, its parts, its refusals.

No flight here: the algorithm takes a vectorised response, and a linear one, Y = u_1 - beta, has the known
failure probability P(Y > 0) = Phi(-beta).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from statistics import NormalDist

import numpy as np
import pytest
from scipy import stats

from quadctl.campaign.config import campaign_from_dict
from quadctl.campaign.sampling import Uncertainty
from quadctl.campaign.subset_simulation import (
    STATUS,
    STATUS_THRESHOLD,
    FailureEvent,
    ScenarioSpace,
    _gamma,
    check_scenario,
    failure_event,
    parameter_value,
    responses,
    subset_simulation,
)
from quadctl.errors import ConfigError

REPETITIONS = 50


@pytest.mark.parametrize("dim", [2, 10])
@pytest.mark.parametrize("beta", [3.0, 4.0, 4.5])
def test_linear_limit_state_estimate_and_its_cov_agree_with_repetitions(dim: int, beta: float) -> None:
    truth = NormalDist().cdf(-beta)
    results = [subset_simulation(lambda u: u[:, 0] - beta, dim, 0.0, per_level=1000, seed=r)
               for r in range(REPETITIONS)]
    estimates = np.array([r.probability for r in results])
    standard_error = estimates.std(ddof=1) / math.sqrt(REPETITIONS)
    assert abs(estimates.mean() - truth) < 3.0 * standard_error, (estimates.mean(), truth, standard_error)
    spread = estimates.std(ddof=1) / truth  # the repetitions' c.o.v.
    reported = float(np.mean([r.cov for r in results]))
    assert 1 / 1.5 < reported / spread < 1.5, (reported, spread)
    assert all(r.reached for r in results)
    # the levels: intermediate ones at p0 (less where repeated states of a chain tie at the threshold),
    # thresholds rising to the failure threshold
    levels = results[0].levels
    assert all(0.09 <= lv.probability <= 0.1 for lv in levels[:-1])
    assert levels[-1].threshold == 0.0 and all(np.diff([lv.threshold for lv in levels]) > 0)
    assert len(levels) == math.ceil(-math.log10(truth))
    # far fewer runs than plain Monte Carlo for the same c.o.v.
    r = results[0]
    assert 1000 < r.runs <= 1000 * len(levels) and sum(lv.runs for lv in levels) == r.runs
    assert r.equivalent_runs() == pytest.approx((1 - r.probability) / (r.probability * r.cov**2))
    assert r.runs < (r.equivalent_runs() / 10 if beta > 3.0 else r.equivalent_runs())


def test_the_interval_is_lognormal_with_the_reported_cov() -> None:
    r = subset_simulation(lambda u: u[:, 0] - 3.0, 3, 0.0, per_level=500, seed=1, confidence=0.9)
    s = math.sqrt(math.log1p(r.cov**2))
    z = NormalDist().inv_cdf(0.95)
    assert r.interval == pytest.approx((r.probability * math.exp(-z * s), r.probability * math.exp(z * s)))
    assert r.cov_uncorrelated <= r.cov
    assert r.to_json()["interval_method"].startswith("lognormal")


def test_a_probability_above_p0_takes_one_level_of_plain_monte_carlo() -> None:
    r = subset_simulation(lambda u: u[:, 0] - 1.0, 2, 0.0, per_level=1000, seed=3)
    assert len(r.levels) == 1 and r.runs == 1000
    assert r.probability == pytest.approx(NormalDist().cdf(-1.0), abs=4 * math.sqrt(0.16 * 0.84 / 1000))
    assert r.cov == pytest.approx(math.sqrt((1 - r.probability) / (r.probability * 1000)))


@pytest.mark.parametrize("beta", [2.5, 6.0])
def test_the_search_stops_at_max_levels_and_says_so(beta: float) -> None:
    # the last level takes the failure threshold all the same: its factor is the share beyond it, below p0
    r = subset_simulation(lambda u: u[:, 0] - beta, 2, 0.0, per_level=100, seed=0, max_levels=2)
    assert not r.reached and len(r.levels) == 2 and "stopped after 2 levels" in r.note
    last = r.levels[-1]
    assert last.threshold == 0.0 and last.probability < 0.1 and r.probability == 0.1 * last.probability
    assert f"({round(last.probability * 100)} of 100)" in r.note
    data = r.to_json()
    json.dumps(data, allow_nan=False)  # strict JSON: no inf
    if beta == 6.0:  # nothing beyond u_1 = 6 from 100 samples: no c.o.v., an empty interval, JSON null not inf
        assert r.probability == 0.0 and data["cov"] is None and data["equivalent_mc_runs"] is None
        assert data["levels"][-1]["cov"] is None and r.interval == (0.0, 0.0)
    else:
        assert r.probability > 0.0 and data["cov"] == r.cov and math.isfinite(r.cov)


def test_a_flat_response_stops_the_levels() -> None:
    r = subset_simulation(lambda u: np.minimum(u[:, 0], 0.5) - 1.0, 2, 0.0, per_level=100, seed=0)
    assert not r.reached and "flat" in r.note


def test_a_candidate_that_moves_nothing_is_not_evaluated() -> None:
    counted = []

    def response(u: np.ndarray) -> np.ndarray:
        counted.append(len(u))
        return u[:, 0] - 3.0

    r = subset_simulation(response, 1, 0.0, per_level=200, seed=5)
    assert sum(counted) == r.runs < 200 + 180 * (len(r.levels) - 1)
    assert sum(lv.runs for lv in r.levels) == r.runs


def test_gamma_of_constant_chains_is_its_largest_value() -> None:
    chains = [np.arange(10) + 10 * c for c in range(10)]
    indicator = np.repeat([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 10)
    assert _gamma(indicator, chains, 0.1) == pytest.approx(2 * sum(1 - k / 10 for k in range(1, 10)))
    alternating = np.tile([1.0, 0.0], 50)
    assert _gamma(alternating, chains, 0.5) < 0.0


@pytest.mark.parametrize("bad", [
    {"per_level": 15}, {"per_level": 10}, {"p0": 0.3}, {"max_levels": 0}, {"half_width": 0.0},
])
def test_bad_arguments_are_refused(bad: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        subset_simulation(lambda u: u[:, 0], 2, 1.0, **bad)  # type: ignore[arg-type]


def test_a_nan_response_is_refused() -> None:
    with pytest.raises(ValueError, match="NaN"):
        subset_simulation(lambda u: np.full(len(u), np.nan), 2, 1.0, per_level=20)


# --------------------------------------------------------------------------- the parameters
CAMPAIGN = {
    "campaign": {"name": "c", "controllers": ["pid", "lqr"], "samples": 4, "seed": 3, "duration": 2.0, "dt": 0.002},
    "scenario": [
        {"name": "u", "uncertainty": {
            "mass": {"dist": "normal", "sigma": 0.1, "relative": True},
            "Ix": {"dist": "uniform", "low": 0.5, "high": 1.5, "relative": True},
            "Iy": {"dist": "lognormal", "sigma": 0.2, "relative": True},
            "Iz": {"dist": "truncnormal", "sigma": 0.2, "low": 0.8, "high": 1.1, "relative": True},
            "arm_length": {"dist": "uniform", "low": 0.1, "high": 0.3, "relative": False},
        }},
        {"name": "nominal"},
        {"name": "noisy", "sensor_noise": {"angles": 0.01},
         "uncertainty": {"mass": {"dist": "normal", "sigma": 0.1, "relative": True}}},
        {"name": "turbulent", "wind": {"type": "dryden", "altitude": 10.0, "w20": 5.0},
         "uncertainty": {"mass": {"dist": "normal", "sigma": 0.1, "relative": True}}},
        {"name": "gusty", "wind": {"type": "gust", "amplitude": [0.0, 2.0, 0.0], "start_time": 0.5, "duration": 0.2},
         "uncertainty": {"mass": {"dist": "normal", "sigma": 0.1, "relative": True}}},
    ],
}


def _campaign():  # noqa: ANN202
    return campaign_from_dict(CAMPAIGN, Path("."), {})


def test_each_distribution_is_its_inverse_cdf_of_a_standard_normal() -> None:
    campaign = _campaign()
    scen = campaign.scenarios[0]
    z = np.random.default_rng(0).standard_normal(4000)
    rng = np.random.default_rng(1)
    for unc in scen.uncertainty:
        nominal = float(getattr(campaign.nominal, unc.parameter))
        mapped = np.array([parameter_value(unc, float(zk), nominal) for zk in z])
        drawn = np.array([unc.draw(rng, nominal) for _ in range(4000)])
        assert stats.ks_2samp(mapped, drawn).pvalue > 1e-3, unc.parameter
        assert parameter_value(unc, 0.0, nominal) == pytest.approx(float(np.median(drawn)), rel=0.05)
    uniform = scen.uncertainty[1]
    ix = float(campaign.nominal.Ix)
    assert parameter_value(uniform, -40.0, ix) == pytest.approx(0.5 * ix)
    assert parameter_value(uniform, 40.0, ix) == pytest.approx(1.5 * ix)
    trunc = scen.uncertainty[3]
    iz = float(campaign.nominal.Iz)
    assert 0.8 * iz <= parameter_value(trunc, 9.0, iz) <= 1.1 * iz


def test_a_distribution_without_an_inverse_cdf_is_refused() -> None:
    class Triangular:
        def sample(self, rng: np.random.Generator) -> float:
            return float(rng.triangular(0.9, 1.0, 1.1))

        def lowest(self) -> float:
            return 0.9

    unc = Uncertainty("mass", "triangular", Triangular(), True)
    with pytest.raises(ConfigError, match="triangular.*allowed: normal, uniform, lognormal, truncnormal"):
        parameter_value(unc, 0.0, 1.0)


def test_scenarios_with_random_draws_or_no_uncertainty_are_refused() -> None:
    campaign = _campaign()
    check_scenario(campaign, campaign.scenarios[0])
    check_scenario(campaign, campaign.scenarios[4])  # a gust draws nothing
    for scen, what in zip(campaign.scenarios[1:4], ("no \\[scenario.uncertainty\\]", "sensor_noise", "wind"),
                          strict=True):
        with pytest.raises(ConfigError, match=what):
            check_scenario(campaign, scen)


def test_the_specs_carry_the_mapped_values_and_an_unphysical_plant_is_refused() -> None:
    campaign = _campaign()
    space = ScenarioSpace(campaign, "lqr", campaign.scenarios[0])
    specs = space.specs(np.array([[0.0] * 5, [1.0, 0.0, 0.0, 0.0, 0.0]]), 7)
    assert [s.sample for s in specs] == [7, 8] and specs[0].seed == specs[1].seed
    assert specs[1].plant.mass == pytest.approx(1.1 * campaign.nominal.mass)
    assert specs[1].sampled == space.values([1.0, 0.0, 0.0, 0.0, 0.0])
    assert specs[0].run_id == "lqr/u/00007" and specs[0].controller == "lqr"
    with pytest.raises(ConfigError, match=r"'u'.uncertainty.mass: mass = .* outside > 0 kg"):
        space.specs(np.array([[-11.0, 0.0, 0.0, 0.0, 0.0]]), 0)


# --------------------------------------------------------------------------- the failure event
def test_failure_events_and_their_refusals() -> None:
    event = failure_event("position_error_max", above=0.5)
    assert event.describe() == "position_error_max > 0.5 m" and event.response_threshold() == 0.5
    low = failure_event("velocity_rms", below=0.1)
    assert low.response_threshold() == -0.1 and low.describe() == "velocity_rms < 0.1 m/s"
    assert failure_event(STATUS).describe() == "status != ok"
    for args, message in [
        (("nope", 1.0, None), "not a result column; allowed: status or t_end"),
        (("cause", 1.0, None), "a text or identifier column"),
        (("run_id", 1.0, None), "a text or identifier column"),
        (("velocity_rms", math.inf, None), "finite"),
        (("velocity_rms", None, math.nan), "finite"),
        (("velocity_rms", None, None), "exactly one of --above X or --below X"),
        (("velocity_rms", 1.0, 2.0), "exactly one"),
        ((STATUS, 1.0, None), "give no --above or --below"),
    ]:
        with pytest.raises(ConfigError, match=message):
            failure_event(*args)


def test_the_status_surrogate_orders_runs_and_separates_failures() -> None:
    metrics = {"max_tilt_deg": np.array([10.0, 85.0, 20.0, 30.0]),
               "position_error_max": np.array([1.0, 2.0, 25.0, np.nan]),
               "t_end": np.array([3.0, 3.0, 1.0, 2.9])}
    y = responses(FailureEvent(STATUS), ["ok", "ok", "failed", "failed"], metrics, 3.0, 85.0, 20.0)
    assert y[0] == pytest.approx(10.0 / 85.0) and y[1] == 1.0
    assert y[2] == pytest.approx(2.0 + 2.0 / 3.0) and y[2] > y[3] > STATUS_THRESHOLD > y[1]
    above = responses(FailureEvent("position_error_max", 1.5), ["ok"] * 4, metrics, 3.0, 85.0, 20.0)
    assert above.tolist() == [1.0, 2.0, 25.0, -math.inf]
    below = responses(FailureEvent("position_error_max", 1.5, above=False), ["ok"] * 4, metrics, 3.0, 85.0, 20.0)
    assert below.tolist() == [-1.0, -2.0, -25.0, -math.inf]
