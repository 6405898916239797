"""Scoring a candidate: one batch of attitude flights over the evaluation set, reduced to (L2_x, L2_u).

A candidate (a controller's config) is flown from each initial state of the
set with :func:`quadctl.sim.attitude.simulate_attitude_batch` (the compiled
engine, its threads in parallel) on the preset's plant. Each flight gives
Table 3's L2_x (rad s^0.5, the sum of the three angle errors' L2 norms) and
L2_u (N s^0.5, the sum of the three applied inputs' L2 norms,
:data:`quadctl.metrics.attitude.ATTITUDE_METRICS`); the candidate's score is
their mean (or 95th percentile) over the states. A flight that fails (a
non-finite state, the Euler singularity, a tilt beyond the envelope, a
controller without a finite command) makes the candidate infeasible: it is a
score with ``failed > 0``, not an error. A config the controller refuses
(ConfigError, e.g. an undetectable LQR weighting) is infeasible the same way.

:func:`evaluate_task` is the task a worker runs (a module-level function of
picklable arguments, :mod:`quadctl.parallel`); :func:`track_task` flies a
helix of Section 3.2 with the outer loop for the held-out check.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadctl.disturbances import Envelope
from quadctl.errors import ConfigError
from quadctl.params import Vehicle
from quadctl.tuning.config import InitialStates


def initial_states(spec: InitialStates, seed: int | None = None, n: int | None = None) -> np.ndarray:
    """The (N, 6) initial states (phi, theta, psi in rad, p, q, r in rad/s) of a seeded uniform sample."""
    rng = np.random.default_rng(spec.seed if seed is None else seed)
    count = spec.states if n is None else n
    angles = rng.uniform(-1.0, 1.0, size=(count, 3)) * math.radians(spec.max_angle_deg)
    rates = rng.uniform(-1.0, 1.0, size=(count, 3)) * spec.max_rate
    return np.hstack([angles, rates])


@dataclass(frozen=True)
class Plant:
    """The plant every candidate flies: the vehicle, the reading of the gyroscopic term, the envelope."""

    vehicle: Vehicle
    gyro: str
    envelope: Envelope


@dataclass(frozen=True)
class Task:
    """One candidate's batch: ``controller`` with ``config`` from each of ``states`` ((N, 6) as lists)."""

    controller: str
    config: dict[str, Any]
    states: tuple[tuple[float, ...], ...]
    duration: float
    dt: float
    plant: Plant
    statistic: str = "mean"


@dataclass(frozen=True)
class Score:
    """A candidate's score: L2_x (rad s^0.5) and L2_u (N s^0.5) over the ok flights, by ``statistic``;
    ``failed`` flights out of ``flights``; ``reason`` the first failure; ``wall_s`` the batch's time."""

    L2_x: float
    L2_u: float
    failed: int
    flights: int
    reason: str = ""
    wall_s: float = 0.0
    per_state: dict[str, list[float]] = field(default_factory=dict)

    @property
    def feasible(self) -> bool:
        """Whether every flight ended ok."""
        return self.failed == 0

    def to_json(self) -> dict[str, Any]:
        """The score as a JSON object (per-state values left out)."""
        return {"L2_x": self.L2_x, "L2_u": self.L2_u, "failed": self.failed, "flights": self.flights,
                "reason": self.reason, "wall_s": self.wall_s}

    @staticmethod
    def from_json(d: dict[str, Any]) -> Score:
        """The inverse of :meth:`to_json` (None, JSON's NaN, back to NaN)."""
        def num(v: Any) -> float:
            return math.nan if v is None else float(v)

        return Score(num(d["L2_x"]), num(d["L2_u"]), int(d["failed"]), int(d["flights"]), str(d.get("reason", "")),
                     float(d.get("wall_s", 0.0)))


def reduce(values: np.ndarray, statistic: str) -> float:
    """The mean or the 95th percentile (linear interpolation) of ``values``."""
    if values.size == 0:
        return math.nan
    return float(np.mean(values) if statistic == "mean" else np.percentile(values, 95.0))


def _maker(proto: Any, build: Callable[[], Any]) -> Callable[[], Any]:
    """Fresh controllers for a batch: copies of ``proto`` if it has a compiled step (its design, e.g. the
    LQR's Riccati solve, done once), else ``build()`` each time."""
    from quadctl.controllers.base import KernelController

    if isinstance(proto, KernelController):
        return lambda: copy.deepcopy(proto)
    return build


def evaluate_task(task: Task) -> Score:
    """Fly the task's batch and score it (on a worker, or in this process)."""
    from quadctl.controllers import make_controller
    from quadctl.sim.attitude import simulate_attitude_batch

    start = time.perf_counter()
    plant = task.plant
    prm = plant.vehicle.model_params(plant.gyro)
    sat = plant.vehicle.saturation
    n = len(task.states)
    try:
        proto = make_controller(task.controller, prm, task.config, sat)
        flights = simulate_attitude_batch(
            _maker(proto, lambda: make_controller(task.controller, prm, task.config, sat)), prm, sat,
            [np.asarray(s) for s in task.states], task.duration, task.dt, envelope=plant.envelope,
        )
    except ConfigError as exc:  # gains the controller refuses (an undetectable LQR weighting, ...)
        return Score(math.nan, math.nan, n, n, f"config refused: {exc}", time.perf_counter() - start)
    failed = [f for f in flights if not f.outcome.ok]
    l2x = np.array([f.metrics["L2_x"] for f in flights])
    l2u = np.array([f.metrics["L2_u"] for f in flights])
    ok = np.array([f.outcome.ok for f in flights])
    reason = failed[0].outcome.reason if failed else ""
    return Score(reduce(l2x[ok], task.statistic), reduce(l2u[ok], task.statistic), len(failed), n, reason,
                 time.perf_counter() - start, {"L2_x": l2x.tolist(), "L2_u": l2u.tolist()})


@dataclass(frozen=True)
class TrackTask:
    """One helix flight of Section 3.2 (``trajectory``) with ``controller`` at ``config`` in the outer loop,
    under the preset ``preset``."""

    controller: str
    config: dict[str, Any]
    trajectory: str
    preset: str


#: The metrics of a helix flight the held-out check reports.
TRACK_METRICS: tuple[str, ...] = ("velocity_rms", "position_error_rms", "attitude_error_rms_deg")


def track_task(task: TrackTask) -> dict[str, Any]:
    """Fly one helix with the outer loop; its status and :data:`TRACK_METRICS`."""
    import dataclasses

    from quadctl.experiments.closed_loop_study import run_track
    from quadctl.study import load_study

    study = load_study(task.preset)
    study = dataclasses.replace(study, controllers={**study.controllers, task.controller: dict(task.config)})
    try:
        res = run_track(study, task.trajectory, task.controller)
    except ConfigError as exc:
        return {"status": "failed", "reason": str(exc), **{m: math.nan for m in TRACK_METRICS}}
    return {"status": res.run.outcome.status, "reason": res.run.outcome.reason,
            **{m: float(res.metrics[m]) for m in TRACK_METRICS}}


__all__ = [
    "TRACK_METRICS",
    "Plant",
    "Score",
    "Task",
    "TrackTask",
    "evaluate_task",
    "initial_states",
    "reduce",
    "track_task",
]
