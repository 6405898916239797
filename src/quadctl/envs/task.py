"""What an environment flies: the vehicle, the rung of the plant ladder, the timing of actions, the scenario.

Both environments act every ``control_period`` seconds and integrate the plant with RK4
at the simulation step ``dt`` in between (``control_period / dt`` substeps, a whole
number), for episodes of ``duration`` seconds (a whole number of control periods). The
vehicle and the gyroscopic reading are those of a study preset
(:mod:`quadctl.study`, ``corrected`` by default, as ``quadctl attitude``), or ``vehicle``;
``plant`` names the rung of the plant ladder (:mod:`quadctl.plants.ladder`; a scenario's
``plant`` too). On every rung the observation is the Euler view of the plant's state
(:mod:`quadctl.sim.plants`), the state the controllers read.

**Scenarios** are the campaigns' (:mod:`quadctl.campaign.config`): a ``[[scenario]]``
table given as a dict (``{"sensor_noise": {"angles": 0.005}, "delay": 0.002}``; ``name``
optional), a :class:`~quadctl.campaign.config.Scenario`, or the name of a scenario of a
campaign file (``campaign="robustness.toml"``). Every key is read by the campaign's own
reader, so an environment accepts exactly what a campaign does, with the same messages.

**Seeding per episode.** Each episode draws, from the environment's generator
(``reset(seed=...)``), its initial state and then an episode seed; the episode seed
drives every other random draw, as a campaign run's seed does: the sensor noise and wind
streams of :func:`quadctl.disturbances.run_streams` and the sampled plant parameters of
:func:`quadctl.campaign.sampling.draw_parameters` (as sample 0 of the scenario). It is
reported in ``info["episode_seed"]``.

**Actions** are checked before anything is flown (:func:`checked_actions`): a non-finite
entry is refused with a ConfigError (a ValueError), in both tasks and in the vector
environment alike.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Self

import numpy as np

from quadctl.campaign.config import Scenario, load_campaign, scenario_from_table
from quadctl.campaign.sampling import draw_parameters
from quadctl.config import from_dict, param
from quadctl.disturbances import Disturbances, Envelope, run_streams
from quadctl.errors import ConfigError
from quadctl.params import ModelParams
from quadctl.plants.ladder import PLANT_DOC, PLANT_NAMES, PlantModel
from quadctl.presets import DEFAULT_PRESET, PRESETS
from quadctl.study import Study, load_study

#: Relative tolerance of "a whole number of steps".
MULTIPLE_TOLERANCE = 1e-9

#: Upper end (exclusive) of the episode seeds drawn from an environment's generator.
EPISODE_SEEDS = 2**63


def whole_multiple(value: float, unit: float, what: str, of: str) -> int:
    """value / unit when it is a whole number >= 1 (to :data:`MULTIPLE_TOLERANCE`); ConfigError otherwise."""
    n = int(round(value / unit))
    if n < 1 or abs(n * unit - value) > MULTIPLE_TOLERANCE * value:
        raise ConfigError(f"{what} = {value:g} s is not a whole multiple of {of} = {unit:g} s")
    return n


@dataclass(frozen=True)
class EnvTiming:
    """The options every environment has: the plant's step, the control period, the horizon, the vehicle.

    Subclasses are the environments' configs (config sections, :func:`quadctl.config.section`);
    ``WHERE`` names them in messages.
    """

    WHERE: ClassVar[str] = "env"

    dt: float = param(default=1e-3, unit="s", doc="RK4 step of the plant (the simulators' default step)", gt=0.0)
    control_period: float = param(
        default=1e-2, unit="s", doc="time between two actions, a whole multiple of dt (the plant's substeps)", gt=0.0,
    )
    duration: float = param(
        default=10.0, unit="s", doc="episode horizon (truncated after it), a whole multiple of control_period", gt=0.0,
    )
    preset: str = param(
        default=DEFAULT_PRESET, unit="-", doc="study preset: vehicle, gyro reading, controller gains", choices=PRESETS,
    )
    vehicle: str = param(default="", unit="-", doc="built-in vehicle name or vehicle TOML file; '' keeps the preset's")
    plant: str = param(default="euler", unit="-", doc="the rung the environment flies: " + PLANT_DOC,
                       choices=PLANT_NAMES)

    @property
    def substeps(self) -> int:
        """Plant steps per control period."""
        return whole_multiple(self.control_period, self.dt, f"{self.WHERE}.control_period", f"{self.WHERE}.dt")

    @property
    def periods(self) -> int:
        """Control periods per episode."""
        return whole_multiple(
            self.duration, self.control_period, f"{self.WHERE}.duration", f"{self.WHERE}.control_period"
        )

    def check(self, where: str) -> None:  # noqa: ARG002  (the properties name their fields by WHERE)
        """The period is a whole number of steps, the horizon a whole number of periods."""
        _ = self.substeps, self.periods

    @classmethod
    def resolve_options(
        cls, options: dict[str, Any], keywords: tuple[str, ...]
    ) -> tuple[Self, StudyVehicle, Scenario, Envelope]:
        """The config of an environment's keyword ``options`` and the vehicle, scenario and envelope they name.

        Every option but the ``keywords`` is a field of the config (checked; ConfigError naming a bad
        or unknown one); of the keywords, ``scenario`` and ``campaign`` name the scenario
        (:func:`resolve_scenario`) and ``envelope`` the flight envelope (:func:`envelope_from`).
        """
        config = from_dict(cls, {k: v for k, v in options.items() if k not in keywords}, cls.WHERE)
        vehicle = StudyVehicle.of_preset(config.preset, config.vehicle)
        scenario = resolve_scenario(
            options.get("scenario"), options.get("campaign"), config.dt, config.duration, vehicle.design
        )
        if scenario.disturbances.imu is not None:
            raise ConfigError(f"scenario {scenario.name!r}: imu: the environments do not fly an IMU and estimator yet "
                              "(their steps keep no sensor state); allowed: sensor_noise, or no imu table")
        if scenario.plant and "plant" in options and scenario.plant != config.plant:
            raise ConfigError(f"scenario {scenario.name!r}: plant = {scenario.plant!r}, but the environment's plant "
                              f"= {config.plant!r}: give the rung once")
        config = dataclasses.replace(config, plant=scenario.plant or config.plant)
        return config, vehicle, scenario, envelope_from(options.get("envelope"))

    def plant_model(self, vehicle: StudyVehicle) -> PlantModel:
        """The rung the environment flies (``plant``) with the vehicle's rotor aerodynamics."""
        return PlantModel(self.plant, vehicle.study.vehicle.aero)


