"""Study configuration: a preset (:mod:`quadctl.presets`), a user config file on top, resolved into a :class:`Study`.

Every open point of the paper (``../shared/paper/READING-NOTES.md``) is a named
option here or in a controller's config. A preset is a TOML file in
``quadctl/data/presets``; a user file (``--config FILE``) has the same layout
and is applied on top of the chosen preset::

    [study]
    duration = 10.0          # s, simulated horizon
    dt = 0.001               # s, integration step
    plant = "rigid_body"     # the plant ladder's rung every flight integrates (quadctl.plants.ladder)

    [controllers.lqr]
    q = [100, 100, 100, 1, 1, 1]

    [track]                  # the closed loop of Section 3.2
    duration = 30.0

    [outer_loop]             # quadctl.outer_loop.OuterLoopConfig
    kp = [6, 6, 6]

    [envelope]               # quadctl.disturbances.Envelope: where a flight counts as failed
    max_tilt_deg = 80.0

    [reference]              # quadctl.references.AttitudeReference: a step, doublet or sine to track
    kind = "doublet"
    axis = "pitch"
    amplitude = 0.2                # rad

    [torque]                 # quadctl.disturbances.Torque: an external body moment on the attitude flight
    kind = "step"
    amplitude = [0.05, 0.0, 0.0]   # N m
    start = 2.0                    # s

A user file may also name plugins (:mod:`quadctl.plugins`) at its top, before
any table: ``plugins = ["pd.py"]``; they are imported before the
``[controllers.NAME]`` tables are checked. Paths in a user file (plugins,
``study.vehicle``) are relative to the file.

``docs/reproduction.md`` justifies each value of ``corrected``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadctl.config import check_horizon, from_dict, param, section
from quadctl.disturbances import Envelope, Torque
from quadctl.errors import ConfigError
from quadctl.outer_loop import OuterLoopConfig
from quadctl.params import GYRO_READINGS, Vehicle, resolve_vehicle
from quadctl.plants.ladder import PLANT_DOC, PLANT_NAMES, PlantModel
from quadctl.presets import DEFAULT_PRESET, merge_tables, preset_tables
from quadctl.references import AttitudeReference
from quadctl.vehicle_scaling import is_reference, scale_gains, scaled_fields, vehicle_ratios


@section("study")
class StudyConfig:
    """Options of the attitude study (Section 3.1) shared by all controllers."""

    duration: float = param(default=10.0, unit="s", doc="simulated horizon (the paper does not state it)", gt=0.0)
    dt: float = param(default=1e-3, unit="s", doc="RK4 integration step (the paper does not state it)", gt=0.0)
    vehicle: str = param(default="rinaldi2023", unit="-", doc="built-in vehicle name or path to a vehicle TOML file")
    gyro: str = param(
        default="vector", unit="-", doc="reading of the gyroscopic term (eqs. 6, 12, 13)", choices=tuple(GYRO_READINGS),
    )
    initial_angles_deg: tuple[float, ...] = param(
        default=(20.0, 20.0, 20.0), unit="deg", doc="initial roll, pitch, yaw (Section 3.1)", length=3,
    )
    initial_rates: tuple[float, ...] = param(
        default=(10.0, 10.0, 10.0), unit="rad/s", doc="initial body rates p, q, r (Section 3.1)", length=3,
    )
    engine: str = param(default="auto", unit="-", doc="simulation loop", choices=("auto", "compiled", "python"))
    plant: str = param(default="euler", unit="-", doc=PLANT_DOC, choices=PLANT_NAMES)

    def initial_state(self) -> np.ndarray:
        """The attitude state (phi, theta, psi, p, q, r) at t = 0."""
        return np.concatenate([np.deg2rad(self.initial_angles_deg), self.initial_rates])

    def check(self, where: str) -> None:
        """Cross-field checks."""
        check_horizon(where, self.duration, self.dt)


@section("track")
class TrackConfig:
    """Options of the closed-loop flights (Section 3.2)."""

    duration: float = param(default=20.0, unit="s", doc="simulated flight time (the paper does not state it)", gt=0.0)
    dt: float = param(default=1e-3, unit="s", doc="RK4 integration step, and the outer loop's period", gt=0.0)
    controller: str = param(
        default="smc", unit="-", doc="attitude controller of the paper's architecture (Section 3.2: SMC)",
    )
    rate_reference: str = param(
        default="zero", unit="-",
        doc="inner-loop rate reference: 'zero', or 'derivative' of the outer loop's angle reference (not stated)",
        choices=("zero", "derivative"),
    )
    transient_s: float = param(
        default=1.0, unit="s", doc="time after which velocity errors are judged settled", min=0.0,
    )

    def check(self, where: str) -> None:
        """Cross-field checks."""
        check_horizon(where, self.duration, self.dt)


@dataclass(frozen=True)
class Study:
    """A resolved study: the preset name, its options and per-controller configs (raw dicts)."""

    preset: str
    config: StudyConfig
    controllers: dict[str, dict[str, Any]]
    vehicle: Vehicle
    track: TrackConfig = TrackConfig()
    outer_loop: OuterLoopConfig = OuterLoopConfig()
    envelope: Envelope = Envelope()
    torque: Torque = Torque()  # an external body moment on the attitude study's flight (disturbance rejection)
    reference: AttitudeReference = AttitudeReference()  # a time-varying attitude reference (tracking)

    def controller_config(self, name: str) -> dict[str, Any]:
        """The config overrides of one controller (possibly empty)."""
        return dict(self.controllers.get(name, {}))

    def plant_model(self) -> PlantModel:
        """The rung every flight of the study integrates (``study.plant``) with the vehicle's ``[aero]``
        coefficients (:class:`~quadctl.plants.ladder.PlantModel`)."""
        return PlantModel(self.config.plant, self.vehicle.aero)


@dataclass
class StudyRun:
    """What every result of a study holds: the controller, the preset and the run (its metrics by name)."""

    controller: str
    preset: str
    run: Any

    @property
    def metrics(self) -> dict[str, float]:
        """The run's metrics by name."""
        return self.run.metrics


