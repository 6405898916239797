"""Vehicle parameters (Table 1 of the paper) and their TOML files.

A vehicle is its physical parameters plus its input saturation bounds. Every
field is declared once in :data:`VEHICLE_FIELDS` and :data:`SATURATION_FIELDS`
with its unit, allowed range and meaning; the loader checks each value against
that declaration and names the field in any error.

A vehicle file looks like::

    [vehicle]
    name = "my-quad"
    base = "rinaldi2023"   # optional: start from a built-in, override below
    layout = "x"           # rotor layout, quadctl.params.LAYOUTS (default "plus", the paper's)
    mass = 0.75

    [saturation]           # [lower, upper] bound of each input
    U1 = [0.0, 20.0]

    [aero]                 # optional: rotor aerodynamics, read on plant = "aero" (rung 3)
    rotor_drag = 1.2e-3    # kg/rad, quadctl.params.AeroCoefficients
    parasitic = [0.005, 0.005, 0.01]

    [source]               # optional: where the values come from (quadctl.params.VehicleSource)
    citation = "Author, title, year"
    notes = { Ix = "derived: ..." }   # per field, where a value is derived or assumed

Without ``base`` every field of [vehicle] and [saturation] must be given; [aero] is optional (every
coefficient zero by default; a derived vehicle keeps the coefficients of its base it does not
restate; [source] is the base's unless restated). Built-in vehicles live in
``quadctl/data/vehicles/*.toml`` and are listed by :func:`builtin_vehicles`.

**Saturation bounds** are absolute (N, N, N, N m; ``scale = "absolute"``,
the default) or follow the vehicle (``scale = "weight"``): U1, U2, U3 as
multiples of the weight m g and U4 of m g L, the form of the text of Section
2.2 (U1 in [0, 3 m g], |U2|, |U3| <= 1.5 m g, |U4| <= m g L). ``scale``
applies to the bounds its table gives; one bound may state its own,
``U4 = { scale = "absolute", bounds = [-1.2, 1.2] }``. A vehicle derived with
``base`` keeps the bounds it does not restate, in their scale: weight-scaled
bounds follow an overridden mass, gravity or arm length, absolute ones stay as
stated; ``quadctl vehicle`` shows which.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple, TypeAlias

import numpy as np

from quadctl.config import describe, from_dict, param, section, to_dict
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


#: Every physical parameter of a vehicle (Table 1), declared once: name, symbol, unit, range, meaning.
VEHICLE_FIELDS: tuple[FieldSpec, ...] = (
    FieldSpec("mass", "m", "kg", 0.0, False, "total mass of the vehicle"),
    FieldSpec("gravity", "g", "m/s^2", 0.0, False, "gravitational acceleration, along +Z (down)"),
    FieldSpec("thrust_coeff", "b", "N s^2/rad^2", 0.0, False, "rotor thrust coefficient, F_i = b w_i^2"),
    FieldSpec("drag_coeff", "d", "N m s^2/rad^2", 0.0, False, "rotor drag-torque coefficient, Q_i = d w_i^2"),
    FieldSpec("Ix", "I_x", "kg m^2", 0.0, False, "moment of inertia about body x"),
    FieldSpec("Iy", "I_y", "kg m^2", 0.0, False, "moment of inertia about body y"),
    FieldSpec("Iz", "I_z", "kg m^2", 0.0, False, "moment of inertia about body z"),
    FieldSpec("rotor_inertia", "I_R", "kg m^2", 0.0, True,
              "inertia of one rotor about its axis (0 disables the gyroscopic term)"),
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


#: The rotor layouts a vehicle file's ``layout`` names -> their code in :class:`ModelParams` (``layout``).
#: ``plus``: the paper's '+' (rotor 1 ahead, 2 left, 3 behind, 4 right); ``x``: RotorPy's Crazyflie
#: numbering (rotor 1 front left, 2 front right, 3 rear right, 4 rear left). Both keep the meaning of
#: the plant's inputs (roll and pitch moments L U2, L U3, yaw moment U4); the mixer of eq. (18) and the
#: rotor-speed sum of eq. (19) follow the layout (:mod:`quadctl.mixer`, ``docs/vehicles.md``).
LAYOUTS: dict[str, float] = {"plus": 0.0, "x": 1.0}
DEFAULT_LAYOUT = "plus"


#: A quantity in the model's equations (:mod:`quadctl.model`, :mod:`quadctl.mixer`): a float in compiled
#: code, an array (N,) in the numpy forms of a batch, a CasADi symbol in the symbolic twin
#: (:mod:`quadctl.symbolic`); one source serves all three.
Real: TypeAlias = Any


class PhysicalParams(NamedTuple):
    """The physical parameters of a vehicle: the fields of :data:`VEHICLE_FIELDS`, in that order, in the
    SI units declared there (a test checks that the two lists agree)."""

    mass: float
    gravity: float
    thrust_coeff: float
    drag_coeff: float
    Ix: float
    Iy: float
    Iz: float
    rotor_inertia: float
    arm_length: float
    rot_drag: float
    lin_drag: float


class ModelParams(NamedTuple):
    """The parameters the model kernels read, as one flat tuple of floats.

    A ``NamedTuple`` so that the same object is read by name in numba-compiled
    kernels, in plain Python and in the CasADi twin. Build it with
    :meth:`Vehicle.model_params`. Its fields are those of :data:`VEHICLE_FIELDS`
    (SI units as declared there; a test checks that they agree, name for name
    and in order), then ``gyro_p_sign`` and ``gyro_q_sign``: the signs of the
    gyroscopic terms in p' and q' (eqs. 12-13) relative to the vector form
    (5)-(6), -gyro_p_sign I_R Omega q / I_x and +gyro_q_sign I_R Omega p / I_y
    (:data:`GYRO_READINGS`, ``docs/model.md``), and ``layout``, the rotor
    layout's code (:data:`LAYOUTS`) the mixer reads.
    """

    mass: float
    gravity: float
    thrust_coeff: float
    drag_coeff: float
    Ix: float
    Iy: float
    Iz: float
    rotor_inertia: float
    arm_length: float
    rot_drag: float
    lin_drag: float
    gyro_p_sign: float
    gyro_q_sign: float
    layout: float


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


#: The scales of saturation bounds in a vehicle file: name -> what the numbers multiply.
SATURATION_SCALES: dict[str, str] = {
    "absolute": "the bounds themselves, in N, N, N, N m",
    "weight": "multiples of the weight m g (U1, U2, U3) and of m g L (U4)",
}


@dataclass(frozen=True)
class Saturation:
    """Lower and upper bounds of u = (U1, U2, U3, U4); units N, N, N, N m.

    ``stated`` says how a vehicle file stated each bound: (scale of
    :data:`SATURATION_SCALES`, lower, upper) in that scale; empty for bounds
    built directly (absolute).
    """

    lower: tuple[float, float, float, float]
    upper: tuple[float, float, float, float]
    stated: tuple[tuple[str, float, float], ...] = ()

    def scale_of(self, i: int) -> str:
        """The scale input i's bounds were stated in ("absolute" unless a file said otherwise)."""
        return self.stated[i][0] if self.stated else "absolute"

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The bounds as two float64 arrays of shape (4,)."""
        return np.array(self.lower, dtype=float), np.array(self.upper, dtype=float)


@section("aero")
class AeroCoefficients:
    """A vehicle's rotor aerodynamics on rung 3 (``plant = "aero"``, :mod:`quadctl.plants.ladder`), its file's
    ``[aero]`` table: RotorPy's coefficients (:class:`quadctl.plants.aero.AeroParams`; RotorPy's
    ``quad_params`` key in brackets), SI units. Zero (the default) leaves each term out; all zero flies
    rung 2 on the rotors' speeds."""

    rotor_drag: float = param(
        default=0.0, unit="kg/rad",
        doc="rotor drag (H-force) k_d: -k_d w_i v_i in the rotor plane, N per rad/s per m/s [k_d]", min=0.0)
    inflow_drag: float = param(
        default=0.0, unit="kg/rad", doc="induced drag k_z along the rotor axis, N per rad/s per m/s [k_z]", min=0.0)
    lift_coeff: float = param(
        default=0.0, unit="kg/m", doc="translational lift k_h: thrust k_h (v_x^2 + v_y^2), N/(m/s)^2 [k_h]",
        min=0.0)
    flap_coeff: float = param(
        default=0.0, unit="kg m/rad", doc="blade-flapping moment k_flap w_i (v_i x e_z), N m per rad/s per m/s "
        "[k_flap]", min=0.0)
    parasitic: tuple[float, ...] = param(
        default=(0.0, 0.0, 0.0), unit="kg/m",
        doc="parasitic (quadratic) drag -|v| c_D v of the body, per body axis x, y, z [c_Dx, c_Dy, c_Dz]",
        length=3, min=0.0)

    @property
    def active(self) -> bool:
        """Whether any coefficient is non-zero."""
        return any(v != 0.0 for v in self.record())

    def record(self) -> AeroRecord:
        """The coefficients as the flight's record reads them."""
        cx, cy, cz = (float(c) for c in self.parasitic)
        return AeroRecord(float(self.rotor_drag), float(self.inflow_drag), float(self.lift_coeff),
                          float(self.flap_coeff), cx, cy, cz)


