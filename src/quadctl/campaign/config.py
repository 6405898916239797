"""Campaign files: controllers x scenarios x samples, as a validated TOML schema.

A campaign compares attitude controllers over scenarios, each flown ``samples`` times with
sampled plant parameters. Its ``kind`` (:mod:`quadctl.campaign.kinds`) says what a run flies:
``"track"`` (the default), the attitude controller as the inner loop of the Section 3.2
closed loop along a trajectory, with random wind and sensor noise; ``"attitude"``, the
Section 3.1 attitude loop from an initial attitude state, tracking a reference and
rejecting a body torque (below). A track campaign's file::

    [campaign]
    name = "robustness"                  # required: letters, digits, '-', '_', '.'
    kind = "track"                       # "track" (default) or "attitude"
    controllers = ["pid", "lqr", "fl"]   # required: controller names (built-in or from a plugin)
    plugins = ["pd.py"]                  # optional: plugin files (relative to this file) or modules
    samples = 20                         # required: N >= 1 runs per controller and scenario
    seed = 2024                          # root of every random draw (default 0)
    preset = "corrected"                 # study preset: vehicle, gyro reading, gains, outer loop
    vehicle = ""                         # optional: built-in name or vehicle TOML (relative to this file)
    design_vehicle = ""                  # optional: the vehicle the controllers are designed on ('' : vehicle)
    trajectory = "helix"                 # "helix", "complex-helix" or a CSV file (relative to this file)
    duration = 20.0                      # s
    dt = 0.001                           # s
    transient_s = 1.0                    # s, velocity errors are judged after it
    rate_reference = "zero"              # inner-loop rate reference ("zero" or "derivative")
    plant = "euler"                      # plant ladder rung flown: "euler", "rigid_body", "aero"
    metrics = ["velocity_rms", "position_error_rms"]   # summarised and plotted result columns

    [envelope]                           # quadctl.disturbances.Envelope: failure limits
    max_position_error = 10.0            # m

    [outer_loop]                         # quadctl.outer_loop.OuterLoopConfig, on top of the preset's
    kp = [8.0, 8.0, 8.0]

    [controllers.lqr]                    # gains on top of the preset's (quadctl.controllers.make_controller)
    q = [100, 100, 100, 1, 1, 1]

    [[scenario]]
    name = "nominal"
    samples = 1                          # optional: overrides campaign.samples for this scenario

    [[scenario]]
    name = "aero"
    plant = "aero"                       # optional: this scenario's rung ('' or absent: campaign.plant)

    [[scenario]]
    name = "gusty"
    wind = { type = "dryden", altitude = 10.0, w20 = 5.0, mean_wind = [3.0, 0.0, 0.0] }
    event = [10.0, 12.0]                          # s: the window of the *_event metrics (e.g. a gust's)
    payload = { time = 5.0, mass = 0.2 }          # quadctl.disturbances.Payload
    sensor_noise = { angles = 0.005 }             # quadctl.disturbances.SensorNoise
    # imu = { gyro_bias = [0.01, 0, 0] }          # quadctl.sensors.imu.Imu (not with sensor_noise)
    # estimator = { kp = 1.0, ki = 0.0 }          # quadctl.sensors.estimators.Estimator (with imu)
    delay = 0.002                                 # s, a whole number of steps
    motors = { tau = 0.02 }                       # quadctl.disturbances.Motors
    [scenario.uncertainty]                        # one entry per uncertain vehicle parameter
    mass = { dist = "normal", sigma = 0.1, relative = true }
    Ix = { dist = "uniform", low = 0.9, high = 1.1, relative = true }

**Attitude campaigns** (``kind = "attitude"``) fly :func:`quadctl.sim.attitude.simulate_attitude`
for every run (:mod:`quadctl.campaign.attitude`); their rows hold the attitude study's metrics and the
reference-tracking ones (:mod:`quadctl.campaign.kinds`), and ``metrics`` defaults to
``["L2_x", "L2_u", "rms_error", "max_tilt_deg", "saturated_fraction"]``::

    [campaign]
    name = "attitude"
    kind = "attitude"
    controllers = ["pid", "lqr", "fl", "smc", "mpc"]
    samples = 8
    duration = 3.0                       # s
    dt = 0.001                           # s
    initial_state = [0, 0, 0, 0, 0, 0]   # rad, rad/s: phi, theta, psi, p, q, r; default Section 3.1's
                                         # (20 deg and 10 rad/s on every axis)

    [reference]                          # quadctl.references.AttitudeReference: every scenario's default
    kind = "step"                        # "constant" (regulation to 0), "step", "doublet" or "sine"
    axis = "roll"
    amplitude = 0.2                      # rad
    start = 0.5                          # s

    [[scenario]]
    name = "roll-doublet"
    reference = { kind = "doublet", axis = "roll", amplitude = 0.2, width = 0.4 }   # replaces [reference]
    [scenario.uncertainty]
    Ix = { dist = "uniform", low = 0.8, high = 1.2, relative = true }

    [[scenario]]
    name = "roll-torque"
    reference = { kind = "constant" }
    torque = { amplitude = [0.05, 0.0, 0.0], start = 0.5 }    # quadctl.disturbances.Torque, N m

    [[scenario]]
    name = "tumble"
    reference = { kind = "constant" }
    initial_state = { low = [-0.5, -0.5, -0.5, -5, -5, -5], high = [0.5, 0.5, 0.5, 5, 5, 5] }  # uniform

A scenario's ``initial_state`` is a fixed state or a table of uniform ranges per component
(:class:`quadctl.campaign.sampling.InitialState`, drawn per sample from the campaign's seed, common to
the controllers); the initial roll and pitch must be within the envelope's tilt. An attitude scenario
takes ``name``, ``samples``, ``reference``, ``initial_state``, ``torque`` and ``uncertainty`` (any
parameter but ``lin_drag``, which does not act on the attitude subsystem): the attitude loop flies no
wind, payload, sensor noise, delay, rotor model or event window, and each of those keys is refused
naming the kind. So are the keys only a track campaign flies, given a value other than their default
(``trajectory``, ``transient_s``, ``rate_reference``, a non-empty ``[outer_loop]``,
``envelope.max_position_error``), and, in a track campaign, ``[reference]``, a scenario's
``reference`` or ``initial_state`` and ``campaign.initial_state`` (:data:`KIND_SETTINGS`). A track
campaign resolves (its manifest, a margins study's identity) as it did before campaigns had kinds.

Every key is declared once, with its unit, meaning and limits, in the
config sections below (:class:`CampaignSettings`, :class:`ScenarioSettings`), the
distributions of :data:`quadctl.campaign.sampling.DISTRIBUTIONS`, or the config section of the
subsystem it configures (wind: :func:`quadctl.wind.wind_from_dict`; payload,
sensor noise, motors, envelope: :mod:`quadctl.disturbances`; imu, estimator:
:mod:`quadctl.sensors`). Unknown keys and
tables are errors; every error is one :class:`~quadctl.errors.ConfigError`
whose message starts with the file and names the field, e.g.::

    campaign.toml: scenario 'heavy'.uncertainty.mass.sigma: expected a finite number > 0 (unit of the parameter,
    none if relative), got -0.1

**Plant models.** ``plant`` names the rung of the plant ladder the runs fly
(:mod:`quadctl.plants.ladder`; rung 3 with the vehicle's ``[aero]`` coefficients); the
controllers and the outer loop are designed on the vehicle's
:class:`~quadctl.params.ModelParams` on every rung, so a scenario on another rung
measures what the simplified design model costs.

**Uncertain parameters.** The plant's parameters are sampled, the
controllers and the outer loop keep the nominal design. An entry of
``[scenario.uncertainty]`` names a parameter of :data:`UNCERTAIN_PARAMETERS`
and a distribution ``dist`` with its parameters; ``relative`` (required) says
whether the distribution is of the factor X applied to the nominal value
(plant value = nominal x X, the parameters dimensionless) or of the value
itself (in the parameter's unit). The centre (``mean``, ``median``) defaults
to 1 (relative) or the nominal value (absolute):

* ``normal``: X = mean + sigma Z;
* ``uniform``: X uniform on [low, high];
* ``lognormal``: X = median exp(sigma Z) (sigma: standard deviation of ln X);
* ``truncnormal``: the normal restricted to [low, high].

A bounded distribution must keep the parameter within its physical range
(e.g. mass > 0), checked here; a normal draw outside it is an error when the
runs are sampled (:mod:`quadctl.campaign.sampling`), before anything is run.

Paths (``vehicle``, ``trajectory``, ``plugins``) are relative to the campaign file.
A plugin (:mod:`quadctl.plugins`) is imported when the file is loaded, before
the controllers are checked, and travels with the runs to the workers. A CSV
trajectory is read once, when the runs are built, and travels with them to the
workers (which need no access to the file); its hash is in the manifest.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadctl.campaign.kinds import DEFAULT_KIND, KIND_METRICS, KINDS, numeric_results
from quadctl.campaign.sampling import (
    DISTRIBUTIONS,
    STATE_COMPONENTS,
    InitialState,
    Uncertainty,
    allowed_range,
    in_range,
)
from quadctl.config import from_dict, param, pop_choice, section, to_dict, validate_value
from quadctl.disturbances import Disturbances, Envelope, Motors, Payload, SensorNoise, Torque
from quadctl.errors import ConfigError
from quadctl.files import read_bytes
from quadctl.outer_loop import OuterLoopConfig
from quadctl.params import VEHICLE_FIELDS, FieldSpec, ModelParams, Vehicle, builtin_vehicles
from quadctl.plants.ladder import PLANT_DOC, PLANT_NAMES, PlantModel
from quadctl.presets import DEFAULT_PRESET, PRESETS
from quadctl.references import AttitudeReference
from quadctl.sensors.estimators import Estimator
from quadctl.sensors.imu import Imu
from quadctl.sim.attitude import paper_initial_state
from quadctl.sim.flight_params import RATE_REFERENCES
from quadctl.trajectories import TRAJECTORIES, Trajectory, resolve_trajectory
from quadctl.wind import wind_from_dict

#: The rung a campaign flies unless it says otherwise: the paper's Euler model.
DEFAULT_PLANT = PLANT_NAMES[0]

#: Vehicle parameters a scenario may make uncertain (the fields of :data:`VEHICLE_FIELDS` but gravity).
UNCERTAIN_PARAMETERS: tuple[str, ...] = tuple(f.name for f in VEHICLE_FIELDS if f.name != "gravity")

#: Result columns of a track campaign that are numbers, the allowed values of its ``campaign.metrics``.
NUMERIC_RESULTS: tuple[str, ...] = numeric_results("track")

#: Default of a track campaign's ``campaign.metrics``.
DEFAULT_METRICS: tuple[str, ...] = KIND_METRICS["track"]

#: Top-level tables of a campaign file.
TABLES: tuple[str, ...] = ("campaign", "envelope", "outer_loop", "controllers", "reference", "scenario")

#: Keys of ``[campaign]`` that only one kind flies, and the kind (a non-default value is refused in the other).
KIND_SETTINGS: dict[str, str] = {"trajectory": "track", "transient_s": "track", "rate_reference": "track",
                                 "initial_state": "attitude"}

#: Scenario keys of attitude campaigns only: what a scenario's runs track and where they start.
ATTITUDE_KEYS: tuple[str, ...] = ("reference", "initial_state")

#: Scenario keys an attitude campaign flies (the attitude loop takes no wind, payload, sensor noise, delay,
#: rotor model or event window: :func:`quadctl.sim.attitude.simulate_attitude`).
ATTITUDE_SCENARIO_KEYS: tuple[str, ...] = ("name", "samples", *ATTITUDE_KEYS, "torque", "uncertainty", "plant")

#: Uncertain parameters that do not act on the attitude subsystem, eqs. (12)-(17) with U1 = m g.
NOT_ATTITUDE_PARAMETERS: tuple[str, ...] = ("lin_drag",)

#: A plain name (of a campaign, a scenario, a margins study or axis).
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*\Z")
_SPEC: dict[str, FieldSpec] = {f.name: f for f in VEHICLE_FIELDS}


# --------------------------------------------------------------------------- table reading
def _table(raw: Any, where: str) -> dict[str, Any]:
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: expected a table, got {raw!r}")
    return dict(raw)


def check_name(value: str, where: str) -> None:
    """ConfigError naming ``where`` unless ``value`` is a plain name (letters, digits, '-', '_', '.')."""
    if not NAME_PATTERN.match(value):
        raise ConfigError(
            f"{where}: expected a name of letters, digits, '-', '_' and '.' "
            f"(starting with a letter or digit), got {value!r}"
        )


def check_flights(where: str, name: str, duration: float, dt: float, transient_s: float,
                  controllers: Sequence[str]) -> None:
    """The cross-field checks of a table that flies campaign runs (``[campaign]``, ``[margins]``): a plain
    name, a horizon and step a run can use, the transient within the horizon, registered controllers."""
    from quadctl.controllers import controller_names
    from quadctl.sim.common import check_timing

    check_name(name, f"{where}.name")
    try:
        check_timing(duration, dt)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    if transient_s >= duration:
        raise ConfigError(f"{where}.transient_s = {transient_s:g} s must be below {where}.duration = {duration:g} s")
    names = controller_names()
    for i, c in enumerate(controllers):
        if c not in names:
            raise ConfigError(f"{where}.controllers[{i}]: unknown controller {c!r}; allowed: {', '.join(names)}")


# --------------------------------------------------------------------------- [campaign]
@section("campaign")
class CampaignSettings:
    """The ``[campaign]`` table: what is compared, how long, how often."""

    name: str = param(default="", unit="-", doc="campaign name, written in every result row", required=True)
    kind: str = param(
        default=DEFAULT_KIND, unit="-", choices=KINDS,
        doc="what a run flies: 'track' (the closed loop along a trajectory) or 'attitude' (the Section 3.1 loop)",
    )
    controllers: tuple[str, ...] = param(default=(), unit="-", doc="attitude controllers to compare", required=True)
    plugins: tuple[str, ...] = param(
        default=(), unit="-", doc="plugin files (relative to the campaign file) or modules that register controllers",
    )
    samples: int = param(
        default=1, unit="-", doc="runs per controller and scenario (scenarios may override)", min=1, required=True,
    )
    seed: int = param(default=0, unit="-", doc="root of every random draw of the campaign", min=0)
    preset: str = param(
        default=DEFAULT_PRESET, unit="-", doc="study preset: vehicle, gyro reading, controller gains, outer loop",
        choices=PRESETS,
    )
    vehicle: str = param(
        default="", unit="-",
        doc="built-in vehicle name or TOML file (relative to the campaign file); '' keeps the preset's",
    )
    design_vehicle: str = param(
        default="", unit="-",
        doc="the vehicle the controllers and the outer loop are designed on, a built-in name or TOML file; '' "
        "the flown one (campaign.vehicle): another measures what a wrong design model costs",
    )
    trajectory: str = param(
        default="helix", unit="-",
        doc="velocity reference: 'helix', 'complex-helix' or a CSV file (relative to the campaign file)",
    )
    duration: float = param(default=20.0, unit="s", doc="simulated flight time", gt=0.0)
    dt: float = param(default=1e-3, unit="s", doc="RK4 integration step, and the outer loop's period", gt=0.0)
    transient_s: float = param(
        default=1.0, unit="s", doc="time after which velocity errors are judged settled", min=0.0,
    )
    rate_reference: str = param(
        default="zero", unit="-", doc="inner-loop rate reference (quadctl.sim.closed_loop)",
        choices=tuple(RATE_REFERENCES),
    )
    initial_state: tuple[float, ...] = param(
        default=tuple(float(v) for v in paper_initial_state()), unit="rad, rad/s", length=6,
        doc="attitude runs: phi, theta, psi, p, q, r at t = 0 (scenarios may override); default Section 3.1's",
    )
    metrics: tuple[str, ...] = param(
        default=DEFAULT_METRICS, unit="-",
        doc="numeric result columns of the kind summarised (mean, median, p95) and plotted; default the kind's",
    )
    plant: str = param(default="euler", unit="-", doc=PLANT_DOC, choices=PLANT_NAMES)

    def check(self, where: str) -> None:
        """Cross-field checks: a usable name, dt <= duration, registered controllers; the keys and metrics of
        the campaign's kind (a non-default value of another kind's key is refused)."""
        track = self.kind == "track"
        check_flights(where, self.name, self.duration, self.dt, self.transient_s if track else 0.0, self.controllers)
        defaults = {f.name: f.default for f in dataclasses.fields(self)}
        for key, kind in KIND_SETTINGS.items():
            if kind != self.kind and getattr(self, key) != defaults[key]:
                raise ConfigError(f"{where}.{key}: for {where}.kind = {kind!r}; this campaign's kind is "
                                  f"{self.kind!r}: remove it")
        allowed = numeric_results(self.kind)
        for i, m in enumerate(self.metrics):
            if m not in allowed:
                raise ConfigError(f"{where}.metrics[{i}]: {m!r} is not a numeric column of a campaign of kind "
                                  f"{self.kind!r}; allowed: {', '.join(allowed)}")

    def to_json(self) -> dict[str, Any]:
        """The settings as a dict without the keys of the other kind (:data:`KIND_SETTINGS`); ``kind`` and
        ``plant`` only when they are not the defaults, so that a track campaign on the paper's model resolves as
        it did before campaigns had kinds and plants (its manifest, a margins study's identity); ``design_vehicle``
        only when set."""
        own = {k: v for k, v in to_dict(self).items() if KIND_SETTINGS.get(k, self.kind) == self.kind
               and not (k == "plant" and v == DEFAULT_PLANT) and not (k == "design_vehicle" and not v)}
        return own if self.kind != DEFAULT_KIND else {k: v for k, v in own.items() if k != "kind"}


def _dist_and_relative(t: dict[str, Any], name: str, where: str) -> tuple[str, bool]:
    """Pop and check ``dist`` and ``relative`` of an uncertainty entry."""
    dist = pop_choice(t, "dist", DISTRIBUTIONS, where)
    if "relative" not in t:
        raise ConfigError(
            f"{where}.relative: missing; give true (the distribution is of the factor applied to the nominal "
            f"{name}) or false (of the value itself, in {_SPEC[name].unit})"
        )
    relative = t.pop("relative")
    if not isinstance(relative, bool):
        raise ConfigError(f"{where}.relative: expected true or false, got {relative!r}")
    return dist, relative


def _uncertainty(name: str, raw: Any, where: str, nominal: float) -> Uncertainty:
    spec = _SPEC[name]
    t = _table(raw, where)
    dist, relative = _dist_and_relative(t, name, where)
    cls = DISTRIBUTIONS[dist]
    centre = next((c for c in ("mean", "median") if c in {f.name for f in dataclasses.fields(cls)}), None)
    if not relative and centre is not None and centre not in t:
        t[centre] = nominal
    d = from_dict(cls, t, where, extra_keys=("dist", "relative"))
    if relative and nominal == 0.0:
        raise ConfigError(
            f"{where}: the nominal {name} is 0 {spec.unit}, so a relative uncertainty has no effect; "
            "use relative = false"
        )
    # A bounded distribution must stay in the physical range; a lognormal always does (every minimum
    # is 0), a normal draw is checked when the runs are sampled.
    low = getattr(d, "low", None)
    if low is not None and not in_range(low * (nominal if relative else 1.0), spec):
        shown = f"{low:g} x nominal {nominal:g} = {low * nominal:g}" if relative else f"{low:g}"
        raise ConfigError(f"{where}.low: {shown} {spec.unit} is outside {name} {allowed_range(spec)}")
    return Uncertainty(parameter=name, dist=dist, distribution=d, relative=relative)


# --------------------------------------------------------------------------- [[scenario]]
@section("scenario")
class ScenarioSettings:
    """The scalar keys of one ``[[scenario]]``; its tables are the disturbance dataclasses."""

    name: str = param(default="", unit="-", doc="scenario name, unique in the campaign", required=True)
    samples: int = param(
        default=1, unit="-", doc="runs per controller of this scenario; default campaign.samples", min=1,
    )
    delay: float = param(
        default=0.0, unit="s", doc="control delay: the plant gets the command computed this long before", min=0.0,
    )
    event: tuple[float, ...] = param(
        default=(), unit="s",
        doc="[start, end] of the window of the *_event metrics (e.g. around a gust); none by default", length=(0, 2),
        min=0.0,
    )
    plant: str = param(
        default="", unit="-", doc="this scenario's plant ladder rung ('': campaign.plant); " + PLANT_DOC,
        choices=("", *PLANT_NAMES),
    )


#: Keys of a ``[[scenario]]`` that are tables, besides those of :class:`ScenarioSettings`.
SCENARIO_TABLES: tuple[str, ...] = ("wind", "payload", "sensor_noise", "motors", "torque", "uncertainty", "imu",
                                     "estimator")


@dataclass(frozen=True)
class AttitudeScenario:
    """What a scenario of an attitude campaign adds: the reference its runs track, the state they start from."""

    reference: AttitudeReference
    initial_state: InitialState

    def to_json(self) -> dict[str, Any]:
        """The reference and the initial state resolved, for the campaign manifest."""
        return {"reference": to_dict(self.reference), "initial_state": self.initial_state.to_json()}


@dataclass(frozen=True)
class Scenario:
    """A resolved scenario: its disturbances and uncertain parameters (in :data:`VEHICLE_FIELDS` order); in an
    attitude campaign, its reference and initial state (``attitude``; None in a track campaign)."""

    name: str
    samples: int
    disturbances: Disturbances
    uncertainty: tuple[Uncertainty, ...]
    event: tuple[float, float] | None = None
    attitude: AttitudeScenario | None = None
    plant: str = ""  # the scenario's rung of the plant ladder ('': the campaign's)

    def to_json(self) -> dict[str, Any]:
        """The scenario with every value resolved, for the campaign manifest."""
        d = self.disturbances
        wind = None if d.wind is None else {"model": type(d.wind).__name__, **to_dict(d.wind)}
        return {
            "name": self.name,
            "samples": self.samples,
            "wind": wind,
            "payload": to_dict(d.payload),
            "sensor_noise": to_dict(d.sensor_noise),
            "delay": d.delay,
            "motors": to_dict(d.motors),
            "torque": to_dict(d.torque),
            "uncertainty": {u.parameter: u.to_json() for u in self.uncertainty},
            "event": None if self.event is None else list(self.event),
            **({} if self.attitude is None else self.attitude.to_json()),
            **({"plant": self.plant} if self.plant else {}),
            **({} if d.imu is None else {"imu": to_dict(d.imu), "estimator": to_dict(d.estimator)}),
        }


def _scenario(raw: Any, index: int, settings: CampaignSettings, nominal: ModelParams, envelope: Envelope,
              reference: AttitudeReference) -> Scenario:
    """Scenario ``index`` of the file, of the campaign's kind (``reference``: the campaign's, an attitude
    scenario's default)."""
    t = _table(raw, f"scenario[{index}]")
    name = t.get("name")
    where = f"scenario '{name}'" if isinstance(name, str) and NAME_PATTERN.match(name) else f"scenario[{index}]"
    if settings.kind == "attitude":
        return _attitude_scenario(t, where, settings, nominal, envelope, reference)
    for key in ATTITUDE_KEYS:
        if key in t:
            raise ConfigError(f"{where}.{key}: for attitude campaigns only (campaign.kind = 'attitude'); this "
                              f"campaign's kind is {settings.kind!r}")
    return scenario_from_table(t, where, settings.dt, settings.duration, nominal, settings.samples)


def _attitude_scenario(t: dict[str, Any], where: str, settings: CampaignSettings, nominal: ModelParams,
                       envelope: Envelope, reference: AttitudeReference) -> Scenario:
    """A scenario of an attitude campaign: the keys the attitude loop flies (:data:`ATTITUDE_SCENARIO_KEYS`),
    its reference (default: the campaign's) and initial state (default: ``campaign.initial_state``)."""
    for key in t:
        if key in ATTITUDE_SCENARIO_KEYS:
            continue
        if key in SCENARIO_TABLES or key in ScenarioSettings.__dataclass_fields__:
            flown = ", ".join(k for k in ATTITUDE_SCENARIO_KEYS if k not in ("name", "samples"))
            raise ConfigError(f"{where}.{key}: an attitude campaign (campaign.kind = 'attitude') cannot fly it; the "
                              f"attitude loop of Section 3.1 takes {flown}")
        raise ConfigError(f"unknown key {where}.{key}; allowed: {', '.join(ATTITUDE_SCENARIO_KEYS)}")
    uncertain = _table(t.get("uncertainty", {}), f"{where}.uncertainty")
    for p in NOT_ATTITUDE_PARAMETERS:
        if p in uncertain:
            raise ConfigError(f"{where}.uncertainty.{p}: {p} does not act on the attitude subsystem (eqs. 12-17), "
                              "so an attitude campaign cannot make it uncertain")
    rest = {k: v for k, v in t.items() if k not in ATTITUDE_KEYS}
    scenario = scenario_from_table(rest, where, settings.dt, settings.duration, nominal, settings.samples)
    if "reference" in t:
        reference = _reference(t["reference"], f"{where}.reference", settings.duration)
    state = _initial_state(t.get("initial_state"), f"{where}.initial_state", settings.initial_state, envelope)
    return dataclasses.replace(scenario, attitude=AttitudeScenario(reference, state))


def _reference(raw: Any, where: str, duration: float) -> AttitudeReference:
    """An attitude reference table (:class:`~quadctl.references.AttitudeReference`), moving within the flights."""
    reference = from_dict(AttitudeReference, _table(raw, where), where)
    if reference.active and reference.start >= duration:
        raise ConfigError(f"{where}.start = {reference.start:g} s is not within campaign.duration = {duration:g} s: "
                          "the reference would not move")
    return reference


def _initial_state(raw: Any, where: str, default: tuple[float, ...], envelope: Envelope) -> InitialState:
    """An initial attitude state: ``raw`` a list of six numbers (fixed), a table ``{low, high}`` (uniform per
    component) or None (``default``, fixed); its roll and pitch within the envelope's tilt."""
    if raw is None or isinstance(raw, list):
        field = next(f for f in dataclasses.fields(InitialState) if f.name == "low")
        state = default if raw is None else validate_value(field, raw, where)
        initial = InitialState(low=state, high=state)
    elif isinstance(raw, dict):
        initial = from_dict(InitialState, raw, where)
    else:
        raise ConfigError(f"{where}: expected a list of 6 numbers (phi, theta, psi in rad, p, q, r in rad/s) or a "
                          f"table {{ low = [...], high = [...] }}, got {raw!r}")
    limit = math.radians(envelope.max_tilt_deg)
    for i in (0, 1):
        worst = max(abs(initial.low[i]), abs(initial.high[i]))
        if worst > limit:
            raise ConfigError(f"{where}: |{STATE_COMPONENTS[i]}| up to {worst:g} rad starts beyond the envelope's "
                              f"max_tilt_deg = {envelope.max_tilt_deg:g} deg ({limit:.4g} rad)")
    return initial


def scenario_from_table(
    raw: dict[str, Any],
    where: str,
    dt: float,
    duration: float,
    nominal: ModelParams,
    samples: int = 1,
    timing: str = "campaign",
) -> Scenario:
    """One ``[[scenario]]`` table resolved: its disturbances and uncertain parameters, checked.

    ``dt`` and ``duration`` (s) are the flights' step and length, named ``timing.dt`` and
    ``timing.duration`` in messages (the campaign's, or an environment's); ``nominal`` the flown vehicle's
    parameters relative uncertainties apply to; ``samples`` the default of ``samples``. Every
    error is a :class:`ConfigError` whose message starts with ``where``.
    """
    t = _table(raw, where)
    scalars = {k: v for k, v in t.items() if k not in SCENARIO_TABLES}
    s = from_dict(ScenarioSettings, {"samples": samples, **scalars}, where, extra_keys=SCENARIO_TABLES)
    check_name(s.name, f"{where}.name")
    steps = s.delay / dt
    if abs(steps - round(steps)) > 1e-9 * max(steps, 1.0):
        raise ConfigError(f"{where}.delay = {s.delay:g} s is not a whole number of steps of {timing}.dt = {dt:g} s")
    wind = wind_from_dict(t["wind"], where=f"{where}.wind") if "wind" in t else None
    payload = from_dict(Payload, _table(t.get("payload", {}), f"{where}.payload"), where=f"{where}.payload")
    if payload.mass != 0.0 and payload.time >= duration:
        raise ConfigError(
            f"{where}.payload.time = {payload.time:g} s is not within {timing}.duration = {duration:g} s"
        )
    noise = from_dict(
        SensorNoise, _table(t.get("sensor_noise", {}), f"{where}.sensor_noise"), f"{where}.sensor_noise"
    )
    motors = from_dict(Motors, _table(t.get("motors", {}), f"{where}.motors"), where=f"{where}.motors")
    if motors.w_max > 0.0 and motors.w_max <= motors.w_min:
        raise ConfigError(
            f"{where}.motors.w_max = {motors.w_max:g} rad/s must exceed motors.w_min = {motors.w_min:g} rad/s"
        )
    torque = from_dict(Torque, _table(t.get("torque", {}), f"{where}.torque"), where=f"{where}.torque")
    unc_raw = _table(t.get("uncertainty", {}), f"{where}.uncertainty")
    unknown = sorted(set(unc_raw) - set(UNCERTAIN_PARAMETERS))
    if unknown:
        raise ConfigError(
            f"unknown key {where}.uncertainty.{unknown[0]}; allowed: {', '.join(UNCERTAIN_PARAMETERS)}"
        )
    uncertainty = tuple(
        _uncertainty(p, unc_raw[p], f"{where}.uncertainty.{p}", float(getattr(nominal, p)))
        for p in UNCERTAIN_PARAMETERS
        if p in unc_raw
    )
    imu, estimator = _sensors(t, where, dt, noise, timing)
    dist = Disturbances(wind=wind, payload=payload, sensor_noise=noise, delay=s.delay, motors=motors, torque=torque,
                        imu=imu, estimator=estimator)
    if s.plant == "aero" and torque.active:
        raise ConfigError(f"{where}.torque: an external moment is not modelled on plant = 'aero' (rung 3)")
    return Scenario(name=s.name, samples=s.samples, disturbances=dist, uncertainty=uncertainty,
                    event=_event(s.event, where, duration, timing), plant=s.plant)


def _sensors(t: dict[str, Any], where: str, dt: float, noise: SensorNoise, timing: str) -> tuple[Imu | None, Estimator]:
    """The scenario's IMU (None without an ``imu`` table) and its estimator, checked: the IMU's period a whole
    number of steps of ``timing.dt``, not with sensor noise, an estimator only with an IMU."""
    estimator = from_dict(Estimator, _table(t.get("estimator", {}), f"{where}.estimator"), f"{where}.estimator")
    if "imu" not in t:
        if "estimator" in t:
            raise ConfigError(f"{where}.estimator: its gains act on an IMU's readings; give {where}.imu too "
                              "(e.g. imu = {} for the default IMU)")
        return None, estimator
    imu = from_dict(Imu, _table(t["imu"], f"{where}.imu"), f"{where}.imu")
    try:
        imu.period_steps(dt)
    except ConfigError as exc:
        raise ConfigError(f"{where}.{exc} ({timing}.dt)") from None
    if noise.active:
        raise ConfigError(f"{where}.imu: not with sensor_noise (the IMU's estimate replaces it); allowed: one of "
                          "imu, sensor_noise")
    return imu, estimator


def _event(event: tuple[float, ...], where: str, duration: float, timing: str) -> tuple[float, float] | None:
    """The scenario's event window (s), checked: start < end <= the flights' duration."""
    if not event:
        return None
    start, end = event
    if not start < end:
        raise ConfigError(f"{where}.event = [{start:g}, {end:g}] s: the start must be before the end")
    if end > duration:
        raise ConfigError(f"{where}.event ends at {end:g} s, after {timing}.duration = {duration:g} s")
    return (start, end)


# --------------------------------------------------------------------------- the campaign
@dataclass(frozen=True)
class Campaign:
    """A resolved, validated campaign file.

    ``controllers`` maps each compared controller to its complete gains (the
    preset's with the file's overrides); ``trajectory`` is a built-in name or
    an absolute CSV path, ``flown_trajectory`` what the runs carry: the
    built-in name, or the CSV trajectory read once when the file is loaded
    (so workers need no access to it); ``sources`` the SHA-256 of the campaign file and of
    the files it names, which identify the campaign in an output folder;
    ``source_text`` the campaign file as read.
    """

    settings: CampaignSettings
    vehicle: Vehicle
    gyro: str
    controllers: dict[str, dict[str, Any]]
    outer_loop: OuterLoopConfig
    envelope: Envelope
    scenarios: tuple[Scenario, ...]
    trajectory: str
    flown_trajectory: str | Trajectory
    sources: dict[str, str]
    path: Path | None = None
    source_text: str = ""
    design_vehicle: Vehicle | None = None
    tuned: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)

    @property
    def name(self) -> str:
        """The campaign's name."""
        return self.settings.name

    @property
    def kind(self) -> str:
        """What its runs fly (:mod:`quadctl.campaign.kinds`): ``"track"`` or ``"attitude"``."""
        return self.settings.kind

    @property
    def design(self) -> ModelParams:
        """The nominal parameters the controllers and the outer loop are built on: ``design_vehicle``'s when
        the campaign names one, else the flown vehicle's (:attr:`nominal`)."""
        return (self.design_vehicle or self.vehicle).model_params(self.gyro)

    @property
    def nominal(self) -> ModelParams:
        """The flown vehicle's nominal parameters: each run's plant is these with its sampled values."""
        return self.vehicle.model_params(self.gyro)

    def plant_model(self, scenario: Scenario) -> PlantModel:
        """The rung ``scenario``'s runs fly (its own ``plant``, else ``campaign.plant``) with the vehicle's
        ``[aero]`` coefficients."""
        return PlantModel(scenario.plant or self.settings.plant, self.vehicle.aero)

    @property
    def uncertain_parameters(self) -> tuple[str, ...]:
        """Parameters sampled in at least one scenario, in :data:`VEHICLE_FIELDS` order."""
        used = {u.parameter for s in self.scenarios for u in s.uncertainty}
        return tuple(p for p in UNCERTAIN_PARAMETERS if p in used)

    @property
    def run_count(self) -> int:
        """Number of runs: controllers x the sum of the scenarios' samples."""
        return len(self.settings.controllers) * sum(s.samples for s in self.scenarios)

    def to_json(self) -> dict[str, Any]:
        """The campaign with every value resolved (defaults, preset, vehicle), for the manifest; an attitude
        campaign's without the trajectory and the outer loop, which it does not fly."""
        resolved = {
            "campaign": self.settings.to_json(),
            "vehicle": self.vehicle.to_dict(),
            "gyro": self.gyro,
            "design": self.design._asdict(),
            "trajectory": self.trajectory,
            "envelope": to_dict(self.envelope),
            "outer_loop": to_dict(self.outer_loop),
            "controllers": self.controllers,
            "scenarios": [s.to_json() for s in self.scenarios],
            **({"design_vehicle": self.design_vehicle.to_dict()} if self.design_vehicle is not None else {}),
            **({"tuned": self.tuned} if self.tuned else {}),
        }
        return resolved if self.kind == "track" else {k: v for k, v in resolved.items()
                                                      if k not in ("trajectory", "outer_loop")}


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _local_path(value: str, base_dir: Path) -> Path:
    p = Path(value).expanduser()
    return p if p.is_absolute() else (base_dir / p).resolve()


