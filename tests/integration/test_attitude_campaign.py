"""Attitude campaigns (``campaign.kind = "attitude"``): rows against the attitude loop and the log, resume, summary.

A sweep of the campaign below runs as a user runs it (``python -m quadctl.cli sweep``, two local
workers); its stored rows are compared with :func:`quadctl.sim.attitude.simulate_attitude` of a freshly
built controller on the run's plant, initial state, reference and torque (bit for bit), and with the
metrics recomputed from the logged flight with numpy (:mod:`oracles`). A resumed sweep's rows and
summary equal the uninterrupted one's (``slow``: real SIGKILL and SIGTERM, and a Dask cluster). The bad
inputs of the kind are in the catalogue of ``test_hostile_inputs.py``.
"""

from __future__ import annotations

import json
import math
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from oracles import assert_metrics_close, attitude_metrics_from_log
from sweeps import interrupt, parts

from quadctl.campaign.attitude import AttitudeSpec, build_attitude_specs, fly
from quadctl.campaign.config import load_campaign
from quadctl.campaign.kinds import KIND_COLUMNS
from quadctl.campaign.storage import ResultStore, make_manifest, read_results
from quadctl.cli import main
from quadctl.controllers import make_controller
from quadctl.metrics.tracking import TRACKING_METRICS
from quadctl.references import AXES, AttitudeReference
from quadctl.sim.attitude import paper_initial_state, simulate_attitude

pytestmark = pytest.mark.integration

CAMPAIGN = """
[campaign]
name = "att"
kind = "attitude"
controllers = ["pid", "lqr", "smc", "geometric"]
samples = 3
seed = 7
duration = 1.0
dt = 0.002

[envelope]
max_tilt_deg = 45.0

[reference]
kind = "step"
axis = "roll"
amplitude = 0.2
start = 0.1

[[scenario]]
name = "step"
initial_state = { low = [-0.05, -0.05, 0.0, -0.5, -0.5, 0.0], high = [0.05, 0.05, 0.0, 0.5, 0.5, 0.0] }
[scenario.uncertainty]
Ix = { dist = "uniform", low = 0.8, high = 1.2, relative = true }
Iy = { dist = "uniform", low = 0.8, high = 1.2, relative = true }

[[scenario]]
name = "doublet"
reference = { kind = "doublet", axis = "pitch", amplitude = 0.15, start = 0.1, width = 0.2 }
initial_state = [0, 0, 0, 0, 0, 0]

[[scenario]]
name = "sine"
reference = { kind = "sine", axis = "yaw", amplitude = 0.1, start = 0.0, frequency = 15.0 }
initial_state = [0, 0, 0, 0, 0, 0]
[scenario.uncertainty]
Iz = { dist = "normal", sigma = 0.05, relative = true }

[[scenario]]
name = "torque"
samples = 1
reference = { kind = "constant" }
initial_state = [0, 0, 0, 0, 0, 0]
torque = { kind = "sine", amplitude = [0.05, 0.0, 0.02], start = 0.2, frequency = 8.0 }

[[scenario]]
name = "paper"
samples = 1
reference = { kind = "constant" }

[[scenario]]
name = "tumble"                   # PID tilts past the envelope's 45 deg: a failed row
samples = 1
reference = { kind = "constant" }
initial_state = [0.5, 0.5, 0.0, 15.0, 15.0, 0.0]
"""

CONTROLLERS = ("pid", "lqr", "smc", "geometric")
RUNS = len(CONTROLLERS) * (3 + 3 + 3 + 1 + 1 + 1)
#: Columns that measure the computer, not the flight.
TIMES = ("sim_wall_time_s", "setup_time_s")


def _sweep(args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "quadctl.cli", "sweep", *args], check=False, env=env,
                          capture_output=True, text=True, timeout=300)