class AeroRecord(NamedTuple):
    """:class:`AeroCoefficients` as a flight's record (:class:`~quadctl.sim.flight_params.FlightParams`
    ``.aero``): k_d, k_z (kg/rad), k_h (kg/m), k_flap (kg m/rad), c_Dx, c_Dy, c_Dz (kg/m)."""

    rotor_drag: float
    inflow_drag: float
    lift_coeff: float
    flap_coeff: float
    parasitic_x: float
    parasitic_y: float
    parasitic_z: float


#: The coefficients of a vehicle without an ``[aero]`` table.
NO_AERO = AeroCoefficients()


def _noted_keys() -> frozenset[str]:
    """The keys a ``[source]`` note may name: those of [vehicle], [saturation] and [aero]."""
    return frozenset({"layout", *_FIELD_NAMES, *INPUT_NAMES, *(name for name, *_ in describe(AeroCoefficients))})


@section("source")
class VehicleSource:
    """Where a vehicle's values come from: its file's optional ``[source]`` table, shown by ``quadctl vehicle``."""

    citation: str = param(default="", unit="-", doc="the publications or open-source files the values are taken from")
    notes: tuple[str, ...] = param(
        default=(), unit="-",
        doc="'KEY: how it was derived or assumed', for each value of [vehicle], [saturation] or [aero] the "
        "citation does not give as it is")

    def check(self, where: str) -> None:
        """Each note names a key of the vehicle file before its colon."""
        keys = _noted_keys()
        for i, note in enumerate(self.notes):
            key = note.split(":", 1)[0].strip()
            if ":" not in note or key not in keys:
                raise ConfigError(f"{where}.notes[{i}]: expected 'KEY: text' with KEY one of "
                                  f"{', '.join(sorted(keys))}, got {note!r}")


