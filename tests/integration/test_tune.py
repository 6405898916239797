"""quadctl tune end to end: it improves a poor start, resumes a killed run exactly, runs on Dask, writes presets;
its folder is protected as a sweep's; a damaged log is replayed around; an MPC's unconverged solves count.

Every tuning here is small (4 initial states of 1 s at dt = 2 ms, a dozen
candidates per optimization, three replicates) so that each test takes seconds.
"""

from __future__ import annotations

import io
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from processes import start, stop_group

from quadctl.cli import main
from quadctl.controllers import make_controller
from quadctl.study import load_study
from quadctl.tuning.config import load_tuning, tuning_from_dict
from quadctl.tuning.evaluate import evaluate_task
from quadctl.tuning.optimize import LOG_NAME
from quadctl.tuning.runner import run_tuning

pytestmark = pytest.mark.integration

#: A deliberately poor start: PID gains 50-100 times below Table 2's.
POOR = """[tune]
name = "poor"
controllers = ["pid"]
budgets = [3.0]
evaluations = 24
population = 6
seed = 3

[evaluation]
states = 4
duration = 1.0
dt = 0.002

[held_out]
states = 4
helices = false

[controllers.pid]
parameters = ["kp", "kd"]
start = { kp = [0.01, 0.01, 0.01], kd = [0.002, 0.002, 0.002], ki = [0.0, 0.0, 0.0] }
"""

#: The improvement the small tuning must reach over its starting point (measured: 3.4x, L2_x 2.02 -> 0.59 rad s^0.5).
IMPROVEMENT = 2.0


