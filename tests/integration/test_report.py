"""The HTML reports, opened in a real headless Chromium with the network off.

Each kind of report (paper, track, sweep, tune, margins, attitude, analysis) is built from small outputs
produced here with the commands' own writers, opened in Debian's Chromium
driven by Selenium (chromedriver), scrolled through so that every plot is
drawn; the test checks that each expected plot is there with data, that the
console has no error, that no request left the machine, and saves a
screenshot. The file itself must name no external address.

The reports of the four studies and the browser take about a minute of CPU: those tests are marked
slow (the suite's second step); the refusals of bad folders run by default.

Chromium runs with the network emulated offline, on a fresh profile, with the
flags that keep it from calling home; ``--enable-unsafe-swiftshader`` lets the
software renderer draw the 3D path's WebGL where there is no GPU (Chromium no
longer falls back to it on its own).
"""

from __future__ import annotations

import base64
import html
import json
import os
import re
import shutil
import subprocess
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from quadctl.campaign.config import load_campaign
from quadctl.campaign.runs import build_run_specs
from quadctl.campaign.storage import ResultStore, make_manifest
from quadctl.cli import main
from quadctl.figures import Figure
from quadctl.params import Vehicle
from quadctl.sim.spec import RESULT_COLUMNS

pytestmark = pytest.mark.integration

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--enable-unsafe-swiftshader",
    "--window-size=1280,900",
)
#: Schemes a page may load from without the network: itself, inline data, the browser's own pages.
LOCAL_SCHEMES = ("file:", "data:", "blob:", "about:", "chrome:", "chrome-extension:", "devtools:")

TINY_CAMPAIGN = """
[campaign]
name = "tiny"
controllers = ["pid", "lqr"]
samples = 6
seed = 3
duration = 2.0
dt = 0.002
metrics = ["velocity_rms", "attitude_error_rms_deg"]

[[scenario]]
name = "nominal"
samples = 1

[[scenario]]
name = "uncertain"
[scenario.uncertainty]
mass = { dist = "uniform", low = 0.8, high = 1.6, relative = true }
"""

EXPECTED_PLOTS = {
    "paper": [f"{part}-{preset}" for preset in ("printed", "corrected")
              for part in ("attitude-angles", "attitude-inputs", "analysis-bode", "analysis-poles")],
    "track": [f"helix-smc-corrected-{fig}" for fig in ("velocity", "path3d", "commands", "angles")],
    "sweep": ["sweep-failures", "sweep-param-mass",
              *(f"sweep-{kind}-{m}" for m in ("velocity_rms", "attitude_error_rms_deg") for kind in ("box", "ecdf"))],
    "tune": ["fronts"],
    "margins": ["margins-summary", "profile-torque"],
    "attitude": [f"attitude-lqr-corrected-{fig}" for fig in ("angles", "inputs")],
    "analysis": ["analysis-bode-lqr-corrected", "analysis-poles-lqr-corrected"],
}  # fmt: skip
#: A tuning of two controllers small enough for seconds: 2 initial states of 0.5 s, 4 candidates per budget (the
#: presets' own L2_u among the budgets, for the held-out check).
TINY_TUNING = """
[tune]
controllers = ["pid", "lqr"]
budgets = [2.0, 4.0]
preset_budgets = true
evaluations = 4
population = 4
[evaluation]
states = 2
duration = 0.5
[held_out]
states = 2
helices = false
"""

#: A margins study of a second or two: LQR against a roll moment from hover, 1 s flights (docs/margins.md).
TINY_MARGINS = """
[margins]
controllers = ["lqr"]
trajectory = "hover.csv"
duration = 1.0
dt = 0.005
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
tolerance = 0.2
"""

#: Data points plotly drew in a plot: its traces as plotly resolved them (typed arrays decoded).
_POINTS = """
var gd = arguments[0];
return (gd._fullData || []).reduce(function (n, tr) {
  return n + (tr._length || (tr.x && tr.x.length) || (tr.y && tr.y.length) || 0);
}, 0);
"""


#: Take the 3D path's last slider step as the slider does; whether the vehicle's marker moved from the start.
_SLIDE = """
var gd = arguments[0], steps = gd.layout.sliders[0].steps, before = gd._fullData[3].x[0];
return Plotly.restyle(gd, steps[steps.length - 1].args[0], steps[steps.length - 1].args[1]).then(function () {
  return gd._fullData[3].x[0] !== before;
});
"""


def _chromium_present() -> bool:
    return CHROMIUM.exists() and CHROMEDRIVER.exists()


