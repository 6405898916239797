"""The margins file without flights: the documented example is the shipped one and loads; each axis kind changes
its part of the base scenario and nothing else; sample k keeps its draws across levels, axes and controllers;
the grids; gains from a tuning's front point."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from quadctl.errors import ConfigError
from quadctl.margins.config import load_margins, margins_from_dict
from quadctl.wind import ConstantWind

ROOT = Path(__file__).resolve().parents[2]

BASE = {
    "margins": {"name": "t", "controllers": ["lqr", "smc"], "duration": 1.0, "dt": 0.005, "seed": 4},
    "base": {"uncertainty": {"Ix": {"dist": "uniform", "low": 0.9, "high": 1.1, "relative": True}},
             "motors": {"tau": 0.01}},
}


def _margins(*axes: dict, **extra: object):  # noqa: ANN202
    return margins_from_dict({**BASE, "axis": list(axes), **extra})


def test_the_documented_example_is_the_shipped_file_and_loads() -> None:
    doc = (ROOT / "docs" / "margins.md").read_text(encoding="utf-8")
    example = (ROOT / "examples" / "margins.toml").read_text(encoding="utf-8")
    blocks = re.findall(r"```toml\n(.*?)```", doc, re.S)
    assert example in blocks
    m = load_margins(ROOT / "examples" / "margins.toml")
    assert m.controllers == ("lqr", "smc") and [a.name for a in m.axes] == ["wind_speed", "delay", "roll-torque"]
    delay = m.axes[1]
    assert (delay.steps, delay.stop, delay.quantum) == (20, 1, 0.005) and delay.value(7) == pytest.approx(0.035)
    wind = m.axes[0]
    assert wind.steps == 64 and wind.width == pytest.approx(100.0 / 64) and wind.width <= 2.0


#: The kinds whose intensity any base scenario takes (the others: tests/unit/test_margins_axes.py).
PLAIN_KINDS = ("wind_speed", "payload", "inertia_scale", "mass_scale", "delay", "motor_tau", "rotor_loss", "torque")


@pytest.mark.parametrize("kind", PLAIN_KINDS)
def test_each_axis_changes_its_part_of_the_base_scenario(kind: str) -> None:
    """At intensity x the axis's field takes x (or x times its base), the rest of the scenario and plant stays."""
    extra = {"rotor_loss": {"rotor": 3, "start": 0.2}, "torque": {"direction": [0.0, 3.0, 4.0], "start": 0.1},
             "wind_speed": {"direction": [0.0, 2.0, 0.0]}, "payload": {"start": 0.3}}.get(kind, {})
    high = {"rotor_loss": 1.0, "delay": 0.05}.get(kind, 4.0)
    m = _margins({"kind": kind, "range": [0.0 if kind not in ("inertia_scale", "mass_scale") else 0.5, high],
                  **extra})
    axis = m.axes[0]
    j = axis.steps // 2
    x = axis.value(j)
    base = m.spec("lqr", axis, 0, 1)  # the low end
    spec = m.spec("lqr", axis, j, 1)
    d, p = spec.disturbances, spec.plant
    assert spec.seed == base.seed == m.spec("smc", axis, j, 1).seed
    if kind == "wind_speed":
        assert d.wind == ConstantWind(velocity=(0.0, x, 0.0))
    elif kind == "payload":
        assert (d.payload.mass, d.payload.time) == (pytest.approx(x * m.campaign.design.mass), 0.3)
    elif kind == "inertia_scale":
        assert (p.Ix, p.Iy, p.Iz) == pytest.approx((base.plant.Ix / 0.5 * x, base.plant.Iy / 0.5 * x,
                                                    base.plant.Iz / 0.5 * x))
    elif kind == "mass_scale":
        assert p.mass == pytest.approx(base.plant.mass / 0.5 * x)
    elif kind == "delay":
        assert d.delay == pytest.approx(x) and d.delay_steps(0.005) == round(x / 0.005)
    elif kind == "motor_tau":
        assert d.motors.tau == x
    elif kind == "rotor_loss":
        assert (d.motors.failed_rotor, d.motors.effectiveness, d.motors.failure_time) == (3, pytest.approx(1 - x), 0.2)
        assert d.motors.tau == 0.01  # the base's rotors otherwise kept
    else:
        assert d.torque.amplitude == pytest.approx((0.0, 0.6 * x, 0.8 * x)) and d.torque.start == 0.1
    if kind not in ("inertia_scale", "mass_scale"):
        assert p == base.plant
    if kind not in ("motor_tau", "rotor_loss"):
        assert d.motors.tau == 0.01


def test_a_sample_keeps_its_draws_across_levels_axes_and_controllers() -> None:
    """Common random numbers: sample k's seed and sampled plant are the same at every level, on every axis and for
    every controller; samples differ from each other."""
    m = _margins({"kind": "torque", "range": [0.0, 2.0]}, {"kind": "delay", "range": [0.0, 0.05]})
    torque, delay = m.axes
    specs = [m.spec(c, a, j, 3) for c in ("lqr", "smc") for a in (torque, delay) for j in (0, 5)]
    assert len({s.seed for s in specs}) == 1 and len({s.plant.Ix for s in specs}) == 1
    assert len({s.run_id for s in specs}) == len(specs)
    assert m.spec("lqr", torque, 0, 4).seed != specs[0].seed