def _tuning(tmp_path: Path, text: str = POOR, name: str = "t.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _timeless(value: object) -> object:
    """``value`` without its wall times (the one thing two runs of a tuning do not share)."""
    if isinstance(value, dict):
        return {k: _timeless(v) for k, v in value.items() if k not in ("wall_s", "flight_cpu_s")}
    if isinstance(value, list):
        return [_timeless(v) for v in value]
    return value


def _front(out: Path) -> object:
    """The fronts of a finished tuning's results.json: budgets, scores, gains, held-out scores."""
    return _timeless(json.loads((out / "results.json").read_text())["fronts"])


def test_a_poor_start_improves_by_the_stated_factor(tmp_path: Path) -> None:
    tuning = load_tuning(_tuning(tmp_path))
    progress = io.StringIO()
    report = run_tuning(tuning, tmp_path / "out", workers=1, stream=progress)
    from quadctl.tuning.evaluate import Task

    assert "evaluations/s" in progress.getvalue() and "best L2_x" in progress.getvalue()

    c = tuning.controllers[0]
    ev = tuning.evaluation
    opt = report.optimizations[0]
    first = opt.candidates[0].score
    start_task = Task("pid", c.start, tuple(tuple(s) for s in _states(tuning)), ev.duration, ev.dt,
                      _plant(tuning))
    start_score = evaluate_task(start_task)
    best = report.best("pid", 3.0).best
    assert best is not None and best.score.L2_u <= 3.0
    print(f"start L2_x {start_score.L2_x:.3f}, first candidate {first.L2_x:.3f}, tuned {best.score.L2_x:.3f}: "
          f"{start_score.L2_x / best.score.L2_x:.2f}x")
    assert start_score.L2_x / best.score.L2_x >= IMPROVEMENT
    assert len(opt.candidates) == 24
    for name in ("fronts.csv", "summary.txt", "results.json", "fronts.png", "front_pid.png", "history.png",
                 "relative.png", LOG_NAME, "tuning.json", "presets/pid-B3.toml"):
        assert (tmp_path / "out" / name).is_file(), name
    assert report.best("pid", 3.0).held_out is not None
    assert len(report.optimizations) == 3 and [o.replicate for o in report.optimizations] == [0, 1, 2]
    ranking = json.loads((tmp_path / "out" / "results.json").read_text())["rankings"]
    assert [r["budget"] for r in ranking] == [3.0] and ranking[0]["ranking"] == [["pid"]]
    from quadctl.report import write_report

    assert "Pareto fronts" in write_report(tmp_path / "out").read_text(encoding="utf-8")


def _states(tuning: object) -> list:
    from quadctl.tuning.evaluate import initial_states

    return initial_states(tuning.evaluation).tolist()  # type: ignore[attr-defined]


def _plant(tuning: object) -> object:
    from quadctl.tuning.runner import _plant as plant

    return plant(tuning.settings.preset)  # type: ignore[attr-defined]


def test_a_front_point_is_a_preset_for_attitude_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tuning = load_tuning(_tuning(tmp_path, POOR.replace("evaluations = 24", "evaluations = 6")))
    report = run_tuning(tuning, tmp_path / "out", workers=1, stream=io.StringIO())
    point = report.best("pid", 3.0)
    preset = tmp_path / "out" / "presets" / f"{point.name}.toml"
    study = load_study("corrected", preset)
    assert study.controller_config("pid") == point.best.config
    prm = study.vehicle.model_params(study.config.gyro)
    ctrl = make_controller("pid", prm, study.controller_config("pid"), study.vehicle.saturation)
    assert list(ctrl.config.kp) == point.best.config["kp"]
    capsys.readouterr()
    assert main(["attitude", "--controller", "pid", "--config", str(preset), "--duration", "0.5", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["controller"] == "pid"


def test_a_log_cut_anywhere_resumes_to_the_same_fronts(tmp_path: Path) -> None:
    """In process: the log of a finished tuning cut after k lines, the last one torn, as a kill leaves it."""
    import shutil

    tuning = load_tuning(_tuning(tmp_path, POOR.replace("evaluations = 24", "evaluations = 12")))
    whole = tmp_path / "whole"
    run_tuning(tuning, whole, workers=1, stream=io.StringIO())
    lines = (whole / LOG_NAME).read_text().splitlines()
    for k in (9,):  # 2 presets and 7 candidates kept, the 8th torn
        cut = tmp_path / f"cut{k}"
        cut.mkdir()
        shutil.copy(whole / "tuning.json", cut / "tuning.json")
        (cut / LOG_NAME).write_text("\n".join(lines[:k]) + "\n" + lines[k][: len(lines[k]) // 2])
        progress = io.StringIO()
        run_tuning(tuning, cut, workers=1, stream=progress)
        assert "replayed from the log" in progress.getvalue()
        assert _front(cut) == _front(whole)


@pytest.mark.slow  # three processes: about 10 s
def test_a_killed_tuning_resumes_to_the_same_best_candidate(tmp_path: Path, engine_env: dict[str, str]) -> None:
    text = POOR.replace("budgets = [3.0]", "budgets = [2.0, 3.0]")
    path = _tuning(tmp_path, text)
    whole = tmp_path / "whole"
    run_tuning(load_tuning(path), whole, workers=1, stream=io.StringIO())
    killed = tmp_path / "killed"
    cmd = [sys.executable, "-m", "quadctl", "tune", str(path), "--out", str(killed), "--workers", "1"]
    proc = start(cmd, engine_env, tmp_path / "kill.log")
    log = killed / LOG_NAME
    deadline = time.monotonic() + 120
    while not (log.exists() and len(log.read_text().splitlines()) >= 20):  # 4 presets + 16 candidates
        assert proc.poll() is None, (tmp_path / "kill.log").read_text()
        assert time.monotonic() < deadline, "the tuning did not log 20 evaluations"
        time.sleep(0.01)
    stop_group(proc, signal.SIGKILL)
    lines = len(log.read_text().splitlines())
    assert lines < 4 + 2 * 3 * 24, "killed too late: the tuning had finished"
    done = subprocess.run(cmd, check=False, env=engine_env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "replayed from the log" in done.stderr
    assert _front(killed) == _front(whole)
    records = [json.loads(x) for x in log.read_text().splitlines() if x.strip()]
    assert len({r["key"] for r in records}) == len(records), "an evaluation was logged twice"


@pytest.mark.slow  # a real scheduler and two workers: about 5 s with their start
def test_a_small_tuning_through_a_real_dask_cluster(tmp_path: Path, dask_cluster: str) -> None:
    text = POOR.replace("evaluations = 24", "evaluations = 12")
    tuning = load_tuning(_tuning(tmp_path, text))
    report = run_tuning(tuning, tmp_path / "dask", scheduler=dask_cluster, stream=io.StringIO())
    local = run_tuning(tuning, tmp_path / "local", workers=1, stream=io.StringIO())
    assert _front(tmp_path / "dask") == _front(tmp_path / "local")
    assert report.best("pid", 3.0).best is not None and local.evaluations == report.evaluations == 3 * 12


def test_a_failed_flight_makes_a_candidate_infeasible_not_an_error() -> None:
    tuning = tuning_from_dict(json.loads(json.dumps({"tune": {"controllers": ["pid"]}})))
    from quadctl.tuning.evaluate import Task
    from quadctl.tuning.optimize import INFEASIBLE, objective

    ev = tuning.evaluation
    bad = {"kp": [0.0] * 3, "ki": [0.0] * 3, "kd": [0.0] * 3}  # no control: the vehicle tips over
    score = evaluate_task(Task("pid", bad, ((1.0, 1.0, 0.5, 5.0, 5.0, 5.0),), ev.duration, ev.dt, _plant(tuning)))
    assert not score.feasible and score.failed == 1 and "tilt" in score.reason
    assert objective(score, 3.0, tuning.settings) >= INFEASIBLE


PLUGIN = '''from quadctl.config import Tune, param, section
from quadctl.controllers import AttitudeController, register


@section("controllers.pd-tuned")
class Gains:
    kp: float = param(default=0.05, unit="N/rad", doc="angle gain", min=0.0, tune=Tune(0.01, 100.0))
    kd: float = param(default=0.01, unit="N s/rad", doc="rate gain", min=0.0, tune=Tune(0.001, 10.0))


@register("pd-tuned")
class PD(AttitudeController):
    Config = Gains

    def reset(self, dt):
        pass

    def command(self, t, x, ref):
        return self.config.kp * (ref[:3] - x[:3]) + self.config.kd * (ref[3:6] - x[3:6])
'''


def test_a_plugin_controller_declares_its_own_tunable_parameters(tmp_path: Path) -> None:
    from quadctl.controllers.registry import describe_controller

    (tmp_path / "pd.py").write_text(PLUGIN, encoding="utf-8")
    text = ('plugins = ["pd.py"]\n' + POOR.replace('controllers = ["pid"]', 'controllers = ["pd-tuned"]')
            .replace("[controllers.pid]\nparameters = [\"kp\", \"kd\"]\n", "")
            .split("start = ")[0].replace("evaluations = 24", "evaluations = 12"))
    tuning = load_tuning(_tuning(tmp_path, text))
    assert [t["name"] for t in describe_controller("pd-tuned")["tunable"]] == ["kp", "kd"]
    assert tuning.controllers[0].space.names == ["kp", "kd"]
    report = run_tuning(tuning, tmp_path / "out", workers=1, stream=io.StringIO())
    best = report.best("pd-tuned", 3.0).best
    assert best is not None and best.config["kp"] > 0.05


def test_the_held_out_helices_fly_the_preset_and_the_front_point(tmp_path: Path) -> None:
    text = (POOR.replace('controllers = ["pid"]', 'controllers = ["lqr"]').replace("budgets = [3.0]", "budgets = [4.0]")
            .replace("evaluations = 24", "evaluations = 4").replace("population = 6", "population = 4")
            .replace("helices = false", "helices = true").split("[controllers.pid]")[0])
    report = run_tuning(load_tuning(_tuning(tmp_path, text)), tmp_path / "out", workers=1, stream=io.StringIO())
    assert {h: f["status"] for h, f in report.preset_helices["lqr"].items()} == {"helix": "ok", "complex-helix": "ok"}
    assert set(report.best("lqr", 4.0).helices) == {"helix", "complex-helix"}
    assert "helices of Section 3.2" in (tmp_path / "out" / "summary.txt").read_text()


# --------------------------------------------------------------------------- the output folder (issue 20)
def _snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(folder)): (p.lstat().st_size, p.lstat().st_mtime_ns) for p in folder.rglob("*")}


def test_a_sweep_folder_is_refused_and_left_as_it_was(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sweep-out"
    (out / "runs").mkdir(parents=True)
    (out / "manifest.json").write_text('{"format": "quadctl-campaign/3"}\n')
    (out / "summary.txt").write_text("a sweep's summary\n")
    before = _snapshot(out)
    capsys.readouterr()
    assert main(["tune", str(_tuning(tmp_path)), "--out", str(out), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "holds the results of a sweep (manifest.json)" in err, err
    assert _snapshot(out) == before


def test_a_folder_with_other_files_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    capsys.readouterr()
    assert main(["tune", str(_tuning(tmp_path)), "--out", str(out), "--workers", "1"]) == 2
    assert "not empty (notes.txt) and holds no tuning manifest" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_a_second_tune_into_a_folder_being_written_is_refused(tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    from quadctl.folder_lock import release_lock, take_lock

    out = tmp_path / "out"
    path = _tuning(tmp_path)
    out.mkdir()
    fd, _ = take_lock(out, command="tune")  # as a running tune holds it (flock: another open file of it conflicts)
    try:
        before = _snapshot(out)
        capsys.readouterr()
        assert main(["tune", str(path), "--out", str(out), "--workers", "1"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "another tune is writing to" in err, err
        assert _snapshot(out) == before
    finally:
        release_lock(fd)


def test_an_unreachable_scheduler_is_refused_before_anything_is_written(tmp_path: Path,
                                                                        monkeypatch: pytest.MonkeyPatch,
                                                                        capsys: pytest.CaptureFixture[str]) -> None:
    import dask.config

    monkeypatch.setitem(dask.config.config, "quadctl", {"scheduler": {"connect-timeout": "2s"}})
    out = tmp_path / "out"
    capsys.readouterr()
    assert main(["tune", str(_tuning(tmp_path)), "--out", str(out), "--scheduler", "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot connect to the Dask scheduler" in err, err
    assert not out.exists()


# --------------------------------------------------------------------------- a damaged log (issue 20)
DAMAGES = {
    "no score": lambda r: {k: v for k, v in r.items() if k != "score"},
    "score without L2_x": lambda r: {**r, "score": {k: v for k, v in r["score"].items() if k != "L2_x"}},
    "non-numeric score": lambda r: {**r, "score": {**r["score"], "L2_x": "fast"}},
    "wrong types": lambda r: {**r, "score": {**r["score"], "failed": "none", "flights": [4]}},
    "z of text": lambda r: {**r, "z": ["0.5"] * len(r["z"])},
}


def test_damaged_records_are_flown_again_and_nothing_is_lost(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    """Each kind of damage on its own record of a finished tuning's log: the rerun skips them with one note,
    flies those candidates again (the same values: the same fronts) and keeps every line of the log."""
    path = _tuning(tmp_path, POOR.replace("evaluations = 24", "evaluations = 12"))
    whole = tmp_path / "whole"
    assert main(["tune", str(path), "--out", str(whole), "--workers", "1"]) == 0
    lines = (whole / LOG_NAME).read_text().splitlines()
    first = next(i for i, line in enumerate(lines) if json.loads(line)["kind"] == "candidate")
    damaged = list(lines)
    at = {}
    for j, (name, damage) in enumerate(DAMAGES.items()):
        k = first + 3 + 2 * j
        damaged[k] = json.dumps(damage(json.loads(lines[k])))
        at[name] = k
    (whole / LOG_NAME).write_text("\n".join(damaged) + "\n")
    front = _front(whole)
    (whole / "results.json").unlink()
    capsys.readouterr()
    assert main(["tune", str(path), "--out", str(whole), "--workers", "1"]) == 0
    err = capsys.readouterr().err
    note = [line for line in err.splitlines() if "cannot be replayed" in line]
    assert len(note) == 1 and f"skipped {len(DAMAGES)} record(s)" in note[0] and f"line {at['no score'] + 1}: " \
        in note[0], err
    assert f"36 evaluations, {36 - len(DAMAGES)} replayed from the log" in err, err  # 3 replicates x 12 candidates
    assert _front(whole) == front
    after = (whole / LOG_NAME).read_text().splitlines()
    assert after[: len(lines)] == damaged  # nothing thrown away
    assert sorted(json.loads(x)["key"] for x in after[len(lines):]) == sorted(json.loads(lines[k])["key"]
                                                                             for k in at.values())


# --------------------------------------------------------------------------- solver status (issue 19)
MPC_ONE_ITERATION = """[tune]
controllers = ["mpc"]
budgets = [4.0]
evaluations = 4
population = 4
replicates = 1
restarts = 0
{policy}
[evaluation]
states = 2
duration = 0.3
dt = 0.002

[held_out]
states = 2
helices = false

[controllers.mpc]
start = {{ sqp_max_iter = 1 }}
"""


@pytest.mark.parametrize("policy", ["infeasible", "penalise"])
def test_an_mpc_capped_at_one_sqp_iteration_is_infeasible_or_penalised(tmp_path: Path, policy: str) -> None:
    text = MPC_ONE_ITERATION.format(policy=f'unconverged = "{policy}"')
    path = _tuning(tmp_path, text.replace("dt = 0.002", "dt = 0.01"))
    progress = io.StringIO()
    report = run_tuning(load_tuning(path), tmp_path / "out", workers=1, stream=progress)
    candidates = report.optimizations[0].candidates
    assert len(candidates) == 4
    records = [json.loads(x) for x in (tmp_path / "out" / LOG_NAME).read_text().splitlines()]
    logged = [r["score"] for r in records if r["kind"] == "candidate"]
    assert all(s["unconverged"] > 0 and s["solves"] >= s["unconverged"] for s in logged), logged
    total = sum(s["unconverged"] for s in logged)
    assert f"{total} unconverged solver solves in 4 candidates" in progress.getvalue()
    if policy == "infeasible":
        assert all(s["failed"] == s["flights"] == 2 and "solves unconverged" in s["reason"] for s in logged)
        assert report.best("mpc", 4.0).best is None
    else:
        assert all(s["failed"] == 0 for s in logged)
        for c in candidates:
            assert c.objective == pytest.approx(c.score.L2_x + 10.0 * c.score.unconverged / c.score.solves
                                                + 10.0 * max(0.0, c.score.L2_u - 4.0) / 4.0)


def test_a_candidate_flown_with_one_controller_equals_fresh_controllers_per_flight() -> None:
    """evaluate_task builds one controller per candidate and flies every state with it; the simulator resets it
    before each flight, so the numbers equal those of a fresh controller per flight, bit for bit."""
    import numpy as np

    from quadctl.sim.attitude import simulate_attitude_batch
    from quadctl.tuning.evaluate import Task

    tuning = tuning_from_dict({"tune": {"controllers": ["lqr", "mpc"]}})
    plant = _plant(tuning)
    prm = plant.vehicle.model_params(plant.gyro)  # type: ignore[attr-defined]
    sat = plant.vehicle.saturation  # type: ignore[attr-defined]
    states = ((0.5, -0.3, 0.2, 3.0, -2.0, 1.0), (-0.8, 0.6, -0.4, -5.0, 4.0, -2.0))
    for c in tuning.controllers:
        score = evaluate_task(Task(c.name, c.start, states, 0.5, 0.01, plant, per_state=True))
        fresh = simulate_attitude_batch(lambda c=c: make_controller(c.name, prm, c.start, sat), prm, sat,
                                        [np.asarray(s) for s in states], 0.5, 0.01, envelope=plant.envelope)
        assert score.per_state["L2_x"] == [f.metrics["L2_x"] for f in fresh], c.name
        assert score.per_state["L2_u"] == [f.metrics["L2_u"] for f in fresh], c.name
        assert score.solves == sum((f.solver or {}).get("solves", 0) for f in fresh)


#: A tracking tuning: the paper's stack (SMC under the outer loop) and the SE(3) stack along the circle.
TRACKING = """[tune]
name = "tracking"
controllers = ["smc", "se3"]
budgets = [2.0]
evaluations = 12
population = 6
replicates = 2

[evaluation]
kind = "track"
trajectory = "circle"
states = 3
duration = 1.0
dt = 0.002
max_angle_deg = 5.0
max_rate = 0.5

[held_out]
states = 3
helices = false
"""


def test_a_tracking_tuning_writes_stack_presets_that_track_flies(tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    tuning = load_tuning(_tuning(tmp_path, TRACKING))
    report = run_tuning(tuning, tmp_path / "out", workers=1, stream=io.StringIO())
    results = json.loads((tmp_path / "out" / "results.json").read_text())
    assert (results["kind"], results["x_unit"]) == ("track", "m s^0.5")
    summary = (tmp_path / "out" / "summary.txt").read_text()
    assert "the control stack along 'circle'" in summary and "m s^0.5" in summary
    smc = report.best("smc", 2.0)
    assert smc is not None and smc.best is not None
    preset = tmp_path / "out" / "presets" / f"{smc.name}.toml"
    study = load_study("corrected", preset)
    tuned_outer = smc.best.config["outer_loop"]
    assert list(study.outer_loop.kp) == tuned_outer["kp"] and list(study.outer_loop.ki) == tuned_outer["ki"]
    assert study.controller_config("smc") == {k: v for k, v in smc.best.config.items() if k != "outer_loop"}
    capsys.readouterr()
    assert main(["track", "--controller", "smc", "--trajectory", "circle", "--config", str(preset),
                 "--duration", "1.0", "--dt", "0.002", "--json"]) == 0
    flown = json.loads(capsys.readouterr().out)
    assert flown["outer_loop"]["kp"] == tuned_outer["kp"]
    # the preset flies what was tuned: the track's position error is the tuning's score from the nominal start
    from quadctl.tuning.evaluate import Plant, Task, track_set

    plant = Plant(study.vehicle, study.config.gyro, study.envelope)
    ev = tuning.evaluation
    nominal = evaluate_task(Task("smc", smc.best.config, ((0.0,) * 12,), 1.0, ev.dt, plant,
                                 track=track_set(ev, "corrected")))
    assert flown["metrics"]["L2_position"] == pytest.approx(nominal.L2_x, rel=1e-9)
    se3 = report.best("se3", 2.0)
    assert se3 is not None and se3.best is not None and "outer_loop" not in se3.best.config
    assert "k_x" in se3.best.config
