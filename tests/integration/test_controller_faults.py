"""A Python-called controller's faults are failed flights, the same in every path (issue 20).

A user's controller (a plugin) that raises in flight or when it is reset, or returns something
that is not 3 finite numbers (a string, NaN), makes its flight failed with the cause
``controller_failure`` and a reason that carries what happened (the exception's type and
message, or what was returned) and the time; the exception is kept on the flight for a
traceback. Checked for the attitude study and the closed loop (the API and the commands, which
write their files and exit 3, and show the traceback under ``--debug``), a batch's row and the
tuner's batch of attitude runs.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from quadctl.cli import main
from quadctl.controllers import make_controller
from quadctl.study import load_study
from quadctl.outer_loop import OuterLoop
from quadctl.plugins import load_file
from quadctl.sim.attitude import paper_initial_state, simulate_attitude, simulate_attitude_batch
from quadctl.sim.batch import simulate_batch
from quadctl.sim.closed_loop import simulate_track
from quadctl.sim.spec import RunSpec
from quadctl.trajectories import resolve_trajectory

pytestmark = pytest.mark.integration

DT = 1e-3

#: A plugin file: a PD whose ``fault`` option makes it raise at its third call, return a string or NaN,
#: or raise when reset.
PLUGIN = '''
import numpy as np

from quadctl.config import param, section
from quadctl.controllers import AttitudeController, register


@section("controllers.faulty-pd")
class FaultyConfig:
    fault: str = param(default="none", doc="what goes wrong: none, third_call, string, nan, reset")


@register("faulty-pd")
class FaultyPD(AttitudeController):
    """A PD that goes wrong as its config says."""

    Config = FaultyConfig

    def reset(self, dt: float) -> None:
        if self.config.fault == "reset":
            raise ValueError("no gains for this vehicle")
        self.calls = 0

    def command(self, t: float, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
        self.calls += 1
        fault = self.config.fault
        if fault == "third_call" and self.calls == 3:
            raise RuntimeError("third call\\nsecond line of the message")
        if fault == "string":
            return "abc"
        if fault == "nan" and self.calls == 3:
            return np.array([np.nan, 0.0, 0.0])
        return 2.0 * (ref[:3] - x[:3]) + 0.2 * (ref[3:6] - x[3:6])
'''

#: fault -> (what the reason says, the time it failed at, the type of the exception kept: None for none).
FAULTS = {
    "third_call": ("controller 'faulty-pd' raised RuntimeError: third call at t = 0.0020 s", 2 * DT, RuntimeError),
    "string": ("controller 'faulty-pd' returned 'abc', not 3 finite numbers at t = 0.0000 s", 0.0, ValueError),
    "nan": ("controller 'faulty-pd' returned array([nan,  0.,  0.]), not 3 finite numbers at t = 0.0020 s", 2 * DT,
            None),
    "reset": ("controller 'faulty-pd' raised ValueError: no gains for this vehicle when reset at t = 0.0000 s", 0.0,
              ValueError),
}

STUDY = load_study("corrected")
PRM = STUDY.vehicle.model_params(STUDY.config.gyro)
SAT = STUDY.vehicle.saturation


@pytest.fixture(scope="module")
def plugin(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("faulty") / "faulty.py"
    path.write_text(textwrap.dedent(PLUGIN), encoding="utf-8")
    load_file(path)
    return path


def controller(fault: str):  # noqa: ANN201
    return make_controller("faulty-pd", PRM, {"fault": fault}, SAT)


def check(outcome, error: BaseException | None, fault: str) -> None:  # noqa: ANN001
    reason, time, kind = FAULTS[fault]
    assert (outcome.status, outcome.cause, outcome.reason) == ("failed", "controller_failure", reason)
    assert outcome.time == time
    assert (error is None) if kind is None else isinstance(error, kind)


@pytest.mark.parametrize("fault", FAULTS)
def test_attitude_study(plugin: Path, fault: str) -> None:  # noqa: ARG001
    run = simulate_attitude(controller(fault), PRM, SAT, paper_initial_state(), 0.01, DT)
    check(run.outcome, run.error, fault)
    assert run.metrics["t_end"] == FAULTS[fault][1]
    assert run.x.shape[0] == round(FAULTS[fault][1] / DT) + 1 and np.all(np.isfinite(run.x))


@pytest.mark.parametrize("fault", FAULTS)
def test_closed_loop(plugin: Path, fault: str) -> None:  # noqa: ARG001
    run = simulate_track(controller(fault), OuterLoop(PRM, STUDY.outer_loop), PRM, SAT, resolve_trajectory("helix"),
                         0.01, DT)
    check(run.outcome, run.error, fault)


@pytest.mark.parametrize("fault", FAULTS)
def test_a_batch_row_of_a_faulty_controller_is_failed_and_the_others_fly(plugin: Path, fault: str) -> None:  # noqa: ARG001
    def spec(name: str, config: dict) -> RunSpec:
        return RunSpec(run_id=f"{name}-{fault}", campaign="faults", controller=name, scenario="nominal", sample=0,
                       seed=0, controller_config=config, design=PRM, plant=PRM, saturation=SAT,
                       outer_loop=STUDY.outer_loop, trajectory="helix", duration=0.01, dt=DT)

    faulty, fine, lqr = simulate_batch([spec("faulty-pd", {"fault": fault}), spec("faulty-pd", {}),
                                        spec("lqr", STUDY.controller_config("lqr"))])
    assert (faulty["status"], faulty["cause"], faulty["reason"]) == ("failed", "controller_failure", FAULTS[fault][0])
    assert faulty["t_end"] == FAULTS[fault][1]
    assert fine["status"] == lqr["status"] == "ok"


@pytest.mark.parametrize("fault", FAULTS)
def test_the_tuners_batch_sees_a_failed_run(plugin: Path, fault: str) -> None:  # noqa: ARG001
    x0 = paper_initial_state()
    flights = simulate_attitude_batch(lambda: controller(fault), PRM, SAT, [x0, -x0], 0.01, DT)
    for flight in flights:
        check(flight.outcome, flight.error, fault)


@pytest.mark.parametrize("command", ["attitude", "track"])
@pytest.mark.parametrize("fault", ["third_call", "string"])
def test_the_commands_write_their_files_and_exit_3(plugin: Path, tmp_path: Path, capsys: pytest.CaptureFixture,
                                                   command: str, fault: str) -> None:
    config = tmp_path / "faulty.toml"
    config.write_text(f'[controllers.faulty-pd]\nfault = "{fault}"\n', encoding="utf-8")
    where = ["--trajectory", "helix"] if command == "track" else []
    args = [command, *where, "--controller", "faulty-pd", "--plugin", str(plugin), "--config", str(config),
            "--duration", "0.01", "--dt", "0.001"]
    out = tmp_path / "out"
    assert main([*args, "--out", str(out)]) == 3
    err = capsys.readouterr().err
    assert FAULTS[fault][0] in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert {".json", ".csv"} <= {p.suffix for p in out.iterdir()}
    assert main(["--debug", *args]) == 3
    err = capsys.readouterr().err
    assert "Traceback" in err and FAULTS[fault][0] in err
