"""The batched engine of the robustness campaigns: many closed-loop flights, one result row each.

:func:`simulate_batch` takes :class:`~quadctl.sim.spec.RunSpec` objects and
returns one dict per spec: its identifiers (:data:`~quadctl.sim.spec.IDENTIFIERS`),
its sampled values (``spec.sampled``, each key prefixed with
:data:`~quadctl.sim.spec.PARAM_PREFIX`) and every column of
:data:`~quadctl.sim.spec.RESULT_COLUMNS`: the outcome and every metric of
:data:`quadctl.metrics.flight.FLIGHT_METRICS`; a run with an IMU (``disturbances.imu``) adds those of
:data:`quadctl.metrics.estimation.ESTIMATOR_METRICS`.

Each flight is the loop of :mod:`quadctl.sim.pipeline` built as a single
logged run builds it (:func:`quadctl.sim.closed_loop.flight_loop`: the same
stages for the same disturbances), without the log stage: the metrics are
accumulated inside it and the row is the flight's metrics. Runs of controllers with a
compiled kernel are flown by a pool of threads, one run per call of the
loop (which releases the GIL), so the threads run in parallel; nothing is
compiled per batch or per controller type beyond the loop itself, which is
cached on disk (one copy per controller step and combination of stages).
Controllers without a kernel (the MPC) are flown one after the other through
their Python step. A controller that raises (at reset or in flight), or gives
no command, fails its own runs' rows (cause ``controller_failure``).

A run depends on its spec only: its controller and outer loop are built
from ``spec.design``, the plant is ``spec.plant`` on the rung ``spec.plant_model`` of the plant
ladder (:mod:`quadctl.plants.ladder`), the wind is sampled from
the first child of ``SeedSequence(spec.seed)`` and the sensor noise is drawn
inside the loop from a generator of the second, which belongs to the run
alone (:func:`quadctl.disturbances.run_streams`). So a row does not depend
on the batch, its order, its size or the number of threads (tested), and
equals the metrics of the logged flight :func:`flight_of_spec` bit for bit.

``sim_wall_time_s`` of a row is the wall time of its own flight (its call of
the loop, in its thread); ``setup_time_s`` the batch's preparation (building
controllers, loading the loop, sampling winds) shared equally by its runs.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadctl._compile import loaded
from quadctl.controllers import make_controller
from quadctl.controllers.base import AttitudeController, ControllerKernel
from quadctl.disturbances import IDLE_STREAM, Disturbances, Envelope, check_seed, run_streams
from quadctl.errors import ConfigError, QuadctlError
from quadctl.metrics.estimation import ESTIMATOR_METRICS
from quadctl.metrics.flight import FLIGHT_METRICS, FlightSums, metric_windows, zero_sample_sums, zero_step_sums
from quadctl.outcome import outcome
from quadctl.outer_loop import ReferenceLoop, outer_loop_for
from quadctl.params import builtin_vehicle
from quadctl.plants.ladder import EULER_PLANT
from quadctl.sim.closed_loop import TrackRun, flight_loop, fly, simulate_track
from quadctl.sim.common import check_timing, controller_steps, unconverged
from quadctl.sim.flight_params import (
    NO_FLAT,
    FlightParams,
    Signals,
    flat_reference,
    flight_params,
    no_log,
    reference_signals,
    sample_wind,
    still_air,
)
from quadctl.sim.pipeline import Loop
from quadctl.sim.plants import plant_state
from quadctl.sim.spec import IDENTIFIERS, PARAM_PREFIX, RunSpec
from quadctl.sim.stages import LoopState, loop_state
from quadctl.trajectories import Trajectory, resolve_trajectory

_THREADS: list[int] = []


def default_threads() -> int:
    """Threads a batch uses: :func:`set_threads`' value, else ``QUADCTL_THREADS``, else the CPUs this
    process may use."""
    if _THREADS:
        return _THREADS[0]
    env = os.environ.get("QUADCTL_THREADS", "")
    if env.isdigit() and int(env) >= 1:
        return int(env)
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def set_threads(n: int) -> None:
    """Use ``n`` threads per batch in this process (e.g. CPUs / local workers)."""
    _THREADS[:] = [max(1, int(n))]


def loop_is_cached(controller: str, specs: Sequence[RunSpec] = ()) -> bool:
    """Whether the loops :func:`simulate_batch` flies the controller ``controller`` with, for the
    configurations of ``specs`` (default: the nominal one), are compiled and cached on disk for the
    current sources (False: its first batch compiles them, tens of seconds each)."""
    from quadctl._compile import is_cached
    from quadctl.controllers import KernelController, controller_class
    from quadctl.sim.python_step import python_step

    cls = controller_class(controller)
    step = cls._step if issubclass(cls, KernelController) else python_step
    configurations = [(spec.plant, spec.design, spec.saturation, spec.dt, spec.rate_reference, spec.disturbances,
                       spec.envelope, spec.plant_model) for spec in specs]
    if not configurations:
        nominal = builtin_vehicle()
        configurations = [(nominal.model_params(), nominal.model_params(), nominal.saturation, 1e-3, "zero",
                           Disturbances(), Envelope(), EULER_PLANT)]
    for plant, design, saturation, dt, rate, dist, envelope, plant_model in configurations:
        fp = flight_params(plant, design, saturation, dt, 1, 1, rate, dist, envelope, metric_windows(0.0),
                           plant_model)
        if not is_cached(flight_loop(step, fp, dist).kernel):
            return False
    return True


def _frozen(value: Any) -> str:
    """A hashable, order-independent key for a controller config (dict, dataclass or None)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = dataclasses.asdict(value)
    return json.dumps(value, sort_keys=True, default=repr)


