"""How a preset's controller gains follow the vehicle: each gain stated for the paper's vehicle, scaled to another.

The presets (:mod:`quadctl.presets`) and the controllers' defaults state their gains for the paper's vehicle
(:data:`REFERENCE_VEHICLE`, Table 1). A gain whose unit holds a force, a moment or an input weight would give
another vehicle another closed loop: a PID's K_p of 0.56 N/rad is a fast roll loop on the paper's 0.6 kg
vehicle and far too stiff for a 30 g Crazyflie. A config field therefore declares how it follows the vehicle
(``per_vehicle=KIND`` in its :func:`quadctl.config.param`, one of :data:`SCALINGS`), chosen so that the
closed loop's natural frequencies and damping stay the paper's:

* ``"input"``: a gain in input units per attitude error (N/rad for U2, U3; N m/rad for U4) is multiplied per
  axis by (I_x / L, I_y / L, I_z) of the vehicle over the paper's. The attitude dynamics are
  phi'' = (L / I_x) U2 (eqs. 12-14), so the gain times L / I_x, an angular acceleration per error, is kept.
* ``"inertia"``: a moment per error (N m/rad, N m s/rad; the laws that command a moment M, U2 = M_x / L)
  is multiplied by (I_x, I_y, I_z) over the paper's.
* ``"mass"``: a force per position or velocity error (N/m, N s/m) is multiplied by m over the paper's m.
* ``"input_weight"``: a cost weight on (U2, U3, U4) (1/N^2, 1/(N m)^2: LQR's R, MPC's R) is divided per axis
  by the square of the ``"input"`` ratio, so that the weight on the angular acceleration, and with it the
  optimal closed loop, is kept.

Gains in accelerations or rates (1/s, 1/s^2: the outer loop's, FL's, INDI's, SMC's beta, PX4's attitude
gain) and the model-based laws' models (FL, SMC, LQR, MPC, INDI, geometric, SE(3) build on the vehicle's
:class:`~quadctl.params.ModelParams`) need no scaling. A value a user's config file states is flown as
stated (:func:`quadctl.study.load_study` scales the preset's and the defaults' values only); on the
paper's vehicles every ratio is 1 and nothing changes.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from quadctl.config import is_section
from quadctl.errors import ConfigError
from quadctl.params import DEFAULT_VEHICLE, Vehicle, builtin_vehicle
from quadctl.records import Vec3

#: The vehicle the presets' gains are stated for: the paper's (Table 1).
REFERENCE_VEHICLE = DEFAULT_VEHICLE

#: The ways a gain follows the vehicle (a field's ``per_vehicle``) -> what it is multiplied by.
SCALINGS: dict[str, str] = {
    "input": "(I_x / L, I_y / L, I_z) over the paper's vehicle's, per axis (roll, pitch, yaw)",
    "inertia": "(I_x, I_y, I_z) over the paper's vehicle's, per axis",
    "mass": "m over the paper's vehicle's m",
    "input_weight": "the square of the paper's vehicle's (I_x / L, I_y / L, I_z) over the vehicle's, per axis",
}


def _axes(v: Vehicle) -> dict[str, Vec3]:
    """Per kind of :data:`SCALINGS`, the vehicle's own three per-axis quantities."""
    ix, iy, iz = v.Ix / v.arm_length, v.Iy / v.arm_length, v.Iz
    return {"input": (ix, iy, iz), "inertia": (v.Ix, v.Iy, v.Iz), "mass": (v.mass, v.mass, v.mass),
            "input_weight": (1.0 / (ix * ix), 1.0 / (iy * iy), 1.0 / (iz * iz))}


def vehicle_ratios(vehicle: Vehicle, reference: Vehicle | None = None) -> dict[str, Vec3]:
    """Per kind of :data:`SCALINGS`, the three per-axis factors (roll, pitch, yaw; equal for ``"mass"``) that carry a
    gain stated for ``reference`` (default the paper's vehicle) to ``vehicle``."""
    ref = _axes(reference if reference is not None else builtin_vehicle(REFERENCE_VEHICLE))
    own = _axes(vehicle)
    return {k: (own[k][0] / ref[k][0], own[k][1] / ref[k][1], own[k][2] / ref[k][2]) for k in SCALINGS}


def is_reference(ratios: dict[str, Vec3]) -> bool:
    """Whether every ratio is exactly 1 (the paper's vehicles, and any of the same mass, inertia and arm)."""
    return all(r == 1.0 for factors in ratios.values() for r in factors)


def scaled_fields(config_cls: type) -> dict[str, str]:
    """The fields of a config section that follow the vehicle: name -> kind (:data:`SCALINGS`)."""
    if not is_section(config_cls):
        raise ConfigError(f"{config_cls!r} is not a config section")
    out = {}
    for f in dataclasses.fields(config_cls):
        kind = f.metadata.get("per_vehicle")
        if kind is None:
            continue
        if kind not in SCALINGS:
            raise ConfigError(f"{config_cls.__name__}.{f.name}: per_vehicle {kind!r} is unknown; allowed: "
                              f"{', '.join(SCALINGS)}")
        out[f.name] = kind
    return out


def scale_gains(config_cls: type, values: dict[str, Any], ratios: dict[str, Vec3],
                stated: frozenset[str] = frozenset()) -> dict[str, Any]:
    """``values`` (a controller's config table) with each field that follows the vehicle (:func:`scaled_fields`)
    carried to it by ``ratios`` (:func:`vehicle_ratios`): its value in ``values``, or the field's default,
    multiplied per axis. Fields in ``stated`` (a user's own values) are left as they are, and so is a field whose
    ``per_vehicle_unless`` = (other field, value) holds (SMC's K_d is an acceleration when placed inside)."""
    out = dict(values)
    fields = {f.name: f for f in dataclasses.fields(config_cls)}
    defaults = {name: f.default for name, f in fields.items()}
    for name, kind in scaled_fields(config_cls).items():
        f = fields[name]
        unless = f.metadata.get("per_vehicle_unless")
        if name in stated or (unless is not None and out.get(unless[0], defaults[unless[0]]) == unless[1]):
            continue
        value = out.get(name, defaults[name])
        if len(value) != 3:
            raise ConfigError(f"{config_cls.__name__}.{name}: a gain that follows the vehicle has one value per axis "
                              f"(3), got {value!r}")
        out[name] = [float(x) * r for x, r in zip(value, ratios[kind], strict=True)]
    return out


__all__ = [
    "REFERENCE_VEHICLE",
    "SCALINGS",
    "is_reference",
    "scale_gains",
    "scaled_fields",
    "vehicle_ratios",
]
