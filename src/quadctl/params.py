"""Vehicle parameters (Table 1 of the paper) and their TOML files.

A vehicle is its physical parameters plus its input saturation bounds. Every
field is declared once in :data:`VEHICLE_FIELDS` and :data:`SATURATION_FIELDS`
with its unit, allowed range and meaning; the loader checks each value against
that declaration and names the field in any error.

A vehicle file looks like::

    [vehicle]
    name = "my-quad"
    base = "rinaldi2023"   # optional: start from a built-in, override below
    mass = 0.75

    [saturation]           # [lower, upper] bound of each input
    U1 = [0.0, 20.0]

Without ``base`` every field must be given. Built-in vehicles live in
``quadctl/data/vehicles/*.toml`` and are listed by :func:`builtin_vehicles`.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from quadctl.errors import ConfigError

DEFAULT_VEHICLE = "rinaldi2023"


@dataclass(frozen=True)
class FieldSpec:
    """Declaration of one numeric parameter: symbol, unit, range, meaning."""

    name: str
    symbol: str
    unit: str
    minimum: float
    allow_equal: bool
    doc: str

    def allowed(self) -> str:
        """Human-readable allowed range, for error messages."""
        op = ">=" if self.allow_equal else ">"
        return f"a finite number {op} {self.minimum:g} ({self.unit})"


VEHICLE_FIELDS: tuple[FieldSpec, ...] = (
    FieldSpec("mass", "m", "kg", 0.0, False, "total mass of the vehicle"),
    FieldSpec("gravity", "g", "m/s^2", 0.0, False, "gravitational acceleration, along +Z (down)"),
    FieldSpec("thrust_coeff", "b", "N s^2/rad^2", 0.0, False, "rotor thrust coefficient, F_i = b w_i^2"),
    FieldSpec("drag_coeff", "d", "N m s^2/rad^2", 0.0, False, "rotor drag-torque coefficient, Q_i = d w_i^2"),
    FieldSpec("Ix", "I_x", "kg m^2", 0.0, False, "moment of inertia about body x"),
    FieldSpec("Iy", "I_y", "kg m^2", 0.0, False, "moment of inertia about body y"),
    FieldSpec("Iz", "I_z", "kg m^2", 0.0, False, "moment of inertia about body z"),
    FieldSpec("rotor_inertia", "I_R", "kg m^2", 0.0, True, "inertia of one rotor about its axis (0 disables the gyroscopic term)"),
    FieldSpec("arm_length", "L", "m", 0.0, False, "distance from the centre of mass to a rotor axis"),
    FieldSpec("rot_drag", "K_d^R", "kg m^2/s", 0.0, True, "linear aerodynamic drag on the body rates"),
    FieldSpec("lin_drag", "K_d^L", "kg/s", 0.0, True, "linear aerodynamic drag on the translational velocity"),
)

_FIELD_NAMES = frozenset(f.name for f in VEHICLE_FIELDS)

INPUT_NAMES: tuple[str, ...] = ("U1", "U2", "U3", "U4")
INPUT_UNITS: tuple[str, ...] = ("N", "N", "N", "N m")
SATURATION_FIELDS: dict[str, str] = {
    "U1": "total thrust bounds [lower, upper] in N",
    "U2": "roll input bounds [lower, upper] in N (roll moment = L U2)",
    "U3": "pitch input bounds [lower, upper] in N (pitch moment = L U3)",
    "U4": "yaw moment bounds [lower, upper] in N m",
}


#: The parameters the model kernels read: the vehicle's fields, then the signs of the gyroscopic
#: terms (:data:`GYRO_READINGS`). Generated from :data:`VEHICLE_FIELDS`, so every field is declared
#: once and matched by name, never by position.
ModelParams = NamedTuple(  # type: ignore[misc]  (fields generated from the one declaration)
    "ModelParams", [(f.name, float) for f in VEHICLE_FIELDS] + [("gyro_p_sign", float), ("gyro_q_sign", float)]
)
ModelParams.__doc__ = """The parameters the model kernels read, as one flat tuple of floats.

