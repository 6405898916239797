"""Margins files: which controllers, on which flights, searched along which axes (docs/margins.md).

::

    [margins]
    name = "example"                  # default output folder: quadctl-out/margins/NAME
    controllers = ["lqr", "smc"]      # required: registered controller names
    plugins = []                      # optional: plugin files (relative to this file) or modules
    preset = "corrected"              # vehicle, gyroscopic reading, gains, outer loop (as a campaign's)
    trajectory = "helix"              # a built-in name or a CSV file (relative to this file)
    plant = "euler"                   # the plant ladder's rung the flights fly (quadctl.plants.ladder)
    duration = 2.0                    # s, each flight
    dt = 0.005                        # s
    transient_s = 0.5                 # s
    seed = 1                          # root of the base scenario's draws (common random numbers)
    p = 0.9                           # the success level whose crossing is the margin
    confidence = 0.95                 # of the margin's interval
    samples = 12                      # flights per batch at a level
    max_samples = 96                  # most flights at one level
    budget = 1000                     # most flights of one (controller, axis) search

    [envelope]                        # the failure limits, as a campaign's
    max_tilt_deg = 60.0

    [outer_loop]                      # the outer loop's gains on top of the preset's, as a campaign's
    [controllers.lqr]                 # gains on top of the preset's, as a campaign's
    [controllers.smc]                 # or a tuning's front point at a budget (quadctl tune's output folder),
    from_tune = "quadctl-out/tune/fair"   # its gains then the table's other keys on top; a tracking tuning's
    budget = 2.0                      # point's outer_loop table: the outer loop smc's flights fly with
    [controllers.lqr.outer_loop]      # optional: lqr's own outer loop, on top of [outer_loop] (or of its point's)

    [success]                         # optional metric thresholds: a flight succeeds if its status is ok
    position_error_max = 0.5          # and each metric is <= its bound

    [base]                            # the base scenario: the randomness every level is flown with
    sensor_noise = { angles = 0.002 } # any table of a campaign's [[scenario]] (no name, no samples)
    uncertainty.Ix = { dist = "uniform", low = 0.9, high = 1.1, relative = true }

    [[axis]]
    kind = "torque"                   # one of AXIS_KINDS
    name = "roll-torque"              # optional, default the kind; unique
    range = [0.0, 3.0]                # [low, high] in the kind's unit, low < high
    direction = [1.0, 0.0, 0.0]       # torque and wind_speed: the body (torque) or inertial (wind) axis
    start = 0.0                       # torque, payload, rotor_loss: s, when it starts
    parameter = "payload.mass"        # parameter: the dotted path of the number raised in [base]
    unit = "kg"                       # parameter: its unit, for the outputs
    p = 0.9                           # optional: this axis's success level (default margins.p)
    tolerance = 0.05                  # the width of the final bracket (default: a 32nd of the range)

Every key is declared once (:class:`MarginsSettings`, :class:`AxisSettings`, the campaign's sections
for the tables it shares); every error is one :class:`~quadctl.errors.ConfigError` naming the file
and the field, raised before anything runs.

**What an axis changes.** At intensity x each axis replaces its part of the base scenario and keeps
the rest (:data:`AXIS_KINDS`): ``wind_speed`` the mean wind (a constant wind of x m/s along
``direction``, or the mean of the base's gust or Dryden model), ``payload`` the payload (x times the
design mass picked up at ``start``), ``inertia_scale`` and ``mass_scale`` the plant's inertias or mass
(x times each draw; the controllers keep the nominal design), ``delay`` the control delay (x s, on the
grid of dt), ``motor_tau`` the rotors' time constant, ``rotor_loss`` the loss of effectiveness x of
rotor ``rotor`` from ``start`` on, ``torque`` a constant body moment of x N m about ``direction`` from
``start`` on; ``gust_amplitude`` the amplitude of the base's gust (x m/s along ``direction``),
``dryden_intensity`` the W20 of the base's Dryden model (its low-altitude intensities at W20 = x),
``sensor_noise`` x times the base's noise standard deviations, ``gain`` x times every rotor's
effectiveness (:func:`with_gain`: the plant's parameters such that each input acts x times as much),
``parameter`` the number at a dotted path of the [base] table (the scenario resolved again at each level).
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadctl.campaign.config import (
    NAME_PATTERN,
    NUMERIC_RESULTS,
    SCENARIO_TABLES,
    Campaign,
    Scenario,
    check_flights,
    check_name,
)
from quadctl.config import from_dict, param, section, to_dict
from quadctl.disturbances import Disturbances, Payload, Torque
from quadctl.errors import ConfigError
from quadctl.margins.search import SearchSettings
from quadctl.margins.stats import flights_to_certify
from quadctl.params import ModelParams
from quadctl.plants.ladder import PLANT_DOC, PLANT_NAMES
from quadctl.presets import DEFAULT_PRESET, PRESETS
from quadctl.sim.flight_params import RATE_REFERENCES
from quadctl.sim.spec import RunSpec
from quadctl.tuning.gains import TUNE_KEYS, tuned_gains, uses_tuning
from quadctl.tuning.space import OUTER_LOOP

#: Top-level tables of a margins file.
TABLES: tuple[str, ...] = ("margins", "envelope", "outer_loop", "controllers", "success", "base", "axis")
#: Keys of the [base] table: a campaign scenario's, without its name and samples.
BASE_KEYS: tuple[str, ...] = (*SCENARIO_TABLES, "delay", "event")
#: The default tolerance of an axis: this fraction of its range.
DEFAULT_TOLERANCE = 1.0 / 32.0


@dataclass(frozen=True)
class AxisKind:
    """An intensity a margin is searched along: its unit, meaning, the values it may take (``minimum``, strictly
    above it if not ``closed``, up to ``maximum``) and the axis keys it reads besides the common ones."""

    name: str
    unit: str
    doc: str
    minimum: float
    closed: bool = True
    maximum: float = math.inf
    keys: tuple[str, ...] = ()

    def allowed(self) -> str:
        """The values of the kind, in words: '>= 0 m/s', 'from 0 to 1'."""
        if math.isfinite(self.maximum):
            return f"from {self.minimum:g} to {self.maximum:g} ({self.unit})"
        return f"{'>=' if self.closed else '>'} {self.minimum:g} ({self.unit})"

    def admits(self, value: float) -> bool:
        """Whether ``value`` is one of the kind's."""
        above = value >= self.minimum if self.closed else value > self.minimum
        return above and value <= self.maximum


