"""The presets on every vehicle of the library (:mod:`quadctl.vehicle_scaling`): the gains follow the vehicle, and
every controller of the registry flies the ascent helix (the default trajectory) within the envelope.

Measured (20 s helix, dt 1 ms, L2 of the position error in m; docs/vehicles.md has the table): every
controller flies the paper's vehicle, the Crazyflie and the racer on rung 1, and the Crazyflie on rung 3.
On the Iris, FL and LQR, whose designs keep the paper's closed loop (FL's cascade, 38 1/s inside 120 1/s;
LQR's poles through R scaled to the vehicle), ask for the paper's angular accelerations: the helix's first
25 deg roll reference needs some 2000 rad/s^2 where the Iris has L U2_max / I_x = 85 rad/s^2 (the paper's
vehicle 340). U2 saturates 98 % of the time and the roll diverges within 1 s; a slower design flies it
(:data:`IRIS_SLOWER`).
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from quadctl.cli import main
from quadctl.controllers import controller_class, controller_names
from quadctl.experiments.closed_loop_study import run_track
from quadctl.params import builtin_vehicle, builtin_vehicles
from quadctl.presets import preset_tables
from quadctl.study import load_study
from quadctl.tuning.config import tuning_from_dict
from quadctl.vehicle_scaling import REFERENCE_VEHICLE, scaled_fields, vehicle_ratios

pytestmark = pytest.mark.integration

#: Every controller of the registry but the policy wrapper (which needs a policy file).
CONTROLLERS = [name for name in controller_names() if name != "policy"]
#: (vehicle, controller) whose preset design asks for more angular acceleration than the vehicle has.
BEYOND_AUTHORITY = {("iris", "fl"), ("iris", "lqr")}
#: Designs for the Iris with the angle loop's natural frequency at its authority (about 14 rad/s).
IRIS_SLOWER = ("[controllers.fl]\nd = [-27.0, -27.0, -50.0]\np = [7.0, 7.0, 20.0]\n"
               "[controllers.lqr]\nr = [0.01, 0.01, 0.01]\n")


def test_the_paper_s_vehicles_fly_the_presets_as_they_are() -> None:
    for name in ("rinaldi2023", "rinaldi2023-table1"):
        assert load_study(overrides={"vehicle": name}).controllers == preset_tables("corrected")["controllers"]


def test_gains_follow_the_vehicle_and_stated_values_stay(tmp_path: Path) -> None:
    """On the Crazyflie PID's gains are Table 2's times (I_x / L) over the paper's (yaw: I_z), SMC's K_d (outside)
    the preset's, LQR's R the preset's over the square of that ratio; a value the user's file states is flown as
    stated, the others still follow the vehicle."""
    cf, paper = builtin_vehicle("crazyflie"), builtin_vehicle(REFERENCE_VEHICLE)
    roll = (cf.Ix / cf.arm_length) / (paper.Ix / paper.arm_length)
    yaw = cf.Iz / paper.Iz
    study = load_study(overrides={"vehicle": "crazyflie"})
    assert study.controller_config("pid")["kp"] == pytest.approx([0.56 * roll, 0.56 * roll, 0.56 * yaw], rel=1e-12)
    assert study.controller_config("smc")["k_d"] == pytest.approx([10.0 * roll, 10.0 * roll, 2.5 * yaw], rel=1e-12)
    assert study.controller_config("lqr")["r"] == pytest.approx([1e-4 / roll**2, 1e-4 / roll**2, 1e-4 / yaw**2])
    assert study.controller_config("fl") == {"gain_reading": "cascade"}  # 1/s: nothing to scale
    assert vehicle_ratios(cf)["input"] == pytest.approx((roll, roll, yaw), rel=1e-15)
    mine = tmp_path / "mine.toml"
    mine.write_text("[controllers.pid]\nkp = [0.01, 0.01, 0.002]\n")
    own = load_study(config_file=mine, overrides={"vehicle": "crazyflie"})
    assert own.controller_config("pid")["kp"] == [0.01, 0.01, 0.002]
    assert own.controller_config("pid")["kd"] == pytest.approx([0.23 * roll, 0.23 * roll, 0.23 * yaw], rel=1e-12)


def test_smc_s_inside_gain_is_an_acceleration(tmp_path: Path) -> None:
    cfg = tmp_path / "inside.toml"
    cfg.write_text('[controllers.smc]\nk_d_placement = "inside"\n')
    study = load_study(config_file=cfg, overrides={"vehicle": "crazyflie"})
    assert study.controller_config("smc")["k_d"] == [10.0, 10.0, 2.5]


def test_the_scaled_fields_are_the_force_and_moment_gains() -> None:
    got = {name: scaled_fields(controller_class(name).Config) for name in CONTROLLERS}
    assert got["pid"] == {"kp": "input", "ki": "input", "kd": "input"}
    assert got["fl"] == got["indi"] == {}
    assert got["se3"] == {"k_x": "mass", "k_v": "mass", "k_R": "inertia", "k_Omega": "inertia"}
    assert got["mpc"] == {"R": "input_weight"}


def _cases(vehicles: list[str]) -> list[object]:
    return [pytest.param(v, c, marks=pytest.mark.xfail(strict=True, reason="beyond the vehicle's authority"))
            if (v, c) in BEYOND_AUTHORITY else (v, c) for v in vehicles for c in CONTROLLERS]


@pytest.mark.parametrize("vehicle, controller", _cases(builtin_vehicles()))
def test_every_controller_flies_the_helix_on_every_vehicle(vehicle: str, controller: str) -> None:
    study = load_study(overrides={"vehicle": vehicle})
    run = run_track(study, "helix", controller).run
    assert run.outcome.status == "ok", (vehicle, controller, run.outcome)
    assert run.metrics["L2_position"] < 0.8, run.metrics["L2_position"]


@pytest.mark.parametrize("vehicle, controller", _cases(["crazyflie"]))
def test_every_controller_flies_the_crazyflie_with_rotor_aerodynamics(vehicle: str, controller: str) -> None:
    study = load_study(overrides={"vehicle": vehicle, "plant": "aero"})
    run = run_track(study, "helix", controller).run
    assert run.outcome.status == "ok", (controller, run.outcome)
    assert run.metrics["L2_position"] < 0.8, run.metrics["L2_position"]


def test_a_slower_design_flies_the_iris(tmp_path: Path) -> None:
    cfg = tmp_path / "iris.toml"
    cfg.write_text(IRIS_SLOWER)
    study = load_study(config_file=cfg, overrides={"vehicle": "iris"})
    for controller in ("fl", "lqr"):
        run = run_track(study, "helix", controller).run
        assert run.outcome.status == "ok", (controller, run.outcome)
        assert run.metrics["saturated_fraction_U2"] < 0.01


#: A tiny tuning of PID on the Crazyflie: 2 x 12 candidates on 4 states of 1 s, the budget the corrected preset's
#: effort (0.024 N s^0.5 on the Crazyflie).
TINY_CRAZYFLIE = """evaluation = { states = 4, duration = 1.0, dt = 0.002 }
held_out = { states = 4, helices = false }
controllers = { pid = { parameters = ["kp", "kd"] } }

