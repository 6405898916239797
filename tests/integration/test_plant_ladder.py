"""The plant ladder in flight (issue 23): rungs 2 and 3 selectable wherever a flight is flown.

* Rung 2 (``plant = "rigid_body"``, the quaternion rigid body) flies rung 1's forces: along the helix
  and from the paper's initial attitude its logged 12-state equals rung 1's to the integrator's
  truncation error on the two state forms, which shrinks ~16x when dt halves (RK4), below 1e-9 at
  the finer steps; it flies through 90 deg of pitch, where rung 1 reports its singularity.
* A campaign row on rung 2 equals its logged flight bit for bit; a scenario may fly another rung.
* Rung 3 (``plant = "aero"``) with every aerodynamic coefficient zero is rung 2 on the rotors'
  speeds (to rounding); with parasitic drag, a vehicle holding its position in a steady wind tilts
  by the drag the coefficients predict, more than on rung 2.
* An unknown plant name is one ConfigError naming the allowed values (exit 2 from the CLI).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from quadctl.campaign.config import load_campaign
from quadctl.campaign.runs import build_run_specs
from quadctl.cli import main
from quadctl.controllers import AttitudeController, make_controller
from quadctl.disturbances import Disturbances, Envelope, Motors, Payload, SensorNoise, Torque
from quadctl.errors import ConfigError
from quadctl.experiments.attitude_study import run_attitude
from quadctl.experiments.closed_loop_study import run_track
from quadctl.outer_loop import outer_loop_for
from quadctl.params import AeroCoefficients, builtin_vehicle, load_vehicle
from quadctl.plants.ladder import PlantModel
from quadctl.sim.attitude import paper_initial_state, simulate_attitude
from quadctl.sim.batch import flight_of_spec, simulate_batch
from quadctl.sim.closed_loop import simulate_track
from quadctl.study import load_study
from quadctl.trajectories import resolve_trajectory
from quadctl.wind import ConstantWind, DrydenTurbulence

pytestmark = pytest.mark.integration

STUDY = load_study("corrected")
PRM = STUDY.vehicle.model_params(STUDY.config.gyro)
SAT = STUDY.vehicle.saturation
RIGID = PlantModel("rigid_body")
TIMING = ("sim_wall_time_s", "setup_time_s")


def track(controller: str, plant: PlantModel, dt: float = 1e-3, duration: float = 20.0, trajectory: str = "helix",
          **options: object):  # noqa: ANN201
    c = make_controller(controller, PRM, STUDY.controller_config(controller), SAT)
    return simulate_track(c, outer_loop_for(c, PRM, STUDY.outer_loop), PRM, SAT, resolve_trajectory(trajectory),
                          duration, dt, plant_model=plant, **options)  # type: ignore[arg-type]


def attitude(controller: str, plant: PlantModel, dt: float, duration: float = 10.0):  # noqa: ANN201
    c = make_controller(controller, PRM, STUDY.controller_config(controller), SAT)
    return simulate_attitude(c, PRM, SAT, paper_initial_state(), duration, dt, plant_model=plant)


def unit_quaternion_error(x13: np.ndarray) -> float:
    return abs(float(np.linalg.norm(x13[6:10])) - 1.0)


# --- (1) rung 2 equals rung 1 where rung 1 is defined --------------------------------------------------------


@pytest.mark.parametrize(("controller", "at_1ms"), [("lqr", 5e-9), ("pid", 1e-9)])
def test_rung_2_flies_the_helix_of_rung_1_to_the_integrators_truncation_error(controller: str, at_1ms: float) -> None:
    """Measured (20 s helix): LQR 2.0e-9 at 1 ms, 1.25e-10 at 0.5 ms (x16.3); PID 2.4e-11, 1.3e-12 (x18)."""
    gaps = {}
    for dt in (1e-3, 5e-4):
        euler, rigid = track(controller, PlantModel(), dt), track(controller, RIGID, dt)
        assert euler.outcome.ok and rigid.outcome.ok
        assert rigid.x.shape == euler.x.shape == (int(round(20.0 / dt)) + 1, 12)  # the log keeps its columns
        gaps[dt] = float(np.max(np.abs(rigid.x - euler.x)))
        assert rigid.plant_state.shape == (13,) and unit_quaternion_error(rigid.plant_state) < 1e-12
        for name, value in euler.metrics.items():
            if name not in TIMING:
                assert rigid.metrics[name] == pytest.approx(value, rel=1e-6, abs=1e-9, nan_ok=True), name
    assert gaps[1e-3] < at_1ms and gaps[5e-4] < 1e-9
    assert 10.0 < gaps[1e-3] / gaps[5e-4] < 25.0  # fourth order: 2^4 = 16


@pytest.mark.parametrize("controller", ["lqr", "pid"])
def test_rung_2_flies_the_attitude_study_of_rung_1_to_the_integrators_truncation_error(controller: str) -> None:
    """From the paper's 20 deg and 10 rad/s, 10 s: LQR 1.8e-7, 1.2e-8, 7.6e-10 at 1, 0.5, 0.25 ms; PID 9.1e-9,
    5.6e-10, ... (x14.6-16.4 per halving)."""
    gaps = []
    for dt in (1e-3, 5e-4, 2.5e-4):
        euler, rigid = attitude(controller, PlantModel(), dt), attitude(controller, RIGID, dt)
        assert euler.outcome.ok and rigid.outcome.ok and rigid.x.shape == euler.x.shape
        gaps.append(float(np.max(np.abs(rigid.x - euler.x))))
        assert rigid.metrics["L2_x"] == pytest.approx(euler.metrics["L2_x"], rel=1e-6)
    assert gaps[-1] < 1e-9
    for coarse, fine in zip(gaps, gaps[1:], strict=False):
        assert 10.0 < coarse / fine < 25.0


def test_the_table_3_defaults_fly_the_euler_plant() -> None:
    assert STUDY.config.plant == "euler" and STUDY.plant_model() == PlantModel()
    assert track("lqr", PlantModel(), duration=1.0).plant_state.shape == (12,)


# --- (2) through 90 deg of pitch -----------------------------------------------------------------------------


class PitchTorque(AttitudeController):
    """Open loop: a constant pitch input U3 (N), whatever the state: the vehicle pitches over and keeps turning."""

    name = "pitch-torque"

    def reset(self, dt: float) -> None:  # noqa: D102, ARG002
        pass

    def command(self, t: float, x: np.ndarray, ref: np.ndarray) -> np.ndarray:  # noqa: D102, ARG002
        return np.array([0.0, 0.5, 0.0])


def test_rung_2_pitches_through_90_deg_where_rung_1_meets_its_singularity() -> None:
    """0.5 N of U3 (0.1 N m) against K_d^R: q settles near 0.67 rad/s, so 3 s turn the vehicle past 90 deg of
    pitch (the envelope lifted to 180 deg, which a rigid body needs there). Without the rotors' gyroscopic
    term (I_R = 0) the turn is a pure pitch; with it, the rotors' small roll lets rung 1's Euler angles swing
    round the singularity (phi and psi flip by pi) instead of meeting it."""
    prm = PRM._replace(rotor_inertia=0.0)
    envelope = Envelope(max_tilt_deg=180.0)
    runs = {kind: simulate_attitude(PitchTorque(prm), prm, SAT, np.zeros(6), 3.0, 1e-3, envelope=envelope,
                                    plant_model=PlantModel(kind)) for kind in ("euler", "rigid_body")}
    euler, rigid = runs["euler"], runs["rigid_body"]
    assert euler.outcome.cause == "euler_singularity" and 1.0 < euler.outcome.time < 3.0
    assert rigid.outcome.ok and rigid.outcome.time == 3.0
    q = rigid.plant_state
    assert np.all(np.isfinite(q)) and unit_quaternion_error(q) < 1e-9
    turned = 2.0 * math.atan2(q[8], q[6])  # about body y, from level: the pitch angle unwrapped (roll stays small)
    assert turned > math.radians(100.0)
    # the two agree while rung 1 is well defined, and the view past 90 deg is the same attitude
    level = np.abs(euler.x[:, 1]) < math.radians(80.0)
    assert np.max(np.abs(rigid.x[: len(euler.t)][level] - euler.x[level])) < 1e-6
    pitch = rigid.x[:, 1]
    assert pitch.max() > math.radians(89.9) and np.all(np.abs(pitch) <= math.pi / 2)
    phi, theta = rigid.x[-1, :2]
    assert math.cos(theta) * math.cos(phi) == pytest.approx(1.0 - 2.0 * (q[7] ** 2 + q[8] ** 2), abs=1e-12)  # R22
    assert np.all(np.isfinite(rigid.x))


# --- (3) a campaign flies the rung it names ------------------------------------------------------------------


CAMPAIGN = """[campaign]
name = "ladder"
controllers = ["lqr"]
samples = 1
seed = 3
duration = 3.0
plant = "rigid_body"