#: The axes a margin can be searched along, by name.
AXIS_KINDS: dict[str, AxisKind] = {k.name: k for k in (
    AxisKind("wind_speed", "m/s", "a steady wind of this speed along `direction` (the mean of the base's wind model)",
             0.0, keys=("direction",)),
    AxisKind("payload", "-", "a payload of this fraction of the design mass, picked up at `start`", 0.0,
             keys=("start",)),
    AxisKind("inertia_scale", "-", "the plant's Ix, Iy, Iz times this (the controllers keep the design's)", 0.0,
             closed=False),
    AxisKind("mass_scale", "-", "the plant's mass times this (the controllers keep the design's)", 0.0, closed=False),
    AxisKind("delay", "s", "the control delay, a whole number of steps of dt", 0.0),
    AxisKind("motor_tau", "s", "the time constant of the rotors' first-order speed lag", 0.0),
    AxisKind("rotor_loss", "-", "the loss of effectiveness of rotor `rotor` from `start` on (1 - effectiveness)",
             0.0, maximum=1.0, keys=("rotor", "start")),
    AxisKind("torque", "N m", "a constant body moment about `direction` from `start` on", 0.0,
             keys=("direction", "start")),
    AxisKind("gust_amplitude", "m/s", "the amplitude of the base's 1-cosine gust, along `direction` (its shape, "
             "start and mean wind kept)", 0.0, keys=("direction",)),
    AxisKind("dryden_intensity", "m/s", "W20 of the base's Dryden turbulence: its intensities the MIL-F-8785C "
             "low-altitude ones at this W20 (its scale lengths and mean wind kept)", 0.0),
    AxisKind("sensor_noise", "-", "the base's sensor-noise standard deviations (angles, rates, velocity) times "
             "this", 0.0),
    AxisKind("gain", "-", "every rotor's thrust and drag-torque effectiveness times this: each input's effect on "
             "the vehicle, the whole loop's gain", 1.0),
    AxisKind("parameter", "as `unit`", "the number at the dotted path `parameter` of the [base] table (e.g. "
             "'payload.mass', 'wind.mean_wind.0')", -math.inf, keys=("parameter", "unit")),
)}

#: Keys every [[axis]] may give.
AXIS_COMMON_KEYS: tuple[str, ...] = ("kind", "name", "range", "p", "tolerance")


def _check_p(p: float, where: str) -> None:
    if not 0.0 < p < 1.0:
        raise ConfigError(f"{where}: expected a success level strictly between 0 and 1, got {p!r}")