def _check_tables(raw: dict[str, Any]) -> None:
    unknown = sorted(set(raw) - set(TABLES))
    if unknown and not isinstance(raw[unknown[0]], (dict, list)):
        raise ConfigError(f"unknown key {unknown[0]}; keys belong in a table, e.g. [campaign]")
    if unknown:
        raise ConfigError(
            f"unknown table [{unknown[0]}]; allowed: [campaign], [envelope], [outer_loop], "
            "[controllers.NAME], [reference], [[scenario]]"
        )
    if "campaign" not in raw:
        raise ConfigError("[campaign]: missing; a campaign file needs name, controllers and samples there")


def _vehicle_name(value: str, key: str, base_dir: Path, sources: dict[str, str]) -> str | None:
    """The built-in name or the absolute path of the vehicle ``campaign.<key>`` names (a file hashed into
    ``sources`` under ``key``); None for ''."""
    if value in builtin_vehicles():
        return value
    if not value:
        return None
    vpath = _local_path(value, base_dir)
    try:
        sources[key] = _sha256(read_bytes(vpath, "vehicle file"))
    except ConfigError as exc:
        raise ConfigError(
            f"campaign.{key}: {value!r} is not a built-in vehicle ({', '.join(builtin_vehicles())}), and {exc}"
        ) from None
    return str(vpath)