@dataclass(frozen=True)
class Vehicle:
    """A quadrotor: its name, physical parameters (Table 1) and input saturation.

    The physical parameters are read as attributes (``vehicle.mass``); their
    units are declared once, in :data:`VEHICLE_FIELDS`. ``aero`` its rotor
    aerodynamics (:class:`~quadctl.params.AeroCoefficients`, its file's
    optional ``[aero]`` table; all zero by default), read on ``plant = "aero"``;
    ``layout`` its rotor layout (:data:`LAYOUTS`); ``source`` where its values
    come from (:class:`VehicleSource`).
    """

    name: str
    physics: PhysicalParams
    saturation: Saturation
    aero: AeroCoefficients = field(default=NO_AERO)
    layout: str = DEFAULT_LAYOUT
    source: VehicleSource = field(default_factory=VehicleSource, compare=False)  # what it cites, not what it is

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
        return ModelParams(**self.physics._asdict(), gyro_p_sign=p_sign, gyro_q_sign=q_sign,
                           layout=LAYOUTS[self.layout])

    def with_values(self, **changes: Any) -> Vehicle:
        """A copy with some fields changed, validated like a file.

        ``saturation={"U1": [lower, upper]}`` restates bounds in N (N m for U4),
        as a derived vehicle file without ``scale`` does; ``aero={"rotor_drag": 1e-3}``
        restates aerodynamic coefficients (:class:`~quadctl.params.AeroCoefficients`); ``layout="x"``
        another rotor layout.
        """
        raw = self.to_dict()
        sat = changes.pop("saturation", None) or {}
        raw["aero"] = {**raw.get("aero", {}), **(changes.pop("aero", None) or {})}
        raw["vehicle"].update(changes)
        raw["saturation"].update(
            {k: v if isinstance(v, dict) else {"scale": "absolute", "bounds": v} for k, v in sat.items()}
        )
        return vehicle_from_dict(raw, source="<with_values>")

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """The vehicle as the nested dict of its TOML file (saturation in the scale it was stated in)."""
        veh: dict[str, Any] = {"name": self.name}
        if self.layout != DEFAULT_LAYOUT:  # the paper's vehicles keep the files they always had
            veh["layout"] = self.layout
        veh.update(self.physics._asdict())
        s = self.saturation
        stated = s.stated or tuple(("absolute", lo, hi) for lo, hi in zip(s.lower, s.upper, strict=True))
        scales = {scale for scale, _, _ in stated}
        if len(scales) == 1:  # one scale for the table, as a file would write it
            sat: dict[str, Any] = {"scale": scales.pop()}
            sat.update({n: [lo, hi] for n, (_, lo, hi) in zip(INPUT_NAMES, stated, strict=True)})
        else:
            sat = {n: {"scale": scale, "bounds": [lo, hi]}
                   for n, (scale, lo, hi) in zip(INPUT_NAMES, stated, strict=True)}
        out: dict[str, dict[str, Any]] = {"vehicle": veh, "saturation": sat}
        if self.aero != NO_AERO:  # a vehicle without aerodynamics keeps the file it always had
            out["aero"] = to_dict(self.aero)
        if self.source != VehicleSource():
            out["source"] = to_dict(self.source)
        return out

    def text(self) -> str:
        """The vehicle as ``quadctl vehicle`` prints it: every field with its symbol, value, unit and meaning,
        then the saturation bounds with the scale each was stated in."""
        lines = [f"vehicle {self.name}  (rotor layout {self.layout!r})"]
        lines += [f"  {f.name:<14} {f.symbol:<6} = {getattr(self, f.name):<12.6g} {f.unit:<14} {f.doc}"
                  for f in VEHICLE_FIELDS]
        sat = self.saturation
        lines.append(
            "saturation (weight-scaled bounds follow the mass, gravity and arm length; absolute ones are fixed)")
        for i, (n, unit, lo, hi) in enumerate(zip(INPUT_NAMES, INPUT_UNITS, sat.lower, sat.upper, strict=True)):
            scale = sat.scale_of(i)
            how = "absolute" if scale == "absolute" else (
                f"{scale}: [{sat.stated[i][1]:g}, {sat.stated[i][2]:g}] x {'m g L' if n == 'U4' else 'm g'}")
            lines.append(f"  {n:<4} [{lo:.6g}, {hi:.6g}] {unit:<4} ({how})")
        lines.append("aero (rotor aerodynamics, read on plant = 'aero'; zero leaves a term out)")
        for name, _, unit, doc in describe(AeroCoefficients):
            value = getattr(self.aero, name)
            shown = ", ".join(f"{v:.6g}" for v in value) if isinstance(value, tuple) else f"{value:.6g}"
            lines.append(f"  {name:<14} = {shown:<20} {unit:<9} {doc}")
        lines.append("source")
        lines.append(f"  {self.source.citation or '(not stated)'}")
        lines += [f"  note {note}" for note in self.source.notes]
        return "\n".join(lines)