# --------------------------------------------------------------------------- [margins]
@section("margins")
class MarginsSettings:
    """The ``[margins]`` table: the controllers, their flights, the success level and how the searches sample."""

    name: str = param(default="margins", unit="-", doc="name of the study (default output folder "
                      "quadctl-out/margins/NAME)")
    controllers: tuple[str, ...] = param(default=("lqr",), unit="-", doc="attitude controllers whose margins are "
                                         "searched (registered names)")
    plugins: tuple[str, ...] = param(default=(), unit="-", doc="plugin files (relative to the margins file) or "
                                     "modules that register controllers")
    preset: str = param(default=DEFAULT_PRESET, unit="-", doc="study preset: vehicle, gyro reading, gains, outer "
                        "loop", choices=PRESETS)
    vehicle: str = param(default="", unit="-", doc="built-in vehicle name or TOML file (relative to the margins "
                         "file); '' keeps the preset's")
    trajectory: str = param(default="helix", unit="-", doc="velocity reference: a built-in name or a CSV file "
                            "(relative to the margins file)")
    plant: str = param(default=PLANT_NAMES[0], unit="-", doc="the flights' " + PLANT_DOC, choices=PLANT_NAMES)
    duration: float = param(default=2.0, unit="s", doc="simulated time of each flight", gt=0.0)
    dt: float = param(default=0.002, unit="s", doc="RK4 integration step, and the outer loop's period", gt=0.0)
    transient_s: float = param(default=0.5, unit="s", doc="time after which velocity errors are judged settled",
                               min=0.0)
    rate_reference: str = param(default="zero", unit="-", doc="inner-loop rate reference (quadctl.sim.closed_loop)",
                                choices=tuple(RATE_REFERENCES))
    seed: int = param(default=0, unit="-", doc="root of the base scenario's draws, shared by every level and "
                      "controller (common random numbers)", min=0)
    p: float = param(default=0.9, unit="-", doc="success level: the margin is the intensity where the success "
                     "probability falls below it (each axis may set its own)", gt=0.0)
    confidence: float = param(default=0.95, unit="-", doc="confidence of each margin's interval", gt=0.5, max=0.999)
    samples: int = param(default=12, unit="-", doc="flights of a batch at one level (a level unsure of its "
                         "verdict gets another batch)", min=1, max=10**5)
    max_samples: int = param(default=96, unit="-", doc="most flights at one level", min=1, max=10**6)
    budget: int = param(default=1000, unit="-", doc="most flights of one (controller, axis) search", min=1,
                        max=10**8)

    def check(self, where: str) -> None:
        """A plain name, a usable horizon, registered controllers, p in (0, 1), samples <= max_samples."""
        if not self.controllers:
            raise ConfigError(f"{where}.controllers: expected at least one controller name")
        check_flights(where, self.name, self.duration, self.dt, self.transient_s, self.controllers)
        _check_p(self.p, f"{where}.p")
        if self.samples > self.max_samples:
            raise ConfigError(f"{where}.samples = {self.samples} must not exceed {where}.max_samples = "
                              f"{self.max_samples}")


# --------------------------------------------------------------------------- [[axis]]
@section("axis")
class AxisSettings:
    """One ``[[axis]]``: the intensity raised, its range, its success level and the search's tolerance."""

    kind: str = param(default="wind_speed", unit="-", doc="what is raised (quadctl.margins.config.AXIS_KINDS)",
                      choices=tuple(AXIS_KINDS))
    name: str = param(default="", unit="-", doc="the axis's name in the outputs, unique; '' the kind")
    range: tuple[float, ...] = param(default=(0.0, 10.0), unit="unit of the kind", doc="[low, high] of the "
                                     "intensity, low < high", length=2)
    p: float = param(default=0.9, unit="-", doc="success level of this axis (default margins.p)", gt=0.0)
    tolerance: float = param(default=0.0, unit="unit of the kind", doc="the search ends when its bracket is at "
                             "most this wide; 0: a 32nd of the range", min=0.0)
    direction: tuple[float, ...] = param(default=(1.0, 0.0, 0.0), unit="-", doc="wind_speed: the inertial "
                                         "direction of the wind; torque: the body axis of the moment (normalised)",
                                         length=3)
    rotor: int = param(default=1, unit="-", doc="rotor_loss: the rotor (1-4) that loses effectiveness", min=1,
                       max=4)
    start: float = param(default=0.0, unit="s", doc="torque, payload, rotor_loss: when it starts", min=0.0)
    parameter: str = param(default="", unit="-", doc="parameter: the dotted path of the number raised in the "
                           "[base] table (a table's key, a list's 0-based index)")
    unit: str = param(default="", unit="-", doc="parameter: the unit of the number, for the outputs ('' : '-')")

    @property
    def label(self) -> str:
        """The axis's name: ``name``, else the kind."""
        return self.name or self.kind

    def check(self, where: str) -> None:
        """A usable name, p in (0, 1), low < high within the kind's values, a direction, a tolerance below the
        range."""
        kind = AXIS_KINDS[self.kind]
        if self.name:
            check_name(self.name, f"{where}.name")
        _check_p(self.p, f"{where}.p")
        low, high = self.range
        if not low < high:
            raise ConfigError(f"{where}.range = [{low:g}, {high:g}]: expected [low, high] with low < high (the "
                              "intensity is raised from low to high)")
        for end, value in (("low", low), ("high", high)):
            if not kind.admits(value):
                raise ConfigError(f"{where}.range: {end} = {value:g} is not a {self.kind} intensity; allowed "
                                  f"{kind.allowed()}")
        if not any(self.direction):
            raise ConfigError(f"{where}.direction: expected a non-zero vector, got {list(self.direction)}")
        if self.tolerance >= high - low:
            raise ConfigError(f"{where}.tolerance = {self.tolerance:g} must be below the range's width "
                              f"{high - low:g} ({kind.unit})")
        if self.kind == "parameter" and not self.parameter:
            raise ConfigError(f"{where}.parameter: missing; expected the dotted path of a number in [base], e.g. "
                              "'payload.mass'")


