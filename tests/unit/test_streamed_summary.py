"""The streamed summary of a large sweep against the in-memory one and against independent computations.

Order statistics are searched in passes over the parts (quadctl.campaign.exact_stats); here the bins,
the gathering limit and the extremes kept are made tiny, so that every search takes several counting
passes and the whiskers a pass of their own. Then, on a folder of several scenarios and controllers,
failed runs, NaNs, nulls, infinities, ties, far outliers, an empty pair and parts of uneven sizes:

* counts and failures equal the in-memory summary's; medians and 95th percentiles equal NumPy's to the
  last bit (compared as bit patterns); the mean equals the exactly rounded mean of the values (Fraction
  arithmetic), and NumPy's pairwise mean to a few ulps;
* each box's quartiles, whiskers and outliers equal matplotlib's ``cbook.boxplot_stats``;
* the overview's text equals the in-memory overview's, character for character;
* a run in two parts is refused, naming it; parts changed between passes are refused.
"""

from __future__ import annotations

import json
from fractions import Fraction
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from matplotlib import cbook

from quadctl.campaign import exact_stats
from quadctl.campaign.config import load_campaign
from quadctl.campaign.overview import HEADLINE_METRICS, folder_overview, overview
from quadctl.campaign.storage import ResultStore, StorageError, make_manifest, read_results
from quadctl.campaign.streamed_summary import folder_stats
from quadctl.campaign.summary import summarize

CAMPAIGN = """
[campaign]
name = "streamed"
controllers = ["pid", "lqr", "smc"]
samples = {samples}
seed = 3
duration = 0.01
dt = 0.002
transient_s = 0.0

[[scenario]]
name = "nominal"

[[scenario]]
name = "wind"
samples = {wind}
"""


@pytest.fixture
def tiny_passes(monkeypatch: pytest.MonkeyPatch) -> None:
    """Searches of several passes, whiskers found by a pass: few bins, a small gathering limit, few extremes."""
    monkeypatch.setattr(exact_stats, "BINS", 4)
    monkeypatch.setattr(exact_stats, "GATHER_LIMIT", 16)
    monkeypatch.setattr(exact_stats, "GATHER_BUDGET", 64)
    monkeypatch.setattr(exact_stats, "EXTREMES", 3)


def _metric_values(rng: np.random.Generator, name: str, n: int) -> np.ndarray:
    kind = hash(name) % 4
    if kind == 0:
        v = rng.normal(0.41, 0.003, n)
    elif kind == 1:
        v = rng.lognormal(size=n)
        v[rng.random(n) < 0.05] *= 1e3  # far outliers, more than the extremes kept
    elif kind == 2:
        v = np.round(rng.normal(0.0, 2.0, n))  # ties, zeros of both signs
        v[v == 0] = -0.0
    else:
        v = rng.standard_cauchy(n)
    v[rng.random(n) < 0.02] = np.nan
    v[rng.random(n) < 0.01] = np.inf
    return v


def _folder(tmp_path: Path, samples: int = 150, wind: int = 90, seed: int = 0) -> Path:
    path = tmp_path / "streamed.toml"
    path.write_text(CAMPAIGN.format(samples=samples, wind=wind))
    campaign = load_campaign(path)
    out = tmp_path / "out"
    rng = np.random.default_rng(seed)
    with ResultStore(out, make_manifest(campaign)) as store:
        schema = store.schema
        keys = [(c, s.name, k) for c in campaign.settings.controllers for s in campaign.scenarios
                for k in range(s.samples) if not (c == "smc" and s.name == "wind")]  # one pair without runs
        keys = [keys[i] for i in rng.permutation(len(keys))]
        n = len(keys)
        cols = {f.name: pa.nulls(n, f.type) for f in schema}
        cols.update(run_id=pa.array([f"{c}/{s}/{k:05d}" for c, s, k in keys]), campaign=pa.array(["streamed"] * n),
                    controller=pa.array([c for c, _, _ in keys]), scenario=pa.array([s for _, s, _ in keys]),
                    sample=pa.array([k for _, _, k in keys], pa.int64()), seed=pa.array([0] * n, pa.int64()),
                    status=pa.array(np.where(rng.random(n) < 0.1, "failed", "ok")),
                    cause=pa.array([""] * n), reason=pa.array([""] * n))
        for m in campaign.settings.metrics:
            v = _metric_values(rng, m, n)
            cols[m] = pa.array(v, mask=rng.random(n) < 0.02)  # nulls besides the NaNs
        table = pa.table([cols[f.name] for f in schema], schema=schema)
        a = 0
        while a < n:  # parts of uneven sizes
            b = min(n, a + int(rng.integers(1, 60)))
            store.write_table(table.slice(a, b - a))
            a = b
    return out


def _bits(x: float | None) -> int | None:
    return None if x is None else int(np.float64(x).view(np.uint64))