def _study(settings: CampaignSettings, base_dir: Path, sources: dict[str, str]) -> Any:
    """The preset's study with the campaign's vehicle (a built-in name or a file, hashed into ``sources``)."""
    from quadctl.study import load_study

    vehicle_override = _vehicle_name(settings.vehicle, "vehicle", base_dir, sources)
    try:
        return load_study(settings.preset, overrides={"vehicle": vehicle_override})
    except ConfigError as exc:
        raise ConfigError(f"campaign.vehicle: {exc}") from None


def _design_study(settings: CampaignSettings, base_dir: Path, sources: dict[str, str]) -> Any:
    """The preset's study on the vehicle ``campaign.design_vehicle`` names (None: the controllers are designed
    on the flown one): its vehicle is the design model, its gains the preset's carried to it
    (:mod:`quadctl.vehicle_scaling`), as a designer who knows only that vehicle would set them."""
    from quadctl.study import load_study

    name = _vehicle_name(settings.design_vehicle, "design_vehicle", base_dir, sources)
    if name is None:
        return None
    try:
        return load_study(settings.preset, overrides={"vehicle": name})
    except ConfigError as exc:
        raise ConfigError(f"campaign.design_vehicle: {exc}") from None


def _trajectory(settings: CampaignSettings, base_dir: Path, sources: dict[str, str]) -> tuple[str, str | Trajectory]:
    """(the trajectory's name or absolute CSV path, what the runs fly: the name or the CSV read once)."""
    if settings.trajectory in TRAJECTORIES:
        return settings.trajectory, settings.trajectory
    tpath = _local_path(settings.trajectory, base_dir)
    try:
        sources["trajectory"] = _sha256(read_bytes(tpath, "trajectory file"))
    except ConfigError as exc:
        raise ConfigError(f"campaign.trajectory: {exc}") from None
    try:
        trajectory = resolve_trajectory(tpath)
        trajectory.check_covers(settings.duration, "campaign.duration")
    except ConfigError as exc:
        raise ConfigError(f"campaign.trajectory: {exc}") from None
    return str(tpath), trajectory