@dataclass(frozen=True)
class Axis:
    """A resolved axis: its settings and its grid, levels 0..``steps`` from low to high; the search ends at a
    bracket of ``stop`` grid steps. ``quantum`` > 0: the levels are whole multiples of it (the delay's dt)."""

    settings: AxisSettings
    steps: int
    stop: int
    quantum: float = 0.0

    @property
    def name(self) -> str:
        """The axis's name."""
        return self.settings.label

    @property
    def kind(self) -> AxisKind:
        """What the axis raises."""
        return AXIS_KINDS[self.settings.kind]

    @property
    def unit(self) -> str:
        """The intensity's unit: the kind's, a parameter axis's ``unit`` ('-' if not given)."""
        if self.settings.kind == "parameter":
            return self.settings.unit or "-"
        return self.kind.unit

    @property
    def low(self) -> float:
        """The range's low end."""
        return self.settings.range[0]

    @property
    def high(self) -> float:
        """The range's high end."""
        return self.settings.range[1]

    def value(self, index: float) -> float:
        """The intensity at grid level ``index`` (fractional for the middle of a bracket)."""
        if self.quantum > 0.0:
            return (round(self.low / self.quantum) + index) * self.quantum
        return self.low + (self.high - self.low) * index / self.steps

    @property
    def width(self) -> float:
        """The width of the final bracket in the kind's unit (the tolerance, on the grid)."""
        return self.value(self.stop) - self.value(0)

    def _unit_direction(self) -> tuple[float, float, float]:
        d = self.settings.direction
        norm = math.sqrt(sum(v * v for v in d))
        return (d[0] / norm, d[1] / norm, d[2] / norm)

    def apply(self, disturbances: Disturbances, plant: ModelParams, design: ModelParams, x: float
              ) -> tuple[Disturbances, ModelParams]:
        """The base scenario's disturbances and a sampled plant with intensity ``x`` applied (module docstring)."""
        s = self.settings
        kind = s.kind
        if kind == "wind_speed":
            velocity = tuple(x * v for v in self._unit_direction())
            return dataclasses.replace(disturbances, wind=_with_mean_wind(disturbances.wind, velocity)), plant
        if kind == "payload":
            return dataclasses.replace(disturbances, payload=Payload(time=s.start, mass=x * design.mass)), plant
        if kind == "inertia_scale":
            return disturbances, plant._replace(Ix=plant.Ix * x, Iy=plant.Iy * x, Iz=plant.Iz * x)
        if kind == "mass_scale":
            return disturbances, plant._replace(mass=plant.mass * x)
        if kind == "delay":
            return dataclasses.replace(disturbances, delay=x), plant
        if kind == "motor_tau":
            return dataclasses.replace(disturbances, motors=dataclasses.replace(disturbances.motors, tau=x)), plant
        if kind == "rotor_loss":
            motors = dataclasses.replace(disturbances.motors, failed_rotor=s.rotor,
                                         effectiveness=min(1.0, max(0.0, 1.0 - x)), failure_time=s.start)
            return dataclasses.replace(disturbances, motors=motors), plant
        if kind == "torque":
            amplitude = tuple(x * v for v in self._unit_direction())
            return dataclasses.replace(disturbances, torque=Torque(amplitude=amplitude, start=s.start)), plant
        if kind == "gust_amplitude":
            amplitude = tuple(x * v for v in self._unit_direction())
            return dataclasses.replace(disturbances, wind=dataclasses.replace(disturbances.wind,
                                                                              amplitude=amplitude)), plant
        if kind == "dryden_intensity":
            return dataclasses.replace(disturbances, wind=_with_w20(disturbances.wind, x)), plant
        if kind == "sensor_noise":
            n = disturbances.sensor_noise
            noise = dataclasses.replace(n, angles=x * n.angles, rates=x * n.rates, velocity=x * n.velocity)
            return dataclasses.replace(disturbances, sensor_noise=noise), plant
        assert kind == "gain", kind
        return with_gain(disturbances, plant, x)

    def to_json(self) -> dict[str, Any]:
        """The axis resolved: its settings, kind's unit and grid."""
        return {**to_dict(self.settings), "name": self.name, "unit": self.unit, "steps": self.steps,
                "stop": self.stop, "quantum": self.quantum}


def with_gain(disturbances: Disturbances, plant: ModelParams, x: float) -> tuple[Disturbances, ModelParams]:
    """The plant whose rotors all have x times their thrust and drag torque: the same flight as the plant of
    ``plant`` fed x u, written on the plant's parameters so that the engine needs no new stage.

    The inputs enter the model (eqs. 9-14) only as U1 / m, L U2 / I_x, L U3 / I_y and U4 / I_z. Dividing the
    mass, the linear drag, the three inertias, the rotational drag and the rotor inertia by x leaves every
    other term of each equation as it was (each is a ratio of two of them: K_d^L / m, (I_y - I_z) / I_x,
    I_R / I_x, K_d^R / I_x, ...; gravity is g itself) and multiplies the four input terms by x. The rotor
    speeds (eq. 19's gyroscopic term, the rotor model's allocation) are those of the commanded u, as for rotors
    that are x times as effective at the same speeds. What is not an input is kept: a base payload's mass and a
    base external torque are divided by x too, so they act as before.
    """
    plant = plant._replace(mass=plant.mass / x, lin_drag=plant.lin_drag / x, Ix=plant.Ix / x, Iy=plant.Iy / x,
                           Iz=plant.Iz / x, rot_drag=plant.rot_drag / x, rotor_inertia=plant.rotor_inertia / x)
    payload = dataclasses.replace(disturbances.payload, mass=disturbances.payload.mass / x)
    torque = dataclasses.replace(disturbances.torque, amplitude=tuple(a / x for a in disturbances.torque.amplitude))
    return dataclasses.replace(disturbances, payload=payload, torque=torque), plant