def _install_chromium() -> None:
    """Install Debian's Chromium and its driver where the tests run as root with apt (CI does it in .ci/run)."""
    apt = shutil.which("apt-get")
    if apt and os.geteuid() == 0:
        env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
        subprocess.run(
            [apt, "install", "-y", "-q", "chromium", "chromium-driver"],
            env=env,
            check=False,
            capture_output=True,
            timeout=900,
        )


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    """A headless Chromium with the network emulated offline, driven by Selenium."""
    if not _chromium_present():
        _install_chromium()
    if not _chromium_present():
        pytest.skip(
            f"{CHROMIUM} and {CHROMEDRIVER} are absent and could not be installed "
            "(apt-get install chromium chromium-driver)"
        )
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    profile = tempfile.mkdtemp(prefix="quadctl-chromium-")
    for flag in (*FLAGS, f"--user-data-dir={profile}"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    driver = webdriver.Chrome(options=options, service=Service(str(CHROMEDRIVER)))
    driver.execute_cdp_cmd("Network.enable", {})
    driver.execute_cdp_cmd(
        "Network.emulateNetworkConditions",
        {"offline": True, "latency": 0, "downloadThroughput": -1, "uploadThroughput": -1},
    )
    yield driver
    driver.quit()
    shutil.rmtree(profile, ignore_errors=True)


def _sweep_folder(out: Path, campaign_file: Path) -> None:
    """A sweep's output folder with rows of the campaign's schema, some failed (no simulation: the report
    reads what the store holds)."""
    camp = load_campaign(campaign_file)
    specs = build_run_specs(camp)
    rng = np.random.default_rng(7)
    rows = []
    for spec in specs:
        row = {
            "run_id": spec.run_id,
            "campaign": spec.campaign,
            "controller": spec.controller,
            "scenario": spec.scenario,
            "sample": spec.sample,
            "seed": spec.seed,
            **{f"param_{k}": v for k, v in spec.sampled.items()},
        }
        row.update({c: float(rng.lognormal()) for c in RESULT_COLUMNS}, status="ok", cause="", reason="")
        if spec.scenario == "uncertain" and spec.sample in (2, 4):
            row.update(status="failed", cause="distance_envelope", reason="beyond the envelope at t = 1 s")
        rows.append(row)
    with ResultStore(out, make_manifest(camp)) as store:
        store.write_part(rows, specs)


@pytest.fixture(scope="module")
def reports(tmp_path_factory: pytest.TempPathFactory, table3_folder: tuple[Path, Any]) -> dict[str, Path]:
    """The report of each kind of study folder, from short runs written by the commands' own code."""
    base = tmp_path_factory.mktemp("studies")
    # quadctl track --out --report: the helix with the paper's inner loop, 1 s
    flight = ["--trajectory", "helix", "--controller", "smc", "--duration", "1", "--out", str(base / "track")]
    assert main(["track", *flight, "--report", "--dpi", "30"]) == 0
    # quadctl paper table3: both presets over 2 s (the closed loop's figures are those of the track report)
    shutil.copytree(table3_folder[0], base / "paper" / "table3")
    campaign = base / "tiny.toml"
    campaign.write_text(TINY_CAMPAIGN)
    _sweep_folder(base / "sweep", campaign)
    (base / "tiny-tune.toml").write_text(TINY_TUNING)
    tune = ["tune", str(base / "tiny-tune.toml"), "--out", str(base / "tune"), "--workers", "1", "--dpi", "30"]
    assert main([*tune, "--report"]) == 0
    (base / "hover.csv").write_text("t,vx,vy,vz\n0,0,0,0\n100,0,0,0\n")
    (base / "tiny-margins.toml").write_text(TINY_MARGINS)
    margins = ["margins", str(base / "tiny-margins.toml"), "--out", str(base / "margins"), "--workers", "1"]
    assert main([*margins, "--dpi", "30", "--report"]) == 0
    attitude = ["attitude", "--controller", "lqr", "--duration", "1", "--out", str(base / "attitude"), "--dpi", "30"]
    assert main(attitude) == 0
    assert main(["analyze", "--controller", "lqr", "--out", str(base / "analysis"), "--dpi", "30"]) == 0
    for kind in ("paper", "sweep", "attitude", "analysis"):
        assert main(["report", str(base / kind)]) == 0
    return {kind: base / kind / "report.html" for kind in EXPECTED_PLOTS}


def _requests(driver: object) -> list[str]:
    urls = []
    for entry in driver.get_log("performance"):  # type: ignore[attr-defined]
        message = json.loads(entry["message"])["message"]
        if message["method"] == "Network.requestWillBeSent":
            urls.append(message["params"]["request"]["url"])
    return urls


def _screenshot(driver: object, path: Path) -> None:
    """The whole page at half scale."""
    width, height = driver.execute_script(  # type: ignore[attr-defined]
        "return [document.documentElement.scrollWidth, document.documentElement.scrollHeight]"
    )
    shot = driver.execute_cdp_cmd(
        "Page.captureScreenshot",
        {  # type: ignore[attr-defined]
            "format": "png",
            "captureBeyondViewport": True,
            "clip": {"x": 0, "y": 0, "width": width, "height": height, "scale": 0.5},
        },
    )
    path.write_bytes(base64.b64decode(shot["data"]))


#: How long one plot may take to draw: a plot draws in about a second on an idle machine; one took over 30 s
#: at a load of 8 on two cores (CI beside other work), which is slowness, not an error.
PLOT_DEADLINE_S = 120.0


@pytest.mark.slow
@pytest.mark.parametrize("kind", list(EXPECTED_PLOTS))
def test_report_draws_every_plot_offline_without_errors(
    kind: str, reports: dict[str, Path], browser: object, tmp_path: Path
) -> None:
    from selenium.webdriver.common.by import By

    driver = browser
    driver.get_log("browser"), driver.get_log("performance")  # type: ignore[attr-defined]
    driver.get(reports[kind].as_uri())  # type: ignore[attr-defined]
    plots = {el.get_attribute("data-plot"): el for el in driver.find_elements(By.CSS_SELECTOR, "div.plot")}
    assert set(EXPECTED_PLOTS[kind]) <= set(plots), sorted(plots)
    for key, el in plots.items():  # a plot is drawn as it comes near the window, as a reader scrolls
        driver.execute_script("arguments[0].scrollIntoView()", el)  # type: ignore[attr-defined]
        deadline = time.monotonic() + PLOT_DEADLINE_S
        while not (el.get_attribute("data-rendered") or el.get_attribute("data-error")):
            assert time.monotonic() < deadline, f"{kind} report: plot {key} not drawn in {PLOT_DEADLINE_S:g} s"
            time.sleep(0.05)
        assert el.get_attribute("data-error") is None, (key, el.get_attribute("data-error"))
        assert driver.execute_script(_POINTS, el) > 0, f"{kind} report: plot {key} has no data points"
        if key.endswith("path3d"):  # the time slider moves the vehicle's marker along the path
            assert driver.execute_script(_SLIDE, el) is True, key
    log = driver.get_log("browser")  # type: ignore[attr-defined]
    errors = [e["message"] for e in log if e["level"] == "SEVERE"]
    assert not errors, errors
    remote = [u for u in _requests(driver) if not u.startswith(LOCAL_SCHEMES)]
    assert not remote, remote
    shot = tmp_path / f"{kind}-report.png"
    _screenshot(driver, shot)
    assert shot.stat().st_size > 20_000


@pytest.mark.slow
@pytest.mark.parametrize("kind", list(EXPECTED_PLOTS))
def test_report_names_no_external_address(kind: str, reports: dict[str, Path]) -> None:
    text = reports[kind].read_text(encoding="utf-8")
    assert "<html" in text and "Plotly.newPlot" in text
    assert not re.search(r"https?://", text)
    assert not re.search(r"<script[^>]*\ssrc\s*=", text) and "<link" not in text
    assert "@import" not in text and not re.search(
        r"(url\(|src=|href=)\s*['\"]?//", text
    )  # protocol-relative


def test_report_of_a_folder_that_is_no_study_is_one_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "not a study's output folder" in err and err.count("\n") == 1
    assert main(["report", str(tmp_path / "absent")]) == 2
    assert "no such folder" in capsys.readouterr().err


def test_report_names_the_missing_file(
    reports: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    broken = tmp_path / "paper"
    shutil.copytree(reports["paper"].parent, broken)
    (broken / "table3" / "fig05_lqr_corrected.csv").unlink()
    assert main(["report", str(broken)]) == 2
    err = capsys.readouterr().err
    assert "fig*_lqr_corrected.csv" in err and err.count("\n") == 1 and "Traceback" not in err


def test_track_report_needs_out(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["track", "--trajectory", "helix", "--report"]) == 2
    assert "--report needs --out" in capsys.readouterr().err


# --------------------------------------------------------------------------- what a page draws is what was flown
_PLOT_DIV = re.compile(r'<div class="plot" id="(plot-\d+)" data-plot="([^"]+)"')


def page_figures(path: Path) -> dict[str, dict[str, Any]]:
    """The figures of a report page as plotly drew them (its embedded JSON), by plot key."""
    text = path.read_text(encoding="utf-8")
    out = {}
    for div, key in _PLOT_DIV.findall(text):
        data = re.search(rf'<script type="application/json" id="{div}-data">(.*?)</script>', text, re.S)
        assert data is not None, key
        out[key] = json.loads(data.group(1).replace("<\\/", "</"))
    return out


def _array(value: object) -> np.ndarray:
    """A trace's coordinates: a list, or plotly's typed array ({"dtype", "bdata"} in base64)."""
    if isinstance(value, dict):
        return np.frombuffer(base64.b64decode(value["bdata"]), dtype=value["dtype"]).astype(float)
    return np.asarray(value, dtype=float)


def page_bounds(figure: dict[str, Any]) -> list[list[float]]:
    """The saturation bounds a page's figure draws, (lower, upper) per panel, top to bottom."""
    by_axis: dict[str, list[float]] = {}
    for tr in figure["data"]:
        if tr.get("name") == "saturation bound":
            by_axis.setdefault(tr.get("yaxis", "y"), []).append(float(_array(tr["y"])[0]))
    return [sorted(by_axis[a]) for a in sorted(by_axis, key=lambda a: int(a[1:] or 1))]


def png_bounds(spec: Figure) -> list[list[float]]:
    """The saturation bounds the figure file draws: the level lines of each row of its first column."""
    from quadctl.figures.render_matplotlib import to_matplotlib

    fig = to_matplotlib(spec)
    return [sorted(float(line.get_ydata()[0]) for line in ax.get_lines() if line.get_gid() == "level:saturation bound")
            for ax in fig.axes[:: len(spec.views)]]


def vehicle_bounds(vehicle: Vehicle, names: tuple[str, ...]) -> list[list[float]]:
    """The bounds the flight applied (N, N m), from the vehicle it flew."""
    from quadctl.params import INPUT_NAMES

    sat = vehicle.saturation
    return [[sat.lower[INPUT_NAMES.index(n)], sat.upper[INPUT_NAMES.index(n)]] for n in names]


PRESETS = ("printed", "corrected")


@pytest.fixture(scope="module")
def tracks(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The helix with SMC, 1 s, under both presets, in one track folder with its report."""
    out = tmp_path_factory.mktemp("tracks")
    for preset in PRESETS:
        flight = ["--trajectory", "helix", "--controller", "smc", "--duration", "1", "--preset", preset]
        assert main(["track", *flight, "--out", str(out), "--dpi", "30"]) in (0, 3)
    assert main(["report", str(out)]) == 0
    return out


@pytest.mark.parametrize("preset", PRESETS)
def test_track_page_draws_the_bounds_of_the_vehicle_flown_and_of_its_figure_file(preset: str, tracks: Path) -> None:
    """On the corrected preset the vehicle states its bounds in multiples of m g: the page drew the multipliers."""
    from quadctl.experiments.closed_loop_study import run_track, track_figures
    from quadctl.study import load_study

    study = load_study(preset, track_overrides={"duration": 1.0})
    drawn = page_bounds(page_figures(tracks / "report.html")[f"helix-smc-{preset}-commands"])
    flown = vehicle_bounds(study.vehicle, ("U1", "U2", "U3", "U4"))
    assert drawn == flown
    assert png_bounds(track_figures(run_track(study, "helix", "smc"), study)["commands"]) == flown


@pytest.mark.parametrize("preset", PRESETS)
def test_paper_page_draws_the_bounds_of_the_vehicle_flown_and_of_its_figure_file(
    preset: str, reports: dict[str, Path], table3_folder: tuple[Path, Any]
) -> None:
    from quadctl.experiments.attitude_study import overlay_figures
    from quadctl.study import load_study

    study = load_study(preset, overrides={"duration": 2.0})
    drawn = page_bounds(page_figures(reports["paper"])[f"attitude-inputs-{preset}"])
    flown = vehicle_bounds(study.vehicle, ("U2", "U3", "U4"))
    assert drawn == flown
    assert png_bounds(overlay_figures(table3_folder[1][preset], study)[1]) == flown
    if preset == "corrected":  # Figures 11 and 15's +-8.83 N and +-1.18 N m, not the multipliers 1.5 and 1
        assert drawn[0][1] == pytest.approx(8.83, abs=0.01) and drawn[2][1] == pytest.approx(1.18, abs=0.01)


def test_a_flight_page_opens_on_the_whole_flight_and_the_attitude_study_on_its_first_second(
    reports: dict[str, Path]
) -> None:
    flight = json.loads((reports["track"].parent / "helix_smc_corrected.json").read_text(encoding="utf-8"))
    transient = flight["track"]["transient_s"]
    for name in ("velocity", "commands", "angles"):
        layout = page_figures(reports["track"])[f"helix-smc-corrected-{name}"]["layout"]
        assert "range" not in layout.get("xaxis", {}), name  # autorange: the whole flight
        menu = layout["updatemenus"][0]
        assert [b["label"] for b in menu["buttons"]][0] == "whole run" and menu["active"] == 0
        assert menu["buttons"][1]["args"][0]["xaxis.range"] == [0.0, transient]  # the transient, a button away
    paper = page_figures(reports["paper"])["attitude-angles-corrected"]["layout"]
    assert paper["xaxis"]["range"] == [0.0, 1.0] and paper["updatemenus"][0]["active"] == 1


def test_attitude_and_analyze_folders_have_pages_drawing_their_figure_files(reports: dict[str, Path]) -> None:
    from quadctl.analysis import LoopAnalysis
    from quadctl.study import load_study

    figures = page_figures(reports["attitude"])
    drawn = page_bounds(figures["attitude-lqr-corrected-inputs"])
    assert drawn == vehicle_bounds(load_study("corrected").vehicle, ("U2", "U3", "U4"))
    written = json.loads((reports["analysis"].parent / "analysis_lqr_corrected.json").read_text(encoding="utf-8"))
    analysis = LoopAnalysis.from_json(written)
    bode = page_figures(reports["analysis"])["analysis-bode-lqr-corrected"]
    curves = {tr["name"]: tr for tr in bode["data"] if tr.get("mode") == "lines" and tr.get("yaxis", "y") == "y2"}
    for loop in analysis.axes:
        (tr,) = [t for n, t in curves.items() if n.startswith(f"{loop.axis}:")]
        assert np.allclose(_array(tr["x"]), loop.omega, rtol=1e-6)
        assert np.allclose(_array(tr["y"]), loop.phase_deg, rtol=1e-6)  # float32 on the page


def _text_rows(summary: str, title: str) -> list[list[str]]:
    """The rows of one table of summary.txt (cells split on two or more spaces)."""
    lines = summary.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(title)) + 3  # title, header, dashes
    rows = []
    for line in lines[start:]:
        if not line.strip():
            break
        rows.append(re.split(r"\s{2,}", line.strip()))
    return rows


def _page_rows(page: str, title: str) -> list[list[str]]:
    """The rows of the table that follows the heading ``title`` on a page."""
    at = page.index(title)
    body = page[page.index("<tbody>", at): page.index("</tbody>", at)]
    return [re.findall(r"<td[^>]*>(.*?)</td>", row) for row in re.findall(r"<tr[^>]*>(.*?)</tr>", body)]


def test_tune_page_carries_the_ranking_and_held_out_tables_of_its_summary(reports: dict[str, Path]) -> None:
    folder = reports["tune"].parent
    summary = (folder / "summary.txt").read_text(encoding="utf-8")
    page = reports["tune"].read_text(encoding="utf-8")
    lines = summary.splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("ranking at each budget"))
    block = lines[at + 2: lines.index("", at)]  # the title, the note, then a line per budget
    groups = [line.removeprefix("B ").split(": ", 1) for line in block]
    assert len(groups) == 2 and all("{" in g for _, g in groups)  # two budgets, each a list of groups
    assert [[html.unescape(c) for c in row] for row in _page_rows(page, "Ranking at each budget")] == groups
    differences = _text_rows(summary, "paired differences")
    assert differences and _page_rows(page, "Paired differences") == differences
    held = _text_rows(summary, "held-out check")
    assert held and _page_rows(page, "Held-out check") == held


def test_a_hand_edited_results_json_of_the_wrong_types_is_one_error(
    reports: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    broken = tmp_path / "tune"
    shutil.copytree(reports["tune"].parent, broken)
    original = json.loads((broken / "results.json").read_text(encoding="utf-8"))
    for edit, needle in (
        (lambda r: r["fronts"]["pid"][0]["score"].update(L2_x="small"), "fronts.pid[0].score.L2_x"),
        (lambda r: r["fronts"].update(pid={"budget": 2}), "fronts.pid: expected a list"),
        (lambda r: r["presets"]["lqr"].update(corrected=[1, 2]), "presets.lqr.corrected: expected an object"),
        (lambda r: r.update(held_out_presets=3), "held_out_presets: expected an object"),
    ):
        data = json.loads(json.dumps(original))
        edit(data)
        (broken / "results.json").write_text(json.dumps(data), encoding="utf-8")
        assert main(["report", str(broken)]) == 2, needle
        err = capsys.readouterr().err
        assert needle in err and "results.json" in err and err.count("\n") == 1 and "Traceback" not in err
