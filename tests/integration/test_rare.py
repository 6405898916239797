"""``quadctl rare``: subset simulation on the quadrotor against plain Monte Carlo, and its refusals.

The scenario: the pid controller on 3 s of the helix (dt = 2 ms) with an uncertain mass (normal, 10 %),
roll and pitch inertias (uniform, +-50 %) and yaw inertia (lognormal, 20 %); the failure event
position_error_max > 0.45 m. Plain Monte Carlo of 4e5 runs of the campaign's own draws (samples 0 to
399999, measured once, 5.4 min on one core; the slow test repeats it with 4e4 runs) gives 926 failures:
p = 2.32e-3, Clopper-Pearson 95 % [2.17e-3, 2.47e-3].
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from quadctl.campaign.config import load_campaign
from quadctl.campaign.failure_probability import failure_estimate
from quadctl.campaign.runs import track_specs
from quadctl.campaign.subset_simulation import ScenarioSpace, estimate, failure_event
from quadctl.cli import main
from quadctl.sim.batch import batch_columns

pytestmark = pytest.mark.integration

CAMPAIGN = """
[campaign]
name = "rare-test"
controllers = ["pid", "lqr"]
samples = 20
seed = 7
duration = 3.0
dt = 0.002
trajectory = "helix"

[[scenario]]
name = "uncertain"
[scenario.uncertainty]
mass = { dist = "normal", sigma = 0.10, relative = true }
Ix = { dist = "uniform", low = 0.5, high = 1.5, relative = true }
Iy = { dist = "uniform", low = 0.5, high = 1.5, relative = true }
Iz = { dist = "lognormal", sigma = 0.2, relative = true }

[[scenario]]
name = "noise"
sensor_noise = { angles = 0.005 }
[scenario.uncertainty]
mass = { dist = "truncnormal", sigma = 0.10, low = 0.7, high = 1.3, relative = true }

[[scenario]]
name = "turbulent"
wind = { type = "dryden", altitude = 10.0, w20 = 5.0 }
[scenario.uncertainty]
mass = { dist = "normal", sigma = 0.10, relative = true }

[[scenario]]
name = "imu"
imu = { rate = 500.0 }
[scenario.uncertainty]
mass = { dist = "normal", sigma = 0.10, relative = true }