[[scenario]]
name = "nominal"

[[scenario]]
name = "paper"
plant = "euler"

[[scenario]]
name = "disturbed"
delay = 0.002
wind = { type = "dryden", mean_wind = [2.0, -1.0, 0.0] }
payload = { time = 1.5, mass = 0.1 }
sensor_noise = { angles = 0.002, rates = 0.02, velocity = 0.02 }
motors = { tau = 0.01, w_min = 100.0, w_max = 1500.0, failed_rotor = 2, effectiveness = 0.9, failure_time = 2.0 }
"""


def test_a_campaign_row_on_rung_2_is_its_logged_flight_bit_for_bit(tmp_path: Path) -> None:
    path = tmp_path / "ladder.toml"
    path.write_text(CAMPAIGN)
    campaign = load_campaign(path)
    specs = build_run_specs(campaign)
    kinds = {s.scenario: s.plant_model.kind for s in specs}
    assert kinds == {"nominal": "rigid_body", "paper": "euler", "disturbed": "rigid_body"}
    assert campaign.to_json()["campaign"]["plant"] == "rigid_body"
    rows = {r["scenario"]: r for r in simulate_batch(specs, final_state=True, threads=2)}
    for spec in specs:
        row, run = rows[spec.scenario], flight_of_spec(spec)
        assert row["status"] == run.outcome.status == "ok"
        for name, value in run.metrics.items():
            if name not in TIMING:
                assert row[name] == value or (math.isnan(row[name]) and math.isnan(value)), (spec.scenario, name)
        assert row["final_state"].tobytes() == run.plant_state.tobytes()
        assert row["final_state"].shape == ((12,) if spec.scenario == "paper" else (13,))
    # the nominal scenario is the paper's on another rung: the same flight to the truncation error
    gap = abs(rows["nominal"]["velocity_rms"] - rows["paper"]["velocity_rms"])
    assert 0.0 < gap < 1e-8


def test_a_spec_on_rung_2_with_every_disturbance_flies_as_its_single_flight() -> None:
    dist = Disturbances(wind=DrydenTurbulence(mean_wind=(2.0, -1.0, 0.0)), payload=Payload(time=1.5, mass=0.1),
                        sensor_noise=SensorNoise(angles=0.002, rates=0.02, velocity=0.02), delay=0.002,
                        motors=Motors(tau=0.01, w_min=100.0, w_max=1500.0))
    euler = track("smc", PlantModel(), duration=3.0, disturbances=dist, seed=5)
    rigid = track("smc", RIGID, duration=3.0, disturbances=dist, seed=5)
    assert euler.outcome.ok and rigid.outcome.ok
    assert np.max(np.abs(rigid.x - euler.x)) < 1e-6  # the same noise and wind draws on both rungs


# --- (4) bad input ---------------------------------------------------------------------------------------------


ALLOWED = "'euler', 'rigid_body', 'aero'"


def test_an_unknown_plant_is_one_config_error_naming_the_allowed_ones(tmp_path: Path,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ConfigError, match="plant 'quaternion' is unknown; allowed: euler, rigid_body, aero"):
        PlantModel("quaternion")
    with pytest.raises(ConfigError, match=f"study.plant: expected one of {ALLOWED}, got 'quaternion'"):
        load_study(overrides={"plant": "quaternion"})
    bad = tmp_path / "bad.toml"
    bad.write_text(CAMPAIGN.replace('plant = "rigid_body"', 'plant = "quaternion"'))
    with pytest.raises(ConfigError, match=f"bad.toml: campaign.plant: expected one of {ALLOWED}"):
        load_campaign(bad)
    bad.write_text(CAMPAIGN.replace('plant = "euler"', 'plant = "Euler"'))
    with pytest.raises(ConfigError, match="scenario 'paper'.plant: expected one of '', 'euler'"):
        load_campaign(bad)
    assert main(["track", "--trajectory", "helix", "--controller", "lqr", "--plant", "quaternion"]) == 2
    err = capsys.readouterr().err
    assert f"study.plant: expected one of {ALLOWED}, got 'quaternion'" in err and err.count("\n") == 1
    config = tmp_path / "config.toml"
    config.write_text('[study]\nplant = "quaternion"\n')
    assert main(["attitude", "--controller", "lqr", "--config", str(config)]) == 2
    err = capsys.readouterr().err
    assert "study.plant" in err and ALLOWED in err and err.count("\n") == 1


def test_rung_3_refuses_an_external_moment() -> None:
    torque = Disturbances(torque=Torque(amplitude=(0.05, 0.0, 0.0)))
    with pytest.raises(ConfigError, match="torque: an external moment is not modelled on plant = 'aero'"):
        track("lqr", PlantModel("aero"), duration=0.1, disturbances=torque)


# --- the commands fly the rung -------------------------------------------------------------------------------


def test_track_and_attitude_fly_the_rung_of_the_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = tmp_path / "rigid.toml"
    config.write_text('[study]\nplant = "rigid_body"\n')
    assert main(["track", "--trajectory", "helix", "--controller", "lqr", "--duration", "2", "--config", str(config),
                 "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["plant"] == "rigid_body" and d["status"] == "ok"
    study = load_study("corrected", config, track_overrides={"duration": 2.0})
    assert study.plant_model() == RIGID
    expected = run_track(study, "helix", "lqr").metrics
    assert d["metrics"]["velocity_rms"] == expected["velocity_rms"]
    assert main(["attitude", "--controller", "lqr", "--duration", "2", "--plant", "rigid_body", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["study"]["plant"] == "rigid_body" and d["status"] == "ok"
    study = load_study("corrected", overrides={"duration": 2.0, "plant": "rigid_body"})
    assert d["metrics"]["L2_x"] == run_attitude(study, "lqr").metrics["L2_x"]


# --- rung 3 --------------------------------------------------------------------------------------------------

#: Rotors that stay clear of zero speed: eq. (19)'s f(u) (and rung 3's speeds) are sqrt of the squared speeds,
#: which is not Lipschitz at zero, so a rotor at rest turns rounding into 1e-9 gaps between the rungs.
ROTORS = Disturbances(motors=Motors(tau=0.02, w_min=100.0, w_max=1200.0, failed_rotor=2, effectiveness=0.8,
                                    failure_time=5.0))


def test_rung_3_without_aerodynamics_is_rung_2_on_the_rotors_speeds() -> None:
    """Measured: 8.1e-15 in the state, 1.6e-14 in the input over the 20 s helix (lag, limits, a fault at 5 s)."""
    rigid = track("lqr", RIGID, disturbances=ROTORS)
    aero = track("lqr", PlantModel("aero"), disturbances=ROTORS)
    assert rigid.outcome.ok and aero.outcome.ok
    assert np.max(np.abs(aero.x - rigid.x)) < 1e-12 and np.max(np.abs(aero.u - rigid.u)) < 1e-12
    assert np.max(np.abs(aero.plant_state - rigid.plant_state)) < 1e-12


def tilt_deg(run) -> float:  # noqa: ANN001
    phi, theta = run.x[-1, 6], run.x[-1, 7]
    return math.degrees(math.acos(math.cos(phi) * math.cos(theta)))


def test_parasitic_drag_tilts_a_vehicle_holding_its_position_in_a_steady_wind_by_the_predicted_amount() -> None:
    """Hovering in a 5 m/s wind, the vehicle's thrust leans against the drag: tan(tilt) = F / (m g), with
    F = K_d^L V on rung 2 and K_d^L V + c_D V^2 with isotropic parasitic drag on rung 3 (the quadratic drag
    -|v| c_D v is then the same in every frame). Measured: 7.2616 and 11.9897 deg, both to 1e-10 deg."""
    wind, c = 5.0, 0.02
    dist = Disturbances(wind=ConstantWind(velocity=(wind, 0.0, 0.0)))
    weight = PRM.mass * PRM.gravity
    rigid = track("lqr", RIGID, trajectory="hover", disturbances=dist)
    aero = track("lqr", PlantModel("aero", AeroCoefficients(parasitic=(c, c, c))), trajectory="hover",
                 disturbances=dist)
    assert rigid.outcome.ok and aero.outcome.ok
    assert tilt_deg(rigid) == pytest.approx(math.degrees(math.atan(PRM.lin_drag * wind / weight)), abs=1e-6)
    assert tilt_deg(aero) == pytest.approx(math.degrees(math.atan((PRM.lin_drag * wind + c * wind**2) / weight)),
                                           abs=1e-6)
    assert tilt_deg(aero) > tilt_deg(rigid) + 4.0
    for run in (rigid, aero):  # held in place: the outer loop's integral takes the drag
        assert np.max(np.abs(run.x[-1, 3:6])) < 1e-6


def coast(plant: PlantModel, theta: float, duration: float = 100.0, dt: float = 5e-3) -> np.ndarray:
    """The plant's final state after ``duration`` s of open loop: the thrust that holds the weight at the pitch
    ``theta`` (rad), no attitude command (equal rotor speeds: no moment), still air; the held-command loop of
    the environments (:mod:`quadctl.sim.pipeline`, reference and command held)."""
    from quadctl.metrics.flight import metric_windows, zero_sample_sums, zero_step_sums
    from quadctl.sim.flight_params import Signals, flight_params, no_log
    from quadctl.sim.pipeline import Setup, build
    from quadctl.sim.plants import plant_state
    from quadctl.sim.stages import loop_state

    n = int(round(duration / dt))
    fp = flight_params(PRM, PRM, SAT, dt, n, 1, "zero", Disturbances(), Envelope(max_position_error=1e6),
                       metric_windows(0.0), plant)
    loop = build(Setup("vehicle", "held", None, fp))
    st = loop_state(fp)
    st.o[0] = PRM.mass * PRM.gravity / math.cos(theta)
    x0 = np.zeros(12)
    x0[7] = theta
    x = plant_state(x0, fp.rung)
    zeros = np.zeros((n + 1, 3))
    _, _, code, _, _ = loop.kernel((), np.zeros(0), (), np.zeros(0), fp, loop.params, Signals(zeros, zeros, zeros),
                                   np.random.default_rng(0), x, st, no_log(), 0, n, 0, zero_sample_sums(),
                                   zero_step_sums())
    assert code == 0
    return x


def test_drag_lowers_the_steady_speed_at_a_constant_tilt() -> None:
    """Tilted by 10 deg, the thrust's horizontal part m g tan(theta) is balanced by the drag at the steady
    speed: K_d^L v on rung 2 (6.92 m/s), K_d^L v + c_D v^2 with isotropic parasitic drag (4.37 m/s for
    c_D = 0.02 kg/m), and lower with the rotors' H-force. 100 s are 25 time constants m / K_d^L of rung 2."""
    theta, c = math.radians(10.0), 0.02
    push = PRM.mass * PRM.gravity * math.tan(theta)
    rigid = coast(RIGID, theta)
    parasitic = coast(PlantModel("aero", AeroCoefficients(parasitic=(c, c, c))), theta)
    h_force = coast(PlantModel("aero", AeroCoefficients(rotor_drag=2e-5)), theta)
    for x in (rigid, parasitic, h_force):
        assert unit_quaternion_error(x) < 1e-12 and np.max(np.abs(x[10:13])) < 1e-12  # no moment: no rotation
    assert -rigid[3] == pytest.approx(push / PRM.lin_drag, rel=1e-6)
    k = PRM.lin_drag
    assert -parasitic[3] == pytest.approx((-k + math.sqrt(k * k + 4.0 * c * push)) / (2.0 * c), rel=1e-6)
    assert abs(rigid[5]) < 1e-9 and abs(parasitic[5]) < 1e-9  # horizontal drag: the weight stays held
    assert 0.0 < -h_force[3] < -rigid[3] and 0.0 < -parasitic[3] < -rigid[3]


