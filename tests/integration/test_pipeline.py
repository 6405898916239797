"""One flight loop for every path (quadctl.sim.pipeline): the same stages give the same numbers, bit for bit.

* The attitude study and ``quadctl/Attitude-v0`` fly the same loop (the attitude plant): the
  environment driven by the LQR's saturated commands at the LQR's period (every step) passes
  through the very states of :func:`simulate_attitude`; the tuner's batch of attitude runs
  (threads, no log) gives each run's metrics of :func:`simulate_attitude`, bit for bit. (The
  environment's L2 metrics are the sums of its periods' integrals: equal to 1e-12,
  tests/integration/test_envs.py.)
* The closed loop and ``quadctl/Tracking-v0`` fly the same loop (the vehicle plant): the
  environment driven by the outer loop's output at every step gives the states and every
  flight metric of :func:`simulate_track`, bit for bit. (Through the policies' actions the
  numbers agree to 1e-12 only, tests/integration/test_envs.py: an action is the command
  scaled to [-1, 1], which the environment scales back, rounding each input by up to one unit
  in the last place.)
* A new stage is written once and registered in one place: a constant yaw moment defined in
  this module flies in the single flight and in the batch, which agree bit for bit, and turns
  the vehicle as M / Iz says.
"""

from __future__ import annotations

from typing import NamedTuple

import gymnasium as gym
import numpy as np
import pytest
from numba.extending import register_jitable

import quadctl.envs  # noqa: F401  (registers the environments)
from quadctl.controllers import make_controller
from quadctl.envs.policies import ControllerPolicy
from quadctl.model import HeldInput
from quadctl.outer_loop import OuterLoop
from quadctl.sim.attitude import paper_initial_state, simulate_attitude, simulate_attitude_batch
from quadctl.sim.batch import flight_of_spec, simulate_batch
from quadctl.sim.closed_loop import flight_loop, simulate_track
from quadctl.sim.pipeline import Stage, registered
from quadctl.sim.spec import RunSpec
from quadctl.study import load_study
from quadctl.trajectories import resolve_trajectory

pytestmark = pytest.mark.integration

STUDY = load_study("corrected")
PRM = STUDY.vehicle.model_params(STUDY.config.gyro)
SAT = STUDY.vehicle.saturation
DT = 1e-3
#: Metrics that measure the computer, not the flight.
TIMES = ("sim_wall_time_s", "setup_time_s")


def assert_same_metrics(got: dict, expected: dict) -> None:
    """Every metric of ``expected`` but the times, equal to the last bit in ``got`` (NaN where it is NaN)."""
    names = [k for k in expected if k not in TIMES]
    np.testing.assert_array_equal([got[k] for k in names], [expected[k] for k in names], err_msg=str(names))


def test_attitude_v0_flies_the_states_of_the_attitude_study() -> None:
    duration = 0.5
    x0 = paper_initial_state()
    expected = simulate_attitude(make_controller("lqr", PRM, STUDY.controller_config("lqr"), SAT), PRM, SAT, x0,
                                 duration, DT)
    env = gym.make("quadctl/Attitude-v0", control_period=DT, dt=DT, duration=duration)
    policy = ControllerPolicy(env, "lqr")
    fleet = env.unwrapped.fleet
    obs, _ = env.reset(seed=0, options={"state": x0})
    states = [fleet.arrays.x[0].copy()]
    lower, upper = fleet.task.lower, fleet.task.upper
    for _ in range(round(duration / DT)):
        fleet.fly_inputs(np.clip(policy.commands(obs), lower, upper))
        obs = fleet.observe()[0]
        states.append(fleet.arrays.x[0].copy())
    assert expected.status == "ok"
    np.testing.assert_array_equal(np.array(states), expected.x)


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_the_tuners_batch_flies_the_runs_of_the_attitude_study(engine: str) -> None:
    """simulate_attitude_batch (threads, unlogged) gives each state's metrics of simulate_attitude, bit for bit."""
    rng = np.random.default_rng(4)
    states = [rng.uniform(-1.0, 1.0, 6) * np.r_[np.radians([40.0] * 3), [8.0] * 3] for _ in range(4)]

    def make():  # noqa: ANN202
        return make_controller("lqr", PRM, STUDY.controller_config("lqr"), SAT)

    flights = simulate_attitude_batch(make, PRM, SAT, states, 0.3, DT, engine=engine, threads=2)
    for x0, flight in zip(states, flights, strict=True):
        run = simulate_attitude(make(), PRM, SAT, x0, 0.3, DT, engine=engine)
        assert flight.outcome == run.outcome
        assert_same_metrics(flight.metrics, run.metrics)
        np.testing.assert_array_equal(flight.x, run.x[-1])


