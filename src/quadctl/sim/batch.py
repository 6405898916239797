"""The batched engine of the robustness campaigns: many closed-loop flights, one result row each.

:func:`simulate_batch` takes :class:`~quadctl.campaign.spec.RunSpec` objects
and returns one dict per spec: its identifiers (``run_id``, ``campaign``,
``controller``, ``scenario``, ``sample``, ``seed``), its sampled values
(``spec.sampled``, each key prefixed with :data:`PARAM_PREFIX`) and every
column of :data:`~quadctl.campaign.spec.RESULT_COLUMNS`.

Each flight is :func:`quadctl.sim.closed_loop.run_loop`, the loop that
:func:`~quadctl.sim.closed_loop.simulate_track` runs, without a log: the
metrics are accumulated inside it (O(1) memory per run) and turned into the
row by :func:`result_columns`. Runs whose controllers have compiled kernels
are grouped by the kernel's type (step function, parameter and state types)
and each group is flown in chunks of at most :data:`CHUNK_RUNS` runs by one
compiled call with ``numba.prange`` over the runs (all of numba's threads,
handed one run at a time, so that runs that end early do not unbalance
them). The others (the MPC) are flown one by one by the loop's ``py_func``
with :func:`quadctl.sim.common.python_step`. The compiled call is built per
step function (:func:`batch_kernel`) and cached on disk: the first process
that flies a controller compiles it (a few seconds), later ones load it.

A run depends on its spec only: its controller and outer loop are built
from ``spec.design``, the plant is ``spec.plant``, the wind is sampled from
the first child of ``SeedSequence(spec.seed)`` and the sensor noise is drawn
inside the loop from a generator of the second, which belongs to the run
alone (:func:`quadctl.disturbances.run_streams`). So a row does not depend
on the batch, its order, its size or the number of threads (tested), and
equals the metrics of the logged flight :func:`flight_of_spec`
(:func:`quadctl.metrics.track_metrics`), to rounding.

Metric definitions (SI units; sample k is the state at t_k = k dt, k = 0..n,
step k the interval [t_k, t_k+1)):

* ``velocity_rms_x/y/z``: RMS of v_ref - v over the samples with
  t_k >= ``transient_s`` (default 1 s, as
  :class:`~quadctl.experiments.presets.TrackConfig`); ``velocity_rms`` the
  norm of the three (m/s);
* ``position_error_rms`` and ``position_error_max``: RMS and largest
  |p - p_ref| over the samples (m), p_ref the trajectory's position
  (``trajectory.position`` on the grid, precomputed once per trajectory);
* ``L2_Ui``: sqrt(sum_k u_i,k^2 dt) of the input the plant received (zero-order
  hold: exact for the held signal), ``peak_Ui``: the largest |u_i,k| of it;
* ``saturated_fraction``: share of steps where any command was outside its
  saturation bounds (before saturation, as :func:`~quadctl.metrics.track_metrics`);
* ``max_tilt_deg``: largest |phi| or |theta| over the samples;
* ``attitude_error_rms_deg``: how well the attitude controller follows the
  outer loop: RMS over the steps k with t_k >= ``transient_s`` of
  |(phi, theta, psi)_ref,k - (phi, theta, psi)_k| (the true attitude at
  t_k against the reference the outer loop computed from sample k), in deg;
* ``t_end``: time reached, the duration or the failure time; ``status`` "ok"
  or "failed" with ``reason`` (non-finite state, Euler singularity, or the
  envelope's tilt or position limit). A failed run's metrics cover the
  flight up to the failure (a non-finite last sample excluded);
* ``sim_wall_time_s``: the wall time of the compiled call divided by its
  number of runs (the amortised cost of a run; the time of one run inside
  the parallel call is not measured), or the run's own wall time in the
  Python path.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numba import prange
from numba.typed import List

from quadctl._compile import specialise
from quadctl.campaign.spec import RunSpec
from quadctl.controllers import make_controller
from quadctl.controllers.base import AttitudeController, ControllerKernel
from quadctl.disturbances import run_streams
from quadctl.errors import ConfigError
from quadctl.experiments.presets import TrackConfig
from quadctl.outer_loop import OuterLoop
from quadctl.sim.closed_loop import (
    ACC_NAMES,
    ACC_SIZE,
    LoopSetup,
    TrackRun,
    checked_wind,
    failure_reason,
    fly,
    loop_setup,
    no_log,
    run_loop,
    sample_wind,
    simulate_track,
)
from quadctl.sim.common import STATUS_OK, check_timing, controller_steps
from quadctl.trajectories import Trajectory, resolve_trajectory

#: The spec fields copied into every row.
IDENTIFIERS: tuple[str, ...] = ("run_id", "campaign", "controller", "scenario", "sample", "seed")
#: Prefix of the sampled values' keys in a row.
PARAM_PREFIX = "param_"
#: The status of a run that failed in flight.
STATUS_FAILED = "failed"
#: Default time (s) after which velocity errors count, as TrackConfig.transient_s.
DEFAULT_TRANSIENT_S: float = TrackConfig.__dataclass_fields__["transient_s"].default
#: Most runs per compiled call: bounds the memory of the wind series (n+1, 3) sampled beforehand
#: (128 runs of 20 s at 1 ms: 61 MB).
CHUNK_RUNS = 128

_A = {name: i for i, name in enumerate(ACC_NAMES)}

#: Placeholder of :func:`_batch_loop`: the controller step, bound per step function by :func:`batch_kernel`.
STEP: Any = None


def _batch_loop(  # noqa: ANN201
    runs, rngs, vrefs, prefs, winds, x, lower, upper, acc, steps, codes,  # noqa: ANN001
):
    """Fly runs i = 0..N-1 in parallel, each :func:`run_loop` with the step ``STEP`` and without a log.

    Typed lists, one entry per run: ``runs`` of (controller params,
    controller state, outer-loop params, outer-loop state, :class:`LoopSetup`),
    ``rngs`` of noise generators (apart: a tuple holding a generator misses
    numba's fast typing path and costs 20 times more to append), ``vrefs`` and
    ``prefs`` of velocity and position references ((n+1, 3) m/s and m, the
    same arrays for runs on the same grid), ``winds`` of wind series
    ((n+1, 3) m/s, or (0, 3) for still air). ``x`` (N, 12) initial -> final
    states; ``lower``, ``upper`` (N, 4) saturation bounds; outputs ``acc``
    (N, ACC_SIZE), ``steps``, ``codes`` (N,).
    """
    xs, ucmd, us, att = np.zeros((0, 12)), np.zeros((0, 4)), np.zeros((0, 4)), np.zeros((0, 3))
    for j in prange(x.shape[0]):
        i = np.int64(j)
        cparams, cstate, oparams, ostate, setup = runs[i]
        done, code = run_loop(
            STEP, cparams, cstate, oparams, ostate, setup, rngs[i], x[i], vrefs[i], prefs[i], winds[i],
            lower[i], upper[i], acc[i], xs, ucmd, us, att,
        )
        steps[i] = done
        codes[i] = code


def batch_kernel(step: Any) -> Any:
    """The compiled :func:`_batch_loop` of the controller step ``step`` (parallel; cached on disk)."""
    return specialise(_batch_loop, parallel=True, STEP=step)


def result_columns(acc: np.ndarray, steps: int, code: int, dt: float, wall_time_s: float) -> dict[str, Any]:
    """The :data:`RESULT_COLUMNS` of one run from its accumulators ``acc`` (see the module docstring)."""
    a = {name: float(acc[i]) for name, i in _A.items()}
    nan = math.nan
    late = a["n_late"]
    vx, vy, vz = (math.sqrt(a[f"sum_verr2_{c}"] / late) if late > 0 else nan for c in "xyz")
    n_samples = a["n_samples"]
    t_end = steps * dt
    row: dict[str, Any] = {
        "status": STATUS_OK if code == 0 else STATUS_FAILED,
        "reason": "" if code == 0 else failure_reason(code, t_end),
        "t_end": t_end,
        "velocity_rms_x": vx,
        "velocity_rms_y": vy,
        "velocity_rms_z": vz,
        "velocity_rms": math.sqrt(vx * vx + vy * vy + vz * vz),
        "position_error_rms": math.sqrt(a["sum_dist2"] / n_samples) if n_samples > 0 else nan,
        "position_error_max": math.sqrt(a["max_dist2"]) if n_samples > 0 else nan,
    }
    for i in range(1, 5):
        row[f"L2_U{i}"] = math.sqrt(a[f"sum_u2_U{i}"] * dt)
    for i in range(1, 5):
        row[f"peak_U{i}"] = a[f"peak_U{i}"]
    row["saturated_fraction"] = a["n_saturated"] / steps if steps > 0 else 0.0
    row["max_tilt_deg"] = math.degrees(a["max_tilt"])
    n_att = a["n_att"]
    row["attitude_error_rms_deg"] = math.degrees(math.sqrt(a["sum_atterr2"] / n_att)) if n_att > 0 else nan
    row["sim_wall_time_s"] = float(wall_time_s)
    return row


def _frozen(value: Any) -> str:
    """A hashable, order-independent key for a controller config (dict, dataclass or None)."""
    if dataclasses.is_dataclass(value):
        value = dataclasses.asdict(value)
    return json.dumps(value, sort_keys=True, default=repr)


@dataclass
class _Controller:
    """A controller built once for the runs that share it, reset for the period every * dt (s).

    ``kernel`` its compiled step (None: Python path) and ``group`` the key of
    the runs that can share one compiled call (same step, parameter and
    state types).
    """

    controller: AttitudeController
    every: int
    kernel: ControllerKernel | None
    group: Any


@dataclass
class _Plan:
    """One spec, checked and resolved: what its flight needs."""

    index: int
    spec: RunSpec
    ctrl: _Controller
    outer: OuterLoop
    setup: LoopSetup
    trajectory: Trajectory
    wind_rng: np.random.Generator
    noise_rng: np.random.Generator
    lower: np.ndarray
    upper: np.ndarray


class _Resources:
    """Caches shared by the runs of a batch: controllers, trajectories, references."""

    def __init__(self) -> None:
        self.controllers: dict[Any, _Controller] = {}
        self.trajectories: dict[str, Trajectory] = {}
        self.references: dict[Any, tuple[np.ndarray, np.ndarray]] = {}

    def controller(self, spec: RunSpec) -> _Controller:
        """The controller of a spec, built once per (name, config, design, saturation, dt)."""
        key = (spec.controller, _frozen(spec.controller_config), spec.design, spec.saturation, spec.dt)
        if key not in self.controllers:
            c = make_controller(spec.controller, spec.design, spec.controller_config, spec.saturation)
            every = controller_steps(c, spec.dt)
            c.reset(every * spec.dt)
            kern = c.kernel()
            group = None
            if kern is not None:
                state = np.array(kern.state, dtype=float)
                group = (kern.step, numba.typeof(kern.params), numba.typeof(state))
            self.controllers[key] = _Controller(c, every, kern, group)
        return self.controllers[key]

    def trajectory(self, spec: RunSpec) -> Trajectory:
        """The resolved trajectory of a spec (a name or path resolved once; an object used as it is)."""
        if not isinstance(spec.trajectory, str):
            return resolve_trajectory(spec.trajectory)
        if spec.trajectory not in self.trajectories:
            self.trajectories[spec.trajectory] = resolve_trajectory(spec.trajectory)
        return self.trajectories[spec.trajectory]

    def reference(self, traj: Trajectory, dt: float, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(velocity (n+1, 3) m/s, position (n+1, 3) m) of ``traj`` on the grid k dt, once per grid."""
        key = (id(traj), dt, n)
        if key not in self.references:
            t_grid = np.arange(n + 1) * dt
            v = np.ascontiguousarray(traj.velocity(t_grid), dtype=float)
            p = np.ascontiguousarray(traj.position(t_grid), dtype=float)
            if v.shape != (n + 1, 3) or p.shape != (n + 1, 3) or not np.all(np.isfinite(v) & np.isfinite(p)):
                raise ConfigError(
                    f"trajectory {traj.name!r} must give finite (n, 3) velocities and positions"
                )
            self.references[key] = (v, p)
        return self.references[key]


def _plan(index: int, spec: RunSpec, res: _Resources, transient_s: float) -> _Plan:
    """Check and resolve one spec (ConfigError naming the run otherwise)."""
    try:
        n = check_timing(spec.duration, spec.dt)
        ctrl = res.controller(spec)
        wind_rng, noise_rng = run_streams(spec.seed)
        setup = loop_setup(
            spec.plant, spec.design, spec.dt, n, ctrl.every, spec.rate_reference, spec.disturbances,
            spec.envelope, transient_s,
        )
        traj = res.trajectory(spec)
        res.reference(traj, spec.dt, n)
    except ConfigError as exc:
        raise ConfigError(f"run {spec.run_id!r}: {exc}") from None
    lower, upper = spec.saturation.arrays()
    outer = OuterLoop(spec.design, spec.outer_loop)
    return _Plan(index, spec, ctrl, outer, setup, traj, wind_rng, noise_rng, lower, upper)


def _grid(plan: _Plan) -> np.ndarray:
    return np.arange(plan.setup.n_steps + 1) * plan.setup.dt


def _wind(plan: _Plan) -> np.ndarray:
    """The wind of a run on its grid, (n+1, 3) m/s, or (0, 3) without wind."""
    return sample_wind(plan.spec.disturbances, _grid(plan), plan.wind_rng)


def _winds(plans: list[_Plan]) -> list[np.ndarray]:
    """The winds of runs, as :func:`_wind` each; in one call per wind type and grid where the type can.

    A wind model whose type has a static ``sample_batch(models, t_grid,
    rngs)`` (:class:`quadctl.wind.DrydenTurbulence`: compiled, parallel) is
    sampled for all runs of a chunk together.
    """
    winds: list[np.ndarray | None] = [None] * len(plans)
    together: dict[Any, list[int]] = {}
    for i, plan in enumerate(plans):
        model = plan.spec.disturbances.wind
        if model is not None and hasattr(type(model), "sample_batch"):
            together.setdefault((type(model), plan.setup.n_steps, plan.setup.dt), []).append(i)
        else:
            winds[i] = _wind(plan)
    for (cls, _, _), members in together.items():
        grid = _grid(plans[members[0]])
        models = [plans[i].spec.disturbances.wind for i in members]
        sampled = cls.sample_batch(models, grid, [plans[i].wind_rng for i in members])
        for i, w in zip(members, sampled, strict=True):
            winds[i] = checked_wind(w, grid, models[0])
    return winds  # type: ignore[return-value]


def _row(
    plan: _Plan, acc: np.ndarray, steps: int, code: int, wall: float, x: np.ndarray, final_state: bool
) -> dict[str, Any]:
    """The result row of one run."""
    spec = plan.spec
    row: dict[str, Any] = {name: getattr(spec, name) for name in IDENTIFIERS}
    row.update({PARAM_PREFIX + key: value for key, value in spec.sampled.items()})
    row.update(result_columns(acc, steps, code, spec.dt, wall))
    if final_state:
        row["final_state"] = x.copy()
    return row


def _fly_group(plans: list[_Plan], res: _Resources, final_state: bool) -> list[dict[str, Any]]:
    """One compiled parallel call for runs sharing a kernel type."""
    runs, rngs, vrefs, prefs, winds = List(), List(), List(), List(), List()
    for plan, wind in zip(plans, _winds(plans), strict=True):
        s = plan.setup
        kern = plan.ctrl.kernel
        plan.outer.reset(s.dt)
        runs.append((kern.params, np.array(kern.state, dtype=float), plan.outer.kernel_params,
                     np.zeros_like(plan.outer.state), s))
        rngs.append(plan.noise_rng)
        vref, pref = res.reference(plan.trajectory, s.dt, s.n_steps)  # shared by the runs of a grid
        vrefs.append(vref)
        prefs.append(pref)
        winds.append(wind)
    x = np.zeros((len(plans), 12))
    lower = np.ascontiguousarray([p.lower for p in plans])
    upper = np.ascontiguousarray([p.upper for p in plans])
    acc = np.zeros((len(plans), ACC_SIZE))
    steps = np.zeros(len(plans), dtype=np.int64)
    codes = np.zeros(len(plans), dtype=np.int64)
    start = time.perf_counter()
    # Threads take one run at a time (set here: inside the kernel it would not be cacheable).
    previous = numba.set_parallel_chunksize(1)
    try:
        batch_kernel(plans[0].ctrl.kernel.step)(runs, rngs, vrefs, prefs, winds, x, lower, upper, acc, steps, codes)
    finally:
        numba.set_parallel_chunksize(previous)
    wall = (time.perf_counter() - start) / len(plans)
    return [
        _row(p, acc[i], int(steps[i]), int(codes[i]), wall, x[i], final_state) for i, p in enumerate(plans)
    ]


def _fly_python(plan: _Plan, res: _Resources, final_state: bool) -> dict:
    """One run through the loop's py_func (a controller without a compiled kernel)."""
    s = plan.setup
    vref, pref = res.reference(plan.trajectory, s.dt, s.n_steps)
    flight = fly(plan.ctrl.controller, plan.outer, s, np.zeros(12), vref, pref, _wind(plan), plan.lower,
                 plan.upper, plan.noise_rng, engine="python", logs=no_log())
    return _row(plan, flight.acc, flight.steps, flight.code, flight.wall_time_s, flight.x, final_state)


def simulate_batch(
    specs: Sequence[RunSpec], transient_s: float = DEFAULT_TRANSIENT_S, final_state: bool = False
) -> list[dict[str, Any]]:
    """Fly every spec; one result row (dict) per spec, in the order of ``specs``.

    ``transient_s`` (s): velocity errors count from t >= transient_s.
    ``final_state``: add the key ``"final_state"``, the state (12,) at
    ``t_end`` (for checks; not a result column). A spec that cannot be flown
    (invalid timing, delay, seed, controller config...) raises
    :class:`ConfigError` naming its run before any run starts; a run that
    fails in flight only marks its own row ``"failed"``.
    """
    res = _Resources()
    plans = [_plan(i, spec, res, transient_s) for i, spec in enumerate(specs)]
    groups: dict[Any, list[_Plan]] = {}
    python: list[_Plan] = []
    for plan in plans:
        if plan.ctrl.group is None:
            python.append(plan)
        else:
            groups.setdefault(plan.ctrl.group, []).append(plan)
    rows: list[dict[str, Any]] = [{} for _ in plans]
    for members in groups.values():
        for lo in range(0, len(members), CHUNK_RUNS):
            chunk = members[lo : lo + CHUNK_RUNS]
            for plan, row in zip(chunk, _fly_group(chunk, res, final_state)):
                rows[plan.index] = row
    for plan in python:
        rows[plan.index] = _fly_python(plan, res, final_state)
    return rows


def flight_of_spec(spec: RunSpec, engine: str = "auto") -> TrackRun:
    """The same flight as ``spec``'s row, logged: :func:`simulate_track` with the spec's models and seed.

    For inspecting or plotting one run of a campaign; with
    :func:`quadctl.metrics.track_metrics` over it (and ``trajectory.position``
    on ``run.t``) it gives the metrics of the row.
    """
    controller = make_controller(spec.controller, spec.design, spec.controller_config, spec.saturation)
    return simulate_track(
        controller,
        OuterLoop(spec.design, spec.outer_loop),
        spec.plant,
        spec.saturation,
        resolve_trajectory(spec.trajectory),
        spec.duration,
        spec.dt,
        rate_reference=spec.rate_reference,
        engine=engine,
        disturbances=spec.disturbances,
        envelope=spec.envelope,
        seed=spec.seed,
    )


__all__ = [
    "CHUNK_RUNS",
    "DEFAULT_TRANSIENT_S",
    "IDENTIFIERS",
    "PARAM_PREFIX",
    "STATUS_FAILED",
    "flight_of_spec",
    "result_columns",
    "simulate_batch",
]
