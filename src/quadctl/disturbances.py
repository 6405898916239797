"""Disturbances, faults and sensor models of the robustness campaigns (issue 5).

Each is a frozen config dataclass (units, ranges and defaults declared with
:func:`quadctl.config.param`); the default of every field leaves the plant as
in the paper, so a :class:`Disturbances` with no fields set reproduces the
closed loop of Section 3.2 exactly.

* wind (:mod:`quadctl.wind`): acts through the drag model,
  m R'' = m g e_Z - K_d^L (R' - V_wind) - T_L (0, 0, U1);
* payload: a mass step at a given time (pick-up > 0, drop < 0), a point mass
  at the centre of mass (inertias unchanged);
* sensor noise: white Gaussian noise added to what the controllers measure
  (Euler angles, body rates, velocity), drawn at every controller call;
* IMU and estimator (:mod:`quadctl.sensors`): the attitude controller sees a Mahony filter's
  estimate from a gyroscope, an accelerometer and a heading sensor with noise and bias instead
  of the attitude (``imu``, None: none; ``estimator`` its gains); it replaces sensor noise, so
  the two are refused together;
* control delay: the plant receives the command computed ``delay`` seconds
  earlier (a whole number of steps);
* motors: first-order lag of the rotor speeds with time constant ``tau``,
  rotor-speed limits applied to the speeds (not to U), and a loss of
  effectiveness of one rotor (its thrust and drag torque scaled by a factor
  from a given time on);
* torque: an external moment on the body (N m, body axes), a step or a
  sinusoid from a given time on, added to the rotors' moments in eqs.
  (12)-(14) (as L U2, L U3, U4 are: the plant's roll and pitch inputs grow
  by M_x / L, M_y / L and its yaw input by M_z, after the saturation and the
  rotors, which do not see it): what an attitude law must reject.

How the closed loop applies each one (:mod:`quadctl.sim.closed_loop`) is
stated there; the rotor model is :mod:`quadctl.actuators`. Random draws
(wind, noise) come from the run's seed only, through :func:`run_streams`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadctl.config import param, section
from quadctl.errors import ConfigError
from quadctl.sensors.estimators import Estimator
from quadctl.sensors.imu import Imu

#: Relative tolerance on "the delay is a whole number of steps".
DELAY_TOLERANCE = 1e-9


@section("payload")
class Payload:
    """A mass step: ``mass`` kg added (pick-up, > 0) or removed (drop, < 0) at ``time`` s."""

    time: float = param(default=5.0, unit="s", doc="time of the pick-up or drop", min=0.0)
    mass: float = param(default=0.0, unit="kg", doc="mass added (> 0) or dropped (< 0); 0 disables")


@section("sensor_noise")
class SensorNoise:
    """Standard deviations of white measurement noise, per controller call."""

    angles: float = param(default=0.0, unit="rad", doc="on phi, theta, psi", min=0.0)
    rates: float = param(default=0.0, unit="rad/s", doc="on p, q, r", min=0.0)
    velocity: float = param(default=0.0, unit="m/s", doc="on X', Y', Z' (the outer loop's measurement)", min=0.0)

    @property
    def active(self) -> bool:
        """True when any standard deviation is > 0."""
        return self.angles > 0.0 or self.rates > 0.0 or self.velocity > 0.0


@section("motors")
class Motors:
    """Rotor dynamics and faults; the defaults are the paper's ideal rotors.

    The model is :mod:`quadctl.actuators`: rotor-speed commands limited to [w_min, w_max], a
    first-order lag of time constant tau, and from failure_time on the thrust and drag torque of
    failed_rotor scaled by effectiveness.
    """

    tau: float = param(
        default=0.0, unit="s", doc="time constant of the first-order rotor-speed lag; 0: no lag", min=0.0,
    )
    w_min: float = param(default=0.0, unit="rad/s", doc="lowest rotor speed", min=0.0)
    w_max: float = param(default=0.0, unit="rad/s", doc="highest rotor speed; 0: unlimited", min=0.0)
    failed_rotor: int = param(default=0, unit="-", doc="rotor (1-4) that loses effectiveness; 0: none", min=0, max=4)
    effectiveness: float = param(
        default=1.0, unit="-", doc="thrust and drag-torque factor of the failed rotor", min=0.0, max=1.0,
    )
    failure_time: float = param(default=0.0, unit="s", doc="time the loss of effectiveness starts", min=0.0)


#: Names accepted by :attr:`Torque.kind`.
TORQUE_KINDS: tuple[str, ...] = ("step", "sine")


@section("torque")
class Torque:
    """An external body moment from ``start`` on: a step of ``amplitude``, or ``amplitude`` sin(w (t - start))."""

    kind: str = param(default="step", unit="-", doc="'step' or 'sine'", choices=TORQUE_KINDS)
    amplitude: tuple[float, ...] = param(
        default=(0.0, 0.0, 0.0), unit="N m", doc="moment about the body axes x, y, z; zero disables", length=3,
    )
    start: float = param(default=0.0, unit="s", doc="time the moment starts", min=0.0)
    frequency: float = param(default=1.0, unit="rad/s", doc="angular frequency w of a 'sine'", gt=0.0)

    @property
    def active(self) -> bool:
        """Whether the moment is ever non-zero."""
        return any(a != 0.0 for a in self.amplitude)


@section("envelope")
class Envelope:
    """Limits beyond which a run counts as failed (besides a non-finite state or |theta| -> 90 deg)."""

    max_tilt_deg: float = param(
        default=85.0, unit="deg",
        doc="largest |phi| or |theta| (the attitude study from +-60 deg and +-10 rad/s reaches 80); up to 180, "
        "which a rigid-body plant (plant = 'rigid_body', 'aero') needs to fly through 90 deg of pitch",
        gt=0.0, max=180.0,
    )
    max_position_error: float = param(default=20.0, unit="m", doc="largest distance to the reference position", gt=0.0)


@dataclass(frozen=True)
class Disturbances:
    """Everything a campaign scenario adds to the nominal closed loop."""

    wind: Any = None  # a quadctl.wind model (has .sample(t_grid, rng)), or None
    payload: Payload = field(default_factory=Payload)
    sensor_noise: SensorNoise = field(default_factory=SensorNoise)
    delay: float = 0.0  # s, control delay; a whole number of steps
    motors: Motors = field(default_factory=Motors)
    torque: Torque = field(default_factory=Torque)
    imu: Imu | None = None  # an IMU and attitude estimator in the loop (quadctl.sensors), or None
    estimator: Estimator = field(default_factory=Estimator)

    def __post_init__(self) -> None:
        """Refuse an IMU with sensor noise (the IMU replaces it) and estimator gains without an IMU."""
        if self.imu is not None and not isinstance(self.imu, Imu):
            raise ConfigError(f"disturbances.imu must be a quadctl.sensors.imu.Imu or None, got {self.imu!r}")
        if self.imu is not None and self.sensor_noise.active:
            raise ConfigError("imu and sensor_noise: give one; with an IMU the controllers see its estimate, "
                              "the outer loop the true velocity (allowed: imu alone, or sensor_noise alone)")
        if self.imu is None and self.estimator != Estimator():
            raise ConfigError("estimator: its gains act on an IMU's readings; give imu too (e.g. imu = {})")

    def delay_steps(self, dt: float) -> int:
        """The control delay as a whole number of simulation steps of dt (s); ConfigError otherwise."""
        if not np.isfinite(self.delay) or self.delay < 0.0:
            raise ConfigError(f"disturbances.delay must be a finite number of seconds >= 0, got {self.delay!r}")
        steps = int(round(self.delay / dt))
        if abs(steps * dt - self.delay) > DELAY_TOLERANCE * max(self.delay, dt):
            raise ConfigError(
                f"disturbances.delay = {self.delay:g} s is not a whole number of steps of dt = {dt:g} s"
            )
        return steps


def run_streams(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """The independent random streams of one run from its ``seed`` (an integer >= 0).

    Returns (the generator that samples the wind, the generator of the sensor
    noise drawn inside the loop), the two children of
    ``numpy.random.SeedSequence(seed)`` (PCG64 generators): the same seed gives
    the same wind and noise, whatever else runs in the same batch or thread.
    numba's compiled loop draws from the noise generator with NumPy's own
    algorithms (ziggurat normals), so the compiled and Python engines draw the
    same numbers.
    """
    check_seed(seed)
    wind_seq, noise_seq = np.random.SeedSequence(int(seed)).spawn(2)
    return np.random.default_rng(wind_seq), np.random.default_rng(noise_seq)


def check_seed(seed: int) -> None:
    """ConfigError unless ``seed`` is an integer >= 0 (a run's seed)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"a run's seed must be an integer >= 0, got {seed!r}")


#: The generator of the runs that draw no random number (no wind model, no sensor noise). The loop
#: takes a generator but draws from it only with sensor noise, so those runs share this one instead of
#: each building its own two (about 80 us per run, 1-2 % of a batched 20 s flight); nothing draws from it.
IDLE_STREAM: np.random.Generator = np.random.default_rng(0)


__all__ = [
    "DELAY_TOLERANCE",
    "IDLE_STREAM",
    "Disturbances",
    "Envelope",
    "Motors",
    "Payload",
    "SensorNoise",
    "check_seed",
    "run_streams",
]