@pytest.mark.parametrize("name", ["pid", "lqr", "fl", "smc"])
def test_a_tuners_candidate_scores_the_runs_of_the_attitude_study(name: str) -> None:
    """A candidate flies its states one after the other with one controller and the L2 table alone
    (evaluate_task): each state's L2_x and L2_u and its status are those of its own simulate_attitude
    run (a fresh controller, the whole of Table 3), bit for bit; a state that fails fails there too."""
    from quadctl.disturbances import Envelope
    from quadctl.tuning.evaluate import Plant, Task, evaluate_task

    rng = np.random.default_rng(7)
    states = [rng.uniform(-1.0, 1.0, 6) * np.r_[np.radians([60.0] * 3), [10.0] * 3] for _ in range(3)]
    states.insert(1, np.r_[np.radians([80.0, 0.0, 0.0]), [40.0, 0.0, 0.0]])  # tilts beyond 85 deg
    config = STUDY.controller_config(name)
    task = Task(name, config, tuple(tuple(s) for s in states), 0.4, DT, Plant(STUDY.vehicle, STUDY.config.gyro,
                                                                               Envelope()), per_state=True)
    score = evaluate_task(task)
    runs = [simulate_attitude(make_controller(name, PRM, config, SAT), PRM, SAT, x0, 0.4, DT) for x0 in states]
    assert score.per_state["ok"] == [float(r.outcome.ok) for r in runs]
    assert score.per_state["ok"][1] == 0.0 and score.failed >= 1
    for key in ("L2_x", "L2_u"):
        np.testing.assert_array_equal(score.per_state[key], [r.metrics[key] for r in runs])


def test_tracking_v0_flies_the_flight_of_the_closed_loop() -> None:
    duration = 1.5
    smc = make_controller("smc", PRM, STUDY.controller_config("smc"), SAT)
    expected = simulate_track(smc, OuterLoop(PRM, STUDY.outer_loop), PRM, SAT, resolve_trajectory("helix"), duration,
                              DT)
    env = gym.make("quadctl/Tracking-v0", control_period=DT, dt=DT, duration=duration).unwrapped
    outer = OuterLoop(PRM, STUDY.outer_loop)
    outer.reset(DT)
    obs, _ = env.reset(seed=0)
    states = [obs[:12]]
    for k in range(round(duration / DT)):
        obs, _, terminated, truncated, info = env.fly(outer.command(k * DT, obs[:12], obs[12:15]))
        states.append(obs[:12])
    assert truncated and not terminated and expected.status == "ok"
    np.testing.assert_array_equal(np.array(states), expected.x)
    assert_same_metrics(info, expected.metrics)


class YawMoment(NamedTuple):
    """The dummy disturbance's parameter: a constant external moment about the body z axis (N m)."""

    moment: float


@register_jitable(inline="always")
def yaw_moment(k, t, x, h, p):  # noqa: ANN001, ANN201, ARG001
    """The disturbance stage: the held input with the external moment added to the plant's yaw moment U4."""
    return HeldInput(h.U1, h.U2, h.U3, h.U4 + p.moment, h.omega_r, h.wind_x, h.wind_y, h.wind_z)


MOMENT = 0.05
#: The dummy stage, in the loop's disturbance slot, for every flight while it is registered.
YAW_MOMENT = Stage("disturbance", "yaw_moment", {"DISTURB": yaw_moment}, params=lambda _: YawMoment(MOMENT))


def spec(duration: float) -> RunSpec:
    return RunSpec(run_id="yaw", campaign="stage", controller="lqr", scenario="moment", sample=0, seed=3,
                   controller_config=STUDY.controller_config("lqr"), design=PRM, plant=PRM, saturation=SAT,
                   outer_loop=STUDY.outer_loop, trajectory="helix", duration=duration, dt=DT)


def test_a_stage_registered_in_one_place_flies_in_the_single_flight_and_the_batch() -> None:
    nominal = flight_of_spec(spec(1.0))
    with registered(YAW_MOMENT):
        assert flight_loop(None, nominal_fp()).stages["disturbance"] == "yaw_moment"
        run = flight_of_spec(spec(1.0))
        row, = simulate_batch([spec(1.0)])
    assert flight_loop(None, nominal_fp()).stages["disturbance"] == "none"
    assert run.status == row["status"] == "ok"
    assert_same_metrics(row, run.metrics)
    assert run.metrics["L2_U4"] != nominal.metrics["L2_U4"]
    # Over the first step from hover both flights hold the same command: the difference of their yaw rates
    # obeys Iz dr' = M - kd dr (eq. 14 at p = q = 0), so dr(dt) = M / kd (1 - exp(-kd dt / Iz)), to RK4's O(dt^5).
    extra = run.x[1, 11] - nominal.x[1, 11]
    kd = PRM.rot_drag
    assert extra == pytest.approx(MOMENT / kd * -np.expm1(-kd * DT / PRM.Iz), rel=1e-9)


def nominal_fp():  # noqa: ANN201
    from quadctl.disturbances import Disturbances, Envelope
    from quadctl.metrics.flight import metric_windows
    from quadctl.sim.flight_params import flight_params

    return flight_params(PRM, PRM, SAT, DT, 10, 1, "zero", Disturbances(), Envelope(), metric_windows(1.0))
