"""The complete closed loop (Section 3.2) flies the helices, a constant reference and a CSV.

The velocity-error bound is derived, not recorded: with an ideal inner loop the
outer loop is linear per axis, v' = a - (K_d^L/m) v with a = C(s) e and
C(s) = Kp + Ki/s + Kd N s/(s + N) (eq. 56), so the error e = v_ref - v obeys

    e / v_ref = (s + K/m) s (s + N) / ((s + K/m) s (s + N) + num C),

which scipy simulates on the same reference. The attitude loop is much
faster than this outer loop, so the nonlinear closed loop must stay within
0.1 m/s of that linear prediction after the first second (the transient of the
initial velocity error and the attitude controllers' own reaching phase).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.signal as sig

from quadctl.controllers import make_controller
from quadctl.errors import ConfigError
from quadctl.experiments.closed_loop_study import run_track
from quadctl.outer_loop import OuterLoop, OuterLoopConfig
from quadctl.sim.closed_loop import simulate_track
from quadctl.study import load_study
from quadctl.trajectories import from_callable

pytestmark = pytest.mark.integration

STUDY = load_study("corrected")
PRM = STUDY.vehicle.model_params(STUDY.config.gyro)
SAT = STUDY.vehicle.saturation
MARGIN = 0.1  # m/s, allowance for the inner loop and the nonlinearity beyond the linear outer loop
#: The paper's PID attitude loop rises in about 1 s (Section 3.1), as slow as the helix itself
#: (1 rad/s): its attitude lag adds up to about 0.5 m/s of velocity error in the first seconds
#: and 0.15 m/s after 5 s (measured), so it gets a wider allowance.
MARGIN_PID = 0.5


def linear_outer_loop_error(t: np.ndarray, vref: np.ndarray, cfg: OuterLoopConfig) -> np.ndarray:
    """e = v_ref - v of the outer loop with an ideal inner loop, per axis (see the module doc)."""
    out = np.empty_like(vref)
    k_m = PRM.lin_drag / PRM.mass
    for i in range(3):
        kp, ki, kd, n = cfg.kp[i], cfg.ki[i], cfg.kd[i], cfg.filter_coeff[i]
        c_num = np.polyadd(
            np.polyadd(kp * np.array([1.0, n, 0.0]), ki * np.array([1.0, n])), kd * n * np.array([1.0, 0.0, 0.0]))
        open_den = np.polymul([1.0, k_m], [1.0, n, 0.0])
        out[:, i] = sig.lsim((open_den, np.polyadd(open_den, c_num)), vref[:, i], t)[1]
    return out


CASES = [
    pytest.param(traj, ctrl, marks=pytest.mark.xfail(
        strict=True,
        reason="the paper's PID inner loop (rise time ~1 s, Section 3.1) is slower than the outer loop "
        "(1/Kp = 0.125 s): on trajectory 2 the attitude lags its reference by tens of degrees, the vertical "
        "thrust falls short and the Z integrator winds up; the paper flies Section 3.2 with SMC",
    )) if (traj, ctrl) == ("complex-helix", "pid") else (traj, ctrl)
    for traj in ("helix", "complex-helix")
    for ctrl in ("pid", "lqr", "fl", "smc", "mpc")
]


@pytest.mark.parametrize(("trajectory", "controller"), CASES)
def test_every_inner_controller_flies_both_helices(trajectory: str, controller: str) -> None:
    res = run_track(STUDY, trajectory, controller)
    run = res.run
    assert run.status == "ok", run.reason
    late = run.t >= 1.0
    err = run.vref - run.x[:, 3:6]
    e_lin = linear_outer_loop_error(run.t, run.vref, STUDY.outer_loop)
    margin = MARGIN_PID if controller == "pid" else MARGIN
    assert np.max(np.abs(err - e_lin)[late]) < margin
    assert np.max(np.abs(err[late])) < np.max(np.abs(e_lin[late])) + margin
    lower, upper = SAT.arrays()
    assert np.all(run.u >= lower) and np.all(run.u <= upper)
    # after the initial transient no command needs saturating
    held = run.u_cmd[:-1][late[:-1]]
    assert np.all((held >= lower) & (held <= upper))
    # the position follows the integrated reference
    assert res.metrics["position_error_final"] < 0.5


def _constant(v: tuple[float, float, float]):  # noqa: ANN202
    return from_callable(lambda t: v, "constant")


@pytest.mark.parametrize("controller", ["pid", "smc", "mpc"])
def test_constant_velocity_is_reached_without_steady_state_error(controller: str) -> None:
    """Integral action cancels the drag K_d^L v that a P-only outer loop leaves as e = (K/m) v / Kp."""
    v = (1.0, -0.5, -1.0)
    c = make_controller(controller, PRM, STUDY.controller_config(controller), SAT)
    run = simulate_track(c, OuterLoop(PRM), PRM, SAT, _constant(v), 15.0, 1e-3)
    assert run.status == "ok"
    np.testing.assert_allclose(run.x[-1, 3:6], v, atol=2e-3)
    # the same loop without integral action keeps the drag offset, as the closed form says
    no_i = OuterLoop(PRM, OuterLoopConfig(ki=(0.0, 0.0, 0.0)))
    run_p = simulate_track(c, no_i, PRM, SAT, _constant(v), 15.0, 1e-3)
    offset = (PRM.lin_drag / PRM.mass) * np.array(v) / 8.0
    np.testing.assert_allclose(np.array(v) - run_p.x[-1, 3:6], offset / (1 + PRM.lin_drag / PRM.mass / 8.0), rtol=0.05)


def test_compiled_and_python_closed_loops_agree() -> None:
    runs = []
    for engine in ("compiled", "python"):
        c = make_controller("smc", PRM, STUDY.controller_config("smc"), SAT)
        runs.append(simulate_track(c, OuterLoop(PRM), PRM, SAT, _constant((0.5, 0.5, -0.5)), 2.0, 1e-3, engine=engine))
    np.testing.assert_array_equal(runs[0].x, runs[1].x)
    np.testing.assert_array_equal(runs[0].u, runs[1].u)


_NO_JIT_FLIGHT = """
import json, sys
import numpy as np
from quadctl.controllers import make_controller
from quadctl.disturbances import Disturbances, Motors, Payload, SensorNoise
from quadctl.study import load_study
from quadctl.outer_loop import OuterLoop
from quadctl.sim.batch import simulate_batch
from quadctl.sim.closed_loop import simulate_track
from quadctl.sim.spec import RunSpec
from quadctl.trajectories import resolve_trajectory
from quadctl.wind import DiscreteGust

