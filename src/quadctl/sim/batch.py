"""The batched engine of the robustness campaigns: many closed-loop flights, one result row each.

:func:`simulate_batch` takes :class:`~quadctl.sim.spec.RunSpec` objects and
returns one dict per spec: its identifiers (:data:`~quadctl.sim.spec.IDENTIFIERS`),
its sampled values (``spec.sampled``, each key prefixed with
:data:`~quadctl.sim.spec.PARAM_PREFIX`) and every column of
:data:`~quadctl.sim.spec.RESULT_COLUMNS`: the outcome and every metric of
:data:`quadctl.metrics.flight.FLIGHT_METRICS` (a run with an IMU, ``disturbances.imu``, those of
:data:`quadctl.metrics.estimation.ESTIMATOR_METRICS` too); :func:`batch_columns` gives the same
results as columns (:class:`BatchColumns`: a campaign's chunk becomes one Arrow table from them,
:mod:`quadctl.campaign.chunk`).

Each flight is the loop of :mod:`quadctl.sim.pipeline` built as a single
logged run builds it (:func:`quadctl.sim.closed_loop.flight_loop`: the same
stages for the same disturbances), without the log stage: the metrics are
accumulated inside it and the row is the flight's metrics.

**Per group, not per run.** The runs of a batch are grouped by everything but their
identity, seed and plant (:func:`_same_flight`: a campaign's chunk is usually one group);
a group is planned once: its controller (built once per process for a compiled one, with one
BLAS thread), its flight record (kept per process; each run's is that record with its plant,
the plants checked as one array), its loop and reference signals. The runs of a
compiled controller are flown by the group's compiled driver (:mod:`quadctl.sim.batch_kernel`):
the runs that draw no random number and share their stages' records in one call per thread
(the driver releases the GIL), the others (wind, sensor noise, a record that reads the plant)
one call each with their own streams, wind and records; the accumulators land in arrays,
from which the group's metrics are computed as columns (:meth:`~quadctl.metrics.table.MetricTable.compute_columns`:
no Python object per run). Controllers without a kernel (the MPC) are
flown one after the other through their Python step. A controller that raises (at reset or
in flight), or gives no command, fails its own runs' rows (cause ``controller_failure``).

A run depends on its spec only: its controller and outer loop are built
from ``spec.design``, the plant is ``spec.plant`` on the rung ``spec.plant_model`` of the plant
ladder (:mod:`quadctl.plants.ladder`), the wind is sampled from
the first child of ``SeedSequence(spec.seed)`` and the sensor noise is drawn
inside the loop from a generator of the second, which belongs to the run
alone (:func:`quadctl.disturbances.run_streams`). So a row does not depend
on the batch, its order, its size or the number of threads (tested), and
equals the metrics of the logged flight :func:`flight_of_spec` bit for bit.

**Timing columns.** ``sim_wall_time_s`` of a row is the wall time of the driver's call that
flew it over the runs that call flew (a run flown alone: its own flight; the runs of a shared
call: their mean, the driver's few instructions per run included); ``setup_time_s`` the batch's
preparation (planning, loading the driver) shared equally by its runs, plus the sampling of
the run's own wind.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import json
import operator
import os
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadctl._compile import is_cached, loaded
from quadctl.controllers import make_controller
from quadctl.controllers.base import AttitudeController, ControllerKernel
from quadctl.disturbances import IDLE_STREAM, Disturbances, Envelope, check_seed, run_streams
from quadctl.errors import ConfigError, QuadctlError
from quadctl.metrics.estimation import ESTIMATOR_METRICS
from quadctl.metrics.flight import FLIGHT_METRICS, SUMS_SIZE, FlightSums, metric_windows, sums_of_row
from quadctl.outcome import OK, Outcome, outcome
from quadctl.outer_loop import ReferenceLoop, outer_loop_for
from quadctl.params import ModelParams, builtin_vehicle
from quadctl.plants.ladder import EULER_PLANT
from quadctl.sim.batch_kernel import PLANT_SIZE, group_kernel
from quadctl.sim.closed_loop import TrackRun, flight_loop, fly, simulate_track
from quadctl.sim.common import check_timing, controller_steps, unconverged
from quadctl.sim.flight_params import (
    NO_FLAT,
    FlightParams,
    Signals,
    flat_reference,
    flight_params,
    grid_reference,
    sample_wind,
    still_air,
)
from quadctl.sim.pipeline import Loop, Setup, StageParams, choose, fixed_params, stage_params
from quadctl.sim.plants import plant_state
from quadctl.sim.spec import IDENTIFIERS, PARAM_PREFIX, RunSpec
from quadctl.sim.stages import loop_state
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
    """Whether the loops (and their drivers) :func:`simulate_batch` flies the controller ``controller`` with, for the
    configurations of ``specs`` (default: the nominal one), are compiled and cached on disk for the
    current sources (False: its first batch compiles them, tens of seconds each)."""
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
        loop = flight_loop(step, fp, dist).kernel
        if not is_cached(loop) or (step is not python_step and not is_cached(group_kernel(loop))):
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


#: How many compiled controllers (and flight records) a process keeps across batches (the last used).
KEPT = 32
_KEPT_CONTROLLERS: OrderedDict[Any, _Controller] = OrderedDict()
_KEPT_FLIGHTS: OrderedDict[Any, FlightParams] = OrderedDict()
_KEPT_LOCK = threading.Lock()


def _kept(store: OrderedDict[Any, Any], key: Any, make: Callable[[], Any], keep: Callable[[Any], bool]) -> Any:
    """``store[key]``, else ``make()``, kept (the last :data:`KEPT` keys) if ``keep`` says so; a key that cannot
    be hashed (a user's wind model) is never kept."""
    try:
        with _KEPT_LOCK:
            found = store.get(key)
            if found is not None:
                store.move_to_end(key)
                return found
    except TypeError:
        return make()
    value = make()
    if keep(value):
        with _KEPT_LOCK:
            store[key] = value
            while len(store) > KEPT:
                store.popitem(last=False)
    return value


def _build_controller(spec: RunSpec) -> _Controller:
    """The controller of a spec, built and reset for its step, with one BLAS thread: a design is a few small
    solves (the LQR's Riccati equation), which a pool of BLAS threads does not speed up but whose idle threads
    spin after it, competing with the other worker processes for the cores (measured: a 2.4 ms solve took 20 ms
    of wall time under a sweep's load)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        c = make_controller(spec.controller, spec.design, spec.controller_config, spec.saturation)
        every = controller_steps(c, spec.dt)
        try:
            c.reset(every * spec.dt)
            kernel = c.kernel()
        except QuadctlError:
            raise
        except Exception:  # noqa: BLE001  (a faulty controller: its runs fail, through fly())
            kernel = None
    return _Controller(c, every, kernel)


def _controller(spec: RunSpec) -> _Controller:
    """The controller of a spec, built once per (name, config, design, saturation, dt) per process for a
    compiled one (its runs read its records and copy its state, so batches share it; the LQR's design is
    8 ms, a chunk's runs of 5 steps 0.1 ms), per batch for one flown through its Python step (reset and
    stepped by each run: not shared between threads)."""
    key = (spec.controller, _frozen(spec.controller_config), spec.design, spec.saturation, spec.dt)
    return _kept(_KEPT_CONTROLLERS, key, lambda: _build_controller(spec), lambda c: c.kernel is not None)


def _flight(spec: RunSpec, n: int, every: int) -> FlightParams:
    """The checked flight record of a spec's configuration, kept per process: runs that differ only in their
    plant share it, each flown with its own plant (:func:`_with_plant`)."""
    windows = metric_windows(spec.transient_s, spec.event)
    args = (spec.design, spec.saturation, spec.dt, n, every, spec.rate_reference, spec.disturbances, spec.envelope,
            windows, spec.plant_model)
    return _kept(_KEPT_FLIGHTS, args, lambda: flight_params(spec.plant, *args), lambda _: True)


def _with_plant(fp: FlightParams, plant: np.ndarray, payload: np.ndarray) -> FlightParams:
    """``fp`` with the plant of a row of a group's ``plants`` and ``payloads``: :func:`flight_params` of that plant
    (its other fields do not read the plant)."""
    return fp._replace(plant=ModelParams(*plant.tolist()), plant_payload=ModelParams(*payload.tolist()))


#: The fields of a spec its group's runs share: all but its identity, its seed and its plant (with the draw).
_SHARED = operator.attrgetter(*(f.name for f in dataclasses.fields(RunSpec)
                                if f.name not in ("run_id", "sample", "seed", "plant", "sampled")))


def _same_flight(a: RunSpec, b: RunSpec) -> bool:
    """Whether ``a`` and ``b`` fly the same flight but for their plant and seed (the tuples of their shared
    fields compared, identity first: a campaign's runs share its objects)."""
    return bool(_SHARED(a) == _SHARED(b))


class _Resources:
    """Caches shared by the groups of a batch: trajectories."""

    def __init__(self) -> None:
        self.trajectories: dict[str, Trajectory] = {}

    def trajectory(self, spec: RunSpec) -> Trajectory:
        """The resolved trajectory of a spec (a name or path resolved once; an object used as it is)."""
        if not isinstance(spec.trajectory, str):
            return resolve_trajectory(spec.trajectory)
        if spec.trajectory not in self.trajectories:
            self.trajectories[spec.trajectory] = resolve_trajectory(spec.trajectory)
        return self.trajectories[spec.trajectory]


@dataclass
class _Group:
    """Runs of a batch that share one flight but their plant and seed (:func:`_same_flight`), planned once.

    ``members`` their indices in the batch; ``plants``, ``payloads`` (runs, :data:`PLANT_SIZE`) each run's plant
    before and after the payload step; ``fp`` the configuration's flight record (its plant that of some run of
    the configuration, kept from an earlier batch: each run flies its own, :meth:`run_fp`);
    ``draws`` whether the runs draw random numbers (a wind model or sensor noise), then ``streams`` holds each
    run's (wind, noise) generators.
    """

    members: list[int]
    specs: list[RunSpec]
    ctrl: _Controller
    outer: ReferenceLoop
    fp: FlightParams
    loop: Loop | None  # the compiled controller's loop (None: a Python step's, built by fly())
    signals: Signals  # the reference signals, still air
    plants: np.ndarray
    payloads: np.ndarray
    draws: bool
    streams: list[tuple[np.random.Generator, np.random.Generator]]

    def run_fp(self, j: int) -> FlightParams:
        """The flight record of the group's run j."""
        return _with_plant(self.fp, self.plants[j], self.payloads[j])

    def run_signals(self, j: int) -> tuple[Signals, float]:
        """Run j's signals, its wind sampled now (not at planning: a batch holds one wind per thread, not one
        per run), and the time that took (s)."""
        spec = self.specs[j]
        if spec.disturbances.wind is None:
            return self.signals, 0.0
        start = time.perf_counter()
        grid = np.arange(self.fp.n_steps + 1) * self.fp.dt
        wind = sample_wind(spec.disturbances, grid, self.streams[j][0])
        return self.signals._replace(wind=wind), time.perf_counter() - start


def _groups(specs: Sequence[RunSpec]) -> list[list[int]]:
    """The indices of ``specs`` grouped by :func:`_same_flight`, each group in the specs' order."""
    groups: list[list[int]] = []
    for i, spec in enumerate(specs):
        found = next((g for g in reversed(groups) if _same_flight(specs[g[0]], spec)), None)
        if found is None:
            groups.append([i])
        else:
            found.append(i)
    return groups


def _plants(specs: Sequence[RunSpec], payload_mass: float) -> tuple[np.ndarray, np.ndarray]:
    """(plants, the plants from the payload step on) of a group's runs, (runs, :data:`PLANT_SIZE`) floats, as
    :func:`flight_params` makes them (the mass after the step: the plant's plus the payload's); ConfigError
    naming the first run left without a mass."""
    plants = np.array([tuple(s.plant) for s in specs], dtype=float).reshape(len(specs), PLANT_SIZE)
    payloads = plants.copy()
    payloads[:, _MASS] = plants[:, _MASS] + payload_mass
    light = np.flatnonzero(~(payloads[:, _MASS] > 0.0))
    if light.size:
        j = int(light[0])
        raise ConfigError(f"run {specs[j].run_id!r}: payload.mass = {payload_mass:g} kg leaves the vehicle of "
                          f"{plants[j, _MASS]:g} kg with no mass")
    return plants, payloads


_MASS = ModelParams._fields.index("mass")


def _plan(members: list[int], specs: Sequence[RunSpec], res: _Resources) -> _Group:
    """Check and resolve a group of runs (ConfigError naming the run otherwise)."""
    first = specs[members[0]]
    runs = [specs[i] for i in members]
    try:
        n = check_timing(first.duration, first.dt)
        ctrl = _controller(first)
        fp = _flight(first, n, ctrl.every)
        traj = res.trajectory(first)
        vref, pref = grid_reference(traj, first.dt, n)
        outer = outer_loop_for(ctrl.controller, first.design, first.outer_loop)
        outer.reset(first.dt)
        flat = flat_reference(traj, first.dt, n) if outer.reference == "se3" else NO_FLAT
        wind_model = first.disturbances.wind
        if wind_model is not None and not hasattr(wind_model, "sample"):
            raise ConfigError(f"disturbances.wind must be a wind model with .sample(t_grid, rng), got {wind_model!r}")
    except ConfigError as exc:
        raise ConfigError(f"run {first.run_id!r}: {exc}") from None
    draws = wind_model is not None or fp.noise.active or first.disturbances.imu is not None
    streams = []
    for spec in runs:
        try:
            if draws:
                streams.append(run_streams(spec.seed))
            else:  # a run that draws nothing
                check_seed(spec.seed)
        except ConfigError as exc:
            raise ConfigError(f"run {spec.run_id!r}: {exc}") from None
    plants, payloads = _plants(runs, float(first.disturbances.payload.mass))
    loop = None if ctrl.kernel is None else flight_loop(ctrl.kernel.step, fp, first.disturbances, outer.reference)
    return _Group(members, runs, ctrl, outer, fp, loop, Signals(vref, pref, still_air(n + 1), flat), plants,
                  payloads, draws, streams)


@dataclass
class BatchColumns:
    """A batch's results as columns, one entry per spec in the specs' order (:func:`batch_columns`).

    ``specs`` the runs (their identifiers and sampled values are the rows' first columns); ``status``,
    ``cause``, ``reason`` their outcomes; ``metrics`` each metric of :data:`FLIGHT_METRICS` as an array;
    ``final_state`` each run's final plant state (None unless asked for); ``estimates`` each metric of
    :data:`ESTIMATOR_METRICS` as an array (None when no run flies an IMU), valid where ``imu``.
    """

    specs: Sequence[RunSpec]
    status: list[str]
    cause: list[str]
    reason: list[str]
    metrics: dict[str, np.ndarray]
    final_state: list[np.ndarray] | None
    estimates: dict[str, np.ndarray] | None
    imu: np.ndarray

    def rows(self) -> list[dict[str, Any]]:
        """One dict per run: its identifiers, its sampled values (``param_`` keys), its outcome, its metrics
        (Python floats), and ``final_state`` if kept."""
        metrics = {name: values.tolist() for name, values in self.metrics.items()}
        estimates = {name: values.tolist() for name, values in (self.estimates or {}).items()}
        rows = []
        for i, spec in enumerate(self.specs):
            row: dict[str, Any] = {name: getattr(spec, name) for name in IDENTIFIERS}
            row.update({PARAM_PREFIX + key: value for key, value in spec.sampled.items()})
            row.update(status=self.status[i], cause=self.cause[i], reason=self.reason[i])
            row.update({name: values[i] for name, values in metrics.items()})
            if self.imu[i]:
                row.update({name: values[i] for name, values in estimates.items()})
            if self.final_state is not None:
                row["final_state"] = self.final_state[i]
            rows.append(row)
        return rows


class _Results:
    """What a batch's flights write, run by run (index in the batch) or many runs at once, until :meth:`columns`."""

    def __init__(self, specs: Sequence[RunSpec], final_state: bool) -> None:
        n = len(specs)
        self.specs = specs
        self.status, self.cause, self.reason = [_OK.status] * n, [_OK.cause] * n, [_OK.reason] * n
        self.metrics = {name: np.empty(n) for name in FLIGHT_METRICS.names}
        self.final_state: list[np.ndarray] | None = [np.empty(0)] * n if final_state else None
        self.imu = np.array([s.disturbances.imu is not None for s in specs], dtype=bool)
        self.estimates = {name: np.full(n, np.nan) for name in ESTIMATOR_METRICS.names} if self.imu.any() else None

    def _outcome(self, i: int, result: Outcome) -> None:
        self.status[i], self.cause[i], self.reason[i] = result.status, result.cause, result.reason

    def put(self, i: int, sums: FlightSums, result: Outcome, x: np.ndarray,
            estimates: dict[str, float] | None = None) -> None:
        """Run i's metrics from its accumulators, its outcome, its final state and its estimator's metrics."""
        for name, value in FLIGHT_METRICS.compute(sums).items():
            self.metrics[name][i] = value
        if estimates is not None and self.estimates is not None:
            for name, value in estimates.items():
                self.estimates[name][i] = value
        self._outcome(i, result)
        if self.final_state is not None:
            self.final_state[i] = x.copy()

    def put_many(self, members: list[int], metrics: dict[str, np.ndarray], failed: dict[int, Outcome],
                 finals: np.ndarray) -> None:
        """The runs ``members`` at once: their metrics (an array each, in ``members``' order), the outcomes of
        those that failed (by position in ``members``; the others succeeded) and their final states (a row
        each)."""
        rows = np.asarray(members, dtype=np.intp)
        for name, values in metrics.items():
            self.metrics[name][rows] = values
        for j, result in failed.items():
            self._outcome(members[j], result)
        if self.final_state is not None:
            for j, i in enumerate(members):
                self.final_state[i] = finals[j].copy()

    def columns(self) -> BatchColumns:
        """The columns of the batch."""
        return BatchColumns(self.specs, self.status, self.cause, self.reason, self.metrics, self.final_state,
                            self.estimates, self.imu)


_OK = outcome(OK, 0.0)


def _ranges(count: int, parts: int) -> list[tuple[int, int]]:
    """``count`` runs in at most ``parts`` contiguous ranges of nearly equal size."""
    edges = np.linspace(0, count, min(parts, count) + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in itertools.pairwise(edges) if b > a]


#: One call of a group's driver: the group's runs it flies, and the call (which returns its wall time and the
#: time spent sampling its winds, s).
_Call = tuple[list[int], Callable[[], tuple[float, float]]]


class _CompiledFlights:
    """The runs of a group of a compiled controller, flown by calls of its driver (:mod:`quadctl.sim.batch_kernel`)
    into arrays.

    The runs that draw nothing and whose stages read the same records share calls (one range per thread);
    every other run has its own call, with its streams, its wind and its stages' records.
    """

    def __init__(self, group: _Group, threads: int) -> None:
        kern, loop = group.ctrl.kernel, group.loop
        assert kern is not None and loop is not None
        self.group, self.kern, self.loop = group, kern, loop
        self.driver = group_kernel(loop.kernel)
        m = len(group.members)
        self.x0 = plant_state(np.zeros(12), group.fp.rung)
        self.sums = np.empty((m, SUMS_SIZE))
        self.reached = np.zeros(m, dtype=np.int64)
        self.codes = np.zeros(m, dtype=np.int64)
        self.finals = np.empty((m, self.x0.size))
        self.st = loop_state(group.fp)
        self.senses = np.empty((m, self.st.sensed.size))
        self.ostate = np.zeros_like(group.outer.state)
        reference, disturbances = group.outer.reference, group.specs[0].disturbances
        chosen = choose(Setup("vehicle", reference, kern.step, group.fp, disturbances))
        fixed = fixed_params(chosen)
        shared: list[int] = []
        self.calls: list[_Call] = []
        for j in range(m):
            sp = (loop.params if fixed
                  else stage_params(Setup("vehicle", reference, kern.step, group.run_fp(j), disturbances), chosen))
            if not group.draws and sp == loop.params:
                shared.append(j)
            else:
                self.calls.append(([j], functools.partial(self._own, j, sp)))
        spans = _ranges(m, threads) if len(shared) == m else [(j, j + 1) for j in shared]
        self.calls += [(list(range(lo, hi)), functools.partial(self._shared, lo, hi)) for lo, hi in spans]

    def _call(self, lo: int, hi: int, sp: StageParams, signals: Signals, rng: np.random.Generator) -> float:
        """Fly the group's runs lo..hi-1; the wall time (s)."""
        g = self.group
        start = time.perf_counter()
        self.driver(lo, hi, self.kern.params, self.kern.state, g.outer.kernel_params, self.ostate, g.fp, sp,
                    signals, rng, g.plants, g.payloads, self.x0, self.st, self.sums, self.reached, self.codes,
                    self.finals, self.senses)
        return time.perf_counter() - start

    def _shared(self, lo: int, hi: int) -> tuple[float, float]:
        return self._call(lo, hi, self.loop.params, self.group.signals, IDLE_STREAM), 0.0

    def _own(self, j: int, sp: StageParams) -> tuple[float, float]:
        signals, sampling = self.group.run_signals(j)
        rng = self.group.streams[j][1] if self.group.draws else IDLE_STREAM
        return self._call(j, j + 1, sp, signals, rng), sampling

    def load(self) -> None:
        """Load (or compile) the driver with a call that flies no run."""
        if not loaded(self.driver):
            self._call(0, 0, self.loop.params, self.group.signals, IDLE_STREAM)

    def finish(self, timings: Sequence[tuple[float, float]], setup: float, results: _Results) -> None:
        """The group's rows from the arrays, given each call's (wall, sampling) time: a run's wall time is its
        call's over the runs it flew, its setup the batch's share plus the sampling of its wind. The metrics are
        computed for the group's runs at once (:meth:`~quadctl.metrics.table.MetricTable.compute_columns`)."""
        g, m = self.group, len(self.group.members)
        dt = g.fp.dt
        walls, setups = np.empty(m), np.empty(m)
        for (runs, _), (wall, sampling) in zip(self.calls, timings, strict=True):
            walls[runs] = wall / len(runs)
            setups[runs] = setup + sampling
        steps = self.reached.copy()
        sample, step = sums_of_row(list(self.sums.T))
        columns = FlightSums._make((sample, step, dt, steps, np.zeros(m), walls, setups))  # each number an array
        metrics = FLIGHT_METRICS.compute_columns(columns, m)
        failed = {int(j): outcome(int(self.codes[j]), int(steps[j]) * dt) for j in np.flatnonzero(self.codes != OK)}
        results.put_many(g.members, metrics, failed, self.finals)
        if g.specs[0].disturbances.imu is not None and results.estimates is not None:
            for j in range(m):
                for name, value in ESTIMATOR_METRICS.compute(self.senses[j]).items():
                    results.estimates[name][g.members[j]] = value


def _fly_python(group: _Group, j: int, setup: float, results: _Results) -> None:
    """Run j of a group of a controller without a kernel, through its Python step (reset for the run)."""
    spec = group.specs[j]
    signals, sampling = group.run_signals(j)
    rng = group.streams[j][1] if group.draws else IDLE_STREAM
    flight = fly(group.ctrl.controller, group.outer, group.run_fp(j), signals, np.zeros(12), rng, "python",
                 disturbances=spec.disturbances)
    sums = flight.sums._replace(setup_time_s=setup + sampling, unconverged_solves=unconverged(flight.solver))
    estimates = ({name: flight.metrics[name] for name in ESTIMATOR_METRICS.names}
                 if spec.disturbances.imu is not None else None)
    results.put(group.members[j], sums, flight.outcome, flight.x, estimates)


def batch_columns(specs: Sequence[RunSpec], final_state: bool = False, threads: int | None = None) -> BatchColumns:
    """Fly every spec; the results as columns (:class:`BatchColumns`), in the order of ``specs``.

    The arguments and errors are :func:`simulate_batch`'s.
    """
    start = time.perf_counter()
    res = _Resources()
    groups = [_plan(members, specs, res) for members in _groups(specs)]
    workers = threads or default_threads()
    compiled = [_CompiledFlights(g, workers) for g in groups if g.loop is not None]
    for flights in compiled:
        flights.load()
    setup = (time.perf_counter() - start) / max(len(specs), 1)
    calls = [call for flights in compiled for _, call in flights.calls]
    results = _Results(specs, final_state)
    if min(workers, len(calls)) > 1:
        with ThreadPoolExecutor(max_workers=min(workers, len(calls))) as pool:
            timings = list(pool.map(lambda call: call(), calls))
    else:
        timings = [call() for call in calls]
    done = 0
    for flights in compiled:
        flights.finish(timings[done : done + len(flights.calls)], setup, results)
        done += len(flights.calls)
    for group in groups:
        if group.loop is None:
            for j in range(len(group.members)):
                _fly_python(group, j, setup, results)
    return results.columns()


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
    fails in flight only marks its own row ``"failed"``. (:func:`batch_columns` gives the same results as
    columns.)
    """
    return batch_columns(specs, final_state, threads).rows()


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


__all__ = ["KEPT", "BatchColumns", "batch_columns", "default_threads", "flight_of_spec", "loop_is_cached",
           "set_threads", "simulate_batch"]