def _with_w20(wind: Any, w20: float) -> Any:
    """The Dryden model ``wind`` with the MIL-F-8785C low-altitude intensities of W20 = ``w20`` m/s at its
    altitude h = L_w (the low-altitude model's vertical scale length), its scale lengths and mean wind kept."""
    from quadctl.wind import DrydenLowAltitude

    sigma = DrydenLowAltitude(altitude=wind.scale_length[2], w20=w20).sigma
    return dataclasses.replace(wind, sigma=tuple(sigma))


def _with_mean_wind(wind: Any, velocity: tuple[float, ...]) -> Any:
    """``wind`` with its mean (a constant wind's velocity, a gust's or a Dryden model's mean_wind) replaced."""
    from quadctl.wind import ConstantWind

    if wind is None or isinstance(wind, ConstantWind):
        return ConstantWind(velocity=velocity)
    return dataclasses.replace(wind, mean_wind=velocity)


def _has_mean_wind(wind: Any) -> bool:
    """Whether :func:`_with_mean_wind` can set the mean of ``wind``."""
    from quadctl.wind import ConstantWind

    if wind is None or isinstance(wind, ConstantWind):
        return True
    return dataclasses.is_dataclass(wind) and any(f.name == "mean_wind" for f in dataclasses.fields(wind))


def _grid(s: AxisSettings, dt: float, where: str) -> Axis:
    """The grid of an axis: the delay's on the steps of dt, any other's a power of two of intervals at least as fine
    as its tolerance."""
    low, high = s.range
    tolerance = s.tolerance or (high - low) * DEFAULT_TOLERANCE
    if s.kind == "delay":
        for end, value in (("low", low), ("high", high)):
            steps = value / dt
            if abs(steps - round(steps)) > 1e-9 * max(steps, 1.0):
                raise ConfigError(f"{where}.range: {end} = {value:g} s is not a whole number of steps of "
                                  f"margins.dt = {dt:g} s")
        n = int(round(high / dt)) - int(round(low / dt))
        return Axis(s, n, min(n, max(1, int(math.floor(tolerance / dt + 1e-9)))), dt)
    n = 2 ** max(1, math.ceil(math.log2((high - low) / tolerance - 1e-12)))
    return Axis(s, n, 1)


def _axis_table(raw: Any, index: int, settings: MarginsSettings) -> Axis:
    if not isinstance(raw, dict):
        raise ConfigError(f"axis[{index}]: expected a table [[axis]], got {raw!r}")
    name = raw.get("name")
    where = f"axis '{name}'" if isinstance(name, str) and NAME_PATTERN.match(name) else f"axis[{index}]"
    kind_name = raw.get("kind")
    if "kind" not in raw:
        raise ConfigError(f"{where}.kind: missing; expected one of {', '.join(repr(k) for k in AXIS_KINDS)}")
    if kind_name in AXIS_KINDS:
        allowed = (*AXIS_COMMON_KEYS, *AXIS_KINDS[kind_name].keys)
        extra = sorted(set(raw) - set(allowed))
        if extra:
            others = [k for k, v in AXIS_KINDS.items() if extra[0] in v.keys]
            hint = f" ({extra[0]} is for {', '.join(others)})" if others else ""
            raise ConfigError(f"unknown key {where}.{extra[0]} for kind {kind_name!r}; allowed: "
                              f"{', '.join(allowed)}{hint}")
    if "range" not in raw:
        raise ConfigError(f"{where}.range: missing; expected [low, high], the intensities searched")
    s = from_dict(AxisSettings, {"p": settings.p, **raw}, where)
    if s.start >= settings.duration:
        raise ConfigError(f"{where}.start = {s.start:g} s is not within margins.duration = {settings.duration:g} s")
    need = flights_to_certify(s.p, _search(settings, s.p).level_confidence)
    if settings.max_samples < need:
        raise ConfigError(f"margins.max_samples = {settings.max_samples} cannot show a success rate above p = {s.p:g} "
                          f"({where}): a level needs {need} successful flights for that at the confidence of each "
                          f"level's interval; raise max_samples (or lower p)")
    return _grid(s, settings.dt, where)


def _search(settings: MarginsSettings, p: float) -> SearchSettings:
    return SearchSettings(p=p, confidence=settings.confidence, samples=settings.samples,
                          max_samples=settings.max_samples, budget=settings.budget)


