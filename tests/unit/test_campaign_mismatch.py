"""Model mismatch in a campaign: gains from a tuning's front point (``from_tune``), controllers designed on another
vehicle (``design_vehicle``). The design reaches the controller and the outer loop, the flown vehicle the plant and
the sampled values; a campaign without either resolves as before; each bad value is one line naming the field."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from quadctl.campaign.config import campaign_from_dict
from quadctl.campaign.runs import build_run_specs
from quadctl.controllers import make_controller
from quadctl.errors import ConfigError
from quadctl.outer_loop import outer_loop_for
from quadctl.params import builtin_vehicle
from quadctl.sim.batch import simulate_batch
from quadctl.sim.closed_loop import simulate_track
from quadctl.trajectories import resolve_trajectory

BASE = {"campaign": {"name": "mismatch", "controllers": ["lqr"], "samples": 2, "duration": 0.4, "dt": 0.002,
                     "transient_s": 0.1, "seed": 3},
        "scenario": [{"name": "mass", "uncertainty": {"mass": {"dist": "uniform", "low": 0.9, "high": 1.1,
                                                               "relative": True}}}]}


def _campaign(tmp_path: Path, campaign: dict | None = None, **tables: object):  # noqa: ANN202
    raw = {**BASE, "campaign": {**BASE["campaign"], **(campaign or {})}, **tables}
    return campaign_from_dict(json.loads(json.dumps(raw)), tmp_path, {"campaign": "0" * 64})


def _heavy(tmp_path: Path) -> Path:
    path = tmp_path / "heavy.toml"
    path.write_text('[vehicle]\nname = "heavy"\nbase = "rinaldi2023"\nmass = 0.72\nIx = 6.0e-3\n', encoding="utf-8")
    return path


def _tuning(folder: Path, outer: bool = False, plant: str = "euler") -> Path:
    config: dict = {"q": [5.0, 5.0, 5.0, 1.0, 1.0, 1.0]}
    if outer:
        config["outer_loop"] = {"kp": [1.0, 1.0, 1.0]}
    folder.mkdir()
    (folder / "results.json").write_text(json.dumps({"fronts": {"lqr": [
        {"budget": 1.0, "config": None}, {"budget": 2.0, "config": config}]}}), encoding="utf-8")
    (folder / "tuning.json").write_text(json.dumps({"tune": {"preset": "corrected", "plant": plant}}),
                                        encoding="utf-8")
    return folder


def test_design_vehicle_designs_the_controllers_and_the_flown_vehicle_is_the_plant(tmp_path: Path) -> None:
    """design_vehicle = a heavier vehicle: every spec's design is its parameters, its plant the flown vehicle's
    with the run's sampled mass (relative to the flown vehicle's); the manifest records both."""
    flown = builtin_vehicle().model_params("vector")
    c = _campaign(tmp_path, {"design_vehicle": str(_heavy(tmp_path))})
    specs = build_run_specs(c)
    assert {s.design.mass for s in specs} == {0.72} and {s.design.Ix for s in specs} == {6.0e-3}
    for s in specs:
        factor = s.sampled["mass"] / flown.mass
        assert 0.9 <= factor <= 1.1 and s.plant.mass == s.sampled["mass"] and s.plant.Ix == flown.Ix
    assert c.to_json()["design_vehicle"]["vehicle"]["mass"] == 0.72
    assert c.to_json()["campaign"]["design_vehicle"] == str(tmp_path / "heavy.toml")
    plain = _campaign(tmp_path)
    assert "design_vehicle" not in plain.to_json() and "design_vehicle" not in plain.to_json()["campaign"]
    same = _campaign(tmp_path, {"design_vehicle": "rinaldi2023"})
    assert [s.plant for s in build_run_specs(same)] == [s.plant for s in build_run_specs(plain)]
    assert [s.sampled for s in build_run_specs(c)] == [s.sampled for s in build_run_specs(plain)]


def test_a_mismatched_run_is_the_flight_of_a_controller_built_on_the_design(tmp_path: Path) -> None:
    """The row of a design_vehicle run equals simulate_track of a controller and outer loop built by hand on the
    design vehicle, flying the flown vehicle with the run's sampled mass; and differs from the matched design's."""
    c = _campaign(tmp_path, {"design_vehicle": str(_heavy(tmp_path)), "samples": 1})
    spec = build_run_specs(c)[0]
    design = spec.design
    ctrl = make_controller("lqr", design, c.controllers["lqr"], c.vehicle.saturation)
    flight = simulate_track(ctrl, outer_loop_for(ctrl, design, c.outer_loop), spec.plant, c.vehicle.saturation,
                            resolve_trajectory("helix"), spec.duration, spec.dt, **spec.track_options())
    row = simulate_batch([spec])[0]
    for name in ("L2_position", "L2_U1", "L2_U2", "velocity_rms", "max_tilt_deg"):
        assert row[name] == flight.metrics[name], name
    matched = simulate_batch([build_run_specs(_campaign(tmp_path, {"samples": 1}))[0]])[0]
    assert not np.isclose(row["L2_U1"], matched["L2_U1"], rtol=1e-6)


def test_gains_from_a_tunings_front_point(tmp_path: Path) -> None:
    """from_tune + budget: the point's gains with the table's keys on top, its results' hash in the sources and
    what it was tuned on in the manifest; a tracking tuning's point (its own outer loop) and bad budgets are
    refused, one line naming the field."""
    folder = _tuning(tmp_path / "tune", plant="euler")
    c = _campaign(tmp_path, {"plant": "rigid_body"},
                  controllers={"lqr": {"from_tune": str(folder), "budget": 2.0, "r": [2.0, 2.0, 2.0]}})
    assert c.controllers["lqr"]["q"] == [5.0, 5.0, 5.0, 1.0, 1.0, 1.0] and c.controllers["lqr"]["r"] == [2.0] * 3
    assert len(c.sources["tuning lqr"]) == 64
    assert c.to_json()["tuned"]["lqr"]["tuned_on"] == {"plant": "euler", "vehicle": ""}
    assert "tuned" not in _campaign(tmp_path).to_json()
    outer = _tuning(tmp_path / "outer", outer=True)
    for table, needle in [
        ({"from_tune": str(outer), "budget": 2.0}, "controllers.lqr.from_tune: the front point of 'lqr' carries"),
        ({"from_tune": str(folder), "budget": 3.0}, "controllers.lqr.budget = 3: the front of 'lqr' in"),
        ({"from_tune": str(folder), "budget": -1.0}, "controllers.lqr.budget: expected the effort budget"),
        ({"from_tune": str(tmp_path / "none"), "budget": 2.0}, "controllers.lqr.from_tune: tuning results"),
    ]:
        with pytest.raises(ConfigError, match=re.escape(needle)):
            _campaign(tmp_path, controllers={"lqr": table})


@pytest.mark.parametrize(("value", "needle"), [
    ("nosuch", "campaign.design_vehicle: 'nosuch' is not a built-in vehicle"),
    (3, "campaign.design_vehicle: expected"),
])
def test_a_bad_design_vehicle_is_one_line_naming_the_field(tmp_path: Path, value: object, needle: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(needle)):
        _campaign(tmp_path, {"design_vehicle": value})


def test_the_readme_s_crazyflie_study_loads(tmp_path: Path) -> None:
    """examples/tune_crazyflie.toml is a valid tuning on the Crazyflie; examples/crazyflie_mismatch.toml, given a
    tuning folder with a point of each controller at its budget, flies the Crazyflie on rung 3 with an IMU."""
    import tomllib

    from quadctl.tuning.config import load_tuning

    examples = Path(__file__).resolve().parents[2] / "examples"
    tuning = load_tuning(examples / "tune_crazyflie.toml")
    assert tuning.settings.vehicle == "crazyflie" and tuning.settings.plant == "euler"
    raw = tomllib.loads((examples / "crazyflie_mismatch.toml").read_text(encoding="utf-8"))
    folder = tmp_path / "tune"
    folder.mkdir()
    names = raw["campaign"]["controllers"]
    (folder / "results.json").write_text(json.dumps({"fronts": {c: [{"budget": 0.05, "config": {}}] for c in names}}))
    (folder / "tuning.json").write_text(json.dumps({"tune": {"preset": "corrected", "vehicle": "crazyflie"}}))
    for c in names:
        raw["controllers"][c]["from_tune"] = str(folder)
    c = campaign_from_dict(raw, tmp_path, {"campaign": "0" * 64})
    assert c.vehicle.name == "crazyflie" and {s.name: s.plant for s in c.scenarios}["aero-imu"] == "aero"
    assert all(t["tuned_on"] == {"plant": "euler", "vehicle": "crazyflie"} for t in c.tuned.values())
    assert sum(s.disturbances.imu is not None for s in c.scenarios) == 2