def test_a_vehicle_file_gives_rung_3_its_coefficients(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    vehicle = tmp_path / "draggy.toml"
    vehicle.write_text('[vehicle]\nbase = "rinaldi2023"\nname = "draggy"\n\n[aero]\nparasitic = [0.02, 0.02, 0.02]\n'
                       'rotor_drag = 1e-6\n')
    v = load_vehicle(vehicle)
    assert v.aero == AeroCoefficients(rotor_drag=1e-6, parasitic=(0.02, 0.02, 0.02))
    assert v.to_dict()["aero"]["parasitic"] == [0.02, 0.02, 0.02] and "aero" not in builtin_vehicle().to_dict()
    assert v.with_values(mass=0.7).aero == v.aero and v.with_values(aero={"flap_coeff": 1e-7}).aero.flap_coeff == 1e-7
    assert main(["vehicle", "--vehicle", str(vehicle)]) == 0
    assert "parasitic      = 0.02, 0.02, 0.02" in capsys.readouterr().out
    config = tmp_path / "aero.toml"
    config.write_text(f'[study]\nplant = "aero"\nvehicle = "{vehicle.name}"\n')
    assert main(["track", "--trajectory", "hover", "--controller", "lqr", "--duration", "1", "--config", str(config),
                 "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["plant"] == "aero" and d["status"] == "ok" and d["vehicle_parameters"]["aero"]["rotor_drag"] == 1e-6
    vehicle.write_text('[vehicle]\nbase = "rinaldi2023"\n[aero]\nparasitic = [-0.1, 0.0, 0.0]\n')
    with pytest.raises(ConfigError, match=r"draggy.toml: aero.parasitic\[0\]: expected"):
        load_vehicle(vehicle)
    vehicle.write_text('[vehicle]\nbase = "rinaldi2023"\n[aero]\nk_d = 0.1\n')
    with pytest.raises(ConfigError, match="unknown key aero.k_d; allowed: flap_coeff, inflow_drag"):
        load_vehicle(vehicle)


def test_the_attitude_study_flies_rung_3() -> None:
    """From the paper's 10 rad/s the LQR asks for squared rotor speeds below zero, which rung 3's rotors cannot
    give (they only push; rung 2 realises any U): L2_x 0.82 rad s^0.5 against rung 2's 0.37 (measured). The
    rotation-induced airspeed adds the aerodynamic terms on top, by a little."""
    bare = attitude("lqr", PlantModel("aero"), 1e-3, 3.0)
    run = attitude("lqr", PlantModel("aero", AeroCoefficients(rotor_drag=1e-6, flap_coeff=1e-7)), 1e-3, 3.0)
    assert run.outcome.ok and np.all(np.isfinite(run.x)) and unit_quaternion_error(run.plant_state) < 1e-12
    assert np.all(run.plant_state[:6] == 0.0)  # the subsystem's body at rest
    assert run.metrics["L2_x"] != bare.metrics["L2_x"]
    assert run.metrics["L2_x"] == pytest.approx(bare.metrics["L2_x"], rel=0.05)
    assert bare.metrics["L2_x"] > attitude("lqr", RIGID, 1e-3, 3.0).metrics["L2_x"]


# --- tuning ----------------------------------------------------------------------------------------------


def test_a_tuners_candidate_flies_the_rung_of_its_tuning(tmp_path: Path) -> None:
    """``[tune] plant``: each candidate's attitude flights are the study's on that rung, bit for bit."""
    from quadctl.tuning.config import load_tuning
    from quadctl.tuning.evaluate import Plant, Task, evaluate_task

    rng = np.random.default_rng(7)
    states = [rng.uniform(-1.0, 1.0, 6) * np.r_[np.radians([60.0] * 3), [10.0] * 3] for _ in range(3)]
    config = STUDY.controller_config("lqr")
    plant = Plant(STUDY.vehicle, STUDY.config.gyro, Envelope(), RIGID)
    score = evaluate_task(Task("lqr", config, tuple(tuple(s) for s in states), 0.4, 1e-3, plant, per_state=True))
    runs = [simulate_attitude(make_controller("lqr", PRM, config, SAT), PRM, SAT, x0, 0.4, 1e-3, plant_model=RIGID)
            for x0 in states]
    for key in ("L2_x", "L2_u"):
        np.testing.assert_array_equal(score.per_state[key], [r.metrics[key] for r in runs])
    euler = [simulate_attitude(make_controller("lqr", PRM, config, SAT), PRM, SAT, x0, 0.4, 1e-3) for x0 in states]
    assert [r.metrics["L2_x"] for r in runs] != [r.metrics["L2_x"] for r in euler]
    path = tmp_path / "tune.toml"
    path.write_text('[tune]\ncontrollers = ["lqr"]\nbudgets = [2.0]\nplant = "rigid_body"\n')
    assert load_tuning(path).settings.plant == "rigid_body"
    path.write_text('[tune]\ncontrollers = ["lqr"]\nbudgets = [2.0]\nplant = "quaternion"\n')
    with pytest.raises(ConfigError, match=f"tune.plant: expected one of {ALLOWED}"):
        load_tuning(path)


def test_an_attitude_campaign_flies_its_plant_rung() -> None:
    """An attitude campaign with ``plant = "rigid_body"`` flies rung 2: its row is simulate_attitude's on that
    rung, bit for bit, and differs from the same run on rung 1 only by the integrator's truncation error."""
    from quadctl.campaign.attitude import attitude_row, build_attitude_specs, fly
    from quadctl.campaign.config import campaign_from_dict

    raw = {"campaign": {"name": "rungs", "kind": "attitude", "controllers": ["lqr"], "samples": 2, "duration": 1.0,
                        "dt": 0.001, "plant": "rigid_body"},
           "reference": {"kind": "step", "axis": "roll", "amplitude": 0.2, "start": 0.2},
           "scenario": [{"name": "rung2"}, {"name": "rung1", "plant": "euler"}]}
    specs = build_attitude_specs(campaign_from_dict(raw, Path("."), {}))
    rung2 = [s for s in specs if s.scenario == "rung2"][0]
    rung1 = [s for s in specs if s.scenario == "rung1"][0]
    assert (rung2.plant_model.kind, rung1.plant_model.kind) == ("rigid_body", "euler")
    ctrl = make_controller("lqr", rung2.design, rung2.controller_config, rung2.saturation)
    own = simulate_attitude(ctrl, rung2.plant, rung2.saturation, np.asarray(rung2.initial_state), rung2.duration,
                            rung2.dt, reference=rung2.reference, plant_model=PlantModel("rigid_body"))
    a, b = fly(rung2), fly(rung1)
    assert np.array_equal(a.x, own.x) and attitude_row(rung2, a)["L2_x"] == attitude_row(rung2, own)["L2_x"]
    gap = np.abs(a.x - b.x).max()
    assert 0.0 < gap < 1e-6, gap


def test_the_printed_header_names_the_rung_it_flew(capsys: pytest.CaptureFixture[str]) -> None:
    """What users see is what was flown: a rung-2 flight says so in the line that names preset and vehicle; the
    paper's model is the default and is not named."""
    for argv, shown in ((["--plant", "rigid_body"], True), ([], False)):
        assert main(["track", "--trajectory", "helix", "--controller", "lqr", "--duration", "0.2", *argv]) == 0
        header = capsys.readouterr().out.splitlines()[0]
        assert ("plant rigid_body" in header) is shown and "vehicle rinaldi2023" in header, header