def _axes(raw: dict[str, Any], settings: MarginsSettings) -> tuple[Axis, ...]:
    tables = raw.get("axis")
    if tables is None:
        raise ConfigError("[[axis]]: missing; give at least one axis (kind and range)")
    if not isinstance(tables, list) or not tables:
        raise ConfigError("axis: expected an array of tables [[axis]], got a single table [axis]")
    axes = tuple(_axis_table(t, i, settings) for i, t in enumerate(tables))
    seen: set[str] = set()
    for i, a in enumerate(axes):
        if a.name in seen:
            raise ConfigError(f"axis[{i}].name: {a.name!r} names an earlier axis too; give each a distinct name")
        seen.add(a.name)
    return axes


# --------------------------------------------------------------------------- the file
def _table(raw: dict[str, Any], key: str) -> dict[str, Any]:
    value = raw.get(key, {})
    if not isinstance(value, dict):
        raise ConfigError(f"[{key}]: expected a table, got {value!r}")
    return dict(value)


def _success(raw: dict[str, Any]) -> dict[str, float]:
    """The [success] thresholds: metric -> its largest successful value."""
    out: dict[str, float] = {}
    for metric, bound in _table(raw, "success").items():
        if metric not in NUMERIC_RESULTS:
            raise ConfigError(f"success.{metric}: unknown metric; allowed: {', '.join(NUMERIC_RESULTS)}")
        if isinstance(bound, bool) or not isinstance(bound, (int, float)) or not math.isfinite(bound):
            raise ConfigError(f"success.{metric}: expected a finite number, the metric's largest value in a "
                              f"successful flight, got {bound!r}")
        out[metric] = float(bound)
    return out


def _load_plugins(table: dict[str, Any], base_dir: Path) -> None:
    from quadctl.config import validate_value
    from quadctl.plugins import load_plugin

    field = next(f for f in dataclasses.fields(MarginsSettings) if f.name == "plugins")
    for i, spec in enumerate(validate_value(field, table.get("plugins", []), "margins.plugins")):
        try:
            load_plugin(spec, base_dir)
        except ConfigError as exc:
            raise ConfigError(f"margins.plugins[{i}]: {exc}") from None


def _controller_tables(raw: dict[str, Any], base_dir: Path, preset: str
                       ) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """The [controllers.NAME] tables with the tuned gains resolved, the tunings they came from, and the
    ``outer_loop`` tables taken out of them (a tracking tuning's point, or written by hand): NAME's own outer
    loop."""
    tables = _table(raw, "controllers")
    sources: dict[str, Any] = {}
    outer: dict[str, Any] = {}
    for name, table in list(tables.items()):
        if uses_tuning(table):
            tables[name], sources[name], _ = tuned_gains(name, table, base_dir, preset)
        if isinstance(tables[name], dict) and OUTER_LOOP in tables[name]:
            tables[name] = dict(tables[name])
            outer[name] = tables[name].pop(OUTER_LOOP)
    return tables, sources, outer


def _outer_loops(outer: dict[str, Any], campaign: Campaign) -> dict[str, Any]:
    """Each controller's own outer loop: its ``outer_loop`` table on top of the study's ([outer_loop] on top of
    the preset's); ConfigError for a controller that flies no outer loop (a stack with its own position part)."""
    from quadctl.controllers import controller_class
    from quadctl.outer_loop import OuterLoopConfig, flies_outer_loop

    loops = {}
    for name, table in outer.items():
        where = f"controllers.{name}.{OUTER_LOOP}"
        if not isinstance(table, dict):
            raise ConfigError(f"{where}: expected a table of the outer loop's fields, got {table!r}")
        if name in campaign.controllers and not flies_outer_loop(controller_class(name)):
            raise ConfigError(f"{where}: {name!r} flies its own position loop, not the outer loop; remove the table")
        loops[name] = from_dict(OuterLoopConfig, {**to_dict(campaign.outer_loop), **table}, where)
    return loops


def _campaign(raw: dict[str, Any], settings: MarginsSettings, base_dir: Path) -> Campaign:
    """The campaign the searches fly: the [margins] settings, the shared tables, one placeholder scenario."""
    from quadctl.campaign.config import campaign_from_dict

    keys = ("name", "controllers", "preset", "vehicle", "trajectory", "plant", "duration", "dt", "transient_s",
            "rate_reference", "seed")
    table = {k: v for k, v in to_dict(settings).items() if k in keys}
    campaign_raw: dict[str, Any] = {"campaign": {**table, "samples": 1, "metrics": []},
                                    **{k: raw[k] for k in ("envelope", "outer_loop", "controllers") if k in raw},
                                    "scenario": [{"name": "base"}]}
    try:
        return campaign_from_dict(campaign_raw, base_dir, {})
    except ConfigError as exc:  # the same fields, named as this file names them
        raise ConfigError(re.sub(r"\bcampaign\.", "margins.", str(exc))) from None


