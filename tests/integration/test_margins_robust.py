"""quadctl margins under stress and in its other outputs: SIGKILLed at random moments and resumed to the same
margins, no batch lost or logged twice; on a real Dask cluster to the same margins; the summary figure across
axes; the report page (``quadctl report``, ``--report``).

The studies are small (flights of 2 s at dt = 5 ms from hover, a CSV trajectory that stands still): the
kill test's flies for about 4 s in one process once the engine's loops are compiled, and is killed four
times, each time at a random moment within 0.8 s of its process's first new batch.
"""

from __future__ import annotations

import io
import json
import math
import random
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from processes import start, stop_group

from quadctl.cli import main
from quadctl.margins.config import load_margins
from quadctl.margins.runner import LOG_NAME, run_margins

pytestmark = pytest.mark.integration

HOVER = "t,vx,vy,vz\n0,0,0,0\n100,0,0,0\n"

#: Two controllers on two torque axes at p = 0.9: 888 flights in 74 batches, about 4 s in one process (a batch
#: every 50 ms).
STUDY = """[margins]
name = "robust"
controllers = ["lqr", "smc"]
trajectory = "hover.csv"
duration = 2.0
dt = 0.005
seed = 2
p = 0.9
samples = 12
max_samples = 96

[envelope]
max_tilt_deg = 30.0

[base]
uncertainty.Ix = { dist = "uniform", low = 0.8, high = 1.2, relative = true }
uncertainty.Iy = { dist = "uniform", low = 0.8, high = 1.2, relative = true }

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

#: SIGKILLs of the kill test, the seed of their moments, and the most batches a process logs before its kill.
KILLS = 4
KILL_SEED = 24
KILL_WITHIN_BATCHES = 12


@pytest.fixture(autouse=True)
def _one_thread(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("QUADCTL_THREADS", "1")  # the machine is shared: one engine thread


def _study(tmp_path: Path, text: str = STUDY) -> Path:
    (tmp_path / "hover.csv").write_text(HOVER, encoding="utf-8")
    path = tmp_path / "m.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _timeless(value: object) -> object:
    """``value`` without wall times (none is written into results.json; were one added, it would differ)."""
    if isinstance(value, dict):
        return {k: _timeless(v) for k, v in value.items() if "wall" not in k}
    if isinstance(value, list):
        return [_timeless(v) for v in value]
    return value


def _results(out: Path) -> object:
    return _timeless(json.loads((out / "results.json").read_text(encoding="utf-8")))


def _records(log: Path) -> list[dict[str, Any]]:
    """The log's whole records (a line torn by a kill is not one)."""
    out = []
    for line in log.read_text(encoding="utf-8").splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(rec, dict) and "key" in rec:
            out.append(rec)
    return out


def _batches(records: list[dict[str, Any]]) -> dict[str, tuple[int, list[bool], list[str]]]:
    return {r["key"]: (r["count"], r["ok"], r["causes"]) for r in records}


