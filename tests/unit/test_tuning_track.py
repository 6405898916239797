"""A tuning's tracking evaluation: the control stack flies a trajectory, scored by its position error.

The score is checked against the flight's own log (the position error and the moments summed sample by
sample here, not by the loop's accumulators), the outer loop's gains against a flight built by hand, and
the search space against what each stack flies: the paper's stack brings the outer loop's gains, a
position stack its own position gains, and neither moves a position gain on an attitude evaluation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadctl.controllers import make_controller
from quadctl.errors import ConfigError
from quadctl.outer_loop import OuterLoop, OuterLoopConfig, outer_loop_for
from quadctl.sim.closed_loop import simulate_track
from quadctl.study import load_study
from quadctl.trajectories import resolve_trajectory
from quadctl.tuning.config import preset_config, tuning_from_dict
from quadctl.tuning.evaluate import Plant, Task, TrackSet, evaluate_task, initial_states, track_set
from quadctl.tuning.space import OUTER_LOOP

EVALUATION = {"kind": "track", "trajectory": "circle", "states": 3, "duration": 1.0, "dt": 0.002,
              "max_angle_deg": 10.0, "max_rate": 1.0, "max_offset": 0.2}


def _tuning(controllers: list[str], **evaluation: object) -> object:
    return tuning_from_dict({"tune": {"controllers": controllers, "budgets": [2.0]},
                             "evaluation": {**EVALUATION, **evaluation}})


def _plant() -> Plant:
    study = load_study("corrected")
    return Plant(study.vehicle, study.config.gyro, study.envelope)


def test_the_paper_stack_brings_the_outer_loop_gains_and_a_position_stack_its_own() -> None:
    t = _tuning(["pid", "se3"])
    pid, se3 = t.controllers
    assert [n for n in pid.space.names if n.startswith("outer_loop.")] == [
        "outer_loop.kp.xy", "outer_loop.kp.z", "outer_loop.ki.xy", "outer_loop.ki.z",
        "outer_loop.kd.xy", "outer_loop.kd.z"]
    assert pid.start[OUTER_LOOP] == {**pid.start[OUTER_LOOP], "kp": [8.0, 8.0, 8.0]}
    assert not any(n.startswith("outer_loop.") for n in se3.space.names)
    assert {"k_x.xy", "k_x.z", "k_v.xy", "k_v.z"} <= set(se3.space.names)
    assert OUTER_LOOP not in se3.start
    attitude = tuning_from_dict({"tune": {"controllers": ["pid", "se3"], "budgets": [2.0]}})
    for c in attitude.controllers:  # an attitude flight has no position loop to tune
        assert not any(n.startswith(("outer_loop.", "k_x", "k_v")) for n in c.space.names), c.space.names


def test_a_point_of_the_cube_sets_the_outer_loop_table_and_encodes_back() -> None:
    (pid,) = _tuning(["pid"]).controllers
    z = list(np.linspace(0.1, 0.9, len(pid.space.dimensions)))
    config = pid.space.values(z, pid.start)
    i = pid.space.names.index("outer_loop.kp.xy")
    kp = config[OUTER_LOOP]["kp"]
    assert kp[0] == kp[1] == pytest.approx(pid.space.dimensions[i].tune.value(z[i]))
    assert kp[2] != kp[0]
    assert pid.start[OUTER_LOOP]["kp"] == [8.0, 8.0, 8.0]  # the base is not written through
    assert pid.space.encode(config) == pytest.approx(z)


def test_a_tracking_score_is_the_position_error_and_the_moments_of_the_flights_log() -> None:
    t = _tuning(["se3", "lqr"])
    ev = t.evaluation
    states = tuple(tuple(float(v) for v in s) for s in initial_states(ev))
    assert np.ptp(np.array(states)[:, :3]) > 0.1 and np.all(np.array(states)[:, 3:6] == 0.0)
    plant = _plant()
    prm = plant.vehicle.model_params(plant.gyro)
    traj = resolve_trajectory("circle")
    for c in t.controllers:
        task = Task(c.name, c.start, states, ev.duration, ev.dt, plant, per_state=True,
                    track=track_set(ev, "corrected"))
        score = evaluate_task(task)
        assert score.feasible, score.reason
        config = dict(c.start)
        outer_cfg = config.pop(OUTER_LOOP, None)
        ctrl = make_controller(c.name, prm, config, plant.vehicle.saturation)
        outer = outer_loop_for(ctrl, prm, None if outer_cfg is None else OuterLoopConfig(
            **{k: tuple(v) if isinstance(v, list) else v for k, v in outer_cfg.items()}))
        for k, s in enumerate(states):
            x0 = np.array(s)
            x0[:3] += traj.position(np.zeros(1))[0]
            run = simulate_track(ctrl, outer, prm, plant.vehicle.saturation, traj, ev.duration, ev.dt, x0,
                                 envelope=plant.envelope)
            d2 = np.sum((run.x[:, :3] - run.pref) ** 2, axis=1)
            l2_x = math.sqrt(float(np.sum(d2)) * ev.dt)
            u = run.u[:-1, 1:4]  # each input held over its step; the last sample repeats the one before
            l2_u = sum(math.sqrt(float(np.sum(u[:, i] ** 2)) * ev.dt) for i in range(3))
            assert score.per_state["L2_x"][k] == pytest.approx(l2_x, rel=1e-9)
            assert score.per_state["L2_u"][k] == pytest.approx(l2_u, rel=1e-9)
        assert score.L2_x == pytest.approx(np.mean(score.per_state["L2_x"]), rel=1e-12)


def test_the_candidates_outer_loop_gains_are_the_ones_flown() -> None:
    (smc,) = _tuning(["smc"]).controllers
    plant = _plant()
    ev = _tuning(["smc"]).evaluation
    states = ((0.0,) * 12,)
    track = track_set(ev, "corrected")
    slow = {**smc.start, OUTER_LOOP: {**smc.start[OUTER_LOOP], "kp": [1.0, 1.0, 1.0], "ki": [0.5, 0.5, 0.5]}}
    base, changed = (evaluate_task(Task("smc", c, states, ev.duration, ev.dt, plant, track=track))
                     for c in (smc.start, slow))
    prm = plant.vehicle.model_params(plant.gyro)
    ctrl = make_controller("smc", prm, {k: v for k, v in smc.start.items() if k != OUTER_LOOP},
                           plant.vehicle.saturation)
    by_hand = simulate_track(ctrl, OuterLoop(prm, OuterLoopConfig(kp=(1.0, 1.0, 1.0), ki=(0.5, 0.5, 0.5))), prm,
                             plant.vehicle.saturation, resolve_trajectory("circle"), ev.duration, ev.dt,
                             envelope=plant.envelope)
    assert changed.L2_x == pytest.approx(by_hand.metrics["L2_position"], rel=1e-12)
    assert changed.L2_x > 1.2 * base.L2_x  # a slower velocity loop follows the circle worse


def test_an_attitude_set_keeps_its_six_states_and_no_track() -> None:
    t = tuning_from_dict({"tune": {"controllers": ["pid"], "budgets": [2.0]}})
    assert initial_states(t.evaluation).shape == (16, 6)
    assert track_set(t.evaluation, "corrected") is None
    assert OUTER_LOOP not in t.controllers[0].start
    assert t.evaluation.x_unit == "rad s^0.5" and _tuning(["pid"]).evaluation.x_unit == "m s^0.5"
    assert isinstance(track_set(_tuning(["pid"]).evaluation, "corrected"), TrackSet)
    assert preset_config("se3", "corrected", "track") == load_study("corrected").controller_config("se3")


@pytest.mark.parametrize(("change", "message"), [
    ({"evaluation": {"trajectory": "spiral"}}, "evaluation.trajectory: trajectory 'spiral' is neither"),
    ({"evaluation": {"kind": "flight"}}, "evaluation.kind"),
    ({"evaluation": {"reference_kind": "step", "reference_amplitude": 0.1}}, "belongs to kind = 'attitude'"),
    ({"evaluation": {"duration": 30.0, "trajectory": "waypoints"}}, "evaluation.trajectory"),
    ({"evaluation": {"max_offset": -1.0}}, "evaluation.max_offset"),
    ({"controllers": {"se3": {"start": {"outer_loop": {"kp": [1.0, 1.0, 1.0]}}}}}, "se3' flies no outer loop"),
    ({"controllers": {"pid": {"start": {"outer_loop": {"kq": [1.0, 1.0, 1.0]}}}}}, "kq"),
    ({"controllers": {"pid": {"parameters": ["outer_loop.kp.q"]}}}, "unknown tunable parameter"),
])
def test_bad_tracking_settings_are_refused_by_name(change: dict[str, dict[str, object]], message: str) -> None:
    raw: dict[str, object] = {"tune": {"controllers": ["pid", "se3"], "budgets": [2.0]},
                              "evaluation": {**EVALUATION, **change.get("evaluation", {})}}
    if "controllers" in change:
        raw["controllers"] = change["controllers"]
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        tuning_from_dict(raw)


def test_a_csv_trajectory_is_found_beside_the_tuning_file(tmp_path: object) -> None:
    from pathlib import Path

    folder = Path(str(tmp_path))
    t = np.linspace(0.0, 3.0, 31)
    rows = "\n".join(f"{ti:.2f},0.5,0.0,0.0" for ti in t)
    (folder / "line.csv").write_text("t,vx,vy,vz\n" + rows + "\n", encoding="utf-8")
    tuning = tuning_from_dict({"tune": {"controllers": ["pid"], "budgets": [2.0]},
                               "evaluation": {**EVALUATION, "trajectory": "line.csv"}}, folder / "t.toml")
    assert Path(tuning.evaluation.trajectory) == (folder / "line.csv").resolve()