def _base(raw: dict[str, Any], settings: MarginsSettings, design: ModelParams) -> Scenario:
    from quadctl.campaign.config import scenario_from_table

    table = _table(raw, "base")
    extra = sorted(set(table) - set(BASE_KEYS))
    if extra:
        raise ConfigError(f"unknown key base.{extra[0]}; allowed: {', '.join(BASE_KEYS)} (the samples are the "
                          "searches', the name is 'base')")
    return scenario_from_table({**table, "name": "base"}, "base", settings.dt, settings.duration, design,
                               timing="margins")


def _set_path(table: dict[str, Any], path: str, value: float, where: str) -> dict[str, Any]:
    """A copy of the [base] ``table`` with the number at the dotted ``path`` set to ``value`` (missing tables on
    the way are created, a list's element is named by its 0-based index)."""
    import copy

    out = copy.deepcopy(table)
    parts = path.split(".")
    node: Any = out
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ConfigError(f"{where}: {'.'.join(parts[:i]) or 'base'} is a list of {len(node)}; expected "
                                  f"an index 0..{len(node) - 1} in the path, got {part!r}")
            key: Any = int(part)
        elif isinstance(node, dict):
            key = part
            if not last and key not in node:
                node[key] = {}
        else:
            raise ConfigError(f"{where}: base.{'.'.join(parts[:i])} is a number, not a table or a list")
        if last:
            old = node[key] if isinstance(node, list) or key in node else None
            if old is not None and (isinstance(old, bool) or not isinstance(old, (int, float))):
                raise ConfigError(f"{where}: base.{path} is {old!r}, not a number")
            node[key] = value
        else:
            node = node[key]
    return out


@dataclass(frozen=True)
class Margins:
    """A validated margins file: its settings, the campaign its flights come from, the base scenario, the axes,
    the success thresholds; ``path`` the file it was read from (None if built from a dict); ``tuned`` the tuning
    folders and budgets some controllers' gains come from."""

    settings: MarginsSettings
    campaign: Campaign
    base: Scenario
    axes: tuple[Axis, ...]
    success: dict[str, float]
    path: Path | None = None
    tuned: dict[str, Any] = dataclasses.field(default_factory=dict)
    outer_loops: dict[str, Any] = dataclasses.field(default_factory=dict)
    base_table: dict[str, Any] = dataclasses.field(default_factory=dict)
    _levels: dict[tuple[str, int], Scenario] = dataclasses.field(default_factory=dict, compare=False, repr=False)

    def level_scenario(self, axis: Axis, index: int) -> Scenario:
        """The base scenario of a ``parameter`` axis at level ``index``: the [base] table with its number set,
        resolved again (its draws then follow the new table, e.g. a range of ``uncertainty``)."""
        found = self._levels.get((axis.name, index))
        if found is None:
            where = f"axis '{axis.name}'.parameter"
            table = _set_path(self.base_table, axis.settings.parameter, axis.value(index), where)
            found = _base({"base": table}, self.settings, self.campaign.design)
            self._levels[(axis.name, index)] = found
        return found

    @property
    def controllers(self) -> tuple[str, ...]:
        """The controllers, in the file's order."""
        return self.settings.controllers

    def search_settings(self, axis: Axis) -> SearchSettings:
        """How the searches of ``axis`` sample."""
        return _search(self.settings, axis.settings.p)

    def spec(self, controller: str, axis: Axis, index: int, sample: int) -> RunSpec:
        """The flight of sample ``sample`` of the base scenario at level ``index`` of ``axis``.

        Sample k has the same seed (wind, noise) and the same sampled plant at every level, on every axis and
        for every controller (common random numbers, :mod:`quadctl.campaign.sampling`); the axis then
        changes its part (:meth:`Axis.apply`). The run id is ``CONTROLLER/AXIS@LEVEL/SAMPLE``.
        """
        from quadctl.campaign.runs import _spec, draw_run

        base = self.level_scenario(axis, index) if axis.settings.kind == "parameter" else self.base
        seed, sampled, plant = draw_run(self.campaign, base, sample)
        if axis.settings.kind == "parameter":
            disturbances = base.disturbances
        else:
            disturbances, plant = axis.apply(base.disturbances, plant, self.campaign.design, axis.value(index))
        scenario = dataclasses.replace(base, name=f"{axis.name}@{index}", disturbances=disturbances)
        spec = _spec(self.campaign, controller, scenario, sample, (seed, sampled, plant))
        outer = self.outer_loops.get(controller)
        return spec if outer is None else dataclasses.replace(spec, outer_loop=outer)

    def succeeded(self, row: dict[str, Any]) -> tuple[bool, str]:
        """(whether a result row is a success, why not: its failure cause, ``unconverged_solves`` for a flight
        whose controller's solver did not converge at some call (its command was not the law's), or the first
        threshold it passed)."""
        if row.get("status") != "ok":
            return False, str(row.get("cause") or "failed")
        if row.get("unconverged_solves"):
            return False, "unconverged_solves"
        for metric, bound in self.success.items():
            value = row.get(metric)
            if not isinstance(value, (int, float)) or not value <= bound:
                return False, f"{metric} > {bound:g}"
        return True, ""

    def identity(self) -> dict[str, Any]:
        """What makes two margins studies the same (the output folder's manifest): every resolved value."""
        files = {k: v for k, v in self.campaign.sources.items() if k != "campaign"}
        own = {"outer_loops": {c: to_dict(o) for c, o in self.outer_loops.items()}} if self.outer_loops else {}
        settings = {k: v for k, v in to_dict(self.settings).items() if not (k == "plant" and v == PLANT_NAMES[0])}
        return {"margins": settings, "campaign": self.campaign.to_json(), "base": self.base.to_json(),
                "axes": [a.to_json() for a in self.axes], "success": self.success, "files": files,
                "tuned": self.tuned, **own}


