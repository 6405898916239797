"""Campaigns: bad files, sampling, the store, kill and resume, determinism locally and on Dask, summary.

Sweeps run as subprocesses (``python -m quadctl.cli sweep``), as a user runs
them; the rows come from the batched engine :mod:`quadctl.sim.batch`.
"""

from __future__ import annotations

import csv
import dataclasses
import fcntl
import hashlib
import json
import math
import os
import pickle
import random
import re
import shutil
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
from sweeps import interrupt, parts

from quadctl.campaign.config import load_campaign
from quadctl.campaign.runs import build_run_specs
from quadctl.campaign.sampling import draw_parameters, run_seed
from quadctl.campaign.storage import ResultStore, make_manifest, read_results, rows_to_table
from quadctl.campaign.summary import summarize_folder
from quadctl.cli import main
from quadctl.sim.spec import RESULT_COLUMNS

pytestmark = pytest.mark.integration

# --------------------------------------------------------------------------- campaigns of the tests
SMALL = """
[campaign]
name = "small"
controllers = ["pid", "lqr"]
samples = 5
seed = 11
duration = 3.0
dt = 0.002
metrics = ["velocity_rms", "position_error_rms", "max_tilt_deg"]

[envelope]
max_position_error = 3.0

[[scenario]]
name = "nominal"
samples = 1

[[scenario]]
name = "uncertain"
[scenario.uncertainty]
mass = { dist = "normal", sigma = 0.1, relative = true }
Ix = { dist = "uniform", low = 0.8, high = 1.2, relative = true }
thrust_coeff = { dist = "truncnormal", sigma = 0.1, low = 0.8, high = 1.2, relative = true }
arm_length = { dist = "lognormal", sigma = 0.05, relative = false }

[[scenario]]
name = "heavy"                    # up to 4 x the mass: thrust saturates, the heavier ones sink away
[scenario.uncertainty]
mass = { dist = "uniform", low = 1.0, high = 4.0, relative = true }

[[scenario]]
name = "gusty"
wind = { type = "dryden", altitude = 10.0, w20 = 5.0, mean_wind = [3.0, 0.0, 0.0] }
sensor_noise = { angles = 0.003, rates = 0.02 }
"""

SMALL_RUNS = 2 * (1 + 5 + 5 + 5)

# The campaign of the sweeps: one controller (each new worker process loads the engine's loop once per
# controller, from numba's disk cache or compiling it), many short runs: in small chunks, many parts, so
# kills land mid-way.
SWEEP = (
    SMALL.replace('name = "small"', 'name = "sweep"')
    .replace('controllers = ["pid", "lqr"]', 'controllers = ["lqr"]')
    .replace("samples = 5", "samples = 150")
)
SWEEP_RUNS = 1 + 3 * 150


