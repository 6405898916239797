"""Scoring a candidate: one batch of attitude flights over the evaluation set, reduced to (L2_x, L2_u).

A candidate (a controller's config) is flown from each initial state of the
set with :func:`quadctl.sim.attitude.simulate_attitude_batch` (the compiled
engine) on the preset's plant. Each flight gives Table 3's L2_x (rad s^0.5,
the sum of the three angle errors' L2 norms) and L2_u (N s^0.5, the sum of
the three applied inputs' L2 norms; the loop accumulates these alone,
:data:`quadctl.metrics.attitude.L2_METRICS`: the numbers of the whole Table 3 in half
the time); the candidate's score is their mean (or 95th percentile) over the states. A
flight that fails (a non-finite state, the Euler singularity, a tilt beyond
the envelope, a controller without a finite command) makes the candidate
infeasible: it is a score with ``failed > 0``, not an error. A config the
controller refuses (ConfigError, e.g. an undetectable LQR weighting) is
infeasible the same way.

**Solver status.** A controller that solves an optimisation at each call (the
MPC) reports its solves and the unconverged ones (``Flight.solver``). With
``unconverged = "infeasible"`` (the default of a tuning) a flight with an
unconverged solve counts as failed, so its candidate is infeasible; with
``"penalise"`` it stays feasible and the optimizer adds a penalty
(:mod:`quadctl.tuning.optimize`). Either way the score carries the counts
(``solves``, ``unconverged``), and the log keeps them.

**Cost.** A candidate builds its controller once (the LQR's Riccati solve, the MPC's
solver and its compiled functions) and flies every state with it, one after the other:
the simulator resets a controller before each flight, and a Python-called controller
(the MPC) is not run in threads anyway. Measured on the example's set (16 states of 3 s
at 1 ms, one core): an MPC candidate 0.20 s against 0.69-0.95 s when each flight built
its own MPC (two thirds of it construction); a compiled controller 18 ms, of which the
deep copies per flight were 3.6 ms; 8-9 ms since the states are one batch call and the
loop accumulates the L2 norms alone (against 16 ms with the whole of Table 3, PID, FL,
SMC). The candidates of a round go to the workers as a few large tasks
(:func:`evaluate_tasks`), each under one limit of the linear-algebra thread pools to one
thread (threadpoolctl): OpenBLAS's idle threads otherwise spin after each small solve,
and an LQR candidate cost 49 ms of CPU instead of 19.

:func:`evaluate_tasks` is the task a worker runs (a module-level function of
picklable arguments, :mod:`quadctl.parallel`); :func:`track_task` flies a
helix of Section 3.2 with the outer loop for the held-out check.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from quadctl.disturbances import Envelope, Torque
from quadctl.errors import ConfigError
from quadctl.params import Vehicle
from quadctl.plants.ladder import EULER_PLANT, PlantModel
from quadctl.references import AttitudeReference
from quadctl.tuning.config import InitialStates

if TYPE_CHECKING:
    from quadctl.sim.common import Flight, RunLog

def initial_states(spec: InitialStates, seed: int | None = None, n: int | None = None) -> np.ndarray:
    """The initial states of a seeded uniform sample: (N, 6) attitude states (phi, theta, psi in rad, p, q, r
    in rad/s), or on a 'track' set (N, 12) offsets of the 12-state model from hover at the trajectory's start
    (X, Y, Z in m, zero velocity, then the attitude state)."""
    rng = np.random.default_rng(spec.seed if seed is None else seed)
    count = spec.states if n is None else n
    angles = rng.uniform(-1.0, 1.0, size=(count, 3)) * math.radians(spec.max_angle_deg)
    rates = rng.uniform(-1.0, 1.0, size=(count, 3)) * spec.max_rate
    if spec.kind != "track":
        return np.hstack([angles, rates])
    offsets = rng.uniform(-1.0, 1.0, size=(count, 3)) * spec.max_offset
    return np.hstack([offsets, np.zeros((count, 3)), angles, rates])


@dataclass(frozen=True)
class TrackSet:
    """What a 'track' evaluation's flights fly: ``trajectory`` (a built-in name or a CSV path), the
    attitude law's ``rate_reference`` and the metrics' ``transient_s`` (s), from the preset's track study."""

    trajectory: str
    rate_reference: str = "zero"
    transient_s: float = 1.0


def track_set(spec: InitialStates, preset: str) -> TrackSet | None:
    """The :class:`TrackSet` of a 'track' evaluation under ``preset`` (None for an attitude one)."""
    if spec.kind != "track":
        return None
    from quadctl.study import load_study

    study = load_study(preset)
    return TrackSet(spec.trajectory, study.track.rate_reference, study.track.transient_s)