def margins_from_dict(raw: dict[str, Any], path: Path | None = None) -> Margins:
    """A :class:`Margins` from a parsed margins file; ConfigError naming the field (without the file)."""
    unknown = sorted(set(raw) - set(TABLES))
    if unknown:
        if not isinstance(raw[unknown[0]], (dict, list)):
            raise ConfigError(f"unknown key {unknown[0]}; keys belong in a table, e.g. [margins]")
        raise ConfigError(f"unknown table [{unknown[0]}]; allowed: [margins], [envelope], [outer_loop], "
                          "[controllers.NAME], [success], [base], [[axis]]")
    base_dir = path.resolve().parent if path is not None else Path.cwd()
    table = _table(raw, "margins")
    if "controllers" not in table:
        raise ConfigError("margins.controllers: missing; required (the controllers whose margins are searched)")
    _load_plugins(table, base_dir)
    settings = from_dict(MarginsSettings, table, "margins")
    controllers, tuned, outer = _controller_tables(raw, base_dir, settings.preset)
    campaign = _campaign({**raw, "controllers": controllers}, settings, base_dir)
    outer_loops = _outer_loops(outer, campaign)
    base = _base(raw, settings, campaign.design)
    axes = _axes(raw, settings)
    for a in axes:
        _check_base(a, base, settings.plant)
    margins = Margins(settings, campaign, base, axes, _success(raw), path, tuned, outer_loops, _table(raw, "base"))
    for a in axes:
        if a.settings.kind == "parameter":  # both ends resolve: the path and the values are the [base] table's
            for j in (0, a.steps):
                margins.level_scenario(a, j)
    return margins


def _check_base(a: Axis, base: Scenario, plant: str) -> None:
    """That the base scenario has what axis ``a`` raises: a mean wind, a gust, a Dryden model, a sensor noise."""
    from quadctl.wind import LOW_ALTITUDE_CEILING, DiscreteGust, DrydenTurbulence

    wind = base.disturbances.wind
    where = f"axis '{a.name}'"
    kind = a.settings.kind
    if kind == "wind_speed" and not _has_mean_wind(wind):
        raise ConfigError(f"{where}: the base wind ({type(wind).__name__}) has no mean wind to raise; use a "
                          "constant, gust or Dryden wind in [base]")
    if kind == "gust_amplitude" and not isinstance(wind, DiscreteGust):
        raise ConfigError(f"{where}: gust_amplitude raises the base's gust; give [base] a wind = {{ type = \"gust\", "
                          "start_time = ..., duration = ... }} (its amplitude is the axis's)")
    if kind == "dryden_intensity":
        if not isinstance(wind, DrydenTurbulence):
            raise ConfigError(f"{where}: dryden_intensity raises the W20 of the base's Dryden turbulence; give [base] "
                              "a wind = { type = \"dryden\", altitude = 10.0, w20 = 0.0 } (its W20 is the axis's)")
        if wind.scale_length[2] > LOW_ALTITUDE_CEILING:
            raise ConfigError(f"{where}: the base's Dryden model has L_w = {wind.scale_length[2]:g} m, above the "
                              f"low-altitude model's {LOW_ALTITUDE_CEILING:g} m; give it by altitude and w20")
    if kind == "torque" and plant == "aero":
        raise ConfigError(f"{where}: an external moment is not modelled on margins.plant = 'aero' (rung 3); search "
                          "the torque axis on 'euler' or 'rigid_body'")
    if kind == "sensor_noise" and not base.disturbances.sensor_noise.active:
        raise ConfigError(f"{where}: sensor_noise scales the base's sensor noise, and [base] has none; give it a "
                          "sensor_noise = { angles = ..., rates = ..., velocity = ... } (the standard deviations "
                          "at x = 1)")


def load_margins(path: str | Path) -> Margins:
    """Read and validate a margins file; ConfigError (``FILE: field: ...``) on any bad value."""
    from quadctl.files import read_toml

    p = Path(path)
    raw = read_toml(p, "margins file")
    try:
        return margins_from_dict(raw, p)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None


__all__ = [
    "AXIS_COMMON_KEYS",
    "AXIS_KINDS",
    "BASE_KEYS",
    "DEFAULT_TOLERANCE",
    "TABLES",
    "TUNE_KEYS",
    "Axis",
    "AxisKind",
    "AxisSettings",
    "Margins",
    "MarginsSettings",
    "load_margins",
    "with_gain",
    "margins_from_dict",
]