def _controllers(raw: dict[str, Any], settings: CampaignSettings, designed: Any, study: Any, design: ModelParams,
                 base_dir: Path, sources: dict[str, str]) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """Each compared controller's complete gains (the preset's on the design vehicle, ``designed``'s, then the
    file's [controllers.NAME], which may take them from a tuning's front point: :mod:`quadctl.tuning.gains`, its
    results hashed into ``sources``), and the tunings they came from with what each was tuned on. ``study`` is
    the flown vehicle's (its saturation bounds)."""
    from quadctl.controllers import controller_class, make_controller
    from quadctl.sim.common import controller_steps
    from quadctl.tuning.gains import tuned_gains, uses_tuning
    from quadctl.tuning.space import OUTER_LOOP

    overrides = _table(raw.get("controllers", {}), "[controllers]")
    for cname in overrides:
        if cname not in settings.controllers:
            raise ConfigError(
                f"[controllers.{cname}]: {cname!r} is not in campaign.controllers "
                f"({', '.join(settings.controllers)})"
            )
    controllers: dict[str, dict[str, Any]] = {}
    tuned: dict[str, dict[str, Any]] = {}
    for cname in settings.controllers:
        where = f"controllers.{cname}"
        table = _table(overrides.get(cname, {}), f"[{where}]")
        if uses_tuning(table):
            table, source, flown = tuned_gains(cname, table, base_dir, settings.preset, "campaign")
            if OUTER_LOOP in table:
                raise ConfigError(f"{where}.from_tune: the front point of {cname!r} carries its own outer loop (a "
                                  "tracking tuning's); a campaign flies one [outer_loop] for all its controllers: "
                                  "take the gains from an attitude tuning, or compare tracking tunings' points "
                                  "with quadctl margins (each controller's own outer loop)")
            sources[f"tuning {cname}"] = source["sha256"]
            tuned[cname] = {**source, "tuned_on": flown}
        merged = {**designed.controller_config(cname), **table}
        cfg = from_dict(controller_class(cname).Config, merged, where=where)
        ctrl = make_controller(cname, design, cfg, study.vehicle.saturation)
        try:
            controller_steps(ctrl, settings.dt)
        except ConfigError as exc:
            raise ConfigError(f"campaign.dt: {exc}") from None
        controllers[cname] = to_dict(cfg)
    return controllers, tuned