def test_the_streamed_numbers_equal_the_in_memory_and_independent_ones(tmp_path: Path, tiny_passes: None) -> None:
    out = _folder(tmp_path)
    table = read_results(out)
    campaign = load_campaign(tmp_path / "streamed.toml")
    controllers, scenarios = list(campaign.settings.controllers), [s.name for s in campaign.scenarios]
    metrics = list(campaign.settings.metrics)
    stats = folder_stats(out, box=True, headline=metrics[:HEADLINE_METRICS])
    assert stats.rows == table.num_rows
    assert stats.passes >= 4  # the tiny limits: several counting passes and a whisker pass
    for e in summarize(table, controllers, scenarios, metrics):
        pair = stats.pairs[e["scenario"], e["controller"]]
        assert (pair.runs, pair.failed) == (e["runs"], e["failed"])
        sel = ((table.column("scenario").to_numpy(zero_copy_only=False) == e["scenario"])
               & (table.column("controller").to_numpy(zero_copy_only=False) == e["controller"])
               & (table.column("status").to_numpy(zero_copy_only=False) == "ok"))
        for m in metrics:
            v = table.column(m).to_numpy(zero_copy_only=False).astype(float)[sel]
            v = v[np.isfinite(v)]
            st = pair.metrics[m]
            assert st.count == v.size
            assert _bits(st.median) == _bits(e["metrics"][m]["median"])
            assert _bits(st.p95) == _bits(e["metrics"][m]["p95"])
            if not v.size:
                assert st.mean is None
                continue
            exact = float(sum((Fraction(x) for x in v), Fraction(0)) / v.size)
            assert st.mean == exact
            assert st.mean == pytest.approx(e["metrics"][m]["mean"], rel=1e-14, abs=1e-300)
            ref, box = cbook.boxplot_stats(v, whis=1.5)[0], st.box
            assert box is not None and box.count == v.size
            assert _bits(box.q1) == _bits(ref["q1"]) and _bits(box.q3) == _bits(ref["q3"])
            assert _bits(box.median) == _bits(ref["med"])
            assert (box.low, box.high) == (ref["whislo"], ref["whishi"])
            fliers = np.sort(ref["fliers"])
            assert box.outliers == fliers.size
            k = exact_stats.EXTREMES
            low_side, high_side = fliers[fliers < box.low], fliers[fliers > box.high]
            assert np.array_equal(box.fliers, np.concatenate((low_side[:k], high_side[-k:] if k else [])))


def test_the_streamed_overview_is_the_in_memory_one(tmp_path: Path, tiny_passes: None) -> None:
    out = _folder(tmp_path, seed=1)
    campaign = load_campaign(tmp_path / "streamed.toml")
    metrics = list(campaign.settings.metrics)[:HEADLINE_METRICS]
    table = read_results(out)
    stats = folder_stats(out, headline=metrics)
    assert folder_overview(out, stats) == folder_overview(out, table)
    assert overview(table, list(campaign.settings.controllers), metrics) in folder_overview(out, stats)


def test_a_run_in_two_parts_is_refused_naming_it(tmp_path: Path) -> None:
    out = _folder(tmp_path, samples=20, wind=10)
    parts = sorted((out / "runs").glob("part-*.parquet"))
    first = pq.read_table(parts[-1]).slice(0, 1)
    pq.write_table(first, out / "runs" / "part-zz-copy.parquet")
    name = first.column("run_id")[0].as_py()
    with pytest.raises(StorageError, match=f"run {name} is in two parts"):
        folder_stats(out)


def test_parts_changed_between_passes_are_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = _folder(tmp_path, samples=40, wind=10)
    from quadctl.campaign import streamed_summary

    real = streamed_summary._Folder.read
    calls = {"n": 0}

    def read(self: streamed_summary._Folder, columns: list[str]):  # type: ignore[no-untyped-def]
        calls["n"] += 1
        for i, (t, codes) in enumerate(real(self, columns)):
            if calls["n"] > 1 and i == 0:
                continue  # a part gone between the counting pass and the search
            yield t, codes

    monkeypatch.setattr(streamed_summary._Folder, "read", read)
    with pytest.raises(StorageError, match="changed"):
        folder_stats(out)


def test_a_large_campaign_s_summary_files_are_the_in_memory_ones(tmp_path: Path, tiny_passes: None,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """summarize_folder streamed (the campaign made "large") writes the text and the CSV's counts, medians and
    95th percentiles of the in-memory summary, and draws the figure from the boxes' statistics."""
    import csv

    from quadctl.campaign import streamed_summary
    from quadctl.campaign.summary import summarize_folder, summary_rows
    from quadctl.figure_style import FigureFiles

    out = _folder(tmp_path, seed=2)
    text, _ = summarize_folder(out, None)
    memory = list(csv.DictReader((out / "summary.csv").open()))
    monkeypatch.setattr(streamed_summary, "IN_MEMORY_ROWS", 10)
    assert isinstance(summary_rows(out), streamed_summary.FolderStats)
    streamed_text, paths = summarize_folder(out, FigureFiles(format="svg"))
    assert streamed_text == text
    rows = list(csv.DictReader((out / "summary.csv").open()))
    for a, b in zip(memory, rows, strict=True):
        for key in a:
            if not key.endswith("_mean"):
                assert a[key] == b[key], key
    assert paths[-1].name == "summary.svg" and paths[-1].stat().st_size > 10_000


def test_a_report_of_a_large_campaign_is_refused_before_anything_runs(tmp_path: Path,
                                                                      capsys: pytest.CaptureFixture[str]) -> None:
    """A report page holds every run: `sweep --report` of a campaign summarised streamed is refused at once (one
    line, exit 2, no folder), and `quadctl report` of such a folder likewise."""
    from quadctl.cli import main

    (tmp_path / "big.toml").write_text(CAMPAIGN.format(samples=60_000, wind=60_000))
    out = tmp_path / "big"
    assert main(["sweep", str(tmp_path / "big.toml"), "--out", str(out), "--report"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a campaign of 360000 runs is too large for a report page" in err[0]
    assert not out.exists()
    small = _folder(tmp_path, samples=20, wind=10)
    manifest = json.loads((small / "manifest.json").read_text())
    manifest["runs"] = 200_000  # as a large campaign's folder would say
    (small / "manifest.json").write_text(json.dumps(manifest))
    assert main(["report", str(small)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "too large for a report page" in err[0] and not (small / "report.html").exists()