def nominal_scenario() -> Scenario:
    """The scenario without disturbances: the paper's plant."""
    return Scenario(name="nominal", samples=1, disturbances=Disturbances(), uncertainty=())


def resolve_scenario(
    scenario: Any, campaign: str | Path | None, dt: float, duration: float, design: ModelParams
) -> Scenario:
    """The :class:`Scenario` an environment flies (see the module docstring); ConfigError if unknown."""
    if scenario is None:
        if campaign is not None:
            raise ConfigError("campaign: give scenario = the name of one of its [[scenario]] tables")
        return nominal_scenario()
    if isinstance(scenario, Scenario):
        return _flown_by_an_environment(scenario, "the Scenario")
    if isinstance(scenario, dict):
        return scenario_from_table({"name": "scenario", **scenario}, "scenario", dt, duration, design, timing="env")
    if isinstance(scenario, str):
        if campaign is None:
            raise ConfigError(
                f"scenario {scenario!r} is unknown: give a [[scenario]] table as a dict, a Scenario, "
                "or campaign=FILE naming the campaign file that defines it"
            )
        scenarios = {s.name: s for s in load_campaign(campaign).scenarios}
        if scenario not in scenarios:
            raise ConfigError(f"scenario {scenario!r} is unknown in {campaign}; allowed: {', '.join(scenarios)}")
        return _flown_by_an_environment(scenarios[scenario], f"scenario {scenario!r} of {campaign}")
    raise ConfigError(f"scenario: expected a [[scenario]] table (dict), a Scenario or a name, got {scenario!r}")


def _flown_by_an_environment(scenario: Scenario, what: str) -> Scenario:
    """``scenario``, if an environment can fly it: not an attitude campaign's, whose attitude reference and
    initial state an environment would not fly (ConfigError naming ``what``)."""
    if scenario.attitude is not None:
        raise ConfigError(f"{what} is an attitude campaign's (kind = \"attitude\": an attitude reference and "
                          "initial state); the environments fly the scenarios of track campaigns")
    return scenario