def _write(folder: Path, name: str, text: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / name
    p.write_text(text)
    return p


def _sweep(args: list[str], env: dict[str, str], timeout: float = 240.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "quadctl.cli", "sweep", *args],
        check=False,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _rows(out: Path) -> dict[str, dict[str, Any]]:
    """The rows on disk by run id, without the times (the columns that are not deterministic)."""
    table = read_results(out)
    rows = {}
    for r in table.to_pylist():
        r.pop("sim_wall_time_s")
        r.pop("setup_time_s")
        rows[r["run_id"]] = r
    assert len(rows) == table.num_rows
    return rows


def _same(a: dict[str, dict[str, Any]], b: dict[str, dict[str, Any]]) -> None:
    """Bit-identical rows (NaN equal to NaN)."""
    assert a.keys() == b.keys()
    for rid in a:
        for k, v in a[rid].items():
            w = b[rid][k]
            if isinstance(v, float) and math.isnan(v):
                assert isinstance(w, float) and math.isnan(w), (rid, k, v, w)
            else:
                assert v == w, (rid, k, v, w)


def _snapshot(folder: Path) -> dict[str, tuple[int, int, str]]:
    return {
        str(p.relative_to(folder)): (
            p.stat().st_size,
            p.stat().st_mtime_ns,
            hashlib.sha256(p.read_bytes()).hexdigest(),
        )
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def small_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _write(tmp_path_factory.mktemp("small"), "small.toml", SMALL)


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _write(tmp_path_factory.mktemp("sweep"), "sweep.toml", SWEEP)


@pytest.fixture(scope="module")
def reference(
    sweep_file: Path, engine_env: dict[str, str]
) -> tuple[Path, subprocess.CompletedProcess[str], float]:
    """The sweep campaign on one local worker: its output folder, the finished process, its time (s)."""
    out = sweep_file.parent / "reference"
    t0 = time.perf_counter()
    res = _sweep([str(sweep_file), "--out", str(out), "--workers", "1"], engine_env)
    elapsed = time.perf_counter() - t0
    assert res.returncode == 0, res.stderr
    return out, res, elapsed


# --------------------------------------------------------------------------- bad campaign files
def _edit(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new, 1)


BAD_FILES = [
    (
        "unknown controller",
        ('controllers = ["pid", "lqr"]', 'controllers = ["pid", "foo"]'),
        "campaign.controllers[1]: unknown controller 'foo'",
    ),
    ("negative N", ("samples = 5", "samples = -3"), "campaign.samples: expected an integer >= 1, got -3"),
    (
        "zero N of a scenario",
        ('name = "nominal"\nsamples = 1', 'name = "nominal"\nsamples = 0'),
        "scenario 'nominal'.samples",
    ),
    (
        "invalid sigma",
        ("sigma = 0.1, relative", "sigma = -0.1, relative"),
        "scenario 'uncertain'.uncertainty.mass.sigma: expected a finite number > 0 "
        "(unit of the parameter, none if relative), got -0.1",
    ),
    (
        "low above high",
        (
            "low = 0.8, high = 1.2, relative = true }\nthrust",
            "low = 1.2, high = 0.8, relative = true }\nthrust",
        ),
        "scenario 'uncertain'.uncertainty.Ix.low = 1.2 must be below",
    ),
    (
        "uniform reaching mass 0",
        ("low = 1.0, high = 4.0", "low = -0.5, high = 4.0"),
        "scenario 'heavy'.uncertainty.mass.low",
    ),
    (
        "normal draws negative masses",
        (
            'mass = { dist = "normal", sigma = 0.1, relative = true }',
            'mass = { dist = "normal", mean = -0.5, sigma = 0.1, relative = false }',
        ),
        "scenario 'uncertain'.uncertainty.mass: sample 0 draws mass",
    ),
    (
        "truncation far from the mean",
        ("sigma = 0.1, low = 0.8, high = 1.2", "sigma = 0.01, low = 1.5, high = 1.6"),
        "scenario 'uncertain'.uncertainty.thrust_coeff: [low, high]",
    ),
    (
        "missing uniform bound",
        ("low = 0.8, high = 1.2, relative = true }\nthrust", "low = 0.8, relative = true }\nthrust"),
        "scenario 'uncertain'.uncertainty.Ix.high: missing",
    ),
    (
        "unknown distribution",
        ('dist = "lognormal"', 'dist = "gamma"'),
        "scenario 'uncertain'.uncertainty.arm_length.dist: expected one of",
    ),
    (
        "missing relative",
        ("sigma = 0.05, relative = false", "sigma = 0.05"),
        "scenario 'uncertain'.uncertainty.arm_length.relative: missing",
    ),
    (
        "unknown distribution key",
        ("sigma = 0.05, relative = false", "sigma = 0.05, relative = false, mu = 1"),
        "unknown key scenario 'uncertain'.uncertainty.arm_length.mu",
    ),
    ("unknown key in [campaign]", ("seed = 11", "seed = 11\nrepeat = 3"), "unknown key campaign.repeat"),
    (
        "unknown key in a scenario",
        ('name = "heavy"', 'name = "heavy"\nrain = 1.0'),
        "unknown key scenario 'heavy'.rain",
    ),
    (
        "unknown uncertain parameter",
        ("Ix = { dist", 'gravity = { dist = "normal", sigma = 0.1, relative = true }\nIx = { dist'),
        "unknown key scenario 'uncertain'.uncertainty.gravity",
    ),
    ("unknown table", ("[envelope]", "[outer]\nkp = 1\n[envelope]"), "unknown table [outer]"),
    ("bad wind", ("w20 = 5.0", "w20 = -5.0"), "scenario 'gusty'.wind.w20"),
    (
        "delay not a whole number of steps",
        ('name = "heavy"', 'name = "heavy"\ndelay = 0.003'),
        "scenario 'heavy'.delay",
    ),
    (
        "gains of a controller not compared",
        ("[envelope]", "[controllers.smc]\nk_d = [1.0, 1.0, 1.0]\n[envelope]"),
        "[controllers.smc]",
    ),
    ("bad gain", ("[envelope]", "[controllers.lqr]\nq = [1.0, 2.0]\n[envelope]"), "controllers.lqr.q"),
    ("mpc step", ('controllers = ["pid", "lqr"]', 'controllers = ["pid", "mpc"]'), "campaign.dt"),
    ("duplicate scenario", ('name = "heavy"', 'name = "nominal"'), "scenario[2].name: 'nominal' is used"),
    ("bad TOML", ("seed = 11", "seed = = 11"), "not valid TOML"),
]


@pytest.mark.parametrize(("case", "edit", "needle"), BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_bad_campaign_file_exit_2_one_line_nothing_written(
    case: str, edit: tuple[str, str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = SMALL.replace("dt = 0.002", "dt = 0.003") if case == "mpc step" else SMALL
    path = _write(tmp_path, "bad.toml", _edit(text, *edit))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert err.startswith((f"quadctl: error: {path}: ", f"quadctl: error: campaign file {path}: ")), err
    assert needle in err, err
    assert not out.exists()


def test_bad_file_leaves_an_existing_output_folder_untouched(
    reference: tuple[Path, Any, float], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "copy"
    shutil.copytree(reference[0], out)
    before = _snapshot(out)
    bad = _write(tmp_path, "bad.toml", _edit(SWEEP, "samples = 150", "samples = -1"))
    assert main(["sweep", str(bad), "--out", str(out)]) == 2
    assert "campaign.samples" in capsys.readouterr().err
    assert _snapshot(out) == before


def test_another_campaign_into_the_same_folder_is_refused(
    reference: tuple[Path, Any, float], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "copy"
    shutil.copytree(reference[0], out)
    before = _snapshot(out)
    other = _write(tmp_path, "sweep.toml", _edit(SWEEP, "seed = 11", "seed = 12"))
    assert main(["sweep", str(other), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "holds the results of another campaign: campaign file" in err, err
    assert _snapshot(out) == before


def test_a_foreign_folder_is_refused(
    small_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = _write(tmp_path / "mine", "notes.txt", "keep me").parent
    assert main(["sweep", str(small_file), "--out", str(out)]) == 2
    assert "not empty and holds no campaign manifest" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_a_locked_folder_is_refused(
    reference: tuple[Path, Any, float],
    sweep_file: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "copy"
    shutil.copytree(reference[0], out)
    next((out / "runs").glob("part-*.parquet")).unlink()  # unfinished: the sweep would run
    before = _snapshot(out)
    fd = os.open(out / ".lock", os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # as a sweep running into the folder holds it
        assert main(["sweep", str(sweep_file), "--out", str(out), "--workers", "1"]) == 2
    finally:
        os.close(fd)
    assert f"another sweep or tune is writing to {out}" in capsys.readouterr().err
    assert _snapshot(out) == before


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--workers", "0"], "--workers"),
        (["--chunk-size", "-2"], "--chunk-size"),
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:9"], "--workers is for local runs"),
    ],
)
def test_bad_options_exit_2(
    extra: list[str], needle: str, small_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    try:
        code = main(["sweep", str(small_file), "--out", str(tmp_path / "out"), *extra])
    except SystemExit as exc:  # argparse
        code = exc.code
    assert code == 2
    assert needle in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- sampling
def test_sampling_is_deterministic_with_common_random_numbers(small_file: Path) -> None:
    camp = load_campaign(small_file)
    specs = build_run_specs(camp)
    assert specs == build_run_specs(load_campaign(small_file))
    assert len(specs) == camp.run_count == SMALL_RUNS
    ids = [s.run_id for s in specs]
    assert len(set(ids)) == len(ids) and ids[0] == "pid/nominal/00000" and "lqr/gusty/00004" in ids
    by_draw: dict[tuple[str, int], list[Any]] = {}
    for s in specs:
        by_draw.setdefault((s.scenario, s.sample), []).append(s)
        assert s.design == camp.design  # controllers keep the nominal design
        assert s.plant == camp.design._replace(**s.sampled)
        assert 0 <= s.seed < 2**63
    for (scen, k), group in by_draw.items():
        assert [g.controller for g in group] == ["pid", "lqr"]
        assert len({(g.seed, g.plant, tuple(sorted(g.sampled.items()))) for g in group}) == 1, (scen, k)
    seeds = {(scen, k): g[0].seed for (scen, k), g in by_draw.items()}
    assert len(set(seeds.values())) == len(seeds)
    masses = [by_draw[("uncertain", k)][0].sampled["mass"] for k in range(5)]
    assert len(set(masses)) == 5
    assert set(by_draw[("uncertain", 0)][0].sampled) == {"mass", "Ix", "thrust_coeff", "arm_length"}
    assert by_draw[("nominal", 0)][0].sampled == {} and by_draw[("gusty", 0)][0].plant == camp.design


def test_draws_do_not_depend_on_other_scenarios_or_parameters(tmp_path: Path) -> None:
    base = load_campaign(_write(tmp_path, "a.toml", SMALL))
    # Drop two scenarios, reverse the rest, and make Iz uncertain in "uncertain" too.
    text = SMALL.split("[[scenario]]")
    edited = (
        text[0]
        + "[[scenario]]"
        + text[3]
        + "[[scenario]]"
        + _edit(
            text[2],
            "[scenario.uncertainty]\n",
            '[scenario.uncertainty]\nIz = { dist = "normal", sigma = 0.05, relative = true }\n',
        )
    )
    other = load_campaign(_write(tmp_path, "b.toml", edited))
    assert [s.name for s in other.scenarios] == ["heavy", "uncertain"]
    for name in ("heavy", "uncertain"):
        a = next(s for s in base.scenarios if s.name == name)
        b = next(s for s in other.scenarios if s.name == name)
        for k in range(5):
            da = draw_parameters(11, a, k, base.design)
            db = draw_parameters(11, b, k, other.design)
            assert {p: db[p] for p in da} == da
            assert run_seed(11, name, k) == run_seed(11, name, k)
    assert run_seed(11, "heavy", 0) != run_seed(12, "heavy", 0) != run_seed(11, "heavy", 1)


def test_distributions_have_their_stated_moments(tmp_path: Path) -> None:
    n = 3000
    text = f"""
[campaign]
name = "dists"
controllers = ["pid"]
samples = {n}
[[scenario]]
name = "d"
[scenario.uncertainty]
mass = {{ dist = "normal", sigma = 0.1, relative = true }}
Ix = {{ dist = "uniform", low = 0.004, high = 0.006, relative = false }}
Iz = {{ dist = "lognormal", sigma = 0.2, relative = true }}
thrust_coeff = {{ dist = "truncnormal", sigma = 0.2, low = 0.9, high = 1.5, relative = true }}
"""
    camp = load_campaign(_write(tmp_path, "d.toml", text))
    nom = camp.design
    draws = [draw_parameters(0, camp.scenarios[0], k, nom) for k in range(n)]
    mass = np.array([d["mass"] for d in draws]) / nom.mass
    ix = np.array([d["Ix"] for d in draws])
    iz = np.log(np.array([d["Iz"] for d in draws]) / nom.Iz)
    b = np.array([d["thrust_coeff"] for d in draws]) / nom.thrust_coeff
    tol = 4.0 / math.sqrt(n)  # about four standard errors, in units of the spread
    assert abs(mass.mean() - 1.0) < 0.1 * tol and abs(mass.std() - 0.1) < 0.1 * tol
    assert 0.004 <= ix.min() and ix.max() <= 0.006 and abs(ix.mean() - 0.005) < 0.001 * tol
    assert abs(np.median(iz)) < 0.2 * tol and abs(iz.std() - 0.2) < 0.2 * tol
    assert 0.9 <= b.min() and b.max() <= 1.5
    from scipy.stats import truncnorm

    exact = truncnorm((0.9 - 1.0) / 0.2, (1.5 - 1.0) / 0.2, loc=1.0, scale=0.2)
    assert abs(b.mean() - exact.mean()) < exact.std() * tol


@pytest.mark.parametrize(("a", "b"), [(-0.5, 2.5), (-1.0, 1.0), (2.0, 3.0), (-9.0, -8.0), (6.0, 30.0), (-3.0, 40.0)])
def test_truncated_normal_inverse_cdf_solves_its_equation_in_both_tails(a: float, b: float) -> None:
    """x = F^-1(u) of the standard normal restricted to [a, b] satisfies F(x) = u, checked with scipy's
    normal CDF (an independent implementation) in the form that is exact on x's side of 0: left,
    F(x) = (Phi(x) - Phi(a)) / (Phi(b) - Phi(a)); right, 1 - F(x) = (Phi(-x) - Phi(-b)) / (Phi(-a) - Phi(-b));
    and in the body it equals scipy.stats.truncnorm.ppf."""
    from scipy.special import ndtr
    from scipy.stats import truncnorm

    from quadctl.campaign.sampling import truncated_normal_ppf

    u = np.concatenate([[1e-12, 1e-6], np.linspace(0.01, 0.99, 41), [1 - 1e-6, 1 - 1e-12]])
    x = np.array([truncated_normal_ppf(float(v), a, b) for v in u])
    assert np.all((a <= x) & (x <= b)) and np.all(np.diff(x) > 0)
    assert truncated_normal_ppf(0.0, a, b) == pytest.approx(a, abs=1e-6 * (b - a))
    lower = (ndtr(x) - ndtr(a)) / (ndtr(b) - ndtr(a))  # exact left of 0
    upper = (ndtr(-x) - ndtr(-b)) / (ndtr(-a) - ndtr(-b))  # exact right of 0
    use_upper = x > 0
    np.testing.assert_allclose(lower[~use_upper], u[~use_upper], rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(upper[use_upper], 1 - u[use_upper], rtol=1e-9, atol=1e-14)
    body = (0.01 <= u) & (u <= 0.99)
    np.testing.assert_allclose(x[body], truncnorm.ppf(u[body], a, b), rtol=1e-9, atol=1e-12)


# --------------------------------------------------------------------------- the result store
def test_rows_that_break_the_engine_contract_are_rejected(small_file: Path) -> None:
    camp = load_campaign(small_file)
    specs = build_run_specs(camp)[:2]
    schema = ResultStore("unused", make_manifest(camp)).schema

    def row(spec: Any) -> dict[str, Any]:
        r = {
            "run_id": spec.run_id,
            "campaign": spec.campaign,
            "controller": spec.controller,
            "scenario": spec.scenario,
            "sample": spec.sample,
            "seed": spec.seed,
        }
        r.update({f"param_{k}": v for k, v in spec.sampled.items()})
        r.update({c: 0.0 for c in RESULT_COLUMNS}, status="ok", cause="", reason="")
        return r

    good = [row(s) for s in specs]
    assert rows_to_table(good, specs, schema).num_rows == 2
    for broken, needle in [
        ([good[0]], "1 rows for 2 runs"),
        ([good[0], good[0]], "twice"),
        ([good[0], {**good[1], "seed": 1}], "seed"),
        ([good[0], {k: v for k, v in good[1].items() if k != "t_end"}], "missing keys ['t_end']"),
        ([good[0], {**good[1], "bogus": 1.0}], "unexpected keys ['bogus']"),
        ([good[0], {**good[1], "status": "diverged"}], "status"),
    ]:
        with pytest.raises(ValueError, match=re.escape(needle)):
            rows_to_table(broken, specs, schema)


def test_a_chunk_table_that_breaks_the_engine_contract_is_rejected(small_file: Path) -> None:
    """A chunk's table (what a worker sends back) is checked on arrays before it becomes a part."""
    import pyarrow as pa

    from quadctl.campaign.chunk import rows_table
    from quadctl.campaign.storage import chunk_to_part

    camp = load_campaign(small_file)
    every = build_run_specs(camp)
    specs = [every[0], next(s for s in every if s.sampled)]  # a run that samples nothing, one that does
    assert not specs[0].sampled
    sampled = next(iter(specs[1].sampled))
    schema = ResultStore("unused", make_manifest(camp)).schema
    rows = [{**{n: getattr(s, n) for n in ("run_id", "campaign", "controller", "scenario", "sample", "seed")},
             **{f"param_{k}": v for k, v in s.sampled.items()}, **{c: 0.0 for c in RESULT_COLUMNS},
             "status": "ok", "cause": "", "reason": ""} for s in specs]
    good = rows_table(rows, specs)
    part = chunk_to_part(good, specs, schema)
    assert part.schema == schema and part.to_pylist() == rows_to_table(rows, specs, schema).to_pylist()

    def replaced(name: str, values: list[Any]) -> pa.Table:
        i = good.schema.get_field_index(name)
        return good.set_column(i, good.schema.field(i), pa.array(values, good.schema.field(i).type))

    for broken, needle in [
        (good.slice(0, 1), "1 rows for 2 runs"),
        (replaced("run_id", [specs[0].run_id] * 2), "run_id"),
        (replaced("seed", [specs[0].seed, 1]), "seed"),
        (good.drop_columns(["t_end"]), "missing columns ['t_end']"),
        (good.append_column("bogus", pa.array([1.0, 2.0])), "unexpected columns ['bogus']"),
        (replaced("status", ["ok", "diverged"]), "status"),
        (replaced(f"param_{sampled}", [None, None]), f"param_{sampled} is missing"),
        (replaced(f"param_{sampled}", [1.0, 1.0]), f"param_{sampled} is unexpected"),
    ]:
        with pytest.raises(ValueError, match=re.escape(needle)):
            chunk_to_part(broken, specs, schema)
    with pytest.raises(ValueError, match=re.escape("missing keys ['t_end']")):
        rows_table([rows[0], {k: v for k, v in rows[1].items() if k != "t_end"}], specs)


# --------------------------------------------------------------------------- sweeps
def test_sweep_writes_one_row_per_run_with_failures_recorded(reference: tuple[Path, Any, float]) -> None:
    out, res, elapsed = reference
    rows = _rows(out)
    assert len(rows) == SWEEP_RUNS
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["runs"] == SWEEP_RUNS and manifest["campaign"] == "sweep"
    assert manifest["param_columns"] == ["mass", "thrust_coeff", "Ix", "arm_length"]
    schema = pq.read_schema(next((out / "runs").glob("part-*.parquet")))
    assert schema.names[:6] == ["run_id", "campaign", "controller", "scenario", "sample", "seed"]
    assert schema.names[6:10] == ["param_mass", "param_thrust_coeff", "param_Ix", "param_arm_length"]
    assert schema.names[10:] == list(RESULT_COLUMNS)
    failed = [r for r in rows.values() if r["status"] == "failed"]
    ok = [r for r in rows.values() if r["status"] == "ok"]
    assert failed and ok, "the heavy scenario must have both failed and successful runs"
    assert all(r["scenario"] == "heavy" and r["reason"] and r["t_end"] < 3.0 for r in failed)
    assert all(r["reason"] == "" and r["t_end"] == pytest.approx(3.0) for r in ok)
    heavy = [r for r in rows.values() if r["scenario"] == "heavy"]
    assert all(r["param_mass"] is not None for r in heavy)
    assert all(r["param_mass"] is None for r in rows.values() if r["scenario"] == "nominal")
    assert f"{SWEEP_RUNS}/{SWEEP_RUNS} runs (100 %)" in res.stderr
    for word in ("runs/s", "steps/s", "ETA", "failed"):
        assert word in res.stderr
    print(f"sweep campaign, {SWEEP_RUNS} runs on 1 worker: {elapsed:.1f} s")


def test_rerun_of_a_finished_sweep_runs_nothing(
    reference: tuple[Path, Any, float], sweep_file: Path, engine_env: dict[str, str], tmp_path: Path
) -> None:
    out = tmp_path / "copy"
    shutil.copytree(reference[0], out)
    parts = sorted(p.name for p in (out / "runs").iterdir())
    res = _sweep([str(sweep_file), "--out", str(out)], engine_env)
    assert res.returncode == 0, res.stderr
    assert f"all {SWEEP_RUNS} runs are in" in res.stderr
    assert sorted(p.name for p in (out / "runs").iterdir()) == parts
    assert not (out / "summary.png").exists()
    assert main(["sweep", str(sweep_file), "--out", str(out), "--figure"]) == 0  # nothing to run: no workers
    assert (out / "summary.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    os.utime(out / "summary.png", (0, 0))
    assert main(["sweep", str(sweep_file), "--out", str(out)]) == 0  # a figure there is kept current
    assert (out / "summary.png").stat().st_mtime > 0


@pytest.mark.slow
def test_killed_and_interrupted_sweeps_resume_to_the_uninterrupted_rows(
    reference: tuple[Path, Any, float], sweep_file: Path, tmp_path: Path, engine_env: dict[str, str]
) -> None:
    """Crash safety, several times over one folder: SIGKILL mid-way (one worker), a half-written part
    left beside the others as a kill inside a write leaves it; SIGTERM (as Ctrl-C) on two workers in
    other chunks: exit 130, the finished parts stay; SIGKILL at a random moment (seeded); then the same
    command to the end. Nothing is lost or run twice, the rows equal the uninterrupted sweep's, and so do
    its summary files, byte for byte."""
    out = tmp_path / "crashed"
    cmd = [sys.executable, "-m", "quadctl.cli", "sweep", str(sweep_file), "--out", str(out)]
    rng = random.Random(20261215)
    t0 = time.perf_counter()
    done = 0
    stages = [(["--workers", "1", "--chunk-size", "4"], signal.SIGKILL, 0.0),
              (["--workers", "2", "--chunk-size", "24"], signal.SIGTERM, 0.0),
              (["--workers", "1", "--chunk-size", "8"], signal.SIGKILL, rng.uniform(0.0, 0.5))]
    for options, sig, delay in stages:
        interrupt([*cmd, *options], engine_env, out, parts(out) + 2, sig, delay)
        rows = _rows(out)  # read_results refuses a run id that is in two parts
        assert done < len(rows) < SWEEP_RUNS, "each sweep must be stopped mid-way, after new parts"
        done = len(rows)
        if sig == signal.SIGKILL and delay == 0.0:
            (out / "runs" / ".part-x-00001.parquet.999.tmp").write_bytes(b"PAR1 half a file")
    res = subprocess.run(cmd, env=engine_env, capture_output=True, text=True, timeout=300, check=False)
    assert res.returncode == 0, res.stderr
    assert f"{done} in {out} already, {SWEEP_RUNS - done} to run" in res.stderr
    assert not list((out / "runs").glob(".*.tmp"))
    _same(_rows(out), _rows(reference[0]))
    for name in ("summary.csv", "summary.json"):  # rows sorted before reducing: the same bytes, whatever the parts
        assert (out / name).read_bytes() == (reference[0] / name).read_bytes(), name
    text = [(f / "summary.txt").read_text(encoding="utf-8").replace(str(f), "OUT") for f in (out, reference[0])]
    assert text[0] == text[1]
    print(f"{SWEEP_RUNS} runs, killed twice and interrupted once, then resumed: {time.perf_counter() - t0:.1f} s")


# --------------------------------------------------------------------------- how local workers start
#: A sweep started from Python that says how its local workers were started (fork or spawn); with
#: "thread", another thread is alive when they start, as in an application or a notebook.
_SPY = """
import sys, threading
import quadctl.parallel as parallel
from quadctl.cli import main

start = parallel.LocalPool._start
def spy(self):
    pool = start(self)
    print("start method:", self.start_method, file=sys.stderr)
    return pool
parallel.LocalPool._start = spy
if sys.argv[1] == "thread":
    threading.Thread(target=threading.Event().wait, daemon=True).start()
sys.exit(main(["sweep", *sys.argv[2:]]))
"""


@pytest.mark.slow  # a study of seconds (start methods, a timeout, a new compile): run with -m slow
def test_forked_and_spawned_workers_give_the_same_rows(
    small_file: Path, tmp_path: Path, engine_env: dict[str, str]
) -> None:
    """On Linux a sweep forks its workers from a process with no other thread (they inherit the loaded
    loops), and spawns them when another thread is alive; the rows are the same bit for bit, and equal
    those of the engine in this process."""
    outs = {}
    for how, expected in (("alone", "fork" if sys.platform == "linux" else "spawn"), ("thread", "spawn")):
        outs[how] = tmp_path / how
        res = subprocess.run([sys.executable, "-c", _SPY, how, str(small_file), "--out", str(outs[how]),
                              "--workers", "1", "--chunk-size", "3"],
                             env=engine_env, capture_output=True, text=True, timeout=240, check=False)
        assert res.returncode == 0, res.stderr
        assert f"start method: {expected}" in res.stderr
    _same(_rows(outs["alone"]), _rows(outs["thread"]))
    from quadctl.sim.batch import simulate_batch

    stored = _rows(outs["alone"])
    here = {r["run_id"]: r for r in simulate_batch(build_run_specs(load_campaign(small_file)))}
    for rid, r in here.items():  # a stored row also has the parameter columns of the other scenarios (null)
        r.pop("sim_wall_time_s")
        r.pop("setup_time_s")
        stored[rid] = {k: stored[rid][k] for k in r}
    _same(stored, here)


# --------------------------------------------------------------------------- Dask
@pytest.mark.slow
def test_dask_cluster_gives_the_local_results(
    dask_cluster: str, reference: tuple[Path, Any, float], sweep_file: Path, engine_env: dict[str, str]
) -> None:
    out = sweep_file.parent / "dask"
    args = [str(sweep_file), "--out", str(out), "--scheduler", dask_cluster, "--chunk-size", "8"]
    t0 = time.perf_counter()
    res = _sweep(args, engine_env)
    assert res.returncode == 0, res.stderr
    assert "(2 workers)" in res.stderr
    _same(_rows(reference[0]), _rows(out))
    elapsed = time.perf_counter() - t0
    # Resumed on the cluster: lose three parts, rerun.
    lost = sorted((out / "runs").glob("part-*.parquet"))[::5][:3]
    missing = sum(pq.read_metadata(p).num_rows for p in lost)
    for p in lost:
        p.unlink()
    res = _sweep(args, engine_env)
    assert res.returncode == 0, res.stderr
    assert f"{SWEEP_RUNS - missing} in {out} already, {missing} to run" in res.stderr
    _same(_rows(reference[0]), _rows(out))
    resumed = time.perf_counter() - t0 - elapsed
    print(f"sweep campaign on the Dask cluster: {elapsed:.1f} s, resumed there: {resumed:.1f} s")


@pytest.mark.slow  # a study of seconds (start methods, a timeout, a new compile): run with -m slow
def test_unreachable_scheduler_exit_2_nothing_written(
    sweep_file: Path, engine_env: dict[str, str], tmp_path: Path
) -> None:
    env = {**engine_env, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "2s"}  # dask's connect timeout
    res = _sweep([str(sweep_file), "--out", str(tmp_path / "out"), "--scheduler", "tcp://127.0.0.1:9"], env)
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and "cannot connect to the Dask scheduler" in res.stderr
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- summary
def _check_summary(out: Path, scenarios: list[str], controllers: list[str], metrics: list[str]) -> None:
    """summary.json and summary.csv against a computation of their own from the Parquet rows."""
    rows = [
        r for part in sorted((out / "runs").glob("part-*.parquet")) for r in pq.read_table(part).to_pylist()
    ]
    summary = json.loads((out / "summary.json").read_text())
    entries = {(e["scenario"], e["controller"]): e for e in summary["entries"]}
    assert list(entries) == [(s, c) for s in scenarios for c in controllers]
    with (out / "summary.csv").open(newline="") as fh:
        table = {(r["scenario"], r["controller"]): r for r in csv.DictReader(fh)}
    for (scen, ctrl), e in entries.items():
        mine = [r for r in rows if r["scenario"] == scen and r["controller"] == ctrl]
        ok = [r for r in mine if r["status"] == "ok"]
        assert e["runs"] == len(mine) == int(table[(scen, ctrl)]["runs"])
        assert e["failed"] == len(mine) - len(ok)
        assert e["failure_rate"] == ((len(mine) - len(ok)) / len(mine) if mine else None)
        for m in metrics:
            v = [r[m] for r in ok if math.isfinite(r[m])]
            got = e["metrics"][m]
            if not v:
                assert got == {"mean": None, "median": None, "p95": None}
                assert table[(scen, ctrl)][f"{m}_p95"] == ""
                continue
            p95 = statistics.quantiles(v, n=20, method="inclusive")[18] if len(v) > 1 else v[0]
            assert got["mean"] == pytest.approx(statistics.fmean(v), rel=1e-12)
            assert got["median"] == pytest.approx(statistics.median(v), rel=1e-12)
            assert got["p95"] == pytest.approx(p95, rel=1e-12)
            assert float(table[(scen, ctrl)][f"{m}_p95"]) == got["p95"]


def test_summary_of_a_sweep_equals_an_independent_computation(reference: tuple[Path, Any, float]) -> None:
    out, res, _ = reference
    _check_summary(
        out,
        ["nominal", "uncertain", "heavy", "gusty"],
        ["lqr"],
        ["velocity_rms", "position_error_rms", "max_tilt_deg"],
    )
    assert "velocity_rms [m/s], over the successful runs" in (out / "summary.txt").read_text()
    assert not (out / "summary.png").exists() and "draws summary.png" in res.stdout  # drawn when asked for


def test_the_sweep_ends_with_a_short_table_per_controller(reference: tuple[Path, Any, float]) -> None:
    """One line per controller: runs, failure rate, median and p95 of the first three metrics over every
    scenario's successful runs (computed here with the statistics module), then where the full tables are."""
    out, res, _ = reference
    lines = res.stdout.strip().splitlines()
    assert len(lines) <= 8, res.stdout
    rows = [r for r in read_results(out).to_pylist() if r["controller"] == "lqr"]
    ok = [r for r in rows if r["status"] == "ok"]
    line = next(x for x in lines if x.startswith("lqr "))
    cells = line.split()
    assert cells[1] == str(len(rows)) and float(cells[2]) == pytest.approx(100 * (len(rows) - len(ok)) / len(rows),
                                                                         abs=0.05)
    for i, m in enumerate(["velocity_rms", "position_error_rms", "max_tilt_deg"]):
        v = sorted(r[m] for r in ok if math.isfinite(r[m]))
        p95 = statistics.quantiles(v, n=20, method="inclusive")[18]
        assert float(cells[4 + 2 * i]) == pytest.approx(statistics.median(v), rel=1e-3)
        assert float(cells[5 + 2 * i]) == pytest.approx(p95, rel=1e-3)
    assert "summary.txt" in lines[-1]


def test_summary_handles_failures_missing_values_and_missing_runs(small_file: Path, tmp_path: Path) -> None:
    camp = load_campaign(small_file)
    specs = build_run_specs(camp)
    rng = np.random.default_rng(5)
    rows = []
    for spec in specs:
        if spec.run_id in ("pid/uncertain/00003", "lqr/gusty/00000"):
            continue  # not run yet: the summary says so
        r = {
            "run_id": spec.run_id,
            "campaign": spec.campaign,
            "controller": spec.controller,
            "scenario": spec.scenario,
            "sample": spec.sample,
            "seed": spec.seed,
        }
        r.update({f"param_{k}": v for k, v in spec.sampled.items()})
        r.update({c: float(rng.lognormal()) for c in RESULT_COLUMNS}, status="ok", cause="", reason="")
        if spec.scenario == "heavy" and (spec.controller == "lqr" or spec.sample % 2):
            r.update(status="failed", reason="diverged at t = 1 s")  # every lqr run fails
        if spec.scenario == "gusty" and spec.sample == 1:
            r["velocity_rms"] = math.nan  # left out of the statistics
        rows.append(r)
    out = tmp_path / "synthetic"
    with ResultStore(out, make_manifest(camp)) as store:
        by_id = {s.run_id: s for s in specs}
        for part in (rows[:13], rows[13:]):
            store.write_part(part, [by_id[r["run_id"]] for r in part])
    text, files = summarize_folder(out)
    assert {f.name for f in files} == {"summary.txt", "summary.csv", "summary.json", "summary.png"}
    assert f"{len(rows)} of {SMALL_RUNS} runs" in text and "incomplete" in text
    _check_summary(
        out,
        ["nominal", "uncertain", "heavy", "gusty"],
        ["pid", "lqr"],
        ["velocity_rms", "position_error_rms", "max_tilt_deg"],
    )
    heavy_lqr = next(
        e
        for e in json.loads((out / "summary.json").read_text())["entries"]
        if e["scenario"] == "heavy" and e["controller"] == "lqr"
    )
    assert heavy_lqr["failure_rate"] == 1.0 and heavy_lqr["metrics"]["velocity_rms"]["mean"] is None


def test_sweep_summary_command(
    reference: tuple[Path, Any, float], capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "copy"
    shutil.copytree(reference[0], out)
    for f in out.glob("summary.*"):
        f.unlink()
    assert main(["sweep-summary", str(out)]) == 0
    assert capsys.readouterr().out.strip() == (reference[0] / "summary.txt").read_text().strip().replace(
        str(reference[0]), str(out)
    )
    assert main(["sweep-summary", str(tmp_path)]) == 2
    assert "no campaign manifest" in capsys.readouterr().err


def test_a_csv_trajectory_travels_with_the_runs(tmp_path: Path) -> None:
    # A campaign's CSV trajectory is read once; the runs carry it, so a worker needs no access to the file.
    from quadctl.sim.batch import simulate_batch  # noqa: PLC0415 (the real engine, not the stand-in)

    t = np.arange(0.0, 3.01, 0.01)
    table = np.column_stack([t, 0.5 * np.sin(t), 0.3 * np.ones_like(t), -0.2 * np.ones_like(t)])
    csv_path = tmp_path / "path.csv"
    np.savetxt(csv_path, table, delimiter=",", header="t,vx,vy,vz", comments="")
    text = SMALL.replace('duration = 3.0', 'duration = 3.0\ntrajectory = "path.csv"')
    camp = load_campaign(_write(tmp_path, "csv.toml", text))
    specs = [s for s in build_run_specs(camp) if s.scenario in ("nominal", "gusty")][:3]
    by_path = simulate_batch([dataclasses.replace(s, trajectory=str(csv_path)) for s in specs])
    csv_path.unlink()
    shipped = simulate_batch(pickle.loads(pickle.dumps(specs)))  # as a worker receives them
    assert not isinstance(specs[0].trajectory, str)
    for a, b in zip(by_path, shipped, strict=True):
        for timing in ("sim_wall_time_s", "setup_time_s"):
            a.pop(timing), b.pop(timing)
        assert a.keys() == b.keys() and a["status"] == "ok"
        assert all(a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in a)  # NaN: an undefined metric


def test_example_campaign_is_valid() -> None:
    example = Path(__file__).resolve().parents[2] / "examples" / "robustness.toml"
    camp = load_campaign(example)
    assert camp.settings.controllers == ("pid", "lqr", "fl", "smc", "mpc")
    assert {s.name for s in camp.scenarios} >= {"nominal", "wind", "gust", "payload", "uncertain", "noise"}
    specs = build_run_specs(camp)
    assert len(specs) == camp.run_count
    wind = next(s for s in camp.scenarios if s.name == "wind").disturbances.wind
    assert wind.mean_wind == (3.0, 0.0, 0.0)


def test_summary_plots_a_metric_spanning_decades_on_a_log_axis() -> None:
    from quadctl.figures.campaigns import LOG_SCALE_SPAN, wants_log_scale  # noqa: PLC0415

    assert wants_log_scale(np.array([0.16, 0.3, 10.2, np.nan]))  # fast inner loops and the slow PID
    assert not wants_log_scale(np.array([0.09, 0.2]))  # within one decade: linear
    assert not wants_log_scale(np.array([0.0, 0.13, 0.79]))  # a zero cannot go on a log axis
    assert not wants_log_scale(np.array([np.nan]))
    assert wants_log_scale(np.array([1.0, 1.01 * LOG_SCALE_SPAN])) and not wants_log_scale(
        np.array([1.0, 0.99 * LOG_SCALE_SPAN])
    )
