"""The attitude task of Section 3.1 as an environment's options: its config, resolved once at make.

Options are the fields of :class:`AttitudeEnvConfig` (keyword arguments of
``gymnasium.make("quadctl/Attitude-v0", ...)``, each checked with its unit and range)
and ``scenario`` / ``campaign`` / ``envelope`` (:mod:`quadctl.envs.task`). The plant is
the attitude subsystem, eqs. (12)-(17): it has no translational state, so the scenarios
that act only through it are refused with their reason (wind acts through the
translational drag; a payload changes the mass, which enters the attitude subsystem only
through U1 = m g): fly them in ``quadctl/Tracking-v0``. Sensor noise (on the
observation: the policy's measurement), control delay, rotors and parameter uncertainty
apply.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from quadctl.campaign.config import Scenario
from quadctl.config import param, section
from quadctl.disturbances import Envelope
from quadctl.envs.task import EnvTiming, StudyVehicle
from quadctl.errors import ConfigError
from quadctl.sim.flight_params import FlightParams, attitude_flight_params


@section("attitude_env")
class AttitudeEnvConfig(EnvTiming):
    """The options of ``quadctl/Attitude-v0``: timing, vehicle, initial states, reference, reward weights."""

    WHERE: ClassVar[str] = "attitude_env"

    initial_angles_deg: tuple[float, ...] = param(
        default=(20.0, 20.0, 20.0), unit="deg",
        doc="initial roll, pitch, yaw drawn uniformly in [-a, a] (Section 3.1: a corner)", length=3, min=0.0,
    )
    initial_rates: tuple[float, ...] = param(
        default=(10.0, 10.0, 10.0), unit="rad/s",
        doc="initial p, q, r drawn uniformly in [-w, w] (Section 3.1: a corner)", length=3, min=0.0,
    )
    reference_deg: tuple[float, ...] = param(
        default=(0.0, 0.0, 0.0), unit="deg", doc="attitude reference (roll, pitch, yaw); Section 3.1 regulates to zero",
        length=3,
    )
    angle_weight: float = param(default=1.0, unit="1/(rad^2 s)", doc="w_x of the reward (quadctl.envs.reward)", min=0.0)
    input_weight: float = param(default=1e-4, unit="1/(N^2 s)", doc="w_u of the reward (U4: 1/(N^2 m^2 s))", min=0.0)
    failure_penalty: float = param(
        default=10.0, unit="-", doc="reward lost once when an episode ends in failure", min=0.0,
    )


#: Keyword arguments of the attitude environments besides the fields of :class:`AttitudeEnvConfig`.
TASK_KEYWORDS: tuple[str, ...] = ("scenario", "campaign", "envelope")


def _attitude_scenario(scenario: Scenario) -> None:
    d = scenario.disturbances
    if d.wind is not None:
        raise ConfigError(
            f"scenario '{scenario.name}'.wind: wind acts through the translational drag, which the attitude "
            "subsystem (eqs. 12-17) does not have; fly it in quadctl/Tracking-v0"
        )
    if d.payload.mass != 0.0:
        raise ConfigError(
            f"scenario '{scenario.name}'.payload: the attitude subsystem (eqs. 12-17) sees the mass only through "
            "U1 = m g; fly a payload step in quadctl/Tracking-v0"
        )


@dataclass(frozen=True)
class AttitudeTask:
    """An attitude environment's resolved options (checked once, at make); ``plant`` the flight record of
    the attitude plant (:func:`~quadctl.sim.flight_params.attitude_flight_params`) on the design model,
    each vehicle flying its own parameters; ``substeps`` plant steps per control period."""

    config: AttitudeEnvConfig
    vehicle: StudyVehicle
    scenario: Scenario
    envelope: Envelope
    lower: np.ndarray
    upper: np.ndarray
    plant: FlightParams
    substeps: int
    periods: int

    @classmethod
    def build(cls, options: dict[str, Any]) -> AttitudeTask:
        """The task of the environment's keyword ``options`` (module docstring); ConfigError naming a bad one."""
        cfg, vehicle, scen, env = AttitudeEnvConfig.resolve_options(options, TASK_KEYWORDS)
        _attitude_scenario(scen)
        design = vehicle.design
        lower, upper = vehicle.finite_bounds(slice(1, 4))
        d = scen.disturbances
        plant = attitude_flight_params(design, vehicle.study.vehicle.saturation, cfg.dt, cfg.periods * cfg.substeps,
                                       1, env, delay=d.delay, motors=d.motors, plant_model=cfg.plant_model(vehicle))
        return cls(cfg, vehicle, scen, env, lower, upper, plant, cfg.substeps, cfg.periods)

    @property
    def steps(self) -> int:
        """Plant steps of a whole episode."""
        return self.periods * self.substeps

    def initial_bounds(self) -> np.ndarray:
        """Half-widths (6,) of the uniform draw of the initial state (rad, rad/s)."""
        return np.concatenate([np.radians(self.config.initial_angles_deg), self.config.initial_rates])

    def reference(self) -> np.ndarray:
        """The angle reference (3,) in rad."""
        return np.radians(self.config.reference_deg)


__all__ = ["TASK_KEYWORDS", "AttitudeEnvConfig", "AttitudeTask"]
