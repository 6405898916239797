"""quadctl margins end to end: a known physical boundary (a roll moment the saturation cannot balance) found
within its interval, resumed from a cut log bit for bit, bad margin files refused in one line with nothing
written, and the output folder protected as the other commands protect theirs.

Every study here is small (flights of 2 s at dt = 5 ms from hover, a CSV trajectory that stands still) and
runs in this process (``--workers 1``, one engine thread), so each test takes a few seconds once the
engine's loops are compiled.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from quadctl.cli import main
from quadctl.margins.config import load_margins
from quadctl.margins.runner import LOG_NAME, run_margins
from quadctl.study import load_study

pytestmark = pytest.mark.integration

HOVER = "t,vx,vy,vz\n0,0,0,0\n100,0,0,0\n"

#: Roll moments against a hovering vehicle whose inertias are sampled +-20 %: LQR and SMC, 30 deg of tilt allowed.
TORQUE = """[margins]
name = "torque"
controllers = ["smc", "lqr"]
trajectory = "hover.csv"
duration = 2.0
dt = 0.005
seed = 1

[envelope]
max_tilt_deg = 30.0

[base]
uncertainty.Ix = { dist = "uniform", low = 0.8, high = 1.2, relative = true }

[[axis]]
kind = "torque"
range = [1.0, 2.5]
tolerance = 0.02
"""

#: A small study of two axes for the resumability and folder tests.
SMALL = """[margins]
name = "small"
controllers = ["lqr"]
trajectory = "hover.csv"
duration = 1.0
dt = 0.005
seed = 2
p = 0.8
samples = 8
max_samples = 32

[envelope]
max_tilt_deg = 30.0

[base]
uncertainty.Ix = { dist = "uniform", low = 0.8, high = 1.2, relative = true }

[[axis]]
kind = "torque"
range = [1.0, 2.5]
tolerance = 0.05