@dataclass(frozen=True)
class Plant:
    """The plant every candidate flies: the vehicle, the reading of the gyroscopic term, the envelope, the rung
    of the plant ladder (:class:`~quadctl.plants.ladder.PlantModel`, the paper's Euler model by default)."""

    vehicle: Vehicle
    gyro: str
    envelope: Envelope
    plant_model: PlantModel = EULER_PLANT


@dataclass(frozen=True)
class Task:
    """One candidate's batch: ``controller`` with ``config`` from each of ``states`` ((N, 6) as lists);
    ``unconverged`` one of :data:`~quadctl.tuning.config.UNCONVERGED_POLICIES`; ``per_state`` keeps each
    flight's values."""

    controller: str
    config: dict[str, Any]
    states: tuple[tuple[float, ...], ...]
    duration: float
    dt: float
    plant: Plant
    statistic: str = "mean"
    unconverged: str = "infeasible"
    per_state: bool = False
    torque: Torque | None = None  # an external body moment on every flight (quadctl.disturbances.Torque)
    reference: AttitudeReference | None = None  # a reference every flight tracks (None: regulation to 0)
    track: TrackSet | None = None  # the stack flies this trajectory from each state (None: attitude flights)


def _number(v: object, what: str) -> float:
    """A logged number (None is JSON's NaN); ValueError for anything else."""
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"{what} is {type(v).__name__} {v!r}, not a number")
    return float(v)


