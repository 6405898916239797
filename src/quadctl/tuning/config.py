"""The tuning file of ``quadctl tune``: which controllers, on which evaluation set, under which budgets.

::

    [tune]
    name = "fair"                    # default output folder: quadctl-out/tune/NAME
    controllers = ["pid", "lqr", "fl", "smc", "mpc"]
    budgets = [1.0, 2.0, 3.0, 4.0, 5.0]   # the effort ladder: L2_u <= B, N s^0.5
    preset_budgets = true            # also each controller's corrected-preset L2_u (Table 3's effort)
    evaluations = 300                # candidates per (controller, budget)
    seed = 1

    [evaluation]                     # the initial states the candidates are scored on (Section 3.1's study)
    states = 16
    seed = 1
    max_angle_deg = 60.0             # roll, pitch, yaw uniform in +-60 deg
    max_rate = 10.0                  # p, q, r uniform in +-10 rad/s
    duration = 2.0
    dt = 0.002

    [held_out]                       # a second, disjoint set, and the helices of Section 3.2
    states = 16
    seed = 2
    helices = true

    [controllers.pid]                # optional, per controller
    parameters = ["kp", "kd"]        # a subset of its tunable parameters (quadctl controllers lists them)
    bounds = { "kp.roll_pitch" = [0.01, 10.0] }
    start = { kp = [0.01, 0.01, 0.01] }   # the starting point (default: the preset's gains)
    evaluations = 100

Every value is checked when the file is read (:func:`load_tuning`); a bad
one is a :class:`~quadctl.errors.ConfigError` naming the file and the field.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from quadctl.config import check_horizon, from_dict, param, section, to_dict
from quadctl.errors import ConfigError
from quadctl.tuning.space import SearchSpace, search_space

STATISTICS: tuple[str, ...] = ("mean", "p95")
#: The controllers tuned when [tune] names none: the paper's four with a compiled step.
DEFAULT_CONTROLLERS: tuple[str, ...] = ("pid", "lqr", "fl", "smc")
TABLES: tuple[str, ...] = ("tune", "evaluation", "held_out", "controllers")
CONTROLLER_KEYS: tuple[str, ...] = ("parameters", "bounds", "start", "evaluations")


@section("tune")
class TuneSettings:
    """The [tune] table: what is tuned, against which effort budgets, for how many evaluations."""

    name: str = param(default="tune", unit="-", doc="name of the tuning (default output folder quadctl-out/tune/NAME)")
    budgets: tuple[float, ...] = param(
        default=(1.0, 2.0, 3.0, 4.0, 5.0), unit="N s^0.5", doc="the ladder of effort budgets B: L2_u <= B", gt=0.0,
    )
    preset_budgets: bool = param(
        default=False, unit="-", doc="add each controller's L2_u under the preset to its ladder",
    )
    evaluations: int = param(default=200, unit="-", doc="candidates evaluated per (controller, budget)", min=1)
    population: int = param(default=0, unit="-", doc="CMA-ES population size (0: pycma's default, 4 + 3 ln n)", min=0)
    sigma0: float = param(
        default=0.25, unit="-", doc="initial CMA-ES step size in the unit cube of the parameters", gt=0.0, max=1.0,
    )
    seed: int = param(default=1, unit="-", doc="seed of the optimizer", min=0)
    statistic: str = param(
        default="mean", unit="-", doc="statistic of L2_x and L2_u over the initial states", choices=STATISTICS,
    )
    penalty: float = param(
        default=10.0, unit="-", doc="weight of the budget violation (L2_u - B) / B added to L2_x (rad s^0.5)", gt=0.0,
    )
    preset: str = param(
        default="corrected", unit="-", doc="the preset whose plant, readings and gains the tuning starts from",
        choices=("printed", "corrected"),
    )

    def check(self, where: str) -> None:
        """At least one budget; a plain name."""
        if len(self.budgets) == 0 and not self.preset_budgets:
            raise ConfigError(f"{where}.budgets: expected at least one budget (or preset_budgets = true)")
        if not self.name or "/" in self.name or self.name.startswith("."):
            raise ConfigError(f"{where}.name: expected a plain folder name, got {self.name!r}")


@section("evaluation")
class InitialStates:
    """A seeded sample of initial attitude states, each flown for ``duration`` s at step ``dt`` s."""

    states: int = param(default=16, unit="-", doc="number of initial states", min=1, max=100000)
    seed: int = param(default=1, unit="-", doc="seed of the sample", min=0)
    max_angle_deg: float = param(
        default=60.0, unit="deg", doc="roll, pitch and yaw uniform in +-this", min=0.0, max=85.0,
    )
    max_rate: float = param(default=10.0, unit="rad/s", doc="p, q, r uniform in +-this", min=0.0)
    duration: float = param(default=2.0, unit="s", doc="simulated horizon of each flight", gt=0.0)
    dt: float = param(default=0.002, unit="s", doc="RK4 integration step", gt=0.0)

    def check(self, where: str) -> None:
        """The step must not exceed the horizon."""
        check_horizon(where, self.duration, self.dt)


@section("held_out")
class HeldOut:
    """The held-out checks: a second seeded set of states (the evaluation's horizon and ranges), the helices."""

    states: int = param(default=16, unit="-", doc="number of held-out initial states (0: none)", min=0, max=100000)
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
        return {
            "tune": to_dict(self.settings),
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


def _start(name: str, cls: type, preset_config: dict[str, Any], start: Any) -> dict[str, Any]:
    """The starting config dict: the preset's, then ``start``, every field validated."""
    if not isinstance(start, dict):
        raise ConfigError(f"controllers.{name}.start: expected a table of config fields, got {start!r}")
    config = from_dict(cls, {**preset_config, **start}, where=f"controllers.{name}.start")
    return to_dict(config)


def _controller(name: str, raw: dict[str, Any], settings: TuneSettings) -> ControllerTuning:
    from quadctl.controllers import controller_class
    from quadctl.study import load_study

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
    space = search_space(name, cls.Config, names, bounds, where=where)
    preset_config = load_study(settings.preset).controller_config(name)
    return ControllerTuning(name, space, _start(name, cls.Config, preset_config, raw.get("start", {})), evaluations)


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


def _controller_names(value: Any) -> list[str]:
    """tune.controllers: a non-empty list of distinct names."""
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"tune.controllers: expected a list of controller names, got {value!r}")
    if len(set(value)) != len(value):
        raise ConfigError(f"tune.controllers: a controller is named twice in {value}")
    return value


def tuning_from_dict(raw: dict[str, Any], path: Path | None = None) -> Tuning:
    """A :class:`Tuning` from a parsed tuning file; ConfigError naming the field (without the file)."""
    from quadctl.controllers import controller_names

    raw = dict(raw)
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
    controllers = tuple(_controller(n, per_controller.get(n, {}), settings) for n in chosen)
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
    "STATISTICS",
    "ControllerTuning",
    "HeldOut",
    "InitialStates",
    "TuneSettings",
    "Tuning",
    "load_tuning",
    "tuning_from_dict",
]
