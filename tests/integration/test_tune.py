"""quadctl tune end to end: it improves a poor start, resumes a killed run exactly, runs on Dask, writes presets.

Every tuning here is small (4 initial states of 1 s at dt = 2 ms, a dozen
candidates per budget) so that each test takes seconds.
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
        return {k: _timeless(v) for k, v in value.items() if k != "wall_s"}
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
                 LOG_NAME, "tuning.json", "presets/pid-B3.toml"):
        assert (tmp_path / "out" / name).is_file(), name
    assert report.best("pid", 3.0).held_out is not None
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
    assert lines < 4 + 2 * 24, "killed too late: the tuning had finished"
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
    assert report.best("pid", 3.0).best is not None and local.evaluations == report.evaluations == 12


def test_a_failed_flight_makes_a_candidate_infeasible_not_an_error() -> None:
    tuning = tuning_from_dict(json.loads(json.dumps({"tune": {"controllers": ["pid"]}})))
    from quadctl.tuning.evaluate import Task
    from quadctl.tuning.optimize import INFEASIBLE, objective

    ev = tuning.evaluation
    bad = {"kp": [0.0] * 3, "ki": [0.0] * 3, "kd": [0.0] * 3}  # no control: the vehicle tips over
    score = evaluate_task(Task("pid", bad, ((1.0, 1.0, 0.5, 5.0, 5.0, 5.0),), ev.duration, ev.dt, _plant(tuning)))
    assert not score.feasible and score.failed == 1 and "tilt" in score.reason
    assert objective(score, 3.0, 10.0) >= INFEASIBLE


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
