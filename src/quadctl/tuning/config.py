"""The tuning file of ``quadctl tune``: which controllers, on which evaluation set, under which budgets.

::

    plugins = ["my_controller.py"]   # optional, at the top: plugins that register controllers

    [tune]
    name = "fair"                    # default output folder: quadctl-out/tune/NAME
    controllers = ["pid", "lqr", "fl", "smc", "mpc"]
    budgets = [1.0, 2.0, 3.0, 4.0, 5.0]   # the effort ladder: L2_u <= B, N s^0.5
    preset_budgets = true            # also each controller's corrected-preset L2_u (Table 3's effort)
    replicates = 3                   # independent optimizer seeds per (controller, budget)
    evaluations = 3000               # cap on the candidates of one optimization (then: not converged)
    tolerance = 5e-3                 # convergence, relative, on the best L2_x within B
    agreement = "replicates"         # convergence: two runs of the replicates agree (or "runs": of each one)
    constraint = "penalty"           # L2_u <= B: a fixed penalty (or "ranked")
    seed = 1
    plant = "euler"                  # the plant ladder's rung the candidates fly (quadctl.plants.ladder)
    vehicle = "crazyflie"            # the vehicle they fly (default: each preset's own, the paper's)

    [evaluation]                     # the initial states the candidates are scored on (Section 3.1's study)
    states = 16
    seed = 1
    max_angle_deg = 60.0             # roll, pitch, yaw uniform in +-60 deg
    max_rate = 10.0                  # p, q, r uniform in +-10 rad/s
    duration = 2.0
    dt = 0.002
    # kind = "track"                 # or: the whole control stack flies a trajectory from each state
    # trajectory = "circle"          #   (a built-in name or a CSV file), from hover at its start offset by
    # max_offset = 0.0               #   +-max_offset m per axis, the angles and rates above; L2_x is then
    #                                #   the L2 norm of the position error, m s^0.5, L2_u the moments'
    #                                #   (a controller under the paper's outer loop brings its gains too:
    #                                #   outer_loop.kp.xy, ...)

    [held_out]                       # a second, disjoint set (the ranking's), and the helices of Section 3.2
    states = 256
    seed = 2
    helices = true

    [controllers.pid]                # optional, per controller
    parameters = ["kp", "kd"]        # a subset of its tunable parameters (quadctl controllers lists them)
    bounds = { "kp.roll_pitch" = [0.01, 10.0] }
    start = { kp = [0.01, 0.01, 0.01] }   # the starting point (default: the preset's gains)
    evaluations = 1000               # this controller's cap

Every value is checked when the file is read (:func:`load_tuning`); a bad
one is a :class:`~quadctl.errors.ConfigError` naming the file and the field.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from quadctl.config import STUDIES, check_horizon, from_dict, param, section, to_dict
from quadctl.disturbances import Torque
from quadctl.errors import ConfigError
from quadctl.plants.ladder import PLANT_DOC, PLANT_NAMES
from quadctl.references import AXES, REFERENCE_KINDS, AttitudeReference
from quadctl.tuning.space import OUTER_LOOP, SearchSpace, search_space

if TYPE_CHECKING:
    from quadctl.study import Study

STATISTICS: tuple[str, ...] = ("mean", "p95")
#: How the budget constraint L2_u <= B is handled (:mod:`quadctl.tuning.optimize`).
CONSTRAINTS: tuple[str, ...] = ("penalty", "ranked")
#: What a flight with unconverged solves makes of its candidate (:mod:`quadctl.tuning.evaluate`).
UNCONVERGED_POLICIES: tuple[str, ...] = ("infeasible", "penalise")
#: Whose runs must agree for an optimization to converge (:func:`quadctl.tuning.optimize.settle`).
AGREEMENTS: tuple[str, ...] = ("replicates", "runs")
#: The default cap on the candidates of one optimization.
EVALUATIONS = 3000
#: The largest population of a first run (each of its candidates is a batch of flights).
MAX_POPULATION = 10000
#: The controllers tuned when [tune] names none: the paper's four with a compiled step.
DEFAULT_CONTROLLERS: tuple[str, ...] = ("pid", "lqr", "fl", "smc")
TABLES: tuple[str, ...] = ("tune", "evaluation", "held_out", "controllers")
CONTROLLER_KEYS: tuple[str, ...] = ("parameters", "bounds", "start", "evaluations")


@section("tune")
class TuneSettings:
    """The [tune] table: what is tuned, against which effort budgets, how each optimization converges, how
    many times it is replicated, and how the controllers are compared (docs/fair-comparison.md)."""

    name: str = param(default="tune", unit="-", doc="name of the tuning (default output folder quadctl-out/tune/NAME)")
    budgets: tuple[float, ...] = param(
        default=(1.0, 2.0, 3.0, 4.0, 5.0), unit="N s^0.5", doc="the ladder of effort budgets B: L2_u <= B", gt=0.0,
    )
    preset_budgets: bool = param(
        default=False, unit="-", doc="add each controller's L2_u under the preset to its ladder",
    )
    evaluations: int = param(
        default=EVALUATIONS, unit="-",
        doc="cap on the candidates of one optimization (a seed of a (controller, budget)); an "
        "optimization stopped by it is reported not converged",
        min=1, max=10**7,
    )
    population: int = param(
        default=0, unit="-",
        doc="CMA-ES population size of the first run (0: pycma's default, 4 + 3 ln n; "
        "each restart doubles it)",
        min=0, max=MAX_POPULATION,
    )
    sigma0: float = param(
        default=0.25, unit="-", doc="initial CMA-ES step size in the unit cube of the parameters", gt=0.0, max=1.0,
    )
    seed: int = param(default=1, unit="-", doc="seed of the optimizer (the replicates' seeds derive from it)", min=0)
    replicates: int = param(
        default=3, unit="-", doc="independent optimizer seeds per (controller, budget)", min=1, max=100,
    )
    restarts: int = param(
        default=4, unit="-", doc="most restarts of an optimization (IPOP: each doubles the population)", min=0, max=20,
    )
    tolerance: float = param(
        default=5e-3, unit="-",
        doc="convergence tolerance, relative, on the best L2_x within the budget: an optimization "
        "converges when its best is within it of a best that two runs (two seeds) reached within it; a run "
        "ends when it improved by less than a fifth of it over its last generations",
        gt=0.0, max=0.5,
    )
    agreement: str = param(
        default="replicates", unit="-",
        doc="whose runs must agree for convergence: 'replicates' the runs of all the replicates of a "
        "(controller, budget), 'runs' those of each replicate alone (each then needs a restart)",
        choices=AGREEMENTS,
    )
    stagnation: int = param(
        default=0, unit="-",
        doc="generations without an improvement by tolerance / 5 that end a run (0: "
        "10 + 15 n / population, n the dimensions)",
        min=0, max=10**6,
    )
    constraint: str = param(
        default="penalty", unit="-",
        doc="how L2_u <= B is handled: 'penalty' a fixed penalty, 'ranked' "
        "every candidate within the budget ranked above every other",
        choices=CONSTRAINTS,
    )
    penalty: float = param(
        default=10.0, unit="-",
        doc="weight of the budget violation (L2_u - B) / B added to L2_x (constraint = 'penalty'), and of "
        "the fraction of unconverged solves (unconverged = 'penalise') (rad s^0.5)",
        gt=0.0,
    )
    unconverged: str = param(
        default="infeasible", unit="-",
        doc="a candidate whose flights had unconverged solver solves (the "
        "MPC): 'infeasible', or 'penalise' (feasible, penalised by their fraction)",
        choices=UNCONVERGED_POLICIES,
    )
    statistic: str = param(
        default="mean", unit="-", doc="statistic of L2_x and L2_u over the initial states", choices=STATISTICS,
    )
    spread_tolerance: float = param(
        default=0.01, unit="-",
        doc="the accuracy the tuning claims, relative: a front point's seed-to-seed spread above it is "
        "flagged, and a difference between two controllers' points below it (times the better's L2_x) is a tie",
        gt=0.0, max=0.5,
    )
    confidence: float = param(
        default=0.95, unit="-",
        doc="level of the bootstrap intervals and of the paired tests of the "
        "ranking",
        gt=0.5, max=0.999,
    )
    bootstrap: int = param(
        default=2000, unit="-", doc="bootstrap resamples of the held-out states", min=100, max=100000,
    )
    preset: str = param(
        default="corrected", unit="-", doc="the preset whose plant, readings and gains the tuning starts from",
        choices=("printed", "corrected"),
    )
    plant: str = param(default="euler", unit="-", doc="the candidates' flights' " + PLANT_DOC, choices=PLANT_NAMES)
    vehicle: str = param(
        default="", unit="-",
        doc="the vehicle every flight of the tuning flies: a built-in name or a vehicle TOML file (relative to the "
        "working folder); '' each preset's own (the paper's); the presets' gains follow it "
        "(quadctl.vehicle_scaling)")

    def check(self, where: str) -> None:
        """At least one budget; a plain name; a population CMA-ES can use."""
        if len(self.budgets) == 0 and not self.preset_budgets:
            raise ConfigError(f"{where}.budgets: expected at least one budget (or preset_budgets = true)")
        bad = [c for c in self.name if not c.isprintable() or c in '/\\']
        if not self.name or bad or self.name.startswith(".") or len(self.name) > 100:
            what = f" (it holds {bad[0]!r})" if bad else ""
            raise ConfigError(f"{where}.name: expected a plain folder name of 1-100 printable characters, without / "
                              f"or \\ and not starting with '.', got {self.name!r}{what}")
        if self.population == 1:
            raise ConfigError(f"{where}.population = 1: CMA-ES needs at least 2 candidates per generation "
                              "(0: pycma's default)")


@section("evaluation")
class InitialStates:
    """A seeded sample of initial states, each flown for ``duration`` s at step ``dt`` s: attitude flights
    (``kind = "attitude"``, Section 3.1's study) or the whole control stack along ``trajectory``
    (``kind = "track"``, from hover at the trajectory's start offset by the sampled state)."""

    kind: str = param(
        default="attitude", unit="-",
        doc="'attitude': attitude flights regulated to 0 (or tracking the reference below), scored by Table 3's "
        "L2_x (rad s^0.5); 'track': the control stack (the outer loop and the attitude law, or a position "
        "stack) flies the trajectory, scored by the L2 norm of the position error (m s^0.5)",
        choices=STUDIES,
    )
    trajectory: str = param(
        default="circle", unit="-",
        doc="the trajectory of a 'track' evaluation: a built-in name (quadctl trajectories) or a CSV file "
        "(relative to the tuning file)",
    )
    max_offset: float = param(
        default=0.0, unit="m",
        doc="a 'track' evaluation's start: X, Y, Z uniform in +-this about the trajectory's (the paper's outer loop "
        "follows a velocity reference and does not see an offset at the start: it stays as a constant error, "
        "where a position stack removes it)",
        min=0.0,
    )
    states: int = param(default=16, unit="-", doc="number of initial states", min=1, max=100000)
    seed: int = param(default=1, unit="-", doc="seed of the sample", min=0)
    max_angle_deg: float = param(
        default=60.0, unit="deg", doc="roll, pitch and yaw uniform in +-this", min=0.0, max=85.0,
    )
    max_rate: float = param(default=10.0, unit="rad/s", doc="p, q, r uniform in +-this", min=0.0)
    duration: float = param(default=2.0, unit="s", doc="simulated horizon of each flight", gt=0.0)
    dt: float = param(default=0.002, unit="s", doc="RK4 integration step", gt=0.0)
    torque: tuple[float, ...] = param(
        default=(0.0, 0.0, 0.0), unit="N m",
        doc="an external body moment on every flight of the set and of the held-out set (disturbance "
        "rejection, quadctl.disturbances.Torque): its amplitude about x, y, z; zero: none", length=3,
    )
    torque_kind: str = param(default="step", unit="-", doc="the moment's form: 'step' or 'sine'",
                             choices=("step", "sine"))
    torque_start: float = param(default=0.0, unit="s", doc="the time the moment starts", min=0.0)
    torque_frequency: float = param(default=1.0, unit="rad/s", doc="the angular frequency of a 'sine'", gt=0.0)
    reference_kind: str = param(
        default="constant", unit="-",
        doc="a reference every flight tracks (quadctl.references.AttitudeReference): 'constant' (regulation to "
        "0, the default), 'step', 'doublet' or 'sine'", choices=REFERENCE_KINDS,
    )
    reference_axis: str = param(default="roll", unit="-", doc="its axis: 'roll', 'pitch' or 'yaw'",
                                choices=tuple(AXES))
    reference_amplitude: float = param(default=0.0, unit="rad", doc="its size (0: regulation)")
    reference_start: float = param(default=0.5, unit="s", doc="the time it starts to move", min=0.0)
    reference_width: float = param(default=0.5, unit="s", doc="each half of a doublet", gt=0.0)
    reference_frequency: float = param(default=6.0, unit="rad/s", doc="the angular frequency of a sine", gt=0.0)

    def reference(self) -> AttitudeReference | None:
        """The reference the set's flights track (None: regulation to 0)."""
        r = AttitudeReference(kind=self.reference_kind, axis=self.reference_axis, amplitude=self.reference_amplitude,
                              start=self.reference_start, width=self.reference_width,
                              frequency=self.reference_frequency)
        return r if r.active else None

    def disturbance(self) -> Torque | None:
        """The external moment of the set's flights (None without one)."""
        t = Torque(kind=self.torque_kind, amplitude=self.torque, start=self.torque_start,
                   frequency=self.torque_frequency)
        return t if t.active else None

    @property
    def x_unit(self) -> str:
        """The unit of the set's L2_x: rad s^0.5 (the angle errors) or m s^0.5 (the position error)."""
        return "m s^0.5" if self.kind == "track" else "rad s^0.5"

    def check(self, where: str) -> None:
        """A horizon and step a flight can use: the step within the horizon, at most the engine's steps per run;
        no attitude reference on a 'track' set (its trajectory is checked by :func:`tuning_from_dict`, which
        knows the file it is relative to)."""
        from quadctl.sim.common import check_timing

        check_horizon(where, self.duration, self.dt)
        try:
            check_timing(self.duration, self.dt)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        if self.kind != "track":
            return
        if self.reference() is not None:
            raise ConfigError(f"{where}.reference_kind = {self.reference_kind!r}: an attitude reference belongs to "
                              "kind = 'attitude'; a 'track' evaluation follows its trajectory")


@section("held_out")
class HeldOut:
    """The held-out checks: a second seeded set of states (the evaluation's horizon and ranges), the helices."""

    states: int = param(
        default=256, unit="-",
        doc="number of held-out initial states (0: none; the ranking then uses the "
        "evaluation set)",
        min=0, max=100000,
    )
    seed: int = param(default=2, unit="-", doc="seed of the held-out sample (must differ from evaluation.seed)", min=0)
    helices: bool = param(default=True, unit="-", doc="also fly both helices of Section 3.2 with the outer loop")


@dataclass(frozen=True)
class ControllerTuning:
    """One controller's part of a tuning: its search space, its start (a config dict) and its evaluations."""

    name: str
    space: SearchSpace
    start: dict[str, Any]
    evaluations: int


@dataclass(frozen=True)
class Tuning:
    """A validated tuning file.

    ``settings`` is its [tune] table; ``evaluation`` the seeded initial states every candidate flies
    ([evaluation]); ``held_out`` the checks of the fronts on other states and on the helices
    ([held_out]); ``controllers`` each tuned controller's search space, start and evaluations, in the
    order of tune.controllers ([controllers.NAME]); ``plugins`` the plugins it loads; ``path`` the file it
    was read from (None if built from a dict) and ``raw`` the tables as parsed.
    """

    settings: TuneSettings
    evaluation: InitialStates
    held_out: HeldOut
    controllers: tuple[ControllerTuning, ...]
    plugins: tuple[str, ...] = ()
    path: Path | None = None
    raw: dict[str, Any] = field(default_factory=dict)

    def identity(self) -> dict[str, Any]:
        """What makes two tunings the same (the output folder's manifest): every resolved value."""
        tune = to_dict(self.settings)
        if not tune["vehicle"]:  # a tuning on the presets' own vehicles keeps the identity it always had
            del tune["vehicle"]
        return {
            "tune": tune,
            "evaluation": to_dict(self.evaluation),
            "held_out": to_dict(self.held_out),
            "controllers": {c.name: {"parameters": c.space.names,
                                     "bounds": [[d.tune.low, d.tune.high, d.tune.scale] for d in c.space.dimensions],
                                     "start": c.start, "evaluations": c.evaluations} for c in self.controllers},
        }


def _table(raw: dict[str, Any], key: str) -> dict[str, Any]:
    value = raw.get(key, {})
    if not isinstance(value, dict):
        raise ConfigError(f"[{key}] must be a table, got {value!r}")
    return value


def _start(name: str, cls: type, preset: dict[str, Any], start: object) -> dict[str, Any]:
    """The starting config dict: the preset's, then ``start``, every field validated (an ``outer_loop`` table
    as the outer loop's config, where the preset has one)."""
    from quadctl.outer_loop import OuterLoopConfig

    where = f"controllers.{name}.start"
    if not isinstance(start, dict):
        raise ConfigError(f"{where}: expected a table of config fields, got {start!r}")
    merged = {**preset, **start}
    outer = merged.pop(OUTER_LOOP, None)
    config: dict[str, Any] = to_dict(from_dict(cls, merged, where=where))
    if OUTER_LOOP in preset:
        if not isinstance(outer, dict):
            raise ConfigError(f"{where}.{OUTER_LOOP}: expected a table of the outer loop's fields, got {outer!r}")
        config[OUTER_LOOP] = to_dict(from_dict(OuterLoopConfig, {**preset[OUTER_LOOP], **outer},
                                               where=f"{where}.{OUTER_LOOP}"))
    elif outer is not None:
        raise ConfigError(f"{where}.{OUTER_LOOP}: {name!r} flies no outer loop here (only on a 'track' evaluation, "
                          "and not a position stack)")
    return config


def tuning_study(preset: str, vehicle: str = "", plant: str | None = None) -> Study:
    """The study a tuning's flights start from: ``preset`` on ``vehicle`` ('': the preset's own) and, if given,
    on the rung ``plant``."""
    from quadctl.study import load_study

    return load_study(preset, overrides={"vehicle": vehicle or None, "plant": plant})


def preset_config(name: str, preset: str, kind: str, vehicle: str = "") -> dict[str, Any]:
    """``name``'s config under ``preset`` on ``vehicle`` ('': the preset's own; a dict, its gains following the
    vehicle): on a 'track' evaluation, a controller flown under the paper's outer loop carries that loop's
    config too, as its ``outer_loop`` table (:mod:`quadctl.tuning.space`)."""
    from quadctl.controllers import controller_class
    from quadctl.outer_loop import flies_outer_loop

    study = tuning_study(preset, vehicle)
    config = dict(study.controller_config(name))
    if kind == "track" and flies_outer_loop(controller_class(name)):
        config[OUTER_LOOP] = to_dict(study.outer_loop)
    return config


def _controller(name: str, raw: dict[str, Any], settings: TuneSettings, evaluation: InitialStates) -> ControllerTuning:
    from quadctl.controllers import controller_class
    from quadctl.outer_loop import OuterLoopConfig, flies_outer_loop

    where = f"controllers.{name}"
    if not isinstance(raw, dict):
        raise ConfigError(f"[{where}] must be a table, got {raw!r}")
    unknown = sorted(set(raw) - set(CONTROLLER_KEYS))
    if unknown:
        raise ConfigError(f"unknown key {where}.{unknown[0]}; allowed: {', '.join(CONTROLLER_KEYS)}")
    names = raw.get("parameters")
    if names is not None and (not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names)):
        raise ConfigError(f"{where}.parameters: expected a list of parameter names, got {names!r}")
    bounds = raw.get("bounds", {})
    if not isinstance(bounds, dict):
        raise ConfigError(f"{where}.bounds: expected a table NAME = [low, high], got {bounds!r}")
    evaluations = raw.get("evaluations", settings.evaluations)
    if isinstance(evaluations, bool) or not isinstance(evaluations, int) or evaluations < 1:
        raise ConfigError(f"{where}.evaluations: expected an integer >= 1, got {evaluations!r}")
    cls = controller_class(name)
    outer = OuterLoopConfig if evaluation.kind == "track" and flies_outer_loop(cls) else None
    space = search_space(name, cls.Config, names, bounds, where=where, study=evaluation.kind, outer=outer)
    start = _start(name, cls.Config, preset_config(name, settings.preset, evaluation.kind, settings.vehicle),
                   raw.get("start", {}))
    return ControllerTuning(name, space, start, evaluations)


def _plugins(raw: dict[str, Any], path: Path | None) -> tuple[str, ...]:
    from quadctl.plugins import load_plugin

    specs = raw.pop("plugins", [])
    if not isinstance(specs, list) or not all(isinstance(x, str) for x in specs):
        raise ConfigError(f"plugins: expected a list of plugin files or module names, got {specs!r}")
    base = path.resolve().parent if path is not None else Path.cwd()
    for i, spec in enumerate(specs):
        try:
            load_plugin(spec, base)
        except ConfigError as exc:
            raise ConfigError(f"plugins[{i}]: {exc}") from None
    return tuple(specs)


def _controller_names(value: object) -> list[str]:
    """tune.controllers: a non-empty list of distinct names."""
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"tune.controllers: expected a list of controller names, got {value!r}")
    if len(set(value)) != len(value):
        raise ConfigError(f"tune.controllers: a controller is named twice in {value}")
    return value


