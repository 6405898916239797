"""Vehicle parameters: the built-ins against Table 1, the TOML loader's validation,
and input saturation."""

from __future__ import annotations

import math
import typing
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from quadctl.errors import ConfigError, QuadctlError
from quadctl.params import (
    INPUT_NAMES,
    VEHICLE_FIELDS,
    ModelParams,
    PhysicalParams,
    Vehicle,
    builtin_vehicle,
    builtin_vehicles,
    load_vehicle,
    resolve_vehicle,
    vehicle_from_dict,
)
from quadctl.saturation import is_saturated, saturate

FIELD_NAMES = [f.name for f in VEHICLE_FIELDS]


def toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, float) and math.isnan(v):
        return "nan"
    return repr(v)


def write_vehicle(path: Path, vehicle: dict[str, object], saturation: dict[str, object] | None = None,
                  extra: str = "") -> Path:
    """Write a vehicle TOML file (a tiny writer: tomllib only reads)."""
    lines = ["[vehicle]"] + [f"{k} = {toml_value(v)}" for k, v in vehicle.items()]
    if saturation is not None:
        lines += ["", "[saturation]"] + [
            f"{k} = " + ("{ " + ", ".join(f"{a} = {toml_value(b)}" for a, b in v.items()) + " }"
                         if isinstance(v, dict) else toml_value(v))
            for k, v in saturation.items()
        ]
    path.write_text("\n".join(lines) + "\n" + extra, encoding="utf-8")
    return path


def full_dict(table1: dict[str, float]) -> tuple[dict[str, object], dict[str, object]]:
    veh: dict[str, object] = {"name": "test-quad", **table1}
    sat: dict[str, object] = {"U1": [0.0, 17.0], "U2": [-9.0, 9.0], "U3": [-9.0, 9.0], "U4": [-1.2, 1.2]}
    return veh, sat


# --- built-in vehicles vs Table 1 ------------------------------------------------------


def test_builtin_vehicles_listed() -> None:
    assert {"rinaldi2023", "rinaldi2023-table1"} <= set(builtin_vehicles())


@pytest.mark.parametrize("name", ["rinaldi2023", "rinaldi2023-table1"])
def test_builtin_physical_parameters_are_table1(name: str, table1: dict[str, float]) -> None:
    v = builtin_vehicle(name)
    assert v.name == name
    for field, value in table1.items():
        assert getattr(v, field) == pytest.approx(value, rel=1e-15), field


def test_default_saturation_is_the_text(vehicle: Vehicle, table1: dict[str, float]) -> None:
    """Section 2.2: |U1| <= 3 m g with U1 >= 0, |U2|, |U3| <= 1.5 m g, |U4| <= m g L."""
    mg = table1["mass"] * table1["gravity"]
    lo, hi = vehicle.saturation.arrays()
    np.testing.assert_allclose(hi, [3 * mg, 1.5 * mg, 1.5 * mg, mg * table1["arm_length"]], rtol=1e-12)
    np.testing.assert_allclose(lo, [0.0, -1.5 * mg, -1.5 * mg, -mg * table1["arm_length"]], rtol=1e-12)
    assert vehicle.hover_thrust == pytest.approx(mg, rel=1e-15)
    assert lo[0] < vehicle.hover_thrust < hi[0]


def test_table1_saturation_as_printed() -> None:
    v = builtin_vehicle("rinaldi2023-table1")
    assert v.saturation.lower == (-17.0, -9.0, -9.0, -1.2)
    assert v.saturation.upper == (17.0, 9.0, 9.0, 1.2)


def test_default_vehicle(vehicle: Vehicle) -> None:
    assert vehicle == builtin_vehicle("rinaldi2023")
    assert resolve_vehicle(None) == vehicle
    assert resolve_vehicle("rinaldi2023") == vehicle
    assert resolve_vehicle(vehicle) is vehicle


def test_model_params_fields_by_name(vehicle: Vehicle) -> None:
    prm = vehicle.model_params()
    assert isinstance(prm, ModelParams)
    for name in FIELD_NAMES:
        assert getattr(prm, name) == getattr(vehicle, name)
    assert prm.gyro_q_sign == 1.0
    assert vehicle.model_params("printed").gyro_q_sign == -1.0


def test_parameter_records_are_the_declared_fields() -> None:
    """The kernels' records are written out as classes (for type checkers); they must list the declared
    vehicle fields, by name and in order, all floats, and ModelParams the two gyroscopic signs and the layout
    code after them."""
    assert PhysicalParams._fields == tuple(FIELD_NAMES)
    assert ModelParams._fields == (*FIELD_NAMES, "gyro_p_sign", "gyro_q_sign", "layout")
    for record in (PhysicalParams, ModelParams):
        assert set(typing.get_type_hints(record).values()) == {float}


