"""Tuning files no tuning can use are refused when read, with the field and what is allowed; the work a tuning
plans is estimated and refused past the limits before anything starts."""

from __future__ import annotations

import pytest

from quadctl.errors import ConfigError
from quadctl.tuning.config import tuning_from_dict
from quadctl.tuning.runner import check_work, planned_work
from quadctl.work import MAX_CAMPAIGN_STEPS, TooMuchWork


def _raw(**tune: object) -> dict[str, object]:
    return {"tune": {"controllers": ["pid"], "budgets": [2.0], **tune},
            "evaluation": {"states": 2, "duration": 0.5, "dt": 0.002}, "held_out": {"states": 2, "helices": False}}


@pytest.mark.parametrize(("change", "needle"), [
    ({"population": 1}, "tune.population = 1: CMA-ES needs at least 2"),
    ({"population": 10_000_000}, "tune.population"),
    ({"name": "a\x00b"}, "tune.name: expected a plain folder name"),
    ({"name": "a\nb"}, "tune.name"),
    ({"name": "../up"}, "tune.name"),
    ({"plugins": ["p.py"]}, "tune.plugins: plugins = [...] belongs at the top of the tuning file"),
    ({"replicates": 0}, "tune.replicates"),
    ({"tolerance": 0.0}, "tune.tolerance"),
    ({"constraint": "al"}, "tune.constraint"),
    ({"unconverged": "apply"}, "tune.unconverged"),
])
def test_bad_tune_settings_are_refused_naming_the_field(change: dict[str, object], needle: str) -> None:
    with pytest.raises(ConfigError, match=None) as exc:
        tuning_from_dict(_raw(**change))
    assert needle in str(exc.value), str(exc.value)


@pytest.mark.parametrize(("evaluation", "needle"), [
    ({"duration": 100.0, "dt": 1e-12}, "evaluation: duration / dt = 100 s / 1e-12 s is 1e+14 steps"),
    ({"duration": 1e300, "dt": 0.001}, "evaluation: duration / dt"),
])
def test_a_horizon_no_flight_can_fly_is_refused(evaluation: dict[str, float], needle: str) -> None:
    raw = _raw()
    raw["evaluation"] = {"states": 2, **evaluation}
    with pytest.raises(ConfigError) as exc:
        tuning_from_dict(raw)
    assert needle in str(exc.value), str(exc.value)


def test_the_planned_work_counts_every_optimization_to_its_cap() -> None:
    tuning = tuning_from_dict({**_raw(evaluations=100, replicates=3), "tune": {
        "controllers": ["pid", "lqr"], "budgets": [1.0, 2.0], "preset_budgets": True, "evaluations": 100,
        "replicates": 3}})
    candidates, steps, _ = planned_work(tuning)
    # 2 controllers x (2 budgets + the preset's) x 3 replicates x 100 candidates
    assert candidates == 2 * 3 * 3 * 100
    flight = 250  # 0.5 s at 2 ms
    ranked = 2 * 3 * 3 * 2 * flight  # every replicate's point on the 2 held-out states
    presets = 2 * 2 * (2 + 2) * flight
    assert steps == candidates * 2 * flight + ranked + presets


def test_a_tuning_past_the_step_or_memory_limit_is_refused_before_it_starts() -> None:
    long = tuning_from_dict({**_raw(), "tune": {"controllers": ["pid"], "budgets": [2.0], "evaluations": 5000,
                                                "replicates": 100},
                             "evaluation": {"states": 1000, "duration": 10.0, "dt": 0.001}})
    assert planned_work(long)[1] > MAX_CAMPAIGN_STEPS
    with pytest.raises(TooMuchWork, match="simulation steps, more than the"):
        check_work(long)
    many = tuning_from_dict({**_raw(), "tune": {"controllers": ["pid"], "budgets": [2.0], "evaluations": 10**7}})
    with pytest.raises(TooMuchWork, match="keeps in memory: about"):
        check_work(many)
    check_work(tuning_from_dict(_raw()))  # a small one passes