def read_config_file(path: str | Path) -> dict[str, Any]:
    """Parse a user config TOML file (errors as ConfigError naming the file: quadctl.files)."""
    from quadctl.files import read_toml

    return read_toml(path, "config file")


def _user_file(path: str | Path) -> dict[str, Any]:
    """A user config file's tables, its plugins imported and its paths made relative to the file."""
    from quadctl.plugins import load_plugin

    p = Path(path)
    raw = read_config_file(p)
    specs = raw.pop("plugins", [])
    if not isinstance(specs, list) or not all(isinstance(x, str) for x in specs):
        raise ConfigError(f"{p}: plugins: expected a list of plugin files or module names, got {specs!r}")
    for i, spec in enumerate(specs):
        try:
            load_plugin(spec, p.resolve().parent)
        except ConfigError as exc:
            raise ConfigError(f"{p}: plugins[{i}]: {exc}") from None
    study = raw.get("study")
    if isinstance(study, dict) and isinstance(study.get("vehicle"), str):
        study["vehicle"] = _relative_to(study["vehicle"], p)
    return raw


def _relative_to(vehicle: str, config_file: Path) -> str:
    """A vehicle named in a config file: a built-in name as it is, a file path relative to the file."""
    from quadctl.params import builtin_vehicles

    if vehicle in builtin_vehicles() or not vehicle:
        return vehicle
    v = Path(vehicle).expanduser()
    return str(v if v.is_absolute() else config_file.resolve().parent / v)


def _vehicle_gains(tables: dict[str, Any], user: Any, vehicle: Vehicle) -> dict[str, dict[str, Any]]:
    """The controllers' tables with the gains of the preset and the defaults carried from the paper's vehicle to
    ``vehicle`` (:mod:`quadctl.vehicle_scaling`); the values the user's file states (``user``, its
    [controllers.NAME] tables) as stated. The tables themselves on the paper's vehicles."""
    from quadctl.controllers import controller_class
    from quadctl.controllers.registry import BUILTIN_CONTROLLERS, CONTROLLERS

    ratios = vehicle_ratios(vehicle)
    if is_reference(ratios):
        return tables
    out = {name: dict(table) for name, table in tables.items()}
    for name in sorted({*BUILTIN_CONTROLLERS, *CONTROLLERS, *tables}):
        config_cls = controller_class(name).Config
        if scaled_fields(config_cls):
            stated = frozenset(user.get(name, {}) if isinstance(user, dict) else ())
            out[name] = scale_gains(config_cls, out.get(name, {}), ratios, stated)
    return out


def load_study(
    preset: str = DEFAULT_PRESET,
    config_file: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
    track_overrides: dict[str, Any] | None = None,
) -> Study:
    """Resolve a preset, then a user config file, then ``overrides`` of [study] (and [track]) fields.

    A ``vehicle`` override (a built-in name or a file relative to the working
    folder) replaces the preset's and the file's. On a vehicle other than the paper's, the controllers'
    gains the preset and the defaults state follow it (:mod:`quadctl.vehicle_scaling`); the file's own stay.
    """
    from quadctl.controllers import controller_class, controller_names, make_controller

    raw = preset_tables(preset)
    user = _user_file(config_file) if config_file is not None else {}
    if config_file is not None:
        raw = merge_tables(raw, user, str(config_file))
    study_raw = dict(raw.get("study", {}))
    study_raw.update({k: v for k, v in (overrides or {}).items() if v is not None})
    cfg = from_dict(StudyConfig, study_raw, where="study")
    track_raw = dict(raw.get("track", {}))
    track_raw.update({k: v for k, v in (track_overrides or {}).items() if v is not None})
    track = from_dict(TrackConfig, track_raw, where="track")
    outer = from_dict(OuterLoopConfig, raw.get("outer_loop", {}), where="outer_loop")
    envelope = from_dict(Envelope, raw.get("envelope", {}), where="envelope")
    torque = from_dict(Torque, raw.get("torque", {}), where="torque")
    reference = from_dict(AttitudeReference, raw.get("reference", {}), where="reference")
    names = controller_names()
    vehicle = resolve_vehicle(cfg.vehicle)
    tables = raw.get("controllers", {})
    prm = vehicle.model_params(cfg.gyro)
    for cname, cvals in tables.items():
        if cname not in names:
            raise ConfigError(f"unknown controller [controllers.{cname}]; allowed: {', '.join(names)}")
        try:  # validated now, not mid-study
            config = from_dict(controller_class(cname).Config, cvals, where=f"controllers.{cname}")
            make_controller(cname, prm, config, vehicle.saturation)
        except ConfigError as exc:
            raise ConfigError(f"{config_file}: {exc}" if config_file is not None else str(exc)) from None
    if track.controller not in names:
        raise ConfigError(f"track.controller {track.controller!r} is unknown; allowed: {', '.join(names)}")
    controllers = _vehicle_gains(tables, user.get("controllers", {}), vehicle)
    return Study(preset=preset, config=cfg, controllers=controllers, vehicle=vehicle, track=track,
                 outer_loop=outer, envelope=envelope, torque=torque, reference=reference)


__all__ = [
    "Study",
    "StudyConfig",
    "StudyRun",
    "TrackConfig",
    "load_study",
    "read_config_file",
]