@dataclass(frozen=True)
class StudyVehicle:
    """The study an environment takes its vehicle from, and the design model controllers are built on."""

    study: Study
    design: ModelParams

    @classmethod
    def of_preset(cls, preset: str, vehicle: str) -> StudyVehicle:
        """The preset's vehicle (or ``vehicle``, a built-in name or TOML file, if not '')."""
        study = load_study(preset, overrides={"vehicle": vehicle or None})
        return cls(study, study.vehicle.model_params(study.config.gyro))

    def finite_bounds(self, inputs: slice) -> tuple[np.ndarray, np.ndarray]:
        """The saturation bounds of the ``inputs`` (a slice of U1..U4), which actions are scaled to."""
        lower, upper = (b[inputs] for b in self.study.vehicle.saturation.arrays())
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
            raise ConfigError(
                f"vehicle {self.study.vehicle.name!r}: actions are scaled to the saturation bounds, "
                "which must be finite"
            )
        return lower, upper


def envelope_from(raw: dict[str, Any] | Envelope | None) -> Envelope:
    """The flight envelope (:class:`~quadctl.disturbances.Envelope`) of a dict of its fields, or the default."""
    if isinstance(raw, Envelope):
        return raw
    return from_dict(Envelope, raw or {}, where="envelope")


@dataclass(frozen=True)
class Episode:
    """What one episode draws (module docstring): its seed, plant parameters and sensor-noise generator."""

    seed: int
    plant: ModelParams
    noise_rng: np.random.Generator
    wind_rng: np.random.Generator


def draw_episode(rng: np.random.Generator, scenario: Scenario, design: ModelParams) -> Episode:
    """The random draws of one episode after its initial state, from the environment's generator ``rng``."""
    seed = int(rng.integers(EPISODE_SEEDS))
    plant = design._replace(**draw_parameters(seed, scenario, 0, design)) if scenario.uncertainty else design
    wind_rng, noise_rng = run_streams(seed)
    return Episode(seed, plant, noise_rng, wind_rng)


def option_vector(options: dict[str, Any], key: str, size: int) -> np.ndarray | None:
    """``options[key]`` as ``size`` finite floats, or None if absent; ConfigError naming the option."""
    if key not in options or options[key] is None:
        return None
    v = np.asarray(options[key], dtype=float)
    if v.shape != (size,) or not np.all(np.isfinite(v)):
        raise ConfigError(f"reset option {key!r} must be {size} finite numbers, got {options[key]!r}")
    return v


def checked_actions(action: object, shape: tuple[int, ...]) -> np.ndarray:
    """``action`` as float64 of ``shape`` (one vehicle's (k,) or a vector env's (n, k)), before anything is flown.

    ConfigError (a ValueError) if it is not that many numbers or if an entry is not finite (NaN or an
    infinity: a policy's bug, refused rather than flown; docs/envs.md says why); the environment's state
    is then unchanged and the episode goes on with the next valid action. A finite action outside
    [-1, 1] is clipped: that is the saturation.
    """
    try:
        a = np.asarray(action, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"action: expected {math.prod(shape)} numbers, got {action!r}"[:200]) from None
    if a.size != math.prod(shape):
        raise ConfigError(f"action: expected shape {shape}, got shape {a.shape}")
    a = a.reshape(shape)
    bad = ~np.isfinite(a)
    if bad.any():
        if a.ndim == 1:
            raise ConfigError(f"action {a.tolist()} is not finite; nothing was flown (a NaN or infinite action is "
                              "refused: docs/envs.md)")
        rows = np.flatnonzero(bad.any(axis=1))
        raise ConfigError(f"actions of vehicle(s) {rows[:8].tolist()}{' ...' if rows.size > 8 else ''} are not "
                          f"finite (vehicle {rows[0]}: {a[rows[0]].tolist()}); nothing was flown (a NaN or infinite "
                          "action is refused: docs/envs.md)")
    return a


def check_options(options: dict[str, Any] | None, allowed: tuple[str, ...]) -> dict[str, Any]:
    """The reset options as a dict; ConfigError for an unknown one."""
    options = dict(options or {})
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise ConfigError(f"unknown reset option {unknown[0]!r}; allowed: {', '.join(allowed)}")
    return options


__all__ = [
    "EPISODE_SEEDS",
    "EnvTiming",
    "MULTIPLE_TOLERANCE",
    "Episode",
    "StudyVehicle",
    "check_options",
    "checked_actions",
    "draw_episode",
    "envelope_from",
    "nominal_scenario",
    "option_vector",
    "resolve_scenario",
    "whole_multiple",
]
