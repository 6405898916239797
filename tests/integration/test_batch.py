"""The batched engine (quadctl.sim.batch) against the single-run closed loop it shares its loop with.

A row of :func:`simulate_batch` must equal, metric by metric and bit for bit,
the metrics of the logged flight of the same spec (:func:`flight_of_spec`,
i.e. :func:`simulate_track`: the same compiled loop), and both must equal the
metrics computed afterwards from that flight's log by an independent numpy
implementation (``tests/oracles.py``; to rounding, as sums are taken in
another order). Its final state must be that flight's, bit for bit. A row
must not depend on which other runs share the batch, their order, the batch
size or the number of threads.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numba
import numpy as np
import pytest
from oracles import assert_metrics_close, flight_metrics_from_log

from quadctl.controllers import make_controller
from quadctl.disturbances import Disturbances, Envelope, Motors, Payload, SensorNoise
from quadctl.errors import ConfigError
from quadctl.metrics.flight import FLIGHT_METRICS
from quadctl.outer_loop import OuterLoop
from quadctl.sim.batch import flight_of_spec, simulate_batch
from quadctl.sim.closed_loop import simulate_track
from quadctl.sim.spec import IDENTIFIERS, PARAM_PREFIX, RESULT_COLUMNS, RunSpec
from quadctl.study import load_study
from quadctl.trajectories import resolve_trajectory
from quadctl.wind import DiscreteGust, DrydenTurbulence

pytestmark = pytest.mark.integration

STUDY = load_study("corrected")
PRM = STUDY.vehicle.model_params(STUDY.config.gyro)
SAT = STUDY.vehicle.saturation
DT = 1e-3
TRANSIENT = 1.0

DISTURBED = Disturbances(
    wind=DrydenTurbulence(mean_wind=(2.0, -1.0, 0.0)),
    payload=Payload(time=1.5, mass=0.1),
    sensor_noise=SensorNoise(angles=0.002, rates=0.02, velocity=0.02),
    delay=2 * DT,
    motors=Motors(tau=0.01, w_min=100.0, w_max=1500.0, failed_rotor=2, effectiveness=0.9, failure_time=2.0),
)


def make_spec(controller: str, sample: int = 0, scenario: str = "nominal", duration: float = 3.0,
              disturbances: Disturbances | None = None, envelope: Envelope | None = None,
              plant_mass: float | None = None, trajectory: str = "helix",
              event: tuple[float, float] | None = None) -> RunSpec:
    plant = PRM if plant_mass is None else PRM._replace(mass=plant_mass)
    return RunSpec(
        run_id=f"{controller}-{scenario}-{sample}", campaign="test", controller=controller, scenario=scenario,
        sample=sample, seed=1000 + sample, controller_config=STUDY.controller_config(controller), design=PRM,
        plant=plant, saturation=SAT, outer_loop=STUDY.outer_loop, trajectory=trajectory, duration=duration,
        dt=DT,
        disturbances=Disturbances() if disturbances is None else disturbances,
        envelope=Envelope() if envelope is None else envelope,
        sampled={} if plant_mass is None else {"mass": plant_mass},
        transient_s=TRANSIENT,
        event=event,
    )


#: Metrics that measure the machine, not the flight.
TIMING = ("sim_wall_time_s", "setup_time_s")


def log_metrics(spec: RunSpec) -> tuple[Any, dict[str, float]]:
    """The logged flight of a spec and its metrics computed from the log, independently of the loop."""
    run = flight_of_spec(spec)
    lower, upper = spec.saturation.arrays()
    return run, flight_metrics_from_log(run, lower, upper, spec.transient_s, spec.event)


def same_rows(a: dict, b: dict) -> None:
    """Equal in every column but the times; final states bit for bit."""
    assert a.keys() == b.keys()
    for key in a:
        if key in TIMING:
            continue
        if key == "final_state":
            assert a[key].tobytes() == b[key].tobytes(), a["run_id"]
        elif isinstance(a[key], float) and math.isnan(a[key]):
            assert math.isnan(b[key]), (a["run_id"], key)
        else:
            assert a[key] == b[key], (a["run_id"], key, a[key], b[key])


def test_attitude_error_ranks_the_slow_pid_behind_the_fast_inner_loops() -> None:
    # Section 3.1: the PID settles in about 2 s, LQR/FL/SMC in 0.2-1 s; following the same outer loop, the
    # PID's attitude lags its reference further. The error is also far below the tilt itself.
    rows = {r["controller"]: r for r in simulate_batch([make_spec(c) for c in ("pid", "lqr", "fl", "smc")])}
    for fast in ("lqr", "fl", "smc"):
        assert 0.0 < rows[fast]["attitude_error_rms_deg"] < 0.5 * rows["pid"]["attitude_error_rms_deg"]
        assert rows[fast]["attitude_error_rms_deg"] < 0.2 * rows[fast]["max_tilt_deg"]


@pytest.mark.parametrize("scenario", ["nominal", "disturbed"])
@pytest.mark.parametrize("controller", ["pid", "lqr", "fl", "smc"])
def test_batched_row_equals_the_metrics_of_the_logged_flight(controller: str, scenario: str) -> None:
    if scenario == "nominal":
        spec = make_spec(controller)
    else:
        spec = make_spec(controller, scenario=scenario, disturbances=DISTURBED, plant_mass=1.1 * PRM.mass,
                         event=(1.5, 2.5))
    row = simulate_batch([spec], final_state=True)[0]
    run, expected = log_metrics(spec)
    assert row["status"] == "ok" and run.status == "ok", (row["reason"], run.reason)
    assert row["final_state"].tobytes() == run.x[-1].tobytes()
    # every metric of the table: the campaign row and the single run bit for bit (one loop), ...
    for name in FLIGHT_METRICS.names:
        if name not in TIMING:
            assert row[name] == run.metrics[name] or (math.isnan(row[name]) and math.isnan(run.metrics[name])), name
    # ... and both equal to the metrics computed from the log (to rounding: sums in another order)
    assert set(expected) == set(FLIGHT_METRICS.names) - set(TIMING) - {"unconverged_solves"}
    assert_metrics_close(row, expected, rel=1e-10)
    if scenario == "nominal":
        # and the logged flight is the nominal closed loop, untouched by the disturbance machinery
        c = make_controller(controller, PRM, STUDY.controller_config(controller), SAT)
        helix = resolve_trajectory("helix")
        plain = simulate_track(c, OuterLoop(PRM, STUDY.outer_loop), PRM, SAT, helix, 3.0, DT)
        assert plain.x.tobytes() == run.x.tobytes() and plain.u.tobytes() == run.u.tobytes()
    else:
        assert row["velocity_rms"] > simulate_batch([make_spec(controller)])[0]["velocity_rms"]


def mixed_specs() -> list[RunSpec]:
    """Mixed controllers (a Python-path MPC among them) and scenarios."""
    noisy = Disturbances(sensor_noise=SensorNoise(angles=0.003, rates=0.03, velocity=0.03))
    windy = Disturbances(wind=DrydenTurbulence(mean_wind=(1.0, 1.0, 0.0)))
    heavy = Disturbances(payload=Payload(time=1.0, mass=0.15), delay=2 * DT)
    noisy_windy = dataclasses.replace(noisy, wind=DrydenTurbulence(mean_wind=(1.0, 0.0, 0.0)))
    return [
        make_spec("lqr", 0),
        make_spec("lqr", 1, "noisy", disturbances=noisy),
        make_spec("smc", 2, "windy", disturbances=windy),
        make_spec("pid", 3, "heavy", disturbances=heavy),
        make_spec("fl", 4, "noisy", disturbances=noisy, plant_mass=0.66),
        make_spec("lqr", 5, "windy", disturbances=windy, plant_mass=0.55),
        make_spec("smc", 6, "noisy", disturbances=noisy),
        make_spec("mpc", 7, "noisy", duration=0.3, disturbances=noisy_windy),
        make_spec("lqr", 8, "noisy", disturbances=noisy),
    ]


def test_rows_do_not_depend_on_batch_order_size_or_threads() -> None:
    specs = mixed_specs()
    together = simulate_batch(specs, final_state=True)
    assert [r["run_id"] for r in together] == [s.run_id for s in specs]
    assert all(r["status"] == "ok" for r in together), [r["reason"] for r in together]
    alone = [simulate_batch([s], final_state=True)[0] for s in specs]
    order = np.random.default_rng(0).permutation(len(specs))
    shuffled = simulate_batch([specs[i] for i in order], final_state=True)
    pairs = [row for lo in range(0, len(specs), 2)
             for row in simulate_batch(specs[lo : lo + 2], final_state=True)]
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        one_thread = simulate_batch(specs, final_state=True)
    finally:
        numba.set_num_threads(threads)
    for i, row in enumerate(together):
        same_rows(row, alone[i])
        same_rows(row, shuffled[int(np.flatnonzero(order == i)[0])])
        same_rows(row, pairs[i])
        same_rows(row, one_thread[i])
    # the seeds matter: runs 1, 6 and 8 differ only by controller or seed, and the noise differs
    assert together[1]["final_state"].tobytes() != together[8]["final_state"].tobytes()
    reseeded = dataclasses.replace(specs[8], seed=specs[1].seed, run_id="lqr-reseeded")
    same_rows({**simulate_batch([reseeded], final_state=True)[0], "run_id": "x", "seed": 0, "sample": 0},
              {**together[1], "run_id": "x", "seed": 0, "sample": 0})


def test_any_number_of_threads_gives_the_same_rows() -> None:
    specs = [make_spec("lqr", i, "noisy", duration=1.5, disturbances=Disturbances(
        sensor_noise=SensorNoise(rates=0.05))) for i in range(5)]
    whole = simulate_batch(specs, final_state=True, threads=1)
    for threads in (2, 5):
        for a, b in zip(whole, simulate_batch(specs, final_state=True, threads=threads), strict=True):
            same_rows(a, b)


def test_a_gust_shows_in_the_event_window_metric() -> None:
    """A 1-cosine gust across the path at t = 1.5 s: the peak velocity error in [1.5, 3.5) s grows by far
    more than the whole-flight figures do, and without an event window the metric is undefined."""
    gust = Disturbances(wind=DiscreteGust(start_time=1.5, amplitude=(0.0, 6.0, 0.0), duration=0.5))
    calm, gusty = simulate_batch([make_spec("lqr", 0, duration=4.0, event=(1.5, 3.5)),
                                  make_spec("lqr", 1, "gust", duration=4.0, disturbances=gust, event=(1.5, 3.5))])
    window = gusty["velocity_error_max_event"] / calm["velocity_error_max_event"] - 1.0
    whole = gusty["velocity_rms_flight"] / calm["velocity_rms_flight"] - 1.0
    assert window > 0.5 and window > 5.0 * whole, (window, whole)
    assert math.isnan(simulate_batch([make_spec("lqr", 2, duration=2.0)])[0]["velocity_error_max_event"])


def test_a_row_has_the_identifiers_the_sampled_values_and_every_result_column() -> None:
    spec = make_spec("lqr", 3, plant_mass=0.7, duration=1.5)
    row = simulate_batch([spec])[0]
    assert list(row) == [*IDENTIFIERS, PARAM_PREFIX + "mass", *RESULT_COLUMNS]
    assert {k: row[k] for k in IDENTIFIERS} == {k: getattr(spec, k) for k in IDENTIFIERS}
    assert row[PARAM_PREFIX + "mass"] == 0.7
    assert row["status"] == "ok" and row["reason"] == "" and row["t_end"] == pytest.approx(1.5, rel=1e-12)
    assert row["sim_wall_time_s"] > 0.0


def test_envelope_failures_are_reported_and_do_not_stop_the_other_runs() -> None:
    ok = make_spec("lqr", 0)
    tilt = make_spec("lqr", 1, "tilt", envelope=Envelope(max_tilt_deg=3.0))
    far = make_spec("lqr", 2, "far", envelope=Envelope(max_position_error=0.02))
    dead = make_spec("lqr", 3, "dead-rotor", disturbances=Disturbances(
        motors=Motors(failed_rotor=4, effectiveness=0.0, failure_time=1.0)))
    rows = simulate_batch([tilt, ok, far, dead], final_state=True)
    by_id = {r["run_id"]: r for r in rows}
    same_rows(by_id[ok.run_id], simulate_batch([ok], final_state=True)[0])
    assert by_id[ok.run_id]["status"] == "ok"
    for spec, word in ((tilt, "tilt"), (far, "position"), (dead, "")):
        row = by_id[spec.run_id]
        assert row["status"] == "failed" and word in row["reason"], row["reason"]
        assert 0.0 < row["t_end"] < spec.duration
        assert f"t = {row['t_end']:.4f} s" in row["reason"]
        run = flight_of_spec(spec)  # the logged flight fails at the same step, for the same reason
        assert run.status == "failed" and run.t[-1] == row["t_end"] and run.reason == row["reason"]
        assert run.x[-1].tobytes() == row["final_state"].tobytes()
    assert by_id[tilt.run_id]["max_tilt_deg"] > 3.0
    assert by_id[far.run_id]["position_error_max"] > 0.02
    assert by_id[dead.run_id]["t_end"] > 1.0


def test_a_spec_that_cannot_be_flown_is_refused_before_any_run() -> None:
    bad = dataclasses.replace(make_spec("lqr", 1), disturbances=Disturbances(delay=0.5 * DT))
    with pytest.raises(ConfigError, match="lqr-nominal-1.*whole number of steps"):
        simulate_batch([make_spec("lqr", 0), bad])


def test_runs_that_differ_only_by_plant_and_seed_fly_their_own_flights() -> None:
    """A campaign's chunk: runs that share everything but their sampled plant and seed, flown by the group's
    compiled driver (one call per thread for the runs that draw nothing, one per run otherwise). Each row equals
    its logged flight (flight_of_spec) bit for bit, in the group or alone, on one thread or two: with a payload
    (the plant after the step), a torque whose stage record reads the plant (its arm), sensor noise, and a run
    that fails among runs that do not."""
    from quadctl.disturbances import Torque

    torque = Disturbances(torque=Torque(amplitude=(0.02, 0.0, 0.0), start=0.2))
    noisy = Disturbances(sensor_noise=SensorNoise(angles=0.002, rates=0.02))
    heavy = Disturbances(payload=Payload(time=0.3, mass=0.05))

    def group(scenario: str, disturbances: Disturbances, arm: bool = False) -> list[RunSpec]:
        specs = []
        for i in range(5):
            plant = PRM._replace(mass=PRM.mass * (0.9 + 0.05 * i), arm_length=PRM.arm_length * (1 + 0.1 * i * arm))
            spec = make_spec("lqr", i, scenario, duration=0.6, disturbances=disturbances)
            specs.append(dataclasses.replace(spec, plant=plant, sampled={"mass": plant.mass}))
        return specs

    tight = dataclasses.replace(group("tight", Disturbances())[0], run_id="lqr-tight-x", sample=9,
                                envelope=Envelope(max_position_error=1e-4))
    specs = [*group("mass", Disturbances()), *group("heavy", heavy), *group("torque", torque, arm=True),
             *group("noisy", noisy), tight]
    rows = simulate_batch(specs, final_state=True, threads=1)
    assert [r["status"] for r in rows].count("failed") == 1 and rows[-1]["status"] == "failed"
    for threads in (2,):
        for a, b in zip(rows, simulate_batch(specs, final_state=True, threads=threads), strict=True):
            same_rows(a, b)
    for spec, row in zip(specs, rows, strict=True):
        run = flight_of_spec(spec)
        assert row["final_state"].tobytes() == run.x[-1].tobytes(), spec.run_id
        assert (row["status"], row["cause"], row["reason"]) == (run.status, run.outcome.cause, run.reason)
        for name in FLIGHT_METRICS.names:
            if name not in TIMING:
                a, b = row[name], run.metrics[name]
                assert a == b or (math.isnan(a) and math.isnan(b)), (spec.run_id, name)
    alone = simulate_batch([specs[7]], final_state=True)[0]
    same_rows(alone, rows[7])
    # a later batch of the configuration (its flight record kept from this one's first run) flies its own plants
    for a, b in zip(rows[11:15], simulate_batch(specs[11:15], final_state=True), strict=True):
        same_rows(a, b)
    assert len({r["final_state"].tobytes() for r in rows[10:15]}) == 5  # the arms differ, so do the flights