A ``NamedTuple`` so that the same object is read by name in numba-compiled
kernels, in plain Python and in the CasADi twin. Build it with
:meth:`Vehicle.model_params`. Its fields are those of :data:`VEHICLE_FIELDS`
(SI units as declared there), then ``gyro_p_sign`` and ``gyro_q_sign``: the
signs of the gyroscopic terms in p' and q' (eqs. 12-13) relative to the
vector form (5)-(6), -gyro_p_sign I_R Omega q / I_x and +gyro_q_sign I_R Omega p / I_y
(:data:`GYRO_READINGS`, ``docs/model.md``).
"""

#: The vehicle's physical parameters (the fields of :data:`VEHICLE_FIELDS`), as a NamedTuple.
PhysicalParams = NamedTuple("PhysicalParams", [(f.name, float) for f in VEHICLE_FIELDS])  # type: ignore[misc]
PhysicalParams.__doc__ = "The physical parameters of a vehicle, the fields of :data:`VEHICLE_FIELDS` in SI units."


#: Readings of the gyroscopic term: name -> (gyro_p_sign, gyro_q_sign).
#: ``vector``: eqs. (5)-(6) as printed (rotor momentum +I_R Omega e_z);
#: ``printed``: eqs. (12)-(13) as printed (q' sign flipped, not conservative);
#: ``reaction``: rotor momentum -I_R Omega e_z, the spin direction implied by the
#: yaw row of eqs. (7) and (18) if the rotor drag reacts on the body against the spin.
GYRO_READINGS: dict[str, tuple[float, float]] = {
    "vector": (1.0, 1.0),
    "printed": (1.0, -1.0),
    "reaction": (-1.0, -1.0),
}


@dataclass(frozen=True)
class Saturation:
    """Lower and upper bounds of u = (U1, U2, U3, U4); units N, N, N, N m."""

    lower: tuple[float, float, float, float]
    upper: tuple[float, float, float, float]

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The bounds as two float64 arrays of shape (4,)."""
        return np.array(self.lower, dtype=float), np.array(self.upper, dtype=float)


@dataclass(frozen=True)
class Vehicle:
    """A quadrotor: its name, physical parameters (Table 1) and input saturation.

    The physical parameters are read as attributes (``vehicle.mass``); their
    units are declared once, in :data:`VEHICLE_FIELDS`.
    """

    name: str
    physics: PhysicalParams  # type: ignore[valid-type]
    saturation: Saturation

    def __getattr__(self, item: str) -> float:
        if item in _FIELD_NAMES:
            return getattr(self.physics, item)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {item!r}")

    @property
    def hover_thrust(self) -> float:
        """Thrust that balances gravity, m g (N)."""
        return self.mass * self.gravity

    def model_params(self, gyro: str = "vector") -> ModelParams:
        """The kernel parameter tuple; ``gyro`` names a reading of :data:`GYRO_READINGS`."""
        if gyro not in GYRO_READINGS:
            raise ConfigError(f"gyro sign reading {gyro!r} is unknown; allowed: {', '.join(GYRO_READINGS)}")
        p_sign, q_sign = GYRO_READINGS[gyro]
        return ModelParams(**self.physics._asdict(), gyro_p_sign=p_sign, gyro_q_sign=q_sign)

    def with_values(self, **changes: Any) -> Vehicle:
        """A copy with some fields changed, validated like a file."""
        raw = self.to_dict()
        sat = changes.pop("saturation", None)
        raw["vehicle"].update(changes)
        if sat is not None:
            raw["saturation"].update(sat)
        return vehicle_from_dict(raw, source="<with_values>")

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """The vehicle as the nested dict of its TOML file."""
        veh: dict[str, Any] = {"name": self.name}
        veh.update(self.physics._asdict())
        sat = {n: [lo, hi] for n, lo, hi in zip(INPUT_NAMES, self.saturation.lower, self.saturation.upper)}
        return {"vehicle": veh, "saturation": sat}


def _number(value: Any, where: str, spec_text: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}: expected {spec_text}, got {value!r} ({type(value).__name__})")
    x = float(value)
    if not math.isfinite(x):
        raise ConfigError(f"{where}: expected {spec_text}, got {value!r}")
    return x


