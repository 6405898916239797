"""An IMU and its attitude estimator in the closed loop (quadctl.sensors.stage), against closed forms.

* A biased gyro without bias estimation degrades attitude tracking by the amount derived here from the
  filter and the controller's own gain: with a constant gyro bias b and Mahony's filter at ki = 0, the
  estimate leads the truth by b / kp (roll, pitch; b_z / (kp k_psi) in yaw), and the controller sees the
  rates p + b. At a steady state (rates zero, no moment) the LQR's command u = -K (x_hat - x_ref) is
  zero, so with K = [K_a K_r] the estimated angles' error is e_hat = -K_a^-1 K_r b, and the true attitude
  is off its reference by e = e_hat - b / kp. With ki > 0 the filter learns b and the offset vanishes.
* A batch's row of a run with an IMU equals its logged flight's metrics bit for bit, estimator's included.
* A flight without an IMU is the flight it was: the exact stage, equal to the minimal reference loop.
* A campaign stores the estimator's columns only when a scenario flies an IMU; the paths that fly none
  refuse one.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pyarrow.parquet as pq
import pytest

import quadctl.envs  # noqa: F401  (registers the environments)
from quadctl.campaign.config import load_campaign
from quadctl.campaign.storage import read_results
from quadctl.cli import main
from quadctl.controllers import make_controller
from quadctl.disturbances import Disturbances, Envelope
from quadctl.errors import ConfigError
from quadctl.metrics.estimation import ESTIMATOR_METRICS
from quadctl.metrics.flight import metric_windows
from quadctl.outer_loop import outer_loop_for
from quadctl.sensors.estimators import Estimator
from quadctl.sensors.imu import Imu
from quadctl.sim.batch import flight_of_spec, simulate_batch
from quadctl.sim.closed_loop import flight_loop, simulate_track
from quadctl.sim.flight_params import flight_params, reference_signals
from quadctl.sim.spec import RESULT_COLUMNS, RunSpec
from quadctl.study import load_study
from quadctl.trajectories import resolve_trajectory

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from reference_loop import reference_flight  # noqa: E402

pytestmark = pytest.mark.integration

STUDY = load_study("corrected")
PRM = STUDY.vehicle.model_params(STUDY.config.gyro)
SAT = STUDY.vehicle.saturation
DT = 1e-3
QUIET = Imu(gyro_noise_density=0.0, gyro_random_walk=0.0, gyro_bias_sigma=0.0, accel_noise_density=0.0,
            accel_random_walk=0.0, accel_bias_sigma=0.0, heading_noise=0.0)
TIMING = ("sim_wall_time_s", "setup_time_s")


def _hover(name: str, disturbances: Disturbances | None, duration: float = 15.0, transient: float = 10.0):  # noqa: ANN202
    c = make_controller(name, PRM, STUDY.controller_config(name), SAT)
    run = simulate_track(c, outer_loop_for(c, PRM, STUDY.outer_loop), PRM, SAT, resolve_trajectory("hover"),
                         duration, DT, disturbances=disturbances, seed=4, transient_s=transient)
    return c, run


def test_a_biased_gyro_without_bias_estimation_offsets_the_attitude_by_the_closed_form() -> None:
    """The steady offset e = -K_a^-1 K_r b - (b_x, b_y, b_z / k_psi) / kp, within 1 % per axis (the
    neglected terms are of order |b / kp|^2, 3e-6 rad here); the attitude-error metric after the transient
    is |e|; with ki > 0 (ki = kp: roots of s^2 + kp s + ki at -1.05 and -18.9 1/s) the offset falls below 1 % of
    it. (A much faster integral, ki = kp^2 / 4, destabilises this loop: the rates the LQR sees move with b_hat.)"""
    b = np.array([0.02, -0.015, 0.01])
    kp, k_psi = 20.0, 2.0
    imu = Imu(**{**QUIET.__dict__, "gyro_bias": tuple(b)})
    c, run = _hover("lqr", Disturbances(imu=imu, estimator=Estimator(kp=kp, ki=0.0, heading_gain=k_psi)))
    gain = np.asarray(c.gain)
    expected = -np.linalg.solve(gain[:, :3], gain[:, 3:] @ b) - b / np.array([kp, kp, kp * k_psi])
    offset = (run.x[-2000:, 6:9] - run.att_ref[-2000:]).mean(axis=0)
    assert run.status == "ok"
    assert np.allclose(offset, expected, rtol=0.01, atol=0)
    assert run.metrics["attitude_error_rms_deg"] == pytest.approx(np.degrees(np.linalg.norm(expected)), rel=0.01)
    assert np.all(run.estimate["gyro_bias_hat"] == 0.0) and np.all(run.estimate["gyro_bias"] == b)  # type: ignore[index]
    _, learnt = _hover("lqr", Disturbances(imu=imu, estimator=Estimator(kp=kp, ki=kp, heading_gain=k_psi)))
    late = (learnt.x[-2000:, 6:9] - learnt.att_ref[-2000:]).mean(axis=0)
    assert np.all(np.abs(late) < 0.01 * np.abs(expected))
    assert np.allclose(learnt.estimate["gyro_bias_hat"][-1], b, rtol=1e-3)  # type: ignore[index]


def test_exact_sensors_give_the_estimator_nothing_to_err_on() -> None:
    """A quiet, unbiased IMU on a hover: the estimate is the attitude (to the filter's rounding), so the flight
    is the exact one within 1e-9 rad, its estimation error below 1e-9 deg."""
    _, exact = _hover("lqr", None, duration=3.0, transient=1.0)
    _, quiet = _hover("lqr", Disturbances(imu=QUIET), duration=3.0, transient=1.0)
    assert np.abs(quiet.x - exact.x).max() < 1e-9
    assert quiet.metrics["estimate_error_max_deg"] < 1e-9


def test_the_imu_samples_at_its_own_rate_and_the_controller_reads_the_held_sample() -> None:
    """At 250 Hz on a 1 ms step the rates the controller sees change every 4th step only (the gyro's sample,
    held), from k = 0; the true rates change every step."""
    _, run = _hover("lqr", Disturbances(imu=Imu(rate=250.0)), duration=1.0, transient=0.5)
    seen = run.estimate["x_hat"][:-1, 3:]  # type: ignore[index]
    changes = np.flatnonzero(np.any(np.diff(seen, axis=0) != 0.0, axis=1)) + 1
    assert changes.size > 0 and np.all(changes % 4 == 0)
    assert np.all(np.any(np.diff(run.x[:-1, 9:], axis=0) != 0.0, axis=1)[10:])


def _spec(controller: str, seed: int, disturbances: Disturbances) -> RunSpec:
    return RunSpec(run_id=f"{controller}-{seed}", campaign="c", controller=controller, scenario="imu", sample=seed,
                   seed=seed, controller_config=STUDY.controller_config(controller), design=PRM, plant=PRM,
                   saturation=SAT, outer_loop=STUDY.outer_loop, trajectory="helix", duration=3.0, dt=DT,
                   disturbances=disturbances)


def test_a_batch_row_with_an_imu_is_its_logged_flights_metrics_bit_for_bit() -> None:
    """Two runs of different seeds in one batch of two threads: each row's metrics (the estimator's too) equal
    its logged flight's; the seeds give different draws; a run without an IMU has no estimator metric."""
    imu = Disturbances(imu=Imu())
    specs = [_spec("smc", 1, imu), _spec("lqr", 2, imu), _spec("lqr", 3, Disturbances())]
    rows = simulate_batch(specs, threads=2)
    for spec, row in zip(specs[:2], rows[:2], strict=True):
        logged = flight_of_spec(spec).metrics
        assert set(ESTIMATOR_METRICS.names) <= set(row)
        for name, value in logged.items():
            if name not in TIMING:
                assert row[name] == value or (np.isnan(row[name]) and np.isnan(value)), name
    assert rows[0]["estimate_error_rms_deg"] != rows[1]["estimate_error_rms_deg"]
    assert not set(ESTIMATOR_METRICS.names) & set(rows[2])
    assert set(rows[2]) >= set(RESULT_COLUMNS)