def _rows(out: Path) -> dict[str, dict[str, Any]]:
    """The rows on disk by run id, without the times."""
    return {r["run_id"]: {k: v for k, v in r.items() if k not in TIMES} for r in read_results(out).to_pylist()}


def _same(a: Any, b: Any) -> bool:
    """Equal to the last bit (NaN equal to NaN; None, a null, too)."""
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


@pytest.fixture(scope="module")
def campaign_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("attitude") / "att.toml"
    path.write_text(CAMPAIGN, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def swept(campaign_file: Path, engine_env: dict[str, str]) -> Path:
    """The campaign swept on two local workers, in chunks of 4 runs: its output folder."""
    out = campaign_file.parent / "reference"
    res = _sweep([str(campaign_file), "--out", str(out), "--workers", "2", "--chunk-size", "4"], engine_env)
    assert res.returncode == 0, res.stderr
    return out


@pytest.fixture(scope="module")
def specs(campaign_file: Path) -> dict[str, AttitudeSpec]:
    return {s.run_id: s for s in build_attitude_specs(load_campaign(campaign_file))}


def test_a_row_is_the_attitude_loop_of_its_controller_plant_state_reference_and_torque(
    campaign_file: Path, swept: Path, specs: dict[str, AttitudeSpec]
) -> None:
    """Every stored row (all scenarios, the four controllers) equals simulate_attitude of a controller built
    afresh on the nominal design, flying the run's sampled plant from its (sampled) initial state, with the
    scenario's reference and torque, in every metric to the last bit; and its tracking metrics are
    tracking_metrics of that flight, as ``quadctl attitude`` reports them."""
    from quadctl.references import tracking_metrics

    campaign = load_campaign(campaign_file)
    rows = _rows(swept)
    assert len(rows) == RUNS and set(rows) == set(specs)
    scenarios = {s.name: s for s in campaign.scenarios}
    for rid, row in rows.items():
        spec = specs[rid]
        scen = scenarios[spec.scenario]
        assert scen.attitude is not None
        reference, torque = scen.attitude.reference, scen.disturbances.torque
        plant = campaign.design._replace(**{k[len("param_"):]: v for k, v in row.items()
                                            if k.startswith("param_") and v is not None})
        assert spec.plant == plant
        ctrl = make_controller(spec.controller, campaign.design, campaign.controllers[spec.controller],
                               campaign.vehicle.saturation)
        run = simulate_attitude(ctrl, plant, campaign.vehicle.saturation, np.array(spec.initial_state), 1.0, 0.002,
                                envelope=campaign.envelope, torque=torque, reference=reference)
        expected = {**run.metrics, **TRACKING_METRICS.compute(
            tracking_metrics(reference, run.t, run.x[:, :3]) if reference.active else {})}
        for name, value in expected.items():
            if name not in TIMES:
                assert _same(row[name], value), (rid, name, row[name], value)
        assert (row["status"], row["cause"], row["reason"]) == (run.status, run.outcome.cause, run.reason), rid
    # the plant is the sampled one, the state is drawn per sample, both common to the controllers
    step = [specs[f"{c}/step/{k:05d}"] for c in CONTROLLERS for k in range(3)]
    assert len({s.initial_state for s in step}) == 3 and len({(s.plant.Ix, s.plant.Iy) for s in step}) == 3
    bound = np.array([0.05, 0.05, 0.0, 0.5, 0.5, 0.0])
    for s in step:
        assert np.all(np.abs(s.initial_state) <= bound)
        assert 0.8 <= s.plant.Ix / campaign.design.Ix <= 1.2 and s.plant.Iz == campaign.design.Iz
    assert specs["lqr/paper/00000"].initial_state == tuple(paper_initial_state())
    # the envelope fails a run in its row, and its metrics cover the flight up to the failure
    tumble = {c: rows[f"{c}/tumble/00000"] for c in CONTROLLERS}
    assert tumble["pid"]["status"] == "failed" and tumble["pid"]["cause"] == "tilt_envelope"
    assert tumble["pid"]["t_end"] < 1.0 and "max_tilt_deg" in tumble["pid"]["reason"]
    assert all(tumble[c]["status"] == "ok" for c in ("lqr", "smc", "geometric"))


def _reference_of(reference: AttitudeReference, t: np.ndarray) -> np.ndarray:
    """The reference angle of the axis at times t, written out from the reference's definition."""
    a, t0 = reference.amplitude, reference.start
    if reference.kind == "step":
        return np.where(t >= t0, a, 0.0)
    if reference.kind == "doublet":
        w = reference.width
        return np.select([(t >= t0) & (t < t0 + w), (t >= t0 + w) & (t < t0 + 2 * w)], [a, -a], 0.0)
    return np.where(t >= t0, a * np.sin(reference.frequency * (t - t0)), 0.0)


def _tracking_from_log(reference: AttitudeReference, t: np.ndarray, angles: np.ndarray) -> dict[str, float]:
    """The reference-tracking metrics of a logged flight, the plain way."""
    y = angles[:, AXES[reference.axis]]
    r = _reference_of(reference, t)
    late = t >= reference.start
    out = {"rms_error": float(np.sqrt(np.mean((y[late] - r[late]) ** 2)))}
    if reference.kind == "step":
        f, tl = y[late] / reference.amplitude, t[late] - reference.start  # the response, as a fraction of the step

        def reached(level: float) -> float:  # first time f reaches level, between the samples around it
            k = int(np.flatnonzero(f >= level)[0])
            return float(tl[0]) if k == 0 else float(np.interp(level, f[k - 1:k + 1], tl[k - 1:k + 1]))

        out["rise_time_s"] = reached(0.9) - reached(0.1)
        out["overshoot_pct"] = max(0.0, 100.0 * (float(f.max()) - 1.0))
        outside = np.flatnonzero(np.abs(f - 1.0) > 0.02)
        out["settling_time_s"] = (0.0 if outside.size == 0 else math.nan if outside[-1] == f.size - 1
                                  else float(tl[outside[-1] + 1]))
    if reference.kind == "sine":  # Fourier coefficients over the last two whole periods (trapezoidal rule)
        w = reference.frequency
        window = t >= t[-1] - 2 * (2 * np.pi / w)
        s, yw = t[window] - reference.start, y[window] / reference.amplitude
        span = s[-1] - s[0]
        c_sin = 2 / span * np.trapezoid(yw * np.sin(w * s), s)
        c_cos = 2 / span * np.trapezoid(yw * np.cos(w * s), s)
        out["gain"], out["phase_lag_deg"] = float(np.hypot(c_sin, c_cos)), float(-np.degrees(np.arctan2(c_cos, c_sin)))
    return out


@pytest.mark.parametrize("scenario", ["step", "doublet", "sine", "torque", "paper"])
def test_a_row_is_its_logged_flight_recomputed_with_numpy(
    scenario: str, swept: Path, specs: dict[str, AttitudeSpec], campaign_file: Path
) -> None:
    """The attitude table (L2 norms, per-axis step metrics against the moving reference, which the loop holds over
    each step as it holds the inputs; peaks, saturated fractions, tilt) and the tracking metrics (RMS error; a
    step's rise, overshoot, settling; a sine's gain and phase lag by a Fourier projection instead of a
    least-squares fit) recomputed from the flight's log."""
    rows = _rows(swept)
    lower, upper = (b[1:] for b in load_campaign(campaign_file).vehicle.saturation.arrays())
    for controller in ("lqr", "geometric"):
        spec = specs[f"{controller}/{scenario}/00000"]
        run = fly(spec)
        ref = run.ref_table if run.ref_table is not None else np.tile(run.ref, (run.t.size, 1))
        errors = run.x.copy()  # the table's angle errors: sample k + 1 against the reference held over step k
        errors[:, :3] -= np.vstack([ref[:1, :3], ref[:-1, :3]])
        expected = attitude_metrics_from_log(SimpleNamespace(t=run.t, x=errors, u=run.u, u_cmd=run.u_cmd,
                                                             ref=np.zeros(9)), lower, upper)
        expected["max_tilt_deg"] = float(np.degrees(np.max(np.abs(run.x[:, :2]))))
        row = rows[spec.run_id]
        assert_metrics_close(row, expected, rel=1e-9)
        tracking = _tracking_from_log(spec.reference, run.t, run.x[:, :3]) if spec.reference.active else {}
        assert set(tracking) | {m for m in TRACKING_METRICS.names if math.isnan(row[m])} == set(TRACKING_METRICS.names)
        assert_metrics_close(row, {k: v for k, v in tracking.items() if k not in ("gain", "phase_lag_deg")},
                             rel=1e-9)
        if spec.reference.kind == "sine":
            assert row["gain"] == pytest.approx(tracking["gain"], rel=2e-3)
            assert row["phase_lag_deg"] == pytest.approx(tracking["phase_lag_deg"], abs=0.2)
        if scenario == "torque":  # the moment is rejected: the regulation error grows, the laws bring it back
            assert row["L2_x"] > 0.0 and row["max_tilt_deg"] < 5.0


def test_an_interrupted_sweep_resumes_to_the_uninterrupted_rows_and_summary(
    campaign_file: Path, swept: Path, specs: dict[str, AttitudeSpec], engine_env: dict[str, str], tmp_path: Path
) -> None:
    """A sweep killed mid-way leaves complete parts (here: the parts of some chunks, as the parent writes them,
    and a half-written part under its temporary name); the same command runs the rest: nothing run twice, the
    rows equal the uninterrupted sweep's, and so do its summary files, byte for byte."""
    import pickle

    from quadctl.campaign.plan import Plan
    from quadctl.campaign.resume import DoneRuns
    from quadctl.campaign.runner import fly_chunk

    campaign = load_campaign(campaign_file)
    out = tmp_path / "killed"
    chunks = list(Plan(campaign, DoneRuns(campaign), 5).chunks())
    blob = pickle.dumps(campaign)
    with ResultStore(out, make_manifest(campaign)) as store:  # parts without index lines, as a kill leaves them
        for chunk in chunks[::2]:
            store.write_table(fly_chunk(blob, chunk))
    (out / "runs" / ".part-x-00009.parquet.123.tmp").write_bytes(b"PAR1 half a file")
    done = sum(c.runs for c in chunks[::2])
    res = _sweep([str(campaign_file), "--out", str(out), "--workers", "2"], engine_env)
    assert res.returncode == 0, res.stderr
    assert f"{done} in {out} already, {RUNS - done} to run" in res.stderr
    assert not list((out / "runs").glob(".*.tmp"))
    a, b = _rows(out), _rows(swept)
    assert a.keys() == b.keys()
    for rid in a:
        assert all(_same(a[rid][k], b[rid][k]) for k in a[rid]), rid
    for name in ("summary.csv", "summary.json"):
        assert (out / name).read_bytes() == (swept / name).read_bytes(), name
    res = _sweep([str(campaign_file), "--out", str(out)], engine_env)
    assert res.returncode == 0 and f"all {RUNS} runs are in" in res.stderr, res.stderr


@pytest.mark.slow
def test_killed_and_interrupted_sweeps_resume_to_the_uninterrupted_rows(
    campaign_file: Path, engine_env: dict[str, str], tmp_path: Path
) -> None:
    """The real thing, as test_campaign's resume test: SIGKILL on one worker, SIGTERM (as Ctrl-C) on two, each
    after new parts and before the end, then the same command to the end; nothing lost or run twice, the rows
    those of the uninterrupted sweep, and of the Dask cluster's."""
    many = campaign_file.parent / "many.toml"
    many.write_text(CAMPAIGN.replace('name = "att"', 'name = "many"').replace("samples = 3", "samples = 60"))
    total = len(CONTROLLERS) * (3 * 60 + 3)
    reference = tmp_path / "reference"
    res = _sweep([str(many), "--out", str(reference), "--workers", "2"], engine_env)
    assert res.returncode == 0, res.stderr
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "quadctl.cli", "sweep", str(many), "--out", str(out), "--chunk-size", "2"]
    done = 0
    for options, sig in ((["--workers", "1"], signal.SIGKILL), (["--workers", "2"], signal.SIGTERM)):
        interrupt([*cmd, *options], engine_env, out, parts(out) + 3, sig)
        rows = _rows(out)
        assert done < len(rows) < total, "each sweep must be stopped mid-way, after new parts"
        done = len(rows)
    res = subprocess.run(cmd, env=engine_env, capture_output=True, text=True, timeout=300, check=False)
    assert res.returncode == 0 and f"{done} in {out} already, {total - done} to run" in res.stderr, res.stderr
    a, b = _rows(out), _rows(reference)
    assert a.keys() == b.keys() and all(_same(a[r][k], b[r][k]) for r in a for k in a[r])
    assert (out / "summary.csv").read_bytes() == (reference / "summary.csv").read_bytes()


