"""The margins axes that need something of the base scenario (a gust, a Dryden model, a sensor noise), the gain
axis (its plant flies as the nominal one fed x u), the parameter axis, and the outer loop of a tracking
tuning's front point: what each puts into the flights' specs, and the bad files refused."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from quadctl.config import to_dict
from quadctl.errors import ConfigError
from quadctl.margins.config import margins_from_dict
from quadctl.model import derivatives_held, hold
from quadctl.outer_loop import OuterLoopConfig
from quadctl.wind import DiscreteGust, DrydenLowAltitude, DrydenTurbulence

SETTINGS = {"name": "t", "controllers": ["lqr", "smc"], "duration": 1.0, "dt": 0.005, "seed": 4}
UNCERTAIN = {"Ix": {"dist": "uniform", "low": 0.9, "high": 1.1, "relative": True}}


def _margins(base: dict[str, Any], *axes: dict[str, Any], **extra: Any):  # noqa: ANN202, ANN401
    return margins_from_dict({"margins": {**SETTINGS, **extra.pop("settings", {})}, "base": base,
                              "axis": list(axes), **extra})


def _ends(m: Any, controller: str = "lqr", sample: int = 1):  # noqa: ANN202, ANN401
    axis = m.axes[0]
    j = axis.steps // 2
    return axis, axis.value(j), m.spec(controller, axis, 0, sample), m.spec(controller, axis, j, sample)


def test_gust_amplitude_sets_the_gusts_amplitude_along_direction() -> None:
    gust = {"type": "gust", "start_time": 0.2, "duration": 0.3, "ramp_down": True, "mean_wind": [1.0, 0.0, 0.0]}
    m = _margins({"wind": gust, "uncertainty": UNCERTAIN}, {"kind": "gust_amplitude", "range": [0.0, 8.0],
                                                            "direction": [0.0, 3.0, 4.0]})
    axis, x, low, spec = _ends(m)
    wind = spec.disturbances.wind
    assert isinstance(wind, DiscreteGust) and axis.unit == "m/s"
    assert wind.amplitude == pytest.approx((0.0, 0.6 * x, 0.8 * x))
    assert (wind.start_time, wind.duration, wind.ramp_down, wind.mean_wind) == (0.2, 0.3, True, (1.0, 0.0, 0.0))
    t = np.linspace(0.0, 1.0, 201)  # what the flight's wind is: the mean plus x along the direction at the top
    assert np.max(wind.sample(t, np.random.default_rng(0))[:, 2]) == pytest.approx(0.8 * x)
    assert spec.plant == low.plant and spec.seed == low.seed
    with pytest.raises(ConfigError, match=re.escape("axis 'gust_amplitude': gust_amplitude raises the base's gust")):
        _margins({"wind": {"type": "dryden", "altitude": 10.0, "w20": 2.0}}, {"kind": "gust_amplitude",
                                                                              "range": [0.0, 8.0]})


def test_dryden_intensity_is_w20_at_the_bases_altitude() -> None:
    m = _margins({"wind": {"type": "dryden", "altitude": 30.0, "w20": 1.0, "mean_wind": [2.0, 0.0, 0.0]}},
                 {"kind": "dryden_intensity", "range": [0.0, 20.0]})
    _, x, _, spec = _ends(m)
    wind = spec.disturbances.wind
    expected = DrydenTurbulence.low_altitude(30.0, x, (2.0, 0.0, 0.0))
    assert isinstance(wind, DrydenTurbulence) and x == 10.0
    assert wind.sigma == pytest.approx(expected.sigma) and wind.scale_length == pytest.approx(expected.scale_length)
    assert wind.sigma == pytest.approx(DrydenLowAltitude(altitude=30.0, w20=10.0).sigma)
    assert wind.mean_wind == (2.0, 0.0, 0.0)
    with pytest.raises(ConfigError, match="dryden_intensity raises the W20 of the base's Dryden turbulence"):
        _margins({}, {"kind": "dryden_intensity", "range": [0.0, 20.0]})


def test_sensor_noise_scales_the_bases_standard_deviations() -> None:
    m = _margins({"sensor_noise": {"angles": 0.002, "rates": 0.01, "velocity": 0.05}},
                 {"kind": "sensor_noise", "range": [0.0, 8.0]})
    _, x, low, spec = _ends(m)
    n = spec.disturbances.sensor_noise
    assert (n.angles, n.rates, n.velocity) == pytest.approx((0.002 * x, 0.01 * x, 0.05 * x))
    assert not low.disturbances.sensor_noise.active  # x = 0: the noiseless flight
    with pytest.raises(ConfigError, match="sensor_noise scales the base's sensor noise, and .base. has none"):
        _margins({}, {"kind": "sensor_noise", "range": [0.0, 8.0]})


def test_the_gain_axis_flies_the_plant_fed_x_times_its_inputs() -> None:
    """At gain x the plant's every input acts x times as much, and nothing else changes: its derivatives under u
    are those of the level-1 plant under x u with the same rotor speeds (the gyroscopic term's), a base payload
    and torque act as before."""
    base = {"uncertainty": UNCERTAIN, "payload": {"mass": 0.1, "time": 0.5},
            "torque": {"amplitude": [0.2, 0.0, 0.05]}}
    m = _margins(base, {"kind": "gain", "range": [1.0, 9.0]})
    axis, x, low, spec = _ends(m)
    assert x == 5.0
    rng = np.random.default_rng(3)
    for _ in range(5):
        state = rng.normal(size=12) * 0.4
        u = np.array([6.0, 0.4, -0.3, 0.02]) * rng.uniform(0.5, 1.5, 4)
        wind = rng.normal(size=3)
        h = hold(u, spec.plant, *wind)
        h1 = hold(x * u, low.plant, *wind)._replace(omega_r=h.omega_r)  # rotors x as effective at the same speeds
        got, want = np.empty(12), np.empty(12)
        derivatives_held(state, h, spec.plant, got)
        derivatives_held(state, h1, low.plant, want)
        assert got == pytest.approx(want, rel=1e-12, abs=1e-12)
    d, d1 = spec.disturbances, low.disturbances
    assert (spec.plant.mass + d.payload.mass) * x == pytest.approx(low.plant.mass + d1.payload.mass)
    # the torque enters as M / L into U2 (quadctl.sim.stages.torque_params): x (M / x) / L, the base's M / L
    assert np.asarray(d.torque.amplitude) * x == pytest.approx(np.asarray(d1.torque.amplitude))
    assert (spec.plant.thrust_coeff, spec.plant.arm_length, spec.plant.gravity) == (
        low.plant.thrust_coeff, low.plant.arm_length, low.plant.gravity)
    assert low.plant == m.spec("lqr", m.axes[0], 0, 1).plant and d1 == m.base.disturbances
    with pytest.raises(ConfigError, match=re.escape("low = 0.5 is not a gain intensity; allowed >= 1")):
        _margins({}, {"kind": "gain", "range": [0.5, 9.0]})


def test_the_parameter_axis_sets_a_number_of_the_base_table() -> None:
    wind = {"type": "constant", "velocity": [0.0, 0.0, 0.0]}
    m = _margins({"payload": {"time": 0.5}, "uncertainty": UNCERTAIN, "wind": wind},
                 {"kind": "parameter", "parameter": "payload.mass", "unit": "kg", "range": [0.0, 0.4]},
                 {"kind": "parameter", "name": "wind-x", "parameter": "wind.velocity.0", "range": [0.0, 4.0]},
                 {"kind": "parameter", "name": "ix-spread", "parameter": "uncertainty.Ix.high", "range": [1.1, 1.5]})
    payload, mean, spread = m.axes
    assert (payload.unit, mean.unit) == ("kg", "-")
    j = payload.steps // 2
    spec = m.spec("lqr", payload, j, 2)
    assert spec.disturbances.payload.mass == pytest.approx(payload.value(j)) and spec.disturbances.payload.time == 0.5
    assert spec.plant == m.spec("lqr", payload, 0, 2).plant and spec.seed == m.spec("lqr", payload, 0, 2).seed
    assert m.spec("lqr", mean, mean.steps, 0).disturbances.wind.velocity == (4.0, 0.0, 0.0)
    wide = m.spec("lqr", spread, spread.steps, 0).plant.Ix
    assert wide != m.spec("lqr", spread, 0, 0).plant.Ix  # the draw follows the table
    for axis, needle in [
        ({"kind": "parameter", "range": [0.0, 1.0]}, "axis[0].parameter: missing"),
        ({"kind": "parameter", "parameter": "payload.bogus", "range": [0.0, 1.0]}, "unknown key"),
        ({"kind": "parameter", "parameter": "delay.x", "range": [0.0, 1.0], "unit": "s"}, "base.delay is a number"),
        ({"kind": "parameter", "parameter": "wind.velocity.0", "range": [0.0, 1.0]}, "base.wind.type: missing"),
        ({"kind": "parameter", "parameter": "sensor_noise.angles", "range": [-1.0, 1.0]}, "base.sensor_noise.angles"),
        ({"kind": "torque", "range": [0.0, 1.0], "unit": "s"}, "unknown key axis[0].unit for kind 'torque'"),
    ]:
        with pytest.raises(ConfigError, match=re.escape(needle)):
            _margins({"delay": 0.0}, axis)


def _tracking_tuning(folder: Path) -> tuple[Path, dict[str, Any]]:
    """A tracking tuning's results.json as quadctl tune writes it: the pid point with its outer_loop table (every
    field, to_dict of an OuterLoopConfig), the se3 point with its own position gains."""
    outer = to_dict(OuterLoopConfig(kp=(3.0, 3.0, 7.0), ki=(20.0, 20.0, 9.0), kd=(0.01, 0.01, 0.02)))
    pid = {"kp": [2.5, 2.5, 0.01], "ki": [0.01, 0.01, 3.0], "kd": [0.25, 0.25, 0.2], "outer_loop": outer}
    se3 = {"k_x": [12.0, 12.0, 15.0], "k_v": [3.5, 3.5, 1.4], "k_R": [2.4, 2.4, 0.13], "k_Omega": [0.07, 0.07, 0.017]}
    folder.mkdir()
    (folder / "results.json").write_text(json.dumps({"kind": "track", "fronts": {
        "pid": [{"budget": 2.0, "config": pid}], "se3": [{"budget": 2.0, "config": se3}]}}), encoding="utf-8")
    (folder / "tuning.json").write_text(json.dumps({"tune": {"preset": "corrected"}}), encoding="utf-8")
    return folder, outer


def test_a_tracking_tunings_point_flies_with_its_outer_loop(tmp_path: Path) -> None:
    """The pid point's outer_loop goes into its flights' specs (the table's keys on top), the other controllers
    keep the study's [outer_loop], se3's point (k_x, k_v in its own config) needs nothing; the identity carries
    it; an outer_loop for se3 is refused."""
    folder, outer = _tracking_tuning(tmp_path / "track")
    tuned = {"from_tune": str(folder), "budget": 2.0}
    m = _margins({}, {"kind": "torque", "range": [0.0, 2.0]},
                 settings={"controllers": ["pid", "lqr", "se3"]}, outer_loop={"kp": [1.5, 1.5, 2.0]},
                 controllers={"pid": {**tuned, "outer_loop": {"kd": [0.0, 0.0, 0.03]}}, "se3": tuned})
    axis = m.axes[0]
    pid, lqr, se3 = (m.spec(c, axis, 3, 0) for c in ("pid", "lqr", "se3"))
    want = OuterLoopConfig(**{**outer, "kd": (0.0, 0.0, 0.03)})
    assert pid.outer_loop == want and pid.controller_config["kp"] == [2.5, 2.5, 0.01]
    assert "outer_loop" not in pid.controller_config
    assert lqr.outer_loop == m.campaign.outer_loop and lqr.outer_loop.kp == (1.5, 1.5, 2.0)
    assert lqr.outer_loop != pid.outer_loop
    assert se3.controller_config["k_x"] == [12.0, 12.0, 15.0] and se3.outer_loop == m.campaign.outer_loop
    ident = m.identity()
    assert ident["outer_loops"]["pid"]["kd"] == [0.0, 0.0, 0.03] and set(ident["tuned"]) == {"pid", "se3"}
    other = _margins({}, {"kind": "torque", "range": [0.0, 2.0]}, settings={"controllers": ["pid", "lqr", "se3"]},
                     outer_loop={"kp": [1.5, 1.5, 2.0]}, controllers={"pid": tuned, "se3": tuned})
    assert other.identity() != ident and "outer_loops" not in _margins({}, {"kind": "torque",
                                                                            "range": [0.0, 2.0]}).identity()
    with pytest.raises(ConfigError, match=re.escape("controllers.se3.outer_loop: 'se3' flies its own position loop")):
        _margins({}, {"kind": "torque", "range": [0.0, 2.0]}, settings={"controllers": ["se3"]},
                 controllers={"se3": {**tuned, "outer_loop": {"kp": [1.0, 1.0, 1.0]}}})
    with pytest.raises(ConfigError, match=re.escape("controllers.pid.outer_loop.kp")):
        _margins({}, {"kind": "torque", "range": [0.0, 2.0]}, settings={"controllers": ["pid"]},
                 controllers={"pid": {"outer_loop": {"kp": [1.0, 1.0]}}})
    assert dataclasses.replace(pid, outer_loop=m.campaign.outer_loop) != pid