def vehicle_from_dict(raw: dict[str, Any], source: str = "<dict>") -> Vehicle:
    """Validate a parsed vehicle file and build the :class:`Vehicle`.

    Raises :class:`ConfigError` naming the first offending field.
    """
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: a vehicle file is a TOML table")
    unknown = set(raw) - {"vehicle", "saturation"}
    if unknown:
        raise ConfigError(f"{source}: unknown table(s) {sorted(unknown)}; allowed: [vehicle], [saturation]")
    for table in ("vehicle", "saturation"):
        if not isinstance(raw.get(table, {}), dict):
            raise ConfigError(f"{source}: [{table}] must be a table, got {raw[table]!r}")
    veh = dict(raw.get("vehicle", {}))
    sat = dict(raw.get("saturation", {}))
    base_name = veh.pop("base", None)
    if base_name is not None:
        if not isinstance(base_name, str):
            raise ConfigError(f"{source}: vehicle.base must be the name of a built-in vehicle, got {base_name!r}")
        base = builtin_vehicle(base_name).to_dict()
        base["vehicle"].pop("name")  # a derived vehicle is named by its own file
        base["vehicle"].update(veh)
        base["saturation"].update(sat)
        veh, sat = base["vehicle"], base["saturation"]

    allowed = {"name"} | {f.name for f in VEHICLE_FIELDS}
    for key in veh:
        if key not in allowed:
            raise ConfigError(
                f"{source}: unknown key vehicle.{key}; allowed: base, " + ", ".join(sorted(allowed))
            )
    for key in sat:
        if key not in SATURATION_FIELDS:
            raise ConfigError(f"{source}: unknown key saturation.{key}; allowed: {', '.join(INPUT_NAMES)}")

    name = veh.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{source}: vehicle.name must be a non-empty string, got {name!r}")
    values: dict[str, float] = {}
    for spec in VEHICLE_FIELDS:
        where = f"{source}: vehicle.{spec.name} ({spec.symbol}, {spec.doc})"
        if spec.name not in veh:
            raise ConfigError(f"{where}: missing; expected {spec.allowed()}")
        x = _number(veh[spec.name], where, spec.allowed())
        if x < spec.minimum or (x == spec.minimum and not spec.allow_equal):
            raise ConfigError(f"{where}: expected {spec.allowed()}, got {x:g}")
        values[spec.name] = x

    lower, upper = [], []
    for name_u in INPUT_NAMES:
        where = f"{source}: saturation.{name_u} ({SATURATION_FIELDS[name_u]})"
        if name_u not in sat:
            raise ConfigError(f"{where}: missing; expected [lower, upper] with lower < upper")
        pair = sat[name_u]
        if not isinstance(pair, list) or len(pair) != 2:
            raise ConfigError(f"{where}: expected a list [lower, upper], got {pair!r}")
        lo = _number(pair[0], where + " lower", "a finite number")
        hi = _number(pair[1], where + " upper", "a finite number")
        if not lo < hi:
            raise ConfigError(f"{where}: lower bound {lo:g} must be below upper bound {hi:g}")
        lower.append(lo)
        upper.append(hi)
    return Vehicle(name=name, physics=PhysicalParams(**values), saturation=Saturation(tuple(lower), tuple(upper)))


def load_vehicle(path: str | Path) -> Vehicle:
    """Read and validate a vehicle TOML file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read vehicle file {p}: {exc.strerror}") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    return vehicle_from_dict(raw, source=str(p))


def builtin_vehicles() -> list[str]:
    """Names of the vehicles shipped with quadctl."""
    folder = resources.files("quadctl") / "data" / "vehicles"
    return sorted(f.name[: -len(".toml")] for f in folder.iterdir() if f.name.endswith(".toml"))


def builtin_vehicle(name: str = DEFAULT_VEHICLE) -> Vehicle:
    """A vehicle shipped with quadctl, by name (default: Table 1 of the paper)."""
    names = builtin_vehicles()
    if name not in names:
        raise ConfigError(f"unknown built-in vehicle {name!r}; allowed: {', '.join(names)}")
    res = resources.files("quadctl") / "data" / "vehicles" / f"{name}.toml"
    raw = tomllib.loads(res.read_text(encoding="utf-8"))
    return vehicle_from_dict(raw, source=f"{name}.toml")


def resolve_vehicle(spec: str | Path | Vehicle | None) -> Vehicle:
    """A vehicle from a built-in name, a TOML path, or a :class:`Vehicle` (None: default)."""
    if spec is None:
        return builtin_vehicle()
    if isinstance(spec, Vehicle):
        return spec
    s = str(spec)
    if s in builtin_vehicles():
        return builtin_vehicle(s)
    if s.endswith(".toml") or Path(s).exists():
        return load_vehicle(s)
    raise ConfigError(f"vehicle {s!r} is neither a built-in ({', '.join(builtin_vehicles())}) nor a TOML file")


__all__ = [
    "DEFAULT_VEHICLE",
    "FieldSpec",
    "GYRO_READINGS",
    "INPUT_NAMES",
    "INPUT_UNITS",
    "ModelParams",
    "PhysicalParams",
    "SATURATION_FIELDS",
    "Saturation",
    "VEHICLE_FIELDS",
    "Vehicle",
    "builtin_vehicle",
    "builtin_vehicles",
    "load_vehicle",
    "resolve_vehicle",
    "vehicle_from_dict",
]