def _count(v: object, what: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise ValueError(f"{what} is {v!r}, not a count")
    return v


@dataclass(frozen=True)
class Score:
    """A candidate's score: L2_x (rad s^0.5) and L2_u (N s^0.5) over the ok flights, by ``statistic``;
    ``failed`` flights out of ``flights``; ``reason`` the first failure; ``wall_s`` the batch's time and
    ``flight_cpu_s`` the CPU time of its flights alone (s, this thread's: the controller's construction left out);
    ``solves`` and ``unconverged`` the controller's optimisation solves and the unconverged ones;
    ``per_state`` each flight's ``L2_x``, ``L2_u`` and ``ok`` (1.0 or 0.0), when the task asked for them."""

    L2_x: float
    L2_u: float
    failed: int
    flights: int
    reason: str = ""
    wall_s: float = 0.0
    flight_cpu_s: float = 0.0
    solves: int = 0
    unconverged: int = 0
    per_state: dict[str, list[float]] = field(default_factory=dict)

    @property
    def feasible(self) -> bool:
        """Whether every flight ended ok."""
        return self.failed == 0

    def to_json(self) -> dict[str, Any]:
        """The score as a JSON object (with its per-state values if it has them)."""
        out: dict[str, Any] = {"L2_x": self.L2_x, "L2_u": self.L2_u, "failed": self.failed,
                               "flights": self.flights, "reason": self.reason, "wall_s": self.wall_s,
                               "flight_cpu_s": self.flight_cpu_s, "solves": self.solves,
                               "unconverged": self.unconverged}
        if self.per_state:
            out["per_state"] = self.per_state
        return out

    @staticmethod
    def from_json(d: object) -> Score:
        """The inverse of :meth:`to_json` (None, JSON's NaN, back to NaN); ValueError naming what is wrong
        with a damaged record (missing fields, wrong types)."""
        if not isinstance(d, dict):
            raise ValueError(f"the score is {type(d).__name__}, not an object")
        for key in ("L2_x", "L2_u", "failed", "flights"):
            if key not in d:
                raise ValueError(f"the score has no {key}")
        flights = _count(d["flights"], "flights")
        failed = _count(d["failed"], "failed")
        if failed > flights:
            raise ValueError(f"the score has {failed} failed flights of {flights}")
        reason = d.get("reason", "")
        if not isinstance(reason, str):
            raise ValueError(f"reason is {type(reason).__name__}, not text")
        per_state = d.get("per_state", {})
        if not isinstance(per_state, dict) or not all(
                isinstance(v, list) and len(v) == flights for v in per_state.values()):
            raise ValueError("per_state is not an object of lists, one value per flight")
        return Score(_number(d["L2_x"], "L2_x"), _number(d["L2_u"], "L2_u"), failed, flights, reason,
                     _number(d.get("wall_s", 0.0), "wall_s"), _number(d.get("flight_cpu_s", 0.0), "flight_cpu_s"),
                     _count(d.get("solves", 0), "solves"),
                     _count(d.get("unconverged", 0), "unconverged"),
                     {k: [_number(x, k) for x in v] for k, v in per_state.items()})


def reduce(values: np.ndarray, statistic: str) -> float:
    """The mean or the 95th percentile (linear interpolation) of ``values``."""
    if values.size == 0:
        return math.nan
    return float(np.mean(values) if statistic == "mean" else np.percentile(values, 95.0))


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """The linear-algebra libraries' thread pools (OpenBLAS, MKL) limited to one thread inside the block.

    A small solve (a 6x6 Riccati equation) on OpenBLAS's default threads costs
    10 times its one-thread CPU, most of it the pool's threads spinning after
    it; the engine's own parallelism is across candidates and states.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield


def _solver_counts(flight: Flight | RunLog) -> tuple[int, int]:
    """(solves, unconverged) of a flight's solver statistics ((0, 0) without a solver)."""
    solver = flight.solver or {}
    return int(solver.get("solves", 0)), int(solver.get("unconverged", 0))


def _flights(task: Task) -> tuple[Sequence[Flight | RunLog], float]:
    """Fly the task's states with one controller built for the candidate (reset by the simulator before
    each flight); the flights and their CPU time (s); ConfigError if the controller refuses the config.
    Each flight's ``metrics`` hold its ``L2_x`` and ``L2_u``."""
    from quadctl.controllers import make_controller
    from quadctl.sim.attitude import simulate_attitude_batch

    if task.track is not None:
        return _track_flights(task, task.track)
    plant = task.plant
    prm = plant.vehicle.model_params(plant.gyro)
    sat = plant.vehicle.saturation
    controller = make_controller(task.controller, prm, task.config, sat)
    start = time.thread_time()
    flights = simulate_attitude_batch(lambda: controller, prm, sat, [np.asarray(s) for s in task.states],
                                      task.duration, task.dt, envelope=plant.envelope, threads=1, metrics="l2",
                                      torque=task.torque, reference=task.reference, plant_model=plant.plant_model)
    return flights, time.thread_time() - start


#: A tracking flight's effort, L2_u: the sum of the moments' L2 norms (N s^0.5), Table 3's effort. The thrust
#: is left out: its L2 norm is mostly the hover thrust's (m g sqrt(T)), which no controller can change.
TRACK_EFFORT: tuple[str, ...] = ("L2_U2", "L2_U3", "L2_U4")


def _track_flights(task: Task, track: TrackSet) -> tuple[list[RunLog], float]:
    """The 'track' form of :func:`_flights`: the control stack along ``track``'s trajectory from hover at its
    start offset by each state; L2_x the L2 norm of the position error (m s^0.5), L2_u :data:`TRACK_EFFORT`."""
    from quadctl.controllers import make_controller
    from quadctl.disturbances import Disturbances
    from quadctl.outer_loop import outer_loop_for
    from quadctl.sim.closed_loop import simulate_track
    from quadctl.trajectories import resolve_trajectory
    from quadctl.tuning.space import split_outer_loop

    plant = task.plant
    prm = plant.vehicle.model_params(plant.gyro)
    sat = plant.vehicle.saturation
    config, outer_config = split_outer_loop(task.config)
    controller = make_controller(task.controller, prm, config, sat)
    outer = outer_loop_for(controller, prm, outer_config)
    trajectory = resolve_trajectory(track.trajectory)
    start_position = np.asarray(trajectory.position(np.zeros(1)), dtype=float).reshape(-1)[:3]
    dist = Disturbances(torque=task.torque) if task.torque is not None else None
    start = time.thread_time()
    flights: list[RunLog] = []
    for s in task.states:
        x0 = np.asarray(s, dtype=float).copy()
        x0[:3] += start_position
        run = simulate_track(controller, outer, prm, sat, trajectory, task.duration, task.dt, x0,
                             rate_reference=track.rate_reference, disturbances=dist, envelope=plant.envelope,
                             transient_s=track.transient_s, plant_model=plant.plant_model)
        run.metrics["L2_x"] = run.metrics["L2_position"]
        run.metrics["L2_u"] = sum(run.metrics[k] for k in TRACK_EFFORT)
        flights.append(run)
    return flights, time.thread_time() - start


def evaluate_task(task: Task) -> Score:
    """Fly the task's batch and score it (in this process; :func:`evaluate_tasks` limits the threads)."""
    start = time.perf_counter()
    n = len(task.states)
    try:
        flights, cpu = _flights(task)
    except ConfigError as exc:  # gains the controller refuses (an undetectable LQR weighting, ...)
        return Score(math.nan, math.nan, n, n, f"config refused: {exc}", time.perf_counter() - start)
    counts = [_solver_counts(f) for f in flights]
    unconverged_fails = task.unconverged == "infeasible"
    ok = np.array([f.outcome.ok and not (unconverged_fails and u) for f, (_, u) in zip(flights, counts, strict=True)])
    reason = ""
    for f, (s, u) in zip(flights, counts, strict=True):
        if not f.outcome.ok:
            reason = f.outcome.reason
            break
        if unconverged_fails and u:
            reason = f"{u} of {s} solves unconverged"
            break
    l2x = np.array([f.metrics["L2_x"] for f in flights])
    l2u = np.array([f.metrics["L2_u"] for f in flights])
    per_state = {"L2_x": l2x.tolist(), "L2_u": l2u.tolist(), "ok": ok.astype(float).tolist()} if task.per_state else {}
    return Score(reduce(l2x[ok], task.statistic), reduce(l2u[ok], task.statistic), int(n - ok.sum()), n, reason,
                 time.perf_counter() - start, cpu, sum(s for s, _ in counts), sum(u for _, u in counts), per_state)


def evaluate_tasks(tasks: Sequence[Task]) -> list[Score]:
    """The scores of several candidates, flown one after the other in this process (a worker's task)."""
    with one_blas_thread():
        return [evaluate_task(t) for t in tasks]


def chunks(items: Sequence[Any], n: int) -> list[list[Any]]:
    """``items`` dealt round-robin into at most ``n`` non-empty lists (costly candidates spread evenly)."""
    k = max(1, min(n, len(items)))
    return [list(items[i::k]) for i in range(k) if items[i::k]]


@dataclass(frozen=True)
class TrackTask:
    """One helix flight of Section 3.2 (``trajectory``) with ``controller`` at ``config`` in the outer loop
    (``config``'s ``outer_loop`` table, if it has one, for the outer loop's gains), under the preset ``preset``,
    on the plant ladder's rung ``plant``, by ``vehicle`` ('': the preset's own)."""

    controller: str
    config: dict[str, Any]
    trajectory: str
    preset: str
    plant: str = "euler"
    vehicle: str = ""


#: The metrics of a helix flight the held-out check reports.
TRACK_METRICS: tuple[str, ...] = ("velocity_rms", "position_error_rms", "attitude_error_rms_deg")


def track_task(task: TrackTask) -> dict[str, Any]:
    """Fly one helix with the outer loop; its status and :data:`TRACK_METRICS`."""
    import dataclasses

    from quadctl.experiments.closed_loop_study import run_track
    from quadctl.tuning.config import tuning_study
    from quadctl.tuning.space import split_outer_loop

    study = tuning_study(task.preset, task.vehicle, task.plant)
    try:
        config, outer = split_outer_loop(task.config)
        study = dataclasses.replace(study, controllers={**study.controllers, task.controller: config})
        if outer is not None:
            study = dataclasses.replace(study, outer_loop=outer)
        with one_blas_thread():
            res = run_track(study, task.trajectory, task.controller)
    except ConfigError as exc:
        return {"status": "failed", "reason": str(exc), **{m: math.nan for m in TRACK_METRICS}}
    return {"status": res.run.outcome.status, "reason": res.run.outcome.reason,
            **{m: float(res.metrics[m]) for m in TRACK_METRICS}}


def per_state_values(score: Score, statistic_key: str = "L2_x") -> np.ndarray:
    """A score's per-state values of ``statistic_key`` with each failed flight's value as +inf."""
    values = np.asarray(score.per_state.get(statistic_key, []), dtype=float)
    ok = np.asarray(score.per_state.get("ok", np.ones(values.size)), dtype=float) > 0.5
    return np.where(ok, values, np.inf)


def score_counts(scores: Mapping[str, Score]) -> tuple[int, int]:
    """(solves, unconverged solves) summed over ``scores``."""
    return sum(s.solves for s in scores.values()), sum(s.unconverged for s in scores.values())


__all__ = [
    "TRACK_EFFORT",
    "TRACK_METRICS",
    "TrackSet",
    "track_set",
    "Plant",
    "Score",
    "Task",
    "TrackTask",
    "chunks",
    "evaluate_task",
    "evaluate_tasks",
    "initial_states",
    "one_blas_thread",
    "per_state_values",
    "reduce",
    "score_counts",
    "track_task",
]