@pytest.mark.slow
def test_a_dask_cluster_gives_the_local_rows(dask_cluster: str, campaign_file: Path, swept: Path,
                                             engine_env: dict[str, str], tmp_path: Path) -> None:
    out = tmp_path / "dask"
    res = _sweep([str(campaign_file), "--out", str(out), "--scheduler", dask_cluster, "--chunk-size", "8"], engine_env)
    assert res.returncode == 0 and "(2 workers)" in res.stderr, res.stderr
    a, b = _rows(out), _rows(swept)
    assert a.keys() == b.keys() and all(_same(a[r][k], b[r][k]) for r in a for k in a[r])


def test_the_store_holds_the_attitude_columns_and_the_summary_reduces_them(swept: Path) -> None:
    """The parts' columns are the attitude kind's; the manifest says the kind; summary.json's statistics of the
    default metrics (L2 norms, RMS tracking error, ...) are numpy's over the successful runs."""
    import pyarrow.parquet as pq

    manifest = json.loads((swept / "manifest.json").read_text())
    resolved = manifest["resolved"]
    assert resolved["campaign"]["kind"] == "attitude" and "trajectory" not in resolved
    assert resolved["campaign"]["metrics"] == ["L2_x", "L2_u", "rms_error", "max_tilt_deg", "saturated_fraction"]
    assert resolved["scenarios"][0]["initial_state"] == {"low": [-0.05, -0.05, 0.0, -0.5, -0.5, 0.0],
                                                        "high": [0.05, 0.05, 0.0, 0.5, 0.5, 0.0]}
    assert resolved["scenarios"][1]["reference"]["kind"] == "doublet"
    schema = pq.read_schema(next((swept / "runs").glob("part-*.parquet")))
    assert schema.names[6:] == ["param_Ix", "param_Iy", "param_Iz", *KIND_COLUMNS["attitude"]]
    assert schema.field("rms_error").metadata == {b"unit": b"rad"}
    table = read_results(swept).to_pylist()
    entries = json.loads((swept / "summary.json").read_text())["entries"]
    assert json.loads((swept / "summary.json").read_text())["units"]["L2_x"] == "rad s^0.5"
    for e in entries:
        pair = (e["scenario"], e["controller"], "ok")
        ok = [r for r in table if (r["scenario"], r["controller"], r["status"]) == pair]
        for m, stats in e["metrics"].items():
            values = np.array([r[m] for r in ok], dtype=float)
            values = values[np.isfinite(values)]
            if values.size == 0:
                assert stats["median"] is None, (e["scenario"], m)
            else:
                assert stats["median"] == pytest.approx(float(np.median(values)), rel=1e-15), (e["scenario"], m)
        if e["scenario"] in ("torque", "paper", "tumble"):  # regulation: no reference to track
            assert e["metrics"]["rms_error"]["median"] is None
    assert next(e for e in entries if (e["scenario"], e["controller"]) == ("tumble", "pid"))["failed"] == 1