def test_grids_and_identity() -> None:
    m = _margins({"kind": "torque", "range": [1.0, 2.5], "tolerance": 0.02}, {"kind": "delay", "range": [0.0, 0.1],
                                                                                "tolerance": 0.012})
    torque, delay = m.axes
    assert torque.steps == 128 and torque.width == pytest.approx(1.5 / 128) and torque.width <= 0.02
    assert (delay.steps, delay.stop) == (20, 2) and delay.width == pytest.approx(0.01)
    other = _margins({"kind": "torque", "range": [1.0, 2.5], "tolerance": 0.02}, {"kind": "delay", "range": [0.0, 0.1],
                                                                                    "tolerance": 0.011})
    assert m.identity() != other.identity()
    assert json.loads(json.dumps(m.identity())) == json.loads(json.dumps(m.identity()))


def _tuning(folder: Path, preset: str = "corrected", outer: bool = False) -> Path:
    config = {"q": [5.0, 5.0, 5.0, 1.0, 1.0, 1.0]}
    if outer:
        config["outer_loop"] = {"kp": [1.0, 1.0, 1.0]}
    folder.mkdir()
    (folder / "results.json").write_text(json.dumps({"fronts": {"lqr": [
        {"budget": 1.0, "config": None}, {"budget": 2.0, "config": config}]}}), encoding="utf-8")
    (folder / "tuning.json").write_text(json.dumps({"tune": {"preset": preset}}), encoding="utf-8")
    return folder


def test_gains_from_a_tunings_front_point(tmp_path: Path) -> None:
    """from_tune + budget: the front point's gains, the table's other keys on top, recorded in the identity; a
    missing budget, a budget without a kept candidate, another preset are refused naming the field
    (outer-loop gains: tests/unit/test_margins_axes.py)."""
    folder = _tuning(tmp_path / "tune")
    axis = {"kind": "torque", "range": [0.0, 2.0]}
    m = _margins(axis, controllers={"lqr": {"from_tune": str(folder), "budget": 2.0, "r": [2.0, 2.0, 2.0]}})
    gains = m.campaign.controllers["lqr"]
    assert gains["q"] == [5.0, 5.0, 5.0, 1.0, 1.0, 1.0] and gains["r"] == [2.0, 2.0, 2.0]
    assert m.identity()["tuned"]["lqr"]["budget"] == 2.0 and len(m.identity()["tuned"]["lqr"]["sha256"]) == 64
    for table, needle in [
        ({"from_tune": str(folder), "budget": 3.0}, "controllers.lqr.budget = 3: the front of 'lqr' in"),
        ({"from_tune": str(folder), "budget": 1.0}, "controllers.lqr.budget = 1: no candidate of 'lqr' kept"),
        ({"from_tune": str(folder)}, "controllers.lqr.budget: expected the effort budget"),
        ({"from_tune": str(tmp_path / "none"), "budget": 2.0}, "controllers.lqr.from_tune: tuning results"),
    ]:
        with pytest.raises(ConfigError, match=re.escape(needle)):
            _margins(axis, controllers={"lqr": table})
    with pytest.raises(ConfigError, match="was tuned on the 'printed' preset"):
        _margins(axis, controllers={"lqr": {"from_tune": str(_tuning(tmp_path / "p", "printed")), "budget": 2.0}})
    outer = _margins(axis, controllers={"lqr": {"from_tune": str(_tuning(tmp_path / "o", outer=True)),
                                                "budget": 2.0}})  # a tracking tuning's point: its own outer loop
    assert outer.outer_loops["lqr"].kp == (1.0, 1.0, 1.0) and "outer_loop" not in outer.campaign.controllers["lqr"]


def test_a_flight_succeeds_only_ok_converged_and_within_its_thresholds() -> None:
    """The status first (its cause), then the solver (a flight whose MPC did not converge at some call flew
    commands that were not the law's: a failure, named), then each [success] bound, inclusive."""
    m = _margins({"kind": "wind_speed", "range": [0.0, 10.0]}, success={"position_error_max": 1.5})
    ok = {"status": "ok", "cause": "", "unconverged_solves": 0, "position_error_max": 1.5}
    assert m.succeeded(ok) == (True, "")
    assert m.succeeded({**ok, "status": "failed", "cause": "tilt_envelope"}) == (False, "tilt_envelope")
    assert m.succeeded({**ok, "unconverged_solves": 3}) == (False, "unconverged_solves")
    assert m.succeeded({**ok, "position_error_max": 1.5000001}) == (False, "position_error_max > 1.5")
    assert m.succeeded({**ok, "position_error_max": float("nan")}) == (False, "position_error_max > 1.5")


def test_margins_fly_the_plant_ladders_rung_and_a_default_study_keeps_its_identity() -> None:
    """margins.plant reaches every flight's spec; the paper's model leaves the identity as it was (no plant
    key: old folders resume); a torque axis on rung 3, where no external moment is modelled, is one line."""
    axis = {"kind": "wind_speed", "range": [0.0, 10.0]}
    base = {**BASE, "base": {**BASE["base"], "wind": {"type": "constant", "velocity": [1.0, 0.0, 0.0]}}}
    plain = margins_from_dict({**base, "axis": [axis]})
    rigid = margins_from_dict({**base, "margins": {**BASE["margins"], "plant": "rigid_body"}, "axis": [axis]})
    assert "plant" not in plain.identity()["margins"] and rigid.identity()["margins"]["plant"] == "rigid_body"
    a = rigid.axes[0]
    assert rigid.spec("lqr", a, a.steps, 0).plant_model.kind == "rigid_body"
    assert plain.spec("lqr", plain.axes[0], 0, 0).plant_model.kind == "euler"
    with pytest.raises(ConfigError, match=re.escape("axis 'torque': an external moment is not modelled on "
                                                    "margins.plant = 'aero'")):
        margins_from_dict({**BASE, "margins": {**BASE["margins"], "plant": "aero"},
                           "axis": [{"kind": "torque", "range": [0.0, 2.0]}]})