[[axis]]
kind = "torque"
name = "pitch-torque"
direction = [0.0, 1.0, 0.0]
range = [1.0, 2.5]
tolerance = 0.1
"""


@pytest.fixture(autouse=True)
def _one_thread(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("QUADCTL_THREADS", "1")  # the machine is shared: one engine thread


def _study(tmp_path: Path, text: str, name: str = "m.toml") -> Path:
    (tmp_path / "hover.csv").write_text(HOVER, encoding="utf-8")
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_a_roll_moment_beyond_the_saturation_is_found_where_the_rotors_give_out(tmp_path: Path) -> None:
    """The boundary: the rotors' largest roll moment is L U2_max (U2 = b (w2^2 - w4^2) is saturated at
    |U2| <= 1.5 m g; the moment is L U2), and quadctl.disturbances.Torque adds M_x / L to the plant's U2 after
    the saturation, so the net moment is L U2 + M_x whatever the sign. Above L U2_max no command balances it:
    in I_x p' = L U2 + M_x - K_d^R p (q, r held near 0) the roll rate tends to at least (M_x - L U2_max) / K_d^R,
    and the roll reaches the 30 deg envelope within the 2 s flight for any controller once
    M_x - L U2_max >= K_d^R * 30 deg / (2 s - I_x / K_d^R) (0.040 N m here; faster in practice: the tilted vehicle
    drifts and the outer loop asks for more). Below it a controller that saturates at once holds: SMC (a
    switching law) holds up to the last grid level below L U2_max = 1.7658 N m and fails at the next, so its
    interval brackets the analytic value. LQR, a linear law, reaches its bound only as the angle grows: with
    inertias up to 1.2 I_x its transient touches the envelope slightly below L U2_max, so of it only what is
    derivable is tested: its margin is within the bound for any controller and within 2 % below L U2_max.
    Measured: SMC 1.7676 [1.7617, 1.7734] N m, LQR 1.7559 [1.7383, 1.7617] N m, 612 flights in about 2 s."""
    margins = load_margins(_study(tmp_path, TORQUE))
    study = load_study("corrected")
    vehicle = study.vehicle
    arm = vehicle.arm_length
    u2_max = vehicle.saturation.upper[1]
    assert u2_max == pytest.approx(1.5 * vehicle.mass * vehicle.gravity)  # the text's 1.5 m g
    boundary = arm * u2_max  # 1.7658 N m
    drag, ix_max = vehicle.rot_drag, 1.2 * vehicle.Ix
    any_controller = boundary + drag * math.radians(30.0) / (2.0 - ix_max / drag)
    report = run_margins(margins, tmp_path / "out", workers=1)
    width = margins.axes[0].width
    smc, lqr = report.result("smc", "torque"), report.result("lqr", "torque")
    lo, hi = smc.interval
    assert smc.outcome.status == "bracketed" and lo is not None and hi is not None
    assert lo <= boundary <= hi and hi - lo <= 1.01 * width, (lo, boundary, hi)
    assert smc.margin is not None and abs(smc.margin - boundary) <= width
    lo, hi = lqr.interval
    assert lqr.outcome.status == "bracketed" and lo is not None and hi is not None
    assert 0.98 * boundary <= lo and hi <= any_controller, (lo, hi, any_controller)
    # the levels above the boundary fail by the tilt envelope, not by anything else
    above = [t for t in smc.outcome.levels if margins.axes[0].value(t.index) > boundary]
    assert above and all(set(smc.causes[t.index]) == {"tilt_envelope"} for t in above)


def test_a_rerun_after_a_cut_log_gives_the_same_margins_bit_for_bit(tmp_path: Path,
                                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """Run; cut the last three records of the log and tear the one before (a kill mid-write); rerun the same
    command: it replays the rest, flies exactly the missing batches, and results.json is the same file."""
    path = _study(tmp_path, SMALL)
    out = tmp_path / "out"
    args = ["margins", str(path), "--out", str(out), "--workers", "1"]
    assert main(args) == 0
    first = (out / "results.json").read_bytes()
    assert {p.name for p in out.iterdir()} >= {"results.json", "margins.csv", "summary.txt", "margins.json",
                                               LOG_NAME, "profile-torque.png", "profile-pitch-torque.png"}
    lines = (out / LOG_NAME).read_text(encoding="utf-8").splitlines()
    cut = [json.loads(line) for line in lines[-4:]]
    (out / LOG_NAME).write_text("\n".join(lines[:-4]) + "\n" + lines[-4][: len(lines[-4]) // 2], encoding="utf-8")
    capsys.readouterr()
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "skipped 1 record(s) that cannot be replayed (line" in err and "a torn line" in err
    assert f"{sum(r['count'] for r in cut)} flights flown" in err
    assert (out / "results.json").read_bytes() == first
    # and once more with nothing to fly: no flight, the same file
    assert main(args) == 0
    assert "0 flights flown" in capsys.readouterr().err
    assert (out / "results.json").read_bytes() == first
    results = json.loads(first)
    torque = next(r for r in results["results"] if r["axis"] == "torque")
    assert torque["levels"] and all({"level", "successes", "trials", "wilson", "verdict"} <= set(lv)
                                    for lv in torque["levels"])


def _rewrite(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


BAD_FILES = [
    ("unknown-axis", ('kind = "torque"\nrange = [1.0, 2.5]\ntolerance = 0.05', 'kind = "gravity"\nrange = [1.0, 2.5]'),
     "axis[0].kind: expected one of 'wind_speed', 'payload'"),
    ("reversed-range", ("range = [1.0, 2.5]\ntolerance = 0.05", "range = [2.5, 1.0]"),
     "axis[0].range = [2.5, 1]: expected [low, high] with low < high"),
    ("p-one", ("p = 0.8", "p = 1.0"), "margins.p: expected a success level strictly between 0 and 1, got 1.0"),
    ("p-zero", ("p = 0.8", "p = 0.0"), "margins.p: expected a finite number > 0"),
    ("axis-p", ("tolerance = 0.05", "tolerance = 0.05\np = 1.5"), "axis[0].p: expected a success level strictly"),
    ("unknown-controller", ('controllers = ["lqr"]', 'controllers = ["lqr", "nope"]'),
     "margins.controllers[1]: unknown controller 'nope'; allowed:"),
    ("infinite-range", ("range = [1.0, 2.5]\ntolerance = 0.05", "range = [1.0, inf]"),
     "axis[0].range[1]: expected a list of 2 finite numbers"),
    ("nan-duration", ("duration = 1.0", "duration = nan"), "margins.duration: expected a finite number > 0"),
    ("key-of-another-kind", ("tolerance = 0.05", "tolerance = 0.05\nrotor = 2"),
     "unknown key axis[0].rotor for kind 'torque'; allowed: kind, name, range, p, tolerance, direction, start "
     "(rotor is for rotor_loss)"),
    ("delay-off-grid", ('kind = "torque"\nrange = [1.0, 2.5]\ntolerance = 0.05',
                        'kind = "delay"\nrange = [0.0, 0.0123]'),
     "axis[0].range: high = 0.0123 s is not a whole number of steps of margins.dt = 0.005 s"),
    ("rotor-loss-above-one", ('kind = "torque"\nrange = [1.0, 2.5]', 'kind = "rotor_loss"\nrange = [0.0, 1.5]'),
     "axis[0].range: high = 1.5 is not a rotor_loss intensity; allowed from 0 to 1 (-)"),
    ("unknown-metric", ("[base]", "[success]\nspeed = 1.0\n\n[base]"), "success.speed: unknown metric; allowed:"),
    ("unknown-table", ("[base]", "[extra]\na = 1\n\n[base]"), "unknown table [extra]; allowed:"),
    ("too-few-samples", ("max_samples = 32", "max_samples = 16"),
     "margins.max_samples = 16 cannot show a success rate above p = 0.8"),
    ("duplicate-axis", ('name = "pitch-torque"\n', ""), "axis[1].name: 'torque' names an earlier axis too"),
    ("base-name", ("[base]\n", '[base]\nname = "x"\n'), "unknown key base.name; allowed:"),
]


@pytest.mark.parametrize(("case", "change", "needle"), BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_a_bad_margins_file_is_one_line_exit_2_and_nothing_written(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                                   case: str, change: tuple[str, str],
                                                                   needle: str) -> None:
    path = _study(tmp_path, _rewrite(SMALL, *change))
    out = tmp_path / "out"
    assert main(["margins", str(path), "--out", str(out), "--workers", "1"]) == 2, case
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith(f"quadctl: error: {path}: "), err
    assert needle in err, err
    assert not out.exists()


def test_the_output_folder_is_protected(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A folder holding another margins study, a sweep's or other files is refused (exit 2) and left as it was."""
    path = _study(tmp_path, SMALL)
    other = _study(tmp_path, _rewrite(SMALL, "seed = 2", "seed = 3"), "other.toml")
    out = tmp_path / "out"
    assert main(["margins", str(path), "--out", str(out), "--workers", "1"]) == 0
    before = sorted(p.name for p in out.iterdir())
    capsys.readouterr()
    assert main(["margins", str(other), "--out", str(out), "--workers", "1"]) == 2
    assert "holds the results of another margins study 'small'" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == before
    for name, needle in (("manifest.json", "holds the results of a sweep"), ("notes.txt", "the folder is not empty")):
        folder = tmp_path / name.replace(".", "-")
        folder.mkdir()
        (folder / name).write_text("{}", encoding="utf-8")
        assert main(["margins", str(path), "--out", str(folder), "--workers", "1"]) == 2
        assert needle in capsys.readouterr().err
        assert [p.name for p in folder.iterdir()] == [name]


@pytest.mark.slow
def test_the_documented_example_runs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """examples/margins.toml end to end (about 20 s with the engine compiled, a minute or two before): every
    search brackets its margin and the delay axis has its linear margins beside it."""
    example = Path(__file__).resolve().parents[2] / "examples" / "margins.toml"
    out = tmp_path / "out"
    assert main(["margins", str(example), "--out", str(out), "--workers", "1"]) == 0
    results = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert len(results["results"]) == 6 and all(r["status"] == "bracketed" for r in results["results"])
    assert set(results["linear_delay_margins"]) == {"lqr", "smc"}
    assert "linear delay margins at hover" in capsys.readouterr().out