@dataclass
class _Controller:
    """A controller built once for the runs that share it; ``kernel`` its compiled step (None: Python, or
    a controller whose reset raised: its runs fail through the Python step, :func:`quadctl.sim.common.bind`)."""

    controller: AttitudeController
    every: int
    kernel: ControllerKernel | None


@dataclass
class _Plan:
    """One spec, checked and resolved: what its flight needs."""

    index: int
    spec: RunSpec
    ctrl: _Controller
    outer: ReferenceLoop
    fp: FlightParams
    loop: Loop | None  # the compiled controller's loop (None: a Python step's, built by fly())
    vref: np.ndarray
    pref: np.ndarray
    flat: np.ndarray  # the flat reference of a stack's position loop (NO_FLAT for the outer loop's)
    wind_rng: np.random.Generator
    noise_rng: np.random.Generator

    def signals(self) -> tuple[Signals, float]:
        """The run's signals, its wind sampled now (not at planning: a batch holds one wind per
        thread, not one per run), and the time that took (s)."""
        if self.spec.disturbances.wind is None:
            return Signals(self.vref, self.pref, still_air(self.fp.n_steps + 1), self.flat), 0.0
        start = time.perf_counter()
        grid = np.arange(self.fp.n_steps + 1) * self.fp.dt
        wind = sample_wind(self.spec.disturbances, grid, self.wind_rng)
        return Signals(self.vref, self.pref, wind, self.flat), time.perf_counter() - start