def test_a_flight_without_an_imu_is_the_exact_flight_of_the_reference_loop() -> None:
    """No IMU: the exact sensors stage, and the flight ends where the minimal reference loop
    (benchmarks/reference_loop.py) ends, bit for bit; with an IMU the loop flies the IMU stage."""
    c = make_controller("smc", PRM, STUDY.controller_config("smc"), SAT)
    outer = outer_loop_for(c, PRM, STUDY.outer_loop)
    traj = resolve_trajectory("helix")
    run = simulate_track(c, outer, PRM, SAT, traj, 3.0, DT)
    c.reset(DT)
    outer.reset(DT)
    kern = c.kernel()
    assert kern is not None
    vref, _ = reference_signals(traj, np.arange(3001) * DT)
    x = np.zeros(12)
    reference_flight(kern.step)(kern.params, kern.state.copy(), outer.kernel_params, PRM, np.array(SAT.lower),
                                np.array(SAT.upper), vref, DT, 3000, x)
    assert run.x[-1].tobytes() == x.tobytes()
    assert run.estimate is None
    record = flight_params(PRM, PRM, SAT, DT, 10, 1, "zero", Disturbances(), Envelope(), metric_windows(1.0))
    assert flight_loop(kern.step, record).stages["sensors"] == "exact"
    assert flight_loop(kern.step, record, Disturbances(imu=Imu())).stages["sensors"] == "imu"