[[scenario]]
name = "nominal"
"""

#: Plain Monte Carlo of position_error_max > 0.45 m, measured once: failures, runs, Clopper-Pearson 95 %.
MEASURED = (926, 400_000, (2.168e-3, 2.469e-3))


@pytest.fixture
def campaign_file(tmp_path: Path) -> Path:
    path = tmp_path / "rare.toml"
    path.write_text(CAMPAIGN)
    return path


def _overlap(a: tuple[float, float], b: tuple[float, float]) -> bool:
    return a[0] <= b[1] and b[0] <= a[1]


def test_rare_agrees_with_plain_monte_carlo_in_far_fewer_runs(campaign_file: Path, tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    code = main(["rare", str(campaign_file), "--metric", "position_error_max", "--above", "0.45", "--controller",
                 "pid", "--per-level", "500", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "skipped: scenario 'noise' draws random numbers in flight (sensor_noise)" in captured.err
    assert "skipped: scenario 'turbulent' draws random numbers in flight (wind)" in captured.err
    assert "skipped: scenario 'imu' draws random numbers in flight (imu)" in captured.err
    assert "skipped: scenario 'nominal' has no [scenario.uncertainty]" in captured.err
    data = json.loads((out / "rare.json").read_text())
    assert (out / "rare.txt").read_text() == captured.out
    assert data["event"] == "position_error_max > 0.45 m" and data["seed"] == 7
    (result,) = data["results"]
    assert (result["controller"], result["scenario"]) == ("pid", "uncertain")
    assert result["parameters"] == ["mass", "Ix", "Iy", "Iz"]
    assert result["reached"] and len(result["levels"]) == 3
    assert result["levels"][-1]["threshold"] == 0.45
    assert _overlap(tuple(result["interval"]), MEASURED[2]), result
    assert result["interval"][0] < MEASURED[0] / MEASURED[1] < result["interval"][1]
    assert result["runs"] < MEASURED[1] / 100
    assert result["worst_response"] > 0.45 and set(result["worst_parameters"]) == set(result["parameters"])
    assert "pid          uncertain" in captured.out


@pytest.mark.slow
def test_subset_simulation_and_plain_monte_carlo_of_the_campaigns_draws_agree(campaign_file: Path) -> None:
    campaign = load_campaign(campaign_file)
    scen = campaign.scenarios[0]
    runs = 40_000
    values = np.concatenate([batch_columns(track_specs(campaign, "pid", scen, range(lo, lo + 5000))).metrics[
        "position_error_max"] for lo in range(0, runs, 5000)])
    plain = failure_estimate(int((values > 0.45).sum()), runs)
    sus = estimate(ScenarioSpace(campaign, "pid", scen), failure_event("position_error_max", above=0.45),
                   per_level=1000, seed=3)
    assert _overlap(sus.interval, plain.clopper_pearson), (sus, plain)
    assert sus.runs < runs / 10
    assert sus.equivalent_runs() > sus.runs


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--metric", "nope", "--above", "1"], "--metric nope: not a result column; allowed: status or t_end,"),
        (["--metric", "cause", "--above", "1"], "--metric cause: a text or identifier column"),
        (["--metric", "status", "--above", "1"], "--metric status: its failure event is status != ok"),
        (["--metric", "velocity_rms", "--above", "inf"], "--above inf: the threshold must be a finite number"),
        (["--metric", "velocity_rms", "--below", "nan"], "--below nan: the threshold must be a finite number"),
        (["--metric", "velocity_rms"], "give exactly one of --above X or --below X"),
        (["--metric", "velocity_rms", "--above", "1", "--below", "0"], "give exactly one"),
        (["--metric", "velocity_rms", "--above", "x"], "argument --above: expected a number, got 'x'"),
        (["--metric", "velocity_rms", "--above", "1", "--per-level", "19"],
         "--per-level 19: allowed a multiple of 10 (1 / p0, p0 = 0.1) and at least 20 (2 / p0)"),
        (["--metric", "velocity_rms", "--above", "1", "--per-level", "10"], "--per-level 10: allowed"),
        (["--metric", "velocity_rms", "--above", "1", "--per-level", "25"], "--per-level 25: allowed"),
        (["--metric", "velocity_rms", "--above", "1", "--max-levels", "0"], "--max-levels 0: allowed"),
        (["--metric", "velocity_rms", "--above", "1", "--controller", "px4"],
         "--controller px4: not in the campaign; allowed: pid, lqr"),
        (["--metric", "velocity_rms", "--above", "1", "--scenario", "wind"],
         "--scenario wind: not in the campaign; allowed: uncertain, noise, turbulent, imu, nominal"),
        (["--metric", "velocity_rms", "--above", "1", "--scenario", "noise"],
         "scenario 'noise' draws random numbers in flight (sensor_noise)"),
        (["--metric", "velocity_rms", "--above", "1", "--scenario", "turbulent"],
         "scenario 'turbulent' draws random numbers in flight (wind)"),
        (["--metric", "velocity_rms", "--above", "1", "--scenario", "imu"],
         "scenario 'imu' draws random numbers in flight (imu)"),
        (["--metric", "velocity_rms", "--above", "1", "--seed", "-1"], "--seed -1: allowed a whole number >= 0"),
        (["--metric", "velocity_rms", "--above", "1", "--confidence", "1.5"], "argument --confidence: expected a"),
        (["--above", "1"], "the following arguments are required: --metric"),
        (["--metric", "velocity_rms", "--above", "1", "--scenario", "nominal"],
         "scenario 'nominal' has no [scenario.uncertainty]"),
    ],
)
def test_bad_inputs_are_one_line_exit_2_and_write_nothing(campaign_file: Path, tmp_path: Path, args: list[str],
                                                          needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert needle in _one_line_exit_2([str(campaign_file), *args, "--out", str(out)], capsys)
    assert not out.exists()


def _one_line_exit_2(args: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """The error line of ``quadctl rare ARGS``, checked to exit 2 with that one line on stderr."""
    try:
        code = main(["rare", *args])
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("quadctl: error: "), err
    return lines[0]


def test_an_attitude_campaign_is_refused_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "attitude.toml"
    path.write_text(CAMPAIGN.replace('trajectory = "helix"', 'kind = "attitude"').split("[[scenario]]")[0]
                    + '[[scenario]]\nname = "u"\n[scenario.uncertainty]\n'
                    'mass = { dist = "normal", sigma = 0.10, relative = true }\n')
    line = _one_line_exit_2([str(path), "--metric", "max_tilt_deg", "--above", "1", "--out", str(tmp_path / "out")],
                            capsys)
    assert "campaign 'rare-test' is of kind 'attitude'; quadctl rare estimates over track campaigns only" in line
    assert not (tmp_path / "out").exists()


def test_a_campaign_without_a_usable_scenario_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "unusable.toml"
    path.write_text(CAMPAIGN.split("[[scenario]]")[0] + '[[scenario]]\nname = "nominal"\n')
    code = main(["rare", str(path), "--metric", "max_tilt_deg", "--above", "1", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    # the scenario skipped is named on its note line, then the refusal
    assert code == 2 and err.count("\n") == 2, err
    assert "note: skipped: scenario 'nominal' has no [scenario.uncertainty]" in err
    assert "campaign 'rare-test': no scenario subset simulation can estimate over" in err
    assert "Traceback" not in err and not (tmp_path / "out").exists()


def test_an_output_path_that_is_a_file_is_refused_before_the_scenarios_are_chosen(
        campaign_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    line = _one_line_exit_2([str(campaign_file), "--metric", "max_tilt_deg", "--above", "1", "--out",
                             str(campaign_file)], capsys)
    assert "--out" in line and str(campaign_file) in line


def test_a_parameter_out_of_its_physical_range_stops_the_estimate(tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    # a mass of normal sigma 200 %: level 0's draws below u = -0.5 have no mass, a physical range the plant refuses
    path = tmp_path / "wide.toml"
    path.write_text(CAMPAIGN.split("[[scenario]]")[0] + '[[scenario]]\nname = "wide"\n[scenario.uncertainty]\n'
                    'mass = { dist = "normal", sigma = 2.0, relative = true }\n')
    out = tmp_path / "out"
    code = main(["rare", str(path), "--metric", "max_tilt_deg", "--above", "1", "--per-level", "20", "--out",
                 str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err, err
    assert err.splitlines()[-1].startswith("quadctl: error: scenario 'wide'.uncertainty.mass: mass = -"), err
    assert "is outside > 0 kg; narrow the distribution or use truncnormal or lognormal" in err
    assert not out.exists()