def _number(value: Any, where: str, spec_text: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}: expected {spec_text}, got {value!r} ({type(value).__name__})")
    x = float(value)
    if not math.isfinite(x):
        raise ConfigError(f"{where}: expected {spec_text}, got {value!r}")
    return x


#: The tables of a vehicle file.
VEHICLE_TABLES: tuple[str, ...] = ("vehicle", "saturation", "aero", "source")


def _tables(raw: Any, source: str) -> dict[str, dict[str, Any]]:
    """The tables of a parsed file (:data:`VEHICLE_TABLES`), merged onto the base vehicle if it names one."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: a vehicle file is a TOML table")
    unknown = set(raw) - set(VEHICLE_TABLES)
    if unknown:
        raise ConfigError(f"{source}: unknown table(s) {sorted(unknown)}; allowed: "
                          + ", ".join(f"[{t}]" for t in VEHICLE_TABLES))
    for table in VEHICLE_TABLES:
        if not isinstance(raw.get(table, {}), dict):
            raise ConfigError(f"{source}: [{table}] must be a table, got {raw[table]!r}")
    tables = {table: dict(raw.get(table, {})) for table in VEHICLE_TABLES}
    veh, sat = tables["vehicle"], tables["saturation"]
    base_name = veh.pop("base", None)
    if base_name is None:
        return tables
    if not isinstance(base_name, str):
        raise ConfigError(f"{source}: vehicle.base must be the name of a built-in vehicle, got {base_name!r}")
    base = builtin_vehicle(base_name).to_dict()
    base["vehicle"].pop("name")  # a derived vehicle is named by its own file
    base["vehicle"].update(veh)
    # the bounds this file restates, in its own scale; the others keep the base's, in theirs
    own = _stated(sat, source)
    base["saturation"].update({n: {"scale": sc, "bounds": [lo, hi]} for n, (sc, lo, hi) in own.items()})
    return {"vehicle": base["vehicle"], "saturation": base["saturation"],
            "aero": {**base.get("aero", {}), **tables["aero"]}, "source": tables["source"] or base.get("source", {})}


def _layout(veh: dict[str, Any], source: str) -> str:
    """The rotor layout of a [vehicle] table (:data:`LAYOUTS`; default the paper's "plus")."""
    layout = veh.get("layout", DEFAULT_LAYOUT)
    if layout not in LAYOUTS:
        raise ConfigError(f"{source}: vehicle.layout (rotor layout): expected one of "
                          f"{', '.join(map(repr, LAYOUTS))}, got {layout!r}")
    return str(layout)


def _physics(veh: dict[str, Any], source: str) -> tuple[str, PhysicalParams]:
    """The name and the checked physical parameters of a [vehicle] table."""
    allowed = {"name", "layout"} | _FIELD_NAMES
    for key in veh:
        if key not in allowed:
            raise ConfigError(f"{source}: unknown key vehicle.{key}; allowed: base, " + ", ".join(sorted(allowed)))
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
    return name, PhysicalParams(**values)


def _stated(sat: dict[str, Any], source: str) -> dict[str, tuple[str, float, float]]:
    """The bounds a [saturation] table gives: input -> (scale, lower, upper), checked."""
    sat = dict(sat)
    table_scale = sat.pop("scale", "absolute")
    out = {}
    for key, value in sat.items():
        if key not in SATURATION_FIELDS:
            raise ConfigError(f"{source}: unknown key saturation.{key}; allowed: scale, {', '.join(INPUT_NAMES)}")
        scale, pair = table_scale, value
        if isinstance(value, dict):
            unknown = sorted(set(value) - {"scale", "bounds"})
            if unknown:
                raise ConfigError(f"{source}: unknown key saturation.{key}.{unknown[0]}; allowed: scale, bounds")
            scale, pair = value.get("scale", table_scale), value.get("bounds")
        if scale not in SATURATION_SCALES:
            raise ConfigError(f"{source}: saturation.{key} scale: expected one of "
                              f"{', '.join(map(repr, SATURATION_SCALES))}, got {scale!r}")
        out[key] = (scale, *_pair(pair, f"{source}: saturation.{key} ({SATURATION_FIELDS[key]}; "
                                        f"scale {scale!r}: {SATURATION_SCALES[scale]})"))
    return out


def _pair(pair: Any, where: str) -> tuple[float, float]:
    """A checked [lower, upper] with lower < upper."""
    if not isinstance(pair, list) or len(pair) != 2:
        raise ConfigError(f"{where}: expected a list [lower, upper], got {pair!r}")
    lo = _number(pair[0], where + " lower", "a finite number")
    hi = _number(pair[1], where + " upper", "a finite number")
    if not lo < hi:
        raise ConfigError(f"{where}: lower bound {lo:g} must be below upper bound {hi:g}")
    return lo, hi


def _saturation(sat: dict[str, Any], physics: Any, source: str) -> Saturation:
    """The bounds in N, N, N, N m: absolute as stated, or multiples of m g (U1-U3) and m g L (U4)."""
    stated = _stated(sat, source)
    missing = [n for n in INPUT_NAMES if n not in stated]
    if missing:
        raise ConfigError(f"{source}: saturation.{missing[0]} ({SATURATION_FIELDS[missing[0]]}): missing; "
                          "expected [lower, upper] with lower < upper")
    weight = physics.mass * physics.gravity
    unit = {"U1": weight, "U2": weight, "U3": weight, "U4": weight * physics.arm_length}
    rows = [stated[n] for n in INPUT_NAMES]
    scaled = [(lo, hi) if scale == "absolute" else (lo * unit[n], hi * unit[n])
              for n, (scale, lo, hi) in zip(INPUT_NAMES, rows, strict=True)]
    return Saturation(tuple(lo for lo, _ in scaled), tuple(hi for _, hi in scaled), tuple(rows))  # type: ignore[arg-type]


def vehicle_from_dict(raw: dict[str, Any], source: str = "<dict>") -> Vehicle:
    """Validate a parsed vehicle file and build the :class:`Vehicle`.

    Raises :class:`ConfigError` naming the first offending field.
    """
    tables = _tables(raw, source)
    name, physics = _physics(tables["vehicle"], source)
    try:
        coefficients = from_dict(AeroCoefficients, tables["aero"], where="aero")
        cited = from_dict(VehicleSource, tables["source"], where="source")
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    return Vehicle(name=name, physics=physics, saturation=_saturation(tables["saturation"], physics, source),
                   aero=coefficients, layout=_layout(tables["vehicle"], source), source=cited)


def load_vehicle(path: str | Path) -> Vehicle:
    """Read and validate a vehicle TOML file."""
    from quadctl.files import read_toml

    p = Path(path)
    return vehicle_from_dict(read_toml(p, "vehicle file"), source=str(p))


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
    "NO_AERO",
    "AeroCoefficients",
    "AeroRecord",
    "DEFAULT_LAYOUT",
    "DEFAULT_VEHICLE",
    "FieldSpec",
    "GYRO_READINGS",
    "INPUT_NAMES",
    "INPUT_UNITS",
    "LAYOUTS",
    "ModelParams",
    "PhysicalParams",
    "Real",
    "SATURATION_FIELDS",
    "SATURATION_SCALES",
    "Saturation",
    "VEHICLE_FIELDS",
    "VEHICLE_TABLES",
    "Vehicle",
    "VehicleSource",
    "builtin_vehicle",
    "builtin_vehicles",
    "load_vehicle",
    "resolve_vehicle",
    "vehicle_from_dict",
]