def _load_plugins(campaign_raw: dict[str, Any], base_dir: Path, sources: dict[str, str]) -> None:
    """Import ``campaign.plugins`` (before the controllers are checked); each file's hash goes to ``sources``."""
    from quadctl.plugins import load_plugin

    if "plugins" not in campaign_raw:
        return
    field = next(f for f in dataclasses.fields(CampaignSettings) if f.name == "plugins")
    for i, spec in enumerate(validate_value(field, campaign_raw["plugins"], "campaign.plugins")):
        try:
            plugin = load_plugin(spec, base_dir)
        except ConfigError as exc:
            raise ConfigError(f"campaign.plugins[{i}]: {exc}") from None
        if plugin.path:
            sources[f"plugin {spec}"] = plugin.sha256


def _scenarios(raw: dict[str, Any], settings: CampaignSettings, design: ModelParams, envelope: Envelope,
               reference: AttitudeReference) -> tuple[Scenario, ...]:
    if "scenario" not in raw:
        raise ConfigError(
            "[[scenario]]: missing; give at least one (a scenario with only a name is the nominal loop)"
        )
    if not isinstance(raw["scenario"], list):
        raise ConfigError("scenario: expected an array of tables [[scenario]], got a single table [scenario]")
    scenarios = tuple(_scenario(s, i, settings, design, envelope, reference) for i, s in enumerate(raw["scenario"]))
    seen: set[str] = set()
    for i, s in enumerate(scenarios):
        if s.name in seen:
            raise ConfigError(f"scenario[{i}].name: {s.name!r} is used by an earlier scenario")
        seen.add(s.name)
    return scenarios