def test_model_params_unknown_gyro_reading(vehicle: Vehicle) -> None:
    with pytest.raises(ConfigError, match="gyro"):
        vehicle.model_params(gyro="opposite")


def test_unknown_builtin() -> None:
    with pytest.raises(ConfigError, match="no-such-quad"):
        builtin_vehicle("no-such-quad")
    with pytest.raises(ConfigError, match="no-such-quad"):
        resolve_vehicle("no-such-quad")


# --- loading TOML files ---------------------------------------------------------------


def test_full_file_loads(tmp_path: Path, table1: dict[str, float]) -> None:
    veh, sat = full_dict(table1)
    v = load_vehicle(write_vehicle(tmp_path / "q.toml", veh, sat))
    assert v.name == "test-quad"
    for field, value in table1.items():
        assert getattr(v, field) == value
    assert v.saturation.upper == (17.0, 9.0, 9.0, 1.2)
    assert resolve_vehicle(tmp_path / "q.toml") == v
    assert resolve_vehicle(str(tmp_path / "q.toml")) == v


def test_round_trip_through_file(tmp_path: Path, vehicle: Vehicle) -> None:
    raw = vehicle.to_dict()
    path = write_vehicle(tmp_path / "rt.toml", raw["vehicle"], raw["saturation"])
    assert load_vehicle(path) == vehicle


def test_integer_values_accepted(tmp_path: Path, table1: dict[str, float]) -> None:
    veh, sat = full_dict(table1)
    veh["mass"] = 1
    sat["U1"] = [0, 20]
    v = load_vehicle(write_vehicle(tmp_path / "q.toml", veh, sat))
    assert v.mass == 1.0 and isinstance(v.mass, float)
    assert v.saturation.upper[0] == 20.0


@pytest.mark.parametrize(
    "field, value, fragment",
    [
        ("mass", -0.6, "vehicle.mass"),
        ("mass", 0.0, "vehicle.mass"),
        ("Ix", -1e-3, "vehicle.Ix"),
        ("arm_length", 0.0, "vehicle.arm_length"),
        ("lin_drag", -0.1, "vehicle.lin_drag"),
        ("mass", "heavy", "vehicle.mass"),
        ("thrust_coeff", "3.6e-6", "vehicle.thrust_coeff"),
        ("gravity", True, "vehicle.gravity"),
        ("mass", float("nan"), "vehicle.mass"),
        ("Iz", float("nan"), "vehicle.Iz"),
        ("mass", [0.6], "vehicle.mass"),
    ],
    ids=["negative-mass", "zero-mass", "negative-Ix", "zero-arm", "negative-drag", "string-mass",
         "string-number", "bool", "nan-mass", "nan-Iz", "list-mass"],
)
def test_bad_value_names_the_field(tmp_path: Path, table1: dict[str, float], field: str, value: object,
                                   fragment: str) -> None:
    veh, sat = full_dict(table1)
    veh[field] = value
    path = write_vehicle(tmp_path / "bad.toml", veh, sat)
    with pytest.raises(ConfigError, match=fragment) as exc:
        load_vehicle(path)
    assert str(path) in str(exc.value)


@pytest.mark.parametrize("value", ["inf", "-inf"])
def test_infinite_value_rejected(tmp_path: Path, table1: dict[str, float], value: str) -> None:
    veh, sat = full_dict(table1)
    path = write_vehicle(tmp_path / "inf.toml", veh, sat)
    path.write_text(path.read_text().replace("mass = 0.6", f"mass = {value}"))
    with pytest.raises(ConfigError, match="vehicle.mass"):
        load_vehicle(path)


@pytest.mark.parametrize("field", ["rot_drag", "lin_drag", "rotor_inertia"])
def test_zero_allowed_where_declared(tmp_path: Path, table1: dict[str, float], field: str) -> None:
    veh, sat = full_dict(table1)
    veh[field] = 0.0
    assert getattr(load_vehicle(write_vehicle(tmp_path / "z.toml", veh, sat)), field) == 0.0


@pytest.mark.parametrize("field", FIELD_NAMES)
def test_missing_field_names_it(tmp_path: Path, table1: dict[str, float], field: str) -> None:
    veh, sat = full_dict(table1)
    del veh[field]
    with pytest.raises(ConfigError, match=rf"vehicle\.{field}\b.*missing"):
        load_vehicle(write_vehicle(tmp_path / "missing.toml", veh, sat))


@pytest.mark.parametrize("name", INPUT_NAMES)
def test_missing_saturation_names_it(tmp_path: Path, table1: dict[str, float], name: str) -> None:
    veh, sat = full_dict(table1)
    del sat[name]
    with pytest.raises(ConfigError, match=rf"saturation\.{name}.*missing"):
        load_vehicle(write_vehicle(tmp_path / "missing.toml", veh, sat))