CAMPAIGN = """
[campaign]
name = "imu"
controllers = ["lqr"]
samples = 1
duration = 1.5
dt = 0.001

[[scenario]]
name = "exact"

[[scenario]]
name = "imu"
imu = { gyro_bias = [0.01, 0.0, 0.0] }
estimator = { ki = 0.0 }
"""


def test_a_campaign_with_an_imu_stores_the_estimators_columns_and_one_without_keeps_its_schema(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The IMU run's row carries the estimator's error, which sweep-show's replay of it gives again; the run
    without an IMU has nulls there; a campaign without an IMU scenario stores the flight table's columns."""
    with_imu = tmp_path / "imu.toml"
    with_imu.write_text(CAMPAIGN)
    without = tmp_path / "exact.toml"
    without.write_text(CAMPAIGN[:CAMPAIGN.index('[[scenario]]\nname = "imu"')])
    assert main(["sweep", str(with_imu), "--out", str(tmp_path / "a")]) == 0
    assert main(["sweep", str(without), "--out", str(tmp_path / "b")]) == 0
    rows = {r["scenario"]: r for r in read_results(tmp_path / "a").to_pylist()}
    assert rows["imu"]["estimate_error_max_roll_deg"] > 0.0
    assert main(["sweep-show", str(tmp_path / "a"), rows["imu"]["run_id"], "--json",
                 "--dest", str(tmp_path / "show")]) == 0
    shown = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert shown["stored_row"] == "equal"
    assert shown["metrics"]["estimate_error_max_roll_deg"] == rows["imu"]["estimate_error_max_roll_deg"]
    assert all(rows["exact"][name] is None for name in ESTIMATOR_METRICS.names)
    part = next((tmp_path / "b" / "runs").glob("part-*.parquet"))
    names = pq.read_schema(part).names
    assert names[names.index("status"):] == list(RESULT_COLUMNS)


def test_the_example_campaign_flies_the_imu_in_three_readings() -> None:
    campaign = load_campaign(Path(__file__).resolve().parents[2] / "examples" / "sensors.toml")
    by_name = {s.name: s.disturbances for s in campaign.scenarios}
    assert by_name["exact"].imu is None
    assert by_name["imu"].imu == Imu() and by_name["imu"].estimator == Estimator()
    assert by_name["imu-aided"].estimator.aiding == "velocity"
    assert by_name["imu-no-bias"].estimator.ki == 0.0


def test_the_paths_that_fly_no_imu_refuse_one_naming_it(tmp_path: Path) -> None:
    """An attitude campaign's scenario and an environment's scenario with an imu table: one error each."""
    path = tmp_path / "attitude.toml"
    path.write_text('[campaign]\nname = "a"\nkind = "attitude"\ncontrollers = ["lqr"]\nsamples = 1\n\n'
                    '[[scenario]]\nname = "imu"\nimu = {}\n')
    with pytest.raises(ConfigError, match=r"scenario 'imu'\.imu: an attitude campaign .* cannot fly it"):
        load_campaign(path)
    with pytest.raises(ConfigError, match="imu: the environments do not fly an IMU"):
        gym.make("quadctl/Tracking-v0", scenario={"imu": {}})