def _kind_tables(raw: dict[str, Any], settings: CampaignSettings, envelope: Envelope) -> AttitudeReference:
    """The campaign's ``[reference]`` (the default of its scenarios), checked with the tables of its kind: an
    attitude campaign has no ``[outer_loop]`` and no position envelope, and its initial state is within the
    envelope's tilt; a track campaign has no ``[reference]``."""
    if settings.kind == "track":
        if "reference" in raw:
            raise ConfigError("[reference]: a reference to track is for attitude campaigns (campaign.kind = "
                              "'attitude'); this campaign's kind is 'track'")
        return AttitudeReference()
    if _table(raw.get("outer_loop", {}), "[outer_loop]"):
        raise ConfigError("[outer_loop]: an attitude campaign (campaign.kind = 'attitude') flies no outer loop; "
                          "remove the table")
    if envelope.max_position_error != Envelope().max_position_error:
        raise ConfigError("envelope.max_position_error: an attitude campaign (campaign.kind = 'attitude') has no "
                          "position; its envelope is max_tilt_deg alone")
    _initial_state(list(settings.initial_state), "campaign.initial_state", settings.initial_state, envelope)
    return _reference(raw.get("reference", {}), "reference", settings.duration)


def campaign_from_dict(
    raw: dict[str, Any],
    base_dir: Path,
    sources: dict[str, str],
    path: Path | None = None,
    source_text: str = "",
) -> Campaign:
    """Validate a parsed campaign file and resolve it (preset, vehicle, gains, scenarios).

    ``base_dir`` resolves relative paths; ``sources`` holds the hashes that
    identify the file (the hashes of the files it names are added). Raises
    :class:`ConfigError` naming the first offending field.
    """
    _check_tables(raw)
    campaign_raw = _table(raw["campaign"], "[campaign]")
    sources = dict(sources)
    _load_plugins(campaign_raw, base_dir, sources)
    kind = campaign_raw.get("kind", DEFAULT_KIND)
    if "metrics" not in campaign_raw and isinstance(kind, str) and kind in KIND_METRICS:
        campaign_raw["metrics"] = KIND_METRICS[kind]  # the default of the kind
    settings = from_dict(CampaignSettings, campaign_raw, "campaign")
    study = _study(settings, base_dir, sources)
    trajectory, flown = _trajectory(settings, base_dir, sources)
    designed = _design_study(settings, base_dir, sources) or study
    design = designed.vehicle.model_params(study.config.gyro)
    controllers, tuned = _controllers(raw, settings, designed, study, design, base_dir, sources)
    outer_raw = {**to_dict(designed.outer_loop), **_table(raw.get("outer_loop", {}), "[outer_loop]")}
    outer = from_dict(OuterLoopConfig, outer_raw, where="outer_loop")
    envelope = from_dict(Envelope, _table(raw.get("envelope", {}), "[envelope]"), where="envelope")
    reference = _kind_tables(raw, settings, envelope)
    return Campaign(
        settings=settings,
        vehicle=study.vehicle,
        gyro=study.config.gyro,
        controllers=controllers,
        outer_loop=outer,
        envelope=envelope,
        scenarios=_scenarios(raw, settings, study.vehicle.model_params(study.config.gyro), envelope, reference),
        trajectory=trajectory,
        flown_trajectory=flown,
        sources=sources,
        path=path,
        source_text=source_text,
        design_vehicle=designed.vehicle if designed is not study else None,
        tuned=tuned,
    )


def load_campaign(path: str | Path) -> Campaign:
    """Read, validate and resolve a campaign TOML file.

    Every error is a :class:`ConfigError` whose message starts with the file
    name and names the field.
    """
    from quadctl.files import decode, parse_toml, read_bytes

    p = Path(path)
    data = read_bytes(p, "campaign file")
    text = decode(data, p, "campaign file")
    raw = parse_toml(text, p, "campaign file")
    try:
        return campaign_from_dict(
            raw, p.resolve().parent, {"campaign": _sha256(data)}, path=p, source_text=text
        )
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None


__all__ = [
    "ATTITUDE_KEYS",
    "ATTITUDE_SCENARIO_KEYS",
    "DEFAULT_METRICS",
    "KIND_SETTINGS",
    "NOT_ATTITUDE_PARAMETERS",
    "NAME_PATTERN",
    "check_flights",
    "check_name",
    "NUMERIC_RESULTS",
    "SCENARIO_TABLES",
    "TABLES",
    "UNCERTAIN_PARAMETERS",
    "AttitudeScenario",
    "Campaign",
    "CampaignSettings",
    "Scenario",
    "ScenarioSettings",
    "campaign_from_dict",
    "scenario_from_table",
    "load_campaign",
]