def test_unknown_vehicle_key(tmp_path: Path, table1: dict[str, float]) -> None:
    veh, sat = full_dict(table1)
    veh["masss"] = 0.6
    with pytest.raises(ConfigError, match=r"vehicle\.masss"):
        load_vehicle(write_vehicle(tmp_path / "typo.toml", veh, sat))


def test_unknown_saturation_key(tmp_path: Path, table1: dict[str, float]) -> None:
    veh, sat = full_dict(table1)
    sat["U5"] = [0.0, 1.0]
    with pytest.raises(ConfigError, match=r"saturation\.U5"):
        load_vehicle(write_vehicle(tmp_path / "typo.toml", veh, sat))


def test_unknown_table(tmp_path: Path, table1: dict[str, float]) -> None:
    veh, sat = full_dict(table1)
    with pytest.raises(ConfigError, match="controller"):
        load_vehicle(write_vehicle(tmp_path / "t.toml", veh, sat, extra="\n[controller]\nkp = 1.0\n"))


@pytest.mark.parametrize(
    "bounds", [[5.0, 5.0], [5.0, 1.0], [0.0, -17.0]], ids=["equal", "reversed", "negative"]
)
@pytest.mark.parametrize("name", INPUT_NAMES)
def test_lower_bound_not_below_upper(tmp_path: Path, table1: dict[str, float], name: str,
                                     bounds: list[float]) -> None:
    veh, sat = full_dict(table1)
    sat[name] = bounds
    with pytest.raises(ConfigError, match=rf"saturation\.{name}.*lower bound"):
        load_vehicle(write_vehicle(tmp_path / "b.toml", veh, sat))


@pytest.mark.parametrize("pair", [[1.0], [0.0, 1.0, 2.0], "0..17", 17.0, [0.0, "17"], [0.0, float("nan")]],
                         ids=["one", "three", "string", "scalar", "string-bound", "nan-bound"])
def test_malformed_bounds(tmp_path: Path, table1: dict[str, float], pair: object) -> None:
    veh, sat = full_dict(table1)
    sat["U1"] = pair
    with pytest.raises(ConfigError, match=r"saturation\.U1"):
        load_vehicle(write_vehicle(tmp_path / "b.toml", veh, sat))


def test_not_toml_and_missing_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle\nmass = ", encoding="utf-8")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_vehicle(bad)
    with pytest.raises(ConfigError, match="absent.toml: no such file"):
        load_vehicle(tmp_path / "absent.toml")


def test_config_error_is_a_quadctl_error_and_value_error() -> None:
    assert issubclass(ConfigError, QuadctlError) and issubclass(ConfigError, ValueError)


# --- base = "..." overrides -----------------------------------------------------------


def test_base_override(tmp_path: Path, vehicle: Vehicle, table1: dict[str, float]) -> None:
    """A restated bound is absolute (N) unless the file says otherwise; the base's weight-scaled bounds
    that are not restated follow the new mass (the text's 1.5 m g and m g L)."""
    veh = {"name": "heavy", "base": "rinaldi2023", "mass": 0.75, "Iz": 0.012}
    path = write_vehicle(tmp_path / "heavy.toml", veh, {"U1": [0.0, 22.0]})
    v = load_vehicle(path)
    assert v.name == "heavy"
    assert v.mass == 0.75 and v.Iz == 0.012
    assert v.saturation.lower[0] == 0.0 and v.saturation.upper[0] == 22.0
    for field in FIELD_NAMES:
        if field not in ("mass", "Iz"):
            assert getattr(v, field) == getattr(vehicle, field), field
    weight = 0.75 * table1["gravity"]
    assert v.saturation.upper[1:] == pytest.approx(
        (1.5 * weight, 1.5 * weight, weight * table1["arm_length"]), rel=1e-15)
    assert v.saturation.lower[1:] == pytest.approx(tuple(-b for b in v.saturation.upper[1:]), rel=1e-15)
    assert [v.saturation.scale_of(i) for i in range(4)] == ["absolute", "weight", "weight", "weight"]
    raw = v.to_dict()
    assert load_vehicle(write_vehicle(tmp_path / "rt.toml", raw["vehicle"], raw["saturation"])) == v  # mixed scales


def test_weight_scaled_bounds_follow_mass_gravity_and_arm(vehicle: Vehicle) -> None:
    v = vehicle.with_values(mass=1.2, gravity=9.0, arm_length=0.3)
    assert v.saturation.upper == pytest.approx((3 * 1.2 * 9.0, 1.5 * 1.2 * 9.0, 1.5 * 1.2 * 9.0, 1.2 * 9.0 * 0.3))


