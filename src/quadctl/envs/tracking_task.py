"""The tracking task of Section 3.2 as an environment's options: its config, resolved once at make.

Options are the fields of :class:`TrackingEnvConfig` (keyword arguments of
``gymnasium.make("quadctl/Tracking-v0", ...)``), ``trajectory`` (a built-in name, a CSV
file or a :class:`~quadctl.trajectories.Trajectory`: the helices of eqs. (62)-(64) and
user trajectories) and ``scenario`` / ``campaign`` / ``envelope``
(:mod:`quadctl.envs.task`): every scenario of a campaign applies (wind and Dryden
turbulence, payload, parameter uncertainty, sensor noise, control delay, rotors).

**Action modes.** ``"attitude"`` (default): the action is the outer loop's output,
(U1, phi_ref, theta_ref, psi_ref), U1 scaled to its saturation bounds and each angle to
[-``max_reference_deg``, ``max_reference_deg``]; the ``controller`` (any registered
attitude law with a compiled step, with the preset's gains: the built-ins pid, lqr, fl,
smc, geometric, indi, px4; Section 3.2 flies smc) tracks that attitude inside the period
at its own rate. A control stack named there (``se3``) flies its attitude part, the SO(3)
law with its k_R, k_Omega, under the action's attitude reference: its position part is
the policy's job. ``"inputs"``: the action is (U1, U2, U3, U4), each scaled to its
saturation bounds, the policy being the whole controller
(:class:`quadctl.envs.policies.StackPolicy` flies any stack, se3 or the paper's outer
loop around an attitude law, there).

**Reward** per control period: -(w_v sum |v_ref - v|^2 + w_p sum |p - p_ref|^2) dt over
the period's samples, the flight metrics' accumulators of the velocity error (m/s) and
the distance to the reference position (m) (:data:`quadctl.metrics.flight.FLIGHT_METRICS`:
``velocity_rms_flight`` and ``position_error_rms`` are their root means), minus
``failure_penalty`` once when the flight fails.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from quadctl.campaign.config import Scenario
from quadctl.config import param, section
from quadctl.controllers import make_controller
from quadctl.controllers.base import AttitudeController
from quadctl.disturbances import Envelope
from quadctl.envs.task import EnvTiming, StudyVehicle
from quadctl.errors import ConfigError
from quadctl.metrics.flight import DEFAULT_TRANSIENT_S, metric_windows
from quadctl.sim.common import controller_steps
from quadctl.sim.flight_params import FlightParams, flight_params, reference_signals
from quadctl.trajectories import Trajectory, resolve_trajectory

#: The action modes of the tracking environment.
ACTION_MODES: tuple[str, ...] = ("attitude", "inputs")


@section("tracking_env")
class TrackingEnvConfig(EnvTiming):
    """The options of ``quadctl/Tracking-v0``: timing, vehicle, reference, action mode, reward weights."""

    WHERE: ClassVar[str] = "tracking_env"

    duration: float = param(
        default=20.0, unit="s", doc="episode horizon (truncated after it), a whole multiple of control_period", gt=0.0,
    )
    trajectory: str = param(
        default="helix", unit="-", doc="reference: a built-in trajectory (quadctl trajectories) or a CSV file",
    )
    action_mode: str = param(
        default="attitude", unit="-", doc="what the action is (module docstring)", choices=ACTION_MODES,
    )
    controller: str = param(
        default="smc", unit="-",
        doc="attitude controller of the attitude mode (compiled: pid, lqr, fl, smc, geometric, indi, px4; se3 flies "
        "its SO(3) attitude part)",
    )
    max_reference_deg: float = param(
        default=45.0, unit="deg", doc="largest attitude reference an action in [-1, 1] gives (attitude mode)", gt=0.0,
        max=85.0,
    )
    velocity_weight: float = param(default=1.0, unit="s/m^2", doc="w_v of the reward", min=0.0)
    position_weight: float = param(default=0.1, unit="1/(m^2 s)", doc="w_p of the reward", min=0.0)
    failure_penalty: float = param(
        default=10.0, unit="-", doc="reward lost once when an episode ends in failure", min=0.0,
    )
    transient_s: float = param(
        default=DEFAULT_TRANSIENT_S, unit="s", doc="time after which the flight metrics judge velocity errors settled",
        min=0.0,
    )


#: Keyword arguments of the tracking environment besides the fields of :class:`TrackingEnvConfig`.
TRACKING_KEYWORDS: tuple[str, ...] = ("trajectory", "scenario", "campaign", "envelope")


@dataclass(frozen=True)
class TrackingTask:
    """A tracking environment's resolved options (checked once, at make).

    ``action_lower``, ``action_upper`` (4,) what the actions -1 and 1 scale to, in N and rad
    (attitude mode) or N, N, N, N m (inputs mode); ``vref``, ``pref`` (n+1, 3) the
    reference on the plant's grid; ``nominal`` the flight parameters of the design plant.
    """

    config: TrackingEnvConfig
    vehicle: StudyVehicle
    trajectory: Trajectory
    scenario: Scenario
    envelope: Envelope
    controller: AttitudeController
    substeps: int
    periods: int
    action_lower: np.ndarray
    action_upper: np.ndarray
    vref: np.ndarray
    pref: np.ndarray
    nominal: FlightParams

    @classmethod
    def build(cls, options: dict[str, Any]) -> TrackingTask:
        """The task of the environment's keyword ``options`` (module docstring); ConfigError naming a bad one.

        The ``trajectory`` option may also be a :class:`~quadctl.trajectories.Trajectory`.
        """
        cfg, vehicle, scen, env = TrackingEnvConfig.resolve_options(options, TRACKING_KEYWORDS)
        trajectory = options.get("trajectory")
        design = vehicle.design
        saturation = vehicle.study.vehicle.saturation
        traj = resolve_trajectory(cfg.trajectory if trajectory is None else trajectory)
        controller = make_controller(
            cfg.controller, design, vehicle.study.controller_config(cfg.controller), saturation)
        every = controller_steps(controller, cfg.dt)
        controller.reset(every * cfg.dt)
        if controller.kernel() is None:
            raise ConfigError(
                f"tracking_env.controller: {cfg.controller!r} has no compiled step; the tracking environment flies "
                "pid, lqr, fl, smc, geometric, indi, px4, se3 or another compiled controller"
            )
        substeps, periods = cfg.substeps, cfg.periods
        n = periods * substeps
        fp = flight_params(design, design, saturation, cfg.dt, n, every, "zero", scen.disturbances, env,
                           metric_windows(cfg.transient_s))
        lower, upper = vehicle.finite_bounds(slice(0, 4))
        if cfg.action_mode == "attitude":
            angle = math.radians(cfg.max_reference_deg)
            lower = np.array([lower[0], -angle, -angle, -angle])
            upper = np.array([upper[0], angle, angle, angle])
        vref, pref = reference_signals(traj, np.arange(n + 1) * cfg.dt)
        return cls(cfg, vehicle, traj, scen, env, controller, substeps, periods, lower, upper, vref, pref, fp)

    @property
    def steps(self) -> int:
        """Plant steps of a whole episode."""
        return self.periods * self.substeps


__all__ = ["ACTION_MODES", "TRACKING_KEYWORDS", "TrackingEnvConfig", "TrackingTask"]