controller, scenario = sys.argv[1], sys.argv[2]
study = load_study("corrected")
prm, sat = study.vehicle.model_params(study.config.gyro), study.vehicle.saturation
dist = Disturbances()
if scenario == "disturbed":  # every stage of the loop on: wind, payload, noise, delay, rotors with a fault
    dist = Disturbances(wind=DiscreteGust(start_time=0.05, amplitude=(2.0, -1.0, 0.5), duration=0.1),
                        payload=Payload(time=0.1, mass=0.1), sensor_noise=SensorNoise(0.002, 0.02, 0.02),
                        delay=0.002, motors=Motors(tau=0.01, w_min=100.0, w_max=1500.0, failed_rotor=2,
                                                   effectiveness=0.9, failure_time=0.15))
c = make_controller(controller, prm, study.controller_config(controller), sat)
run = simulate_track(c, OuterLoop(prm, study.outer_loop), prm, sat, resolve_trajectory("helix"), 0.25, 1e-3,
                     disturbances=dist, seed=3)
spec = RunSpec(run_id="r", campaign="c", controller=controller, scenario=scenario, sample=0, seed=3,
               controller_config=study.controller_config(controller), design=prm, plant=prm, saturation=sat,
               outer_loop=study.outer_loop, trajectory="helix", duration=0.25, dt=1e-3, disturbances=dist)