def test_base_override_is_validated(tmp_path: Path) -> None:
    path = write_vehicle(tmp_path / "neg.toml", {"base": "rinaldi2023", "mass": -1.0})
    with pytest.raises(ConfigError, match="vehicle.mass"):
        load_vehicle(path)
    path = write_vehicle(tmp_path / "typo.toml", {"base": "rinaldi2023", "mas": 1.0})
    with pytest.raises(ConfigError, match="vehicle.mas"):
        load_vehicle(path)


def test_base_of_a_base(tmp_path: Path) -> None:
    """rinaldi2023-table1 itself has base = rinaldi2023; a file on top of it keeps its bounds."""
    veh = {"name": "t", "base": "rinaldi2023-table1", "mass": 0.7}
    v = load_vehicle(write_vehicle(tmp_path / "t.toml", veh))
    assert v.mass == 0.7
    assert v.saturation.lower == (-17.0, -9.0, -9.0, -1.2)


def test_unknown_base(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="nope"):
        load_vehicle(write_vehicle(tmp_path / "b.toml", {"base": "nope", "mass": 1.0}))
    with pytest.raises(ConfigError, match="base"):
        load_vehicle(write_vehicle(tmp_path / "b.toml", {"base": 3, "mass": 1.0}))


def test_with_values(vehicle: Vehicle) -> None:
    v = vehicle.with_values(rot_drag=0, lin_drag=0)
    assert v.rot_drag == 0.0 and v.lin_drag == 0.0
    assert v.mass == vehicle.mass and v.saturation == vehicle.saturation
    v2 = vehicle.with_values(saturation={"U1": [0.0, 30.0]})
    assert v2.saturation.upper[0] == 30.0 and v2.saturation.upper[1:] == vehicle.saturation.upper[1:]
    with pytest.raises(ConfigError, match="vehicle.mass"):
        vehicle.with_values(mass=-1.0)
    with pytest.raises(ConfigError, match="vehicle.bogus"):
        vehicle.with_values(bogus=1.0)


@pytest.mark.parametrize("table", ["vehicle", "saturation"])
@pytest.mark.parametrize("value", [3, "abc", [1, 2]], ids=["int", "str", "list"])
def test_non_table_section_is_config_error(table: str, value: object) -> None:
    """A [vehicle] or [saturation] that is not a table is a ConfigError, not a TypeError."""
    raw: dict[str, object] = {"vehicle": {"base": "rinaldi2023"}}
    raw[table] = value
    with pytest.raises(ConfigError, match=table):
        vehicle_from_dict(raw, source="x.toml")


# --- saturation ------------------------------------------------------------------------


@given(u=arrays(np.float64, 4, elements=st.floats(-100.0, 100.0)))
def test_saturate_clips_to_bounds(vehicle: Vehicle, u: np.ndarray) -> None:
    lo, hi = vehicle.saturation.arrays()
    s = saturate(u, lo, hi)
    for i in range(4):
        expected = lo[i] if u[i] < lo[i] else hi[i] if u[i] > hi[i] else u[i]
        assert s[i] == expected
    assert np.all((lo <= s) & (s <= hi))
    np.testing.assert_array_equal(saturate(s, lo, hi), s)  # idempotent
    np.testing.assert_array_equal(is_saturated(u, lo, hi), (u <= lo) | (u >= hi))


def test_saturate_examples() -> None:
    v = builtin_vehicle("rinaldi2023-table1")
    lo, hi = v.saturation.arrays()
    u = np.array([-20.0, 9.5, -3.0, 1.2])
    np.testing.assert_array_equal(saturate(u, lo, hi), [-17.0, 9.0, -3.0, 1.2])
    np.testing.assert_array_equal(is_saturated(u, lo, hi), [True, True, False, True])
    lo_d, hi_d = builtin_vehicle().saturation.arrays()
    assert saturate(np.array([-5.0, 0, 0, 0]), lo_d, hi_d)[0] == 0.0  # rotors do not push downwards


def test_saturate_batched(vehicle: Vehicle) -> None:
    lo, hi = vehicle.saturation.arrays()
    rng = np.random.default_rng(0)
    u = rng.uniform(-30, 30, (10, 4))
    s = saturate(u, lo, hi)
    np.testing.assert_array_equal(s, np.clip(u, lo, hi))


def test_derived_vehicle_is_named_by_its_file(tmp_path) -> None:  # noqa: ANN001
    path = tmp_path / "heavier.toml"
    path.write_text('[vehicle]\nbase = "rinaldi2023"\nmass = 0.75\n')
    v = load_vehicle(path)
    assert v.name == "heavier" and v.mass == 0.75