def test_a_stored_attitude_run_is_not_replayed_as_a_trajectory_and_its_report_names_its_metrics(
    swept: Path, campaign_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """sweep-show and track --campaign fly track runs; they refuse an attitude campaign's in one line. The report
    page of the folder reads the attitude rows with the attitude and tracking tables' units and meanings."""
    copy = tmp_path / "copy"
    shutil.copytree(swept, copy)
    for argv in (["sweep-show", str(copy), "pid/step/0"],
                 ["track", "--campaign", str(campaign_file), "--scenario", "step", "--controller", "pid"]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "of kind 'attitude'" in err, err
    assert not (copy / "show").exists()
    assert main(["report", str(copy)]) == 0
    page = (copy / "report.html").read_text(encoding="utf-8")
    assert "(attitude flights)" in page and "rms_error [rad]" in page, page[:2000]


@pytest.mark.parametrize(("edit", "needle"), [
    ({"kind": "hover"}, "resolved.campaign.kind is not one of track, attitude"),
    ({"kind": ["attitude"]}, "resolved.campaign.kind is not one of track, attitude"),
    ({"metrics": ["velocity_rms"]}, "resolved.campaign.metrics are not all numeric columns of a campaign of kind"),
])
def test_a_manifest_edited_to_another_kind_is_refused_in_one_line(
    edit: dict[str, Any], needle: str, swept: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copy = tmp_path / "copy"
    shutil.copytree(swept, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["resolved"]["campaign"].update(edit)
    (copy / "manifest.json").write_text(json.dumps(manifest))
    assert main(["sweep-summary", str(copy)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err, err


def test_a_track_campaign_resolves_as_before_campaigns_had_kinds() -> None:
    """The manifest of a track campaign (which a resumed sweep's folder and a margins study's identity hold)
    has the keys it had before ``kind`` existed: no kind, no attitude keys, its scenarios unchanged."""
    campaign = load_campaign(Path(__file__).resolve().parents[2] / "examples" / "robustness.toml")
    resolved = make_manifest(campaign)["resolved"]
    assert list(resolved) == ["campaign", "vehicle", "gyro", "design", "trajectory", "envelope", "outer_loop",
                              "controllers", "scenarios"]
    assert list(resolved["campaign"]) == ["name", "controllers", "plugins", "samples", "seed", "preset", "vehicle",
                                          "trajectory", "duration", "dt", "transient_s", "rate_reference", "metrics"]
    assert all(list(s) == ["name", "samples", "wind", "payload", "sensor_noise", "delay", "motors", "torque",
                           "uncertainty", "event"] for s in resolved["scenarios"])


def test_the_example_is_an_attitude_campaign_of_the_paper_s_five_laws() -> None:
    example = Path(__file__).resolve().parents[2] / "examples" / "attitude_campaign.toml"
    campaign = load_campaign(example)
    assert campaign.kind == "attitude" and campaign.settings.controllers == ("pid", "lqr", "fl", "smc", "mpc")
    kinds = {s.name: (s.attitude.reference.kind if s.attitude else None, s.disturbances.torque.active)
             for s in campaign.scenarios}
    assert kinds == {"roll-step": ("step", False), "roll-doublet": ("doublet", False),
                     "roll-torque": ("constant", True)}
    assert all(u.parameter in ("Ix", "Iy", "Iz") for s in campaign.scenarios for u in s.uncertainty)
    assert len(build_attitude_specs(campaign)) == campaign.run_count == 120