class _Resources:
    """Caches shared by the runs of a batch: controllers, trajectories, references."""

    def __init__(self) -> None:
        self.controllers: dict[Any, _Controller] = {}
        self.trajectories: dict[str, Trajectory] = {}
        self.references: dict[Any, tuple[np.ndarray, np.ndarray]] = {}
        self.flights: dict[Any, FlightParams] = {}
        self.loops: dict[Any, tuple[FlightParams, Loop]] = {}
        self.flats: dict[Any, np.ndarray] = {}

    def controller(self, spec: RunSpec) -> _Controller:
        """The controller of a spec, built once per (name, config, design, saturation, dt)."""
        key = (spec.controller, _frozen(spec.controller_config), spec.design, spec.saturation, spec.dt)
        if key not in self.controllers:
            c = make_controller(spec.controller, spec.design, spec.controller_config, spec.saturation)
            every = controller_steps(c, spec.dt)
            try:
                c.reset(every * spec.dt)
                kernel = c.kernel()
            except QuadctlError:
                raise
            except Exception:  # noqa: BLE001  (a faulty controller: its runs fail, through fly())
                kernel = None
            self.controllers[key] = _Controller(c, every, kernel)
        return self.controllers[key]

    def loop(self, ctrl: _Controller, fp: FlightParams, spec: RunSpec, reference: str) -> Loop | None:
        """The loop of a compiled controller's runs with the flight record ``fp`` and the reference kind of
        its outer loop, built once per triple."""
        if ctrl.kernel is None:
            return None
        key = (id(ctrl.kernel.step), id(fp), reference)
        if key not in self.loops:  # fp kept: ids stay unique
            self.loops[key] = (fp, flight_loop(ctrl.kernel.step, fp, spec.disturbances, reference))
        return self.loops[key][1]

    def flat(self, traj: Trajectory, dt: float, n: int) -> np.ndarray:
        """The flat reference of ``traj`` on the grid k dt, k = 0..n, once per trajectory and grid."""
        key = (id(traj), dt, n)
        if key not in self.flats:
            self.flats[key] = flat_reference(traj, dt, n)
        return self.flats[key]

    def flight(self, spec: RunSpec, n: int, every: int) -> FlightParams:
        """The checked flight record of a spec, built once per distinct set of its inputs (runs that
        differ only in their seed share it; a spec whose inputs cannot be hashed gets its own)."""
        args = (spec.plant, spec.design, spec.saturation, spec.dt, n, every, spec.rate_reference,
                spec.disturbances, spec.envelope, metric_windows(spec.transient_s, spec.event), spec.plant_model)
        try:
            cached = self.flights.get(args)
        except TypeError:  # e.g. a user's wind model that is not hashable
            return flight_params(*args)
        if cached is None:
            cached = self.flights[args] = flight_params(*args)
        return cached

    def trajectory(self, spec: RunSpec) -> Trajectory:
        """The resolved trajectory of a spec (a name or path resolved once; an object used as it is)."""
        if not isinstance(spec.trajectory, str):
            return resolve_trajectory(spec.trajectory)
        if spec.trajectory not in self.trajectories:
            self.trajectories[spec.trajectory] = resolve_trajectory(spec.trajectory)
        return self.trajectories[spec.trajectory]

    def reference(self, traj: Trajectory, dt: float, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(velocity, position) of ``traj`` on the grid k dt, k = 0..n, once per trajectory and grid."""
        key = (id(traj), dt, n)
        if key not in self.references:
            self.references[key] = reference_signals(traj, np.arange(n + 1) * dt)
        return self.references[key]


def _plan(index: int, spec: RunSpec, res: _Resources) -> _Plan:
    """Check and resolve one spec (ConfigError naming the run otherwise)."""
    try:
        n = check_timing(spec.duration, spec.dt)
        ctrl = res.controller(spec)
        fp = res.flight(spec, n, ctrl.every)
        traj = res.trajectory(spec)
        vref, pref = res.reference(traj, spec.dt, n)
        outer = outer_loop_for(ctrl.controller, spec.design, spec.outer_loop)
        outer.reset(spec.dt)
        flat = res.flat(traj, spec.dt, n) if outer.reference == "se3" else NO_FLAT
        wind_model = spec.disturbances.wind
        if wind_model is not None and not hasattr(wind_model, "sample"):
            raise ConfigError(f"disturbances.wind must be a wind model with .sample(t_grid, rng), got {wind_model!r}")
        if wind_model is None and not fp.noise.active and spec.disturbances.imu is None:  # a run that draws nothing
            check_seed(spec.seed)
            wind_rng = noise_rng = IDLE_STREAM
        else:
            wind_rng, noise_rng = run_streams(spec.seed)
    except ConfigError as exc:
        raise ConfigError(f"run {spec.run_id!r}: {exc}") from None
    return _Plan(index, spec, ctrl, outer, fp, res.loop(ctrl, fp, spec, outer.reference), vref, pref, flat,
                 wind_rng, noise_rng)


def _row(plan: _Plan, metrics: dict[str, float], status: Any, x: np.ndarray, final_state: bool) -> dict[str, Any]:
    """The result row of one run."""
    spec = plan.spec
    row: dict[str, Any] = {name: getattr(spec, name) for name in IDENTIFIERS}
    row.update({PARAM_PREFIX + key: value for key, value in spec.sampled.items()})
    row.update({"status": status.status, "cause": status.cause, "reason": status.reason})
    row.update(metrics)
    if final_state:
        row["final_state"] = x.copy()
    return row


def _fly_compiled(plan: _Plan, setup: float, final_state: bool) -> dict[str, Any]:
    """One run of a compiled controller: its loop called directly, with fresh states."""
    kern, loop, fp = plan.ctrl.kernel, plan.loop, plan.fp
    assert kern is not None and loop is not None
    signals, sampling = plan.signals()
    x = plant_state(np.zeros(12), fp.rung)

    def run(xs: np.ndarray, k_end: int, st: LoopState) -> tuple:
        return loop.kernel(kern.params, kern.state.copy(), plan.outer.kernel_params, np.zeros_like(plan.outer.state),
                           fp, loop.params, signals, plan.noise_rng, xs, st, no_log(), 0, k_end, 0,
                           zero_sample_sums(), zero_step_sums())

    start = time.perf_counter()
    if not loaded(loop.kernel):  # a flight of no steps loads (or compiles) the loop: setup, as in fly()
        run(x.copy(), 0, loop_state(fp))
    ready = time.perf_counter()
    st = loop_state(fp)
    steps, _, code, samples, step_sums = run(x, fp.n_steps, st)
    wall = time.perf_counter() - ready
    sums = FlightSums(samples, step_sums, fp.dt, int(steps), 0, wall, setup + sampling + ready - start)
    metrics = FLIGHT_METRICS.compute(sums)
    if plan.spec.disturbances.imu is not None:
        metrics.update(ESTIMATOR_METRICS.compute(st.sensed))
    return _row(plan, metrics, outcome(code, steps * fp.dt), x, final_state)


def _fly_python(plan: _Plan, setup: float, final_state: bool) -> dict[str, Any]:
    """One run of a controller without a kernel, through its Python step (reset for the run)."""
    signals, sampling = plan.signals()
    flight = fly(plan.ctrl.controller, plan.outer, plan.fp, signals, np.zeros(12), plan.noise_rng, "python",
                 disturbances=plan.spec.disturbances)
    sums = flight.sums._replace(setup_time_s=setup + sampling, unconverged_solves=unconverged(flight.solver))
    return _row(plan, FLIGHT_METRICS.compute(sums), flight.outcome, flight.x, final_state)


def simulate_batch(
    specs: Sequence[RunSpec], final_state: bool = False, threads: int | None = None
) -> list[dict[str, Any]]:
    """Fly every spec; one result row (dict) per spec, in the order of ``specs``.

    ``final_state``: add the key ``"final_state"``, the plant's state at
    ``t_end`` (12,) (on a rigid-body rung of the plant ladder its 13-state, with the
    quaternion: the logged flight's ``plant_state``; for checks, not a result column). ``threads``: how many runs
    fly at once (default :func:`default_threads`). A spec that cannot be
    flown (invalid timing, delay, seed, controller config...) raises
    :class:`ConfigError` naming its run before any run starts; a run that
    fails in flight only marks its own row ``"failed"``.
    """
    start = time.perf_counter()
    res = _Resources()
    plans = [_plan(i, spec, res) for i, spec in enumerate(specs)]
    compiled = [p for p in plans if p.loop is not None]
    python = [p for p in plans if p.loop is None]
    setup = (time.perf_counter() - start) / max(len(plans), 1)
    rows: list[dict[str, Any]] = [{} for _ in plans]
    workers = min(threads or default_threads(), max(len(compiled), 1))
    if workers > 1:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            done = list(pool.map(lambda p: _fly_compiled(p, setup, final_state), compiled))
    else:
        done = [_fly_compiled(p, setup, final_state) for p in compiled]
    for plan, row in zip(compiled, done, strict=True):
        rows[plan.index] = row
    for plan in python:
        rows[plan.index] = _fly_python(plan, setup, final_state)
    return rows


def flight_of_spec(spec: RunSpec, engine: str = "auto") -> TrackRun:
    """The same flight as ``spec``'s row, logged: :func:`simulate_track` with the spec's models and seed.

    For inspecting or plotting one run of a campaign; its ``metrics`` are the row's.
    """
    controller = make_controller(spec.controller, spec.design, spec.controller_config, spec.saturation)
    return simulate_track(
        controller,
        outer_loop_for(controller, spec.design, spec.outer_loop),
        spec.plant,
        spec.saturation,
        resolve_trajectory(spec.trajectory),
        spec.duration,
        spec.dt,
        engine=engine,
        **spec.track_options(),
    )


__all__ = ["default_threads", "flight_of_spec", "loop_is_cached", "set_threads", "simulate_batch"]
