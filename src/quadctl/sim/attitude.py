"""The attitude study's closed loop (Section 3.1): attitude controller -> saturation -> plant.

The plant is the nonlinear attitude subsystem, eqs. (12)-(17), with the
gyroscopic term at U1 = m g (eq. 19's rotor-speed term computed once per
step, the input being held), integrated by RK4 at step ``dt`` (s). The
controller runs every ``round(Ts / dt)`` steps (its sample time Ts, or every
step when it has none) and its command is held in between (zero-order hold).

Every run is the loop of :mod:`quadctl.sim.pipeline` built for the attitude plant
(:mod:`quadctl.sim.plants`) with the reference held: the closed loop's stages, its
controller call, saturation and checks, on the 6-state plant with Table 3's metric
table (one compiled copy per controller step, cached on disk). It serves every
controller: its own kernel, or the Python step that calls ``command`` and times each
call (:func:`quadctl.sim.common.bind`). U1 is the plant's m g, not saturated.
The run stops at the first sample with a non-finite state, |theta| at the
Euler singularity or a tilt beyond the envelope (:class:`~quadctl.disturbances.Envelope`,
85 deg by default), or at a call that gives no finite command
(:mod:`quadctl.outcome`). Every metric of
:data:`quadctl.metrics.attitude.ATTITUDE_METRICS` is accumulated in the loop.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from quadctl._compile import loaded
from quadctl.controllers.base import AttitudeController, KernelController
from quadctl.disturbances import IDLE_STREAM, Disturbances, Envelope, Torque
from quadctl.errors import ConfigError
from quadctl.metrics.attitude import (
    ATTITUDE_METRICS,
    L2_METRICS,
    AttitudeSums,
    L2Sums,
    zero_angle_error_sums,
    zero_attitude_sample_sums,
    zero_attitude_step_sums,
    zero_input_sums,
)
from quadctl.metrics.table import MetricTable
from quadctl.params import ModelParams, Saturation
from quadctl.plants.ladder import EULER_PLANT, PlantModel
from quadctl.references import AttitudeReference
from quadctl.sim.common import Flight, RunLog, bind, check_timing, controller_steps, finish, timed
from quadctl.sim.flight_params import FlightParams, Signals, attitude_flight_params
from quadctl.sim.pipeline import Loop, Setup, build
from quadctl.sim.plants import plant_state
from quadctl.sim.stages import loop_state

#: Columns of an attitude run's log (one packed array, (n+1, 17)): name -> slice. The command and the
#: input the plant received are U1..U4 (U1 the plant's m g); an attitude run reports U2..U4.
ATTITUDE_LOG_COLUMNS: dict[str, slice] = {"x": slice(0, 6), "u_cmd": slice(7, 10), "u": slice(11, 14)}
ATTITUDE_LOG_WIDTH = 17

#: The signals of a run that reads none (the attitude plant has no reference trajectory, no wind).
_NO_SIGNALS = Signals(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 18)))


class AttitudeTable(NamedTuple):
    """A metric table an attitude run can accumulate: the loop's table (:data:`quadctl.sim.pipeline.METRIC_KINDS`),
    the record of its accumulators, the table of metrics, its empty sample and step accumulators."""

    loop: str
    sums: type
    table: MetricTable
    zero_samples: Callable[[], Any]
    zero_steps: Callable[[], Any]


#: The metric tables of an attitude run: ``"attitude"``, the whole of Table 3 and the step metrics
#: (:data:`~quadctl.metrics.attitude.ATTITUDE_METRICS`); ``"l2"``, Table 3's L2 norms alone
#: (:data:`~quadctl.metrics.attitude.L2_METRICS`, the same L2_x and L2_u in half the time: the tuner's).
ATTITUDE_TABLES: dict[str, AttitudeTable] = {
    "attitude": AttitudeTable("attitude", AttitudeSums, ATTITUDE_METRICS, zero_attitude_sample_sums,
                              zero_attitude_step_sums),
    "l2": AttitudeTable("l2", L2Sums, L2_METRICS, zero_angle_error_sums, zero_input_sums),
}


def _table_signals(ref_table: np.ndarray | None) -> Signals | None:
    """The signals of a flight with a reference per step (n+1, 9), in the table slot's first 9 columns (built
    once for all the flights of a batch); None without one."""
    if ref_table is None:
        return None
    padded = np.zeros((ref_table.shape[0], 18))
    padded[:, :9] = ref_table
    return _NO_SIGNALS._replace(flat=padded)


def attitude_loop(step: Callable[..., None], fp: FlightParams, torque: Torque | None = None, moving: bool = False,
                  table: AttitudeTable = ATTITUDE_TABLES["attitude"]) -> Loop:
    """The compiled loop an attitude flight with the controller step ``step`` and the constants ``fp`` flies:
    the reference held, or read from a table when it is ``moving``; the body moment ``torque`` (None: none);
    the metrics of ``table``."""
    dist = Disturbances() if torque is None else Disturbances(torque=torque)
    return build(Setup("attitude", "table" if moving else "held", step, fp, dist, metrics=table.loop))


def _run(controller: AttitudeController, fp: FlightParams, x0: np.ndarray, ref: np.ndarray, engine: str,
         log: np.ndarray, table: AttitudeTable = ATTITUDE_TABLES["attitude"], torque: Torque | None = None,
         tracked: Signals | None = None) -> Flight:
    setup_start = time.perf_counter()
    x = plant_state(x0, fp.rung)
    signals = _NO_SIGNALS if tracked is None else tracked
    with bind(controller, engine, fp.every * fp.dt) as b:
        loop = attitude_loop(b.step, fp, torque, tracked is not None, table)

        def run(xs: np.ndarray, k_end: int, cstate: np.ndarray, lg: np.ndarray) -> tuple:
            st = loop_state(fp)
            st.o[0] = fp.plant.mass * fp.plant.gravity
            st.ref9[:] = ref
            return loop.kernel(b.params, cstate, (), np.zeros(0), fp, loop.params, signals, IDLE_STREAM, xs,
                               st, lg, 0, k_end, 0, table.zero_samples(), table.zero_steps())

        if not loaded(loop.kernel):  # load (or compile) the loop with a run of no steps: setup
            run(x.copy(), 0, b.state.copy(), log[:1].copy())
        setup = time.perf_counter() - setup_start
        result, wall = timed(lambda: run(x, fp.n_steps, b.state, log))
        return finish(b, controller, result, x, fp.dt, wall, setup, table.sums, table.table)


@dataclass(kw_only=True)
class AttitudeRun(RunLog):
    """The log of one attitude run (:class:`~quadctl.sim.common.RunLog`).

    ``x`` (n+1, 6) states; ``u_cmd`` (n+1, 3) controller output (U2, U3, U4);
    ``u`` (n+1, 3) the same after saturation; ``ref`` (9,) the constant
    reference; ``ref_table`` (n+1, 9) the reference at each sample when it moves (None: ``ref``).
    """

    ref: np.ndarray
    ref_table: np.ndarray | None = None


def _vector(value: Any, size: int, what: str) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (size,) or not np.all(np.isfinite(v)):
        raise ConfigError(f"{what} must be {size} finite numbers, got {value!r}")
    return v


def simulate_attitude(
    controller: AttitudeController,
    prm: ModelParams,
    saturation: Saturation,
    x0: np.ndarray,
    duration: float,
    dt: float,
    ref: np.ndarray | None = None,
    engine: str = "auto",
    envelope: Envelope | None = None,
    torque: Torque | None = None,
    reference: AttitudeReference | None = None,
    plant_model: PlantModel | None = None,
) -> AttitudeRun:
    """Run the attitude study's loop from ``x0`` (6,) for ``duration`` s at step ``dt`` s, logged.

    ``ref`` (9,) defaults to zero (regulation, Section 3.1). ``engine`` is
    ``"compiled"``, ``"python"`` or ``"auto"`` (:func:`quadctl.sim.common.bind`);
    ``envelope`` (default :class:`~quadctl.disturbances.Envelope`) sets the tilt limit; ``torque`` (default:
    none) an external body moment to reject (:class:`~quadctl.disturbances.Torque`); ``reference`` (default:
    ``ref``, constant) a time-varying reference to track (:class:`~quadctl.references.AttitudeReference`,
    on top of ``ref``), logged in the run's ``ref_table``; ``plant_model`` the rung of the plant ladder
    (:class:`~quadctl.plants.ladder.PlantModel`, default the paper's Euler model; the log's ``x`` is the
    6-state Euler view on every rung).
    """
    n = check_timing(duration, dt)
    every = controller_steps(controller, dt)
    x0 = _vector(x0, 6, "initial attitude state")
    r = np.zeros(9) if ref is None else _vector(ref, 9, "attitude reference")
    fp = attitude_flight_params(prm, saturation, dt, n, every, Envelope() if envelope is None else envelope,
                                plant_model=EULER_PLANT if plant_model is None else plant_model)
    log = np.full((n + 1, ATTITUDE_LOG_WIDTH), np.nan)
    moving = reference is not None and reference.active
    ref_table = (reference.table(np.arange(n + 1) * dt) + r) if moving else None  # type: ignore[union-attr]
    flight = _run(controller, fp, x0, r, engine, log, torque=torque, tracked=_table_signals(ref_table))
    reached = flight.steps
    # The inputs of the last sample repeat the one before (none for a run that ended at its start).
    log[reached, 6:] = log[reached - 1, 6:] if reached > 0 else np.nan
    end = reached + 1
    logged = {name: log[:end, cols] for name, cols in ATTITUDE_LOG_COLUMNS.items()}
    return AttitudeRun(
        t=np.arange(end) * dt,
        x=logged["x"],
        u_cmd=logged["u_cmd"],
        u=logged["u"],
        ref=r,
        ref_table=None if ref_table is None else ref_table[:end],
        dt=dt,
        controller_period=every * dt,
        **flight.log_fields(),
    )


def simulate_attitude_batch(
    make: Any,
    prm: ModelParams,
    saturation: Saturation,
    x0s: Sequence[np.ndarray],
    duration: float,
    dt: float,
    engine: str = "auto",
    envelope: Envelope | None = None,
    threads: int | None = None,
    metrics: str = "attitude",
    torque: Torque | None = None,
    reference: AttitudeReference | None = None,
    plant_model: PlantModel | None = None,
) -> list[Flight]:
    """The attitude study from each initial state of ``x0s`` (each (6,)), unlogged, on ``threads`` threads.

    ``make()`` builds a fresh controller for a run (controllers carry state; the
    simulator resets it before each run, so a ``make`` that returns one controller
    flies the runs one after the other with it). Compiled controllers run in
    parallel (the loop releases the GIL); the results are those of
    :func:`simulate_attitude` for each state. ``metrics`` is one of
    :data:`ATTITUDE_TABLES`: the flights' metrics are that table's; ``torque`` an external body moment on
    every flight (default: none); ``reference`` a reference every flight tracks (default: regulation to 0);
    ``plant_model`` the rung every flight integrates (default: the paper's Euler model).
    """
    if metrics not in ATTITUDE_TABLES:
        raise ConfigError(f"metrics {metrics!r} is unknown; allowed: {', '.join(ATTITUDE_TABLES)}")
    table = ATTITUDE_TABLES[metrics]
    from quadctl.sim.batch import default_threads

    n = check_timing(duration, dt)
    env = Envelope() if envelope is None else envelope
    states = [_vector(x0, 6, "initial attitude state") for x0 in x0s]
    first = make()
    every = controller_steps(first, dt)
    fp = attitude_flight_params(prm, saturation, dt, n, every, env,
                                plant_model=EULER_PLANT if plant_model is None else plant_model)
    controllers = [first] + [make() for _ in states[1:]]
    tracked = _table_signals(reference.table(np.arange(n + 1) * dt)) if reference is not None and reference.active \
        else None
    def one(i: int) -> Flight:  # a run keeps no log: one row, a sink (its own: threads share no cache line)
        return _run(controllers[i], fp, states[i], np.zeros(9), engine, np.zeros((1, ATTITUDE_LOG_WIDTH)), table,
                    torque, tracked)

    compiled = isinstance(first, KernelController) or engine == "compiled"  # kernel() needs reset() first
    workers = (threads or default_threads()) if compiled else 1
    if workers <= 1 or len(states) <= 1:
        return [one(i) for i in range(len(states))]
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(one, range(len(states))))


def paper_initial_state() -> np.ndarray:
    """Section 3.1: roll, pitch, yaw 20 deg; p, q, r 10 rad/s."""
    return np.array([np.deg2rad(20.0)] * 3 + [10.0] * 3)


__all__ = [
    "ATTITUDE_LOG_COLUMNS",
    "ATTITUDE_TABLES",
    "ATTITUDE_LOG_WIDTH",
    "AttitudeRun",
    "AttitudeTable",
    "attitude_loop",
    "paper_initial_state",
    "simulate_attitude",
    "simulate_attitude_batch",
]