@pytest.mark.slow  # an uninterrupted run, then five processes, each loading the engine: about a minute
def test_a_margins_run_killed_at_random_moments_resumes_to_the_same_margins(tmp_path: Path,
                                                                            engine_env: dict[str, str]) -> None:
    """SIGKILL the command (its whole session) at seeded random moments while it flies, rerun the same command
    each time, then let it finish: results.json (margins, intervals, every level's counts) equals an
    uninterrupted run's, and the log holds each batch of the uninterrupted run exactly once, with the same
    outcomes, and nothing else."""
    path = _study(tmp_path)
    whole = tmp_path / "whole"
    run_margins(load_margins(path), whole, workers=1, stream=io.StringIO())
    expected = _batches(_records(whole / LOG_NAME))
    killed = tmp_path / "killed"
    log = killed / LOG_NAME
    env = {**engine_env, "QUADCTL_THREADS": "1"}
    cmd = [sys.executable, "-m", "quadctl", "margins", str(path), "--out", str(killed), "--workers", "1"]
    rng = random.Random(KILL_SEED)
    cut = []  # (records before, records after) of each kill that landed while the study was flying
    for attempt in range(KILLS):
        before = len(_records(log)) if log.exists() else 0
        proc = start(cmd, env, tmp_path / f"run{attempt}.log")
        deadline = time.monotonic() + 120
        # a random moment once this process flies: after a random number of its own batches are logged (not a
        # random time, which a fast machine outruns: the whole study then ends before the kill), anywhere in
        # the batch it is flying then
        target = before + rng.randint(1, KILL_WITHIN_BATCHES)
        while proc.poll() is None and not (log.exists() and len(_records(log)) >= target):
            assert time.monotonic() < deadline, (tmp_path / f"run{attempt}.log").read_text()
            time.sleep(0.001)
        time.sleep(rng.uniform(0.0, 0.005))
        finished = proc.poll() is not None
        stop_group(proc, signal.SIGKILL)
        if finished:
            assert proc.returncode == 0, (tmp_path / f"run{attempt}.log").read_text()
            break
        cut.append((before, len(_records(log))))
    print(f"killed with the log at {[a for _, a in cut]} of {len(expected)} batches")
    assert all(b < a for b, a in cut), cut  # each kill landed while its process was logging batches
    assert sum(a < len(expected) for _, a in cut) >= 3, f"fewer than 3 kills before the last batch: {cut}"
    done = subprocess.run(cmd, check=False, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "replayed from the log" in done.stderr
    assert _results(killed) == _results(whole)
    records = _records(log)
    keys = [r["key"] for r in records]
    assert len(set(keys)) == len(keys), "a batch was logged twice"
    assert _batches(records) == expected, "a batch is missing, extra or has other outcomes"
    flown = int(re.search(r"(\d+) flights flown", done.stderr).group(1))  # type: ignore[union-attr]
    replayed = int(re.search(r"(\d+) replayed", done.stderr).group(1))  # type: ignore[union-attr]
    assert flown + replayed == sum(n for n, _, _ in expected.values())


@pytest.mark.slow  # a real scheduler and two workers, each loading the engine: about 20 s
def test_margins_on_a_real_dask_cluster_equal_the_run_in_this_process(tmp_path: Path, dask_cluster: str) -> None:
    margins = load_margins(_study(tmp_path))
    local = run_margins(margins, tmp_path / "local", workers=1, stream=io.StringIO())
    dask = run_margins(margins, tmp_path / "dask", scheduler=dask_cluster, stream=io.StringIO())
    assert _results(tmp_path / "dask") == _results(tmp_path / "local")
    assert dask.flown == local.flown > 0 and dask.replayed == 0
    assert _batches(_records(tmp_path / "dask" / LOG_NAME)) == _batches(_records(tmp_path / "local" / LOG_NAME))


# --------------------------------------------------------------------------- the summary figure
def _search(controller: str, axis: str, margin: float | None, interval: list[float | None],
            status: str = "bracketed") -> dict[str, Any]:
    return {"controller": controller, "axis": axis, "unit": "N m", "p": 0.9, "status": status, "margin": margin,
            "interval": interval, "flights": 100, "level_confidence": 0.99, "levels": []}


def test_the_summary_figure_normalises_each_axis_by_its_best_margin_with_the_intervals_as_error_bars() -> None:
    from quadctl.margins.figures import summary_figure

    results = {"controllers": ["lqr", "smc"], "confidence": 0.95,
               "axes": [{"name": "a", "unit": "N m", "range": [0.0, 4.0], "p": 0.9},
                        {"name": "b", "unit": "N m", "range": [0.0, 3.0], "p": 0.9}],
               "results": [_search("lqr", "a", 1.0, [0.9, 1.1]), _search("smc", "a", 2.0, [1.8, 2.4]),
                           _search("lqr", "b", 1.5, [1.0, 2.0]),
                           _search("smc", "b", None, [3.0, None], "beyond range")]}
    fig = summary_figure(results)
    assert [p.title for p in fig.panels] == ["a: 1 = 2 N m (smc)", "b: 1 = 3 N m (smc)"]
    a, b = fig.panels
    heights = {t.label: float(max(t.y)) for t in a.traces if t.label in ("lqr", "smc")}
    assert heights == {"lqr": 0.5, "smc": 1.0}
    errors = next(t for t in a.traces if t.label == "95 % interval")
    finite = sorted({round(float(v), 9) for v in errors.y if math.isfinite(v)})
    assert finite == [0.0, 0.45, 0.55, 0.9, 1.2]  # lqr [0.9, 1.1] / 2, smc [1.8, 2.4] / 2; 0: the slots' ends
    beyond = next(t for t in b.traces if t.label == "smc")
    assert float(max(beyond.y)) == 1.0 and beyond.text == ("", "> 3", "", "")
    bars = next(t for t in b.traces if t.label == "95 % interval")
    assert float(max(bars.y)) == b.y.limits[1]  # type: ignore[index]  # open upwards: to the panel's top
    assert a.y.limits == b.y.limits  # one normalised scale


# --------------------------------------------------------------------------- the report page
def _summary_rows(summary: str) -> list[list[str]]:
    lines = summary.splitlines()
    start = next(i for i, line in enumerate(lines) if line.lstrip().startswith("controller")) + 2
    rows = []
    for line in lines[start:]:
        if not line.strip():
            break
        rows.append(re.split(r"\s{2,}", line.strip()))
    return rows


def _page_rows(page: str, title: str) -> list[list[str]]:
    at = page.index(title)
    body = page[page.index("<tbody>", at): page.index("</tbody>", at)]
    return [re.findall(r"<td[^>]*>(.*?)</td>", row) for row in re.findall(r"<tr[^>]*>(.*?)</tr>", body)]


def test_the_report_page_of_a_margins_folder_holds_its_table_and_figures(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--report writes OUT/report.html (and quadctl report rewrites it): the table of summary.txt, the
    summary across axes and each axis's profile as plotly figures, nothing fetched from outside."""
    text = STUDY.replace('controllers = ["lqr", "smc"]', 'controllers = ["smc"]').replace("tolerance = 0.05",
                                                                                         "tolerance = 0.2")
    path = _study(tmp_path, text)
    out = tmp_path / "out"
    assert main(["margins", str(path), "--out", str(out), "--workers", "1", "--report", "--dpi", "30"]) == 0
    assert f"report: {out / 'report.html'}" in capsys.readouterr().err
    assert (out / "margins-summary.png").stat().st_size > 5_000
    page = (out / "report.html").read_text(encoding="utf-8")
    rows = _summary_rows((out / "summary.txt").read_text(encoding="utf-8"))
    assert len(rows) == 2 and _page_rows(page, "<h3>Margins</h3>") == rows
    keys = re.findall(r'data-plot="([^"]+)"', page)
    assert keys == ["margins-summary", "profile-torque", "profile-pitch-torque"]
    assert not re.search(r"https?://", page)
    (out / "report.html").unlink()
    assert main(["report", str(out)]) == 0
    assert re.findall(r'data-plot="([^"]+)"', (out / "report.html").read_text(encoding="utf-8")) == keys


def test_the_report_of_an_unfinished_or_damaged_margins_folder_is_one_error(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "margins.json").write_text('{"margins": {"name": "x"}}', encoding="utf-8")
    assert main(["report", str(out)]) == 2
    err = capsys.readouterr().err
    assert "the margins study has not finished (no results.json)" in err and err.count("\n") == 1
    results = {"controllers": ["lqr"], "axes": [{"name": "a", "unit": "-", "range": [0, 1], "p": 0.9}],
               "results": [{**_search("lqr", "a", 0.5, [0.4, 0.6]),
                            "levels": [{"level": 0.5, "successes": 3, "trials": "8", "rate": 0.375,
                                        "wilson": [0.1, 0.7], "verdict": "fail", "causes": {}}]}]}
    (out / "results.json").write_text(json.dumps(results), encoding="utf-8")
    assert main(["report", str(out)]) == 2
    err = capsys.readouterr().err
    assert "results[0].levels[0].trials: expected a number" in err and err.count("\n") == 1
    assert "Traceback" not in err
