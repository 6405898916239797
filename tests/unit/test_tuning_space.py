"""The tunable parameters the controllers declare, and the unit cube the optimizer moves in."""

from __future__ import annotations

import dataclasses
import math

import pytest

from quadctl.config import ROLL_PITCH_YAW, Tune, dimensions_of
from quadctl.controllers import controller_class
from quadctl.controllers.registry import describe_controller
from quadctl.errors import ConfigError
from quadctl.tuning.space import search_space

BUILTINS = ("pid", "lqr", "fl", "smc", "mpc")
#: What the issue asks each built-in to declare (config fields).
DECLARED = {
    "pid": {"kp", "ki", "kd", "filter_coeff"},
    "lqr": {"q", "r"},
    "fl": {"d", "p"},
    "smc": {"k_d", "beta", "a"},
    "mpc": {"Q", "R"},
}


@pytest.mark.parametrize("name", BUILTINS)
def test_every_builtin_declares_its_gains(name: str) -> None:
    dims = dimensions_of(controller_class(name).Config)
    assert {d.field for d in dims} == DECLARED[name]
    for d in dims:
        d.tune.check(d.name)
        f = next(f for f in dataclasses.fields(controller_class(name).Config) if f.name == d.field)
        if isinstance(f.default, tuple):
            assert d.group is not None and max(d.group.indices) < len(f.default)


def test_per_axis_gains_are_tuned_roll_pitch_together_yaw_apart() -> None:
    names = [d.name for d in dimensions_of(controller_class("pid").Config)]
    assert names == ["kp.roll_pitch", "kp.yaw", "ki.roll_pitch", "ki.yaw", "kd.roll_pitch", "kd.yaw", "filter_coeff"]
    space = search_space("pid", controller_class("pid").Config)
    base = {"kp": [1.0, 1.0, 1.0], "ki": [0.1] * 3, "kd": [0.1] * 3, "filter_coeff": 50.0}
    v = space.values([1.0, 0.0, 0.5, 0.5, 0.5, 0.5, 0.5], base)
    assert v["kp"][0] == v["kp"][1] == pytest.approx(50.0) and v["kp"][2] == pytest.approx(1e-3)
    assert base["kp"] == [1.0, 1.0, 1.0]  # the base is not changed


@pytest.mark.parametrize("scale", ["linear", "log"])
def test_cube_coordinates_round_trip(scale: str) -> None:
    t = Tune(0.5, 200.0, scale)
    for z in (0.0, 0.25, 0.5, 1.0):
        assert t.coordinate(t.value(z)) == pytest.approx(z, abs=1e-12)
    assert t.value(-1.0) == t.value(0.0) == pytest.approx(0.5) and t.value(2.0) == pytest.approx(200.0)
    if scale == "log":
        assert t.value(0.5) == pytest.approx(math.sqrt(0.5 * 200.0))


def test_a_negative_gain_is_tuned_by_its_magnitude() -> None:
    space = search_space("fl", controller_class("fl").Config, ["d"])
    v = space.values([0.0, 1.0], {"d": [-120.0, -120.0, -50.0], "p": [38.0, 38.0, 20.0]})
    assert v["d"] == pytest.approx([-1.0, -1.0, -2000.0])
    assert space.encode(v) == pytest.approx([0.0, 1.0])
    card = describe_controller("fl")["tunable"]
    assert card[0]["low"] == -2000.0 and card[0]["high"] == -1.0


def test_encode_of_the_defaults_is_inside_the_cube() -> None:
    for name in BUILTINS:
        cls = controller_class(name).Config
        space = search_space(name, cls)
        z = space.encode({f.name: f.default for f in dataclasses.fields(cls)})
        assert all(0.0 <= v <= 1.0 for v in z), name


@pytest.mark.parametrize(
    ("names", "bounds", "needle"),
    [
        (["kq"], None, "unknown tunable parameter 'kq'"),
        (None, {"kp.pitch": [0.1, 1.0]}, "unknown tunable parameter 'kp.pitch'"),
        (None, {"kp": [2.0, 1.0]}, "x.bounds.kp: bounds [2, 1] are reversed"),
        (None, {"kp.yaw": [0.0, 1.0]}, "x.bounds.kp.yaw: a log-scale bound must be > 0"),
        (None, {"kp": [1.0]}, "x.bounds.kp: expected [low, high]"),
        (None, {"kp": ["a", 1.0]}, "x.bounds.kp: expected [low, high]"),
    ],
)
def test_bad_space_is_refused_naming_the_field(names: list[str] | None, bounds: dict | None, needle: str) -> None:
    with pytest.raises(ConfigError, match=None) as err:
        search_space("pid", controller_class("pid").Config, names, bounds, where="x")
    assert needle in str(err.value)


def test_a_bound_override_keeps_the_groups() -> None:
    space = search_space("pid", controller_class("pid").Config, ["kp"], {"kp.yaw": [0.1, 0.2]})
    assert space.names == ["kp.roll_pitch", "kp.yaw"]
    assert space.dimensions[1].tune.low == 0.1 and space.dimensions[0].tune.groups == ROLL_PITCH_YAW


def test_controllers_json_lists_the_tunable_parameters() -> None:
    card = describe_controller("smc")
    assert [t["name"] for t in card["tunable"]] == ["k_d.roll_pitch", "k_d.yaw", "beta.roll_pitch", "beta.yaw", "a"]
    assert describe_controller("policy")["tunable"] == []