row = simulate_batch([spec], final_state=True)[0]
from quadctl.sim.attitude import paper_initial_state, simulate_attitude
att = simulate_attitude(c, prm, sat, paper_initial_state(), 0.25, 1e-3)
print(json.dumps({"logged": run.x.tolist(), "batch": row["final_state"].tolist(), "attitude": att.x.tolist(),
                  "metrics": {k: v for k, v in run.metrics.items() if k not in ("sim_wall_time_s", "setup_time_s")}}))
"""


@pytest.mark.slow
@pytest.mark.parametrize(("controller", "scenario"), [("smc", "nominal"), ("pid", "disturbed")])
def test_a_flight_with_numba_disabled_is_the_compiled_flight(controller: str, scenario: str) -> None:
    # NUMBA_DISABLE_JIT=1 (plain numpy, for debugging) runs the same source: the same flight, logged and
    # batched, with every stage of the loop on, to rounding (numpy's and LLVM's sin/cos may differ in the
    # last bit). A miscompiled stage (numba's inliner once dropped the delay line's initialisation) shows here.
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    runs = []
    for environ in (env, dict(os.environ)):
        out = subprocess.run([sys.executable, "-c", _NO_JIT_FLIGHT, controller, scenario], capture_output=True,
                             text=True, env=environ, check=True, timeout=600)
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    plain, compiled = runs
    np.testing.assert_allclose(plain["logged"], compiled["logged"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(plain["batch"], compiled["batch"], rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(compiled["batch"], compiled["logged"][-1])
    np.testing.assert_allclose(plain["attitude"], compiled["attitude"], rtol=1e-9, atol=1e-12)
    for key, value in plain["metrics"].items():
        got = compiled["metrics"][key]
        assert (math.isnan(got) and math.isnan(value)) or got == pytest.approx(value, rel=1e-9, abs=1e-12), key


def test_printed_and_nonsingular_inversions_fly_the_same_helix() -> None:
    runs = []
    for inversion in ("printed", "nonsingular"):
        c = make_controller("lqr", PRM, STUDY.controller_config("lqr"), SAT)
        outer = OuterLoop(PRM, OuterLoopConfig(inversion=inversion))
        helix = from_callable(lambda t: (-np.sin(t), np.cos(t), -1.0), "helix")
        runs.append(simulate_track(c, outer, PRM, SAT, helix, 10.0, 1e-3))
    # They differ only where the printed form is not defined: at t = 0 the x-acceleration
    # reference is 0 and the printed form raises |a1| to ax_min; that nudge decays.
    np.testing.assert_allclose(runs[0].x, runs[1].x, atol=1e-3)
    np.testing.assert_allclose(runs[0].x[-1], runs[1].x[-1], atol=1e-6)


def test_user_csv_trajectory_flies(tmp_path: Path) -> None:
    t = np.arange(0.0, 10.0001, 0.05)
    v = np.column_stack([0.5 * np.sin(0.5 * t), 0.5 * (1 - np.cos(0.5 * t)), -0.5 * np.ones_like(t)])
    path = tmp_path / "wiggle.csv"
    np.savetxt(path, np.column_stack([t, v]), delimiter=",", header="t,vx,vy,vz", comments="")
    study = load_study("corrected", track_overrides={"duration": 10.0})
    res = run_track(study, path, "lqr")
    assert res.run.status == "ok" and res.trajectory.name == "wiggle"
    late = res.run.t >= 1.0
    assert np.max(np.abs(res.run.vref - res.run.x[:, 3:6])[late]) < 0.1


def test_csv_longer_flight_than_the_file_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "short.csv"
    path.write_text("t,vx,vy,vz\n0,0,0,0\n1,0,0,0\n")
    with pytest.raises(ConfigError, match="short.csv"):
        run_track(load_study("corrected", track_overrides={"duration": 5.0}), path, "lqr")
