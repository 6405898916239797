"""What a closed-loop flight holds constant: its parameter record, signals and log, built and checked here.

:class:`FlightParams` gathers everything the compiled closed loop
(:mod:`quadctl.sim.closed_loop`) reads besides the controllers' records and
the signals: timing, the plant (with its payload step), the design model the
rotors' allocation uses, sensor noise, control delay, rotors, the flight
envelope, the metric windows and the saturation bounds. Each part is a named
record (:mod:`quadctl.records`), built once by :func:`flight_params` from the
configuration dataclasses and checked against its declaration.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
from numba.extending import register_jitable

from quadctl.actuators import MotorParams, motor_params
from quadctl.disturbances import Disturbances, Envelope, Motors
from quadctl.errors import ConfigError
from quadctl.metrics.flight import MetricWindows, metric_windows
from quadctl.params import AeroRecord, ModelParams, Saturation
from quadctl.plants.ladder import AERO, EULER_PLANT, PlantModel
from quadctl.records import Vec4, as_floats, check_record

#: Inner-loop rate reference: name -> code read by the loop (see :mod:`quadctl.sim.stages`).
RATE_REFERENCES: dict[str, int] = {"zero": 0, "derivative": 1}


class NoiseParams(NamedTuple):
    """Standard deviations of the measurement noise (rad, rad/s, m/s); ``active`` False skips it."""

    active: bool
    angles: float
    rates: float
    velocity: float


class EnvelopeLimits(NamedTuple):
    """Where a flight counts as failed: largest tilt (rad) and squared distance to the reference (m^2)."""

    max_tilt: float
    max_distance2: float


class FlightParams(NamedTuple):
    """The constants of one closed-loop flight (times in s, angles in rad, SI units).

    ``every``: simulation steps per attitude-controller call;
    ``rate_mode``: :data:`RATE_REFERENCES`; ``plant`` the simulated vehicle,
    ``plant_payload`` the same from step ``payload_step`` on (the first step
    with t_k >= the payload's time; n_steps + 1 without a payload); ``design`` the model
    the rotors' allocation uses; ``hover`` the design model's hover command
    (m g, 0, 0, 0), saturated (the delay line's and the rotors' start);
    ``delay_steps`` the control delay in steps; ``lower``, ``upper`` the
    saturation bounds of (U1, U2, U3, U4); ``rung`` the plant ladder's rung the
    flight integrates (:data:`quadctl.plants.ladder.RUNGS`: 0 the paper's Euler
    model) and ``aero`` its rotor aerodynamics (read on rung 3 only).
    """

    dt: float
    n_steps: int
    every: int
    rate_mode: int
    plant: ModelParams
    plant_payload: ModelParams
    payload_step: int
    design: ModelParams
    hover: Vec4
    noise: NoiseParams
    delay_steps: int
    motors: MotorParams
    envelope: EnvelopeLimits
    windows: MetricWindows
    lower: Vec4
    upper: Vec4
    rung: int
    aero: AeroRecord


#: The flat reference of a flight whose loop reads none (the paper's outer loop): one row of zeros.
NO_FLAT = np.zeros((1, 18))
NO_FLAT.flags.writeable = False


class Signals(NamedTuple):
    """The signals of a flight on its grid t_k = k dt (k = 0..n): velocity reference (m/s), reference
    position (m), wind (m/s; zeros for still air, which gives the still-air model to the last bit),
    each (n+1, 3); and the flat reference (n+1, 18) of a stack that closes the position loop itself
    (:meth:`quadctl.trajectories.Trajectory.flat`; :data:`NO_FLAT` for the paper's outer loop)."""

    vref: np.ndarray
    pref: np.ndarray
    wind: np.ndarray
    flat: np.ndarray = NO_FLAT


#: Columns of a flight's log (one packed array, (n+1, 23)): name -> slice.
LOG_COLUMNS: dict[str, slice] = {
    "x": slice(0, 12), "u_cmd": slice(12, 16), "u": slice(16, 20), "att_ref": slice(20, 23)}
LOG_WIDTH = 23


def no_log() -> np.ndarray:
    """The log of a flight that keeps none: one row, a sink the loop writes every sample into."""
    return np.zeros((1, LOG_WIDTH))


def new_log(n_steps: int, extra: int = 0) -> np.ndarray:
    """A log for n_steps steps, not initialised: rows k = 0..n, columns :data:`LOG_COLUMNS`: the state
    (12), the command before saturation (4), the input the plant received (4), the outer loop's attitude
    reference (3); then ``extra`` columns a stage logs (an IMU's estimate, :mod:`quadctl.sensors.stage`).
    The loop writes the rows of the samples it reaches (input rows hold over [t_k, t_k+1); the simulator
    repeats the last one) and the simulator keeps those. (One array, not
    four: measured cheaper to write in the loop; not filled with NaN: 0.2 ms of a 20 s flight.)"""
    return np.empty((n_steps + 1, LOG_WIDTH + extra))


def _first_step_at(time: float, dt: float, n_steps: int) -> int:
    """The first k in 0..n_steps with k dt >= time (n_steps + 1 if none)."""
    k = max(0, math.floor(time / dt) - 1)
    while k <= n_steps and k * dt < time:
        k += 1
    return int(k)


def hover_command(design: ModelParams, saturation: Saturation) -> Vec4:
    """The design model's hover command (m g, 0, 0, 0) in N, N, N, N m, saturated."""
    lower, upper = saturation.arrays()
    return as_floats(np.clip([design.mass * design.gravity, 0.0, 0.0, 0.0], lower, upper))  # type: ignore[return-value]


def flight_params(
    plant: ModelParams,
    design: ModelParams,
    saturation: Saturation,
    dt: float,
    n_steps: int,
    every: int,
    rate_reference: str,
    disturbances: Disturbances,
    envelope: Envelope,
    windows: MetricWindows,
    plant_model: PlantModel = EULER_PLANT,
) -> FlightParams:
    """The :class:`FlightParams` of one flight; ``design`` is the model the controllers were built on, ``plant``
    the vehicle flown on the rung ``plant_model`` (:class:`~quadctl.plants.ladder.PlantModel`, default the
    paper's Euler model).

    A rung-3 flight refuses an external moment (``disturbances.torque``; not modelled on the rotors' input).
    """
    if not isinstance(plant_model, PlantModel):
        raise ConfigError(f"plant_model must be a quadctl.plants.ladder.PlantModel, got {plant_model!r}")
    if plant_model.rung == AERO and disturbances.torque.active:
        raise ConfigError("torque: an external moment is not modelled on plant = 'aero' (rung 3); allowed "
                          "there: none, or plant = 'euler' or 'rigid_body'")
    if rate_reference not in RATE_REFERENCES:
        allowed = ", ".join(RATE_REFERENCES)
        raise ConfigError(f"rate reference {rate_reference!r} is unknown; allowed: {allowed}")
    d = disturbances
    heavier = plant.mass + d.payload.mass
    if not heavier > 0.0:
        raise ConfigError(
            f"payload.mass = {d.payload.mass:g} kg leaves the vehicle of {plant.mass:g} kg with no mass"
        )
    plant = ModelParams(*as_floats(plant))
    noise = d.sensor_noise
    fp = FlightParams(
        dt=float(dt),
        n_steps=int(n_steps),
        every=int(every),
        rate_mode=RATE_REFERENCES[rate_reference],
        plant=plant,
        plant_payload=plant._replace(mass=float(heavier)),
        payload_step=_first_step_at(d.payload.time, dt, n_steps) if d.payload.mass != 0.0 else int(n_steps) + 1,
        design=ModelParams(*as_floats(design)),
        hover=hover_command(design, saturation),
        noise=NoiseParams(bool(noise.active), float(noise.angles), float(noise.rates), float(noise.velocity)),
        delay_steps=d.delay_steps(dt),
        motors=motor_params(d.motors, dt),
        envelope=EnvelopeLimits(math.radians(envelope.max_tilt_deg), float(envelope.max_position_error) ** 2),
        windows=windows,
        lower=as_floats(saturation.lower),  # type: ignore[arg-type]
        upper=as_floats(saturation.upper),  # type: ignore[arg-type]
        rung=plant_model.rung,
        aero=plant_model.aero.record(),
    )
    check_record(fp, "flight")
    return fp


def attitude_flight_params(
    plant: ModelParams, saturation: Saturation, dt: float, n_steps: int, every: int, envelope: Envelope,
    delay: float = 0.0, motors: Motors | None = None, design: ModelParams | None = None,
    plant_model: PlantModel = EULER_PLANT,
) -> FlightParams:
    """The :class:`FlightParams` of the attitude plant (Section 3.1, :mod:`quadctl.sim.plants`).

    U1 is not saturated (the thrust held, +-inf bounds), U2-U4 are; the envelope is the tilt alone.
    ``delay`` (s) and ``motors`` (default: none, ideal) set the control delay and the rotors (sensor
    noise, wind and a payload do not act on the attitude subsystem); ``design`` (default: ``plant``)
    is the model of the rotors' allocation and of the hover command; ``plant_model`` the rung
    (default: the paper's Euler model).
    """
    lower, upper = saturation.arrays()
    bounds = Saturation((-math.inf, *lower[1:]), (math.inf, *upper[1:]))  # type: ignore[arg-type]
    design = plant if design is None else design
    disturbances = Disturbances(delay=delay, motors=Motors() if motors is None else motors)
    fp = flight_params(plant, design, bounds, dt, n_steps, every, "zero", disturbances,
                       Envelope(max_tilt_deg=envelope.max_tilt_deg), metric_windows(0.0), plant_model)
    fp = fp._replace(envelope=fp.envelope._replace(max_distance2=math.inf), hover=hover_command(design, saturation))
    check_record(fp, "flight")
    return fp


@register_jitable
def with_plants(fp, plant, plant_payload):  # noqa: ANN001, ANN201
    """``fp`` flown by the vehicle ``plant``, ``plant_payload`` from the payload step on: a batch's runs of one
    configuration, each with its sampled plant."""
    return FlightParams(
        fp.dt, fp.n_steps, fp.every, fp.rate_mode, plant, plant_payload, fp.payload_step, fp.design, fp.hover,
        fp.noise, fp.delay_steps, fp.motors, fp.envelope, fp.windows, fp.lower, fp.upper, fp.rung, fp.aero,
    )


@register_jitable
def with_plant(fp, plant):  # noqa: ANN001, ANN201
    """``fp`` flown by the vehicle ``plant`` (before and after the payload step): a fleet's vehicles."""
    return with_plants(fp, plant, plant)


_CALM: list[np.ndarray] = [np.zeros((0, 3))]


def still_air(n_samples: int) -> np.ndarray:
    """Zero wind (n_samples, 3) m/s, read-only: one buffer shared by every flight without wind."""
    if _CALM[0].shape[0] < n_samples:
        calm = np.zeros((max(n_samples, 2 * _CALM[0].shape[0]), 3))
        calm.flags.writeable = False
        _CALM[0] = calm
    return _CALM[0][:n_samples]


def checked_wind(w: np.ndarray, t_grid: np.ndarray, model: Any) -> np.ndarray:
    """``w`` as a contiguous float array, if it is the finite (len(t_grid), 3) series a wind model must give."""
    w = np.ascontiguousarray(w, dtype=float)
    if w.shape != (t_grid.size, 3) or not np.all(np.isfinite(w)):
        raise ConfigError(f"wind model {type(model).__name__} must give finite ({t_grid.size}, 3) velocities")
    return w


def sample_wind(disturbances: Disturbances, t_grid: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The wind (n+1, 3) in m/s on ``t_grid`` (zeros without wind)."""
    wind = disturbances.wind
    if wind is None:
        return still_air(t_grid.size)
    if not hasattr(wind, "sample"):
        raise ConfigError(f"disturbances.wind must be a wind model with .sample(t_grid, rng), got {wind!r}")
    return checked_wind(wind.sample(t_grid, rng), t_grid, wind)


#: How many grids of reference signals :func:`grid_reference` keeps, and the longest it keeps (samples).
REFERENCE_CACHE, REFERENCE_CACHE_SAMPLES = 4, 2**18
_REFERENCES: OrderedDict[Any, tuple[np.ndarray, np.ndarray]] = OrderedDict()
_REFERENCES_LOCK = threading.Lock()


def _cache_key(trajectory: object, dt: float, n_steps: int) -> tuple[object, float, int] | None:
    """The key of a trajectory's grid: only a frozen dataclass is a value (another object may change)."""
    params = getattr(trajectory, "__dataclass_params__", None)
    if params is None or not params.frozen or n_steps + 1 > REFERENCE_CACHE_SAMPLES:
        return None
    try:
        return (trajectory, float(dt), int(n_steps)) if hash(trajectory) is not None else None
    except TypeError:  # a field that is not hashable (an array)
        return None


def _kept(store: OrderedDict[Any, Any], key: Any, make: Callable[[], Any]) -> Any:
    """``store[key]``, made by ``make()`` the first time and kept (the last :data:`REFERENCE_CACHE` keys; a None
    key is never kept)."""
    with _REFERENCES_LOCK:
        cached = store.get(key) if key is not None else None
        if cached is not None:
            store.move_to_end(key)
            return cached
    value = make()
    if key is not None:
        with _REFERENCES_LOCK:
            store[key] = value
            while len(store) > REFERENCE_CACHE:
                store.popitem(last=False)
    return value


def grid_reference(trajectory: object, dt: float, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`reference_signals` of ``trajectory`` on the grid t_k = k dt, k = 0..n_steps, read-only.

    The grids of the last :data:`REFERENCE_CACHE` trajectories that are values (the built-in helices and
    other frozen dataclasses; up to :data:`REFERENCE_CACHE_SAMPLES` samples) are kept: the flights of
    one trajectory (a study's controllers, a tuner's held-out flights) sample it once, not each
    (2-3 ms of a 20 s helix at 1 ms, a quarter of the flight).
    """
    def make() -> tuple[np.ndarray, np.ndarray]:
        vref, pref = reference_signals(trajectory, np.arange(n_steps + 1) * dt)
        vref.flags.writeable = pref.flags.writeable = False
        return vref, pref

    grids: tuple[np.ndarray, np.ndarray] = _kept(_REFERENCES, _cache_key(trajectory, dt, n_steps), make)
    return grids


_FLATS: OrderedDict[Any, np.ndarray] = OrderedDict()


def flat_reference(trajectory: Any, dt: float, n_steps: int) -> np.ndarray:
    """The flat outputs (n+1, 18) of ``trajectory`` on the grid t_k = k dt, checked finite, read-only; kept
    for the trajectories that are values as :func:`grid_reference` keeps their grids (a 20 s helix at 1 ms
    costs 4 ms to sample, a third of its SE(3) flight)."""
    def make() -> np.ndarray:
        t_grid = np.arange(n_steps + 1) * dt
        f = np.ascontiguousarray(trajectory.flat(t_grid), dtype=float)
        if f.shape != (t_grid.size, 18) or not np.all(np.isfinite(f)):
            raise ConfigError(f"trajectory {trajectory.name!r} must give finite ({t_grid.size}, 18) flat outputs")
        f.flags.writeable = False
        return f

    flat: np.ndarray = _kept(_FLATS, _cache_key(trajectory, dt, n_steps), make)
    return flat


def reference_signals(trajectory: Any, t_grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(velocity (n+1, 3) m/s, position (n+1, 3) m) of ``trajectory`` on ``t_grid``, checked finite."""
    v = np.ascontiguousarray(trajectory.velocity(t_grid), dtype=float)
    p = np.ascontiguousarray(trajectory.position(t_grid), dtype=float)
    n = t_grid.size
    if v.shape != (n, 3) or p.shape != (n, 3) or not (np.all(np.isfinite(v)) and np.all(np.isfinite(p))):
        raise ConfigError(f"trajectory {trajectory.name!r} must give finite ({n}, 3) velocities and positions")
    return v, p


__all__ = [
    "RATE_REFERENCES",
    "EnvelopeLimits",
    "FlightParams",
    "LOG_COLUMNS",
    "LOG_WIDTH",
    "NO_FLAT",
    "NoiseParams",
    "REFERENCE_CACHE",
    "REFERENCE_CACHE_SAMPLES",
    "Signals",
    "attitude_flight_params",
    "checked_wind",
    "flat_reference",
    "flight_params",
    "grid_reference",
    "hover_command",
    "new_log",
    "no_log",
    "reference_signals",
    "sample_wind",
    "still_air",
    "with_plant",
    "with_plants",
]