[tune]
name = "cf"
vehicle = "crazyflie"
controllers = ["pid"]
budgets = []
preset_budgets = true
replicates = 2
evaluations = 12
population = 6
seed = 3
"""


def test_quadctl_tune_runs_on_the_crazyflie(tmp_path: Path) -> None:
    """From the CLI: the candidates start from the preset's gains carried to the Crazyflie, the presets are scored
    on it, and the folder's identity names it (a tuning without a vehicle keeps the identity it had)."""
    path = tmp_path / "cf.toml"
    path.write_text(TINY_CRAZYFLIE)
    out = tmp_path / "out"
    assert main(["tune", str(path), "--out", str(out), "--workers", "1"]) == 0
    identity = json.loads((out / "tuning.json").read_text())
    assert identity["tune"]["vehicle"] == "crazyflie"
    kp = load_study(overrides={"vehicle": "crazyflie"}).controller_config("pid")["kp"]
    assert identity["controllers"]["pid"]["start"]["kp"] == pytest.approx(kp, rel=1e-12)
    summary = (out / "summary.txt").read_text()
    assert "vehicle crazyflie" in summary and "(both on crazyflie)" in summary
    results = json.loads((out / "results.json").read_text())
    assert results["evaluations"] == 24
    plain = tuning_from_dict(tomllib.loads(TINY_CRAZYFLIE.replace('vehicle = "crazyflie"\n', "")))
    assert "vehicle" not in plain.identity()["tune"]