def _rooted(evaluation: InitialStates, path: Path | None) -> InitialStates:
    """``evaluation`` with a CSV trajectory's path relative to the tuning file made absolute, checked: known,
    and as long as the flights."""
    import dataclasses

    from quadctl.trajectories import TRAJECTORIES, resolve_trajectory

    name = evaluation.trajectory
    looks_like_file = name.lower().endswith(".csv") or "/" in name or "\\" in name
    if name not in TRAJECTORIES and path is not None and not Path(name).is_absolute() and looks_like_file:
        evaluation = dataclasses.replace(evaluation, trajectory=str((path.resolve().parent / name).resolve()))
    try:
        resolve_trajectory(evaluation.trajectory).check_covers(evaluation.duration, "evaluation.duration")
    except ConfigError as exc:
        raise ConfigError(f"evaluation.trajectory: {exc}") from None
    return evaluation


def tuning_from_dict(raw: dict[str, Any], path: Path | None = None) -> Tuning:
    """A :class:`Tuning` from a parsed tuning file; ConfigError naming the field (without the file)."""
    from quadctl.controllers import controller_names

    raw = dict(raw)
    tune_table = raw.get("tune")
    if isinstance(tune_table, dict) and "plugins" in tune_table:
        raise ConfigError("tune.plugins: plugins = [...] belongs at the top of the tuning file, before [tune] "
                          "(a key after a table's header belongs to that table)")
    plugins = _plugins(raw, path)
    unknown = sorted(set(raw) - set(TABLES))
    if unknown:
        raise ConfigError(f"unknown table [{unknown[0]}]; allowed: {', '.join(f'[{t}]' for t in TABLES)}")
    tune_raw = dict(_table(raw, "tune"))
    chosen = _controller_names(tune_raw.pop("controllers", list(DEFAULT_CONTROLLERS)))
    settings = from_dict(TuneSettings, tune_raw, where="tune")
    evaluation = from_dict(InitialStates, _table(raw, "evaluation"), where="evaluation")
    held_out = from_dict(HeldOut, _table(raw, "held_out"), where="held_out")
    if held_out.states and held_out.seed == evaluation.seed:
        raise ConfigError(f"held_out.seed = {held_out.seed} must differ from evaluation.seed (a disjoint set)")
    per_controller = _table(raw, "controllers")
    names = controller_names()
    for key in [*chosen, *per_controller]:
        if key not in names:
            where = "tune.controllers" if key in chosen else f"[controllers.{key}]"
            raise ConfigError(f"{where}: unknown controller {key!r}; allowed: {', '.join(names)}")
    extra = sorted(set(per_controller) - set(chosen))
    if extra:
        raise ConfigError(f"[controllers.{extra[0]}]: {extra[0]!r} is not in tune.controllers")
    if evaluation.kind == "track":
        evaluation = _rooted(evaluation, path)
    controllers = tuple(_controller(n, per_controller.get(n, {}), settings, evaluation) for n in chosen)
    return Tuning(settings, evaluation, held_out, controllers, plugins, path, raw)


def load_tuning(path: str | Path) -> Tuning:
    """Read and validate a tuning file; ConfigError (``FILE: field: ...``) on any bad value."""
    from quadctl.files import read_toml

    p = Path(path)
    raw = read_toml(p, "tuning file")
    try:
        return tuning_from_dict(raw, p)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None


__all__ = [
    "CONSTRAINTS",
    "EVALUATIONS",
    "MAX_POPULATION",
    "STATISTICS",
    "UNCONVERGED_POLICIES",
    "AGREEMENTS",
    "ControllerTuning",
    "HeldOut",
    "InitialStates",
    "TuneSettings",
    "Tuning",
    "load_tuning",
    "tuning_from_dict",
]
