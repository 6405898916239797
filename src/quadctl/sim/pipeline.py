"""The one flight loop: a pipeline of stages, composed once per configuration into a compiled step.

Every simulated flight of quadctl is :func:`fly_steps`: the single logged flight
(:func:`quadctl.sim.closed_loop.simulate_track`), each run of a batch (:mod:`quadctl.sim.batch`),
the attitude study and the tuner's evaluations (:mod:`quadctl.sim.attitude`), the control
periods of ``quadctl/Tracking-v0`` (:mod:`quadctl.envs.tracking_plant`) and of every vehicle of
``quadctl/Attitude-v0`` (:mod:`quadctl.envs.attitude_plant`). One step of it::

    sensors -> reference -> [attitude controller, at its rate] -> saturation -> delay -> rotors
            -> step metrics, log -> disturbance -> plant (RK4, then its Euler view) -> log, checks, sample metrics

Each slot of the pipeline (:data:`SLOTS`) is a few functions the loop calls by global name;
a **stage** (:class:`Stage`) is one choice for a slot: its functions (:mod:`quadctl.sim.stages`,
:mod:`quadctl.sim.plants`), when it applies to a flight, and the record of parameters it is
given. :func:`build` chooses the stage of each slot once, from the flight's configuration
(:class:`Setup`), and returns :func:`fly_steps` compiled with those functions bound in
(:func:`quadctl._compile.specialise`: one copy per combination, cached on disk): the choice
of options (sensor noise, control delay, rotor dynamics, the rate reference, the plant, the
metric table) is made at build time, so the hot loop tests none of them; a disabled option is
an inlined no-op. Every flight writes its log, a flight without one into a one-row sink
(:func:`~quadctl.sim.stages.record_state`): logging measured no cost (0.995-0.998 of a flight
without, 11 paired 20 s flights), and a log stage to choose would double the compiled copies.
(The crazyflow simulator builds its step pipeline the same way, at construction.)

**Adding a stage** (a disturbance, a sensor, an estimator): write its functions with the
slot's signatures (the no-op of the slot in :mod:`quadctl.sim.stages` shows them) and
register it, in one place, with :func:`register`::

    register(Stage("disturbance", "yaw_moment", {"DISTURB": yaw_moment},
                   applies=lambda setup: ..., params=lambda setup: MomentParams(0.01)))

The stages of a slot are tried newest first; the first that applies is flown, with the
record ``params(setup)`` passed to its functions (``sp.<slot>`` in the loop). Every flight
path then flies it: the single flight, the batch, the studies and the environments.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from quadctl._compile import specialise
from quadctl.disturbances import Disturbances
from quadctl.errors import ConfigError
from quadctl.integrate import rk4_step_inplace
from quadctl.outcome import OK
from quadctl.plants.ladder import AERO, RUNGS
from quadctl.sensors import stage as sensor_stage
from quadctl.sim import plants, stages
from quadctl.sim.flight_params import LOG_WIDTH, FlightParams
from quadctl.sim.python_step import python_step
from quadctl.sim.stages import record_state, record_step, saturate, scratch
from quadctl.stacks.se3 import se3_reference

#: The slots of the loop, in the order a step runs them: name -> the global names of its functions.
SLOTS: dict[str, tuple[str, ...]] = {
    "sensors": ("MEASURED", "SENSE_VELOCITY", "SENSE_ATTITUDE", "RECORD_SENSED"),
    "reference": ("REFERENCE",),
    "controller": ("STEP", "COMMAND_CHECK"),
    "delay": ("DELAYED", "DELAY"),
    "rotors": ("REALISED", "ROTORS"),
    "disturbance": ("DISTURB",),
    "plant": ("VIEW", "HOLD", "PARAMS", "DERIVATIVES", "AFTER_STEP", "STATE_CHECK", "ENVELOPE_CHECK"),
    "metrics": ("ADD_STEP", "ADD_SAMPLE", "SAMPLES"),
}

#: The plants a flight can integrate (:mod:`quadctl.sim.plants`): the subsystems, each on every rung of the
#: plant ladder (the flight's ``fp.rung``, :mod:`quadctl.plants.ladder`).
PLANT_KINDS: tuple[str, ...] = tuple(plants.PLANTS)

#: Where a flight's attitude reference comes from: the paper's outer loop, held by the caller, the
#: position part of the SE(3) stack (:mod:`quadctl.stacks.se3`, on the flat reference), or a table of it
#: per step (the attitude study's time-varying reference, :mod:`quadctl.references`).
REFERENCE_KINDS: tuple[str, ...] = ("outer_loop", "held", "se3", "table")

#: The metric tables a flight can accumulate, with the plant each serves (:mod:`quadctl.sim.plants`).
METRIC_KINDS: dict[str, str] = {name: plant for name, (plant, _) in plants.METRICS.items()}


@dataclass(frozen=True)
class Setup:
    """The configuration a flight's loop is built for (what the stages' ``applies`` and ``params`` read).

    ``plant`` one of :data:`PLANT_KINDS` (its rung: ``fp.rung``); ``reference`` one of
    :data:`REFERENCE_KINDS`; ``step`` the attitude controller's compiled step (None: the command is held,
    an environment's action); ``fp`` the flight's constants; ``disturbances`` its configuration (default:
    none); ``metrics`` the metric table (one of :data:`METRIC_KINDS`; '': the plant's whole table);
    ``inline`` whether the loop is compiled to be inlined into a caller's compiled loop (a fleet's, over its
    vehicles) rather than called from Python.
    """

    plant: str
    reference: str
    step: Callable[..., None] | None
    fp: FlightParams
    disturbances: Disturbances = field(default_factory=Disturbances)
    metrics: str = ""
    inline: bool = False

    @property
    def metric_table(self) -> str:
        """The metric table the flight accumulates (its plant's whole table unless ``metrics`` names one)."""
        return self.metrics or {"vehicle": "flight", "attitude": "attitude"}.get(self.plant, "")


class StageParams(NamedTuple):
    """The records the chosen stages are given (``params(setup)`` of each), by slot."""

    sensors: Any
    rotors: Any
    disturbance: Any
    plant: Any


def _none(setup: Setup) -> tuple[()]:  # noqa: ARG001
    return ()


def _always(setup: Setup) -> bool:  # noqa: ARG001
    return True


@dataclass(frozen=True)
class Stage:
    """One choice for a slot of the loop: its functions by global name (those of ``SLOTS[slot]``),
    whether it applies to a flight (``applies(setup)``) and its parameter record (``params(setup)``;
    a slot without parameters takes ``()``)."""

    slot: str
    name: str
    functions: Mapping[str, Callable[..., Any]]
    applies: Callable[[Setup], bool] = _always
    params: Callable[[Setup], Any] = _none

    def __post_init__(self) -> None:
        """Refuse a stage of an unknown slot, or one that does not give the slot's functions."""
        if self.slot not in SLOTS or self.slot == "controller":
            allowed = ", ".join(s for s in SLOTS if s != "controller")
            raise ConfigError(f"stage {self.name!r}: slot {self.slot!r} is unknown; allowed: {allowed}")
        if set(self.functions) != set(SLOTS[self.slot]):
            raise ConfigError(f"stage {self.name!r} must give the functions {', '.join(SLOTS[self.slot])} of slot "
                              f"{self.slot!r}, got {', '.join(self.functions) or 'none'}")


_REGISTRY: dict[str, list[Stage]] = {slot: [] for slot in SLOTS if slot != "controller"}


def register(stage: Stage) -> None:
    """Add ``stage`` to its slot: flights it applies to fly it from now on (newest first)."""
    _REGISTRY[stage.slot].insert(0, stage)


def unregister(stage: Stage) -> None:
    """Remove ``stage`` from its slot."""
    _REGISTRY[stage.slot].remove(stage)


@contextmanager
def registered(stage: Stage) -> Iterator[Stage]:
    """``stage`` registered for the duration of a ``with`` block (tests, experiments)."""
    register(stage)
    try:
        yield stage
    finally:
        unregister(stage)


def _plant(kind: str, rung: str = "euler") -> Callable[[Setup], bool]:
    code = RUNGS[rung]
    return lambda setup: setup.plant == kind and setup.fp.rung == code


def _sensor_params(setup: Setup) -> sensor_stage.SensorParams:
    """The IMU stage's record of a flight with an IMU (``setup.disturbances.imu`` set)."""
    d = setup.disturbances
    assert d.imu is not None
    return sensor_stage.sensor_params(d.imu, d.estimator, setup.fp.dt, setup.fp.plant.gravity, LOG_WIDTH)


def _metrics(name: str, plant: str) -> Callable[[Setup], bool]:
    return lambda setup: setup.plant == plant and setup.metric_table == name


for _stage in (
    Stage("sensors", "exact", {"MEASURED": stages.its_input, "SENSE_VELOCITY": stages.no_measurement,
                               "SENSE_ATTITUDE": stages.no_measurement, "RECORD_SENSED": stages.no_sensed_record}),
    Stage("sensors", "noisy", {"MEASURED": stages.its_output, "SENSE_VELOCITY": stages.noisy_velocity,
                               "SENSE_ATTITUDE": stages.noisy_attitude, "RECORD_SENSED": stages.no_sensed_record},
          applies=lambda s: s.fp.noise.active, params=lambda s: s.fp.noise),
    Stage("sensors", "imu", {"MEASURED": stages.its_output, "SENSE_VELOCITY": sensor_stage.imu_velocity,
                             "SENSE_ATTITUDE": sensor_stage.estimate_held,
                             "RECORD_SENSED": sensor_stage.record_estimate},
          applies=lambda s: s.disturbances.imu is not None and s.plant == "vehicle",
          params=lambda s: _sensor_params(s)),
    Stage("reference", "held", {"REFERENCE": stages.held_reference}, applies=lambda s: s.reference == "held"),
    Stage("reference", "outer_loop", {"REFERENCE": stages.outer_loop_reference},
          applies=lambda s: s.reference == "outer_loop" and s.fp.rate_mode == 0),
    Stage("reference", "outer_loop_rate", {"REFERENCE": stages.outer_loop_rate_reference},
          applies=lambda s: s.reference == "outer_loop" and s.fp.rate_mode == 1),
    Stage("reference", "se3", {"REFERENCE": se3_reference}, applies=lambda s: s.reference == "se3"),
    Stage("reference", "table", {"REFERENCE": stages.table_reference}, applies=lambda s: s.reference == "table"),
    Stage("delay", "none", {"DELAYED": stages.its_input, "DELAY": stages.no_delay}),
    Stage("delay", "ring", {"DELAYED": stages.its_output, "DELAY": stages.delay},
          applies=lambda s: s.fp.delay_steps > 0),
    Stage("rotors", "ideal", {"REALISED": stages.its_input, "ROTORS": stages.ideal_rotors}),
    Stage("rotors", "model", {"REALISED": stages.its_output, "ROTORS": stages.rotors},
          applies=lambda s: s.fp.motors.active or s.fp.rung in plants.ROTORS_ALWAYS,
          params=lambda s: (s.fp.motors, s.fp.design)),
    Stage("disturbance", "none", {"DISTURB": stages.no_disturbance}),
    Stage("disturbance", "torque", {"DISTURB": stages.torque_disturbance},
          applies=lambda s: s.disturbances.torque.active,
          params=lambda s: stages.torque_params(s.disturbances.torque, s.fp.plant.arm_length)),
    *(Stage("plant", kind, functions, applies=_plant(kind)) for kind, functions in plants.PLANTS.items()),
    *(Stage("plant", f"{kind}_{rung}", functions, applies=_plant(kind, rung),
            params=(lambda s: plants.aero_pair(s.fp)) if rung == "aero" else _none)
      for (kind, rung), functions in plants.LADDER.items()),
    *(Stage("metrics", name, functions, applies=_metrics(name, plant))
      for name, (plant, functions) in plants.METRICS.items()),
):
    register(_stage)


def choose(setup: Setup) -> dict[str, Stage]:
    """The stage of each slot (but the controller's) for ``setup``: the newest registered that applies."""
    if setup.plant not in PLANT_KINDS or setup.reference not in REFERENCE_KINDS:
        raise ConfigError(f"a flight's plant must be one of {', '.join(PLANT_KINDS)} and its reference one of "
                          f"{', '.join(REFERENCE_KINDS)}, got {setup.plant!r}, {setup.reference!r}")
    if setup.fp.rung not in RUNGS.values():
        raise ConfigError(f"a flight's rung must be one of {sorted(RUNGS.values())} ({', '.join(RUNGS)}), "
                          f"got {setup.fp.rung!r}")
    if setup.fp.rung == AERO and setup.disturbances.torque.active:
        raise ConfigError("torque: an external moment is not modelled on plant = 'aero' (rung 3); allowed "
                          "there: none, or plant = 'euler' or 'rigid_body'")
    chosen = {}
    for slot, candidates in _REGISTRY.items():
        found = [s for s in candidates if s.applies(setup)]
        if not found:
            raise ConfigError(f"no stage of slot {slot!r} applies to this flight")
        chosen[slot] = found[0]
    return chosen


class Loop(NamedTuple):
    """A flight's loop as :func:`build` composed it: the compiled :func:`fly_steps` (``kernel``), the
    records its stages read (``params``, the loop's ``sp``) and the name of the stage of each slot."""

    kernel: Any
    params: StageParams
    stages: dict[str, str]


def build(setup: Setup) -> Loop:
    """:func:`fly_steps` compiled with the stages chosen for ``setup`` bound in (cached, on disk too).

    The attitude controller's slot binds ``setup.step`` and :func:`~quadctl.sim.stages.command_check`,
    or, without a step, :func:`~quadctl.sim.stages.held_command` and its no-op check. The loop keeps
    the GIL around the Python step (:mod:`quadctl.sim.python_step`) only.
    """
    chosen = choose(setup)
    bindings: dict[str, Callable[..., Any]] = {}
    for stage in chosen.values():
        bindings.update(stage.functions)
    if setup.step is None:
        bindings.update(STEP=stages.held_command, COMMAND_CHECK=stages.no_command_check)
    else:
        bindings.update(STEP=setup.step, COMMAND_CHECK=stages.command_check)
    kernel = specialise(fly_steps, nogil=setup.step is not python_step, inline=setup.inline, **bindings)
    return Loop(kernel, stage_params(setup, chosen), {slot: stage.name for slot, stage in chosen.items()})


def fixed_params(chosen: Mapping[str, Stage]) -> bool:
    """Whether none of the stages ``chosen`` has parameters: their records are the same for every flight."""
    return all(stage.params is _none for stage in chosen.values())


def stage_params(setup: Setup, chosen: Mapping[str, Stage]) -> StageParams:
    """The records the stages ``chosen`` (:func:`choose`) give the flight ``setup``: what :func:`build` binds,
    and what a batch computes for each of its runs that share a loop but not a plant (a torque's lever arm, the
    aerodynamic rung's rotor records read the plant)."""
    return StageParams(*(chosen[slot].params(setup) for slot in StageParams._fields))


# The functions fly_steps calls by name, bound by build(): placeholders, never called as they are.
MEASURED: Any = None
SENSE_VELOCITY: Any = None
SENSE_ATTITUDE: Any = None
RECORD_SENSED: Any = None
REFERENCE: Any = None
STEP: Any = None
COMMAND_CHECK: Any = None
DELAYED: Any = None
DELAY: Any = None
REALISED: Any = None
ROTORS: Any = None
DISTURB: Any = None
VIEW: Any = None
HOLD: Any = None
PARAMS: Any = None
DERIVATIVES: Any = None
AFTER_STEP: Any = None
ADD_STEP: Any = None
STATE_CHECK: Any = None
ADD_SAMPLE: Any = None
ENVELOPE_CHECK: Any = None
SAMPLES: Any = None


def fly_steps(cparams, cstate, oparams, ostate, fp, sp, sig, rng, x, st, log, k, k_end, call_in, samples,  # noqa: ANN001, ANN201
              steps, own=None):  # noqa: ANN001
    """Fly steps k .. k_end - 1 of a flight; returns (the step reached, call_in, outcome code, samples, steps).

    ``cparams``, ``cstate`` the attitude controller's record and state; ``oparams``, ``ostate`` the
    outer loop's; ``fp`` the :class:`~quadctl.sim.flight_params.FlightParams`; ``sp`` the
    :class:`StageParams`; ``sig`` the :class:`~quadctl.sim.flight_params.Signals`; ``rng`` the run's
    noise generator (drawn from by noisy sensors only); ``x`` the plant's state, advanced in place (every
    stage but the integrator reads its Euler view, :mod:`quadctl.sim.plants`);
    ``st`` the :class:`~quadctl.sim.stages.LoopState`; ``log`` the log (the Euler view's columns; one row:
    a sink, for a flight without a log); ``call_in`` the steps to the attitude controller's next call; ``samples``,
    ``steps`` the metric table's accumulators, carried from call to call; ``own`` the loop's scratch
    (:class:`~quadctl.sim.stages.Scratch`), or None for the loop to allocate its own (arrays it
    allocates are known to alias nothing: measured 3-10 % faster flights than with scratch passed in,
    LQR and SMC, 11 paired 20 s flights; a fleet hands one scratch to all its vehicles instead, which
    saves 0.3 us of a vehicle's 2-3 us period).

    With no sample counted yet (a flight's start) sample k is logged, checked and
    counted first. Each step ends with
    the new sample's checks: a non-finite or singular state fails it uncounted, otherwise it enters
    the metrics and is judged against the envelope; the loop stops at the first failed sample (its
    code returned) or at a controller call that gives no finite command. The flight runs in two phases, before and after
    the payload step, so that each phase integrates one plant whose parameters the compiler keeps
    loop-invariant (a plant chosen per step costs 30 % of the flight).
    """
    # The records' arrays as locals: an array read from a record inside the loop costs reference counting.
    o, ref9, prev, u_att, delay_line, w_rotor, sensed = st
    xe = VIEW(x)  # the plant's Euler view: x itself on the Euler plants
    if own is None:
        xm, work, u, u_sat, u_del, u_plant, w_cmd = scratch(x, xe)
    else:
        xm, work, u, u_sat, u_del, u_plant, w_cmd = own
    vref, pref, wind, flat = sig
    # Where each slot's output is, chosen once: a disabled stage passes its input on instead of copying it.
    meas = MEASURED(xe, xm)
    xa = meas[meas.shape[0] - 6:]
    u_in = DELAYED(u_sat, u_del)
    u_applied = REALISED(u_in, u_plant)
    if SAMPLES(samples) == 0.0:  # the first sample: of a flight, or of fresh accumulators (a fleet's period)
        record_state(log, k, xe)
        code = STATE_CHECK(x)
        if code == OK:
            samples = ADD_SAMPLE(samples, k * fp.dt, k, xe, vref, pref, ref9, fp)
            code = ENVELOPE_CHECK(xe, samples, fp)
        if code != OK:
            return k, call_in, code, samples, steps
    code = OK
    for phase in range(2):
        prm = fp.plant if phase == 0 else fp.plant_payload
        dprm = PARAMS(prm, sp.plant, phase)
        end = min(k_end, fp.payload_step if phase == 0 else k_end)
        while k < end:
            t = k * fp.dt
            SENSE_VELOCITY(xe, xm, rng, sp.sensors, sensed)
            REFERENCE(k, t, meas, vref, flat, oparams, ostate, o, prev, ref9, fp.dt)
            if call_in == 0:
                call_in = fp.every
                SENSE_ATTITUDE(xe, xm, rng, sp.sensors, sensed)
                STEP(t, xa, ref9, cparams, cstate, u_att)
                code = COMMAND_CHECK(u_att)
                if code != OK:
                    break
            call_in -= 1
            saturate(o, u_att, fp.lower, fp.upper, u, u_sat)
            DELAY(k, u_sat, delay_line, u_del)
            ROTORS(t, u_in, prm, w_rotor, w_cmd, u_plant, sp.rotors)
            steps = ADD_STEP(steps, t, xe, u, u_applied, o, fp)
            record_step(log, k, xe, u, u_applied, o)
            RECORD_SENSED(log, k, xm, sp.sensors, sensed)
            held = DISTURB(k, t, xe, HOLD(k, u_applied, prm, wind), sp.disturbance)
            rk4_step_inplace(DERIVATIVES, x, held, dprm, fp.dt, work)
            AFTER_STEP(x, xe)
            k += 1
            record_state(log, k, xe)
            code = STATE_CHECK(x)
            if code != OK:
                break
            samples = ADD_SAMPLE(samples, k * fp.dt, k, xe, vref, pref, ref9, fp)
            code = ENVELOPE_CHECK(xe, samples, fp)
            if code != OK:
                break
        if code != OK:
            break
    return k, call_in, code, samples, steps


__all__ = [
    "METRIC_KINDS",
    "PLANT_KINDS",
    "REFERENCE_KINDS",
    "SLOTS",
    "Setup",
    "Stage",
    "StageParams",
    "Loop",
    "build",
    "choose",
    "fixed_params",
    "fly_steps",
    "register",
    "registered",
    "stage_params",
    "unregister",
]
